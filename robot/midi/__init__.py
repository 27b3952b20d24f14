"""The MIDI room: ports (names, opening, "no MIDI system" in one line), schedules (a song's messages with
their times, with MIDI clock as a DAW sends it), the player (a schedule to an output on the show's
clock), inboxes (input for the live loop, and MIDI thru), and the MIDI clock tracker (tempo and beat
phase from 24 clocks a quarter note). Deadlines are `robot.deadlines.DeadlineClock` (a different clock)."""

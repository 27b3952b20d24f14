"""Live mode (in progress): MIDI input → notes and beat grid → online planning → streaming.

Today: `notes.NoteTracker` (incoming notes split into melody and rhythm, sustain, all-notes-off,
stuck notes) and `clock.ClockTracker` (tempo and beat phase from MIDI clock, fitted over the last
clocks). The online planner and the `live` command come next.
"""

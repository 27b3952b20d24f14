"""Live mode: MIDI input → notes and beat grid → online planning → streaming, under the safety room.

`notes.NoteTracker` splits incoming notes into melody and rhythm (sustain, all-notes-off, stuck notes);
`beats` keeps the beat grid (MIDI clock through `robot.midi.clock.ClockTracker`, a fixed BPM, or
onsets); `planner` replans a window ahead; `engine.LiveEngine` turns that into one goal per control
period; `runner.run_live` is the loop on the bus (`robot.safety.safe_show`).
"""

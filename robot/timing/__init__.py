"""Shared time: timelines that map song time to the clock (several rigs started together, or an Ableton
Link session's tempo and bar lines: `timeline`) and the Link session itself (`link`)."""

"""What the tests and the benchmarks share (not installed): the real songs used for development and the
melody-track truth they are judged by (track_truth.py), and synthetic melodies (melodies.py)."""

"""`python -m midi_dancer.robot.cli` runs the `midi-dancer` command, as the console script does."""

import sys

from . import console

if __name__ == "__main__":  # not when a child process (the simulator) imports it
    sys.exit(console())

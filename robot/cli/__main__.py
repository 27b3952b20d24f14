"""`python -m robot.cli` runs the `midi-dancer` command."""

import sys

from . import main

if __name__ == "__main__":  # not when a child process (the simulator) imports it
    sys.exit(main())

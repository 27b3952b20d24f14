"""`python -m robot.cli` runs the `midi-dancer` command."""

import sys

from robot.cli import main

sys.exit(main())

"""midi-dancer: make a Dynamixel robot (or a character) perform music.

One installed name for the project's two rooms, kept in the repository as top-level folders:
`midi_dancer.planner` (planner/: music → motion, pure computation) and `midi_dancer.robot` (robot/:
the rig, the servo bus, the simulator, performing, the command line). A single distinctive top-level
package does not collide with other projects' `robot` or `planner` (Robot Framework installs `robot`).
"""

from importlib import metadata

try:
    __version__ = metadata.version("midi-dancer")
except metadata.PackageNotFoundError:  # run from a source tree that was not installed
    __version__ = "0+unknown"

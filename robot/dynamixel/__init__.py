"""The Dynamixel vocabulary, shared by the bus driver (`robot/bus/`) and the simulator (`robot/sim/`):
Protocol 2.0 on the wire (protocol.py), the X-series control tables with their addresses, units, modes
and bits (control_table.py), the supported models (models.py), and the heartbeat by which a simulator
tells the port that it was starved (heartbeat.py). Plain data and pure functions (the heartbeat: a small
file format); it imports nothing else of the project."""

"""The servo bus: the driver on dynamixel-sdk (driver.py, packets.py, port.py) and the bring-up tools on
it (scan, setup, check, calibrate, latency). It speaks the vocabulary in `robot/dynamixel/` and never
imports the simulator (`robot/sim/`), which speaks the same vocabulary from the servos' side."""

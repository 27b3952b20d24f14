"""Simulated Dynamixel servos speaking Protocol 2.0 on a pseudo-terminal, with servo dynamics.

    sim = simulated_bus(rig)                 # the rig's servos at their rest poses
    with PtyServer(sim) as server:           # serve it; the SDK opens server.path like /dev/ttyUSB0
        ...

See docs/simulator.md for what is modelled and what is not.
"""

from .faults import FaultPlan, parse_faults
from .process import SimProcess
from .record import Recorder, load_recording, save_recording
from .server import LoopbackSerial, PtyServer, SimulatedBus, simulated_bus

__all__ = ["FaultPlan", "LoopbackSerial", "PtyServer", "Recorder", "SimProcess", "SimulatedBus", "load_recording",
           "parse_faults", "save_recording", "simulated_bus"]

"""The rig and everything computed from it: rig files (`rigs`: Rig, Joint, load_rig; `rig_file`: editing
one as a TOML document), its links and masses (`rig_model`: MJCF / URDF, inverse dynamics), the arms'
`kinematics`, the plan turned into joint angles (`retarget`) made `feasible` for every joint's limits,
the feasibility `verdict`, the goals compensated for the servos' tracking (`feedforward`), and the
joint `trajectory`. The rig's own names are had from here: `from midi_dancer.robot.rig import load_rig`."""

from .rigs import (
    ARM_ROLES,
    CALIBRATION_DIR,
    COMPENSATIONS,
    DEFAULT_RIG,
    ROLES,
    SIDES,
    STREAMING,
    WATCHDOG_S,
    Arm,
    Joint,
    Rig,
    RigError,
    RigLoad,
    angle_to_ticks,
    frame_wire_s,
    load_rig,
    ramp_duration_s,
    resolve_rig_path,
    rig_from_toml,
)

__all__ = ["ARM_ROLES", "CALIBRATION_DIR", "COMPENSATIONS", "DEFAULT_RIG", "ROLES", "SIDES", "STREAMING", "WATCHDOG_S",
           "Arm", "Joint", "Rig", "RigError", "RigLoad", "angle_to_ticks", "frame_wire_s", "load_rig",
           "ramp_duration_s", "resolve_rig_path", "rig_from_toml"]

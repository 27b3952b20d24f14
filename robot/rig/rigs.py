"""Rig files (calibration/*.toml) → `Rig`: the bus, the joints with their servos and limits, arm kinematics.

Every problem is a `RigError` on one line naming the file and the key (docs/rig-file.md). Angles in
the file are degrees; `Joint` converts between joint angles (radians) and servo ticks.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.inputs import parse_toml, printable, read_text_file

from ..dynamixel.control_table import PORT_BAUDS
from ..dynamixel.models import MODELS, ServoModel, degrees_to_ticks, radians_to_ticks, ticks_to_radians
from ..dynamixel.protocol import MAX_ID, wire_time_s

ARM_ROLES = ("shoulder_pitch", "shoulder_roll", "elbow")
SIDES = ("right", "left")
ROLES = tuple(f"{side}_{part}" for side in SIDES for part in ARM_ROLES) + ("waist_yaw", "waist_roll", "head_pitch")
STREAMING = ("dense", "profiled")
COMPENSATIONS = ("lag", "model")  # how goals make up for the servos' tracking (robot/rig/feedforward.py)
DEFAULT_RIG = "upper-body-8"  # the rig every command uses when none is named
CALIBRATION_DIR = Path(__file__).resolve().parent.parent / "default_rigs"  # the project's calibration/ folder
MAX_NAME_CHARS = 64
JOINT_NAME = re.compile(rf"[A-Za-z0-9][A-Za-z0-9_.-]{{0,{MAX_NAME_CHARS - 1}}}")  # names CSV columns and log lines

# What a performance needs of the bus (docs/rig-file.md, "What the bus can carry").
WATCHDOG_S = 0.200  # the Bus Watchdog every dense show arms (SafetyOptions.watchdog_20ms) ...
MIN_CONTROL_HZ = 2 / WATCHDOG_S  # ... so frames come at least twice within it: 10 Hz
MAX_WIRE_SHARE = 0.5  # a frame's wire time (goal write + position read) may fill half its period
RAMP_SPEED_FRACTION = 0.3  # ramps move at most this share of each joint's speed limit ...
RAMP_PEAK = 1.5  # ... at their peak (a smoothstep's peak speed is 1.5× its mean)
MAX_RAMP_S = 60.0  # a ramp across a joint's whole range must not take longer than this


class RigError(MidiDancerError):
    """A rig file that cannot be used: names the file and the key."""


def frame_wire_s(servos: int, baud: int) -> float:
    """Seconds of wire time of one control frame with a telemetry read: a 4-byte Goal Position sync write
    (14 + 5N bytes) and a Present Position sync read (14 + N bytes out, 15 bytes back per servo), at
    Return Delay Time 0 (USB adapter latency comes on top)."""
    return wire_time_s((14 + 5 * servos) + (14 + servos) + 15 * servos, baud)


def ramp_duration_s(max_velocity_dps: float, delta_deg: float) -> float:
    """How long a ramp of `delta_deg` takes for a joint whose speed limit is `max_velocity_dps`."""
    return abs(delta_deg) * RAMP_PEAK / (RAMP_SPEED_FRACTION * max_velocity_dps)


def angle_to_ticks(zero_tick: np.ndarray | float, direction: np.ndarray | float, angle_rad: np.ndarray) -> np.ndarray:
    """Servo ticks (int, not clipped) of joint angles, vectorised over joints or samples; a NaN or inf
    angle raises ValueError (rint would make it INT64_MIN, which clipping turns into a limit)."""
    if not np.all(np.isfinite(angle_rad)):
        raise ValueError("a joint angle is not a finite number (NaN or inf)")
    return np.rint(zero_tick + direction * radians_to_ticks(np.asarray(angle_rad))).astype(np.int64)


@dataclass(frozen=True)
class Joint:
    """One servo-driven joint. Angles: degrees in the file, radians in code; `direction` maps joint to servo."""

    name: str
    role: str
    servo_id: int
    model: ServoModel
    zero_tick: int
    direction: int  # +1 or −1
    min_deg: float
    max_deg: float
    max_velocity_dps: float
    max_acceleration_dps2: float
    rest_deg: float
    tracking_lag_ms: float = 0.0  # how far the shaft trails a moving goal; `calibrate --latency` measures it
    friction_offset_deg: float = 0.0  # ... and how far behind it stays at any speed (friction), the same

    @property
    def limits_rad(self) -> tuple[float, float]:
        return math.radians(self.min_deg), math.radians(self.max_deg)

    def to_ticks(self, angle_rad: np.ndarray) -> np.ndarray:
        """Servo ticks (int) of joint angles; refuses anything outside the calibrated limits, and NaN or inf."""
        angle = np.asarray(angle_rad, dtype=np.float64)
        lo, hi = self.limits_rad
        if not np.all(np.isfinite(angle)):
            raise ValueError(f"joint {self.name}: angle is not a finite number (NaN or inf)")
        if np.any(angle < lo - 1e-9) or np.any(angle > hi + 1e-9):
            raise ValueError(f"joint {self.name}: angle outside its limits {self.min_deg}…{self.max_deg}°")
        return np.clip(angle_to_ticks(self.zero_tick, self.direction, angle), *self.tick_limits())

    def from_ticks(self, ticks: np.ndarray) -> np.ndarray:
        """Joint angles (radians) of servo ticks."""
        return ticks_to_radians((np.asarray(ticks, dtype=np.float64) - self.zero_tick) * self.direction)

    def tick_limits(self) -> tuple[int, int]:
        """The calibrated limits in ticks (low, high), rounded inward so no tick lies outside them."""
        a, b = (self.zero_tick + self.direction * degrees_to_ticks(d) for d in (self.min_deg, self.max_deg))
        return int(math.ceil(min(a, b) - 1e-9)), int(math.floor(max(a, b) + 1e-9))


@dataclass(frozen=True)
class Arm:
    """A 3-DoF arm (shoulder pitch, shoulder roll, elbow): shoulder position (mm, body frame) and links."""

    side: str
    shoulder_mm: tuple[float, float, float]
    upper_arm_mm: float
    forearm_mm: float

    @property
    def reach_mm(self) -> float:
        return self.upper_arm_mm + self.forearm_mm


@dataclass(frozen=True)
class RigLoad:
    """What the physical twin (`--physics`, docs/simulator.md) moves: the `[physics]` table of a rig file.
    Masses in kg, lengths in mm; `None` takes the default worked out from the rig's servos."""

    upper_arm_kg: float | None = None  # default: the elbow servo + 25 g of brackets, its centre at 60 %
    forearm_kg: float = 0.03  # its centre at the middle
    payload_kg: float = 0.0  # at each wrist (a hand, a prop)
    torso_kg: float = 0.5  # what the waist turns and leans (the shoulder servos included), centre half-way up
    waist_to_shoulders_mm: float = 150.0  # the waist joints' axis below the shoulder line
    head_kg: float = 0.12
    head_com_mm: float = 40.0  # the head's centre of mass above its pitch axis
    friction: float = 0.08  # Coulomb friction of each servo's motor and gears, a fraction of its stall torque


@dataclass(frozen=True)
class Rig:
    """A robot: its bus settings, joints (by role) and arm kinematics."""

    name: str
    source: str
    port: str
    baud: int
    control_hz: float
    latency_ms: float
    streaming: str
    joints: tuple[Joint, ...]
    arms: dict[str, Arm]
    character_shoulder_mm: float
    workspace_scale: float  # 0: automatic
    load: RigLoad = RigLoad()
    compensation: str = "lag"  # how goals make up for the servos' tracking (robot/rig/feedforward.py)

    def joint(self, role: str) -> Joint | None:
        return next((j for j in self.joints if j.role == role), None)

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(j.role for j in self.joints)

    def rest_ticks(self) -> np.ndarray:
        """The rest pose of every joint, in ticks (rig joint order)."""
        return np.array([int(j.to_ticks(np.radians([j.rest_deg]))[0]) for j in self.joints])


def load_rig(name_or_path: str | Path) -> Rig:
    """A rig file by path, or a default rig by name (e.g. `upper-body-8`)."""
    path = resolve_rig_path(name_or_path)
    return rig_from_toml(read_text_file(path, RigError), str(path))


def resolve_rig_path(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    if path.exists() and (not path.is_dir() or path.suffix == ".toml"):
        return path  # read_text_file says what is wrong with a FIFO, a device or a folder
    for folder in (Path("calibration"), CALIBRATION_DIR):
        candidate = folder / (path.name if path.suffix == ".toml" else f"{path.name}.toml")
        if candidate.is_file():
            return candidate
    known = ", ".join(sorted(p.stem for p in CALIBRATION_DIR.glob("*.toml")))
    raise RigError(f"{name_or_path}: no such rig file (default rigs: {known})")


def rig_from_toml(text: str, source: str = "<rig>") -> Rig:
    data = parse_toml(text, source, RigError)
    try:
        return _rig_from_mapping(data, source)
    except RigError as exc:
        raise RigError(f"{source}: {exc}") from None


class _Section:
    """Typed access to one table of the file, with the key path in every error."""

    def __init__(self, data: Any, where: str, known: set[str]) -> None:
        if not isinstance(data, dict):
            raise RigError(f"{where}: must be a table")
        unknown = sorted(set(data) - known)
        if unknown:
            raise RigError(f"{where}.{unknown[0]}: unknown key" if where else f"{unknown[0]}: unknown key")
        self.data, self.where = data, where

    def _key(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def get(self, key: str, default: Any = ...) -> Any:
        if key not in self.data:
            if default is ...:
                raise RigError(f"{self._key(key)}: missing")
            return default
        return self.data[key]

    def number(self, key: str, unit: str, default: Any = ..., low: float = -math.inf, high: float = math.inf,
               integer: bool = False) -> float:
        value = self.get(key, default)
        kind = int if integer else (int, float)
        if isinstance(value, bool) or not isinstance(value, kind) or not math.isfinite(value):
            what = "an integer" if integer else "a finite number"
            raise RigError(f"{self._key(key)}: must be {what}{' in ' + unit if unit else ''} (got {value!r})")
        if not low <= value <= high:
            raise RigError(f"{self._key(key)}: {value:g} {unit} is outside {low:g}…{high:g}".replace("  ", " "))
        return value

    def text(self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        value = self.get(key, default)
        if not isinstance(value, str):
            raise RigError(f"{self._key(key)}: must be a string (got {value!r})")
        if not value.isprintable():
            raise RigError(f"{self._key(key)}: must be printable text, without control characters "
                           f"(got {printable(value)!r})")
        if choices and value not in choices:
            raise RigError(f"{self._key(key)}: {value!r} is not one of {', '.join(choices)}")
        return value

    def vector(self, key: str, size: int, unit: str) -> tuple[float, ...]:
        value = self.get(key)
        if not (isinstance(value, list) and len(value) == size
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
            raise RigError(f"{self._key(key)}: must be a list of {size} finite numbers in {unit} (got {value!r})")
        return tuple(float(v) for v in value)


def _rig_from_mapping(data: dict[str, Any], source: str) -> Rig:
    top = _Section(data, "", {"name", "description", "bus", "retarget", "arms", "joints", "physics"})
    bus = _Section(top.get("bus"), "bus", {"port", "baud", "protocol", "control_hz", "latency_ms", "streaming",
                                           "compensation"})
    baud = int(bus.number("baud", "bit/s", integer=True))
    if baud not in PORT_BAUDS:
        raise RigError(f"bus.baud: {baud} is not a Dynamixel baud rate ({', '.join(map(str, PORT_BAUDS))})")
    protocol = bus.number("protocol", "", 2.0)
    if protocol != 2.0:
        raise RigError(f"bus.protocol: only Protocol 2.0 is supported (got {protocol:g})")
    retarget = _Section(top.get("retarget", {}), "retarget", {"character_shoulder_mm", "workspace_scale"})

    arms: dict[str, Arm] = {}
    arm_tables = _Section(top.get("arms", {}), "arms", set(SIDES))
    for side in SIDES:
        if side in arm_tables.data:
            arm = _Section(arm_tables.data[side], f"arms.{side}", {"shoulder_mm", "upper_arm_mm", "forearm_mm"})
            arms[side] = Arm(side, arm.vector("shoulder_mm", 3, "mm"),  # type: ignore[arg-type]
                             arm.number("upper_arm_mm", "mm", low=10, high=2000),
                             arm.number("forearm_mm", "mm", low=10, high=2000))

    raw_joints = top.get("joints")
    if not isinstance(raw_joints, list) or not raw_joints:
        raise RigError("joints: must be a list of [[joints]] tables with at least one joint")
    joints = tuple(_joint(j, i) for i, j in enumerate(raw_joints))
    _check_joint_set(joints, arms)
    control_hz = bus.number("control_hz", "Hz", 50.0, low=MIN_CONTROL_HZ, high=1000)
    _check_bus_capacity(len(joints), baud, control_hz)
    name = top.text("name", Path(source).stem)
    if not 0 < len(name) <= MAX_NAME_CHARS or not name.isprintable() or any(c in name for c in "/\\"):
        raise RigError(f"name: {printable(name)[:80]!r} must be 1–{MAX_NAME_CHARS} printable characters, no '/' or "
                       "'\\' (it names the rig's report and record files)")
    return Rig(
        name=name,
        source=source,
        port=bus.text("port", "/dev/ttyUSB0"),
        baud=baud,
        control_hz=control_hz,
        latency_ms=bus.number("latency_ms", "ms", 0.0, low=0, high=500),
        streaming=bus.text("streaming", "dense", choices=STREAMING),
        compensation=bus.text("compensation", "lag", choices=COMPENSATIONS),
        joints=joints,
        arms=arms,
        character_shoulder_mm=retarget.number("character_shoulder_mm", "mm", 180.0, low=0, high=1000),
        workspace_scale=retarget.number("workspace_scale", "", 0.0, low=0, high=10),
        load=_load(_Section(top.get("physics", {}), "physics", set(RigLoad.__dataclass_fields__))),
    )


def _load(table: _Section) -> RigLoad:
    """The [physics] table: every key optional, each a finite number in its range."""
    default = RigLoad()
    upper_arm = table.get("upper_arm_kg", None)
    return RigLoad(
        upper_arm_kg=None if upper_arm is None else table.number("upper_arm_kg", "kg", low=0, high=20),
        forearm_kg=table.number("forearm_kg", "kg", default.forearm_kg, low=0, high=20),
        payload_kg=table.number("payload_kg", "kg", default.payload_kg, low=0, high=20),
        torso_kg=table.number("torso_kg", "kg", default.torso_kg, low=0.01, high=200),
        waist_to_shoulders_mm=table.number("waist_to_shoulders_mm", "mm", default.waist_to_shoulders_mm,
                                           low=0, high=2000),
        head_kg=table.number("head_kg", "kg", default.head_kg, low=0, high=20),
        head_com_mm=table.number("head_com_mm", "mm", default.head_com_mm, low=-500, high=500),
        friction=table.number("friction", "", default.friction, low=0, high=0.5),
    )


_JOINT_KEYS = {"name", "role", "id", "model", "zero_tick", "direction", "min_deg", "max_deg", "max_velocity_dps",
               "max_acceleration_dps2", "rest_deg", "tracking_lag_ms", "friction_offset_deg"}


def _joint(data: Any, index: int) -> Joint:
    where = f"joints[{index}]"
    if isinstance(data, dict) and isinstance(data.get("name"), str):
        where += f" ({data['name']!r})"
    j = _Section(data, where, _JOINT_KEYS)
    model_name = j.text("model")
    if model_name not in MODELS:
        raise RigError(f"{where}.model: unknown servo model {model_name!r} (known: {', '.join(MODELS)})")
    model = MODELS[model_name]
    direction = int(j.number("direction", "", 1, integer=True))
    if direction not in (1, -1):
        raise RigError(f"{where}.direction: must be 1 or -1 (got {direction})")
    name = j.text("name")
    if not JOINT_NAME.fullmatch(name):
        raise RigError(f"{where}.name: {name!r} must be 1–{MAX_NAME_CHARS} letters, digits, '_', '-' or '.', "
                       "starting with a letter or digit")
    joint = Joint(
        name=name,
        role=j.text("role", choices=ROLES),
        servo_id=int(j.number("id", "", integer=True, low=0, high=MAX_ID)),
        model=model,
        zero_tick=int(j.number("zero_tick", "ticks", integer=True, low=model.tick_min, high=model.tick_max)),
        direction=direction,
        min_deg=j.number("min_deg", "deg", low=-360, high=360),
        max_deg=j.number("max_deg", "deg", low=-360, high=360),
        max_velocity_dps=j.number("max_velocity_dps", "deg/s", low=1e-3, high=model.no_load_dps),
        max_acceleration_dps2=j.number("max_acceleration_dps2", "deg/s²", low=1e-3, high=1e6),
        rest_deg=j.number("rest_deg", "deg", 0.0, low=-360, high=360),
        tracking_lag_ms=j.number("tracking_lag_ms", "ms", 0.0, low=0, high=500),
        friction_offset_deg=j.number("friction_offset_deg", "deg", 0.0, low=0, high=10),
    )
    if not joint.min_deg < joint.max_deg:
        raise RigError(f"{where}: min_deg {joint.min_deg:g} must be below max_deg {joint.max_deg:g}")
    for key, deg in (("min_deg", joint.min_deg), ("max_deg", joint.max_deg)):
        tick = joint.zero_tick + direction * degrees_to_ticks(deg)
        if not model.tick_min <= tick <= model.tick_max:
            raise RigError(f"{where}.{key}: {deg:g} deg is tick {tick:.0f}, outside {model.name}'s range "
                           f"{model.tick_min}–{model.tick_max} (zero_tick {joint.zero_tick})")
    ramp_s = ramp_duration_s(joint.max_velocity_dps, joint.max_deg - joint.min_deg)
    if ramp_s > MAX_RAMP_S:
        raise RigError(f"{where}.max_velocity_dps: {joint.max_velocity_dps:g} deg/s makes a ramp across the joint's "
                       f"range take {ramp_s:.0f} s (at most {MAX_RAMP_S:g} s): raise it")
    if not joint.min_deg <= joint.rest_deg <= joint.max_deg:
        raise RigError(f"{where}.rest_deg: {joint.rest_deg:g} deg is outside its limits "
                       f"{joint.min_deg:g}…{joint.max_deg:g}")
    return joint


def _check_bus_capacity(servos: int, baud: int, control_hz: float) -> None:
    """A frame (goal write + position read) must fit in MAX_WIRE_SHARE of the control period."""
    wire_s, period_s = frame_wire_s(servos, baud), 1.0 / control_hz
    if wire_s > MAX_WIRE_SHARE * period_s:
        highest = MAX_WIRE_SHARE / wire_s
        fix = (f"lower control_hz to {math.floor(highest)} or less, or raise the baud rate"
               if highest >= MIN_CONTROL_HZ else "raise the baud rate (1000000 is the servos' usual)")
        raise RigError(f"bus.control_hz: {control_hz:g} Hz needs {wire_s * 1000:.1f} ms of wire time per frame for "
                       f"{servos} servos at {baud} baud (a goal write and a position read), more than half of "
                       f"its {period_s * 1000:.1f} ms period: {fix}")


def _check_joint_set(joints: tuple[Joint, ...], arms: dict[str, Arm]) -> None:
    for attr, label in (("servo_id", "servo ID"), ("name", "joint name"), ("role", "role")):
        seen: dict[Any, str] = {}
        for j in joints:
            value = getattr(j, attr)
            if value in seen:
                raise RigError(f"joints: {label} {value!r} is used by both {seen[value]!r} and {j.name!r}")
            seen[value] = j.name
    roles = {j.role for j in joints}
    for side in SIDES:
        present = [f"{side}_{p}" for p in ARM_ROLES if f"{side}_{p}" in roles]
        if present and len(present) < len(ARM_ROLES):
            missing = [f"{side}_{p}" for p in ARM_ROLES if f"{side}_{p}" not in roles]
            raise RigError(f"joints: the {side} arm is missing {', '.join(missing)}")
        if present and side not in arms:
            raise RigError(f"arms.{side}: missing (the {side} arm's joints need its shoulder and link lengths)")
        if not present and side in arms:
            raise RigError(f"arms.{side}: the rig has no {side} arm joints")

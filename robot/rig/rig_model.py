"""The rig as a physical model: its links with mass and inertia, its joints, as MJCF (MuJoCo) or URDF (ROS).

`rig_bodies(rig)` is the one description both formats are written from: the robot's body frame (x to its
left, y up, z forward: robot/rig/kinematics.py) turned so that y is the viewers' up axis z; the waist joints
`waist_to_shoulders_mm` below the shoulder line, a torso, each arm as shoulder pitch → shoulder roll →
upper arm → elbow → forearm with a payload at the wrist, and the head on its pitch axis. Joint signs follow
robot/rig/kinematics.py, so a joint angle in either file is the rig's joint angle. Masses come from the rig
file's `[physics]` table (`RigLoad`), defaulting to the servos' own masses and light brackets; each joint
carries its servo's rotor inertia (`armature`) and gear friction (robot/dynamixel/motor.py).
Units: metres, kilograms, radians.
"""

from __future__ import annotations

import math
import os
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np
from midi_dancer.errors import MidiDancerError

from ..dynamixel.motor import DRIVES, Motor
from .rigs import SIDES, Joint, Rig, RigLoad

BRACKET_KG = 0.025  # a servo's bracket and horn (the default upper arm: the elbow servo + this)
UPPER_ARM_COM = 0.6  # the upper arm's centre of mass, as a share of its length from the shoulder
UP = (0.70710678, 0.70710678, 0.0, 0.0)  # quaternion (w, x, y, z): the body frame's y onto z
DYNAMICS_BLOCK = 16_384  # samples of a trajectory whose dynamics are worked out at a time (a few MB)
Vec = tuple[float, float, float]


@dataclass(frozen=True)
class JointSpec:
    joint: Joint
    axis: Vec
    armature: float  # kg·m²
    friction: float  # N·m


@dataclass
class Body:
    """A rigid link: where it sits in its parent (m), the joints that move it, its mass and shape."""

    name: str
    pos: Vec
    joints: list[JointSpec]
    mass: float
    com: Vec
    inertia: Vec  # diagonal about the centre of mass, kg·m²
    capsules: list[tuple[Vec, Vec, float]] = field(default_factory=list)  # from, to, radius (m): its shape
    children: list[Body] = field(default_factory=list)


class PhysicsError(MidiDancerError):
    """The physical model cannot be used (MuJoCo missing, or a model it refuses)."""


def require_physics(what: str = "the physical twin (--physics)"):
    """The mujoco module, or a PhysicsError saying that `what` needs it and how to get it (checked before
    the work starts). MuJoCo's warnings become the program's own warning lines, once each (by default it
    writes them to MUJOCO_LOG.TXT in the working directory)."""
    os.environ.setdefault("MUJOCO_GL", "egl")  # pictures offscreen (robot/media/render.py): read when mujoco loads
    try:
        import mujoco
    except ImportError:
        raise PhysicsError(f"{what} needs MuJoCo: pip install mujoco (or pip install 'midi-dancer[physics]')") from None
    mujoco.set_mju_user_warning(_warn_once)
    return mujoco


_warned: set[str] = set()


def _warn_once(message: str) -> None:
    """A MuJoCo warning on stderr, the first time it is given (its "Time = …" tail left out)."""
    text = message.split(" Time = ")[0].strip()
    if text not in _warned:
        _warned.add(text)
        print(f"midi-dancer: warning: MuJoCo: {text}", file=sys.stderr)


def _rod(mass: float, length: float) -> Vec:
    """Diagonal inertia of a thin rod along y about its centre (a floor on every axis for the engines)."""
    across = max(mass * length * length / 12.0, 1e-7)
    return across, max(across * 0.05, 1e-7), across


def _spec(joint: Joint | None, axis: Vec, friction: float) -> list[JointSpec]:
    if joint is None:
        return []
    motor = Motor(DRIVES[joint.model.name], friction)
    return [JointSpec(joint, axis, motor.armature_kg_m2, motor.friction_nm)]


def rig_bodies(rig: Rig) -> Body:
    """The torso (the root body, on its waist joints) with the arms and the head below it."""
    load, f = rig.load, rig.load.friction
    waist = load.waist_to_shoulders_mm / 1000.0
    torso = Body("torso", (0.0, 0.0, 0.0), _spec(rig.joint("waist_yaw"), (0, 1, 0), f)
                 + _spec(rig.joint("waist_roll"), (0, 0, 1), f), load.torso_kg, (0.0, waist / 2, 0.0),
                 _rod(load.torso_kg, max(waist, 0.05)), [((0.0, 0.0, 0.0), (0.0, waist, 0.0), 0.02)])
    for side in SIDES:
        arm = rig.arms.get(side)
        if arm is None:
            continue
        sx, sy, sz = (v / 1000.0 for v in arm.shoulder_mm)
        l1, l2 = arm.upper_arm_mm / 1000.0, arm.forearm_mm / 1000.0
        pitch, roll, elbow = (rig.joint(f"{side}_{part}") for part in ("shoulder_pitch", "shoulder_roll", "elbow"))
        sign = -1.0 if side == "right" else 1.0
        upper_kg = upper_arm_kg(load, elbow)
        fore_kg = load.forearm_kg + load.payload_kg
        fore_com = (load.forearm_kg * l2 / 2 + load.payload_kg * l2) / fore_kg if fore_kg > 0 else l2 / 2
        forearm = Body(f"{side}_forearm", (0.0, -l1, 0.0), _spec(elbow, (-1, 0, 0), f), fore_kg,
                       (0.0, -fore_com, 0.0), _rod(fore_kg, l2), [((0.0, 0.0, 0.0), (0.0, -l2, 0.0), 0.012)])
        upper = Body(f"{side}_upper_arm", (0.0, 0.0, 0.0), _spec(roll, (0, 0, sign), f), upper_kg,
                     (0.0, -UPPER_ARM_COM * l1, 0.0), _rod(upper_kg, l1), [((0.0, 0.0, 0.0), (0.0, -l1, 0.0), 0.015)],
                     [forearm])
        torso.capsules.append(((0.0, waist, 0.0), (sx, waist + sy, sz), 0.012))  # the shoulder bar
        torso.children.append(Body(f"{side}_shoulder", (sx, waist + sy, sz), _spec(pitch, (-1, 0, 0), f), 1e-3,
                                   (0.0, 0.0, 0.0), (1e-7, 1e-7, 1e-7), [], [upper]))
    head = rig.joint("head_pitch")
    if head is not None or load.head_kg > 0:
        com = load.head_com_mm / 1000.0
        torso.children.append(Body("head", (0.0, waist, 0.0), _spec(head, (1, 0, 0), f), load.head_kg,
                                   (0.0, com, 0.0), _rod(load.head_kg, 0.08),
                                   [((0.0, 0.02, 0.0), (0.0, max(com, 0.04), 0.0), 0.035)]))
    return torso


def upper_arm_kg(load: RigLoad, elbow: Joint | None) -> float:
    """An upper arm's mass (kg): the rig file's, or by default its elbow servo's and a bracket's."""
    if load.upper_arm_kg is not None:
        return load.upper_arm_kg
    return DRIVES[elbow.model.name].mass_kg + BRACKET_KG if elbow is not None else BRACKET_KG


def _num(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def rig_mjcf(rig: Rig, timestep_s: float = 0.0005) -> str:
    """The rig as an MJCF document (MuJoCo; `python -m mujoco.viewer --mjcf FILE` shows it)."""
    lines = [f"<mujoco model={quoteattr(rig.name)}>", '<compiler angle="radian"/>',
             f'<option timestep="{timestep_s:.6g}" integrator="implicitfast" gravity="0 0 -9.81"/>',
             "<worldbody>",
             f'<body name="base" pos="0 0 {rig.load.waist_to_shoulders_mm / 1000.0:.6g}" quat="{_num(*UP)}">']

    def body(b: Body) -> None:
        lines.append(f"<body name={quoteattr(b.name)} pos=\"{_num(*b.pos)}\">")
        for j in b.joints:
            lines.append(f'<joint name={quoteattr(j.joint.name)} type="hinge" axis="{_num(*j.axis)}" '
                         f'armature="{j.armature:.6g}" frictionloss="{j.friction:.6g}"/>')
        lines.append(f'<inertial pos="{_num(*b.com)}" mass="{max(b.mass, 1e-6):.6g}" '
                     f'diaginertia="{_num(*b.inertia)}"/>')
        for start, end, radius in b.capsules:
            lines.append(f'<geom type="capsule" fromto="{_num(*start, *end)}" size="{radius:.6g}" mass="0" '
                         'contype="0" conaffinity="0"/>')
        for child in b.children:
            body(child)
        lines.append("</body>")

    body(rig_bodies(rig))
    lines += ["</body>", "</worldbody>", "</mujoco>"]
    return "\n".join(lines)


def _urdf_cylinder(start: Vec, end: Vec, radius: float) -> str:
    """A URDF <visual> cylinder from `start` to `end` (URDF cylinders lie along their own z axis)."""
    direction = np.subtract(end, start)
    length = float(np.linalg.norm(direction))
    middle = np.add(start, end) / 2
    x, y, z = direction / max(length, 1e-12)
    roll, pitch = math.atan2(-y, math.hypot(x, z)), math.atan2(x, z)  # R_y(pitch)·R_x(roll) turns z onto it
    return (f'<visual><origin xyz="{_num(*middle)}" rpy="{roll:.6g} {pitch:.6g} 0"/><geometry>'
            f'<cylinder radius="{radius:.6g}" length="{max(length, 1e-3):.6g}"/></geometry></visual>')


def rig_urdf(rig: Rig) -> str:
    """The rig as a URDF document (ROS: RViz, MoveIt; joint limits, effort and velocity from the rig file
    and the servos' datasheets)."""
    lines = ['<?xml version="1.0"?>', f"<robot name={quoteattr(rig.name)}>", '<link name="base"/>']

    def link(b: Body, parent: str, origin: Vec, rpy: Vec) -> None:
        # A body with two joints (waist yaw and roll) becomes a chain through a massless link.
        chain = b.joints or [None]
        for n, spec in enumerate(chain):
            name = b.name if n == len(chain) - 1 else f"{b.name}_{spec.joint.name}_link"
            if spec is None:
                lines.append(f'<joint name="{b.name}_fixed" type="fixed"><parent link={quoteattr(parent)}/>'
                             f'<child link={quoteattr(name)}/><origin xyz="{_num(*origin)}" '
                             f'rpy="{_num(*rpy)}"/></joint>')
            else:
                j, drive = spec.joint, DRIVES[spec.joint.model.name]
                low, high = j.limits_rad
                lines.append(
                    f'<joint name={quoteattr(j.name)} type="revolute"><parent link={quoteattr(parent)}/>'
                    f'<child link={quoteattr(name)}/><origin xyz="{_num(*origin)}" rpy="{_num(*rpy)}"/>'
                    f'<axis xyz="{_num(*spec.axis)}"/><limit lower="{low:.6g}" upper="{high:.6g}" '
                    f'effort="{drive.stall_torque_nm:.6g}" velocity="{math.radians(j.max_velocity_dps):.6g}"/>'
                    f'<dynamics friction="{spec.friction:.6g}"/></joint>')
            if name != b.name:  # a link between two joints: next to nothing (engines refuse a moving massless one)
                lines.append(f'<link name={quoteattr(name)}><inertial><mass value="1e-6"/>'
                             '<inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial></link>')
            parent, origin, rpy = name, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        ixx, iyy, izz = b.inertia
        visual = "".join(_urdf_cylinder(*capsule) for capsule in b.capsules)
        lines.append(f"<link name={quoteattr(b.name)}><inertial><origin xyz=\"{_num(*b.com)}\"/>"
                     f'<mass value="{max(b.mass, 1e-6):.6g}"/><inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" '
                     f'iyz="0" izz="{izz:.6g}"/></inertial>{visual}</link>')
        for child in b.children:
            link(child, b.name, child.pos, (0.0, 0.0, 0.0))

    link(rig_bodies(rig), "base", (0.0, 0.0, rig.load.waist_to_shoulders_mm / 1000.0), (math.pi / 2, 0.0, 0.0))
    lines.append("</robot>")
    return "\n".join(lines)


class _InverseModel:
    """The rig's links on MuJoCo for inverse dynamics (built once; frictionless: callers add the gears')."""

    def __init__(self, rig: Rig) -> None:
        self._mj = require_physics()
        self.model = self._mj.MjModel.from_xml_string(rig_mjcf(rig))
        self.model.dof_frictionloss[:] = 0.0
        self.data = self._mj.MjData(self.model)
        self.qadr = np.array([self.model.joint(j.name).qposadr[0] for j in rig.joints])
        self.dadr = np.array([self.model.joint(j.name).dofadr[0] for j in rig.joints])
        self.lock = threading.Lock()  # one MjData (shared by every caller of `_links`): one at a time

    def torques(self, q: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
        """(k, joints) N·m for poses `q` (k, joints, rad) moving at `velocity` with `acceleration`."""
        data, torque = self.data, np.empty_like(q)
        with self.lock:
            for k in range(len(q)):
                data.qpos[self.qadr], data.qvel[self.dadr], data.qacc[self.dadr] = q[k], velocity[k], acceleration[k]
                self._mj.mj_inverse(self.model, data)
                torque[k] = data.qfrc_inverse[self.dadr]
        return torque


def inverse_dynamics(rig: Rig, times_s: np.ndarray, angles_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(torque, velocity), each (k, joints) in rig joint order: the torque (N·m) each joint needs to follow
    `angles_rad` (k, joints; radians at `times_s`) — the rig's links (inertia, coupling, gravity) and the
    rotors' inertia, without the gears' friction (callers add it as they need) — and the joints' speed
    (rad/s). Needs MuJoCo and at least two samples."""
    q = np.asarray(angles_rad, dtype=np.float64)
    velocity = np.gradient(q, times_s, axis=0)
    return _links(rig).torques(q, velocity, np.gradient(velocity, times_s, axis=0)), velocity


_LINKS: dict[int, tuple[Rig, _InverseModel]] = {}


def _links(rig: Rig) -> _InverseModel:
    """The rig's inverse model, built once per rig (a retarget's torque check and report, and live replans
    ten times a second, all ask for it)."""
    cached = _LINKS.get(id(rig))
    if cached is None or cached[0] is not rig:
        cached = _LINKS[id(rig)] = (rig, _InverseModel(rig))
    return cached[1]


def gear_friction_nm(rig: Rig) -> np.ndarray:
    """Each joint's gear friction (N·m, rig joint order) at the output shaft."""
    return np.array([Motor(DRIVES[j.model.name], rig.load.friction).friction_nm for j in rig.joints])


def overload_check(rig: Rig, times_s: np.ndarray, budget: float) -> Callable[[np.ndarray], np.ndarray]:
    """For the feasibility pass: a function of a trajectory (joints, k; rad at `times_s`, rig joint order)
    giving where (joints, k, bool) a joint needs more than `budget` × its stall torque — and could need
    less by moving less: where holding the pose still (gravity and friction only) is within the budget.
    Needs MuJoCo (raises PhysicsError). `low`, `high` (joints,): the trajectory clipped to them first.
    """
    links = _links(rig)
    stall = np.array([DRIVES[j.model.name].stall_torque_nm for j in rig.joints])
    allowed = budget * stall - gear_friction_nm(rig)

    def overloaded_block(q: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
        moving = links.torques(q, velocity, acceleration)
        rest = np.zeros_like(q)
        holding = links.torques(q, rest, rest)
        return (np.abs(moving) > allowed) & (np.abs(holding) <= allowed)

    def overloaded(angles_rad: np.ndarray, low: np.ndarray | None = None, high: np.ndarray | None = None,
                   changed: list[tuple[int, int]] | None = None, last: np.ndarray | None = None) -> np.ndarray:
        q = np.asarray(angles_rad, dtype=np.float64).T  # (a view: the path itself is never copied whole)
        if changed is None or last is None:
            out, spans = np.empty(q.shape, dtype=bool), [(0, len(q))]
        else:  # `last` (joints, k) for the path before only the `changed` samples moved: the rest stands
            out, spans = last.T, _widened(changed, len(q))
        for begin, end in spans:
            for first, stop, motion in _in_blocks(times_s, q, low, high, begin, end):
                out[first:stop] = overloaded_block(*motion)
        return out.T

    return overloaded


def _widened(changed: list[tuple[int, int]], k: int) -> list[tuple[int, int]]:
    """The sample ranges [begin, end) whose velocity or acceleration the `changed` spans (first, last
    inclusive) touch — np.gradient twice reaches two samples either side — merged where they overlap."""
    merged: list[tuple[int, int]] = []
    for first, last in sorted(changed):
        begin, end = max(first - 2, 0), min(last + 3, k)
        if merged and begin <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], end))
        else:
            merged.append((begin, end))
    return merged


def _in_blocks(times_s: np.ndarray, q: np.ndarray, low: np.ndarray | None = None, high: np.ndarray | None = None,
               begin: int = 0, end: int | None = None) -> Iterator[tuple[int, int, tuple[np.ndarray, ...]]]:
    """(first, stop, (q, velocity, acceleration)) for q (k, joints; rad at `times_s`), DYNAMICS_BLOCK samples
    at a time: each block's velocity and acceleration (np.gradient twice) are worked out with two samples
    more on either side, so they are those of the whole trajectory — the same results as one pass, a few
    MB at a time instead of several arrays of the whole (hours of song: hundreds of MB). With `low` and
    `high`, each block is clipped to them first (as clipping the whole would). Only samples [begin, end)
    when given (their motion still that of the whole trajectory)."""
    k = len(q)
    end = k if end is None else end
    for first in range(begin, end, DYNAMICS_BLOCK):
        stop = min(first + DYNAMICS_BLOCK, end)
        lo, hi = max(first - 2, 0), min(stop + 2, k)
        block = q[lo:hi] if low is None else np.clip(q[lo:hi], low, high)
        velocity = np.gradient(block, times_s[lo:hi], axis=0)
        acceleration = np.gradient(velocity, times_s[lo:hi], axis=0)
        inside = slice(first - lo, stop - lo)
        yield first, stop, (block[inside], velocity[inside], acceleration[inside])


def torque_demand_nm(rig: Rig, times_s: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
    """Each joint's peak torque (N·m, rig joint order) a trajectory asks of its servo: `inverse_dynamics`
    plus the gears' friction. `angles_rad` is (k, joints) in rig joint order, sampled at `times_s`."""
    q = np.asarray(angles_rad, dtype=np.float64)
    if len(q) < 3:
        return np.zeros(q.shape[1])
    links = _links(rig)
    peak = np.zeros(q.shape[1])
    for _, _, motion in _in_blocks(times_s, q):
        peak = np.maximum(peak, np.abs(links.torques(*motion)).max(axis=0))
    return peak + gear_friction_nm(rig)

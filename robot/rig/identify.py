"""The rig's load identified from how its joints trail moving goals: the `[physics]` table's `friction`
and `payload_kg` under which `model` compensation's prediction matches the robot.

`calibrate --latency` streams ramps of goals to each joint in turn (robot/bus/latency.py) and keeps
each ramp's steady part as a `Sweep`. In steady motion a shaft trails the goal its servo is tracking
(the one written `delay_s` earlier: the bus's latency and dense streaming's one-period profile) by the
error at which its P control gives the torque the motion needs — what `feedforward.model_offsets_rad`
predicts from the rig's physics. That prediction is affine in the gears' friction (a share of each
servo's stall torque) and in the payload's mass (inverse dynamics is linear in a body's mass), so three
predictions give it exactly, and least squares over every sweep's samples the two values, within the
rig file's bounds. The fit says how well the file's values and the fitted ones explain the sweeps (RMS
of measured − predicted error, degrees): a robot the model cannot explain keeps `lag`.
Angles in radians, times in seconds; needs MuJoCo (the rig's inverse dynamics).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .feedforward import model_offsets_rad
from .rigs import Rig

FRICTION_BOUNDS = (0.0, 0.5)  # the rig file's own bounds for [physics] friction
PAYLOAD_BOUNDS_KG = (0.0, 20.0)  # ... and payload_kg
MODEL_EXPLAINS_DEG = 0.5  # fitted, the model explains the sweeps within this RMS: `model` compensation fits
STEADY_AFTER_S = 0.4  # a ramp's samples this long after its start: the shaft's error has converged (its
#                       time constant is the joint's lag, ~55 ms on an XL430; before 0.4 s it still grows)
MIN_SAMPLES = 8  # a sweep with fewer steady samples (a fast, short ramp) is left out
_FRICTION_STEP, _PAYLOAD_STEP_KG = 0.05, 0.1  # the steps the prediction's slopes are taken over


@dataclass(frozen=True)
class Sweep:
    """One ramp of goals, out or back, on one joint in steady motion: the joint's index (rig joint
    order), every joint's held angle (J,), and per sample the read's time (s from the ramp's start) and
    the shaft's angle; the goal written at time t is `origin_rad + speed_rad_s · t` (joint sense)."""

    joint: int
    pose_rad: np.ndarray
    t_s: np.ndarray
    shaft_rad: np.ndarray
    origin_rad: float
    speed_rad_s: float


@dataclass(frozen=True)
class LoadFit:
    """The fitted `friction` and `payload_kg`, and how well the rig file's values and these explain the
    sweeps: RMS (deg) of the measured minus the predicted following error over `samples` samples."""

    friction: float
    payload_kg: float
    rms_before_deg: float
    rms_after_deg: float
    samples: int

    @property
    def explains(self) -> bool:
        """The fitted model explains the robot well enough for `model` compensation."""
        return self.rms_after_deg <= MODEL_EXPLAINS_DEG


def _measured_and_path(sweep: Sweep, delay_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The measured following error (n,) — the goal being tracked minus the shaft — and the smooth path
    (n, J) the moving joint followed: the tracked goal less its median error, the others held."""
    tracked = sweep.origin_rad + sweep.speed_rad_s * (sweep.t_s - delay_s)
    error = tracked - sweep.shaft_rad
    path = np.tile(sweep.pose_rad, (len(sweep.t_s), 1))
    path[:, sweep.joint] = tracked - np.median(error)
    return error, path


def _steady(sweep: Sweep) -> Sweep:
    """The sweep's samples from STEADY_AFTER_S on."""
    keep = sweep.t_s >= STEADY_AFTER_S
    return dataclasses.replace(sweep, t_s=sweep.t_s[keep], shaft_rad=sweep.shaft_rad[keep])


def with_load(rig: Rig, friction: float, payload_kg: float) -> Rig:
    """The rig with this `[physics]` friction and payload (kg)."""
    return dataclasses.replace(rig, load=dataclasses.replace(rig.load, friction=friction, payload_kg=payload_kg))


def _predicted(rig: Rig, sweeps: list[Sweep], paths: list[np.ndarray]) -> np.ndarray:
    """The model's following error of each sweep's moving joint, all sweeps' samples end to end."""
    return np.concatenate([model_offsets_rad(rig, s.t_s, path)[:, s.joint] for s, path in zip(sweeps, paths,
                                                                                               strict=True)])


def fit_load(rig: Rig, sweeps: list[Sweep], delay_s: float) -> LoadFit:
    """The `friction` and `payload_kg` that best explain `sweeps` (module docstring); `delay_s`: how long
    after its write a goal is what the servo tracks (latency + one control period)."""
    usable = [steady for s in sweeps if len((steady := _steady(s)).t_s) >= MIN_SAMPLES]
    if not usable:
        raise ValueError(f"no ramp long enough to fit the rig's load (each needs {MIN_SAMPLES} samples "
                         f"{STEADY_AFTER_S:g} s or more after its start)")
    measured, paths = [], []
    for sweep in usable:
        error, path = _measured_and_path(sweep, delay_s)
        measured.append(error)
        paths.append(path)
    e = np.concatenate(measured)
    f0, p0 = rig.load.friction, rig.load.payload_kg
    base = _predicted(rig, usable, paths)
    slopes = np.stack([(_predicted(with_load(rig, f0 + _FRICTION_STEP, p0), usable, paths) - base) / _FRICTION_STEP,
                       (_predicted(with_load(rig, f0, p0 + _PAYLOAD_STEP_KG), usable, paths) - base)
                       / _PAYLOAD_STEP_KG], axis=1)
    delta, *_ = np.linalg.lstsq(slopes, e - base, rcond=None)
    friction = float(np.clip(f0 + delta[0], *FRICTION_BOUNDS))
    payload = float(np.clip(p0 + delta[1], *PAYLOAD_BOUNDS_KG))
    if payload != p0 + delta[1] or friction != f0 + delta[0]:  # at a bound: the other one refitted alone
        friction, payload = _refit_at_bound(slopes, e - base, f0, p0, friction, payload)
    after = _predicted(with_load(rig, friction, payload), usable, paths)

    def rms_deg(residual: np.ndarray) -> float:
        return round(math.degrees(float(np.sqrt(np.mean(residual ** 2)))), 3)

    return LoadFit(round(friction, 4), round(payload, 3), rms_deg(e - base), rms_deg(e - after), len(e))


def _refit_at_bound(slopes: np.ndarray, residual: np.ndarray, f0: float, p0: float, friction: float,
                    payload: float) -> tuple[float, float]:
    """With one value held at its bound, the other's least-squares value (within its own bounds)."""
    if payload in PAYLOAD_BOUNDS_KG:
        rest = residual - slopes[:, 1] * (payload - p0)
        friction = float(np.clip(f0 + np.dot(slopes[:, 0], rest) / np.dot(slopes[:, 0], slopes[:, 0]),
                                 *FRICTION_BOUNDS))
    else:
        rest = residual - slopes[:, 0] * (friction - f0)
        payload = float(np.clip(p0 + np.dot(slopes[:, 1], rest) / max(np.dot(slopes[:, 1], slopes[:, 1]), 1e-12),
                                *PAYLOAD_BOUNDS_KG))
    return friction, payload

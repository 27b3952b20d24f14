"""`check --motion`: whether the rig file's compensation still describes the robot — the ramps
`calibrate --latency` streams (robot/bus/latency.py), measured and compared with what the file says,
nothing written.

- `model` compensation: the model's predicted following error with the file's `[physics]` load
  against the ramps' (robot/rig/identify.py `fit_load`: its RMS with the file's values). Beyond
  `MODEL_EXPLAINS_DEG` the model and the robot disagree — something bolted on or taken off the arms,
  worn gears, a weaker supply — and the load that would explain it is named.
- `lag` compensation: each joint's trail beyond the latency and one control period against its
  `tracking_lag_ms` (beyond `LAG_DISAGREES_MS`) and its friction against `friction_offset_deg` (beyond
  `FRICTION_DISAGREES_DEG`); nothing measured yet is said once.
Times in ms, angles in degrees.
"""

from __future__ import annotations

from ..rig.feedforward import model_available
from ..rig.identify import MODEL_EXPLAINS_DEG, fit_load
from .check import Finding, calibrate_advice
from .driver import DynamixelBus
from .latency import TrackingLag, lag_beyond, measure_tracking_lag, tracked_delay_s

LAG_DISAGREES_MS = 15.0  # a joint trailing this much more or less than its tracking_lag_ms
FRICTION_DISAGREES_DEG = 0.5  # ... or with this much more or less friction than its friction_offset_deg


def tracking_findings(bus: DynamixelBus) -> list[Finding]:
    """Moves each joint through calibrate's ramps (from its present pose, inside its limits; torque off
    at the end) and says whether the rig file's compensation describes what they showed."""
    rig = bus.rig
    wants_model = rig.compensation == "model" and model_available()
    sweeps: list | None = [] if wants_model else None
    lags = measure_tracking_lag(bus, sweeps=sweeps)
    if wants_model:
        return [_model_finding(bus, sweeps or [])]
    return _lag_findings(rig, lags)


def _model_finding(bus: DynamixelBus, sweeps: list) -> Finding:
    rig = bus.rig
    try:
        fit = fit_load(rig, sweeps, tracked_delay_s(rig.latency_ms, rig.control_hz))
    except ValueError as error:
        return Finding("warning", "compensation", f"model: not checked ({error})")
    file_load = f"friction {rig.load.friction:g}, payload_kg {rig.load.payload_kg:g}"
    if fit.rms_before_deg <= MODEL_EXPLAINS_DEG:
        return Finding("ok", "compensation", f"model: the rig file's load ({file_load}) explains the robot's "
                                             f"tracking within {fit.rms_before_deg:.2f}° RMS")
    return Finding("warning", "compensation",
                   f"model: the rig file's load ({file_load}) misses the robot's tracking by "
                   f"{fit.rms_before_deg:.2f}° RMS (more than {MODEL_EXPLAINS_DEG:g}°): the robot moves like "
                   f"friction {fit.friction:g}, payload_kg {fit.payload_kg:g}, so its beats will come late or "
                   f"early — {calibrate_advice(rig)}")


def _lag_findings(rig, lags: dict[str, TrackingLag]) -> list[Finding]:
    if not any(j.tracking_lag_ms or j.friction_offset_deg for j in rig.joints):
        worst = max(lags.values(), key=lambda lag: lag.lag_ms, default=TrackingLag(0.0, 0.0))
        return [Finding("warning", "compensation", f"lag: nothing measured in the rig file, and the joints trail "
                                                   f"their goals by up to {worst.lag_ms:.0f} ms — "
                                                   f"{calibrate_advice(rig)}")]
    out = []
    for joint in rig.joints:
        lag = lags.get(joint.name)
        if lag is None:
            continue
        beyond = lag_beyond(lag.lag_ms, rig.latency_ms, rig.control_hz)
        subject = f"servo {joint.servo_id} ({joint.name})"
        said = []
        if abs(beyond - joint.tracking_lag_ms) > LAG_DISAGREES_MS:
            said.append(f"trails by {beyond:.0f} ms beyond the latency (tracking_lag_ms {joint.tracking_lag_ms:g})")
        if abs(lag.friction_deg - joint.friction_offset_deg) > FRICTION_DISAGREES_DEG:
            said.append(f"needs {lag.friction_deg:.2f}° against friction (friction_offset_deg "
                        f"{joint.friction_offset_deg:g})")
        if said:
            out.append(Finding("warning", subject, "lag: " + "; ".join(said) + f" — {calibrate_advice(rig)}"))
        else:
            out.append(Finding("ok", subject, f"lag: trails by {beyond:.0f} ms beyond the latency, as the rig file "
                                              "says"))
    return out


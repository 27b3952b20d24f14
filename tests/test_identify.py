"""The rig's load identified from ramps (robot/rig/identify.py) and written by `calibrate --latency`
(robot/bus/latency.py): on sweeps a known load produced, the fit finds that load; on sweeps the model
cannot explain it says so, and the rig file keeps its compensation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from midi_dancer.robot.bus.latency import TrackingLag, load_fit_line, write_latency
from midi_dancer.robot.rig import CALIBRATION_DIR, load_rig
from midi_dancer.robot.rig.feedforward import model_offsets_rad
from midi_dancer.robot.rig.identify import Sweep, fit_load, with_load

pytest.importorskip("mujoco")

DELAY_S = 0.021


def sweeps_of(rig, noise_deg: float = 0.0, seed: int = 0) -> list[Sweep]:
    """Ramps out and back on each arm joint, at 48 deg/s, whose shafts trail as `rig`'s model says."""
    rng = np.random.default_rng(seed)
    rest = np.array([math.radians(j.rest_deg) for j in rig.joints])
    t = np.arange(0.02, 0.84, 0.02)
    out = []
    for k in range(3):
        for speed in (math.radians(48.0), -math.radians(48.0)):
            origin = rest[k] + (0.0 if speed > 0 else math.radians(40.0))
            tracked = origin + speed * (t - DELAY_S)
            path = np.tile(rest, (len(t), 1))
            path[:, k] = tracked
            for _ in range(2):  # the path the shaft follows: the tracked goal less its own error
                error = model_offsets_rad(rig, t, path)[:, k]
                path[:, k] = tracked - np.median(error)
            shaft = tracked - error + np.radians(rng.normal(0.0, noise_deg, len(t)) if noise_deg else 0.0)
            pose = rest.copy()
            pose[k] = origin
            out.append(Sweep(k, pose, t, shaft, origin, speed))
    return out


def test_the_fit_finds_the_load_that_made_the_sweeps():
    rig = load_rig("upper-body-8")  # the file: friction 0.08, no payload
    fit = fit_load(rig, sweeps_of(with_load(rig, 0.12, 0.1)), DELAY_S)
    assert fit.friction == pytest.approx(0.12, abs=0.005) and fit.payload_kg == pytest.approx(0.1, abs=0.01), fit
    assert fit.rms_after_deg < 0.05 < fit.rms_before_deg and fit.explains


def test_sweeps_the_model_cannot_explain_keep_the_files_compensation(tmp_path):
    rig = load_rig("arm-torso-4")
    fit = fit_load(rig, sweeps_of(rig, noise_deg=1.5), DELAY_S)
    assert not fit.explains and fit.rms_after_deg > 1.0
    assert "compensation unchanged" in load_fit_line(rig, fit)
    mine = tmp_path / "mine.toml"
    mine.write_text((CALIBRATION_DIR / "arm-torso-4.toml").read_text())
    lags = {j.name: TrackingLag(30.0, 1.2) for j in rig.joints}
    written = load_rig(write_latency(mine, 2.0, lags, fit))
    assert written.compensation == "lag"  # as the file had it
    assert (written.load.friction, written.load.payload_kg) == (fit.friction, fit.payload_kg)
    good = fit_load(rig, sweeps_of(rig), DELAY_S)
    assert load_rig(write_latency(mine, 2.0, lags, good)).compensation == "model"
    assert 'compensation = "model" (written)' in load_fit_line(rig, good)

"""Tracking compensation (robot/rig/feedforward.py): on the physical twin the servos arrive on the beat."""

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from midi_dancer.planner.music import song_from_midi
from midi_dancer.robot.perform.analysis import beat_arrival
from midi_dancer.robot.rig import RigError, load_rig, rig_from_toml
from midi_dancer.robot.rig.feedforward import (
    MAX_OFFSET_DEG,
    compensated_frames,
    compensation_for,
    lag_frames,
    model_offsets_rad,
)
from midi_dancer.robot.rig.trajectory import JointTrajectory

from devtools.replay import replay_dense, tracking_figures
from tests.helpers import demo_dance

mujoco = pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def demo():
    """(rig, plan, trajectory) of the bundled song's first 12 s on upper-body-8."""
    return demo_dance(12.0)


def replayed(rig, plan, trajectory, frames, physics):
    t, angles = replay_dense(rig, trajectory.times_s, frames, physics)
    return tracking_figures(rig, trajectory, plan.beat_times, t, angles)


def test_model_compensation_brings_the_twin_onto_the_beat(demo):
    rig, plan, trajectory = demo
    plain, how = compensated_frames(rig, trajectory, profiled=False, compensate=False)
    assert how.name == "none"
    before = replayed(rig, plan, trajectory, plain, physics=True)
    model, how = compensated_frames(dataclasses.replace(rig, compensation="model"), trajectory, profiled=False)
    assert how.name == "model"
    after = replayed(rig, plan, trajectory, model, physics=True)
    assert before["fidelity_worst_deg"] > 1.5 and before["arrival_late_median_ms"] > 50  # P control trails
    assert after["fidelity_worst_deg"] < 1.0
    assert after["arrival_beats"] >= 5 and after["arrival_error_p95_ms"] <= 15.0


def test_lag_compensation_puts_the_ideal_servos_on_the_plan(demo):
    rig, plan, trajectory = demo
    # 27 ms measured (2 ms dead time, the 6 ms lag, the 20 ms per-frame profile): 7 ms beyond the profile
    lagged = dataclasses.replace(rig, joints=tuple(dataclasses.replace(j, tracking_lag_ms=7.0) for j in rig.joints))
    frames, how = compensated_frames(lagged, trajectory, profiled=False)
    assert how.name == "lag"
    figures = replayed(rig, plan, trajectory, frames, physics=False)
    assert figures["fidelity_worst_deg"] < 0.3 and figures["arrival_error_p95_ms"] <= 10.0


def test_friction_offsets_bring_lag_compensation_near_the_model_on_the_twin(demo):
    # What `calibrate --latency` measures on the twin (upper-body-8): a lag of 55 ms (33 ms beyond the
    # latency and the per-frame profile) and 1.4° of friction the P control needs an error to overcome.
    rig, plan, trajectory = demo

    def with_lag(friction_deg):
        joints = tuple(dataclasses.replace(j, tracking_lag_ms=33.0, friction_offset_deg=friction_deg)
                       for j in rig.joints)
        return dataclasses.replace(rig, joints=joints)

    lag_only, how = compensated_frames(with_lag(0.0), trajectory, profiled=False)
    assert how.name == "lag"
    with_friction, how = compensated_frames(with_lag(1.4), trajectory, profiled=False)
    assert how.name == "lag and friction"
    before = replayed(rig, plan, trajectory, lag_only, physics=True)
    after = replayed(rig, plan, trajectory, with_friction, physics=True)
    assert after["fidelity_mean_deg"] < 0.6 * before["fidelity_mean_deg"]
    assert after["fidelity_worst_deg"] < 0.9 < before["fidelity_worst_deg"]
    assert after["arrival_arrived"] > before["arrival_arrived"]  # more beats reached within 3 mm
    assert after["arrival_error_median_ms"] < 40 < before["arrival_error_median_ms"]


def test_compensated_goals_never_leave_the_limits():
    rig = load_rig("arm-torso-4")
    t = np.arange(0, 4, 0.02)
    low, high = (np.array(v) for v in zip(*(j.limits_rad for j in rig.joints), strict=True))
    # Sweeps from limit to limit and back, fast: the model asks for big offsets right at the limits.
    angles = low + (high - low) * (0.5 - 0.5 * np.cos(2 * np.pi * t[:, None] / 1.0))
    trajectory = JointTrajectory(t, tuple(j.name for j in rig.joints), angles, 50.0)
    for compensation in ("model", "lag"):
        shaped = dataclasses.replace(rig, compensation=compensation, joints=tuple(
            dataclasses.replace(j, tracking_lag_ms=80.0, friction_offset_deg=10.0) for j in rig.joints))
        frames, _ = compensated_frames(shaped, trajectory, profiled=False)
        for k, joint in enumerate(rig.joints):
            lo, hi = joint.tick_limits()
            assert lo <= frames[:, k].min() and frames[:, k].max() <= hi
    offsets = model_offsets_rad(rig, t, angles)
    assert np.abs(offsets).max() <= math.radians(MAX_OFFSET_DEG) + 1e-12


def test_lag_frames_are_the_trajectory_itself_ahead():
    t = np.arange(0, 1, 0.02)
    frames = np.stack([np.arange(len(t)) * 10, np.full(len(t), 7)], axis=1)
    led = lag_frames(t, frames, [0.04, 0.0])
    assert list(led[:3, 0]) == [20, 30, 40] and led[-1, 0] == frames[-1, 0]  # two frames ahead, held at the end
    assert (led[:, 1] == 7).all()


def test_beat_arrival_is_true_minus_planned():
    t = np.arange(0, 2, 0.001)
    planned = np.zeros((len(t), 3))
    planned[:, 0] = np.clip((t - 0.5) * 100, 0, 50)  # reaches 50 mm at 1.0 s and stays
    late = np.zeros_like(planned)
    late[:, 0] = np.clip((t - 0.52) * 100, 0, 50)  # 20 ms later
    figures = beat_arrival(t, planned, late, np.array([1.0]))
    assert figures["beats"] == 1 and figures["arrived"] == 1.0
    assert figures["late_median_ms"] == pytest.approx(20, abs=1.5)


def test_compensation_and_tracking_lag_keys_are_checked():
    base = load_rig("arm-torso-4")
    text = Path(base.source).read_text()
    with pytest.raises(RigError, match=r"bus.compensation: 'magic' is not one of lag, model"):
        rig_from_toml(text.replace('streaming = "dense"', 'streaming = "dense"\ncompensation = "magic"'), "x.toml")
    with pytest.raises(RigError, match=r"tracking_lag_ms: -5 ms is outside 0…500"):
        rig_from_toml(text.replace("rest_deg = 0.0", "rest_deg = 0.0\ntracking_lag_ms = -5", 1), "x.toml")
    with pytest.raises(RigError, match=r"friction_offset_deg: 12 deg is outside 0…10"):
        rig_from_toml(text.replace("rest_deg = 0.0", "rest_deg = 0.0\nfriction_offset_deg = 12", 1), "x.toml")


@pytest.mark.realtime
@pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need Linux or macOS")
def test_calibrate_measures_the_twins_tracking_lag(tmp_path, capsys):
    from midi_dancer.robot.cli import main
    from midi_dancer.robot.rig import CALIBRATION_DIR

    copy = tmp_path / "mine.toml"
    copy.write_text((CALIBRATION_DIR / "arm-torso-4.toml").read_text())
    assert main(["calibrate", "--latency", "--rig", str(copy), "--sim", "--physics"]) == 0
    joints = load_rig(copy).joints
    lags, friction = [j.tracking_lag_ms for j in joints], [j.friction_offset_deg for j in joints]
    # P control at the default gains trails ~42 ms, beyond the latency and the per-frame profile's 20 ms
    # (which perform leads by anyway), and the gears' friction keeps it ~1.4° behind at any speed.
    assert all(15.0 <= lag <= 70.0 for lag in lags), lags
    assert all(0.5 <= f <= 3.0 for f in friction), friction
    out = capsys.readouterr().out  # what it writes, and why (each table with its headers)
    assert "joint" in out.splitlines()[1] and "#1" in out.splitlines()[1]
    assert "latency_ms = " in out and "tracking_lag_ms (written)" in out and f"written to {copy}" in out
    rig = load_rig(copy)  # the twin is the file's own robot: its load is found as the file has it
    assert rig.load.friction == pytest.approx(0.08, abs=0.01) and rig.load.payload_kg <= 0.02, rig.load
    assert rig.compensation == "model" and 'compensation = "model" (written)' in out


def arrival_on_variant(song: str, rig_path: Path, report: Path, seed: int) -> dict:
    from midi_dancer.robot.cli import main

    assert main(["perform", song, "--rig", str(rig_path), "--sim", "--physics", "--variant", str(seed), "--no-music",
                 "--quiet", "--report", str(report)]) == 0
    return json.loads(report.read_text())["simulated"]["arrival"]


@pytest.mark.realtime
@pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need Linux or macOS")
def test_calibrate_measures_the_twins_load_on_a_robot_it_does_not_know_and_perform_then_hits_the_beat(tmp_path,
                                                                                                      capsys):
    """Variant 1 carries 143 g at each wrist and 11 % more friction than the default, which the rig file
    does not know: uncalibrated, the wrist misses the beat stops; `calibrate --latency` finds the load from
    its ramps, writes it and `model` compensation, and the same show then arrives on the beat."""
    from midi_dancer.robot.cli import main
    from midi_dancer.robot.rig import CALIBRATION_DIR
    from midi_dancer.robot.sim.variant import draw_variant

    from tests.helpers import short_song

    shipped = (CALIBRATION_DIR / "arm-torso-4.toml").read_text()
    plain, mine = tmp_path / "plain.toml", tmp_path / "mine.toml"
    plain.write_text(shipped)
    mine.write_text(shipped)
    truth = draw_variant(load_rig(mine), 1)
    assert main(["calibrate", "--latency", "--rig", str(mine), "--sim", "--physics", "--variant", "1"]) == 0
    assert "the model's load fitted to the ramps" in capsys.readouterr().out
    rig = load_rig(mine)
    assert rig.load.payload_kg == pytest.approx(truth.payload_kg, abs=0.03), rig.load
    assert rig.load.friction == pytest.approx(0.08 * truth.friction, rel=0.3), rig.load
    assert rig.compensation == "model"
    song = short_song(tmp_path)
    before = arrival_on_variant(song, plain, tmp_path / "before.json", 1)
    after = arrival_on_variant(song, mine, tmp_path / "after.json", 1)
    assert before["arrived"] <= 0.5 and before["error_median_ms"] > 100.0, before  # the file's model misses it
    # 7 of the 8 beat stops reached on the beat: the eighth is missed by the rig file's own twin with its
    # exact model too (this short, fast scale is "too fast" for arm-torso-4)
    assert after["arrived"] >= 0.85 and after["error_median_ms"] <= 15.0, after


def live_on_the_twin(rig, compensation: str, seconds: float = 10.0) -> float:
    """The demo played into the live engine (delay mode, a fake clock) on `rig` with `compensation`, its
    goals replayed on the physical twin: the worst joint's RMS (degrees) of the true shaft against the
    engine's plan (its planning state), after the first second."""
    from midi_dancer.robot.live.engine import LiveEngine, LiveOptions

    from tests.test_live import demo_schedule, drive

    engine = LiveEngine(rig, options=LiveOptions(delay_s=1.0))
    engine.start(engine.rest)
    how = compensation_for(dataclasses.replace(rig, compensation="lag" if compensation == "none" else compensation),
                           compensate=compensation != "none")
    assert engine.compensate(how) == {"lag": "lag and friction"}.get(compensation, compensation)
    times, planned, goals = drive(engine, demo_schedule(seconds), seconds)
    t, true = replay_dense(rig, times, goals, physics=True)
    shaft = np.stack([np.interp(times, t, true[:, k]) for k in range(true.shape[1])], axis=1)
    after = times >= 1.0
    return float(np.degrees(np.sqrt(np.mean((shaft[after] - planned[after]) ** 2, axis=0))).max())


def test_live_honours_the_rig_files_model_compensation_on_the_twin():
    """Live takes `compensation = "model"` from the rig file as perform does (it ignored it: it always
    used the measured lag): on the twin the shaft follows the live plan closer than with the measured lag
    and friction, and far closer than uncompensated."""
    rig = load_rig("upper-body-8")
    measured = dataclasses.replace(rig, joints=tuple(dataclasses.replace(j, tracking_lag_ms=33.0, friction_offset_deg=1.4)
                                                     for j in rig.joints))  # what calibrate measures on the twin
    none, lag, model = (live_on_the_twin(measured, how) for how in ("none", "lag", "model"))
    assert model < 0.6 * lag and model < 0.3 * none and model < 1.0, (none, lag, model)


def test_a_show_says_in_one_line_when_its_compensation_will_not_land_the_beat(monkeypatch):
    """Uncalibrated, a robot's servos trail the plan: the show says so and what to run (not on the
    simulator's ideal servos, which trail by little); `model` without MuJoCo says what it uses instead;
    a calibrated rig, or compensation turned off, says nothing."""
    from midi_dancer.planner.style import Style
    from midi_dancer.robot.rig import feedforward
    from midi_dancer.robot.show.parts import prepare_part
    from midi_dancer.robot.show.request import ShowRequest

    from tests.helpers import SCALE, conductor, make_midi, note_track

    rig = load_rig("arm-torso-4")
    said = feedforward.compensation_advice(rig)
    assert said.startswith("compensation: nothing measured") and "calibrate --latency" in said
    assert feedforward.compensation_advice(rig, ideal_servos=True) is None
    assert feedforward.compensation_advice(rig, compensate=False) is None
    calibrated = dataclasses.replace(rig, joints=tuple(dataclasses.replace(j, tracking_lag_ms=30.0) for j in rig.joints))
    assert feedforward.compensation_advice(calibrated) is None
    song = song_from_midi(make_midi(conductor(), note_track(SCALE)), "short.mid")
    notes = prepare_part(song, rig, Style(), ShowRequest(sim=True, physics=True), shared=False).notes
    assert f"{rig.name}: {said}" in notes
    assert not any("compensation:" in n for n in prepare_part(song, rig, Style(), ShowRequest(sim=True), False).notes)
    monkeypatch.setattr(feedforward, "model_available", lambda: False)
    assert feedforward.compensation_advice(dataclasses.replace(calibrated, compensation="model")) == (
        "compensation: `model` needs MuJoCo (pip install mujoco): using lag instead")


def test_profiled_commands_replayed_reach_each_goal_at_its_pieces_end(demo):
    """The offline replay of profiled streaming (devtools/replay.py, bench/profiled_keys.py) runs each
    command's own profile: the ideal servos are at every command's goal when the next command comes
    (on pieces of 0.1 s or more that end at rest: elsewhere they still trail by their 6-ms lag)."""
    from midi_dancer.robot.perform.profiled import profile_commands

    from devtools.replay import replay_profiled

    rig, plan, trajectory = demo
    frames, _ = compensated_frames(rig, trajectory, profiled=True, compensate=False)
    commands = profile_commands(trajectory.times_s, frames, plan.key_times_s)
    t, angles = replay_profiled(rig, commands, physics=False)
    ticks = np.stack([j.to_ticks(np.clip(angles[:, i], *j.limits_rad)) for i, j in enumerate(rig.joints)], axis=1)
    assert len(commands) > 10
    halfway = []
    for before, command, after in zip(commands[:-2], commands[1:-1], commands[2:], strict=True):
        at_end = ticks[int(np.searchsorted(t, after.t_s - 1e-9))]
        if after.t_s - command.t_s < 0.1 or not command.accel_ms.any():
            continue
        assert np.abs(at_end - command.goal_ticks).max() <= 6, (command.t_s, at_end - command.goal_ticks)  # 0.5°
        moving = np.abs(command.goal_ticks - before.goal_ticks) > 50
        if moving.any():  # on its way there halfway through its piece, not at once
            middle = ticks[int(np.searchsorted(t, (command.t_s + after.t_s) / 2))]
            halfway.append(np.median(np.abs(middle - command.goal_ticks)[moving]
                                     / np.abs(command.goal_ticks - before.goal_ticks)[moving]))
    assert halfway and 0.2 < np.median(halfway) < 0.8

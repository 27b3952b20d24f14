"""Retargeting: limits always hold, beats keep their times, the wrist path keeps its shape."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from midi_dancer.planner.motion import plan_motion
from midi_dancer.planner.music import melody_of, song_from_midi
from midi_dancer.planner.music.demo import demo_midi
from midi_dancer.planner.style import Style, preset
from midi_dancer.robot.cli import main
from midi_dancer.robot.rig import load_rig
from midi_dancer.robot.rig.kinematics import forward, inverse
from midi_dancer.robot.rig.retarget import retarget, rig_wrist_path, rig_wrist_targets, workspace_scale
from midi_dancer.robot.rig.trajectory import TrajectoryError, load_trajectory

from devtools.accents import accent_offsets
from devtools.melodies import random_melody

RIGS = {name: load_rig(name) for name in ("upper-body-8", "arm-torso-4")}
TOL = 1e-9


def check_within_limits(rig, trajectory) -> None:
    dt = 1.0 / rig.control_hz
    assert np.allclose(np.diff(trajectory.times_s), dt)
    by_name = {j.name: j for j in rig.joints}
    for i, name in enumerate(trajectory.names):
        joint, q = by_name[name], trajectory.angles_rad[:, i]
        low, high = joint.limits_rad
        assert q.min() >= low - TOL and q.max() <= high + TOL, name
        assert np.abs(np.diff(q)).max(initial=0) <= np.radians(joint.max_velocity_dps) * dt * (1 + 1e-9), name
        assert np.abs(np.diff(q, 2)).max(initial=0) <= np.radians(joint.max_acceleration_dps2) * dt * dt * (1 + 1e-6), name
    trajectory.to_ticks(rig)  # refuses anything outside the limits


def check_beats_on_time(rig, trajectory, plan, periods: int = 1) -> int:
    """The rig's wrist ends each beat accent's approach within `periods` control periods of the plan's."""
    offsets = accent_offsets(plan, rig, trajectory)
    assert np.all(np.abs(offsets) <= periods / rig.control_hz + 1e-9), offsets
    return len(offsets)


def test_ik_round_trip_over_the_reach():
    rng = np.random.default_rng(1)
    for arm in RIGS["upper-body-8"].arms.values():
        angles = np.column_stack([rng.uniform(-0.7, 2.3, 2000), rng.uniform(-1.2, 1.5, 2000), rng.uniform(0.05, 2.2, 2000)])
        points = forward(arm, angles)
        solved = inverse(arm, points)
        assert not solved.unreachable.any()
        assert np.abs(forward(arm, solved.angles) - points).max() < 1e-6


def test_out_of_reach_targets_go_to_the_nearest_point_and_are_counted():
    arm = RIGS["upper-body-8"].arms["right"]
    far = np.asarray(arm.shoulder_mm) + np.array([[0, 0, 1000.0], [0, -5000.0, 0]])
    solved = inverse(arm, far)
    assert solved.unreachable.all()
    reached = forward(arm, solved.angles)
    assert np.linalg.norm(reached - arm.shoulder_mm, axis=1) == pytest.approx([arm.reach_mm] * 2, rel=1e-4)


@pytest.mark.parametrize("rig_name", list(RIGS))
def test_demo_song_retargets_within_limits_and_on_the_beat(rig_name):
    rig = RIGS[rig_name]
    plan = plan_motion(melody_of(song_from_midi(demo_midi(), "demo")))
    trajectory, report = retarget(plan, rig)
    check_within_limits(rig, trajectory)
    assert set(trajectory.names) == {j.name for j in rig.joints}
    assert check_beats_on_time(rig, trajectory, plan) >= 8
    assert report.worst_speed_ratio <= 1 + 1e-9


def test_a_feasible_plan_keeps_the_wrist_path_within_a_few_mm():
    # A slow style: small sweeps, no accents; the rig never meets its limits.
    style = Style(x_available=120, y_scale=4, l1=0, l2=0, smooth=20, swing=2, nod=2)
    plan = plan_motion(melody_of(song_from_midi(demo_midi(), "demo")), style)
    rig = RIGS["upper-body-8"]
    trajectory, report = retarget(plan, rig)
    assert report.limited_samples < 0.02 * report.samples
    for side in ("right", "left"):
        scale = workspace_scale(rig, rig.arms[side], style)
        frames = plan.sample(trajectory.times_s)
        wanted = rig_wrist_targets(rig, rig.arms[side], frames.right if side == "right" else frames.left, scale)
        error = np.linalg.norm(rig_wrist_path(rig, trajectory, side) - wanted, axis=1)
        assert np.sqrt(np.mean(error**2)) < 3.0, side


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 40), bpm=st.floats(60, 200),
       preset_name=st.sampled_from(["default", "paper-a", "paper-b"]), rig_name=st.sampled_from(list(RIGS)),
       swing=st.floats(0, 45), x_available=st.floats(40, 520))
def test_random_songs_styles_and_rigs(seed, n, bpm, preset_name, rig_name, swing, x_available):
    style = preset(preset_name).replace(swing=swing, nod=swing, x_available=x_available)
    plan = plan_motion(random_melody(np.random.default_rng(seed), n, bpm=bpm), style)
    rig = RIGS[rig_name]
    trajectory, _ = retarget(plan, rig)
    check_within_limits(rig, trajectory)
    # Accent timing on random melodies is measured, not asserted (a known gap, docs/retargeting.md);
    # the demo song test above holds it to one period, and bench/retarget.py reports it on real songs.


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_trajectory_files_round_trip(tmp_path, suffix):
    rig = RIGS["arm-torso-4"]
    trajectory, _ = retarget(plan_motion(melody_of(song_from_midi(demo_midi(), "demo"))), rig)
    path = trajectory.save(tmp_path / f"t{suffix}")
    loaded = load_trajectory(path)
    assert loaded.names == trajectory.names and loaded.rate_hz == pytest.approx(trajectory.rate_hz)
    assert np.allclose(loaded.angles_rad, trajectory.angles_rad, atol=1e-8)
    assert np.array_equal(loaded.to_ticks(rig), trajectory.to_ticks(rig))


def test_bad_trajectory_file(tmp_path):
    bad = tmp_path / "x.csv"
    bad.write_text("time,a\n1,2\n")
    with pytest.raises(TrajectoryError, match="not a trajectory CSV"):
        load_trajectory(bad)


def test_retarget_command(tmp_path, capsys):
    out = tmp_path / "air.csv"
    assert main(["retarget", "--rig", "arm-torso-4", "-o", str(out), "--report"]) == 0
    text = capsys.readouterr().out
    assert "workspace scale" in text and "r_shoulder_roll" in text and out.exists()
    assert main(["retarget", "--json"]) == 0
    import json

    report = json.loads(capsys.readouterr().out)["report"]
    assert report["worst_speed_ratio"] <= 1.0 and len(report["joints"]) == 8



def test_a_lagging_stretch_is_reshaped_and_rerun_alone(monkeypatch):
    """Rerunning the exact pass over the reshaped stretches only (until it rejoins the last pass) gives the
    same trajectory, sample for sample (to rounding), as rerunning it over everything."""
    from midi_dancer.robot.rig import feasibility
    from midi_dancer.robot.rig.feasibility import Limits, limit_path, make_feasible, rerun_stretches

    def whole(x, path, limits, dt, initial_step, stretches, reshaped):
        limit_path(x, limits, dt, initial_step, out=path)

    calls = []

    def counted(*args):
        calls.append(1)
        rerun_stretches(*args)

    rng = np.random.default_rng(7)
    limits = Limits(low=np.full(3, -2.0), high=np.full(3, 2.0), speed=np.full(3, 3.0), acceleration=np.full(3, 30.0))
    for _ in range(12):
        t = np.arange(0, 6, 0.02)
        q = np.cumsum(rng.normal(0, 0.06, (3, len(t))), axis=1)  # rough, often too fast for the limits
        anchors = np.sort(rng.choice(np.arange(5, len(t) - 5), 12, replace=False))
        monkeypatch.setattr(feasibility, "rerun_stretches", counted)
        ours, _ = make_feasible(q, limits, 0.02, anchors)
        monkeypatch.setattr(feasibility, "rerun_stretches", whole)
        reference, _ = make_feasible(q, limits, 0.02, anchors)
        assert np.allclose(ours, reference, rtol=0, atol=1e-9)
    assert len(calls) >= 3  # the cases did lag and were rerun

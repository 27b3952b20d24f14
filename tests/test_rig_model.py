"""The rig as MJCF and URDF (robot/rig/rig_model.py, `midi-dancer rig export`): both describe the same robot."""

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from midi_dancer.robot.cli import main
from midi_dancer.robot.rig import load_rig, rig_from_toml
from midi_dancer.robot.rig.rig_model import rig_mjcf, rig_urdf

mujoco = pytest.importorskip("mujoco")


def with_waist_roll():
    """upper-body-8 with a waist roll joint as well (two joints on the torso)."""
    rig = load_rig("upper-body-8")
    text = Path(rig.source).read_text() + """
[[joints]]
name = "lean"
role = "waist_roll"
id = 9
model = "XL430-W250"
zero_tick = 2048
min_deg = -20.0
max_deg = 20.0
max_velocity_dps = 100.0
max_acceleration_dps2 = 1000.0
"""
    return rig_from_toml(text, "<test>")


@pytest.mark.parametrize("rig", [load_rig("upper-body-8"), load_rig("arm-torso-4"), with_waist_roll()],
                         ids=["upper-body-8", "arm-torso-4", "waist-roll"])
def test_urdf_and_mjcf_carry_the_same_weight_the_same_way(rig):
    """Loaded by MuJoCo, the two files give every joint the same gravity torque in the same poses."""
    models = [mujoco.MjModel.from_xml_string(text) for text in (rig_mjcf(rig), rig_urdf(rig))]
    assert all(sorted(m.joint(i).name for i in range(m.njnt)) == sorted(j.name for j in rig.joints) for m in models)
    assert models[0].body_mass.sum() == pytest.approx(models[1].body_mass.sum(), abs=1e-5)
    rng = np.random.default_rng(1)
    for _ in range(5):
        pose = {j.name: rng.uniform(*j.limits_rad) for j in rig.joints}
        torques = []
        for model in models:
            data = mujoco.MjData(model)
            for name, angle in pose.items():
                data.joint(name).qpos = angle
            mujoco.mj_forward(model, data)
            torques.append([float(data.qfrc_bias[model.joint(n).dofadr[0]]) for n in pose])
        assert torques[0] == pytest.approx(torques[1], abs=1e-5)  # the URDF's joint-to-joint link weighs 1 mg


def test_urdf_limits_are_the_rigs():
    rig = load_rig("upper-body-8")
    joints = {j.get("name"): j for j in ET.fromstring(rig_urdf(rig)).iter("joint") if j.get("type") == "revolute"}
    for joint in rig.joints:
        limit = joints[joint.name].find("limit")
        assert float(limit.get("lower")) == pytest.approx(math.radians(joint.min_deg), abs=1e-5)
        assert float(limit.get("upper")) == pytest.approx(math.radians(joint.max_deg), abs=1e-5)
        assert float(limit.get("effort")) == 1.4  # XL430-W250's stall torque


def test_rig_export_command(tmp_path, capsys):
    out = tmp_path / "robot.urdf"
    assert main(["rig", "export", "--rig", "arm-torso-4", "--urdf", "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out and mujoco.MjModel.from_xml_path(str(out)).njnt == 4
    assert main(["rig", "export", "--mjcf", "-o", str(tmp_path / "robot.urdf")]) == 2
    assert "must end in .xml" in capsys.readouterr().err


def test_retarget_reports_the_torque_each_joint_asks(capsys):
    """The feasibility report knows torque: a payload at the wrist raises the shoulder's share of its stall
    torque (and the elbow's), and past half of it the report warns."""
    import dataclasses

    from midi_dancer.planner.motion import plan_song
    from midi_dancer.planner.music import song_from_midi
    from midi_dancer.planner.music.demo import demo_midi
    from midi_dancer.robot.cli.retarget import format_report
    from midi_dancer.robot.rig.retarget import retarget

    plan = plan_song(song_from_midi(demo_midi(), "demo"))
    rig = load_rig("upper-body-8")
    light = {j.name: j.torque_ratio for j in retarget(plan, rig)[1].joints}
    heavy_rig = dataclasses.replace(rig, load=dataclasses.replace(rig.load, payload_kg=0.6))
    heavy_report = retarget(plan, heavy_rig)[1]
    heavy = {j.name: j.torque_ratio for j in heavy_report.joints}
    assert 0 < light["r_shoulder_pitch"] < heavy["r_shoulder_pitch"]
    assert light["r_elbow"] < heavy["r_elbow"] and light["waist"] < heavy["waist"]  # the waist turns the arms too
    assert max(heavy.values()) > 0.5 and "warning: r_shoulder" in format_report(heavy_report)
    assert "warning" not in format_report(retarget(plan, rig)[1])


def _render_or_skip(rig, t, angles, out):
    from midi_dancer.robot.media.render import RenderError, render_motion

    try:
        return render_motion(rig, t, angles, out)
    except RenderError as exc:
        if "cannot render offscreen" in str(exc):
            pytest.skip(f"no offscreen OpenGL here: {exc}")
        raise


def test_retarget_makes_a_motion_that_asks_too_much_torque_smaller_keeping_its_beats(monkeypatch):
    """Gravity eats into the acceleration budget: with a 0.6 kg payload the demo's beat accents ask the
    right shoulder for more than 80 % of its stall torque; the feasibility pass then makes those stretches
    smaller (not later) until every joint is within that budget, and the beat stops stay where they were."""
    import dataclasses

    from midi_dancer.planner.motion import plan_song
    from midi_dancer.planner.music import song_from_midi
    from midi_dancer.planner.music.demo import demo_midi
    from midi_dancer.planner.style import Style
    from midi_dancer.robot.rig import retarget as retargeting

    rig = load_rig("upper-body-8")
    heavy = dataclasses.replace(rig, load=dataclasses.replace(rig.load, payload_kg=0.6))
    plan = plan_song(song_from_midi(demo_midi(), "demo"), retargeting.style_for_rig(Style(), heavy))
    checked, report = retargeting.retarget(plan, heavy)
    monkeypatch.setattr(retargeting, "_torque_check", lambda *_: None)
    unchecked, unchecked_report = retargeting.retarget(plan, heavy)
    budget = retargeting.TORQUE_BUDGET
    assert max(j.torque_ratio for j in unchecked_report.joints) > budget  # the case is real
    assert max(j.torque_ratio for j in report.joints) <= budget
    beats = np.unique(np.clip(np.rint(plan.beat_times * rig.control_hz).astype(int), 0, len(checked.times_s) - 1))
    assert np.allclose(checked.angles_rad[beats], unchecked.angles_rad[beats], atol=1e-9)
    moved = np.abs(checked.angles_rad - unchecked.angles_rad).max(axis=0)
    assert moved.max() > np.radians(0.5)  # it did change the motion, between the beats


def test_render_draws_the_robot_moving(tmp_path):
    from PIL import Image, ImageChops

    rig = load_rig("arm-torso-4")
    t = np.linspace(0, 1.0, 51)
    angles = np.zeros((len(t), len(rig.joints)))
    angles[:, 0] = np.linspace(0, 1.2, len(t))  # the shoulder raises the arm forward
    out = tmp_path / "robot.gif"
    frames = _render_or_skip(rig, t, angles, out)
    with Image.open(out) as gif:
        assert frames == gif.n_frames == 26 and gif.info["duration"] == 40  # 1 s at 25 frames/s, exactly
        first = gif.convert("RGB")
        gif.seek(gif.n_frames - 1)
        last = gif.convert("RGB")
    assert ImageChops.difference(first, last).getbbox() is not None  # the arm moved in the picture
    assert len(np.unique(np.asarray(first).reshape(-1, 3), axis=0)) > 8  # a lit scene, not a blank frame


def test_rig_render_command_refuses_what_it_cannot_write(tmp_path, capsys):
    import shutil

    assert main(["rig", "render", "--record", str(tmp_path / "none.npz"), "-o", str(tmp_path / "x.png")]) == 2
    assert "must end in .gif or .mp4" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    assert main(["rig", "render", "--record", str(bad), "-o", str(tmp_path / "x.gif")]) == 2
    assert "not a simulator record" in capsys.readouterr().err
    if shutil.which("ffmpeg") is None:
        np.savez(tmp_path / "rec.npz", t_s=np.array([0.0, 1.0]), ids=np.array([1, 2, 3, 4]),
                 position_ticks=np.full((2, 4), 2048.0))
        assert main(["rig", "render", "--rig", "arm-torso-4", "--record", str(tmp_path / "rec.npz"),
                     "-o", str(tmp_path / "x.mp4")]) == 2
        assert "needs ffmpeg" in capsys.readouterr().err


def test_retarget_draws_the_robot_and_its_joints(tmp_path, capsys):
    from PIL import Image

    rig = load_rig("upper-body-8")
    _render_or_skip(rig, np.array([0.0, 0.04]), np.zeros((2, len(rig.joints))), tmp_path / "probe.gif")
    plot, gif = tmp_path / "joints.png", tmp_path / "robot.gif"
    assert main(["retarget", "--plot", str(plot), "--preview", str(gif), "--seconds", "1"]) == 0
    out = capsys.readouterr().out
    assert "first 1 s" in out and "upper-body-8's links, 26 frames" in out
    assert plot.read_bytes()[:4] == b"\x89PNG"
    with Image.open(gif) as picture:
        assert picture.n_frames == 26
    assert main(["retarget", "--preview", str(tmp_path / "robot.png")]) == 2


def test_the_overload_check_redone_only_where_the_path_changed_is_the_whole_check(monkeypatch):
    """After the feasibility pass's first round the torque check is redone only over the samples the
    round recomputed (and the two either side that their speed and acceleration reach): the same answer
    as the whole check, for a fraction of the inverse dynamics. Retargeting a heavy arm (the case above)
    gives the same trajectory, sample for sample, either way."""
    import dataclasses

    from midi_dancer.planner.motion import plan_song
    from midi_dancer.planner.music import song_from_midi
    from midi_dancer.planner.music.demo import demo_midi
    from midi_dancer.planner.style import Style
    from midi_dancer.robot.rig import retarget as retargeting
    from midi_dancer.robot.rig import rig_model

    rig = load_rig("upper-body-8")
    heavy = dataclasses.replace(rig, load=dataclasses.replace(rig.load, payload_kg=0.6))
    times = np.arange(0.0, 20.0, 0.02)
    rng = np.random.default_rng(3)
    path = np.cumsum(rng.normal(0.0, 0.02, (len(rig.joints), len(times))), axis=1)
    low, high = (np.array([j.limits_rad[i] for j in rig.joints]) for i in (0, 1))
    check = rig_model.overload_check(heavy, times, 0.5)
    before = check(path, low, high)
    changed = [(100, 180), (600, 601), (995, 999)]
    for first, last in changed:
        path[:, first : last + 1] *= 1.5
    again = check(path, low, high, changed, before.copy())
    whole = check(path, low, high)
    assert not np.array_equal(whole, before) and np.array_equal(again, whole)

    samples = []
    torques = rig_model._InverseModel.torques
    monkeypatch.setattr(rig_model._InverseModel, "torques",
                        lambda self, q, *rest: samples.append(len(q)) or torques(self, q, *rest))
    plan = plan_song(song_from_midi(demo_midi(), "demo"), retargeting.style_for_rig(Style(), heavy))
    redone, _ = retargeting.retarget(plan, heavy)
    checked_in_part = sum(samples)
    whole_check = rig_model.overload_check

    def every_round_whole(*args):
        full = whole_check(*args)
        return lambda path, low, high, *_: full(path, low, high)

    monkeypatch.setattr(rig_model, "overload_check", every_round_whole)
    samples.clear()
    reference, _ = retargeting.retarget(plan, heavy)
    assert np.array_equal(redone.angles_rad, reference.angles_rad)
    assert checked_in_part < 0.8 * sum(samples), (checked_in_part, sum(samples))

"""A user's first hour: the feasibility verdict, messages that say what to do, the calm preset, check's
warnings (issue 30; calibrate's printout: tests/test_feedforward.py; the stage as the README shows it is in tests/test_stage.py)."""

from __future__ import annotations

import json

import pytest
from midi_dancer.planner.style import preset
from midi_dancer.robot.cli import main
from midi_dancer.robot.rig.retarget import JointReport, RetargetReport
from midi_dancer.robot.rig.verdict import TOO_FAST_SHARE, feasibility_verdict

from tests.helpers import SCALE, conductor, make_midi, note_track, short_song


def fast_song(path):
    """Octave leaps on every eighth note at 160 BPM: faster than any servo of the default rig."""
    notes = [(48 + (24 if i % 2 else 0) + (i * 7) % 12, 0.5 * i, 0.5) for i in range(160)]
    make_midi(conductor(((0, 160),)), note_track(notes)).save(path)
    return path


def joint(name: str, visible: int, change: float) -> JointReport:
    return JointReport(name, limited_samples=visible + 5, largest_change_deg=change, visible_samples=visible,
                       demanded_speed_ratio=1.0, speed_ratio=1.0, acceleration_ratio=1.0)


def report(visible: int, *joints: JointReport) -> RetargetReport:
    return RetargetReport("r", 1000, 50.0, {}, {}, 1, joints, visible)


def test_the_verdict_names_the_share_the_joints_and_what_to_do():
    assert feasibility_verdict(report(0, joint("a", 0, 1.2))).level == "follows"
    trimmed = feasibility_verdict(report(40, joint("a", 40, 9.0), joint("b", 0, 2.0)))
    assert trimmed.level == "trimmed" and trimmed.limiting_joints == ("a",) and not trimmed.advice
    assert "4 % of the song is cut down by more than 3° (up to 9° on a)" in trimmed.line()
    many = int(1000 * TOO_FAST_SHARE) + 1
    fast = feasibility_verdict(report(many, joint("a", 30, 5.0), joint("b", many, 40.0)), "default")
    assert fast.level == "too fast" and fast.limiting_joints == ("b", "a")  # the most often first
    assert "try `--style calm`" in fast.line()
    assert "even the calm style" in feasibility_verdict(report(many, joint("b", many, 40.0)), "calm").advice


def test_a_song_too_fast_for_the_servos_gets_a_verdict_and_calm_makes_it_smaller(tmp_path, capsys):
    song = str(fast_song(tmp_path / "fast.mid"))
    verdicts = {}
    for style in ("default", "calm"):
        assert main(["retarget", song, "--style", style, "--json"]) == 0
        verdicts[style] = json.loads(capsys.readouterr().out)["verdict"]
    assert verdicts["default"]["level"] == "too fast" and "--style calm" in verdicts["default"]["advice"]
    assert verdicts["calm"]["visible_share"] < verdicts["default"]["visible_share"]
    assert verdicts["calm"]["largest_change_deg"] < verdicts["default"]["largest_change_deg"]
    assert main(["retarget", song]) == 0
    assert "feasibility: too fast for the servos" in capsys.readouterr().out


def test_the_calm_preset_is_smaller_and_slower_than_the_default():
    calm, default = preset("calm"), preset("default")
    for key in ("x_available", "y_scale", "l1", "swing", "nod"):
        assert getattr(calm, key) < getattr(default, key), key
    assert calm.min_accent_s > default.min_accent_s and calm.v > default.v


def test_check_warns_only_of_what_a_user_can_act_on_and_checks_the_dance(tmp_path, capsys):
    assert main(["check", "--sim", "--rig", "arm-torso-4"]) == 0
    out = capsys.readouterr().out
    warnings = [line for line in out.splitlines() if line.startswith("WARNING")]
    assert len(warnings) == 1 and "cp " in warnings[0] and "calibrate --latency --rig my-rig.toml" in warnings[0]
    assert "as a show starts" in out  # the servos' own limits: said, not warned of (perform writes them)
    assert "OK       dance:" in out and "verdict: READY (with warnings): 0 failing, 1 warning," in out
    assert main(["check", "--sim", "--rig", "arm-torso-4", "--song", str(fast_song(tmp_path / "f.mid"))]) == 0
    assert "WARNING  dance: too fast for the servos" in capsys.readouterr().out


def test_a_slow_song_follows_the_plan(tmp_path, capsys):
    path = tmp_path / "slow.mid"
    make_midi(conductor(((0, 60),)), note_track(SCALE)).save(path)
    assert main(["retarget", str(path), "--style", "calm", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["verdict"]["level"] in ("follows", "trimmed")


def test_stage_offers_no_option_it_refuses(capsys):
    assert main(["stage", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--record" not in out and "--report" not in out and "--soundfont" in out


def test_an_mp4_preview_without_ffmpeg_says_so_before_the_work(tmp_path, capsys, monkeypatch):
    import shutil

    real_which = shutil.which
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: None if name == "ffmpeg" else real_which(name, *a, **k))
    out = tmp_path / "x.mp4"
    assert main(["animate", "--preview", str(out)]) == 2
    assert capsys.readouterr().err.strip() == (f"midi-dancer: error: {out}: MP4 previews need ffmpeg (apt install "
                                               "ffmpeg; macOS: brew install ffmpeg), or write a .gif")
    assert main(["rig", "render", "--trajectory", "none.csv", "-o", str(out)]) == 2
    assert "MP4 previews need ffmpeg" in capsys.readouterr().err


def test_a_robot_render_without_mujoco_names_the_render_before_the_work(tmp_path, capsys, monkeypatch):
    import sys

    def no_planning(*_args, **_kwargs):
        raise AssertionError("planned before saying MuJoCo is missing")

    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` fails as where it is not installed
    monkeypatch.setattr("midi_dancer.robot.cli.retarget.plan_from_args", no_planning)
    monkeypatch.setattr("midi_dancer.robot.cli.retarget.midi_and_plan_from_args", no_planning)
    assert main(["retarget", "--preview", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err
    assert "drawing the robot (`rig render`, `retarget --preview`) needs MuJoCo" in err and "--physics" not in err


def test_mujoco_warnings_are_the_programs_own_lines_and_no_log_file(tmp_path, capsys, monkeypatch):
    from midi_dancer.robot.rig.rig_model import require_physics

    monkeypatch.chdir(tmp_path)
    mujoco = require_physics()
    model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><joint type="hinge"/><geom size=".1"/>'
                                           "</body></worldbody></mujoco>")
    data = mujoco.MjData(model)
    for _ in range(2):  # twice: one line
        data = mujoco.MjData(model)
        data.qvel[:] = 1e200
        mujoco.mj_step(model, data)
    err = capsys.readouterr().err
    assert err.count("midi-dancer: warning: MuJoCo: Nan, Inf or huge value in QVEL") == 1, err
    assert not list(tmp_path.iterdir())  # no MUJOCO_LOG.TXT


def test_busy_machine_warning_after_a_show(capsys):
    from midi_dancer.robot.show.session import print_busy_machine

    print_busy_machine({"frames": 500, "overruns": 408, "dropped_frames": 37, "realtime": "SCHED_FIFO 5"},
                       {"count": 0, "max_ms": 0.0})
    print_busy_machine({"frames": 500, "overruns": 3, "realtime": "none"}, None)
    err = capsys.readouterr().err
    assert err.count("warning") == 1 and "408 of 500 control frames were written late (37 passed over" in err
    assert "note" not in err


def test_a_refused_real_time_scheduling_is_one_note_saying_why_and_where_to_allow_it(capsys):
    from midi_dancer.robot.show.session import print_busy_machine

    print_busy_machine({"frames": 500, "overruns": 0, "realtime": "none (refused: no rtprio for this user (ulimit -r "
                                                                  "is 0); memlock limit 8192 KiB, not unlimited)"}, None)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("midi-dancer: note: no real-time scheduling for the control loop "
                                               "(no rtprio for this user (ulimit -r is 0); memlock limit"), err
    assert "docs/performing.md" in err[0]


def test_live_writes_no_terminal_status_line_into_a_log(capsys):
    assert main(["live", "--sim", "--from-file", "--duration", "2"]) == 0
    assert "\r" not in capsys.readouterr().err


def test_a_dumped_style_says_what_every_key_means(capsys):
    from midi_dancer.planner.style import describe_parameters, style_from_toml

    assert main(["style", "--dump", "default"]) == 0
    dumped = capsys.readouterr().out
    keys = {line.split(" = ")[0]: line for line in dumped.splitlines() if " = " in line and not line.startswith("#")}
    for p in describe_parameters():
        line = keys[p["name"]]
        assert f"# {p['unit']}, " in line if p["unit"] else "# " in line, line
        assert line.endswith(p["doc"]), line
    assert style_from_toml(dumped) == preset("default")


def test_a_longer_song_is_plotted_a_readable_page_at_a_time(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    path = tmp_path / "long.mid"
    make_midi(conductor(), note_track([(60 + (k % 12), float(k), 1.0) for k in range(160)])).save(path)  # 80 s
    assert main(["plot", str(path), "-o", str(tmp_path / "p.png")]) == 0
    out = capsys.readouterr().out
    assert "0.0–30.0 s of 80.0 s" in out and "the next with --from 16b" in out, out
    assert main(["plot", str(path), "-o", str(tmp_path / "p.png"), "--from", "16b"]) == 0
    assert "30.0–60.0 s of 80.0 s" in capsys.readouterr().out
    assert main(["plot", str(path), "-o", str(tmp_path / "p.png"), "--to", "80"]) == 0
    assert "(the whole song)" in capsys.readouterr().out


def test_a_report_draws_the_songs_beats_and_a_live_report_is_drawn_too(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    song, report, live = short_song(tmp_path), tmp_path / "r.json", tmp_path / "live.json"
    assert main(["perform", song, "--sim", "--no-music", "--quiet", "--rig", "arm-torso-4", "--report", str(report)]) == 0
    motion = json.loads(report.read_text())["motion"]
    assert len(motion["beats_s"]) == 8 and motion["planned"] == "planned"  # every beat of the 8-beat song
    assert 0 < len(motion["accents_s"]) <= 8
    assert main(["report", str(report), "-o", str(tmp_path / "r.png")]) == 0
    out = capsys.readouterr().out
    assert "8 beats" in out and "feasibility: " in out
    assert main(["live", "--sim", "--from-file", song, "--duration", "2", "--quiet", "--report", str(live)]) == 0
    data = json.loads(live.read_text())["motion"]
    assert data["planned"] == "commanded" and len(data["t_s"]) > 5
    assert all(v is not None for v in data["joints"][0]["planned_deg"])
    assert main(["report", str(live), "-o", str(tmp_path / "live.png")]) == 0
    assert (tmp_path / "live.png").stat().st_size > 10_000

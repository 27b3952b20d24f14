"""The `midi-dancer` music commands: output, JSON, and one-line errors with exit code 2."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from midi_dancer.planner.music import load_song
from midi_dancer.robot.cli import main

from tests.helpers import SCALE, conductor, make_midi, note_track, short_song


def test_demo_runs_on_the_bundled_song(capsys):
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "Air" in out and "Melody (Violin I)" in out and "43 notes" in out
    assert "Planned vs true motion of each joint: demo-output/perform-report.png" in out
    video = "demo-output/dance.mp4" if shutil.which("ffmpeg") else "demo-output/dance.gif"
    assert f"Watch it: {video}" in out and Path(video).stat().st_size > 10_000


@pytest.mark.realtime
def test_demo_without_matplotlib_says_what_it_skipped(capsys, monkeypatch, tmp_path):
    """`pip install .` (no viz extra): the demo runs and says in one line that it drew no picture, and why
    (on a 4-s song in place of the bundled one: what it skips does not depend on the song)."""
    import mido

    short = mido.MidiFile(short_song(tmp_path))
    for module in ("common", "demo", "live"):
        monkeypatch.setattr(f"midi_dancer.robot.cli.{module}.demo_midi", lambda: short)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib → ImportError
    assert main(["demo", "--output-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Wrist paths and channels: skipped (plotting needs matplotlib: pip install matplotlib)" in out
    assert "The dance, drawn: skipped (plotting needs matplotlib" in out
    assert "Dry run on the simulated bus" in out and not (tmp_path / "plan.png").exists()
    assert "Planned vs true motion of each joint: skipped (plotting needs matplotlib" in out
    assert (tmp_path / "perform-report.json").exists() and not (tmp_path / "perform-report.png").exists()


def test_tracks_table_marks_the_choice(capsys):
    assert main(["tracks"]) == 0
    out = capsys.readouterr().out
    melody_line = next(line for line in out.splitlines() if line.startswith("1 "))
    assert "melody" in melody_line and "A4–B5" in melody_line
    assert "beats from: track 3 ('Drums')" in out


def test_tracks_json_with_chosen_tracks(capsys):
    assert main(["tracks", "--melody-track", "Bass (Continuo)", "--rhythm-track", "grid", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["melody_track"] == 2 and data["rhythm"]["kind"] == "grid"
    assert {t["index"]: t["chosen"] for t in data["tracks"]}[2] == "melody"
    assert data["song"]["bars"] == 6


def test_melody_json_lists_every_entry(capsys, write_midi):
    path = write_midi(make_midi(conductor(), note_track(SCALE, name="Lead")))
    assert main(["melody", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [e["pitch"] for e in data["melody"]] == [p for p, _, _ in SCALE]
    assert all(e["is_beat"] for e in data["melody"])
    assert data["summary"]["notes"] == 8


def test_demo_song_writes_a_loadable_file(tmp_path, capsys):
    out = tmp_path / "air.mid"
    assert main(["demo-song", "-o", str(out)]) == 0
    assert load_song(out).note_tracks[0].name == "Melody (Violin I)"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["melody", "missing.mid"], "missing.mid: no such file"),
        (["tracks", "--melody-track", "9"], "no track 9"),
        (["melody", "--melody-track", "Kazoo"], "no track named 'Kazoo'"),
        (["demo-song", "-o", "/nonexistent-dir/x.mid"], "cannot write"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and err.startswith("midi-dancer: error: ")


def test_bad_file_from_the_installed_command(tmp_path):
    bad = tmp_path / "bad.mid"
    bad.write_bytes(b"MThd\x00\x00")
    run = subprocess.run([sys.executable, "-m", "midi_dancer.robot.cli", "melody", str(bad)], capture_output=True, text=True)
    assert run.returncode == 2
    expected = f"midi-dancer: error: {bad}: not a readable MIDI file (file is truncated)"
    assert run.stderr.strip().splitlines() == [expected]
    assert "Traceback" not in run.stderr


def test_help_lists_the_commands():
    run = subprocess.run([sys.executable, "-m", "midi_dancer.robot.cli", "--help"], capture_output=True, text=True)
    assert run.returncode == 0
    for command in ("demo", "tracks", "melody", "demo-song"):
        assert command in run.stdout


def test_segment_command_both_methods(capsys):
    scores = {}
    for method in ("optimal", "paper"):
        assert main(["segment", "--method", method, "--json"]) == 0
        data = json.loads(capsys.readouterr().out)
        rows = data["segmentation"]
        assert rows[0]["first"] == 0 and rows[-1]["stop"] == data["entries"]
        assert all(a["stop"] == b["first"] for a, b in zip(rows, rows[1:], strict=False))
        assert all(r["end_beat"] - r["start_beat"] <= 8 or r["entries"] < 4 for r in rows)
        scores[method] = data["mean_score"]
    assert scores["optimal"] <= scores["paper"] + 1e-12


def test_segment_options_change_the_result(capsys):
    assert main(["segment", "--v", "4", "--weights", "0,0,0,1", "--max-notes", "0", "--max-beats", "0", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["segmentation"]
    # Only f4 counts: every segment lasts as close to 4 beats as the notes allow.
    assert sorted(r["end_beat"] - r["start_beat"] for r in rows)[len(rows) // 2] == pytest.approx(4, abs=0.5)
    assert main(["segment"]) == 0
    assert "segments, mean score" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["segment", "--weights", "1,x,1,1"], "--weights: expected four numbers"),
    (["segment", "--weights", "0,0,0,0"], "weights: at least one of w1–w4 must be above 0"),
    (["segment", "--weights", "1e308,1,1,1"], "weights: 1e+308 is outside 0…100"),
    (["segment", "--max-notes", "2"], "max_segment_notes: must be 0 (no limit) or >= 3"),
])
def test_segment_bad_options(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_plan_command_json(capsys):
    assert main(["plan", "--style", "paper-a", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["summary"]["keys"] == 43 and data["summary"]["beat_keys"] == 12
    assert len(data["keys"]) == 43 and data["keys"][0]["t_s"] == 0
    assert main(["plan", "--keys"]) == 0
    assert "segment" in capsys.readouterr().out


def test_plot_covers_the_whole_song_or_a_window_in_seconds_or_bars(tmp_path, capsys):
    out = tmp_path / "plan.png"
    assert main(["plot", "-o", str(out)]) == 0
    assert "0.0–24.0 s of 24.0 s (the whole song), segments 1–6 of 6, with the melody's piano roll" in capsys.readouterr().out
    assert main(["plot", "-o", str(out), "--from", "3b", "--to", "5b"]) == 0  # the demo: 4 s bars
    assert "wrote " + str(out) + ": 8.0–20.0 s of 24.0 s, segments" in capsys.readouterr().out
    assert main(["plot", "-o", str(out), "--from", "2.5s", "--to", "7"]) == 0
    assert ": 2.5–7.0 s of 24.0 s, segments 1–" in capsys.readouterr().out
    for argv, said in [
        (["--from", "9", "--to", "4"], "plot: the window 9.0–4.0 s is empty (--to must come after --from)"),
        (["--to", "99b"], "plot: bar 99 is past the song's end (it has 6 bars)"),
        (["--from", "soon"], "argument --from: 'soon' is not a time: seconds (12.5) or a bar (9b)"),
        (["--from", "0b"], "argument --from: '0b': seconds from 0, bars from 1"),
        (["--from", "2.5b"], "argument --from: '2.5b': a bar is a whole number (9b)"),
        (["--from", "1", "--segments", "2"], "plot: give --segments or a window (--from/--to), not both"),
    ]:
        assert main(["plot", "-o", str(out), *argv]) == 2, argv
        err = capsys.readouterr().err
        assert said in err and len(err.strip().splitlines()) == 1, (argv, err)


def test_plot_command_writes_a_png(tmp_path, capsys):
    out = tmp_path / "plan.png"
    assert main(["plot", "-o", str(out), "--segments", "3"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
    assert main(["plot", "-o", str(tmp_path / "missing" / "x.png")]) == 2

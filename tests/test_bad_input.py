"""One hand-written case for each class of bad input the audit found ("Every bad input gets one line"):
the MIDI model, style files, rig and fault files, arguments and outputs, long songs, text that reaches
a terminal or a CSV, and leniency where a user wants it. The fuzz corpus is test_fuzz.py."""

from __future__ import annotations

import io
import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import midi_dancer.planner.music.song as song_module
import mido
import pytest
from midi_dancer.planner.character import bvh as bvh_module
from midi_dancer.planner.inputs import csv_cell, printable
from midi_dancer.robot.cli import main
from midi_dancer.robot.cli.progress import ProgressLine
from midi_dancer.robot.output_file import replacing
from midi_dancer.robot.rig import CALIBRATION_DIR

from tests.helpers import conductor, note_track


def error_line(capsys) -> str:
    """The one line on stderr (warnings aside)."""
    lines = [line for line in capsys.readouterr().err.splitlines() if ": warning: " not in line]
    assert len(lines) == 1, lines
    return lines[0]


def song_file(path: Path, *extra: mido.MetaMessage | mido.Message, notes: bool = True) -> Path:
    track = mido.MidiTrack(extra)
    if notes:
        track.extend(note_track([(60 + k, k * 0.5, 0.5) for k in range(8)]))
    mido.MidiFile(type=1, ticks_per_beat=480, tracks=[conductor(), track]).save(path)
    return path


def patch_byte(path: Path, marker: bytes, offset: int, value: int) -> Path:
    data = bytearray(path.read_bytes())
    data[data.index(marker) + offset] = value
    path.write_bytes(bytes(data))
    return path


# ---- the MIDI model ----------------------------------------------------------------------------------

def test_an_absurd_time_signature_is_skipped_with_a_warning(tmp_path, capsys):
    song = song_file(tmp_path / "s.mid", mido.MetaMessage("time_signature", numerator=4, denominator=4))
    patch_byte(song, b"\xff\x58\x04", 4, 40)  # the denominator's exponent: 4/2^40 (15 TiB of beats before)
    assert main(["plan", str(song)]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "time signature 4/2^40 at tick 0 was skipped" in err


@pytest.mark.parametrize("events, problem", [
    ([mido.Message("note_on", note=60, velocity=90)], "the song has no length"),  # one unterminated note-on
    ([mido.Message("note_on", note=n % 128, velocity=90) for n in range(2000)], "the song has no length"),
])
def test_a_song_without_length_is_one_line(tmp_path, capsys, events, problem):
    song = song_file(tmp_path / "s.mid", *events, notes=False)
    assert main(["plan", str(song)]) == 2
    assert problem in error_line(capsys)


def test_an_output_of_too_many_samples_is_one_line(tmp_path, capsys):
    notes = [(60, 0, 1), (62, 6 * 3600, 1)]  # three hours at 120 bpm
    song = tmp_path / "long.mid"
    mido.MidiFile(type=1, ticks_per_beat=480, tracks=[conductor(), note_track(notes)]).save(song)
    rig = tmp_path / "fast.toml"
    rig.write_text((CALIBRATION_DIR / "arm-torso-4.toml").read_text().replace("control_hz = 50.0", "control_hz = 400.0"))
    assert main(["retarget", str(song), "--rig", str(rig), "-o", str(tmp_path / "o.csv")]) == 2
    assert "bus.control_hz: 3.0 hours at 400 Hz is 4,320,200 samples, more than 2,160,000" in error_line(capsys)
    assert main(["animate", str(song), "--fps", "240", "-o", str(tmp_path / "a.bvh")]) == 2
    assert "--fps: 3.0 hours at 240 Hz" in error_line(capsys)


def test_zero_length_notes_still_plan(tmp_path):
    track = mido.MidiTrack()
    for k in range(8):
        track += [mido.Message("note_on", note=60 + k, velocity=80, time=480), mido.Message("note_off", note=60 + k)]
    mido.MidiFile(tracks=[track]).save(tmp_path / "z.mid")
    assert main(["plan", str(tmp_path / "z.mid")]) == 0


def test_too_many_notes_and_too_large_files_are_one_line(tmp_path, capsys, monkeypatch):
    song = song_file(tmp_path / "s.mid")
    monkeypatch.setattr(song_module, "MAX_NOTES", 5)
    assert main(["tracks", str(song)]) == 2
    assert "more than 5 notes" in error_line(capsys)
    monkeypatch.setattr(song_module, "MAX_MIDI_FILE_BYTES", 64)
    assert main(["tracks", str(song)]) == 2
    assert "MIDI files above" in error_line(capsys)


# ---- style files -------------------------------------------------------------------------------------

@pytest.mark.parametrize("text, message", [
    ("base = []\n", "base: must be a preset name"),
    ("base = {}\n", "base: must be a preset name"),
    ("weights = [0, 0, 0, 0]\n", "weights: at least one of w1–w4 must be above 0"),
    ("max_segment_notes = 3.5\n", "max_segment_notes: must be a whole number"),
    ("v = []\n", "v: must be one number"),
    ("weights = " + "[" * 3000 + "]" * 3000 + "\n", "nested more than 8 levels deep"),
    ("swing = '" + "x" * 5000 + "'\n", "a string of 5000 characters"),
])
def test_bad_style_files_are_one_line(tmp_path, capsys, text, message):
    style = tmp_path / "mine.toml"
    style.write_text(text)
    assert main(["plan", "--style", str(style)]) == 2
    line = error_line(capsys)
    assert line.startswith(f"midi-dancer: error: {style}: ") and message in line


def test_live_refuses_a_bad_style_before_the_dance(tmp_path, capsys):
    style = tmp_path / "mine.toml"
    style.write_text("weights = [0, 0, 0, 0]\n")
    assert main(["live", "--sim", "--from-file", "--style", str(style)]) == 2
    assert "weights: at least one" in error_line(capsys)


# ---- rig and fault files -------------------------------------------------------------------------------

def test_a_deeply_nested_rig_file_is_one_line(tmp_path, capsys):
    rig = tmp_path / "r.toml"
    rig.write_text("x = " + "[" * 3000 + "]" * 3000 + "\n")
    assert main(["retarget", "--rig", str(rig), "-o", str(tmp_path / "o.csv")]) == 2
    assert "nested more than 8 levels deep" in error_line(capsys)


@pytest.mark.parametrize("name", ['=HYPERLINK(\\"http://x\\")', "r elbow", "\\u001b[2Jelbow", ""])  # TOML text
def test_joint_names_are_plain_words(tmp_path, capsys, name):
    text = (CALIBRATION_DIR / "arm-torso-4.toml").read_text().replace('"r_elbow"', f'"{name}"')
    (tmp_path / "r.toml").write_text(text)
    assert main(["retarget", "--rig", str(tmp_path / "r.toml"), "-o", str(tmp_path / "o.csv")]) == 2
    assert ".name: " in error_line(capsys) and not (tmp_path / "o.csv").exists()


@pytest.mark.parametrize("faults, message", [
    ("sag=1@1:1000", "a voltage drop (V) must be in 0…12"),
    ("silent=999@1", "a servo ID must be in 0…252"),
    ("unplug=nan", "a time (s) must be in 0…21600"),
    ("drop=2", "a probability must be in 0…1"),
])
def test_bad_fault_specs_are_one_line(capsys, faults, message):
    assert main(["perform", "--sim", "--faults", faults, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1  # before planning and the MIDI port


def test_a_fault_file_that_is_not_utf8_is_one_line(tmp_path, capsys):
    plan = tmp_path / "faults.toml"
    plan.write_bytes(b"\xff\xfe drop = 0.1")
    assert main(["perform", "--sim", "--faults", str(plan), "--quiet"]) == 2
    assert f"{plan}: is not UTF-8 text" in error_line(capsys)


# ---- arguments and outputs -------------------------------------------------------------------------------

@pytest.mark.parametrize("argv, message", [
    (["plot", "-o", "x.txt"], "the output must end in .png or .svg or .pdf"),
    (["animate", "--preview", "p.gif", "--seconds", "-5"], "argument --seconds: -5 is not a number in 0.1…21600 s"),
    (["animate", "--preview", "p.gif", "--seconds", "nan"], "argument --seconds: nan is not a number"),
    (["animate", "--preview", "p.xyz"], "the output must end in .gif or .mp4"),
    (["segment", "--weights", "1e308,1,1,1"], "weights: 1e+308 is outside 0…100"),
    (["plot", "-o", "x.png", "--segments", "0"], "argument --segments: 0 is not a whole number in 1…10000"),
    (["sim", "--record", "missing-folder/x.npz"], "cannot write (no folder"),
    (["perform", "--sim", "--audio-offset", "inf"], "argument --audio-offset: inf is not a number"),
])
def test_bad_arguments_are_one_line(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert message in error_line(capsys)
    assert list(tmp_path.iterdir()) == []  # nothing was written


def test_a_full_disk_on_stdout_is_one_line():
    with open("/dev/full", "w") as full:
        run = subprocess.run([sys.executable, "-m", "midi_dancer.robot.cli", "melody", "--json"], stdout=full,
                             stderr=subprocess.PIPE, text=True, timeout=120)
    assert run.returncode == 2
    assert run.stderr.strip() == "midi-dancer: error: input/output failed: No space left on device"


def test_a_half_written_output_never_stays(tmp_path):
    out = tmp_path / "old.csv"
    out.write_text("the previous file\n")
    with pytest.raises(KeyboardInterrupt), replacing(out) as temporary:
        temporary.write_text("half")
        raise KeyboardInterrupt
    assert out.read_text() == "the previous file\n" and list(tmp_path.iterdir()) == [out]


def test_ctrl_c_while_writing_a_bvh_exits_130_and_leaves_no_file(tmp_path, monkeypatch, capsys):
    real = bvh_module.bvh_motion

    def interrupted(animation, *units):
        yield next(real(animation, *units))
        raise KeyboardInterrupt

    monkeypatch.setattr("midi_dancer.robot.cli.character.bvh_motion", interrupted)
    assert main(["animate", "-o", str(tmp_path / "a.bvh")]) == 130
    assert "interrupted" in capsys.readouterr().err and list(tmp_path.iterdir()) == []


def test_outputs_get_the_usual_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        assert main(["demo-song", "-o", str(tmp_path / "d.mid")]) == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "d.mid").stat().st_mode) == 0o644


# ---- inputs that are not regular files ------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["fifo", "directory", "device"])
@pytest.mark.parametrize("role", ["song", "rig", "style"])
def test_a_fifo_device_or_directory_as_an_input_is_one_line_at_once(tmp_path, capsys, kind, role):
    if kind == "fifo":
        path = tmp_path / "pipe.toml"
        os.mkfifo(path)
    elif kind == "directory":
        path = tmp_path / "folder.toml"
        path.mkdir()
    else:
        path = Path("/dev/null")
    argv = {"song": ["tracks", str(path)], "rig": ["retarget", "--rig", str(path), "-o", str(tmp_path / "o.csv")],
            "style": ["plan", "--style", str(path)]}[role]
    assert main(argv) == 2  # a FIFO would block forever if it were opened
    line = error_line(capsys)
    assert str(path) in line and ("directory" in line or "not a regular file" in line)


# ---- text that reaches a terminal or a file ------------------------------------------------------------

def test_track_names_cannot_drive_the_terminal(tmp_path, capsys):
    song = song_file(tmp_path / "s.mid", mido.MetaMessage("track_name", name="\x1b[2J\x1b[Hevil\r"))
    assert main(["tracks", str(song)]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\r" not in out and "\\x1b[2J\\x1b[Hevil" in out


def test_csv_cells_and_printable_text():
    assert csv_cell("=HYPERLINK(1)") == "'=HYPERLINK(1)" and csv_cell("+1") == "'+1" and csv_cell("r_elbow") == "r_elbow"
    assert printable("a\x1b[2Jb\n") == "a\\x1b[2Jb\\n" and printable("Grüße ♪") == "Grüße ♪"


# ---- lenient where a user wants it -----------------------------------------------------------------------

def test_a_broken_key_signature_is_skipped_with_one_warning_and_the_notes_load(tmp_path, capsys):
    song = patch_byte(song_file(tmp_path / "s.mid", mido.MetaMessage("key_signature", key="C")),
                      b"\xff\x59\x02", 3, 20)  # 20 sharps
    assert main(["tracks", str(song), "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.err.strip() == (f"midi-dancer: warning: {song}: a broken key signature event was skipped "
                                    "(KeySignatureError: Could not decode key with 20 sharps and mode 0)")
    assert '"notes": 8' in captured.out


# ---- long songs ------------------------------------------------------------------------------------------

@pytest.mark.realtime
def test_a_song_at_the_length_cap_performs_on_the_simulated_bus(tmp_path):
    """Nothing slow happens between arming the Bus Watchdog and the first frame: a song of nearly six
    hours (the cap) starts, performs and stops on Ctrl-C like a short one (before: a watchdog trip right
    after the start ramp, the frame schedule being built after the watchdog was armed)."""
    last_quarter = (song_module.MAX_SONG_SECONDS - 100) * 2  # at 120 bpm
    notes = [(60 + k, k * 0.5, 0.5) for k in range(16)] + [(72, last_quarter, 1.0)]
    song = tmp_path / "long.mid"
    mido.MidiFile(type=1, ticks_per_beat=480, tracks=[conductor(), note_track(notes)]).save(song)
    rig = tmp_path / "slow.toml"  # 10 Hz keeps the plan of six hours quick to retarget
    rig.write_text((CALIBRATION_DIR / "arm-torso-4.toml").read_text().replace("control_hz = 50.0", "control_hz = 10.0"))
    report = tmp_path / "report.json"
    proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "perform", str(song), "--rig", str(rig), "--sim",
                             "--no-music", "--quiet", "--report", str(report)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    first = proc.stderr.readline()  # the feasibility verdict, then "... → rig on /dev/pts/N (simulated) ..."
    while first and "(simulated)" not in first:
        first = proc.stderr.readline()
    assert "(simulated)" in first, first
    time.sleep(5.0)  # verify, configure, arm, the start ramp, the first seconds of the show
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    data = json.loads(report.read_text())
    assert proc.returncode == 0, first + err
    assert data["ended"].startswith("stopped") and data["frames"] > 0, data["ended"]


# ---- long work shows progress ---------------------------------------------------------------------------

class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_long_work_shows_progress_on_a_terminal_only():
    shown = Terminal()
    with ProgressLine("retargeting", shown) as progress:
        for fraction in (0.0, 0.5, 1.0):
            progress(fraction)
            progress.bar.refresh()
    assert "\rretargeting" in shown.getvalue() and " 50 %" in shown.getvalue() and "100 %" in shown.getvalue()
    assert shown.getvalue().endswith("\r")  # cleared at the end
    logged = io.StringIO()
    with ProgressLine("retargeting", logged) as progress:
        progress(0.5)
    assert logged.getvalue() == ""  # a log gets no \r lines


def test_the_long_loops_report_their_progress():
    import numpy as np
    from midi_dancer.planner.music import melody_of, song_from_midi
    from midi_dancer.planner.music.demo import demo_midi
    from midi_dancer.planner.segment import SegmentLimits, segment_melody
    from midi_dancer.robot.rig.feasibility import Limits, make_feasible

    melody = melody_of(song_from_midi(demo_midi(), "demo"))
    seen: list[float] = []
    segment_melody(melody, method="paper", limits=SegmentLimits.none(), progress=seen.append)
    assert seen and seen == sorted(seen) and 0.9 < seen[-1] <= 1.0
    seen.clear()
    q = np.sin(np.linspace(0, 200, 30_000))[None, :]  # 10 minutes at 50 Hz, one joint
    limits = Limits(np.array([-2.0]), np.array([2.0]), np.array([1.0]), np.array([5.0]))
    make_feasible(q, limits, 0.02, progress=seen.append)
    assert len(seen) >= 3 and all(0 < f < 1 for f in seen)

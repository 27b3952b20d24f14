"""Outputs never cost a show its outcome, inputs never cost the machine its memory, and no output ever
replaces an input or a shipped rig (issue "The robot is safe on every path", items 6–8)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from midi_dancer.robot.cli import main
from midi_dancer.robot.rig import CALIBRATION_DIR

from tests.helpers import short_song

ROOT = Path(__file__).resolve().parents[1]


# 6. The exit code is the show's ------------------------------------------------------------------------
@pytest.mark.realtime
def test_a_safety_stop_whose_report_cannot_be_written_still_exits_3_with_its_line_first(tmp_path, capsys):
    # Before: a directory named like the report after a safety stop was exit 2, only the write error printed.
    report = tmp_path / "r.json"
    argv = ["perform", "--sim", "--rig", "arm-torso-4", "--no-music", "--quiet", "--faults", "overheat=2@2",
            "--report", str(report)]
    import midi_dancer.robot.show.session as session

    real = session.write_report

    def folder_in_the_way(path, result):
        report.mkdir()  # made during the show: the check before it passed
        real(path, result)

    session.write_report = folder_in_the_way
    try:
        code = main(argv)
    finally:
        session.write_report = real
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3, err
    stop = next(k for k, line in enumerate(err) if line.startswith("midi-dancer: error: "))
    assert "hardware error: overheating" in err[stop]
    warning = next(k for k, line in enumerate(err) if line.startswith("midi-dancer: warning: "))
    assert warning > stop and "cannot write" in err[warning] and "follows on stderr as JSON" in err[warning]
    assert json.loads(err[warning + 1])["exit_code"] == 3  # the report itself, on stderr


@pytest.mark.realtime
def test_a_record_that_cannot_be_written_loses_neither_summary_nor_report(tmp_path, capsys):
    record = tmp_path / "sub" / "rec.npz"
    (tmp_path / "sub").mkdir()
    report = tmp_path / "r.json"
    import midi_dancer.robot.show.session as session

    real = session.save_recording

    def disk_full(path, *args, **kwargs):
        raise OSError(28, "No space left on device")

    session.save_recording = disk_full
    try:
        code = main(["perform", short_song(tmp_path), "--sim", "--rig", "arm-torso-4", "--no-music", "--quiet",
                     "--record", str(record),
                     "--report", str(report)])
    finally:
        session.save_recording = real
    out, err = capsys.readouterr()
    assert code == 2  # the show ended well; an output asked for was not written
    assert "performed " in out and json.loads(report.read_text())["ended"] == "end of song"
    assert "midi-dancer: warning: " in err and "No space left on device" in err


def test_a_symlinked_output_replaces_its_target_across_filesystems(tmp_path):
    from midi_dancer.robot.output_file import replacing

    shm = Path("/dev/shm")
    if not shm.is_dir():
        pytest.skip("no /dev/shm: no second filesystem to link across")
    target = shm / f"midi-dancer-test-{os.getpid()}.json"
    target.write_text("old")
    link = tmp_path / "report.json"
    link.symlink_to(target)
    try:
        with replacing(link) as temporary:  # before: "Invalid cross-device link" after a clean show
            temporary.write_text("new")
        assert link.is_symlink() and target.read_text() == "new"
    finally:
        target.unlink()


# 7. Readers are bounded ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name,make,message", [
    ("zero", lambda p: Path("/dev/zero"), "is a device or socket, not a regular file"),
    ("fifo", lambda p: (os.mkfifo(p / "r.json"), p / "r.json")[1], "is a named pipe (FIFO)"),
    ("sparse", lambda p: (os.truncate(_touch(p / "r.json"), 10 << 30), p / "r.json")[1], "is larger than 64 MiB"),
    ("deep", lambda p: _write(p / "r.json", "[" * 200_000), "nested too deep"),
    ("no joints", lambda p: _write(p / "r.json", '{"motion": {"t_s": [0, 1], "joints": []}}'), "no joints"),
    ("strings", lambda p: _write(p / "r.json", json.dumps({"motion": {"t_s": [0, 1], "joints": [
        {"name": "a", "planned_deg": ["x", "y"], "true_deg": [1, 2], "limits_deg": [0, 1]}]}})), "broken motion"),
])
def test_report_reads_within_bounds(tmp_path, capsys, name, make, message):
    # Before: /dev/zero grew to 24 GB (the OOM killer), a FIFO hung, deep JSON and no joints: tracebacks.
    path = make(tmp_path)
    assert main(["report", str(path), "-o", str(tmp_path / "r.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


@pytest.mark.parametrize("option", ["--trajectory", "--record"])
@pytest.mark.parametrize("kind", ["fifo", "zero"])
def test_rig_render_reads_within_bounds(tmp_path, capsys, option, kind):
    path = Path("/dev/zero") if kind == "zero" else tmp_path / "t.npz"
    if kind == "fifo":
        os.mkfifo(path)
    assert main(["rig", "render", option, str(path), "-o", str(tmp_path / "r.gif")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a regular file" in err[0], err


def _touch(path: Path) -> Path:
    path.write_bytes(b"")
    return path


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# 8. No output replaces an input, no calibration a shipped rig ------------------------------------------
def test_every_rig_of_a_repeated_option_is_an_input(tmp_path, capsys):
    # Before: `perform --rig myrig.json --report myrig.json` replaced the rig with the report.
    mine = tmp_path / "myrig.toml"
    mine.write_bytes((CALIBRATION_DIR / "arm-torso-4.toml").read_bytes())
    for argv in (["--rig", str(mine), "--report", str(mine)],
                 ["--rig", "upper-body-8", "--rig", str(mine), "--report", str(mine)]):
        assert main(["perform", "--sim", "--no-music", *argv]) == 2
        assert "is an input of this command" in capsys.readouterr().err
    assert mine.read_bytes() == (CALIBRATION_DIR / "arm-torso-4.toml").read_bytes()


def test_calibrate_never_writes_the_shipped_rigs_of_another_checkout(tmp_path, capsys):
    # Before: the guard knew only the installed package's folder: running another install inside a clone
    # wrote that clone's calibration/upper-body-8.toml.
    clone = tmp_path / "clone"
    (clone / "calibration").mkdir(parents=True)
    (clone / "pyproject.toml").write_text((ROOT / "pyproject.toml").read_text())
    rig = clone / "calibration" / "arm-torso-4.toml"
    rig.write_bytes((CALIBRATION_DIR / "arm-torso-4.toml").read_bytes())
    before = rig.read_bytes()
    assert main(["calibrate", "--sim", "--latency", "--rig", str(rig)]) == 2
    assert "is a default rig: copy it to your own file first" in capsys.readouterr().err
    assert rig.read_bytes() == before and not rig.with_suffix(".toml.bak").exists()


def test_a_signal_while_writing_an_animation_leaves_no_temporary_file(tmp_path):
    # Before: SIGTERM during `animate -o` left a 6.6 MB temporary file.
    script = ("import sys, time\n"
              "from midi_dancer.robot.stop_signals import interrupt_on_signals\n"
              "interrupt_on_signals()\n"
              "import midi_dancer.robot.cli.character as character\n"
              "real = character.bvh_motion\n"
              "def slow(*a):\n"
              "    for line in real(*a):\n"
              "        yield line\n"
              "        print('writing', file=sys.stderr, flush=True)\n"
              "        time.sleep(30)\n"
              "character.bvh_motion = slow\n"
              "from midi_dancer.robot.cli import main\n"
              "sys.exit(main(sys.argv[1:]))\n")
    proc = subprocess.Popen([sys.executable, "-c", script, "animate", "-o", str(tmp_path / "a.bvh")],
                            stderr=subprocess.PIPE, text=True)
    assert proc.stderr.readline().strip() == "writing"
    proc.terminate()
    proc.communicate(timeout=30)
    assert proc.returncode == 143 and list(tmp_path.iterdir()) == []


# 10. Smaller paths -------------------------------------------------------------------------------------
def test_a_rig_name_that_cannot_name_a_file_is_refused_at_load(tmp_path):
    # Before: a rig named "arm/torso" performed, then a traceback instead of its record and report.
    from midi_dancer.robot.rig import RigError, load_rig

    text = (CALIBRATION_DIR / "arm-torso-4.toml").read_text()
    first = text.index("\nname = ")
    end = text.index("\n", first + 1)
    path = tmp_path / "slash.toml"
    path.write_text(text[:first] + '\nname = "arm/torso"' + text[end:])
    with pytest.raises(RigError, match=r"name: 'arm/torso' must be 1–64 printable characters, no '/'"):
        load_rig(path)


def test_a_failed_rig_write_leaves_no_empty_backup(tmp_path, monkeypatch):
    # Before: a full disk left an empty .bak while the line said "nothing was written".
    from midi_dancer.robot.bus.latency import write_latency
    from midi_dancer.robot.rig import RigError

    path = tmp_path / "mine.toml"
    path.write_bytes((CALIBRATION_DIR / "arm-torso-4.toml").read_bytes())
    before = path.read_bytes()

    def full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("midi_dancer.robot.rig.rig_file.os.fsync", full)
    with pytest.raises(RigError, match="No space left on device"):
        write_latency(path, 7.0)
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["mine.toml"]

"""`check --motion` (robot/bus/tracking_check.py): the ramps calibrate streams, compared with what the rig
file's compensation says about the robot — on twin variants the controller does not know."""

import sys

import pytest
from midi_dancer.robot.cli import main
from midi_dancer.robot.rig import CALIBRATION_DIR, load_rig
from midi_dancer.robot.sim.variant import draw_variant

pytestmark = [pytest.mark.realtime,
              pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need Linux or macOS")]


def rig_file(tmp_path, name: str, bus_lines: str = "", physics: str = "", joint_lines: str = ""):
    """A copy of arm-torso-4 with lines added to its [bus] table, a [physics] table and every joint."""
    text = (CALIBRATION_DIR / "arm-torso-4.toml").read_text()
    text = text.replace("[bus]\n", f"[bus]\n{bus_lines}").replace("[[joints]]\n", f"[[joints]]\n{joint_lines}")
    path = tmp_path / name
    path.write_text(text + (f"\n[physics]\n{physics}" if physics else ""))
    return path


def compensation_lines(capsys) -> list[str]:
    return [line for line in capsys.readouterr().out.splitlines() if "compensation:" in line or " lag: " in line]


def test_check_motion_says_whether_the_files_load_still_describes_the_robot(tmp_path, capsys):
    """A file that knows variant 1's load (143 g at the wrist): that robot agrees with it; variant 3 (36 g,
    less friction) does not, and check names the load that would explain it. The verdict stays READY
    (a warning: the show can run, its beats off)."""
    rig = load_rig(CALIBRATION_DIR / "arm-torso-4.toml")
    heavy, light = draw_variant(rig, 1), draw_variant(rig, 3)
    assert heavy.payload_kg - light.payload_kg > 0.08
    path = rig_file(tmp_path, "mine.toml", 'compensation = "model"\n',
                    f"friction = {0.08 * heavy.friction:.4f}\npayload_kg = {heavy.payload_kg:.3f}\n")
    assert main(["check", "--rig", str(path), "--sim", "--physics", "--variant", "1", "--motion"]) == 0
    [line] = compensation_lines(capsys)
    assert line.startswith("OK ") and "explains the robot's tracking within" in line, line
    assert main(["check", "--rig", str(path), "--sim", "--physics", "--variant", "3", "--motion"]) == 0
    [line] = compensation_lines(capsys)
    assert line.startswith("WARNING") and "misses the robot's tracking by" in line, line
    fitted = float(line.split("payload_kg ")[2].split(",")[0])
    assert fitted == pytest.approx(light.payload_kg, abs=0.03), line
    assert f"calibrate --latency --rig {path}" in line


def test_check_motion_on_a_lag_file_compares_each_joints_trail(tmp_path, capsys):
    """`lag`: nothing measured is one warning; a file whose tracking_lag_ms is far off (200 ms, the twin
    trails by ~40) gets a warning per joint naming both figures."""
    plain = rig_file(tmp_path, "plain.toml")
    assert main(["check", "--rig", str(plain), "--sim", "--physics", "--motion"]) == 0
    [line] = compensation_lines(capsys)
    assert line.startswith("WARNING") and "nothing measured in the rig file" in line, line
    wrong = rig_file(tmp_path, "wrong.toml", joint_lines="tracking_lag_ms = 200.0\nfriction_offset_deg = 1.4\n")
    assert main(["check", "--rig", str(wrong), "--sim", "--physics", "--motion"]) == 0
    lines = compensation_lines(capsys)
    assert len(lines) == 4 and all(line.startswith("WARNING") and "(tracking_lag_ms 200)" in line for line in lines)
    assert not any("friction_offset_deg" in line for line in lines), lines  # the twin's friction: as the file says


def test_check_does_not_move_a_robot_that_fails(monkeypatch, capsys):
    """A failing check (servo 4 does not answer) never moves the robot: --motion says it was not checked."""
    from midi_dancer.robot.bus import tracking_check
    from midi_dancer.robot.sim import PtyServer, SimulatedBus

    def moved(bus):
        raise AssertionError("the robot was moved")

    monkeypatch.setattr(tracking_check, "tracking_findings", moved)

    sim = SimulatedBus.from_servos([(1, "XL430-W250", 2048.0), (2, "XL430-W250", 2048.0), (3, "XL430-W250", 2300.0)])
    with PtyServer(sim) as server:
        assert main(["check", "--rig", "arm-torso-4", "--port", server.path, "--motion"]) != 0
    out = capsys.readouterr().out
    assert "does not answer" in out and "not checked: the robot is not moved while a check fails" in out

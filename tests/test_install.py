"""The installed package: one top-level name (`midi_dancer`), so midi-dancer and Robot Framework (which
installs `robot`) live in one environment. Needs a package index (to build the wheel in isolation and to
fetch Robot Framework): skipped without one."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def pip(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pip", "--disable-pip-version-check", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


@pytest.fixture(scope="module")
def wheels(tmp_path_factory) -> tuple[Path, Path]:
    """(midi-dancer's wheel, Robot Framework's wheel)."""
    folder = tmp_path_factory.mktemp("wheels")
    fetched = pip("download", "--no-deps", "-q", "-d", str(folder / "rf"), "robotframework")
    if fetched.returncode != 0:
        pytest.skip(f"no package index reachable here: {fetched.stderr.strip().splitlines()[-1:]}")
    source = folder / "source"  # a clean copy: a build/ folder left in the tree would add stale files
    shutil.copytree(ROOT, source, symlinks=True, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "*.egg-info", "__pycache__", ".hypothesis", ".pytest_cache", "demo-output"))
    built = pip("wheel", "--no-deps", "-q", "-w", str(folder / "ours"), str(source))
    assert built.returncode == 0, built.stderr
    return next((folder / "ours").glob("midi_dancer-*.whl")), next((folder / "rf").glob("robotframework-*.whl"))


def test_the_wheel_installs_one_top_level_package_with_the_default_rigs(wheels):
    ours, _ = wheels
    names = zipfile.ZipFile(ours).namelist()
    assert {n.split("/")[0] for n in names if ".dist-info/" not in n} == {"midi_dancer"}
    assert "midi_dancer/robot/default_rigs/upper-body-8.toml" in names
    assert "midi_dancer/planner/music/song.py" in names


def test_robot_framework_and_midi_dancer_share_an_environment(wheels, tmp_path):
    # Before: both installed `robot/`; Robot Framework's command then failed with ImportError (run_cli).
    ours, robot_framework = wheels
    target = tmp_path / "site"
    for wheel in (robot_framework, ours):  # Robot Framework first, as a lab that has it would
        installed = pip("install", "--no-deps", "-q", "--target", str(target), str(wheel))
        assert installed.returncode == 0, installed.stderr
        clashes = [line for line in installed.stderr.splitlines()  # pip keeps the first of two same folders
                   if "already exists" in line and not line.split(" already")[0].endswith("/bin")]
        assert not clashes
    env = {**os.environ, "PYTHONPATH": str(target)}
    rf = subprocess.run([sys.executable, "-m", "robot", "--version"], capture_output=True, text=True, cwd=tmp_path,
                        env=env)
    assert "Robot Framework" in rf.stdout, rf.stdout + rf.stderr
    ours_run = subprocess.run([sys.executable, "-c", "import midi_dancer, sys; from midi_dancer.robot.cli import main; "
                               "print(midi_dancer.__file__); sys.exit(main(['--help']))"],
                              capture_output=True, text=True, cwd=tmp_path, env=env)
    assert ours_run.returncode == 0, ours_run.stderr
    assert ours_run.stdout.startswith(str(target)) and "perform" in ours_run.stdout

"""The show as a library (robot/show): the command line only builds a request and prints; what the show
writes is pinned, so moving the show out of the command line changed nothing a user reads."""

from __future__ import annotations

import json
from pathlib import Path

from midi_dancer.robot.cli import main

from tests.helpers import short_song

GOLDEN = Path(__file__).resolve().parent / "golden" / "perform-report-keys.txt"


def key_paths(value, prefix: str = "") -> set[str]:
    """Every leaf of a JSON report as `a.b[].c:type` (a list of tables by its first table)."""
    if isinstance(value, dict):
        return set().union(*(key_paths(v, f"{prefix}.{k}" if prefix else k) for k, v in value.items()))
    if isinstance(value, list) and value and isinstance(value[0], dict):
        return key_paths(value[0], prefix + "[]")
    return {f"{prefix}:{type(value).__name__}"}


def test_the_perform_report_keeps_every_key_and_type_it_had(tmp_path, capsys):
    report = tmp_path / "r.json"
    assert main(["perform", short_song(tmp_path), "--sim", "--no-music", "--quiet", "--rig", "arm-torso-4",
                 "--report", str(report)]) == 0
    assert sorted(key_paths(json.loads(report.read_text()))) == GOLDEN.read_text().split(), (
        "the report's schema changed: if on purpose, update tests/golden/perform-report-keys.txt and docs")
    assert capsys.readouterr().out.startswith("performed ")


def test_a_show_request_holds_no_command_line():
    from midi_dancer.robot.rig import load_rig
    from midi_dancer.robot.show.request import ShowRequest

    rig = load_rig("arm-torso-4")
    assert ShowRequest(record="run.npz").record_path(rig) == "run.npz"
    assert ShowRequest(record="run.npz", rigs=2).record_path(rig) == "run-arm-torso-4.npz"

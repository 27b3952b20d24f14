"""Every command line in README.md and docs/*.md is true: it parses as the tool's own command line, and
those that need no hardware, no network and no wall-clock time run on the bundled song (placeholders such
as `song.mid`, `my-rig.toml` and output names made real in a temporary folder) and succeed."""

from __future__ import annotations

import re
import shlex
import shutil
from pathlib import Path

import pytest
from midi_dancer.robot.cli import main
from midi_dancer.robot.cli.command import build_parser
from midi_dancer.robot.rig import CALIBRATION_DIR

from tests.helpers import short_song

ROOT = Path(__file__).resolve().parent.parent
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# The commands run here: offline, quick, and the same on every machine. The others (a real bus, a MIDI
# port, a network, a show in real time, a server that runs until stopped) are parsed only — each is run by
# its own tests (tests/test_perform.py, test_live.py, test_stage.py, test_bringup.py, test_sim.py).
RUN = {"tracks", "melody", "segment", "plan", "plot", "style", "retarget", "demo-song", "rig export", "report"}
SLOW_OPTIONS = {"--preview"}  # a whole song drawn: the previews' own tests draw a few seconds


def command_lines() -> list[tuple[str, str]]:
    """(where, the line) for each `midi-dancer …` line in a code block (printed error lines left out)."""
    found = []
    for document in DOCUMENTS:
        in_block = False
        for number, line in enumerate(document.read_text(encoding="utf-8").splitlines(), 1):
            if line.strip().startswith("```"):
                in_block = not in_block
            elif in_block and line.strip().startswith("midi-dancer ") and not line.strip().startswith("midi-dancer:"):
                found.append((f"{document.relative_to(ROOT)}:{number}", line.strip()))
    return found


def arguments(line: str) -> list[str]:
    """The line's arguments after `midi-dancer`: its comment, a redirection and `[…]` optional marks gone."""
    words = shlex.split(re.sub(r"\[([^\]]*)\]", r"\1", line), comments=True)
    if ">" in words:
        words = words[: words.index(">")]
    return words[1:]


LINES = command_lines()


def test_the_docs_show_commands():
    assert len(LINES) >= 80, len(LINES)  # the extraction works (a change of markup would find none)


@pytest.mark.parametrize(("where", "line"), LINES, ids=[where for where, _ in LINES])
def test_every_command_line_in_the_docs_parses(where, line):
    words = arguments(line)
    parser = build_parser()
    try:
        parser.parse_args(words)
    except SystemExit as done:
        assert done.code == 0, f"{where}: `{line}` does not parse"


def command_name(words: list[str]) -> str:
    return " ".join(words[:2]) if words[:1] == ["rig"] else (words[0] if words else "")


def runnable(line: str) -> bool:
    words = arguments(line)
    return command_name(words) in RUN and not SLOW_OPTIONS & set(words) and "--port" not in words


@pytest.fixture(scope="module")
def a_report(tmp_path_factory) -> Path:
    """A perform report of a short show (the report command is the point, not the show)."""
    folder = tmp_path_factory.mktemp("report")
    report = folder / "run.json"
    assert main(["perform", short_song(folder), "--sim", "--no-music", "--quiet", "--rig", "arm-torso-4",
                 "--report", str(report)]) == 0
    return report


@pytest.fixture
def placeholders(tmp_path, monkeypatch):
    """The docs' placeholders made real in tmp_path, which becomes the working directory: the bundled song
    as song.mid, a copy of the default rig as my-rig.toml, a style file, a report and a trajectory."""
    monkeypatch.chdir(tmp_path)
    assert main(["demo-song", "-o", "song.mid"]) == 0
    for name in ("my-rig.toml", "a.toml", "b.toml", "left.toml", "right.toml"):
        shutil.copy(CALIBRATION_DIR / "upper-body-8.toml", name)
    Path("mine.toml").write_text('base = "calm"\nnod = 4.0\n')
    return tmp_path


@pytest.mark.parametrize(("where", "line"), [(w, line) for w, line in LINES if runnable(line)],
                         ids=[w for w, line in LINES if runnable(line)])
def test_the_docs_commands_that_need_no_robot_run_on_the_bundled_song(where, line, placeholders, a_report, capsys):
    words = arguments(line)
    if command_name(words) == "report":
        shutil.copy(a_report, words[1])
    code = main(words)
    err = capsys.readouterr().err
    assert code == 0, f"{where}: `{line}` exited {code}: {err.strip()[-300:]}"


def test_the_track_table_in_getting_started_is_what_tracks_prints(placeholders, capsys):
    text = (ROOT / "docs" / "getting-started.md").read_text(encoding="utf-8")
    shown = text.split("```sh\nmidi-dancer tracks song.mid\n```", 1)[1].split("```\n", 2)[1]
    assert main(["tracks"]) == 0
    assert capsys.readouterr().out == shown

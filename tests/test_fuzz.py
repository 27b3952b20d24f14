"""A fuzz corpus for every input kind: MIDI bytes, rig TOML, style TOML and argument vectors.

Every run of the CLI (in this process, `robot.cli.main`) must end within its time limit with exit 0,
or exit 2 and one `midi-dancer…: error:` line on stderr (warnings aside) — never a traceback. The budget
is bounded (max_examples per kind, a deadline per run), so it runs in CI; the hand-written case for each
class of the audit is in test_bad_input.py.
"""

from __future__ import annotations

import contextlib
import io
import signal
import sys
from pathlib import Path

import mido
import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from midi_dancer.robot.cli import main
from midi_dancer.robot.rig import CALIBRATION_DIR

from tests.helpers import conductor, note_track

RUN_LIMIT_S = 30  # one CLI run on a fuzzed input (they are small: a few seconds of music)
FUZZ = settings(max_examples=150, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


class RunTooLong(Exception):
    pass


def run_cli(argv: list[str]) -> tuple[int, str]:
    """(exit code, stderr) of one in-process run, stopped with RunTooLong after RUN_LIMIT_S."""
    def too_long(signum, frame):
        raise RunTooLong(f"{argv} ran longer than {RUN_LIMIT_S} s")

    previous = signal.signal(signal.SIGALRM, too_long)
    signal.alarm(RUN_LIMIT_S)
    err, out = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            code = main(argv)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, err.getvalue()


def assert_clean(argv: list[str]) -> int:
    """Run; exit 0, or exit 2 with exactly one error line (warning lines aside). Returns the code."""
    code, err = run_cli(argv)
    lines = [line for line in err.splitlines() if line and ": warning: " not in line]
    assert code in (0, 2), (argv, code, err)
    if code == 2:
        assert len(lines) == 1 and ": error: " in lines[0], (argv, err)
        assert "Traceback" not in err
    assert "\x1b" not in err, "a control character from the input reached the terminal"
    event(f"{argv[0]}: exit {code}")  # --hypothesis-show-statistics shows how many ran clean
    return code


def small_song(path: Path) -> Path:
    melody = [(60 + (k * 5) % 12, k * 0.5, 0.5) for k in range(12)]
    mido.MidiFile(type=1, ticks_per_beat=480, tracks=[conductor(), note_track(melody, name="lead")]).save(path)
    return path


# ---- MIDI bytes ---------------------------------------------------------------------------------------

def seed_midi_bytes() -> bytes:
    buffer = io.BytesIO()
    melody = [(62 + k % 7, k * 0.5, 0.4) for k in range(10)]
    track = note_track(melody, name="tune")
    track.insert(0, mido.MetaMessage("key_signature", key="D"))
    track.insert(0, mido.MetaMessage("text", text="fuzz"))
    mido.MidiFile(type=1, ticks_per_beat=480, tracks=[conductor(signatures=((0, 3, 4),)), track]).save(file=buffer)
    return buffer.getvalue()


SEED_MIDI = seed_midi_bytes()


@st.composite
def mutated_midi(draw) -> bytes:
    """The seed file with bytes flipped, inserted, deleted or set to edge values (0x00, 0x7F, 0xFF)."""
    data = bytearray(SEED_MIDI)
    for _ in range(draw(st.integers(1, 6))):
        at = draw(st.integers(0, len(data) - 1))
        action = draw(st.sampled_from(("flip", "insert", "delete", "edge", "truncate")))
        if action == "flip":
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif action == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
        elif action == "delete" and len(data) > 1:
            del data[at]
        elif action == "edge":
            data[at] = draw(st.sampled_from((0x00, 0x7F, 0x80, 0xFF)))
        elif action == "truncate" and at > 0:
            del data[at:]
    return bytes(data)


@st.composite
def meta_event_midi(draw) -> bytes:
    """A valid file with one meta event of any type and random data in it (broken key or time
    signatures, tempo 0, text of control characters...)."""
    data = bytearray(SEED_MIDI)
    meta_type = draw(st.sampled_from((0x01, 0x03, 0x51, 0x54, 0x58, 0x59, 0x7F, 0x20, 0x21)))
    body = draw(st.binary(min_size=0, max_size=6))
    event = bytes([0x00, 0xFF, meta_type, len(body)]) + body
    start = data.rindex(b"MTrk") + 8  # the first event of the last track
    data[start:start] = event
    data[start - 4 : start] = (int.from_bytes(data[start - 4 : start], "big") + len(event)).to_bytes(4, "big")
    return bytes(data)


@FUZZ
@given(data=st.one_of(mutated_midi(), meta_event_midi(), st.binary(max_size=64)))
def test_fuzzed_midi_files_give_a_plan_or_one_line(tmp_path, data):
    song = tmp_path / "fuzz.mid"
    song.write_bytes(data)
    if assert_clean(["tracks", str(song)]) == 0:
        assert_clean(["retarget", str(song), "--rig", "arm-torso-4", "-o", str(tmp_path / "out.csv")])


# ---- TOML values for rig and style files ---------------------------------------------------------------

text_values = st.text(st.characters(codec="utf-8"), max_size=12) | st.sampled_from(
    ["", "\x1b[2J", "=HYPERLINK(\"x\")", "XL430-W250", "right_elbow", "default", "a" * 2000])
number_values = (st.integers(-(2**63), 2**63 - 1) | st.floats(allow_nan=True, allow_infinity=True)
                 | st.sampled_from([0, -1, 1, 3.5, 1e308, -1e308, 2**53]))
toml_values = st.recursive(
    text_values | number_values | st.booleans(),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(["a", "b", "name"]), inner, max_size=3),
    max_leaves=8,
)


@st.composite
def mutated_table(draw, table: dict) -> dict:
    """`table` with one to three keys (at any depth) given random values, removed, or added."""
    table = tomli_copy(table)
    for _ in range(draw(st.integers(1, 3))):
        holder = table
        while True:  # walk down to a random table
            keys = list(holder)
            if not keys:
                break
            key = draw(st.sampled_from(keys))
            child = holder[key]
            if isinstance(child, list) and child and isinstance(child[0], dict):
                child = draw(st.sampled_from(child))
            if isinstance(child, dict) and draw(st.booleans()):
                holder = child
                continue
            break
        action = draw(st.sampled_from(("set", "set", "delete", "add")))
        if action == "add" or not holder:
            holder[draw(st.sampled_from(["extra", "bus", "joints", "weights", "base"]))] = draw(toml_values)
        elif action == "set":
            holder[key] = draw(toml_values)
        else:
            del holder[key]
    return table


def tomli_copy(value):
    if isinstance(value, dict):
        return {k: tomli_copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [tomli_copy(v) for v in value]
    return value


def toml_text(table: dict) -> str:
    try:
        return tomli_w.dumps(table)
    except (TypeError, ValueError):  # nan keys or values TOML cannot write: write what it can
        return "broken = [" * 3


if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

RIG = tomllib.loads((CALIBRATION_DIR / "arm-torso-4.toml").read_text())
STYLE = {"base": "paper-a", "weights": [1.0, 2.0, 1.0, 1.0], "v": 2.0, "max_segment_notes": 16, "swing": 5.0,
         "sweep_centre": [-180.0, -100.0], "left_rest": [200.0, -280.0, 220.0]}


SETTINGS_FILES = {  # kind → (a valid table to mutate, the command that reads such a file)
    "rig": (RIG, lambda song, path, tmp: ["retarget", song, "--rig", path, "-o", str(tmp / "out.csv")]),
    "style": (STYLE, lambda song, path, tmp: ["plan", song, "--style", path]),
}


@pytest.mark.parametrize("kind", SETTINGS_FILES)
@FUZZ
@given(data=st.data())
def test_fuzzed_settings_files_load_or_give_one_line(tmp_path, kind, data):
    seed, command = SETTINGS_FILES[kind]
    path = tmp_path / f"{kind}.toml"
    path.write_text(toml_text(data.draw(mutated_table(seed))), encoding="utf-8")
    assert_clean(command(str(small_song(tmp_path / "s.mid")), str(path), tmp_path))


@pytest.mark.parametrize("kind", SETTINGS_FILES)
@FUZZ
@given(text=st.text(max_size=200) | st.binary(max_size=200).map(lambda b: b.decode("latin-1")))
def test_any_text_as_a_settings_file_gives_a_result_or_one_line(tmp_path, kind, text):
    path = tmp_path / "any.toml"
    path.write_text(text, encoding="utf-8", errors="surrogateescape")
    assert_clean(SETTINGS_FILES[kind][1](str(small_song(tmp_path / "s.mid")), str(path), tmp_path))


# ---- argument vectors ---------------------------------------------------------------------------------

OFFLINE = {  # commands that need no port or hardware, with the options they take
    "tracks": ["--melody-track", "--rhythm-track", "--json"],
    "melody": ["--melody-track", "--json"],
    "segment": ["--method", "--weights", "--v", "--max-notes", "--max-beats", "--json"],
    "plan": ["--style", "--keys", "--json"],
    "retarget": ["--rig", "-o", "--style"],
    "animate": ["-o", "--fps", "--seconds", "--style"],
    "demo-song": ["-o"],
}
FLAGS = {"--json", "--keys"}
argument_values = st.sampled_from(["0", "-5", "nan", "inf", "1e308", "3.5", "2", "1,1,1,1", "0,0,0,0", "x",
                                   "paper", "optimal", "grid", "arm-torso-4", "missing.toml", "\x1b[31m", "",
                                   "out.txt", "out.csv", "out.bvh", "out.mid", "/nonexistent/out.csv", "-1,2,3,4"])


@st.composite
def argument_vector(draw) -> list[str]:
    command = draw(st.sampled_from(sorted(OFFLINE)))
    argv = [command]
    for option in draw(st.lists(st.sampled_from(OFFLINE[command]), max_size=3, unique=True)):
        argv.append(option)
        if option not in FLAGS:
            argv.append(draw(argument_values))
    if draw(st.booleans()):
        argv.append(draw(argument_values | st.just("SONG")))
    return argv


@settings(max_examples=200, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(argv=argument_vector())
def test_fuzzed_arguments_give_a_result_or_one_line(tmp_path, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    song = small_song(tmp_path / "s.mid")
    assert_clean([str(song) if a == "SONG" else a for a in argv])


@pytest.mark.parametrize("kind", ["midi", "rig", "style"])
def test_the_corpus_finds_what_it_should(tmp_path, kind):
    """The harness itself: a known-bad input is caught as one line (so a fuzz pass is not vacuous)."""
    song = small_song(tmp_path / "s.mid")
    bad = tmp_path / f"bad.{'mid' if kind == 'midi' else 'toml'}"
    bad.write_bytes(b"MThd\x00\x00\x00\x06\x00\x01\x00\x01\x01\xe0MTrk\x00\x00\xff\xff" if kind == "midi"
                    else b"weights = [0, 0, 0, 0]\n" if kind == "style" else b"[bus]\nbaud = 3\n")
    argv = {"midi": ["tracks", str(bad)], "style": ["plan", str(song), "--style", str(bad)],
            "rig": ["retarget", str(song), "--rig", str(bad), "-o", str(tmp_path / "o.csv")]}[kind]
    code, err = run_cli(argv)
    assert code == 2 and len(err.strip().splitlines()) == 1 and str(bad) in err

"""Fixtures: a MIDI file written to a temporary folder, a dummy JACK server (the builders are in
tests/helpers.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

import mido
import pytest

# MuJoCo reads its OpenGL choice when it loads; the tests that import it first get offscreen EGL too, as
# every command does (robot/rig/rig_model.py `require_physics`).
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def write_midi(tmp_path: Path):
    """Save a MidiFile to a temporary file and return its path."""

    def write(midi: mido.MidiFile, name: str = "song.mid") -> Path:
        path = tmp_path / name
        midi.save(path)
        return path

    return write


@pytest.fixture
def jack_server():
    """A dummy JACK server (no sound card needed) for the MIDI port tests; skips when jackd is missing."""
    yield from _dummy_jack(period_frames=64)


@pytest.fixture
def jack_sound_card():
    """A dummy JACK server with a sound card's period (256 frames at 48 kHz: 5.3 ms): the sound tests."""
    yield from _dummy_jack(period_frames=256)


def _dummy_jack(period_frames: int):
    if shutil.which("jackd") is None:
        pytest.skip("jackd is not installed (apt-get install jackd2): no JACK test")
    # -S (synchronous): the server waits for every client each cycle. In JACK2's default asynchronous
    # mode a client that is late on a busy machine has its cycle dropped — notes were lost that way
    # (about 1 in 60 on 2 loaded cores); -t gives a starved client time before it is thrown out.
    proc = subprocess.Popen(["jackd", "-S", "-t", "5000", "--no-realtime", "-d", "dummy", "-r", "48000",
                             "-p", str(period_frames)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.5)
    if proc.poll() is not None:
        pytest.skip("jackd did not start here")
    yield
    proc.terminate()
    proc.wait(timeout=5)


# A test that runs against the clock — a simulated bus served in real time, a MIDI port, the command
# line in a process of its own — is marked `realtime`, so `pytest -m "not realtime"` is a fast suite
# whose outcome does not depend on how busy the machine is. Marked by hand (@pytest.mark.realtime), or
# found here by what its code uses:
REALTIME_CODE = ("PtyServer", "SimProcess", "subprocess", "jack_server", "jack_sound_card", "setup(", "run_live(", "perform(",
                 "watchdog_armed", "keep_writing_goals", "bus_session", "--sim", "perform_cli", "cli(")


# Run alone (`make test`'s second pass, `pytest -m serial`), not beside another test: the tests that
# measure timing to the millisecond (the twin's beat arrival, Link's shared beat, the synth's notes in
# time, music sent early by a port's latency) and those that hold a machine-wide resource (the JACK
# server, a private network namespace). Found by what their code uses, as `realtime` is.
SERIAL_CODE = ("jack_server", "jack_sound_card", "require_private_network(", "goes_out_early", "notes_in_time",
               "measures_the_twins_tracking_lag", "measures_the_twins_load")  # (the twin's replays elsewhere run on no clock: in parallel)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    import inspect

    for item in items:
        function = getattr(item, "function", None)
        if function is None:
            continue
        fixtures = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})  # what it uses counts too
        functions = [function] + [definition.func for definitions in fixtures.values() for definition in definitions]
        code = item.name
        for part in functions:
            try:
                code += inspect.getsource(part)
            except (OSError, TypeError):
                continue
        if any(name in code for name in SERIAL_CODE):
            item.add_marker(pytest.mark.serial)
        if not item.get_closest_marker("realtime") and any(name in code for name in REALTIME_CODE):
            item.add_marker(pytest.mark.realtime)

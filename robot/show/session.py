"""What every show shares, whatever asked for it (perform, live, the desk): the bus (real, or the simulator
started in a process of its own), the signals that stop a show, how a show ended and its JSON report."""

from __future__ import annotations

import contextlib
import json
import signal
import sys
from collections.abc import Iterator
from typing import Any

from midi_dancer.errors import EXIT_OK, EXIT_USER_ERROR, MidiDancerError
from midi_dancer.planner.inputs import printable

from ..bus.driver import DynamixelBus
from ..output_file import replacing
from ..realtime import refusal
from ..rig import Rig
from ..rig.rig_model import require_physics
from ..safety import StopRequest
from ..sim import SimProcess, parse_faults, save_recording
from ..stop_signals import ENDING_SIGNALS, describe, detach_terminal, die_with_parent


def outcome(report: Any, failure: MidiDancerError | None) -> dict:
    """How a show ended, for its JSON report: `exit_code` and the report's figures (or, when it failed
    before anything moved, `ended: start-up failed: …`)."""
    return {"exit_code": getattr(failure, "exit_code", 0),
            **(report.as_dict() if report is not None else {"ended": f"start-up failed: {failure}"})}


def write_report(path: str | None, result: dict) -> None:
    """The report as JSON at `path` (when given)."""
    if not path:
        return
    with replacing(path) as temporary:
        temporary.write_text(json.dumps(result, indent=2, default=float))


def stall_summary(server: SimProcess) -> dict:
    """How often and how long the simulator itself did not run (a busy machine): its record is less
    exact there, and a Bus Watchdog does not count those gaps against the controller."""
    return {"count": len(server.stalls), "max_ms": round(1000 * max(server.stalls, default=0.0), 1)}


NOTABLE_STALL_MS = 20.0  # a simulator stall this long is worth a line in the summary
BUSY_OVERRUN_SHARE = 0.05  # more than this share of frames late: the machine was too busy for the loop


def print_busy_machine(result: dict, stalls: dict | None) -> None:
    """After perform's and live's summary (`result`: the report's figures): a warning on stderr when
    control frames were written late (overruns: the machine was too busy for the loop; dropped frames:
    passed over to catch up), a note when the loop ran without the real-time scheduling it asked for
    (robot/realtime.py), and a line when the simulator itself was starved of CPU (`stall_summary`) —
    the machine, not the servos, was the trouble."""
    frames, overruns, dropped = result["frames"], result["overruns"], result.get("dropped_frames", 0)
    if frames and overruns > BUSY_OVERRUN_SHARE * frames:
        skipped = f" ({dropped} passed over to keep up with the music)" if dropped else ""
        print(f"midi-dancer: warning: {overruns} of {frames} control frames were written late{skipped}: this "
              "machine was too busy for the control loop (close other programs, or lower the rig's "
              "bus.control_hz)", file=sys.stderr)
    refused = refusal(result.get("realtime", ""))
    if refused:
        print(f"midi-dancer: note: no real-time scheduling for the control loop ({refused}): on a busy machine "
              "the beat can slip — allow it as docs/performing.md \"Real-time on a laptop\" shows",
              file=sys.stderr)
    if stalls and stalls["max_ms"] >= NOTABLE_STALL_MS:
        print(f"the simulator itself was starved of CPU {stalls['count']} times (longest {stalls['max_ms']:.0f} "
              "ms): a busy machine, not the servos; its truth is less exact there")


def save_record(path: str | None, server: SimProcess | None) -> str | None:
    """The simulator's record as NPZ at `path` (with --record), once the simulator has stopped; returns
    why it could not be written (None when it was, or none was asked for) — the show's own outcome and
    report must not be lost to it."""
    if path and server is not None and server.recording is not None:
        try:
            save_recording(path, server.recording, server.started_at)
        except (OSError, MidiDancerError) as exc:
            return f"{path}: cannot write ({getattr(exc, 'strerror', None) or exc})"
    return None


def finish_show(report_path: str | None, result: dict, failure: MidiDancerError | None,
                problems: list[str] | None = None) -> int:
    """End a show's command; returns its exit code — the show's own. A safety stop's line comes first;
    an output that could not be written (`problems`, the report) is a warning after it, and the report
    then goes to stderr as JSON. After a show that ended well, an output not written is exit code 2."""
    problems = [p for p in (problems or []) if p]
    if failure is not None:
        print(f"midi-dancer: error: {printable(str(failure))}", file=sys.stderr)
    try:
        write_report(report_path, result)
    except MidiDancerError as exc:
        problems.append(f"{exc} — the report follows on stderr as JSON")
        report_lost = True
    else:
        report_lost = False
    for problem in problems:
        print(f"midi-dancer: warning: {printable(problem)}", file=sys.stderr)
    if report_lost:
        print(json.dumps(result, default=float), file=sys.stderr)
    if failure is not None:
        return failure.exit_code
    return EXIT_USER_ERROR if problems else EXIT_OK


@contextlib.contextmanager
def bus_session(rig: Rig, port: str | None, sim: bool, faults: str | None = None,
                record: bool = False, physics: bool = False,
                variant: int | None = None) -> Iterator[tuple[DynamixelBus, SimProcess | None]]:
    """The open bus (on `port`, or on a simulated rig when `sim`; its physical twin with `physics`, drawn
    from seed `variant` when given: robot/sim/variant.py), closed
    (and the simulator stopped) after. With `record`, the stopped simulator's `recording` holds its 1 kHz truth."""
    if physics:
        require_physics()
    plan = parse_faults(faults)
    missing = sorted(plan.servo_ids() - {j.servo_id for j in rig.joints})
    if missing:
        ids = ", ".join(str(j.servo_id) for j in rig.joints)
        raise MidiDancerError(f"--faults: servo {missing[0]} is not on the rig {rig.name} (its servos: {ids})")
    server = SimProcess(rig, plan, record, physics, variant).start() if sim else None
    try:
        bus = DynamixelBus.open(rig, port_name=server.path if server else port)
    except BaseException:
        if server is not None:
            server.stop()
        raise
    try:
        yield bus, server
    finally:
        with contextlib.suppress(Exception):
            bus.close()
        if server is not None:
            server.stop()


@contextlib.contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """A stop request made by any signal that ends a process — Ctrl-C, SIGTERM, SIGHUP (the terminal
    closed, the parent died), SIGQUIT (robot/stop_signals.py) — from the moment a show is asked for:
    the show then stops safely wherever it is (before the robot moved: it does not move; during the song:
    a ramp to rest); a second one during the ramp to rest turns torque off where the robot is. The old
    handlers come back after."""
    stop = StopRequest()

    def on_signal(signum: int, frame: object) -> None:
        if hasattr(signal, "SIGHUP") and signum == signal.SIGHUP:
            detach_terminal()  # its lines would fail with EIO half way through the safe stop
        stop.request(None if signum in (signal.SIGINT, signal.SIGTERM) else describe(signum))

    die_with_parent()
    previous = {sig: signal.signal(sig, on_signal) for sig in ENDING_SIGNALS}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)

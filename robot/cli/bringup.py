"""Rig bring-up commands: `midi-dancer scan`, `check`, `calibrate` and `setup`."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses

from midi_dancer.errors import EXIT_NOT_READY, MidiDancerError

from ..bus.scan import ALL_BAUDS, scan
from ..dynamixel.control_table import FACTORY_BAUD
from .commands import summary
from .output import format_table, print_json


def register(sub: argparse._SubParsersAction) -> None:
    register_scan(sub)
    register_check(sub)
    register_calibrate(sub)
    register_setup(sub)


def register_scan(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("scan", help=summary("scan"))
    parser.add_argument("--port", required=True, metavar="DEV", help="serial port, e.g. /dev/ttyUSB0")
    parser.add_argument("--baud", default=f"{FACTORY_BAUD},1000000", metavar="B1,B2|all",
                        help=f"baud rates to try (default {FACTORY_BAUD},1000000; 'all' for every Dynamixel rate)")
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.set_defaults(handler=run_scan)


def parse_bauds(text: str) -> tuple[int, ...]:
    if text.strip().lower() == "all":
        return ALL_BAUDS
    try:
        bauds = tuple(int(part) for part in text.split(","))
    except ValueError:
        bauds = ()
    if not bauds or any(b not in ALL_BAUDS for b in bauds):
        raise MidiDancerError(f"--baud: expected rates from {', '.join(map(str, ALL_BAUDS))} or 'all', got {text!r}")
    return bauds


def run_scan(args: argparse.Namespace) -> int:
    bauds = parse_bauds(args.baud)
    found = scan(args.port, bauds)
    if args.json:
        print_json({"port": args.port, "bauds": list(bauds), "servos": [s.as_dict() for s in found]})
        return 0
    if not found:
        print(f"{args.port}: no servo answered at {', '.join(map(str, bauds))} baud")
        return EXIT_NOT_READY
    rows = [(s.servo_id, s.model, s.firmware, s.baud, s.position_ticks, s.voltage_v, s.temperature_c, s.errors)
            for s in found]
    print(format_table(("ID", "model", "firmware", "baud", "position", "volts", "°C", "errors"), rows))
    return 0


def _add_rig_bus_options(parser: argparse.ArgumentParser) -> None:
    from .common import add_rig_option, add_twin_options

    add_rig_option(parser)
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--port", metavar="DEV", help="serial port (default: the rig file's)")
    where.add_argument("--sim", action="store_true", help="use the simulated bus instead")
    add_twin_options(parser)


@contextlib.contextmanager
def rig_bus(rig, args: argparse.Namespace):
    """The rig's bus, open: the real port, or (with --sim) a simulated bus served for the duration."""
    from ..show.session import bus_session
    from .common import check_twin_options

    check_twin_options(args)
    with bus_session(rig, args.port, args.sim, physics=args.physics, variant=args.variant) as (bus, _):
        yield bus


def register_check(sub: argparse._SubParsersAction) -> None:
    from .common import add_style_option

    parser = sub.add_parser("check", help=summary("check"))
    _add_rig_bus_options(parser)
    parser.add_argument("--song", metavar="SONG.mid",
                        help="the song whose dance the rig's servos are checked for (default: the bundled song)")
    add_style_option(parser)
    parser.add_argument("--motion", action="store_true",
                        help="also move each joint through calibrate's ramps (the robot moves, ~30 s) and say "
                             "whether the rig file's compensation still describes it")
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.set_defaults(handler=run_check)


def run_check(args: argparse.Namespace) -> int:
    from ..bus.check import check_rig
    from ..rig import load_rig

    rig = load_rig(args.rig)
    motion = _motion_finding(rig, args)  # (a bad song or style is one line before the bus is opened)
    with rig_bus(rig, args) as bus:
        findings = check_rig(bus) + [motion]
        if args.motion:
            findings += _tracking(bus, findings)
    fails = sum(f.level == "fail" for f in findings)
    warnings = sum(f.level == "warning" for f in findings)
    verdict = "NOT READY" if fails else "READY" + (" (with warnings)" if warnings else "")
    if args.json:
        print_json({"rig": rig.name, "source": rig.source, "verdict": "NOT READY" if fails else "READY",
                    "failing": fails, "warnings": warnings, "servos": len(rig.joints),
                    "findings": [f.as_dict() for f in findings]})
    else:
        for f in findings:
            print(f"{f.level.upper():8s} {f.subject}: {f.text}")
        print(f"verdict: {verdict}: {fails} failing, {warnings} warning{'s' * (warnings != 1)}, "
              f"{len(rig.joints)} servos")
    return EXIT_NOT_READY if fails else 0


def _tracking(bus, findings: list) -> list:
    """`--motion`: the tracking findings (robot/bus/tracking_check.py), or why the robot was not moved."""
    from ..bus.check import Finding
    from ..bus.tracking_check import tracking_findings

    if any(f.level == "fail" for f in findings):
        return [Finding("warning", "compensation", "not checked: the robot is not moved while a check fails")]
    return tracking_findings(bus)


def _motion_finding(rig, args: argparse.Namespace):
    """Whether the rig's servos can dance the song (--song, else the bundled one) in the --style as planned:
    the feasibility verdict, a warning when the dance is too fast for them."""
    from ..bus.check import Finding
    from ..show.parts import prepare_part
    from ..show.request import ShowRequest, named_style
    from .common import song_from_args

    song = song_from_args(args)
    verdict = prepare_part(song, rig, named_style(args.style), ShowRequest(), shared=False,
                           style_name=args.style).verdict  # (as perform plans it)
    text = verdict.line().removeprefix("feasibility: ") + f" ({song.source}, style {args.style})"
    return Finding("warning" if verdict.level == "too fast" else "ok", "dance", text)


def register_calibrate(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("calibrate", help=summary("calibrate"))
    _add_rig_bus_options(parser)
    parser.add_argument("--latency", action="store_true", help="measure write-to-motion latency, store it")
    parser.add_argument("--joint", metavar="NAME", help="calibrate only this joint (default: all, in turn)")
    parser.set_defaults(handler=run_calibrate)


def run_calibrate(args: argparse.Namespace) -> int:
    from ..rig import load_rig, resolve_rig_path
    from ..rig.rig_file import refuse_default_rig

    rig = load_rig(args.rig)
    path = resolve_rig_path(args.rig)
    refuse_default_rig(path)  # before any hand step: a default rig is never written
    with rig_bus(rig, args) as bus:
        if args.latency:
            _calibrate_latency(bus, path)
        else:
            _calibrate_by_hand(bus, rig, path, args.joint)
    return 0


def _calibrate_latency(bus, path) -> None:
    from ..bus.latency import (
        lag_beyond,
        load_fit_line,
        measure_latency,
        measure_tracking_lag,
        rig_latency_ms,
        tracked_delay_s,
        write_latency,
    )
    from ..rig.feedforward import model_available
    from ..rig.identify import fit_load

    results = measure_latency(bus)
    steps = max((len(v) for v in results.values()), default=0)
    print("write → motion latency of a step, each try (ms):")
    print(format_table(("joint", *(f"#{n + 1}" for n in range(steps))),
                       [(name, *(f"{v:.1f}" for v in values)) for name, values in results.items()]))
    latency = rig_latency_ms(results)
    period_ms = 1000.0 / bus.rig.control_hz
    print(f"latency_ms = {latency:.1f} (the median): perform sends every command this much early")
    sweeps = [] if model_available() else None  # the ramps' samples, for the model's load
    lags = measure_tracking_lag(bus, sweeps=sweeps)
    beyond = {name: dataclasses.replace(lag, lag_ms=lag_beyond(lag.lag_ms, latency, bus.rig.control_hz))
              for name, lag in lags.items()}
    print(f"tracking a moving goal: what each joint trails beyond the latency and one control period "
          f"({period_ms:.0f} ms, which perform leads by already) is its tracking_lag_ms:")
    print(format_table(("joint", "trails by (ms)", "tracking_lag_ms (written)", "friction_offset_deg (written)"),
                       [(name, f"{lags[name].lag_ms:.1f}", f"{lag.lag_ms:.1f}", f"{lag.friction_deg:.2f}")
                        for name, lag in beyond.items()]))
    fit = fit_load(bus.rig, sweeps, tracked_delay_s(latency, bus.rig.control_hz)) if sweeps else None
    if fit is None:
        print("the model's load: not fitted (needs MuJoCo: pip install mujoco); compensation stays as it is")
    else:
        print(load_fit_line(bus.rig, fit))
    print(f"written to {write_latency(path, latency, beyond, fit)}")


def _calibrate_by_hand(bus, rig, path, only: str | None) -> None:
    import sys
    import threading

    from ..bus.calibrate import calibrate_joint, write_calibration

    joints = [j for j in rig.joints if only is None or j.name == only]
    if not joints:
        raise MidiDancerError(f"no joint named {only!r} in {path}")

    def prompt(text: str, reading) -> None:
        print(text)
        done = threading.Event()

        def show() -> None:
            while not done.wait(0.2):
                with contextlib.suppress(Exception):  # a missed reading only skips one update
                    print(f"\r  now at tick {reading():5d} ", end="", file=sys.stderr, flush=True)

        if sys.stdin.isatty():
            threading.Thread(target=show, daemon=True).start()
        sys.stdin.readline()
        done.set()

    for joint in joints:
        result = calibrate_joint(bus, joint, prompt)
        write_calibration(path, result)
        print(f"{joint.name}: zero_tick {result.zero_tick}, direction {result.direction:+d}, "
              f"limits {result.min_deg:g}…{result.max_deg:g}° written to {path}")


def register_setup(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("setup", help=summary("setup"))
    parser.add_argument("--port", required=True, metavar="DEV", help="serial port")
    parser.add_argument("--id", type=int, required=True, help="the ID to give it")
    parser.add_argument("--baud", type=int, help="the baud rate to give it (default: keep)")
    parser.add_argument("--from-id", type=int, default=1, help="its ID now (default 1, a new servo)")
    parser.add_argument("--from-baud", type=int, default=FACTORY_BAUD,
                        help=f"its baud rate now (default {FACTORY_BAUD})")
    parser.add_argument("--yes", action="store_true", help="do not ask before writing")
    parser.set_defaults(handler=run_setup)


def run_setup(args: argparse.Namespace) -> int:
    import sys

    from ..bus.setup import setup_servo

    def confirm(question: str) -> bool:
        if args.yes:
            return True
        print(question, end="", flush=True)
        answer = sys.stdin.readline().strip().lower()
        return answer in ("y", "yes")

    print(setup_servo(args.port, args.id, args.baud, args.from_id, args.from_baud, confirm))
    return 0

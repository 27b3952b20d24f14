"""The stop paths of issue "The robot is safe on every path", replayed from outside: each case runs the
command in a process of its own on the simulated bus (arm-torso-4, the bundled song) and reads how it
ended — exit code, the report's `ended`, and from the simulator's 1 kHz record whether torque was off at
the end, how far from rest the robot ended and its fastest joint against its speed limit.

Run: `.venv/bin/python bench/stop_paths.py` (about 4 minutes; prints JSON). `--tree DIR` runs another
version of midi-dancer: DIR holds a `midi_dancer` package (e.g. a shim whose planner/ and robot/ link
into an old checkout), put first on PYTHONPATH — that is how the before/after table in
docs/benchmarks.md was made.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RIG = "arm-torso-4"
SIGNAL_AT_S = 3.5  # after the bus opened: mid-song (the start ramp takes about a second)


class Run:
    def __init__(self, env: dict, argv: list[str], tmp: Path, record: bool = True) -> None:
        self.report, self.record = tmp / "report.json", tmp / "record.npz"
        for stale in (self.report, self.record):
            if stale.exists() and not stale.is_dir():
                stale.unlink()
        extra = ["--record", str(self.record)] if record else []
        self.proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", *argv, *extra],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        self.lines: list[str] = []
        self.opened: float | None = None
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            if "(simulated)" in line and self.opened is None:
                self.opened = time.monotonic()
            self.lines.append(line.rstrip())

    def wait_open(self, timeout: float = 90.0) -> bool:
        deadline = time.monotonic() + timeout
        while self.opened is None and self.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        return self.opened is not None

    def end(self, timeout: float = 120.0) -> dict:
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = "killed (hung)"
        time.sleep(0.1)
        out = {"exit": code, "last_line": self.lines[-1][:160] if self.lines else None}
        try:
            out["ended"] = json.loads(self.report.read_text())["ended"]
        except (OSError, ValueError, KeyError):
            out["ended"] = None
        out.update(record_figures(self.record, self.report))
        return out


def record_figures(path: Path, report: Path | None = None) -> dict:
    """From a simulator record: torque at the end, the farthest joint from rest, the fastest joint (and,
    with the report, the fastest in the start ramp, whose own limit is 0.3 of the joint's)."""
    if not path.is_file():
        return {"record": "none (the controller did not write it)"}
    from midi_dancer.robot.rig import load_rig
    from midi_dancer.robot.sim.record import load_recording

    rig = load_rig(RIG)
    rec = load_recording(path)
    t, ticks = rec["t_s"], rec["position_ticks"].astype(float)
    step = max(1, int(round(0.02 / np.median(np.diff(t)))))
    speed = np.abs(np.diff(ticks[::step], axis=0)) * 360 / 4096 / np.diff(t[::step])[:, None]
    limits = np.array([j.max_velocity_dps for j in rig.joints])
    ramp = {}
    try:
        figures = json.loads(report.read_text()) if report is not None else {}
        end = figures["performance_start"] - float(rec["started_at_s"])
        inside = (t[::step][1:] >= end - figures["start_ramp_s"]) & (t[::step][1:] <= end)
        if figures.get("start_ramp_s") and inside.any():
            ramp["ramp_fastest_vs_limit"] = round(float((speed[inside].max(axis=0) / limits).max()), 2)
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return {**ramp, "torque_on_at_end": int(rec["torque"][-1].sum()),
            "end_from_rest_deg": round(float((np.abs(ticks[-1] - rig.rest_ticks()) * 360 / 4096).max()), 1),
            "fastest_vs_limit": round(float((speed.max(axis=0) / limits).max()), 2),
            "travel_deg": round(float((np.abs(ticks - ticks[0]).max()) * 360 / 4096), 1)}


def perform_argv(tmp: Path, *extra: str) -> list[str]:
    return ["perform", "--sim", "--rig", RIG, "--no-music", "--quiet", "--report", str(tmp / "report.json"), *extra]


def children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def signal_mid_song(env, tmp, sig) -> dict:
    run = Run(env, perform_argv(tmp), tmp)
    if run.wait_open():
        time.sleep(SIGNAL_AT_S)
        run.proc.send_signal(sig)
    return run.end()


def ctrl_c_in_start_up(env, tmp) -> dict:
    run = Run(env, perform_argv(tmp), tmp)
    deadline = time.monotonic() + 60
    while not children(run.proc.pid) and time.monotonic() < deadline:
        time.sleep(0.001)
    run.proc.send_signal(signal.SIGINT)
    time.sleep(0.2)
    run.proc.send_signal(signal.SIGINT)
    return run.end()


def plain(env, tmp, *extra) -> dict:
    return Run(env, perform_argv(tmp, *extra), tmp).end()


def sigterm_planning(env, tmp) -> dict:
    script = ("import sys, time\ntry:\n    import midi_dancer.robot.show.parts as p\n"
              "except ImportError:  # (a commit before the show room)\n    import midi_dancer.robot.cli.perform as p\n"
              "real = p.plan_song\n"
              "def slow(*a, **k):\n    print('planning', file=sys.stderr, flush=True); time.sleep(3)\n"
              "    return real(*a, **k)\np.plan_song = slow\n"
              "try:\n    from midi_dancer.robot.stop_signals import interrupt_on_signals; interrupt_on_signals()\n"
              "except ImportError:\n    pass\nfrom midi_dancer.robot.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    proc = subprocess.Popen([sys.executable, "-c", script, *perform_argv(tmp)], stderr=subprocess.PIPE, text=True,
                            env=env)
    proc.stderr.readline()
    proc.terminate()
    err = proc.communicate(timeout=60)[1].strip().splitlines()
    return {"exit": proc.returncode, "last_line": err[-1][:160] if err else None}


def report_dev_zero(env, tmp) -> dict:
    def cap() -> None:  # 3 GB of address space: the old reader grew until the OOM killer came
        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))

    began = time.monotonic()
    run = subprocess.run([sys.executable, "-m", "midi_dancer.robot.cli", "report", "/dev/zero", "-o",
                          str(tmp / "r.png")], capture_output=True, text=True, env=env, preexec_fn=cap, timeout=300)
    last = run.stderr.strip().splitlines()[-1][:160] if run.stderr.strip() else None
    return {"exit": run.returncode, "last_line": last, "seconds": round(time.monotonic() - began, 1)}


def report_folder_after_safety_stop(env, tmp) -> dict:
    folder = tmp / "in-the-way.json"
    folder.mkdir(exist_ok=True)
    run = Run(env, ["perform", "--sim", "--rig", RIG, "--no-music", "--quiet", "--faults", "overheat=2@3",
                    "--report", str(folder)], tmp, record=False)
    out = run.end()
    out["stop_line_first"] = next((line[:100] for line in run.lines if line.startswith("midi-dancer: error")), None)
    return out


def symlinked_report(env, tmp) -> dict:
    target = Path("/dev/shm") / f"stop-paths-{os.getpid()}.json"
    target.write_text("{}")
    link = tmp / "linked.json"
    if link.exists() or link.is_symlink():
        link.unlink()
    link.symlink_to(target)
    try:
        run = Run(env, ["perform", "--sim", "--rig", RIG, "--no-music", "--quiet", "--report", str(link)], tmp,
                  record=False)
        out = run.end()
        out["report_written"] = target.read_text() != "{}"
    finally:
        target.unlink()
    return out


def rig_as_report(env, tmp) -> dict:
    rig = tmp / "myrig.json"
    rig.write_bytes((ROOT / "calibration" / f"{RIG}.toml").read_bytes())
    before = rig.read_bytes()
    run = subprocess.run([sys.executable, "-m", "midi_dancer.robot.cli", "perform", "--sim", "--rig", str(rig),
                          "--no-music", "--quiet", "--report", str(rig)], capture_output=True, text=True,
                         env=env, timeout=300)
    return {"exit": run.returncode, "rig_file_kept": rig.read_bytes() == before}


def desk(env, tmp) -> dict:
    """A stage on loopback: a 500-character style name; a long /load and /status meanwhile; 2000 junk packets."""
    from midi_dancer.robot.show.desk_osc import encode
    from pythonosc.osc_packet import OscPacket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "stage", "--sim", "--no-music", "--rig",
                             RIG, "--osc-port", str(port), "--osc-token", "T", "--for", "300"],
                            stderr=subprocess.PIPE, text=True, env=env)
    lines: list[str] = []
    proc.stderr.readline()
    threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True).start()
    out: dict = {}
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.settimeout(5)

        def cue(address, *args):
            sock.sendto(encode(address, ["T", *args]), ("127.0.0.1", port))
            try:
                return list(next(iter(OscPacket(sock.recvfrom(65536)[0]).messages)).message.params)
            except TimeoutError:
                return None

        cue("/midi-dancer/style", "x" * 500)
        time.sleep(0.5)
        out["alive_after_long_style_name"] = proc.poll() is None
        if proc.poll() is None:
            sys.path.insert(0, str(ROOT))
            from tests.helpers import conductor, make_midi, note_track

            song = tmp / "long.mid"
            make_midi(conductor(), note_track([(60 + (k * 7) % 24, k * 0.25, 0.25) for k in range(40_000)])).save(song)
            sock.settimeout(120)
            began = time.monotonic()
            cue("/midi-dancer/load", str(song))
            load_reply_s = time.monotonic() - began
            began = time.monotonic()
            cue("/midi-dancer/status")
            out["load_reply_s"] = round(load_reply_s, 2)
            out["status_during_load_s"] = round(time.monotonic() - began, 2)
            before = len(lines)
            for _ in range(2000):
                sock.sendto(b"junk", ("127.0.0.1", port))
            time.sleep(1.0)
            out["log_lines_for_2000_junk_packets"] = len(lines) - before
            began = time.monotonic()
            proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=300)
    except subprocess.TimeoutExpired:
        proc.kill()
    out["ctrl_c_to_exit_s"] = round(time.monotonic() - began, 1) if "load_reply_s" in out else None
    return out


CASES = {
    "SIGHUP mid-song": lambda env, tmp: signal_mid_song(env, tmp, signal.SIGHUP),
    "SIGQUIT mid-song": lambda env, tmp: signal_mid_song(env, tmp, signal.SIGQUIT),
    "SIGTERM while planning": sigterm_planning,
    "Ctrl-C in start-up, again 0.2 s later": ctrl_c_in_start_up,
    "start ramp on a lossy bus (drop=0.1, seed 1)": lambda env, tmp: plain(env, tmp, "--faults", "drop=0.1,seed=1"),
    "start ramp on a lossy bus (drop=0.1, seed 2)": lambda env, tmp: plain(env, tmp, "--faults", "drop=0.1,seed=2"),
    "late replies (late=0.05, seed 1)": lambda env, tmp: plain(env, tmp, "--faults", "late=0.05,seed=1"),
    "late replies (late=0.05, seed 2)": lambda env, tmp: plain(env, tmp, "--faults", "late=0.05,seed=2"),
    "three servos limp at 4 s": lambda env, tmp: plain(env, tmp, "--faults", "limp=2@4,limp=3@4,limp=4@4"),
    "a joint blocked at 4 s": lambda env, tmp: plain(env, tmp, "--faults", "block=3@4"),
    "a fault for servo 99": lambda env, tmp: plain(env, tmp, "--faults", "silent=99@1"),
    "report /dev/zero": report_dev_zero,
    "a folder named like the report, after a safety stop": report_folder_after_safety_stop,
    "a report symlinked across filesystems": symlinked_report,
    "--rig myrig.json --report myrig.json": rig_as_report,
    "the desk": desk,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", help="a folder holding the midi_dancer package to run (default: this checkout's)")
    parser.add_argument("--only", nargs="*", help="run only the cases whose names contain these words")
    args = parser.parse_args()
    env = dict(os.environ)
    if args.tree:
        env["PYTHONPATH"] = os.pathsep.join([args.tree, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    results = {}
    for name, case in CASES.items():
        if args.only and not any(word in name for word in args.only):
            continue
        with tempfile.TemporaryDirectory() as tmp:
            try:
                results[name] = case(env, Path(tmp))
            except Exception as exc:  # noqa: BLE001 - a case that cannot run is a finding too
                results[name] = {"error": f"{type(exc).__name__}: {exc}"}
        print(f"{name}: {results[name]}", file=sys.stderr, flush=True)
    print(json.dumps({"tree": args.tree or "this checkout", "date": time.strftime("%Y-%m-%d"),
                      "results": results}, indent=2))


if __name__ == "__main__":
    main()

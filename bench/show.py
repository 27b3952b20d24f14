"""A show with several robots and a DAW: two `perform --sim --link` processes and a Link peer acting as
the DAW (tests/link_show.py), inside a private network namespace with only loopback (Link discovers
peers by multicast: never on the machine's real network); and OSC stage control under a flood.

- Two robots: the offset between their true arrivals at each beat's pose (each simulator's 1 kHz
  truth, on the one monotonic clock), p95 over the beats of a run — goal ≤ 5 ms; median over runs.
- Tempo change: the session goes 120 → 90 BPM after 8 bars; how late the first robot arrives against
  the plan placed on the DAW's timeline, before, in the first bar after, and after — followed within
  one bar when the first bar after is as close as before.
- OSC: `midi-dancer stage --sim --osc-token …` on 127.0.0.1, 1000 malformed packets (noise, valid ones
  cut short, broken type tags, broken bundles), then `status`: every packet answered (an error, or —
  a packet cut short that is still a whole message with the token — its command's reply, listed), the
  stage alive and idle, no show started.

Prints JSON. Run: `.venv/bin/python bench/show.py [--runs N] [--song FILE.mid]` (a run ~1 minute).
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from midi_dancer.robot.show.desk_osc import encode  # noqa: E402
from pythonosc.osc_packet import OscPacket  # noqa: E402

from tests.link_show import in_private_network, private_network_unavailable  # noqa: E402

DEFAULT_SONG = ROOT.parent / "shared" / "midi" / "leadSheet__fosterBrownHair_arranged.mid"  # 120 BPM, 4/4, 70 s
MALFORMED = 1000
TOKEN = "bench-secret"


def second_rig(folder: Path) -> Path:
    from midi_dancer.robot.rig import CALIBRATION_DIR

    lines = (CALIBRATION_DIR / "upper-body-8.toml").read_text().splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("name ="))
    lines[first] = 'name = "second-robot"'
    path = folder / "second.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def link_run(song: Path, folder: Path) -> dict:
    run = subprocess.run(in_private_network([sys.executable, "-m", "tests.link_show", str(folder), "--song", str(song),
                                             "--rig", "upper-body-8", "--rig", str(second_rig(folder)),
                                             "--tempo", "120", "--change-to", "90", "--change-after", "8",
                                             "--stop-after", "4"]),
                         capture_output=True, text=True, timeout=600, cwd=ROOT)
    if run.returncode:
        raise RuntimeError(run.stderr[-2000:])
    return json.loads(run.stdout.strip().splitlines()[-1])


def malformed_packets(rng: random.Random) -> list[bytes]:
    valid = [encode("/midi-dancer/start", [TOKEN, 3]), encode("/midi-dancer/load", [TOKEN, "a.mid"]),
             encode("/midi-dancer/stop", [TOKEN])]
    out = []
    for n in range(MALFORMED):
        kind = n % 4
        if kind == 0:
            out.append(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64))))
        elif kind == 1:
            source = rng.choice(valid)
            out.append(source[: rng.randrange(1, len(source))])
        elif kind == 2:
            out.append(b"/midi-dancer/start\x00\x00," + bytes(rng.randrange(256) for _ in range(rng.randrange(40))))
        else:
            out.append(b"#bundle\x00" + bytes(rng.randrange(256) for _ in range(rng.randrange(8, 48))))
    return out


def osc_flood() -> dict:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    stage = subprocess.Popen([sys.executable, "-m", "midi_dancer.robot.cli", "stage", "--sim", "--no-music",
                              "--osc-port", str(port), "--osc-token", TOKEN, "--for", "300"],
                             stderr=subprocess.PIPE, text=True)
    try:
        stage.stderr.readline()  # listening
        errors, took, accepted = 0, [], []
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as desk:
            desk.settimeout(10)
            for packet in malformed_packets(random.Random(19)):
                began = time.perf_counter()
                desk.sendto(packet, ("127.0.0.1", port))
                message = next(iter(OscPacket(desk.recvfrom(65536)[0]).messages)).message
                took.append((time.perf_counter() - began) * 1000.0)
                if message.params[1:2] == ["error"]:
                    errors += 1
                else:  # a packet cut short that is still a whole message, token and all
                    accepted.append(f"{message.address} {message.params[:2]}")
            desk.sendto(encode("/midi-dancer/status", [TOKEN]), ("127.0.0.1", port))
            status = json.loads(next(iter(OscPacket(desk.recvfrom(65536)[0]).messages)).message.params[0])
        alive = stage.poll() is None
    finally:
        stage.send_signal(2)
        stage.wait(timeout=30)
    return {"packets": MALFORMED, "error_replies": errors, "accepted": accepted, "stage_alive_after": alive,
            "state_after": status["state"],
            "shows_started": len(status["last"]) + (status["state"] != "idle"),
            "reply_p50_ms": round(statistics.median(took), 3), "reply_max_ms": round(max(took), 3)}


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--song", type=Path, default=DEFAULT_SONG)
    args = parser.parse_args()
    out: dict = {"date": str(date.today()), "machine": f"{platform.machine()}, {platform.python_version()}",
                 "song": args.song.name}
    why = private_network_unavailable()
    if why:
        out["link"] = f"skipped: {why}"
    else:
        runs = []
        for _ in range(args.runs):
            with tempfile.TemporaryDirectory() as folder:
                runs.append(link_run(args.song, Path(folder)))
        out["runs"] = runs
        out["two_robot_offset_p95_ms_median"] = statistics.median(r["robot2_offset_ms"]["p95_abs"] for r in runs)
        out["two_robot_offset_max_ms_worst"] = max(r["robot2_offset_ms"]["max_abs"] for r in runs)
        for phase in ("before", "first_bar_after", "after_first_bar"):
            out[f"late_median_ms_{phase}"] = statistics.median(r["tempo_change"][phase]["late_median_ms"] for r in runs)
    out["osc"] = osc_flood()
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

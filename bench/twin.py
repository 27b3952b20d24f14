"""The ideal simulator against the physical twin, same songs, same run: does the servo arrive on the beat?

For the two shortest real songs of at least 20 s (or the demo song): `perform` on upper-body-8, dense and
profiled streaming, on the ideal servos and on the physical twin (`--sim --physics`), with the three
compensations (robot/rig/feedforward.py): none; `lag` — the rig's latency and each joint's tracking lag
measured on that same simulator, as `calibrate --latency` measures them; `model` (twin only: the ideal
servos are not the model) — the rig's physics through the servos' P and D gains. Per run: beat arrival
(robot/perform/analysis.py `beat_arrival`: when the true wrist comes within 3 mm of each beat's planned
pose, against when the plan does: median, p95 of |true − planned|, and the median lateness), fidelity RMS
(true vs planned joint angles), Beat Alignment Score. Then the sag of proportional control holding a
lever, and the peak torque each joint's trajectory asks (inverse dynamics on the twin) against stall.
Prints JSON. Run: `.venv/bin/python bench/twin.py [--quick]` (about 12 minutes: songs play in real time).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import statistics
import sys
from datetime import date
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from midi_dancer.planner.motion import plan_song  # noqa: E402
from midi_dancer.robot.bus.driver import DynamixelBus  # noqa: E402
from midi_dancer.robot.bus.latency import (  # noqa: E402
    lag_beyond,
    measure_latency,
    measure_tracking_lag,
    rig_latency_ms,
)
from midi_dancer.robot.dynamixel.motor import DRIVES  # noqa: E402
from midi_dancer.robot.perform import PerformOptions  # noqa: E402
from midi_dancer.robot.rig import Rig, load_rig  # noqa: E402
from midi_dancer.robot.rig.retarget import retarget  # noqa: E402
from midi_dancer.robot.rig.rig_model import torque_demand_nm  # noqa: E402
from midi_dancer.robot.sim import SimProcess  # noqa: E402
from midi_dancer.robot.sim.server import simulated_bus  # noqa: E402
from perform import run, songs  # noqa: E402

FIGURES = ("arrival_arrived", "arrival_late_median_ms", "arrival_error_median_ms", "arrival_error_p95_ms",
           "fidelity_rms_deg_mean", "fidelity_rms_deg_worst", "bas_music")


def calibrated(rig: Rig, physics: bool) -> Rig:
    """The rig with its latency and tracking lags measured on the simulator, as `calibrate --latency` does."""
    with SimProcess(rig, physics=physics) as server:
        bus = DynamixelBus.open(rig, port_name=server.path)
        try:
            latency = rig_latency_ms(measure_latency(bus))
            lags = measure_tracking_lag(bus)
        finally:
            bus.close()
    joints = tuple(dataclasses.replace(j, tracking_lag_ms=lag_beyond(lags[j.name].lag_ms, latency, rig.control_hz),
                                       friction_offset_deg=lags[j.name].friction_deg) for j in rig.joints)
    return dataclasses.replace(rig, latency_ms=latency, joints=joints)


def lever_sag(model: str, share: float = 1 / 3) -> float:
    """How far a servo at its default gains lets a level lever weighing `share` of its stall torque sag (°)."""
    from midi_dancer.robot.rig import rig_from_toml

    mass = share * DRIVES[model].stall_torque_nm / (9.81 * 0.1)
    rig = rig_from_toml(f"""
[bus]
baud = 1000000
[physics]
head_kg = {mass}
head_com_mm = 100.0
[[joints]]
name = "lever"
role = "head_pitch"
id = 1
model = "{model}"
zero_tick = 1024
min_deg = -80.0
max_deg = 170.0
max_velocity_dps = 100.0
max_acceleration_dps2 = 1000.0
rest_deg = 90.0
""", "<lever>")
    sim = simulated_bus(rig, physics=True)
    servo = sim.bus.servos[1]
    servo.write(64, bytes([1]))
    sim.advance(1.5)
    return abs(servo.motor - servo.goal) * 360 / 4096


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="one song")
    args = parser.parse_args()
    base = load_rig("upper-body-8")
    chosen = [(n, s) for n, s in songs(40) if s.duration_s >= 20.0][: 1 if args.quick else 2] or songs(1)
    measured = {physics: calibrated(base, physics) for physics in (False, True)}
    cases = [(False, "none"), (False, "lag"), (True, "none"), (True, "lag"), (True, "model")]
    rows = []
    for name, song in chosen:
        for physics, compensation in cases:
            for streaming in ("dense", "profiled"):
                rig = dataclasses.replace(measured[physics], compensation="model" if compensation == "model" else "lag")
                options = PerformOptions(streaming=streaming, latency_compensation=compensation != "none")
                result = run(song, rig, options, physics=physics)
                rows.append({"song": name, "simulator": "twin" if physics else "ideal", "streaming": streaming,
                             "compensation": compensation, **{k: result.get(k) for k in FIGURES}})
                print(json.dumps(rows[-1]), file=sys.stderr)
    summary = {}
    for physics, compensation in cases:
        for streaming in ("dense", "profiled"):
            simulator = "twin" if physics else "ideal"
            sel = [r for r in rows if (r["simulator"], r["streaming"], r["compensation"])
                   == (simulator, streaming, compensation)]
            summary[f"{simulator} {streaming} {compensation}"] = {
                k: round(statistics.median(r[k] for r in sel if r[k] is not None and not math.isnan(r[k])), 3)
                for k in FIGURES}
    plan = plan_song(chosen[0][1])
    trajectory, _ = retarget(plan, base)
    angles = np.stack([trajectory.column(j.name) for j in base.joints], axis=1)
    demand = torque_demand_nm(base, trajectory.times_s, angles)
    margin = {j.name: round(1 - float(demand[i]) / DRIVES[j.model.name].stall_torque_nm, 3)
              for i, j in enumerate(base.joints)}
    print(json.dumps({
        "benchmark": "ideal simulator vs physical twin", "date": date.today().isoformat(),
        "machine": f"{platform.machine()} Python {platform.python_version()}",
        "songs": [n for n, _ in chosen],
        "measured_lags_ms": {("twin" if p else "ideal"): {"latency_ms": round(r.latency_ms, 1),
                                                          **{j.name: round(j.tracking_lag_ms, 1) for j in r.joints}}
                             for p, r in measured.items()},
        "measured_friction_deg": {("twin" if p else "ideal"): {j.name: round(j.friction_offset_deg, 2)
                                                               for j in r.joints} for p, r in measured.items()},
        "summary_median": summary,
        "sag_deg_at_a_third_of_stall": {m: round(lever_sag(m), 2) for m in DRIVES},
        "torque_margin_of_stall": margin,
        "rows": rows,
    }, indent=2))


if __name__ == "__main__":
    main()

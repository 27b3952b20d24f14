"""Lock-step shows (devtools/lockstep.py): the real perform path on simulated time, so the verdict does not
depend on how busy the machine is."""

import dataclasses
import time

import numpy as np
import pytest
from midi_dancer.robot.bus.driver import DynamixelBus
from midi_dancer.robot.perform.performer import PerformOptions
from midi_dancer.robot.rig import load_rig
from midi_dancer.robot.sim.variant import draw_variant

from devtools.lockstep import lockstep_show
from tests.helpers import demo_dance


@pytest.fixture(scope="module")
def demo():
    """(plan, the bundled song's first 12 s retargeted onto upper-body-8)."""
    _, plan, trajectory = demo_dance(12.0)
    return plan, trajectory


def show(rig, plan, trajectory, **options):
    return lockstep_show(rig, trajectory, np.asarray(plan.key_times_s), np.asarray(plan.beat_times),
                         PerformOptions(**options))


def test_a_lockstep_show_is_the_same_however_slow_the_machine(demo, monkeypatch):
    """The same show twice, the second time with every goal write held up 30 ms of real time (a machine
    so busy that a real-time show would fall frames behind): the same report and the same figures."""
    plan, trajectory = demo
    rig = load_rig("upper-body-8")
    report, figures = show(rig, plan, trajectory)
    assert report.ended == "end of song" and report.dropped_frames == 0 and report.overruns == 0
    assert figures["arrival"]["beats"] >= 5
    real_sleep, write = time.sleep, DynamixelBus.write_goals

    def slow_write(self, *args, **kwargs):
        real_sleep(0.03)
        return write(self, *args, **kwargs)

    monkeypatch.setattr(DynamixelBus, "write_goals", slow_write)
    slow_report, slow_figures = show(rig, plan, trajectory)
    assert slow_figures == figures
    slow, plain = slow_report.as_dict(), report.as_dict()
    assert slow == plain


def test_profiled_streaming_lands_the_beat_on_a_twin_the_controller_does_not_know(demo):
    """Variant 1 (143 g at the wrist) with its load in the rig file, as `calibrate --latency` finds it: the
    real perform path, dense and profiled, on the twin in lock-step — both on the beat. (The beat at 0 s,
    where the start ramp ends, is left out: no servo is on it, even the rig file's own twin's.)"""
    pytest.importorskip("mujoco")
    plan, trajectory = demo
    beats = np.asarray(plan.beat_times)
    beats = beats[beats >= 0.5]
    rig = load_rig("upper-body-8")
    truth = draw_variant(rig, 1)
    known = dataclasses.replace(rig, compensation="model",
                                load=dataclasses.replace(rig.load, payload_kg=truth.payload_kg,
                                                         friction=rig.load.friction * truth.friction))
    for streaming in ("dense", "profiled"):
        report, figures = lockstep_show(known, trajectory, np.asarray(plan.key_times_s), beats,
                                        PerformOptions(streaming=streaming), physics=True, variant=1)
        assert report.ended == "end of song", (streaming, report.ended)
        arrival = figures["arrival"]
        assert arrival["beats"] >= 5 and arrival["arrived"] == 1.0, (streaming, arrival)
        assert arrival["error_p95_ms"] <= 15.0, (streaming, arrival)
        assert figures["fidelity_rms_deg"] and max(figures["fidelity_rms_deg"].values()) < 1.0, figures

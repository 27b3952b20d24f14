"""A twin the controller does not know (robot/sim/variant.py, `--variant SEED`): drawn from its seed within
the documented spreads, built into the twin's bodies and motors, and never into what the controller reads."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
from midi_dancer.robot.cli import main
from midi_dancer.robot.dynamixel.motor import DRIVES
from midi_dancer.robot.rig import load_rig
from midi_dancer.robot.sim import variant as spreads
from midi_dancer.robot.sim.server import simulated_bus
from midi_dancer.robot.sim.twin import PhysicalTwin
from midi_dancer.robot.sim.variant import draw_variant

mujoco = pytest.importorskip("mujoco")
RIG = load_rig("upper-body-8")


def test_a_seed_is_one_robot_within_the_spreads():
    drawn = [draw_variant(RIG, seed) for seed in range(40)]
    assert draw_variant(RIG, 7) == drawn[7] and drawn[7] != drawn[8]
    for name, span in (("friction", spreads.FRICTION), ("payload_kg", spreads.PAYLOAD_KG), ("mass", spreads.MASS),
                       ("supply", spreads.SUPPLY)):
        values = [getattr(v, name) for v in drawn]
        assert span[0] <= min(values) and max(values) <= span[1], name
        assert max(values) - min(values) > 0.6 * (span[1] - span[0]), name  # the spread is used, not a point
    constants = np.array([v.motor_constant for v in drawn])
    assert constants.shape == (40, len(RIG.joints)) and constants.min() >= 0.9 and constants.max() <= 1.1


def test_the_variant_moves_the_twin_and_not_the_controllers_rig():
    variant = dataclasses.replace(draw_variant(RIG, 1), payload_kg=0.15, mass=1.1, friction=1.5)
    twin_rig = variant.rig(RIG)
    assert twin_rig.load.payload_kg == pytest.approx(RIG.load.payload_kg + 0.15)
    assert twin_rig.load.friction == pytest.approx(RIG.load.friction * 1.5)
    assert twin_rig.joints == RIG.joints and load_rig("upper-body-8") == RIG  # the controller's rig is the file's
    elbow = RIG.joint("right_elbow")
    spec = variant.drive(RIG, elbow)
    k = variant.motor_constant[list(RIG.joints).index(elbow)]
    base = DRIVES[elbow.model.name]
    assert spec.stall_torque_nm == pytest.approx(base.stall_torque_nm * variant.supply * k)
    assert spec.no_load_rpm == pytest.approx(base.no_load_rpm * variant.supply / k)


def test_a_heavier_variant_weighs_more_on_the_shoulders():
    """The same pose, the rig file's twin against a variant carrying 150 g at each wrist: gravity asks more
    of the shoulder pitch (the payload is in the twin's bodies)."""
    own = simulated_bus(RIG, physics=True)
    heavy = simulated_bus(RIG, physics=True)
    heavy.twin = PhysicalTwin(RIG, heavy.bus.servos, dataclasses.replace(draw_variant(RIG, 0), payload_kg=0.15, mass=1.0))
    pitch = RIG.joint("right_shoulder_pitch").name
    for sim in (own, heavy):
        for joint in RIG.joints:  # the arms held out in front: gravity's lever is long
            sim.twin.place(joint.servo_id, joint.to_ticks(np.radians(80.0)) if joint.role.endswith("shoulder_pitch")
                           else joint.to_ticks(np.radians(joint.rest_deg)))
    light, loaded = abs(own.twin.gravity_torques_nm()[pitch]), abs(heavy.twin.gravity_torques_nm()[pitch])
    assert loaded > light + 0.1  # N·m: 150 g at ~0.2 m is ~0.3 N·m


def test_variant_needs_the_twin(capsys):
    assert main(["perform", "--sim", "--variant", "3", "--no-music"]) == 2
    assert "--variant needs --physics" in capsys.readouterr().err
    assert main(["check", "--sim", "--variant", "3"]) == 2
    assert "--variant needs --physics" in capsys.readouterr().err
    assert main(["sim", "--variant", "3", "--duration", "0.1"]) == 2
    assert "--variant needs --physics" in capsys.readouterr().err


def test_sim_serves_a_variant_and_says_only_its_seed():
    run = subprocess.run([sys.executable, "-m", "midi_dancer.robot.cli", "sim", "--physics", "--variant", "5",
                          "--json", "--duration", "0.5"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    said = json.loads(run.stdout.splitlines()[0])
    assert said["model"] == "physics" and said["variant"] == 5

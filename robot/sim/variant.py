"""A physical twin the controller does not know: its constants drawn from a seed within the spreads a
real robot differs from its rig file by, and never told to the controller (`sim --physics --variant
SEED`, `perform --sim --physics --variant SEED`).

What is drawn (uniformly, per rig; the motor constant per servo) and why that much:
- **gear friction** × 0.6–1.6 of the default `friction` (0.08): Coulomb friction of small geared servos
  varies with wear, grease and temperature by tens of percent between units and over a show;
- **payload** 0–150 g at each wrist: what is bolted to the arm (a hand, a prop, cabling) is rarely in the
  rig file; 150 g is about an XL430's own mass;
- **link masses** × 0.85–1.15 (upper arms, forearms, torso, head): brackets, screws and cables against
  the rig file's estimates;
- **supply** × 0.93–1.04 of the model's nominal voltage: a 12 V supply under load, or a 3-cell LiPo
  from full (12.6 V) to its storage charge (11.1 V);
- **motor constant** × 0.9–1.1 per servo: the torque per unit duty of small DC motors of one type spreads
  about ±10 % (winding and magnet tolerances).
Not drawn: gear backlash (the twin's gearbox is stiff), the encoder (the twin's shaft is read in whole
ticks as the servo's is) and the firmware's gains (the controller writes none: the model's defaults).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..dynamixel.motor import DRIVES, DriveSpec
from ..rig import Joint, Rig, RigLoad
from ..rig.rig_model import upper_arm_kg

FRICTION = (0.6, 1.6)
PAYLOAD_KG = (0.0, 0.15)
MASS = (0.85, 1.15)
SUPPLY = (0.93, 1.04)
MOTOR_CONSTANT = (0.9, 1.1)


@dataclass(frozen=True)
class TwinVariant:
    """One draw: how the twin's robot differs from the rig file (each a factor, but `payload_kg`)."""

    seed: int
    friction: float
    payload_kg: float
    mass: float
    supply: float
    motor_constant: tuple[float, ...]  # per rig joint, in the rig's order

    def as_dict(self) -> dict:
        return {k: (round(v, 4) if isinstance(v, float) else [round(x, 4) for x in v] if isinstance(v, tuple) else v)
                for k, v in dataclasses.asdict(self).items()}

    def rig(self, rig: Rig) -> Rig:
        """The rig the twin builds its bodies from: the file's link masses × this variant's, and this
        variant's own friction (× the default's) and payload — not the file's, which `calibrate --latency`
        rewrites with what it measures: the robot stays the same robot whatever its file comes to say."""
        load = rig.load
        upper = upper_arm_kg(load, rig.joint("right_elbow") or rig.joint("left_elbow"))  # (one for both arms)
        varied = dataclasses.replace(load, friction=min(0.5, RigLoad().friction * self.friction),
                                     payload_kg=self.payload_kg, upper_arm_kg=upper * self.mass,
                                     forearm_kg=load.forearm_kg * self.mass, torso_kg=load.torso_kg * self.mass,
                                     head_kg=load.head_kg * self.mass)
        return dataclasses.replace(rig, load=varied)

    def drive(self, rig: Rig, joint: Joint) -> DriveSpec:
        """The joint's motor and gearbox: a DC motor's stall torque goes with the supply and its motor
        constant k, its free speed with the supply over k (its back-EMF with k)."""
        spec = DRIVES[joint.model.name]
        k = self.motor_constant[list(rig.joints).index(joint)]
        return dataclasses.replace(spec, stall_torque_nm=spec.stall_torque_nm * self.supply * k,
                                   no_load_rpm=spec.no_load_rpm * self.supply / k)


def draw_variant(rig: Rig, seed: int) -> TwinVariant:
    """The variant of seed `seed` for `rig` (the same seed, the same robot)."""
    rng = np.random.default_rng(seed)

    def between(span: tuple[float, float]) -> float:
        return float(rng.uniform(*span))

    return TwinVariant(seed, between(FRICTION), between(PAYLOAD_KG), between(MASS), between(SUPPLY),
                       tuple(float(x) for x in rng.uniform(*MOTOR_CONSTANT, size=len(rig.joints))))

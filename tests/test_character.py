"""Character animation: IK round trips, swivel continuity, BVH that parses and reproduces the plan."""

import numpy as np
import pytest
from midi_dancer.planner.character import animate, loa1_skeleton, to_bvh, world_positions
from midi_dancer.planner.character.bvh import MM_PER_UNIT
from midi_dancer.planner.character.ik import elbow_rotation, solve_arm
from midi_dancer.planner.motion import plan_motion
from midi_dancer.planner.music import melody_of, song_from_midi
from midi_dancer.planner.music.demo import demo_midi
from midi_dancer.planner.style import preset
from midi_dancer.robot.cli import main

DEMO = melody_of(song_from_midi(demo_midi(), "demo"))


def fk_arm(shoulder, ik, upper, fore):
    forearm = np.einsum("kij,j->ki", elbow_rotation(ik.elbow_flexion_rad), np.array([0.0, -fore, 0.0]))
    return shoulder + np.einsum("kij,kj->ki", ik.shoulder_rotation, np.array([0.0, -upper, 0.0]) + forearm)


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_fk_of_ik_is_the_target_over_the_whole_reach(side):
    shoulder = np.array([side * 180.0, 1500.0, 0.0])
    rng = np.random.default_rng(3)
    directions = rng.normal(size=(5000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    # The reach: from 150 mm (elbow bent to its 150° limit) to 560 mm (straight).
    targets = shoulder + directions * rng.uniform(151, 559, (5000, 1))
    ik = solve_arm(shoulder, targets, 300.0, 260.0, side)
    reachable = ~ik.out_of_reach
    assert reachable.all()
    assert np.abs(fk_arm(shoulder, ik, 300.0, 260.0)[reachable] - targets[reachable]).max() < 0.1
    rotations = ik.shoulder_rotation
    assert np.allclose(np.einsum("kji,kjl->kil", rotations, rotations), np.eye(3), atol=1e-9)
    assert np.all(ik.elbow_flexion_rad >= 0) and np.all(ik.elbow_flexion_rad <= np.radians(150) + 1e-9)


def test_out_of_reach_targets_are_counted_and_reach_the_nearest_point():
    shoulder = np.zeros(3)
    far = np.array([[0.0, 0.0, 2000.0]])
    ik = solve_arm(shoulder, far, 300.0, 260.0, -1.0)
    assert ik.out_of_reach.all()
    assert np.linalg.norm(fk_arm(shoulder, ik, 300.0, 260.0)[0]) == pytest.approx(560.0, rel=1e-4)


@pytest.mark.parametrize("name", ["default", "paper-a", "paper-b"])
def test_the_elbow_never_flips_along_a_planned_path(name):
    animation = animate(plan_motion(DEMO, preset(name)), fps=120)
    positions = world_positions(animation)
    for side in ("r", "l"):
        elbow_step = np.linalg.norm(np.diff(positions[f"{side}_elbow"], axis=0), axis=1)
        wrist_step = np.linalg.norm(np.diff(positions[f"{side}_wrist"], axis=0), axis=1)
        # A flip would move the elbow across its circle in one frame; here it moves with the wrist.
        assert elbow_step.max() < 3 * wrist_step.max() + 1.0


def parse_bvh(text: str):
    """A small BVH reader: joints (name, parent, offset, channels) in file order, and the motion rows."""
    tokens = text.split()
    joints, stack, i, pending = [], [], 0, None
    while tokens[i] != "MOTION":
        word = tokens[i]
        if word in ("ROOT", "JOINT"):
            pending = {"name": tokens[i + 1], "parent": stack[-1] if stack else None}
            i += 2
        elif word == "End":
            pending = {"name": None}
            i += 2
        elif word == "{":
            stack.append(pending["name"])
            if pending["name"] is not None:
                joints.append(pending)
            i += 1
        elif word == "}":
            stack.pop()
            i += 1
        elif word == "OFFSET":
            pending["offset"] = np.array([float(v) for v in tokens[i + 1 : i + 4]])
            i += 4
        elif word == "CHANNELS":
            n = int(tokens[i + 1])
            pending["channels"] = tokens[i + 2 : i + 2 + n]
            i += 2 + n
        else:
            i += 1
    frames = int(tokens[tokens.index("Frames:") + 1])
    frame_time = float(tokens[tokens.index("Time:") + 1])
    start = tokens.index("Time:") + 2
    values = np.array([float(v) for v in tokens[start:]]).reshape(frames, -1)
    return joints, values, frame_time


def rot(axis: str, degrees: np.ndarray) -> np.ndarray:
    a = np.radians(degrees)
    c, s, z, o = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    rows = {"X": [[o, z, z], [z, c, -s], [z, s, c]], "Y": [[c, z, s], [z, o, z], [-s, z, c]],
            "Z": [[c, -s, z], [s, c, z], [z, z, o]]}[axis]
    return np.stack([np.stack(r, -1) for r in rows], axis=1)


def bvh_world_positions(joints, values):
    """Forward kinematics of the BVH channels, in the file's units."""
    column, positions, orient = 0, {}, {}
    k = len(values)
    for joint in joints:
        local = np.broadcast_to(np.eye(3), (k, 3, 3)).copy()
        translation = np.broadcast_to(joint["offset"], (k, 3)).copy()
        for channel in joint["channels"]:
            if channel.endswith("position"):
                translation[:, "XYZ".index(channel[0])] = values[:, column]
            else:
                local = np.einsum("kij,kjl->kil", local, rot(channel[0], values[:, column]))
            column += 1
        if joint["parent"] is None:
            positions[joint["name"]], orient[joint["name"]] = translation, local
        else:
            parent = orient[joint["parent"]]
            positions[joint["name"]] = positions[joint["parent"]] + np.einsum("kij,kj->ki", parent, translation)
            orient[joint["name"]] = np.einsum("kij,kjl->kil", parent, local)
    return positions, orient


def test_bvh_parses_and_reproduces_the_planned_wrist_path():
    plan = plan_motion(DEMO)
    animation = animate(plan, fps=60)
    joints, values, frame_time = parse_bvh(to_bvh(animation))
    names = [j["name"] for j in joints]
    assert names[0] == "HumanoidRoot" and set(names) == {j.name for j in loa1_skeleton()}
    assert frame_time == pytest.approx(1 / 60, abs=1e-6)
    assert len(values) == int(np.ceil(plan.duration_s * 60))
    positions, orient = bvh_world_positions(joints, values)
    centre = positions["vl5"]
    for side, prefix in (("right", "r"), ("left", "l")):
        # The planned wrist is in the torso's frame: undo vl5's rotation.
        relative = np.einsum("kji,kj->ki", orient["vl5"], positions[f"{prefix}_wrist"] - centre) * MM_PER_UNIT
        planned = animation.planned_wrists[side]
        error = np.linalg.norm(relative - planned, axis=1)
        assert error.max() < 1.0, side  # mm


def test_bvh_in_metres_is_the_same_figure_a_hundredth_the_size(tmp_path):
    """`--units m`: every length (offsets, root position) is the centimetre file's over 100, angles the same,
    and the wrist still follows the plan within 1 mm."""
    cm, m = tmp_path / "cm.bvh", tmp_path / "m.bvh"
    assert main(["animate", "-o", str(cm), "--fps", "30"]) == 0
    assert main(["animate", "-o", str(m), "--fps", "30", "--units", "m"]) == 0
    joints_cm, values_cm, _ = parse_bvh(cm.read_text())
    joints_m, values_m, _ = parse_bvh(m.read_text())
    for a, b in zip(joints_cm, joints_m, strict=True):
        assert np.allclose(np.asarray(b["offset"]) * 100, a["offset"], atol=1e-3)
    assert np.allclose(values_m[:, :3] * 100, values_cm[:, :3], atol=0.01)
    assert np.allclose(values_m[:, 3:], values_cm[:, 3:])
    positions, orient = bvh_world_positions(joints_m, values_m)
    planned = animate(plan_motion(DEMO), fps=30).planned_wrists["right"]
    relative = np.einsum("kji,kj->ki", orient["vl5"], positions["r_wrist"] - positions["vl5"]) * 1000
    assert np.linalg.norm(relative - planned[: len(relative)], axis=1).max() < 1.0


def test_animate_command_writes_bvh_and_preview(tmp_path, capsys):
    bvh, gif = tmp_path / "air.bvh", tmp_path / "air.gif"
    assert main(["animate", "-o", str(bvh), "--fps", "30", "--preview", str(gif), "--seconds", "2"]) == 0
    assert bvh.read_text().startswith("HIERARCHY") and gif.read_bytes()[:3] == b"GIF"
    assert main(["animate"]) == 2
    assert main(["animate", "-o", str(bvh), "--fps", "0"]) == 2


@pytest.mark.parametrize("fps", [15.0, 12.0, 25.0])
def test_a_gif_preview_lasts_as_long_as_what_it_shows(tmp_path, fps):
    from midi_dancer.robot.media.plots import preview_animation
    from PIL import Image

    plan = plan_motion(DEMO)
    animation = animate(plan, 30.0, times=np.arange(0.0, 3.0, 1 / 30))
    gif = preview_animation(animation, plan.beat_times, tmp_path / "p.gif", fps=fps)
    movie = Image.open(gif)
    durations = []
    for k in range(movie.n_frames):
        movie.seek(k)
        durations.append(movie.info["duration"])
    frame = durations[0] / 1000
    assert len(set(durations)) == 1  # one frame time, one GIF can hold exactly
    assert abs(sum(durations) / 1000 - animation.times_s[-1]) <= frame + 1e-9

"""Pictures of a MotionPlan (matplotlib, the `viz` extra): the wrist paths like the paper's Fig. 13, and
every channel against time with the beats marked."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.motion import MotionPlan

from ..output_file import replacing

SAMPLE_HZ = 200.0


def save_figure(fig, path: str | Path, dpi: int) -> Path:
    """Write a matplotlib figure (the format by the suffix), all or nothing, and close it."""
    try:
        with replacing(path) as temporary:
            fig.savefig(temporary, dpi=dpi)
    finally:
        _pyplot().close(fig)
    return Path(path)


class PlottingUnavailable(MidiDancerError):
    """matplotlib is not installed."""


def require_plotting() -> None:
    """Raise PlottingUnavailable (one line saying how to get it) where matplotlib is not installed."""
    _pyplot()


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        # The advice works however midi-dancer was installed (the `viz` extra is the same package).
        raise PlottingUnavailable("plotting needs matplotlib: pip install matplotlib") from exc
    return plt


def _register_and_phrases(ax, plan: MotionPlan, shown: np.ndarray) -> None:
    """On the wrist-path picture: the height of each C (from the keys' heights against their pitches,
    when the style keeps the register) and the keys that end a phrase."""
    from midi_dancer.planner.music.phrase import phrase_ends
    from midi_dancer.planner.music.pitch import note_name

    melody, keys = plan.melody, plan.keys
    notes = ~melody.is_rest
    if plan.style.register > 0 and notes.sum() > 2 and np.ptp(melody.pitch[notes]) > 0:
        slope, offset = np.polyfit(melody.pitch[notes], keys.positions[notes, 1], 1)
        low, high = plan.style.reach_y
        for c in range(0, 128, 12):
            y = slope * c + offset
            if low <= y <= high:
                ax.axhline(y, color="0.75", lw=0.8, ls=":")
                ax.text(plan.style.reach_x[0], y, f" {note_name(c)}", fontsize=7, color="0.45", va="bottom")
    ends = np.intersect1d(np.flatnonzero(phrase_ends(melody)), shown)
    if len(ends):
        ax.plot(keys.positions[ends, 0], keys.positions[ends, 1], "s", mfc="none", mec="tab:green", ms=11,
                mew=1.6, label="phrase end")


def plot_plan(plan: MotionPlan, path: str | Path, window_s: tuple[float, float] | None = None,
              title: str = "", song_beats_s: np.ndarray | None = None) -> Path:
    """Write a picture (PNG, SVG or PDF by the suffix) of the plan from `window_s` = (start, end) seconds
    (default: the whole song): the right wrist path (keys, control points, phrase ends, the height of
    each C when the style keeps the register), the channels against time with beat lines, and a piano
    roll of the melody the motion follows with the song's beats (`song_beats_s`: its beat grid, s; default
    the plan's beat keys). Returns the path written."""
    plt = _pyplot()
    t0, t1 = window_s if window_s is not None else (0.0, plan.duration_s)
    segs = [(n, s) for n, s in enumerate(plan.segmentation, 1) if s.end_s > t0 and s.start_s < t1]
    keys = plan.keys
    shown = (keys.times_s >= t0 - 1e-9) & (keys.times_s <= t1 + 1e-9)
    t = np.arange(t0, t1, 1.0 / SAMPLE_HZ)
    frames = plan.sample(t)

    fig = plt.figure(figsize=(12, 11), constrained_layout=True)
    grid = fig.add_gridspec(4, 2, height_ratios=[2.2, 1, 1, 1])
    ax = fig.add_subplot(grid[0, :])
    colours = plt.cm.tab10(np.arange(len(segs)) % 10)
    labelled = len(segs) <= 10  # a legend line per segment only when they are few
    for k, (number, s) in enumerate(segs):
        inside = (t >= s.start_s) & (t <= s.end_s)
        label = f"segment {number} ({s.size} entries, {s.end_beat - s.start_beat:.1f} beats)" if labelled else None
        ax.plot(frames.right[inside, 0], frames.right[inside, 1], color=colours[k], lw=1.8 if labelled else 1.0,
                label=label)
    idx = np.flatnonzero(shown)
    for i in idx:  # control points: the handles of each key
        for handle in (keys.incoming[i], keys.outgoing[i]):
            ax.plot([keys.positions[i, 0], handle[0]], [keys.positions[i, 1], handle[1]], color="0.6", lw=0.7)
            ax.plot(handle[0], handle[1], marker=".", color="0.5", ms=4)
    beat = idx[keys.is_beat[idx]]
    plain = idx[~keys.is_beat[idx]]
    ax.plot(keys.positions[plain, 0], keys.positions[plain, 1], "o", color="k", ms=4, label="key")
    ax.plot(keys.positions[beat, 0], keys.positions[beat, 1], "v", color="crimson", ms=8, label="beat key")
    if plan.melody is not None and len(plan.melody) == len(keys.times_s):
        _register_and_phrases(ax, plan, idx)
    (x0, x1), (y0, y1) = plan.style.reach_x, plan.style.reach_y
    ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ls="--", color="0.7"))
    ax.set_xlabel("x (mm, to the character's left)")
    ax.set_ylabel("y (mm, up)")
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or "Right wrist path: keys, control points and reach")

    channels = [
        (grid[1, 0], "right wrist (mm)", [(frames.right[:, 0], "x"), (frames.right[:, 1], "y")]),
        (grid[1, 1], "left wrist (mm)", [(frames.left[:, 0], "x"), (frames.left[:, 1], "y")]),
        (grid[2, 0], "waist (deg)", [(frames.waist_lean, "lean"), (frames.waist_yaw, "twist")]),
        (grid[2, 1], "head pitch (deg)", [(frames.head_pitch, "pitch")]),
    ]
    beats = keys.times_s[idx[keys.is_beat[idx]]]
    for cell, label, series in channels:
        a = fig.add_subplot(cell)
        for b in beats:
            a.axvline(b, color="crimson", lw=0.6, alpha=0.5)
        for values, name in series:
            a.plot(t, values, label=name, lw=1.2)
        a.set_title(label, fontsize=10)
        a.set_xlabel("time (s); red lines: beat keys")
        a.set_xlim(t0, t1)
        if len(series) > 1:
            a.legend(fontsize=8)
    song_beats = plan.beat_times if song_beats_s is None else np.asarray(song_beats_s)
    _piano_roll(fig.add_subplot(grid[3, :]), plan, song_beats, t0, t1)
    return save_figure(fig, path, dpi=110)


def _piano_roll(ax, plan: MotionPlan, beats_s: np.ndarray, t0: float, t1: float) -> None:
    """The melody the motion follows as a piano roll (a bar per note, its shade its intensity, beat notes
    outlined), with the beats `beats_s` as grey lines under it."""
    from midi_dancer.planner.music.pitch import note_name

    for b in beats_s[(beats_s >= t0) & (beats_s <= t1)]:
        ax.axvline(b, color="0.8", lw=0.6, zorder=0)
    melody = plan.melody
    if melody is not None:
        notes = np.flatnonzero(~melody.is_rest & (melody.onset_s < t1) & (melody.onset_s + melody.sound_s > t0))
        played = melody.intensity[~melody.is_rest]
        low = float(played.min(initial=0.0))
        intensity = (melody.intensity - low) / max(float(played.max(initial=0.0)) - low, 1e-9)
        for i in notes:
            ax.barh(melody.pitch[i], melody.sound_s[i], left=melody.onset_s[i], height=0.8,
                    color=_pyplot().cm.Blues(0.3 + 0.7 * float(intensity[i])),
                    edgecolor="crimson" if melody.is_beat[i] else "none", lw=1.0)
        if len(notes):
            low, high = int(melody.pitch[notes].min()), int(melody.pitch[notes].max())
            ax.set_ylim(low - 1.5, high + 1.5)
            ticks = [p for p in range(low, high + 1) if p % 12 in (0, 7)] or [low]
            ax.set_yticks(ticks, [note_name(p) for p in ticks])
    ax.set_xlim(t0, t1)
    ax.set_title("melody the motion follows (shade: intensity; red edge: on a beat); grey lines: the song's beats",
                 fontsize=10)
    ax.set_xlabel("time (s)")


def plot_parameter_effects(
    plan_for, base, variations: dict[str, tuple[float, float]], path: str | Path, segments: int = 3
) -> Path:
    """One panel per style parameter: the right wrist path of the first segments with the parameter at a
    low and a high value. `plan_for(style)` plans the song; `base` is the style the others start from."""
    plt = _pyplot()
    cols = 2
    rows = (len(variations) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 3.6 * rows), constrained_layout=True, squeeze=False)
    for ax, (name, (low, high)) in zip(axes.flat, variations.items(), strict=False):
        for value, colour in ((low, "tab:blue"), (high, "tab:red")):
            plan = plan_for(base.replace(**{name: value}))
            end = list(plan.segmentation)[: max(1, segments)][-1].end_s
            t = np.arange(0.0, end, 1.0 / SAMPLE_HZ)
            right = plan.sample(t).right
            ax.plot(right[:, 0], right[:, 1], color=colour, lw=1.4, label=f"{name} = {value:g}")
            beat = plan.keys.is_beat & (plan.keys.times_s <= end)
            ax.plot(plan.keys.positions[beat, 0], plan.keys.positions[beat, 1], "v", color=colour, ms=6)
        ax.set_aspect("equal")
        ax.legend(fontsize=8, loc="upper right")
        ax.set_title(name, fontsize=10)
    for ax in list(axes.flat)[len(variations):]:
        ax.axis("off")
    return save_figure(fig, path, dpi=90)


def plot_retarget(plan: MotionPlan, rig, trajectory, path: str | Path, seconds: float = 8.0) -> Path:
    """Write a PNG: the rig's right wrist (forward kinematics of the trajectory) against the plan scaled
    into the rig's workspace, and every joint angle against time with its limits and the beats."""
    from ..rig.retarget import rig_wrist_path, rig_wrist_targets, workspace_scale

    plt = _pyplot()
    times = trajectory.times_s
    shown = times <= seconds
    fig = plt.figure(figsize=(12, 8), constrained_layout=True)
    grid = fig.add_gridspec(2, 2)
    if "right" in rig.arms:
        arm = rig.arms["right"]
        planned = rig_wrist_targets(rig, arm, plan.sample(times).right, workspace_scale(rig, arm, plan.style))
        actual = rig_wrist_path(rig, trajectory, "right")
        ax = fig.add_subplot(grid[0, 0])
        ax.plot(planned[shown, 0], planned[shown, 1], color="0.6", lw=2.5, label="plan, scaled to the rig")
        ax.plot(actual[shown, 0], actual[shown, 1], color="tab:red", lw=1.2, label="rig (forward kinematics)")
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_title(f"right wrist, first {seconds:g} s", fontsize=10)
        ax.legend(fontsize=8)
    beats = plan.beat_times[plan.beat_times <= seconds]
    by_name = {j.name: j for j in rig.joints}
    for cell, names in ((grid[0, 1], trajectory.names[:3]), (grid[1, :], trajectory.names[3:])):
        if not names:
            continue
        ax = fig.add_subplot(cell)
        for b in beats:
            ax.axvline(b, color="crimson", lw=0.5, alpha=0.4)
        for name in names:
            line, = ax.plot(times[shown], np.degrees(trajectory.column(name)[shown]), lw=1.2, label=name)
            joint = by_name[name]
            for limit in (joint.min_deg, joint.max_deg):
                ax.axhline(limit, color=line.get_color(), lw=0.6, ls=":")
        ax.set_xlabel("time (s); red: beat keys; dotted: joint limits")
        ax.set_ylabel("joint angle (deg)")
        ax.legend(fontsize=8, ncol=3)
    return save_figure(fig, path, dpi=90)


def preview_animation(animation, beat_times_s: np.ndarray, path: str | Path, fps: float = 15.0,
                      seconds: float | None = None, progress: Callable[[int, int], None] | None = None) -> Path:
    """A 3-D stick figure performing (GIF, or MP4 when the name ends in .mp4 and ffmpeg is present),
    with a red dot on each beat. The head is drawn as a line with a nose (the nod shows) and the
    shoulders as a bar across the chest (the lean and twist show). `progress(frame, frames)` after
    each frame drawn."""
    plt = _pyplot()
    from matplotlib import animation as mpl_animation
    from midi_dancer.planner.character import world_positions

    positions = world_positions(animation)
    head_turn = np.einsum("kij,kjl->kil", animation.rotations["vl5"], animation.rotations["skullbase"])
    by = {j.name: j for j in animation.skeleton}
    crown = np.array(by["skullbase"].end_site_mm or (0.0, 220.0, 0.0))
    top = positions["skullbase"] + np.einsum("kij,j->ki", head_turn, crown)
    eyes = positions["skullbase"] + np.einsum("kij,j->ki", head_turn, crown * 0.6)
    forward = np.array([0.0, 0.0, 0.5 * crown[1]])
    nose = positions["skullbase"] + np.einsum("kij,j->ki", head_turn, crown * 0.6 + forward)
    out = Path(path)
    # GIF stores each frame's time in hundredths of a second: a frame time it can hold exactly keeps the
    # preview as long as the song (15 fps would be stored as 60 ms instead of 66.7: 10 % fast).
    interval = round(100.0 / fps) / 100.0 if out.suffix.lower() == ".gif" else 1.0 / fps
    end = float(animation.times_s[-1]) if seconds is None else min(float(animation.times_s[-1]), seconds)
    wanted = np.arange(float(animation.times_s[0]), end + 1e-9, interval)
    frames = np.clip(np.rint((wanted - animation.times_s[0]) * animation.fps).astype(int), 0, animation.frames - 1)
    bones = [(j.parent, j.name) for j in animation.skeleton if j.parent is not None]
    bones.append(("l_shoulder", "r_shoulder"))  # the chest
    fig = plt.figure(figsize=(5, 6))
    ax = fig.add_subplot(projection="3d")
    lines = [ax.plot([], [], [], color="tab:blue", lw=3)[0] for _ in bones]
    head, = ax.plot([], [], [], color="tab:blue", lw=7, solid_capstyle="round")
    face, = ax.plot([], [], [], color="tab:orange", lw=3)
    beat_dot = ax.text2D(0.05, 0.92, "", transform=ax.transAxes, color="crimson", fontsize=20)
    ax.text2D(0.62, 0.94, "● beat   ― nose", transform=ax.transAxes, fontsize=8, color="0.35")
    caption = ax.text2D(0.05, 0.02, "", transform=ax.transAxes, fontsize=9)
    ax.set_xlim(-700, 700)
    ax.set_ylim(-500, 900)  # plot y = the character's z (forward)
    ax.set_zlim(0, 1800)
    ax.set_box_aspect((1400, 1400, 1800))
    ax.view_init(elev=12, azim=-60)
    ax.set_xticks([]), ax.set_yticks([]), ax.set_zticks([])

    def segment(line, a: np.ndarray, b: np.ndarray) -> None:
        line.set_data([a[0], b[0]], [a[2], b[2]])
        line.set_3d_properties([a[1], b[1]])

    def draw(k: int):
        for line, (a, b) in zip(lines, bones, strict=True):
            segment(line, positions[a][k], positions[b][k])
        segment(head, positions["skullbase"][k], top[k])
        segment(face, eyes[k], nose[k])
        t = animation.times_s[k]
        on_beat = np.any((t >= beat_times_s) & (t < beat_times_s + 0.15))
        beat_dot.set_text("●" if on_beat else "")
        caption.set_text(f"{t:5.1f} s")
        return [*lines, head, face, beat_dot, caption]

    movie = mpl_animation.FuncAnimation(fig, draw, frames=frames, interval=1000 * interval, blit=False)
    try:
        with replacing(out) as temporary:
            writer = mpl_animation.FFMpegWriter if out.suffix == ".mp4" else mpl_animation.PillowWriter
            movie.save(temporary, writer=writer(fps=1.0 / interval), progress_callback=progress)
    except RuntimeError as exc:  # no ffmpeg, ...
        raise MidiDancerError(f"{out}: cannot write the preview ({exc})") from exc
    finally:
        plt.close(fig)
    return out


def plot_report(result: dict, path: str | Path) -> Path:
    """A performance report (`perform --report R.json`) as a picture: each joint's planned and true angle
    against time (true: the positions read on the bus, 10 Hz), its limits, the beats and the comm errors;
    the title says how the show ended."""
    plt = _pyplot()
    motion = result["motion"]
    t = np.asarray(motion["t_s"])
    joints = motion["joints"]
    fig, axes = plt.subplots(len(joints), 1, figsize=(12, 1.5 * len(joints) + 1.2), sharex=True,
                             constrained_layout=True, squeeze=False)
    accents = list(motion.get("accents_s", []))
    for ax, joint in zip(axes[:, 0], joints, strict=True):
        for b in motion["beats_s"]:
            ax.axvline(b, color="crimson", lw=0.5, alpha=0.35)
        values = np.concatenate([joint["planned_deg"], joint["true_deg"]])
        low, high = (float(values.min()), float(values.max())) if len(values) else (-1.0, 1.0)
        margin = max(0.15 * (high - low), 2.0)  # the motion fills the panel; a limit shows when it is near
        for limit in joint["limits_deg"]:
            if low - margin <= limit <= high + margin:
                ax.axhline(limit, color="0.4", lw=1.0, ls="--")
        planned = np.asarray(joint["planned_deg"], dtype=float)  # (null: NaN)
        ax.plot(t, planned, color="tab:blue", lw=2.6, alpha=0.45, label=motion.get("planned", "planned"))
        ax.plot(t, joint["true_deg"], color="tab:orange", lw=1.0, marker=".", ms=2.5, label="true (read on the bus)")
        if accents:
            ax.plot(accents, np.full(len(accents), high + 0.75 * margin), "v", color="crimson", ms=4)
        for when in result.get("comm_error_t_s", []):
            ax.plot(when, high + 0.5 * margin, "kx", ms=6)
        ax.set_ylim(low - margin, high + margin)
        ax.set_ylabel(f"{joint['name']}\n(deg)", fontsize=8)
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=2)
    keys = ((["red lines: the song's beats"] if motion["beats_s"] else [])
            + (["▼: the dance's accents"] if accents else []))
    axes[-1, 0].set_xlabel("; ".join(["time in the song (s)" if motion["beats_s"] else "time in the show (s)", *keys,
                                      "dashed: a joint limit (drawn when near)", "×: a comm error"]))
    fidelity = result.get("simulated", {}).get("fidelity_rms_deg")
    worst = f", fidelity worst {max(fidelity.values()):.2f}°" if fidelity else ""
    fig.suptitle(f"{result.get('source', '?')} on {result.get('rig', '?')}: {result.get('ended', '?')}, "
                 f"{result.get('comm_errors', 0)} comm errors{worst}", fontsize=10)
    return save_figure(fig, path, dpi=100)

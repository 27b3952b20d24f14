"""Regenerate the pictures in docs/images from the bundled demo song: `.venv/bin/python docs/make_pictures.py`."""

from __future__ import annotations

from pathlib import Path

from midi_dancer.planner.motion import plan_motion
from midi_dancer.planner.music import melody_of, song_from_midi
from midi_dancer.planner.music.demo import demo_midi
from midi_dancer.planner.style import preset
from midi_dancer.robot.media.plots import plot_parameter_effects, plot_plan

IMAGES = Path(__file__).resolve().parent / "images"


def main() -> None:
    IMAGES.mkdir(exist_ok=True)
    song = song_from_midi(demo_midi(), "demo")
    melody = melody_of(song)
    for name in ("default", "paper-a", "paper-b"):
        plan = plan_motion(melody, preset(name))
        first_segments = (0.0, list(plan.segmentation)[:4][-1].end_s)
        plot_plan(plan, IMAGES / f"plan-{name}.png", first_segments, title=f"Bach, Air (bundled demo) — style {name}",
                  song_beats_s=song.grid.seconds)
    variations = {
        "y_scale": (3, 14), "smooth": (11, 150), "reflectance": (0, 100), "l1": (10, 120),
        "l2": (0, 120), "x_available": (150, 400),
    }
    plot_parameter_effects(lambda style: plan_motion(melody, style), preset("default"), variations,
                           IMAGES / "parameters.png")
    print(f"wrote pictures to {IMAGES}")


def retarget_picture() -> None:
    from midi_dancer.robot.media.plots import plot_retarget
    from midi_dancer.robot.rig import load_rig
    from midi_dancer.robot.rig.retarget import retarget

    plan = plan_motion(melody_of(song_from_midi(demo_midi(), "demo")), preset("default"))
    rig = load_rig("upper-body-8")
    trajectory, _ = retarget(plan, rig)
    plot_retarget(plan, rig, trajectory, IMAGES / "retarget.png")


def character_picture() -> None:
    """Frames of the preview GIF side by side (docs/images/character.png)."""
    import tempfile

    from midi_dancer.planner.character import animate
    from midi_dancer.robot.media.plots import preview_animation
    from PIL import Image

    plan = plan_motion(melody_of(song_from_midi(demo_midi(), "demo")), preset("default"))
    with tempfile.TemporaryDirectory() as folder:
        gif = preview_animation(animate(plan), plan.beat_times, Path(folder) / "air.gif", seconds=9)
        movie = Image.open(gif)
        shots = []
        for k in (3, 45, 75, 105, 128):
            movie.seek(min(k, movie.n_frames - 1))
            shots.append(movie.convert("RGB").crop((60, 60, 440, 560)))
        strip = Image.new("RGB", (380 * len(shots), 500), "white")
        for i, shot in enumerate(shots):
            strip.paste(shot, (380 * i, 0))
        strip.save(IMAGES / "character.png")




def whole_song_picture(path: Path | None = None) -> None:
    """The paper's choreography against the default on a whole real song, in world space, as the audience
    sees it (docs/images/whole-song.png): openttd-openmsx's flying_scotsman.mid when it is installed."""
    import sys

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from midi_dancer.planner.motion import plan_song
    from midi_dancer.planner.music import load_song
    from midi_dancer.planner.music.texture import song_texture

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from devtools.musicality import world_motion
    from devtools.track_truth import OPENMSX

    path = path or OPENMSX / "flying_scotsman.mid"
    song = load_song(path)
    texture = song_texture(song)
    fig, axes = plt.subplots(4, 1, figsize=(12, 8.5), sharex=True)
    for name, colour in (("paper-a", "0.55"), ("default", "crimson")):
        plan = plan_song(song, preset(name))
        motion = world_motion(plan, texture.duration_s)
        s = motion.speeds
        frames = plan.sample(motion.t)
        label = f"{name} ({'the paper' if name == 'paper-a' else 'this product'})"
        axes[0].plot(motion.t, s["right"], color=colour, lw=0.6, label=label)
        axes[1].plot(motion.t, motion.left[:, 1] - motion.left[0, 1], color=colour, lw=0.8, label=label)
        axes[2].plot(motion.t, frames.waist_lean + frames.waist_yaw, color=colour, lw=0.8, label=label)
        axes[3].plot(motion.t, frames.head_pitch, color=colour, lw=0.8, label=label)
    loud = texture.loudness
    for ax in axes:
        ax.fill_between(texture.start_s, 0, 1, where=texture.sounding, step="post", color="tab:blue", alpha=0.06,
                        transform=ax.get_xaxis_transform(), label="music sounds")
    axes[0].plot(texture.start_s, loud * axes[0].get_ylim()[1], color="tab:blue", lw=0.7, ls=":",
                 label="loudness (scaled)")
    for ax, title in zip(axes, ("right wrist speed, world (mm/s)", "left wrist height, world (mm from start)",
                                "waist lean / twist (°)", "head nod (°, + down)"), strict=True):
        ax.set_ylabel(title, fontsize=8)
    axes[0].legend(fontsize=7, loc="upper right", ncol=4)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{path.name}: the whole song danced (world-space motion of the character)")
    fig.tight_layout()
    fig.savefig(IMAGES / "whole-song.png", dpi=110)
    plt.close(fig)


def meter_picture() -> None:
    """Waist and head on the meter in 3/4 and 6/8 (docs/images/meter.png): downbeats strongest."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mido
    import numpy as np
    from midi_dancer.planner.motion import plan_song
    from midi_dancer.planner.music import song_from_midi

    fig, axes = plt.subplots(2, 1, figsize=(11, 5), sharex=True)
    for ax, (num, den) in zip(axes, ((3, 4), (6, 8)), strict=True):
        tpq, quarter = 480, 1.5 if den == 8 else 1.0
        per_bar = num // 3 if den == 8 else num
        track = mido.MidiTrack([mido.MetaMessage("time_signature", numerator=num, denominator=den, time=0),
                                mido.MetaMessage("set_tempo", tempo=mido.bpm2tempo(100), time=0)])
        beats = 6 * per_bar
        for b in range(beats):
            track.append(mido.Message("note_on", note=60 + b % 5, velocity=90, time=0))
            track.append(mido.Message("note_off", note=60 + b % 5, time=int(quarter * tpq)))
        song = song_from_midi(mido.MidiFile(type=0, ticks_per_beat=tpq, tracks=[track]), f"{num}/{den}")
        plan = plan_song(song, preset("default"))
        t = np.linspace(0, song.duration_s, 2000)
        frames = plan.sample(t)
        ax.plot(t, frames.waist_lean, label="waist lean (°)")
        ax.plot(t, frames.head_pitch, label="head nod (°, + down)")
        for k, b in enumerate(song.grid.seconds[:beats]):
            ax.axvline(b, color="crimson" if k % per_bar == 0 else "0.8", lw=1.2 if k % per_bar == 0 else 0.6)
        ax.set_title(f"{num}/{den}: red lines downbeats, grey lines beats", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(IMAGES / "meter.png", dpi=110)
    plt.close(fig)



def readability_picture(path: Path | None = None) -> None:
    """The melody and the beat as the audience reads them, the paper against the default
    (docs/images/readability.png): world wrist height against absolute pitch at each note, and the world
    wrist speed around the beats (median over the beats, beat-aligned)."""
    import sys

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from midi_dancer.planner.motion import plan_song
    from midi_dancer.planner.motion.groove import is_lead_note
    from midi_dancer.planner.music import load_song
    from midi_dancer.planner.music.texture import song_texture

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from devtools.musicality import world_motion
    from devtools.track_truth import SHARED_MIDI

    path = path or SHARED_MIDI / "leadSheet__fosterBrownHair_arranged.mid"
    song = load_song(path)
    texture = song_texture(song)
    fig, (pitch_ax, beat_ax) = plt.subplots(1, 2, figsize=(12, 4.5))
    window = np.linspace(-0.4, 0.4, 81)
    for name, colour in (("paper-a", "0.55"), ("default", "crimson")):
        plan = plan_song(song, preset(name))
        motion = world_motion(plan, texture.duration_s, fps=100.0)
        m = plan.melody
        lead = is_lead_note(m)
        height = np.interp(m.onset_s[lead], motion.t, motion.right[:, 1])
        r = np.corrcoef(height, m.pitch[lead])[0, 1]
        pitch_ax.plot(m.pitch[lead] + (0.15 if name == "default" else -0.15), height, ".", color=colour, ms=4,
                      label=f"{name}: r = {r:.2f}")
        speed = motion.speeds["right"]
        beats = m.onset_s[lead & m.is_beat]
        around = np.array([np.interp(b + window, motion.t, speed) for b in beats])
        beat_ax.plot(window * 1000, np.median(around, axis=0), color=colour, label=name)
    pitch_ax.set_xlabel("MIDI pitch of the note")
    pitch_ax.set_ylabel("right wrist height, world (mm)")
    pitch_ax.set_title("the melody: height against absolute pitch", fontsize=10)
    pitch_ax.legend(fontsize=8)
    beat_ax.axvline(0, color="0.8")
    beat_ax.set_xlabel("time from the beat (ms)")
    beat_ax.set_ylabel("right wrist speed, world (mm/s), median over beats")
    beat_ax.set_title("the beat: a stop and a hold at each accent", fontsize=10)
    beat_ax.legend(fontsize=8)
    fig.suptitle(f"{path.name}: what the audience reads (world space)")
    fig.tight_layout()
    fig.savefig(IMAGES / "readability.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
    retarget_picture()
    character_picture()
    whole_song_picture()
    meter_picture()
    readability_picture()

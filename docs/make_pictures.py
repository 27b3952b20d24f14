"""Regenerate the pictures in docs/images from the bundled demo song: `.venv/bin/python docs/make_pictures.py`."""

from __future__ import annotations

from pathlib import Path

from midi_dancer.planner.motion import plan_motion
from midi_dancer.planner.music import melody_of, song_from_midi
from midi_dancer.planner.music.demo import demo_midi
from midi_dancer.planner.style import preset
from midi_dancer.robot.plots import plot_parameter_effects, plot_plan

IMAGES = Path(__file__).resolve().parent / "images"


def main() -> None:
    IMAGES.mkdir(exist_ok=True)
    melody = melody_of(song_from_midi(demo_midi(), "demo"))
    for name in ("default", "paper-a", "paper-b"):
        plot_plan(plan_motion(melody, preset(name)), IMAGES / f"plan-{name}.png", 4,
                  title=f"Bach, Air (bundled demo) — style {name}")
    variations = {
        "y_scale": (3, 14), "smooth": (11, 150), "reflectance": (0, 100), "l1": (10, 120),
        "l2": (0, 120), "x_available": (150, 400),
    }
    plot_parameter_effects(lambda style: plan_motion(melody, style), preset("default"), variations,
                           IMAGES / "parameters.png")
    print(f"wrote pictures to {IMAGES}")


if __name__ == "__main__":
    main()


def retarget_picture() -> None:
    from midi_dancer.robot.plots import plot_retarget
    from midi_dancer.robot.retarget import retarget
    from midi_dancer.robot.rig import load_rig

    plan = plan_motion(melody_of(song_from_midi(demo_midi(), "demo")), preset("default"))
    rig = load_rig("upper-body-8")
    trajectory, _ = retarget(plan, rig)
    plot_retarget(plan, rig, trajectory, IMAGES / "retarget.png")


def character_picture() -> None:
    """Frames of the preview GIF side by side (docs/images/character.png)."""
    import tempfile

    from midi_dancer.planner.character import animate
    from midi_dancer.robot.plots import preview_animation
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


if __name__ == "__main__":
    retarget_picture()
    character_picture()

"""What an audience sees: coverage, body bars, left-hand bars and loudness on every real song present.

Figures from the character's world-space motion (devtools/musicality.py says how each is taken), per
song and summarised (median, min), for a style (default: `default`; `--style paper-a` for the paper's),
plus two test songs whose loudness swells (velocity, CC11). And the speed budget on upper-body-8: the
arm's largest joint speed the plan asks for (99th percentile of |dθ/dt| over the joint's limit, the
largest joint) and the share of beat accents kept, with accents on every beat (min_accent_s 0) against
the style fitted to the rig (`style_for_rig`). Prints JSON.
Run: `.venv/bin/python bench/musicality.py [--style NAME] [--songs N]`.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from datetime import date
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository: devtools/

from midi_dancer.planner.motion import plan_song  # noqa: E402
from midi_dancer.planner.music import load_song, song_from_midi  # noqa: E402
from midi_dancer.planner.music.texture import song_texture  # noqa: E402
from midi_dancer.planner.style import preset  # noqa: E402
from midi_dancer.robot.rig import load_rig  # noqa: E402
from midi_dancer.robot.rig.retarget import plan_angles, style_for_rig  # noqa: E402

from devtools.musicality import dynamics_midi, musicality  # noqa: E402
from devtools.track_truth import available_songs  # noqa: E402

FIGURES = ("coverage", "body_bars", "left_bars", "loudness_r", "pitch_r", "boundary_steps", "beat_valleys",
           "false_accents", "chance", "hold_ms", "motif_consistency", "motif_consistency_torso", "octave_mm_rig")


def summary(rows: list[dict]) -> dict:
    out = {}
    for name in FIGURES:
        values = [r[name] for r in rows if r[name] is not None]
        if values:
            out[name] = {"median": round(float(np.median(values)), 3), "min": round(float(np.min(values)), 3),
                         "songs": len(values)}
    out["shorter_than_song"] = [r["file"] for r in rows if r["plan_s"] < r["song_s"] - 0.5]
    return out


def speed_demand(plan, rig) -> float:
    """The largest joint's 99th-percentile speed the plan asks of the rig, over that joint's limit."""
    t = np.arange(0.0, plan.duration_s, 1.0 / rig.control_hz)
    wanted, _ = plan_angles(plan, rig, t)
    limit = {j.role: np.radians(j.max_velocity_dps) for j in rig.joints}
    return max(float(np.percentile(np.abs(np.diff(v)) * rig.control_hz / limit[r], 99)) for r, v in wanted.items())


def speed_budget(songs, style, rig_name: str = "upper-body-8") -> dict:
    rig = load_rig(rig_name)
    rows = []
    for path, song in songs:
        every = plan_song(song, style.replace(min_accent_s=0.0))
        fitted = plan_song(song, style_for_rig(style, rig))
        rows.append({"file": path.name, "demand_every_beat": round(speed_demand(every, rig), 3),
                     "demand_fitted": round(speed_demand(fitted, rig), 3),
                     "accents_kept": round(len(fitted.beat_times) / max(len(every.beat_times), 1), 3)})
    med = {k: round(float(np.median([r[k] for r in rows])), 3) for k in ("demand_every_beat", "demand_fitted",
                                                                       "accents_kept")}
    return {"rig": rig_name, "min_accent_s_fitted": round(style_for_rig(style, rig).min_accent_s, 3),
            "median": med, "max_demand_every_beat": max(r["demand_every_beat"] for r in rows),
            "max_demand_fitted": max(r["demand_fitted"] for r in rows), "songs": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--style", default="default")
    parser.add_argument("--songs", type=int, default=0, help="only the first N songs (0: all)")
    args = parser.parse_args()
    style = preset(args.style)
    paths = available_songs()[: args.songs or None]
    songs = [(path, load_song(path)) for path in paths]
    rows = []
    for path, song in songs:
        figures = musicality(plan_song(song, style), song_texture(song))
        rows.append({"file": path.name, **{k: (round(v, 3) if isinstance(v, float) else v)
                                           for k, v in figures.items()}})
    swelling = []
    for kind in ("velocity", "expression"):
        song = song_from_midi(dynamics_midi(kind), f"<{kind} swell>")
        swelling.append({"file": song.source, **musicality(plan_song(song, style), song_texture(song))})
    print(json.dumps({
        "benchmark": "musicality (world-space motion of the character)",
        "date": date.today().isoformat(),
        "machine": f"{platform.machine()} Python {platform.python_version()}",
        "style": args.style,
        "real_songs": summary(rows),
        "speed_budget": speed_budget(songs, style) if style.min_accent_s > 0 else None,
        "swelling_songs": [{k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()} for r in swelling],
        "songs": rows,
    }, indent=1))


if __name__ == "__main__":
    main()

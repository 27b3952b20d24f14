"""What an audience sees: coverage, body bars, left-hand bars and loudness on every real song present.

Figures from the character's world-space motion (devtools/musicality.py says how each is taken), per
song and summarised (median, min), for a style (default: `default`; `--style paper-a` for the paper's),
plus two test songs whose loudness swells (velocity, CC11). Prints JSON.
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

from devtools.musicality import dynamics_midi, musicality  # noqa: E402
from devtools.track_truth import available_songs  # noqa: E402

FIGURES = ("coverage", "body_bars", "left_bars", "loudness_r")


def summary(rows: list[dict]) -> dict:
    out = {}
    for name in FIGURES:
        values = [r[name] for r in rows if r[name] is not None]
        if values:
            out[name] = {"median": round(float(np.median(values)), 3), "min": round(float(np.min(values)), 3),
                         "songs": len(values)}
    out["shorter_than_song"] = [r["file"] for r in rows if r["plan_s"] < r["song_s"] - 0.5]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--style", default="default")
    parser.add_argument("--songs", type=int, default=0, help="only the first N songs (0: all)")
    args = parser.parse_args()
    style = preset(args.style)
    paths = available_songs()[: args.songs or None]
    rows = []
    for path in paths:
        song = load_song(path)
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
        "swelling_songs": [{k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()} for r in swelling],
        "songs": rows,
    }, indent=1))


if __name__ == "__main__":
    main()

"""The feasibility verdict on every real song (robot/rig/verdict.py), as `perform` gives it before a show:
how much of each song the default rig's servos cut down by more than 3°, in the `default` and the `calm`
style, and the verdict's level. Prints JSON (docs/benchmarks.md, "The feasibility verdict").

    python bench/verdict.py [--rig upper-body-8] [--limit N]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from midi_dancer.planner.music import load_song  # noqa: E402
from midi_dancer.planner.style import preset  # noqa: E402
from midi_dancer.robot.rig import load_rig  # noqa: E402
from midi_dancer.robot.show.parts import prepare_part  # noqa: E402
from midi_dancer.robot.show.request import ShowRequest  # noqa: E402

from devtools.track_truth import available_songs  # noqa: E402

STYLES = ("default", "calm")


def verdicts(path: Path, rig) -> dict:
    """The verdict of one song in each style, as perform plans and retargets it."""
    song = load_song(path)
    out = {"song": path.name, "seconds": round(song.duration_s, 1)}
    for name in STYLES:
        verdict = prepare_part(song, rig, preset(name), ShowRequest(), shared=False, style_name=name).verdict
        out[name] = {"level": verdict.level, "visible_share": round(verdict.visible_share, 3),
                     "largest_change_deg": round(verdict.largest_change_deg, 1)}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rig", default="upper-body-8")
    parser.add_argument("--limit", type=int, default=None, help="only the N shortest songs")
    args = parser.parse_args()
    rig = load_rig(args.rig)
    songs = sorted(available_songs(), key=lambda p: load_song(p).duration_s)[: args.limit]
    rows = [verdicts(p, rig) for p in songs]
    levels = ("follows", "trimmed", "too fast")
    summary = {name: {level: sum(r[name]["level"] == level for r in rows) for level in levels} for name in STYLES}
    print(json.dumps({"rig": args.rig, "songs": len(rows), "levels": summary, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()

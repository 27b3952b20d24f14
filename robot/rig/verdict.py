"""The feasibility verdict: in one line, whether a rig's servos can dance the plan as planned.

`retarget` makes every joint's motion feasible by making it smaller where it must (never later); its
report counts, per joint, the samples it changed. The verdict reads that report as a user would want it
read: how much of the dance is visibly cut down (a joint more than `VISIBLE_DEG` off its plan), which
joints do the cutting, by how much at most, and what to do about it.

- **follows**: no joint is ever visibly off its plan;
- **trimmed**: some moments are cut down (under `TOO_FAST_SHARE` of the song) — the dance still reads;
- **too fast**: a large share of the song is cut down: the robot will look sluggish or flattened; a
  calmer style (`calm`) or a smaller `workspace_scale` in the rig file is the fix.
"""

from __future__ import annotations

from dataclasses import dataclass

from .retarget import VISIBLE_DEG, RetargetReport

TOO_FAST_SHARE = 0.10  # more than this share of the song's samples visibly cut down: too fast
CALM_STYLE = "calm"


@dataclass(frozen=True)
class Verdict:
    level: str  # "follows", "trimmed" or "too fast"
    visible_share: float  # share of samples with a joint more than VISIBLE_DEG off its plan
    limited_share: float  # share of samples the limits changed at all (> 0.05°)
    largest_change_deg: float
    limiting_joints: tuple[str, ...]  # the joints that are visibly cut down, the most often first
    advice: str  # what to do ("" when nothing needs doing)

    def line(self) -> str:
        """The verdict in one line, e.g. "feasibility: too fast for the servos — 33 % of the song is cut
        down (up to 38° on r_shoulder_roll, r_shoulder_pitch): try `--style calm`"."""
        if self.level == "follows":
            return (f"feasibility: the servos follow the plan (at most {self.largest_change_deg:.1f}° off it, "
                    f"{_percent(self.limited_share)} of samples touched)")
        joints = ", ".join(self.limiting_joints[:3]) + (", …" if len(self.limiting_joints) > 3 else "")
        what = "trimmed where it is fastest" if self.level == "trimmed" else "too fast for the servos"
        return (f"feasibility: {what} — {_percent(self.visible_share)} of the song is cut down by more than "
                f"{VISIBLE_DEG:g}° (up to {self.largest_change_deg:.0f}° on {joints})"
                + (f": {self.advice}" if self.advice else ""))

    def as_dict(self) -> dict:
        return {"level": self.level, "visible_share": round(self.visible_share, 4),
                "limited_share": round(self.limited_share, 4), "largest_change_deg": round(self.largest_change_deg, 2),
                "limiting_joints": list(self.limiting_joints), "advice": self.advice, "line": self.line()}


def _percent(share: float) -> str:
    return "under 1 %" if 0 < share < 0.01 else f"{100 * share:.0f} %"


def feasibility_verdict(report: RetargetReport, style_name: str | None = None) -> Verdict:
    """The verdict of a retarget report; `style_name` (a preset or a style file) shapes the advice."""
    samples = max(report.samples, 1)
    joints = sorted((j for j in report.joints if j.visible_samples), key=lambda j: -j.visible_samples)
    visible = report.visible_samples / samples
    level = "follows" if not joints else "too fast" if visible > TOO_FAST_SHARE else "trimmed"
    advice = ""
    if level == "too fast":
        advice = ("try `--style calm` (smaller, slower motion), or a smaller `workspace_scale` in the rig file"
                  if style_name != CALM_STYLE else
                  "even the calm style is too fast: give the rig a smaller `workspace_scale`, or dance a slower song")
    return Verdict(level, visible, report.limited_samples / samples, report.largest_change_deg,
                   tuple(j.name for j in joints), advice)

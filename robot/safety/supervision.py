"""Is every joint still following its goals? A joint that trails them far for a while is limp (its torque
switched off by another program, a brown-out reboot), blocked (a person, a cable, the table) or
overloaded: the show stops (torque off at once) rather than go on pushing — or leave the arm to swing
back when the obstacle goes.

The goals a joint was given in the last `WINDOW_S` (and the two before them: a profiled command's move
takes up to a second) span where a following servo can be; the following error is how far its present
position lies outside that span. Dense streaming's goals lead the shaft by its tracking lag (tens of ms,
a few degrees at speed) and a profiled move runs between its two goals, so a healthy joint's error is
0–5°; `SafetyOptions.following_bound_deg` (20°) for `following_time_s` (0.5 s) in a row is a stop.
With telemetry at 10 Hz a limp or blocked joint stops the show within about 0.6 s of passing the bound
(which a joint stuck while its goals move on at 90°/s passes 0.3 + 20/90 ≈ 0.5 s after it stuck).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ..dynamixel.models import degrees_to_ticks, ticks_to_degrees
from ..rig import Rig
from .stops import PerformanceStopped

WINDOW_S = 0.3  # the goals of this long before a position read span where the joint may be
EARLIER_GOALS = 2  # ... with this many goals from before the window


class FollowingWatch:
    """The goals written (monotonic s, ticks per rig joint) and each joint's time beyond the bound."""

    def __init__(self, rig: Rig, bound_deg: float, time_s: float) -> None:
        self.rig, self.bound_ticks, self.time_s = rig, degrees_to_ticks(bound_deg), time_s
        self.goals: deque[tuple[float, np.ndarray]] = deque()
        self.beyond_since: dict[int, float] = {}  # joint index → when it first was beyond the bound
        self.worst_deg = 0.0  # the largest following error seen (degrees)

    def commanded(self, t: float, goal: np.ndarray) -> None:
        """A goal was written at monotonic time `t`."""
        self.goals.append((t, np.asarray(goal)))
        while len(self.goals) > EARLIER_GOALS + 1 and self.goals[EARLIER_GOALS][0] < t - WINDOW_S:
            self.goals.popleft()

    def error_ticks(self, t: float, present: np.ndarray) -> np.ndarray:
        """How far each joint is outside the span of its recent goals at time `t` (ticks, ≥ 0)."""
        recent = [g for when, g in self.goals if when >= t - WINDOW_S]
        earlier = [g for when, g in self.goals if when < t - WINDOW_S][-EARLIER_GOALS:]
        goals = np.array(earlier + recent)
        if not len(goals):
            return np.zeros(len(present))
        low, high = goals.min(axis=0), goals.max(axis=0)
        return np.maximum(low - present, 0) + np.maximum(present - high, 0)

    def check(self, t: float, present: np.ndarray) -> None:
        """A position read at monotonic time `t`; raises PerformanceStopped for a joint beyond the bound
        for `time_s` in a row."""
        error = self.error_ticks(t, np.asarray(present))
        self.worst_deg = max(self.worst_deg, ticks_to_degrees(float(error.max(initial=0.0))))
        for j, e in enumerate(error):
            if e <= self.bound_ticks:
                self.beyond_since.pop(j, None)
                continue
            since = self.beyond_since.setdefault(j, t)
            if t - since >= self.time_s:
                joint = self.rig.joints[j]
                raise PerformanceStopped(
                    f"servo {joint.servo_id} ({joint.name}) trails its goals by {ticks_to_degrees(e):.0f}° "
                    f"for {t - since:.1f} s: limp, blocked or overloaded — torque turned off")

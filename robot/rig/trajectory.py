"""JointTrajectory: rig joint angles (radians) against time at the control rate; CSV and NPZ files."""

from __future__ import annotations

import csv
import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.inputs import MAX_SAMPLES, archive_problem, csv_cell, input_file_problem

from ..output_file import replacing
from .rigs import Rig

MAX_TRAJECTORY_BYTES = 1 << 30  # a 6-hour trajectory of 8 joints at 100 Hz is ~230 MB as CSV, ~140 MB as NPZ


class TrajectoryError(MidiDancerError):
    """A trajectory file that cannot be read or does not fit the rig."""


@dataclass(frozen=True)
class JointTrajectory:
    """Angles (k, J) in radians of the named joints at times (k,) seconds, evenly spaced at `rate_hz`."""

    times_s: np.ndarray
    names: tuple[str, ...]
    angles_rad: np.ndarray
    rate_hz: float

    def column(self, name: str) -> np.ndarray:
        return self.angles_rad[:, self.names.index(name)]

    def until(self, seconds: float) -> JointTrajectory:
        """The samples at times up to `seconds`."""
        keep = self.times_s <= seconds
        return JointTrajectory(self.times_s[keep], self.names, self.angles_rad[keep], self.rate_hz)

    def to_ticks(self, rig: Rig) -> np.ndarray:
        """Servo ticks (k, J), int; raises if any angle lies outside its joint's calibrated limits."""
        by_name = {j.name: j for j in rig.joints}
        return np.stack([by_name[n].to_ticks(self.angles_rad[:, i]) for i, n in enumerate(self.names)], axis=1)

    @classmethod
    def from_ticks(cls, rig: Rig, times_s: np.ndarray, ticks: np.ndarray, names: tuple[str, ...],
                   rate_hz: float) -> JointTrajectory:
        by_name = {j.name: j for j in rig.joints}
        angles = np.stack([by_name[n].from_ticks(ticks[:, i]) for i, n in enumerate(names)], axis=1)
        return cls(np.asarray(times_s, dtype=np.float64), names, angles, rate_hz)

    def save(self, path: str | Path) -> Path:
        """Write CSV (t_s, then one `<joint>_rad` column per joint) or NPZ, by the file's suffix."""
        out = Path(path)
        with replacing(out, TrajectoryError) as temporary:
            if out.suffix == ".npz":
                np.savez_compressed(temporary, times_s=self.times_s, angles_rad=self.angles_rad,
                                    names=np.array(self.names), rate_hz=self.rate_hz)
            else:
                with temporary.open("w", newline="") as f:
                    writer = csv.writer(f)
                    writer.writerow(["t_s"] + [csv_cell(f"{n}_rad") for n in self.names])
                    for t, row in zip(self.times_s, self.angles_rad, strict=True):
                        writer.writerow([f"{t:.6f}"] + [f"{v:.9f}" for v in row])
        return out


def load_trajectory(path: str | Path) -> JointTrajectory:
    """Read a trajectory written by `JointTrajectory.save` (CSV or NPZ)."""
    src = Path(path)
    problem = (archive_problem if src.suffix == ".npz" else input_file_problem)(src, MAX_TRAJECTORY_BYTES,
                                                                                "a trajectory")
    if problem is not None:
        raise TrajectoryError(f"{src}: {problem}")
    try:
        if src.suffix == ".npz":
            with np.load(src) as data:
                return JointTrajectory(data["times_s"], tuple(str(n) for n in data["names"]), data["angles_rad"],
                                       float(data["rate_hz"]))
        with src.open(newline="") as f:
            rows = list(itertools.islice(csv.reader(f), MAX_SAMPLES + 2))
    except (OSError, KeyError, ValueError, csv.Error) as exc:
        raise TrajectoryError(f"{src}: cannot read a trajectory ({exc})") from None
    header = rows[0] if rows else []
    if len(header) < 2 or header[0] != "t_s" or not all(h.endswith("_rad") for h in header[1:]):
        raise TrajectoryError(f"{src}: not a trajectory CSV (header must be t_s, <joint>_rad, ...)")
    try:
        values = np.array([[float(v) for v in row] for row in rows[1:]], dtype=np.float64)
    except ValueError as exc:
        raise TrajectoryError(f"{src}: bad number ({exc})") from None
    if len(values) > MAX_SAMPLES:
        raise TrajectoryError(f"{src}: more than {MAX_SAMPLES} rows (6 hours at 100 Hz)")
    if values.ndim != 2 or values.shape[1] != len(header) or len(values) < 2:
        raise TrajectoryError(f"{src}: rows must have {len(header)} numbers and there must be at least two")
    times = values[:, 0]
    rate = 1.0 / float(np.median(np.diff(times)))
    return JointTrajectory(times, tuple(h[: -len("_rad")] for h in header[1:]), values[:, 1:], rate)


def interpolate_frame(times_s: np.ndarray, frames: np.ndarray, t_s: float | np.ndarray) -> np.ndarray:
    """The frame (ticks) at trajectory time `t_s` — or each joint at its own time (`t_s` per joint, (J,)) —
    linear between the planned frames (held before the first and after the last)."""
    t = np.broadcast_to(np.asarray(t_s, dtype=np.float64), frames.shape[1:])
    k = np.clip((t - times_s[0]) / (times_s[1] - times_s[0]), 0.0, len(times_s) - 1)
    lo = k.astype(np.int64)
    hi = np.minimum(lo + 1, len(times_s) - 1)
    columns = np.arange(frames.shape[1])
    low, high = frames[lo, columns], frames[hi, columns]
    return np.rint(low + (high - low) * (k - lo)).astype(np.int64)

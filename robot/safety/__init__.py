"""The safety room both shows use (`perform` of a song, `live`): how a show starts, runs and stops safely
on the servo bus. `safe_show` is the one way in: verify and configure, refuse a servo outside its
limits, hold the present pose, torque on, arm the Bus Watchdog; then the one loop (`run_frames`) drives
the show's frame source and writes through the `Guard` (limit-checked goals, telemetry and health reads
at the options' cadence); every exit — the end,
Ctrl-C / SIGTERM, a safety stop, an error — ramps to rest and turns torque off, or turns it off at once.
"""

from .guard import Guard, PerformanceReport, SafetyOptions, ramp_frames, record_timing, safe_show
from .loop import Frame, FrameSource, frames_behind, run_frames
from .stops import (
    END_OF_INPUT,
    END_OF_SONG,
    INPUT_GONE,
    SAFETY_STOP,
    STOPPED,
    STOPPED_IN_START_RAMP,
    TIME_UP,
    PerformanceStopped,
    StopRequest,
    WatchdogTripped,
    stop_count,
    stop_reason,
)

__all__ = ["END_OF_INPUT", "END_OF_SONG", "INPUT_GONE", "SAFETY_STOP", "STOPPED", "STOPPED_IN_START_RAMP", "TIME_UP",
           "Frame", "FrameSource", "Guard", "PerformanceReport", "PerformanceStopped", "SafetyOptions", "StopRequest",
           "WatchdogTripped", "frames_behind", "ramp_frames", "record_timing", "run_frames", "safe_show", "stop_count",
           "stop_reason"]

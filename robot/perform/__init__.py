"""Performing a song: stream a rig's joint trajectory to the servos on deadlines, with music, safely."""

from ..safety import PerformanceReport, PerformanceStopped
from .performer import PerformOptions, perform

__all__ = ["PerformOptions", "PerformanceReport", "PerformanceStopped", "perform"]

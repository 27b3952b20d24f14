"""Performing: stream a rig's joint trajectory to the servos on deadlines, with music, safely."""

from .performer import PerformanceReport, PerformanceStopped, PerformOptions, perform

__all__ = ["PerformOptions", "PerformanceReport", "PerformanceStopped", "perform"]

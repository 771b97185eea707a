"""Sampling-based motion planning: RRT* and path utilities.

Depends only on numpy and :mod:`highfive.space`: collision checkers are used through
the :class:`EdgeChecker` protocol, never imported.
"""

from __future__ import annotations

from highfive.planning.path import (
    EdgeChecker,
    path_cost,
    resample,
    segment_durations,
    shortcut,
    time_parametrize,
    verify_path,
)
from highfive.planning.rrt_star import (
    PlannerStatus,
    PlanResult,
    RRTStar,
    RRTStarOptions,
    SearchTree,
    WarmStart,
    default_steering_range,
)

__all__ = [
    "EdgeChecker",
    "PlanResult",
    "PlannerStatus",
    "RRTStar",
    "RRTStarOptions",
    "SearchTree",
    "WarmStart",
    "default_steering_range",
    "path_cost",
    "resample",
    "segment_durations",
    "shortcut",
    "time_parametrize",
    "verify_path",
]

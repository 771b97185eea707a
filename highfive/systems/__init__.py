"""Drake systems: the planner LeafSystem, trajectory following, obstacle motion, the diagram.

A thin adapter over :mod:`highfive.planning` via :mod:`highfive.missions` (DESIGN §6).
Names are imported lazily so that ``python -m highfive.systems.diagram`` runs cleanly.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "HighFiveDiagram": "diagram", "HighFiveRun": "diagram", "MakeHighFiveDiagram": "diagram",
    "RunHighFive": "diagram", "graphviz_source": "diagram", "write_diagram": "diagram",
    "ObstacleMotionSource": "planner_system", "PlannerState": "planner_system",
    "PlannerSystem": "planner_system", "TrajectoryFollower": "planner_system",
    "make_trajectory": "planner_system",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        module = importlib.import_module(f"highfive.systems.{_EXPORTS[name]}")
        return getattr(module, name)
    raise AttributeError(f"module 'highfive.systems' has no attribute {name!r}")

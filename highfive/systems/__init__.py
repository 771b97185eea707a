"""Drake systems: the planner LeafSystem, trajectory following, obstacle motion, the diagram.

A thin adapter over :mod:`highfive.planning` via :mod:`highfive.missions`.
Names are imported lazily so that ``python -m highfive.systems.diagram`` runs cleanly.
"""

from __future__ import annotations

from highfive.util import lazy_exports

_EXPORTS = {
    "HighFiveDiagram": "diagram", "HighFiveRun": "diagram", "MakeHighFiveDiagram": "diagram",
    "RunHighFive": "diagram", "graphviz_source": "diagram", "write_diagram": "diagram",
    "ObstacleMotionSource": "planner_system", "PlannerState": "planner_system",
    "PlannerSystem": "planner_system", "TrajectoryFollower": "planner_system",
    "make_trajectory": "planner_system",
}

__all__ = sorted(_EXPORTS)


__getattr__ = lazy_exports(__name__, _EXPORTS)

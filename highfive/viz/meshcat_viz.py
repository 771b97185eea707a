"""Meshcat drawing and recording of a highfive run.

Shows the robot, walls, humans and moving obstacles (through the diagram's
MeshcatVisualizer), the goal palms (small spheres at the high-five targets), each
mission's RRT* tree as hand-position line segments, and the hand's trace along the
executed trajectory; records the simulated missions so the static HTML replays them.

Meshcat listens on localhost only, never on all interfaces.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams, Rgba, Sphere
from pydrake.math import RigidTransform

from highfive.robot.model import palm_pose
from highfive.scene.geometry import targets
from highfive.util import atomic_write_text

TARGET_RADIUS = 0.04  # metres
TREE_COLORS = (Rgba(0.2, 0.45, 0.9, 0.6), Rgba(0.2, 0.7, 0.35, 0.6), Rgba(0.8, 0.5, 0.1, 0.6))
TRACE_COLOR = Rgba(0.9, 0.1, 0.6, 1.0)
TARGET_COLOR = Rgba(0.1, 0.8, 0.2, 1.0)
PATH_COLOR = Rgba(0.1, 0.1, 0.1, 1.0)


def start_meshcat(port: int | None = None) -> Meshcat:
    """A Meshcat server bound to localhost (port None: the first free one from 7000)."""
    params = MeshcatParams()
    params.host = "localhost"
    if port is not None:
        params.port = int(port)
    return Meshcat(params)


def draw_targets(meshcat: Meshcat, scenario, prefix: str = "/highfive/targets") -> None:
    """A small sphere at every mission's high-five target."""
    for i, target in enumerate(targets(scenario)):
        path = f"{prefix}/mission{i}"
        meshcat.SetObject(path, Sphere(TARGET_RADIUS), TARGET_COLOR)
        meshcat.SetTransform(path, RigidTransform(np.asarray(target.position, float)))


def hand_positions(Q) -> np.ndarray:
    """(n, 3) palm centres of configurations Q (n, 7)."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    if len(Q) == 0:
        return np.zeros((0, 3))
    return np.asarray(palm_pose(Q)[0]).reshape(-1, 3)


def draw_tree(meshcat: Meshcat, path: str, nodes, parents, rgba: Rgba) -> int:
    """An RRT* tree as line segments between the hand positions of parent and child.

    Returns:
        The number of segments drawn.
    """
    parents = np.asarray(parents, dtype=int)
    child = np.flatnonzero(parents >= 0)
    if len(child) == 0:
        return 0
    P = hand_positions(nodes)
    start = np.asfortranarray(P[parents[child]].T)
    end = np.asfortranarray(P[child].T)
    meshcat.SetLineSegments(path, start, end, 1.0, rgba)
    return len(child)


def draw_line(meshcat: Meshcat, path: str, points, rgba: Rgba, width: float = 3.0) -> None:
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(points) >= 2:
        meshcat.SetLine(path, np.asfortranarray(points.T), width, rgba)


@dataclass
class VisualizationResult:
    """What :func:`visualize_run` drew and simulated."""

    run: object  # highfive.systems.HighFiveRun
    tree_segments: int
    html: str | None = None


def visualize_run(problem, meshcat: Meshcat, *, seed: int = 0, options=None,
                  progress: Callable[[str], None] | None = None) -> VisualizationResult:
    """Simulate every mission of a :class:`~highfive.problem.Problem` on ``meshcat``.

    ``options``: :class:`~highfive.missions.MissionOptions` (planner budget included).

    Draws the targets, the RRT* trees of the final plan, the planned hand path and the
    simulated hand trace (the trace is drawn after the run, so it shows in the
    recording's final frame and in the live view).
    """
    from pydrake.geometry import MeshcatVisualizerParams

    from highfive.systems import RunHighFive

    say = progress or (lambda _message: None)
    scenario = problem.scenario
    meshcat.Delete()
    draw_targets(meshcat, scenario)
    params = MeshcatVisualizerParams()
    params.publish_period = 1.0 / 30.0
    say("planning and simulating the missions")
    run = RunHighFive(problem, meshcat=meshcat, seed=seed, options=options, progress=progress,
                      record=True, visualizer_params=params)
    plan = run.planner_state.plan
    segments = 0
    if plan is not None:
        for k, mission in enumerate(plan.missions):
            segments += draw_tree(meshcat, f"/highfive/tree/mission{mission.index}",
                                  mission.tree_nodes, mission.tree_parents,
                                  TREE_COLORS[k % len(TREE_COLORS)])
        if len(plan.path):
            from highfive.planning import resample

            dense = resample(problem.space, plan.path, 0.05)
            draw_line(meshcat, "/highfive/planned_hand_path", hand_positions(dense), PATH_COLOR,
                      2.0)
    draw_line(meshcat, "/highfive/hand_trace", run.hand_trace, TRACE_COLOR, 4.0)
    meshcat.SetCameraPose(np.array([4.5, -5.0, 4.0]), np.array([0.0, 0.0, 0.7]))
    met = ", ".join(f"mission {i + 1}: {'met' if ok else 'MISSED'} ({d * 100:.1f} cm)"
                    for i, (ok, d) in enumerate(zip(run.met, run.distances, strict=True)))
    say(f"simulated to t = {run.final_time:.2f} s; {met}; {segments} tree segments")
    return VisualizationResult(run, segments)


def write_static_html(meshcat: Meshcat, path: str | Path) -> str:
    """Write ``meshcat.StaticHtml()`` (scene and recording, self-contained) atomically."""
    html = meshcat.StaticHtml()
    atomic_write_text(path, html)
    Path(path).chmod(0o644)
    return html

"""OMPL's RRTstar on our problems: the reference peer of the benchmarks and the comparison.

OMPL plans in ``RealVectorStateSpace(7)`` with our bounds (the continuous joints q3 and
q7 bounded to [-pi, pi]: OMPL does not wrap them, so its paths are straight lines in
R^7 and may turn the long way round), with our exact checker's ``is_config_free`` as
its validity callback (a Python callback) and a motion resolution equal to our edge
step. Its RNG is not seeded from Python (there is no binding), so its runs are not
reproducible.

OMPL is optional (``pip install ompl``, the ``peer`` extra): this module imports it only
inside the functions that plan; :func:`ompl_available` says whether it is installed.
"""

from __future__ import annotations

import math
import time

import numpy as np

from highfive.constants import FINE_RECHECK_STEP
from highfive.planning.path import path_cost

# Configurations per exact batch call of the straight-line re-check.
RECHECK_BATCH = 2000


def ompl_available() -> bool:
    """Whether OMPL's Python bindings (``ompl.base``, ``ompl.geometric``) import."""
    try:
        from ompl import base, geometric  # noqa: F401
    except ImportError:
        return False
    return True


def recheck_straight_path(exact, path: np.ndarray, step: float = FINE_RECHECK_STEP) -> bool:
    """Exact check of a path interpolated straight in R^7 (no S^1 wrap, as OMPL moves).

    Args:
        exact: the exact checker (its ``are_configs_free`` decides every point).
        path: (m, 7) waypoints.
        step: largest Euclidean distance in R^7 between consecutive checked points.

    Returns:
        True when every interpolated point is free; False for an empty path.
    """
    path = np.asarray(path, dtype=float)
    if len(path) == 0:
        return False
    pts = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
        s = np.linspace(0.0, 1.0, n + 1)[1:, None]
        pts.append(a + s * (b - a))
    P = np.vstack(pts)
    return all(bool(np.all(exact.are_configs_free(P[i:i + RECHECK_BATCH])))
               for i in range(0, len(P), RECHECK_BATCH))


def straight_path_cost(space, path: np.ndarray) -> float:
    """Our metric's length of the motion OMPL executes: straight lines in R^7.

    :func:`highfive.planning.path.path_cost` wraps q3 and q7 (the short way); an OMPL
    segment may turn more than pi on them, so each segment is split into pieces under
    pi/2 on every joint first (the metric is a weighted norm of the difference, so the
    pieces add up exactly).

    Args:
        space: our :class:`~highfive.space.ConfigurationSpace`.
        path: (m, 7) waypoints.
    """
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return 0.0
    pts = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, math.ceil(float(np.max(np.abs(b - a))) / (0.5 * np.pi)))
        s = np.linspace(0.0, 1.0, n + 1)[1:, None]
        pts.append(a + s * (b - a))
    return path_cost(space, np.vstack(pts))


def setup_rrtstar(exact, space, start, goal, range_: float, threshold: float,
                  cost_threshold: float):
    """OMPL's ``SimpleSetup`` with RRTstar on our problem.

    Args:
        exact: our exact checker (the validity callback).
        space: our configuration space (bounds; its edge step is OMPL's motion
            resolution, our metric being Euclidean in R^7 with unit weights).
        start: (7,) start configuration.
        goal: (7,) goal configuration.
        range_: RRTstar's steering range (C-space units).
        threshold: goal tolerance around ``goal`` (C-space units).
        cost_threshold: path-length objective's threshold (inf: stop at the first
            solution; 0: never satisfied, run the whole budget).

    Returns:
        ``(simple_setup, calls)`` where ``calls`` is ``[validity calls, seconds in them]``,
        updated as OMPL plans.
    """
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    dim = space.dimension
    ss_space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for i in range(dim):
        bounds.setLow(i, float(space.lower[i]))
        bounds.setHigh(i, float(space.upper[i]))
    ss_space.setBounds(bounds)
    ss = og.SimpleSetup(ss_space)
    calls = [0, 0.0]

    def valid(state) -> bool:
        t = time.perf_counter()
        ok = exact.is_config_free(np.fromiter((state[i] for i in range(dim)), float, dim))
        calls[0] += 1
        calls[1] += time.perf_counter() - t
        return ok

    ss.setStateValidityChecker(valid)
    s_state, g_state = ss_space.allocState(), ss_space.allocState()
    for i in range(dim):
        s_state[i] = float(start[i])
        g_state[i] = float(goal[i])
    ss.setStartAndGoalStates(s_state, g_state, threshold)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(space.edge_step / ss_space.getMaximumExtent())
    planner = og.RRTstar(si)
    planner.setRange(range_)
    ss.setPlanner(planner)
    objective = ob.PathLengthOptimizationObjective(si)
    objective.setCostThreshold(ob.Cost(cost_threshold))
    ss.setOptimizationObjective(objective)
    ss.setup()
    return ss, calls


def _solution_states(ss, dim: int) -> np.ndarray:
    path = ss.getSolutionPath()
    return np.array([[path.getState(k)[i] for i in range(dim)]
                     for k in range(path.getStateCount())])


def run_ompl(exact, space, start, goal, time_limit_s: float, range_: float, threshold: float,
             *, return_path: bool = False) -> dict:
    """One OMPL RRTstar run, stopped at its first exact solution.

    Args:
        exact: our exact checker (validity callback and the fine re-check).
        space: our configuration space.
        start: (7,) start configuration.
        goal: (7,) goal configuration.
        time_limit_s: OMPL's planning budget, seconds.
        range_: RRTstar's steering range.
        threshold: goal tolerance around ``goal``.
        return_path: also return the solution's states (R^7, as OMPL moves) as ``"path"``.

    Returns:
        ``status`` (OMPL's), ``solved``, ``wall_time_s``, ``time_to_first_solution_s``,
        ``validity_calls``, ``validity_time_s``, ``collision_share`` and, when solved,
        ``path_states``, ``cost_r7`` (OMPL's path length), ``fine_recheck_free``
        (:func:`recheck_straight_path` at :data:`~highfive.constants.FINE_RECHECK_STEP`).
    """
    dim = space.dimension
    # any solution satisfies an infinite cost threshold: stop at the first
    ss, calls = setup_rrtstar(exact, space, start, goal, range_, threshold, float("inf"))
    t0 = time.perf_counter()
    status = ss.solve(time_limit_s)
    wall = time.perf_counter() - t0
    solved = bool(ss.haveExactSolutionPath())
    out = {"status": str(status), "solved": solved, "wall_time_s": wall,
           "time_to_first_solution_s": wall if solved else None,
           "validity_calls": calls[0], "validity_time_s": calls[1],
           "collision_share": calls[1] / wall if wall > 0 else None}
    if solved:
        Q = _solution_states(ss, dim)
        out["path_states"] = len(Q)
        out["cost_r7"] = float(ss.getSolutionPath().length())
        out["fine_recheck_free"] = recheck_straight_path(exact, Q)
        if return_path:
            out["path"] = Q
    return out


def run_ompl_anytime(exact, space, start, goal, time_limit_s: float, range_: float,
                     threshold: float, checkpoints: list[float]) -> dict:
    """One OMPL RRTstar run for the whole ``time_limit_s`` (it never stops at a solution).

    ``solve`` is called once per checkpoint interval on the same planner (RRTstar keeps
    its tree between calls), so the best cost is read at each checkpoint.

    Args:
        exact: our exact checker.
        space: our configuration space.
        start: (7,) start configuration.
        goal: (7,) goal configuration.
        time_limit_s: the whole budget, seconds (the last checkpoint, normally).
        range_: RRTstar's steering range.
        threshold: goal tolerance around ``goal``.
        checkpoints: increasing times (s) at which the best cost is read.

    Returns:
        ``status``, ``solved``, ``wall_time_s``, ``history`` (per checkpoint ``t_s``,
        ``elapsed_s``, ``cost`` in our metric, ``cost_ompl``) and, when solved,
        ``path_states``, ``best_cost`` (:func:`straight_path_cost`), ``best_cost_ompl``,
        ``goal_gap`` (our distance from the path's end to ``goal``) and
        ``fine_recheck_free``.
    """
    dim = space.dimension
    # a zero cost threshold is never satisfied: run the whole budget
    ss, _ = setup_rrtstar(exact, space, start, goal, range_, threshold, 0.0)

    def current():
        if not ss.haveExactSolutionPath():
            return None
        return _solution_states(ss, dim), float(ss.getSolutionPath().length())

    t0 = time.perf_counter()
    history, status, done = [], None, 0.0
    for t in checkpoints:
        status = ss.solve(max(t - done, 1e-3))
        done = time.perf_counter() - t0
        cur = current()
        history.append({"t_s": t, "elapsed_s": done,
                        "cost": straight_path_cost(space, cur[0]) if cur else None,
                        "cost_ompl": cur[1] if cur else None})
    wall = time.perf_counter() - t0
    cur = current()
    out = {"status": str(status), "solved": cur is not None, "wall_time_s": wall,
           "history": history}
    if cur is not None:
        Q, own = cur
        out["path_states"] = len(Q)
        out["best_cost"] = straight_path_cost(space, Q)
        out["best_cost_ompl"] = own
        out["goal_gap"] = space.distance(Q[-1], goal)
        out["fine_recheck_free"] = recheck_straight_path(exact, Q)
    return out

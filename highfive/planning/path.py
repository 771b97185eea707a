"""Path utilities: cost, time parametrisation, verification, resampling, shortcutting.

A path is an (m, 7) array of configurations visited in order; consecutive rows are
joined by the space's straight (short-way-round on S^1) interpolation.

This module (like the whole ``highfive.planning`` package) depends only on numpy and
``highfive.space``; checkers are used through the small :class:`EdgeChecker`
protocol below, never imported.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from highfive.space import wrap_angle

if TYPE_CHECKING:
    from highfive.space import ConfigurationSpace


@runtime_checkable
class EdgeChecker(Protocol):
    """The part of the collision-checker protocol the planning package uses.

    ``True`` means collision-free. ``t``, ``t_a``, ``t_b`` are scene times in seconds
    (scalars or one value per configuration / edge). Every checker provides all of
    it; the path utilities use only ``are_edges_free`` (and ``are_configs_free``),
    :class:`~highfive.planning.RRTStar` also ``stats`` and ``is_static`` (it refuses a
    checker without ``is_static``) but plans in the space it is given.

    Attributes:
        is_static: True when no obstacle moves, so that an answer does not depend on
            the times asked; when False the planner times its nodes from joint speed
            limits, checks every edge at its times, and does not rewire.
        space: the configuration space whose interpolation (at its ``edge_step``)
            the checker's edge checks follow.
        stats: counters of the checker's work (e.g. ``classical_checks``), copied
            into each planning result.

    Optional: ``proved_in_collision(q, t=0.0) -> bool``, True only when the checker
    proves, without an exact query, that q is in collision at t (False: not proved,
    free or not); :class:`~highfive.planning.RRTStar` asks it about each new
    configuration of a static scene before checking its edges.
    ``proved_in_static_collision(q) -> bool``, the same for the obstacles that do not
    move (True only when q collides at every scene time); asked about each new
    configuration of a scene with moving obstacles (``is_static`` False).
    ``preferred_parent_batch: int``, how many candidate parents the planner's delayed
    checking should hand over per call when its options do not say (an exact checker
    pays per edge, a cache mostly per call; with exact answers the tree is the same either
    way). ``preferred_later_batch: int``, the same for each further call once every edge
    checked so far collides (0: all the unchecked candidates; without it, the parent
    batch).
    """

    is_static: bool
    space: ConfigurationSpace

    def are_configs_free(self, Q: np.ndarray, t=0.0) -> np.ndarray: ...

    def are_edges_free(self, A: np.ndarray, B: np.ndarray, t_a=0.0, t_b=None) -> np.ndarray: ...

    @property
    def stats(self) -> dict: ...


def _as_path(path) -> np.ndarray:
    path = np.asarray(path, dtype=float)
    if path.ndim != 2:
        raise ValueError(f"a path is an (m, dof) array, got shape {path.shape}")
    return path


def path_cost(space: ConfigurationSpace, path) -> float:
    """Length of a path in the space's metric (mixed m / rad units).

    Args:
        space: the configuration space (owns the metric).
        path: (m, 7) configurations.

    Returns:
        Sum of ``space.distance`` over consecutive configurations; 0.0 for fewer than
        two configurations.
    """
    path = _as_path(path)
    if len(path) < 2:
        return 0.0
    return float(np.sum(space.distance(path[:-1], path[1:])))


def segment_durations(space: ConfigurationSpace, A, B, velocity_limits) -> np.ndarray:
    """Minimum duration of each straight segment A[i] -> B[i] under joint speed limits.

    Each joint moves linearly in the segment, so the segment lasts as long as its
    slowest joint needs: ``max_j |dq_j| / vmax_j`` with ``dq = space.difference(a, b)``
    (wrapped on continuous joints).

    Args:
        space: the configuration space.
        A: (n, 7) segment starts (or one (7,) configuration).
        B: (n, 7) segment ends.
        velocity_limits: (7,) positive joint speed limits (m/s for q1, q2; rad/s else).

    Returns:
        (n,) durations in seconds.
    """
    vmax = np.asarray(velocity_limits, dtype=float)
    if np.any(vmax <= 0):
        raise ValueError("velocity limits must be positive")
    dq = np.atleast_2d(space.difference(A, B))
    return np.max(np.abs(dq) / vmax, axis=-1)


def time_parametrize(path, velocity_limits, t_start: float = 0.0, *,
                     space: ConfigurationSpace) -> np.ndarray:
    """Times at which each configuration of a path is reached, at full joint speed.

    Each segment's duration is ``max_j |dq_j| / vmax_j`` (see :func:`segment_durations`;
    the planner times its tree nodes the same way, so a planned path's times are the
    times its edges were collision-checked at).

    Args:
        path: (m, 7) configurations.
        velocity_limits: (7,) joint speed limits (m/s for q1, q2; rad/s otherwise).
        t_start: time of the first configuration, seconds.
        space: the configuration space (for wrapped differences on S^1 joints).

    Returns:
        (m,) non-decreasing times in seconds, ``times[0] == t_start``.
    """
    path = _as_path(path)
    times = np.full(len(path), float(t_start))
    if len(path) >= 2:
        times[1:] += np.cumsum(segment_durations(space, path[:-1], path[1:], velocity_limits))
    return times


def verify_path(checker: EdgeChecker, path, times=None) -> bool:
    """Whether every edge of a path is collision-free under ``checker``.

    Args:
        checker: any object with the checker protocol's ``are_edges_free`` (and
            ``are_configs_free`` for a one-configuration path).
        path: (m, 7) configurations.
        times: optional (m,) times in seconds of the configurations (moving
            obstacles); without it the checker's default time is used.

    Returns:
        True when all edges (or the single configuration) are free; False for an
        empty path.
    """
    path = _as_path(path)
    if len(path) == 0:
        return False
    if len(path) == 1:
        if times is None:
            return bool(np.all(checker.are_configs_free(path)))
        return bool(np.all(checker.are_configs_free(path, np.asarray(times, dtype=float))))
    if times is None:
        free = checker.are_edges_free(path[:-1], path[1:])
    else:
        times = np.asarray(times, dtype=float)
        free = checker.are_edges_free(path[:-1], path[1:], times[:-1], times[1:])
    return bool(np.all(free))


def resample(space: ConfigurationSpace, path, step: float) -> np.ndarray:
    """Insert configurations so that consecutive ones are at most ``step`` apart.

    Args:
        space: the configuration space.
        path: (m, 7) configurations.
        step: largest distance between consecutive output configurations (space
            metric units).

    Returns:
        (m', 7) path through the same configurations (all originals kept, in order;
        continuous joints of inserted configurations wrapped to [-pi, pi)).
    """
    if step <= 0:
        raise ValueError("step must be positive")
    path = _as_path(path)
    if len(path) < 2:
        return path.copy()
    A, B = path[:-1], path[1:]
    n = np.maximum(1, np.ceil(np.atleast_1d(space.distance(A, B)) / step - 1e-12)).astype(int)
    seg = np.repeat(np.arange(len(A)), n)
    starts = np.cumsum(n) - n
    s = (np.arange(n.sum()) - starts[seg]) / n[seg]
    D = space.difference(A, B)
    points = A[seg] + s[:, None] * D[seg]
    inserted = s > 0
    wrapped = np.where(space.continuous, wrap_angle(points), points)
    points[inserted] = wrapped[inserted]
    return np.vstack([points, path[-1:]])


def shortcut(space: ConfigurationSpace, checker: EdgeChecker, path, rng: np.random.Generator,
             iterations: int, *, batch: int = 16, t: float = 0.0) -> np.ndarray:
    """Random shortcutting with batched edge checks (static scenes).

    Each round draws ``batch`` random pairs (i, j), j > i + 1, checks all the
    shortcut edges path[i] -> path[j] in one ``are_edges_free`` call, and applies the
    free one that saves the most length. Rounds stop early once no pair is left.

    Args:
        space: the configuration space.
        checker: collision checker (protocol's ``are_edges_free``).
        path: (m, 7) collision-free path.
        rng: random generator (the only randomness used).
        iterations: number of rounds (checker calls at most).
        batch: candidate shortcuts per round.
        t: scene time passed to the checker, seconds. Shortcutting changes the
            timing of the path, so with moving obstacles re-verify the timed result.

    Returns:
        The shortened path (same first and last configuration), never longer than
        the input.
    """
    path = _as_path(path).copy()
    for _ in range(int(iterations)):
        m = len(path)
        if m < 3:
            break
        i = rng.integers(0, m - 2, size=batch)
        j = i + 2 + (rng.random(batch) * (m - i - 2)).astype(int)
        j = np.minimum(j, m - 1)
        seg = np.atleast_1d(space.distance(path[:-1], path[1:]))
        along = np.concatenate([[0.0], np.cumsum(seg)])
        saving = along[j] - along[i] - np.atleast_1d(space.distance(path[i], path[j]))
        useful = saving > 1e-12
        if not np.any(useful):
            continue
        i, j, saving = i[useful], j[useful], saving[useful]
        free = np.asarray(checker.are_edges_free(path[i], path[j], t, t), dtype=bool)
        if not np.any(free):
            continue
        k = int(np.argmax(np.where(free, saving, -np.inf)))
        path = np.vstack([path[: i[k] + 1], path[j[k]:]])
    return path

"""Tests of highfive.planning (RRT* and path utilities) on pure-numpy fake checkers.

The fixture is a wall in the base's (q1, q2) plane, hand-checkable: configurations
with |q1| < 0.1 are in collision unless |q2 - 0.5| <= 0.4 (the gap); the other
joints are free. Every returned path is re-verified at 10x finer resolution.
"""

from __future__ import annotations

import dataclasses
import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from highfive.planning import (
    PlannerStatus,
    RRTStar,
    RRTStarOptions,
    SearchTree,
    WarmStart,
    path_cost,
    resample,
    segment_durations,
    shortcut,
    time_parametrize,
    verify_path,
)
from highfive.planning.rrt_star import _SectionTimer, _TreeMetric
from highfive.space import ConfigurationSpace

REPO_ROOT = Path(__file__).resolve().parents[1]
VMAX = np.array([0.5, 0.5, 1.0, 1.0, 1.0, 1.5, 2.0])
START = np.array([-2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
GOAL = np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def make_space(edge_step: float = 0.05) -> ConfigurationSpace:
    return ConfigurationSpace.for_workspace((-3.0, 3.0), (-2.0, 2.0), edge_step=edge_step)


class WallChecker:
    """Exact-at-its-resolution fake: the wall |q1| < 0.1, optionally with a gap.

    ``appears_at_s``: if given, the wall (without gap) only exists for t >= that time
    (a moving-obstacle scene; the checker then reports ``is_static = False``).
    ``endpoints_only``: deliberately broken edge check that looks at the two ends
    only (it misses every wall an edge jumps over).
    """

    def __init__(self, space: ConfigurationSpace, *, gap: bool = True,
                 endpoints_only: bool = False, appears_at_s: float | None = None) -> None:
        self.space = space
        self.gap = gap
        self.endpoints_only = endpoints_only
        self.appears_at_s = appears_at_s
        self.is_static = appears_at_s is None
        self.classical_checks = 0
        self.edge_calls = 0
        self.config_calls = 0

    def _collides(self, Q: np.ndarray, t) -> np.ndarray:
        Q = np.atleast_2d(Q)
        self.classical_checks += len(Q)
        hit = np.abs(Q[:, 0]) < 0.1
        if self.gap:
            hit &= np.abs(Q[:, 1] - 0.5) > 0.4
        if self.appears_at_s is not None:
            hit &= np.broadcast_to(np.asarray(t, dtype=float), hit.shape) >= self.appears_at_s
        return hit

    def is_config_free(self, q, t=0.0) -> bool:
        return bool(self.are_configs_free(np.asarray(q)[None, :], t)[0])

    def are_configs_free(self, Q, t=0.0) -> np.ndarray:
        self.config_calls += 1
        return ~self._collides(np.asarray(Q, dtype=float), t)

    def is_edge_free(self, q_a, q_b, t_a=0.0, t_b=None) -> bool:
        return bool(self.are_edges_free(np.asarray(q_a)[None], np.asarray(q_b)[None], t_a, t_b)[0])

    def are_edges_free(self, A, B, t_a=0.0, t_b=None) -> np.ndarray:
        self.edge_calls += 1
        A = np.atleast_2d(np.asarray(A, dtype=float))
        B = np.atleast_2d(np.asarray(B, dtype=float))
        t_a = np.broadcast_to(np.asarray(t_a, dtype=float), (len(A),))
        t_b = t_a if t_b is None else np.broadcast_to(np.asarray(t_b, dtype=float), (len(A),))
        if self.endpoints_only:
            return ~(self._collides(A, t_a) | self._collides(B, t_b))
        points, edge = self.space.edges_points(A, B)
        counts = np.bincount(edge, minlength=len(A))
        first = np.cumsum(counts) - counts
        s = (np.arange(len(points)) - first[edge]) / (counts[edge] - 1)
        times = t_a[edge] + s * (t_b - t_a)[edge]
        hit = self._collides(points, times)
        return np.bincount(edge, weights=hit, minlength=len(A)) == 0

    @property
    def stats(self) -> dict:
        return {"classical_checks": self.classical_checks, "cache_hits": 0, "cache_size": 0,
                "edge_calls": self.edge_calls}


def plan(checker=None, *, seed: int = 0, goals=GOAL, start=START, verifier=None,
         velocity_limits=None, t_start: float = 0.0, warm=None, **option_kwargs):
    space = make_space()
    checker = checker if checker is not None else WallChecker(space)
    options = RRTStarOptions(**{"max_iterations": 1500, "time_limit_s": 30.0, **option_kwargs})
    planner = RRTStar(space, checker, options=options, verifier=verifier,
                      velocity_limits=velocity_limits)
    result = planner.plan(start, goals, np.random.default_rng(seed), seed=seed, t_start=t_start,
                          warm=warm)
    return planner, result


def assert_tree_consistent(planner: RRTStar, *, velocity_limits=None) -> None:
    """cost[child] == cost[parent] + distance, times likewise, children lists exact."""
    tree = planner.last_tree
    space = planner.space
    n = tree.size
    assert tree.parent[0] == -1 and tree.cost[0] == 0.0
    child = np.arange(1, n)
    parent = tree.parent[1:]
    assert np.all((parent >= 0) & (parent < n))
    expected = tree.cost[parent] + space.distance(tree.nodes[parent], tree.nodes[child])
    np.testing.assert_allclose(tree.cost[1:], expected, rtol=0, atol=1e-9)
    if velocity_limits is not None:
        dt = segment_durations(space, tree.nodes[parent], tree.nodes[child], velocity_limits)
        np.testing.assert_allclose(tree.time[1:], tree.time[parent] + dt, rtol=0, atol=1e-9)
    from_lists = sorted((p, c) for p, kids in enumerate(tree.children) for c in kids)
    assert from_lists == sorted(zip(parent.tolist(), child.tolist(), strict=True))
    for i in range(1, n):  # no cycles: every node reaches the root
        assert tree.path_indices(i)[0] == 0


def assert_valid_solution(result, start, goals) -> None:
    fine = WallChecker(make_space(edge_step=0.005))
    assert result.status is PlannerStatus.SOLVED
    assert result.path.shape[1] == 7 and len(result.path) >= 2
    np.testing.assert_array_equal(result.path[0], start)
    goals = np.atleast_2d(goals)
    np.testing.assert_array_equal(result.path[-1], goals[result.goal_index])
    assert verify_path(fine, result.path)
    assert result.cost == pytest.approx(path_cost(make_space(), result.path), abs=1e-9)


# -- RRT* ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def gap_run():
    """A 2000-iteration run on the gap problem (seed 1), shared by several tests."""
    return plan(seed=1, max_iterations=2000)


def test_solves_through_the_gap(gap_run):
    planner, result = gap_run
    assert_valid_solution(result, START, GOAL)
    # The straight line is blocked: the path crosses the wall band inside the gap.
    dense = resample(planner.space, result.path, 0.01)
    in_band = np.abs(dense[:, 0]) < 0.1
    assert in_band.any()
    assert np.all(np.abs(dense[in_band, 1] - 0.5) <= 0.4)
    assert result.cost >= 4.0  # no path is shorter than the straight line


def test_tree_invariants_and_rewiring(gap_run):
    planner, result = gap_run
    assert result.rewires > 0
    assert result.tree_size == planner.last_tree.size
    assert_tree_consistent(planner)


def test_anytime_cost_is_monotone_and_no_worse_than_first(gap_run):
    improved = []
    for seed in (1, 2, 3):
        _, result = gap_run if seed == 1 else plan(seed=seed, max_iterations=1500)
        history = result.best_cost_history
        assert len(history) >= 1
        costs = [c for _, _, c in history]
        assert all(b < a for a, b in zip(costs, costs[1:], strict=False))
        times = [t for t, _, _ in history]
        iterations = [i for _, i, _ in history]
        assert times == sorted(times) and iterations == sorted(iterations)
        assert result.cost == pytest.approx(costs[-1], abs=1e-9) and costs[-1] <= costs[0]
        assert result.iterations_to_first_solution == iterations[0]
        assert result.time_to_first_solution_s == times[0]
        assert result.iterations == (2000 if seed == 1 else 1500)  # anytime: whole budget
        improved.append(len(history) >= 2)
    assert any(improved)  # the anytime mode really improves (on some seed)


def test_result_bookkeeping(gap_run):
    _, result = gap_run
    assert set(result.time_split) == {"sampling", "nearest", "collision", "rewire",
                                      "verification", "other"}
    assert sum(result.time_split.values()) == pytest.approx(result.wall_time_s, rel=1e-6)
    assert result.checker_stats["classical_checks"] > 0
    assert result.seed == 1
    assert 0 <= result.rejected_samples < result.iterations
    assert result.rejected_samples > 0  # the wall rejects some steered edges
    assert result.verification_failed is False


def test_one_batched_edge_call_per_iteration():
    checker = WallChecker(make_space())
    _, result = plan(checker, seed=3, max_iterations=400, delay_collision_checks=False)
    assert result.status is PlannerStatus.SOLVED
    assert checker.edge_calls <= result.iterations + 1  # +1: the start -> goal attempt
    assert checker.config_calls == 1  # start and goals validated once


def tree_snapshot(planner: RRTStar) -> dict:
    tree = planner.last_tree
    return {"nodes": tree.nodes.copy(), "parent": tree.parent.copy(), "cost": tree.cost.copy(),
            "time": tree.time.copy(), "goal": tree.goal.copy()}


def assert_same_search(eager_planner, eager, lazy_planner, lazy) -> None:
    """Two solved runs grew the same tree and path, with the same rewires, rejections
    and tree size."""
    a, b = tree_snapshot(eager_planner), tree_snapshot(lazy_planner)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert eager.status is lazy.status is PlannerStatus.SOLVED
    np.testing.assert_array_equal(eager.path, lazy.path)
    assert eager.cost == lazy.cost and eager.goal_index == lazy.goal_index
    assert (eager.rewires, eager.rejected_samples, eager.tree_size) == (
        lazy.rewires, lazy.rejected_samples, lazy.tree_size)


@pytest.mark.parametrize(("seed", "kwargs"), [
    (1, {}),
    (2, {"goals": np.stack([GOAL, np.array([2.0, -1.5, 0.5, 0.3, -0.2, 0.1, 3.0])])}),
    (8, {"rewire": "radius"}),
    (4, {"velocity_limits": VMAX, "t_start": 1.0, "parent_batch": 1}),
])
def test_delayed_collision_checks_grow_the_same_tree(seed, kwargs):
    """Delayed checking picks the same (cheapest free) parents and rewires the same
    (improving free) neighbours: the trees are identical, for fewer edge checks."""
    kwargs = {"max_iterations": 1000, **kwargs}
    eager_checker, lazy_checker = WallChecker(make_space()), WallChecker(make_space())
    eager_planner, eager = plan(eager_checker, seed=seed, delay_collision_checks=False, **kwargs)
    lazy_planner, lazy = plan(lazy_checker, seed=seed, delay_collision_checks=True, **kwargs)
    assert_same_search(eager_planner, eager, lazy_planner, lazy)
    assert eager.rewires > 0 and eager.rejected_samples > 0  # both code paths exercised
    assert [h[1:] for h in eager.best_cost_history] == [h[1:] for h in lazy.best_cost_history]
    assert_tree_consistent(lazy_planner, velocity_limits=kwargs.get("velocity_limits"))
    # Fewer edges (and interpolated points) checked; extra calls only for later batches.
    assert lazy_checker.classical_checks < 0.9 * eager_checker.classical_checks
    assert eager_checker.edge_calls <= eager.iterations + 1
    assert lazy_checker.edge_calls > eager_checker.edge_calls  # next batches were needed


@pytest.mark.parametrize(("seed", "parent_batch", "later_batch"),
                         [(1, 1, None), (3, 3, None), (3, 2, 0)])
def test_delayed_checks_in_moving_scenes_grow_the_same_tree(seed, parent_batch, later_batch):
    """With moving obstacles (no rewiring) delayed checking asks only for the parent,
    the cheapest free candidate, at the edges' times: the same tree and path as checking
    the whole near set, for fewer edges, with further calls where the first batch
    collides, each of at most ``later_batch`` edges (the parent batch; 0: all the rest
    in one call)."""
    goals = np.stack([GOAL, np.array([2.0, -1.5, 0.5, 0.3, -0.2, 0.1, 3.0])])
    kwargs = {"velocity_limits": VMAX, "t_start": 1.0, "max_iterations": 600,
              "goals": goals, "parent_batch": parent_batch, "seed": seed,
              "later_batch": later_batch}
    eager_checker, lazy_checker = LateWallChecker(make_space()), LateWallChecker(make_space())
    near_calls = []  # edges per call into one configuration (the parent's candidates)
    inner = lazy_checker.are_edges_free

    def recording(A, B, t_a=0.0, t_b=None):
        B2 = np.atleast_2d(B)
        if not np.any(B2 - B2[0]):
            near_calls.append(len(B2))
        return inner(A, B, t_a, t_b)

    lazy_checker.are_edges_free = recording
    eager_planner, eager = plan(eager_checker, delay_collision_checks=False, **kwargs)
    lazy_planner, lazy = plan(lazy_checker, delay_collision_checks=True, **kwargs)
    if later_batch is None:
        assert max(near_calls) == parent_batch
    else:  # the rest at once: a further call larger than the first batch
        assert max(near_calls) > parent_batch
    assert_same_search(eager_planner, eager, lazy_planner, lazy)
    assert eager.rejected_samples > 0 and eager.rewires == 0
    assert_tree_consistent(lazy_planner, velocity_limits=VMAX)
    assert lazy_checker.classical_checks < 0.9 * eager_checker.classical_checks
    assert lazy_checker.edge_calls > eager_checker.edge_calls  # next batches were needed


def test_delayed_collision_checks_check_fewer_edges():
    """Count edges: wrap the fake checker's edge query."""
    counts = {}
    for delay in (False, True):
        checker = WallChecker(make_space())
        edges = []
        inner = checker.are_edges_free

        def counting(A, B, t_a=0.0, t_b=None, inner=inner, edges=edges):
            edges.append(len(np.atleast_2d(A)))
            return inner(A, B, t_a, t_b)

        checker.are_edges_free = counting
        _, result = plan(checker, seed=3, max_iterations=800, delay_collision_checks=delay)
        assert result.status is PlannerStatus.SOLVED
        counts[delay] = (sum(edges), len(edges), result.iterations)
    eager_edges, eager_calls, iterations = counts[False]
    lazy_edges, lazy_calls, _ = counts[True]
    assert lazy_edges < 0.6 * eager_edges
    assert eager_calls <= iterations + 1
    # Most iterations still make one call (later batches only when all checked collide).
    assert lazy_calls < 1.5 * (iterations + 1)


def test_delayed_collision_checks_moving_obstacle_same_tree():
    """Non-static checkers never rewire; delayed checking asks them only for the parent:
    the same tree for fewer checks."""
    runs = []
    for delay in (False, True):
        checker = WallChecker(make_space(), gap=False, appears_at_s=12.0)
        planner, result = plan(checker, velocity_limits=VMAX, seed=0, max_iterations=1500,
                               delay_collision_checks=delay)
        runs.append((tree_snapshot(planner), checker.classical_checks, result))
    (a, checks_a, ra), (b, checks_b, rb) = runs
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert checks_b < checks_a and ra.rewires == rb.rewires == 0


class ProvingWallChecker(WallChecker):
    """A :class:`WallChecker` that also proves configurations in collision, without an
    exact query, in the part of the wall ``|q1| < 0.05`` (``proved_in_collision``: what the
    cached checkers' collision proofs give the planner); ``wrong`` claims the gap too."""

    def __init__(self, space: ConfigurationSpace, *, wrong: bool = False, **kwargs) -> None:
        super().__init__(space, **kwargs)
        self.wrong = wrong
        self.asked = self.proved = 0
        self.asked_q: list[np.ndarray] = []
        self.edges_into_proved = 0

    def _provable(self, Q) -> np.ndarray:
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        hit = np.abs(Q[:, 0]) < 0.05
        if self.gap and not self.wrong:
            hit &= np.abs(Q[:, 1] - 0.5) > 0.4
        return hit

    def proved_in_collision(self, q, t=0.0) -> bool:
        self.asked += 1
        self.asked_q.append(np.array(q, dtype=float))
        hit = bool(self._provable(q)[0])
        self.proved += int(hit)
        return hit

    def are_edges_free(self, A, B, t_a=0.0, t_b=None) -> np.ndarray:
        self.edges_into_proved += int(self._provable(B).sum())
        return super().are_edges_free(A, B, t_a, t_b)


def assert_proofs_keep_the_tree(ref_checker, checker, **kwargs) -> None:
    """``checker`` (with collision proofs) grows ``ref_checker``'s tree (without them)
    from the same ``plan(**kwargs)``, asked and proving, with no edge into a proved
    configuration and fewer exact checks."""
    ref, ref_result = plan(ref_checker, **kwargs)
    got, result = plan(checker, **kwargs)
    a, b = tree_snapshot(ref), tree_snapshot(got)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert result.iterations == ref_result.iterations
    assert result.rejected_samples == ref_result.rejected_samples
    assert checker.asked > 0 and result.proved_rejections == checker.proved > 0
    assert ref_result.proved_rejections == 0
    # no edge ends at a proved configuration: those iterations made no edge call
    assert checker.edges_into_proved == 0
    assert checker.classical_checks < ref_checker.classical_checks


@pytest.mark.parametrize("delay", [True, False])
def test_new_configurations_proved_in_collision_are_rejected_without_edge_checks(delay):
    """A checker's proof that the new configuration collides rejects the iteration before
    any edge is checked, and the tree is the one the edge checks alone grow (every
    candidate edge ends at that configuration, so all of them collide)."""
    ref_checker = WallChecker(make_space())
    checker = ProvingWallChecker(make_space())
    assert_proofs_keep_the_tree(ref_checker, checker, seed=3, max_iterations=800,
                                delay_collision_checks=delay)

def test_a_goal_snapped_onto_is_not_asked_to_be_proved():
    """Goals are free (checked before the search): a new configuration that is a goal is
    not asked about."""
    # behind the wall, with a wide goal tolerance: new configurations near the goal snap
    # onto it (the proof guard's case)
    checker = ProvingWallChecker(make_space())
    _, result = plan(checker, start=np.array([-0.5, -1.0, 0, 0, 0, 0, 0]), seed=2,
                     goal_tolerance=0.5, goal_bias=0.3, anytime=False)
    assert result.solved and result.iterations > 1
    assert not any(np.array_equal(q, GOAL) for q in checker.asked_q)


def test_collision_proofs_are_not_asked_in_moving_scenes():
    """With a moving obstacle the new node's time depends on its parent: not asked."""
    checker = ProvingWallChecker(make_space(), gap=False, appears_at_s=12.0)
    _, result = plan(checker, velocity_limits=VMAX, seed=0, max_iterations=300)
    assert checker.asked == 0 and result.proved_rejections == 0


class LateWallChecker(WallChecker):
    """A moving-obstacle scene: the wall with its gap, static, and a second wall
    |q1 - 0.6| < 0.1 with a gap at q2 = -0.5 that exists from t = 3 s on (``is_static``
    False)."""

    def __init__(self, space: ConfigurationSpace) -> None:
        super().__init__(space, gap=True)
        self.is_static = False
        self.edges_into_proved = 0

    def _collides(self, Q: np.ndarray, t) -> np.ndarray:
        Q = np.atleast_2d(Q)
        late = ((np.abs(Q[:, 0] - 0.6) < 0.1) & (np.abs(Q[:, 1] + 0.5) > 0.4)
                & (np.asarray(t) >= 3.0))
        return super()._collides(Q, t) | late

    @staticmethod
    def _provable(Q) -> np.ndarray:  # the static wall, away from the gap's edges
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        return (np.abs(Q[:, 0]) < 0.05) & (np.abs(Q[:, 1] - 0.5) > 0.45)

    def are_edges_free(self, A, B, t_a=0.0, t_b=None) -> np.ndarray:
        self.edges_into_proved += int(self._provable(B).sum())
        return super().are_edges_free(A, B, t_a, t_b)


class StaticProvingChecker(LateWallChecker):
    """:class:`LateWallChecker` that proves the static wall (``proved_in_static_collision``,
    the cached checkers' proofs with only the static obstacles), and offers the
    time-dependent ``proved_in_collision`` too, which the planner must not ask."""

    def __init__(self, space: ConfigurationSpace) -> None:
        super().__init__(space)
        self.asked = self.proved = 0

    def proved_in_static_collision(self, q) -> bool:
        self.asked += 1
        hit = bool(self._provable(q)[0])
        self.proved += int(hit)
        return hit

    def proved_in_collision(self, q, t=0.0) -> bool:
        raise AssertionError("proved_in_collision asked in a scene with moving obstacles")


def test_static_collision_proofs_reject_new_configurations_in_moving_scenes():
    """With moving obstacles the planner asks ``proved_in_static_collision`` (a collision
    at every time) about each new configuration: a proved one is rejected with no edge
    check, and the tree is the one the edge checks alone grow."""
    ref_checker = LateWallChecker(make_space())
    checker = StaticProvingChecker(make_space())
    assert_proofs_keep_the_tree(ref_checker, checker, velocity_limits=VMAX, seed=1,
                                max_iterations=400)
    assert ref_checker.edges_into_proved > 0


def test_a_wrong_collision_proof_changes_the_tree():
    """The test above can fail: a checker claiming collisions in the wall's gap grows
    another tree."""
    ref, _ = plan(WallChecker(make_space()), seed=3, max_iterations=800)
    got, _ = plan(ProvingWallChecker(make_space(), wrong=True), seed=3, max_iterations=800)
    a, b = tree_snapshot(ref), tree_snapshot(got)
    assert any(a[k].shape != b[k].shape or not np.array_equal(a[k], b[k]) for k in a)


class RecordingWallChecker(WallChecker):
    """A :class:`WallChecker` that logs every query: its kind, size, arguments and answer."""

    def __init__(self, space: ConfigurationSpace, log: list, tag: str, **kwargs) -> None:
        super().__init__(space, **kwargs)
        self.log, self.tag = log, tag

    def are_configs_free(self, Q, t=0.0) -> np.ndarray:
        free = super().are_configs_free(Q, t)
        self.log.append((f"{self.tag}c{len(np.atleast_2d(Q))}", (Q, t, free)))
        return free

    def are_edges_free(self, A, B, t_a=0.0, t_b=None) -> np.ndarray:
        free = super().are_edges_free(A, B, t_a, t_b)
        self.log.append((f"{self.tag}e{len(np.atleast_2d(A))}", (A, B, t_a, t_b, free)))
        return free


def checker_trace(*, delay: bool, moving: bool = False, broken: bool = False,
                  iterations: int = 150) -> tuple[int, int, str, str]:
    """Run a small problem; summarise its checker (and verifier) calls and tree.

    Returns:
        (calls, edges asked, sha256 of the calls' kinds, sizes and values, sha256 of
        the tree's parents, costs, times and goals), the values rounded to 1e-6 so
        that last-bit differences of the platform's arithmetic do not count.
    """
    log: list = []
    extra = {"gap": False, "appears_at_s": 12.0} if moving else {}
    checker = RecordingWallChecker(make_space(), log, "c", endpoints_only=broken, **extra)
    verifier = (RecordingWallChecker(make_space(edge_step=0.005), log, "v", **extra)
                if broken else None)
    planner, _ = plan(checker, verifier=verifier, seed=1, max_iterations=iterations,
                      goals=np.stack([GOAL, np.array([2.0, -1.5, 0.5, 0.3, -0.2, 0.1, 3.0])]),
                      velocity_limits=VMAX if moving else None, delay_collision_checks=delay,
                      start=START + [1.0, 0, 0, 0, 0, 0, 0] if broken else START)

    def canonical(x) -> bytes:
        if x is None:
            return b"None"
        a = np.asarray(x)
        if a.dtype == bool:
            return np.packbits(a).tobytes() + bytes(str(a.shape), "ascii")
        return (np.round(a.astype(float), 6) + 0.0).tobytes() + bytes(str(a.shape), "ascii")

    calls = hashlib.sha256()
    for kind, args in log:
        calls.update(kind.encode())
        for x in args:
            calls.update(canonical(x))
    tree = planner.last_tree
    grown = hashlib.sha256()
    for x in (tree.parent, tree.cost, tree.time, tree.goal):
        grown.update(canonical(x))
    edges = sum(int(kind[2:]) for kind, _ in log if kind[1] == "e")
    return len(log), edges, calls.hexdigest()[:16], grown.hexdigest()[:16]


# Computed with the planner before its iteration was split into named steps (the
# refactoring must not change a single checker call or tree node).
GOLDEN_TRACES = {
    "static_delayed": (175, 757, "1377859a6c0c6d02", "8c12c9fa4c20f96f"),
    "static_eager": (151, 2141, "fb17c3f4080e3dbc", "8c12c9fa4c20f96f"),  # same tree
    # since 2026-12-21 delayed checking with moving obstacles asks only for the parent:
    # fewer edges, the same tree (it was the eager trace before)
    "moving_delayed": (153, 596, "99c599a9b183a914", "9e3ffcdd6df1f785"),
    "moving_eager": (153, 2164, "b5f02ca1a73610ac", "9e3ffcdd6df1f785"),
    "broken_verified_delayed": (169, 675, "560262dc4147b19a", "ba4f0e58ec2fbfa5"),
}


@pytest.mark.parametrize("name", sorted(GOLDEN_TRACES))
def test_checker_calls_and_tree_match_the_golden_trace(name):
    """Same checker calls (batches, order, arguments) and the same tree as recorded."""
    kwargs = {"delay": name.endswith("delayed"), "moving": name.startswith("moving"),
              "broken": name.startswith("broken")}
    assert checker_trace(**kwargs) == GOLDEN_TRACES[name]


def test_checker_without_is_static_is_refused():
    class NoIsStatic:
        space = make_space()
        @property
        def stats(self) -> dict:
            return {}

        def are_configs_free(self, Q, t=0.0):
            return np.ones(len(Q), dtype=bool)

        def are_edges_free(self, A, B, t_a=0.0, t_b=None):
            return np.ones(len(A), dtype=bool)

    with pytest.raises(TypeError, match="is_static"):
        RRTStar(make_space(), NoIsStatic())


def test_section_timer_charges_the_innermost_section():
    now = [0.0]
    timer = _SectionTimer(("outer", "inner"), clock=lambda: now[0])
    with timer("outer"):
        now[0] += 1.0
        with timer("inner"):
            now[0] += 2.0
            with timer("inner"):
                now[0] += 4.0
        now[0] += 8.0
    now[0] += 16.0  # outside every section: charged to nothing
    assert timer.totals == {"outer": 9.0, "inner": 6.0}


def test_section_timer_switch_and_close():
    """switch() runs sections one after the other; a nested with-section still pauses them."""
    now = [0.0]
    timer = _SectionTimer(("a", "b", "inner"), clock=lambda: now[0])
    timer.switch("a")
    now[0] += 1.0
    timer.switch("b")
    now[0] += 2.0
    with timer("inner"):
        now[0] += 4.0
    now[0] += 8.0
    timer.close()
    now[0] += 16.0  # outside every section
    assert timer.totals == {"a": 1.0, "b": 10.0, "inner": 4.0}


def test_same_seed_same_result():
    _, a = plan(seed=5, max_iterations=600)
    _, b = plan(seed=5, max_iterations=600)
    _, c = plan(seed=6, max_iterations=600)
    assert a.status is b.status is PlannerStatus.SOLVED
    np.testing.assert_array_equal(a.path, b.path)
    assert a.cost == b.cost and a.rewires == b.rewires and a.tree_size == b.tree_size
    assert [h[1:] for h in a.best_cost_history] == [h[1:] for h in b.best_cost_history]
    assert not (len(a.path) == len(c.path) and np.array_equal(a.path, c.path))


def test_no_solution_times_out_within_budget():
    space = make_space()
    budget = 1.0
    _, result = plan(WallChecker(space, gap=False), max_iterations=10**9, time_limit_s=budget)
    assert result.status is PlannerStatus.TIMEOUT
    assert result.wall_time_s < budget + 0.5
    assert result.path.shape == (0, 7) and result.cost == np.inf
    assert result.iterations_to_first_solution is None and result.best_cost_history == []


def test_invalid_start_and_goal():
    in_wall = np.array([0.0, -1.0, 0, 0, 0, 0, 0])
    _, result = plan(start=in_wall)
    assert result.status is PlannerStatus.INVALID_START
    assert result.path.shape == (0, 7) and result.iterations == 0
    _, result = plan(goals=np.stack([in_wall, in_wall + [0.05, 0.5, 0, 0, 0, 0, 0]]))
    assert result.status is PlannerStatus.INVALID_GOAL
    assert result.iterations == 0


def test_colliding_goals_dropped_and_several_goals():
    in_wall = np.array([0.0, -1.0, 0, 0, 0, 0, 0])
    other = np.array([2.0, -1.5, 0.5, 0.3, -0.2, 0.1, 3.0])
    goals = np.stack([in_wall, GOAL, other])
    planner, result = plan(goals=goals, seed=2, max_iterations=800)
    assert result.goal_index in (1, 2)
    assert_valid_solution(result, START, goals)
    connected = planner.last_tree.goal[planner.last_tree.goal >= 0]
    assert len(set(connected.tolist())) == len(connected)  # each goal connected once
    goal_nodes = np.flatnonzero(planner.last_tree.goal >= 0)
    assert result.cost == pytest.approx(planner.last_tree.cost[goal_nodes].min())


def test_first_solution_mode_stops_at_first():
    _, result = plan(seed=4, anytime=False)
    assert result.status is PlannerStatus.SOLVED
    assert result.iterations == result.iterations_to_first_solution
    assert len(result.best_cost_history) == 1


def test_stop_after_first_solution():
    _, result = plan(seed=4, max_iterations=10**9, time_limit_s=20.0,
                     stop_after_first_solution_s=0.3)
    assert result.status is PlannerStatus.SOLVED
    assert result.wall_time_s < result.time_to_first_solution_s + 0.3 + 0.5


def test_radius_rewiring():
    planner, result = plan(seed=8, rewire="radius", max_iterations=1500)
    assert_valid_solution(result, START, GOAL)
    assert result.rewires > 0
    assert_tree_consistent(planner)


def test_start_next_to_goal_connects_directly():
    goal = START + np.array([0.3, 0.1, 0.2, 0, 0, 0, 0])
    _, result = plan(goals=goal, max_iterations=0)
    assert result.status is PlannerStatus.SOLVED and result.iterations == 0
    np.testing.assert_array_equal(result.path, np.stack([START, goal]))


def test_broken_checker_is_caught_by_the_verifier():
    """The start -> goal edge (length 2 < range) jumps the wall; the broken checker,
    which only looks at edge ends, accepts it, so the verifier must reject it."""
    space = make_space()
    start, goal = START + [1.0, 0, 0, 0, 0, 0, 0], GOAL - [1.0, 0, 0, 0, 0, 0, 0]
    exact = WallChecker(make_space(edge_step=0.005))
    planner, result = plan(WallChecker(space, endpoints_only=True), verifier=exact,
                           start=start, goals=goal, seed=0, max_iterations=1500)
    assert result.verification_failed and result.verification_failures >= 1
    if result.status is PlannerStatus.SOLVED:
        assert_valid_solution(result, start, goal)
    assert_tree_consistent(planner)
    # Without a verifier the same broken checker returns the edge through the wall.
    _, unverified = plan(WallChecker(space, endpoints_only=True), start=start, goals=goal,
                         seed=0, max_iterations=1500)
    assert unverified.status is PlannerStatus.SOLVED
    assert not verify_path(exact, unverified.path)
    assert not unverified.verification_failed


def test_agreeing_verifier_never_fails():
    exact = WallChecker(make_space(edge_step=0.005))
    _, result = plan(seed=9, verifier=exact, max_iterations=800)
    assert_valid_solution(result, START, GOAL)
    assert not result.verification_failed and exact.edge_calls >= 1


def test_moving_obstacle_times_and_no_rewiring():
    """A wall (no gap) that appears at t = 12 s: cross before it, edges checked at times."""
    space = make_space()
    checker = WallChecker(space, gap=False, appears_at_s=12.0)
    planner, result = plan(checker, velocity_limits=VMAX, seed=0, max_iterations=3000)
    assert result.status is PlannerStatus.SOLVED
    assert result.rewires == 0  # RRT mode for non-static checkers
    assert_tree_consistent(planner, velocity_limits=VMAX)
    np.testing.assert_allclose(result.times, time_parametrize(result.path, VMAX, space=space))
    timed_fine = WallChecker(make_space(edge_step=0.005), gap=False, appears_at_s=12.0)
    assert verify_path(timed_fine, result.path, result.times)
    crossing = np.flatnonzero(np.sign(result.path[:-1, 0]) != np.sign(result.path[1:, 0]))
    assert result.times[crossing[0]] < 12.0
    # Starting after the wall appeared there is no way through.
    _, late = plan(WallChecker(space, gap=False, appears_at_s=12.0), velocity_limits=VMAX,
                   t_start=12.0, max_iterations=10**9, time_limit_s=0.5)
    assert late.status is PlannerStatus.TIMEOUT


def test_moving_obstacle_needs_velocity_limits():
    with pytest.raises(ValueError, match="velocity_limits"):
        plan(WallChecker(make_space(), appears_at_s=1.0))


def test_static_times_with_velocity_limits(gap_run):
    planner, result = plan(seed=1, max_iterations=500, velocity_limits=VMAX, t_start=2.0)
    assert_tree_consistent(planner, velocity_limits=VMAX)
    np.testing.assert_allclose(
        result.times, time_parametrize(result.path, VMAX, 2.0, space=planner.space))


def test_options_validation():
    with pytest.raises(ValueError):
        RRTStarOptions(rewire="nearest")
    with pytest.raises(ValueError):
        RRTStarOptions(goal_bias=1.5)
    for bad in (0, -1, 2.0, True):
        with pytest.raises(ValueError, match="parent_batch"):
            RRTStarOptions(parent_batch=bad)
    for bad in (-1, 2.0, True):
        with pytest.raises(ValueError, match="later_batch"):
            RRTStarOptions(later_batch=bad)
    assert RRTStarOptions(later_batch=0).later_batch == 0
    defaults = RRTStarOptions()
    assert defaults.range is None and defaults.max_iterations == 20000
    assert defaults.delay_collision_checks is True and defaults.parent_batch is None
    assert defaults.later_batch is None
    assert all(not isinstance(f.default, list | dict | set) for f in dataclasses.fields(defaults))
    planner = RRTStar(make_space(), WallChecker(make_space()))
    assert planner.range == pytest.approx(0.2 * make_space().extent)


def test_tree_metric_matches_space_distance():
    rng = np.random.default_rng(0)
    space = ConfigurationSpace.for_workspace((-3, 3), (-2, 2),
                                             weights=np.array([1, 2, 0.5, 1, 1, 3, 0.7]))
    nodes = np.asfortranarray(space.sample(rng, 500) + rng.normal(0, 5, (500, 7)))
    for q in (space.sample(rng), nodes[3], np.array([0, 0, np.pi, 0, 0, 0, -np.pi])):
        np.testing.assert_allclose(_TreeMetric(space)(nodes, q), space.distance(nodes, q),
                                   rtol=0, atol=1e-12)


def test_search_tree_reparent_and_remove():
    tree = SearchTree(2, capacity=2)  # also exercises growth
    tree.add(np.zeros(2), -1, 0.0, 0.0)
    a = tree.add(np.array([1.0, 0]), 0, 1.0, 1.0)
    b = tree.add(np.array([2.0, 0]), a, 2.0, 2.0)
    c = tree.add(np.array([3.0, 0]), b, 3.0, 3.0)
    d = tree.add(np.array([0.0, 1.0]), 0, 1.0, 1.0)
    assert tree.reparent(b, d, 1.5, 1.2) == 2
    np.testing.assert_allclose(tree.cost, [0, 1, 1.5, 2.5, 1])
    np.testing.assert_allclose(tree.time, [0, 1, 1.2, 2.2, 1])
    assert tree.children[a] == [] and tree.children[d] == [b]
    new_index = tree.remove_subtree(b)
    assert tree.size == 3 and new_index.tolist() == [0, 1, -1, -1, 2]
    assert tree.parent.tolist() == [-1, 0, 0] and tree.children == [[1, 2], [], []]
    assert c == 3  # removed with its parent


# -- path utilities ------------------------------------------------------------------


def test_path_cost_and_time_parametrize_wrap():
    space = make_space()
    path = np.array([[0, 0, 3.0, 0, 0, 0, 0], [0.5, 0, -3.0, 0, 0, 0, 0]])
    dyaw = 2 * np.pi - 6.0
    assert path_cost(space, path) == pytest.approx(np.hypot(0.5, dyaw))
    times = time_parametrize(path, VMAX, 1.0, space=space)
    # q1 needs 0.5 / 0.5 = 1 s, the yaw only 0.28 s (the short way round)
    np.testing.assert_allclose(times, [1.0, 2.0])
    assert path_cost(space, path[:1]) == 0.0
    np.testing.assert_allclose(time_parametrize(path[:1], VMAX, space=space), [0.0])


def test_resample_keeps_vertices_and_bounds_step():
    space = make_space()
    path = np.array([[-2, 0, 3.0, 0, 0, 0, 0], [0, 0.5, -3.0, 1, 0, 0, 0], [2, 0, 0, 0, 0, 0, 0]])
    dense = resample(space, path, 0.1)
    assert np.all(space.distance(dense[:-1], dense[1:]) <= 0.1 + 1e-12)
    np.testing.assert_array_equal(dense[0], path[0])
    np.testing.assert_array_equal(dense[-1], path[-1])
    assert path_cost(space, dense) == pytest.approx(path_cost(space, path))
    assert all(np.any(np.all(dense == v, axis=1)) for v in path)
    assert np.all((dense[:, 2] >= -np.pi) & (dense[:, 2] < np.pi))


def test_verify_path():
    space = make_space()
    checker = WallChecker(space)
    assert verify_path(checker, np.stack([START, GOAL])) is False
    through_gap = np.array([START, [0, 0.5, 0, 0, 0, 0, 0], GOAL])
    assert verify_path(checker, through_gap) is True
    assert verify_path(checker, START[None]) is True
    assert verify_path(checker, np.empty((0, 7))) is False


def test_shortcut_shortens_and_stays_free(gap_run):
    planner, result = gap_run
    space = planner.space
    checker = WallChecker(space)
    dense = resample(space, result.path, 0.3)
    short = shortcut(space, checker, dense, np.random.default_rng(0), 50)
    assert path_cost(space, short) <= path_cost(space, dense) + 1e-12
    np.testing.assert_array_equal(short[0], dense[0])
    np.testing.assert_array_equal(short[-1], dense[-1])
    assert verify_path(WallChecker(make_space(edge_step=0.005)), short)


# -- layering ----------------------------------------------------------------------------


def test_planning_imports_no_heavy_dependencies():
    code = ("import highfive.planning, sys; "
            "bad = [m for m in sys.modules if m.startswith(('pydrake', 'cvxpy', 'meshcat', "
            "'highfive.collision'))]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO_ROOT, timeout=60)


# -- warm starts (replanning that reuses work) ------------------------------------------


def _subtree_below_root(planner: RRTStar) -> WarmStart:
    """The whole last tree but its root, the root's children hanging below a new root."""
    warm = WarmStart.below_root(planner.last_tree)
    assert np.all(warm.parent >= -1) and len(warm.nodes) == planner.last_tree.size - 1
    return warm


def test_warm_start_from_a_solved_tree_is_solved_at_once(gap_run):
    """The same problem warm-started with the previous tree: the old solution is in it,
    so the plan is solved before its first iteration, no dearer, every node kept."""
    planner, result = gap_run
    np.testing.assert_array_equal(planner.last_tree.nodes[result.path_nodes], result.path)
    warm = _subtree_below_root(planner)
    again, second = plan(seed=5, max_iterations=50, anytime=False, warm=warm)
    assert second.solved and second.iterations_to_first_solution == 0
    assert second.reused_nodes == second.warm_nodes == planner.last_tree.size - 1
    assert second.cost <= result.cost + 1e-9
    assert_tree_consistent(again)
    assert_valid_solution(second, START, GOAL)


def test_warm_start_prunes_exactly_the_subtrees_below_invalid_edges(gap_run):
    """Under a checker that closed the gap, the kept nodes are exactly those whose tree
    path from the root is free (brute force), the tree stays consistent, and no
    solution survives (there is no way through)."""
    planner, _ = gap_run
    warm = _subtree_below_root(planner)
    closed = WallChecker(make_space(), gap=False)
    again, second = plan(closed, seed=1, max_iterations=30, warm=warm)
    tree = planner.last_tree
    ok = np.zeros(tree.size, dtype=bool)
    ok[0] = True
    for i in range(1, tree.size):
        path = tree.path_indices(i)
        ok[i] = bool(np.all(WallChecker(make_space(), gap=False).are_edges_free(
            tree.nodes[path[:-1]], tree.nodes[path[1:]])))
    assert second.reused_nodes == int(ok[1:].sum()) and 0 < second.reused_nodes < tree.size - 1
    kept = again.last_tree.nodes[1:1 + second.reused_nodes]
    np.testing.assert_array_equal(np.sort(kept, axis=0), np.sort(tree.nodes[ok][1:], axis=0))
    assert_tree_consistent(again)
    assert not second.solved


def test_warm_start_recomputes_times_from_the_new_root():
    """Timed (moving wall): the warm nodes' times follow the new start time, the edges
    are checked at those times, and a tree grown before the wall appeared is pruned when
    the same start comes after it."""
    space = make_space()
    planner, result = plan(WallChecker(space, gap=False, appears_at_s=12.0),
                           velocity_limits=VMAX, seed=0, max_iterations=3000)
    assert result.solved
    warm = _subtree_below_root(planner)
    again, same = plan(WallChecker(space, gap=False, appears_at_s=12.0), velocity_limits=VMAX,
                       seed=0, max_iterations=0, warm=warm)
    assert same.solved and same.reused_nodes == warm.nodes.shape[0]
    assert_tree_consistent(again, velocity_limits=VMAX)
    late_planner, late = plan(WallChecker(space, gap=False, appears_at_s=12.0),
                              velocity_limits=VMAX, t_start=12.0, seed=0, max_iterations=0,
                              warm=warm)
    assert not late.solved and late.reused_nodes < warm.nodes.shape[0]
    tree = late_planner.last_tree
    assert np.all(np.abs(tree.nodes[1:, 0]) >= 0.1)  # nothing across the wall survives
    assert_tree_consistent(late_planner, velocity_limits=VMAX)


def test_warm_start_from_a_subtree_and_bad_input(gap_run):
    planner, _ = gap_run
    tree = planner.last_tree
    node = int(tree.children[0][0])
    warm = WarmStart.from_tree(tree, node)
    assert len(warm.nodes) == len(tree.subtree(node)) and warm.parent[0] == -1
    np.testing.assert_array_equal(warm.nodes[0], tree.nodes[node])
    with pytest.raises(ValueError, match="warm start"):
        plan(seed=0, max_iterations=1, warm=WarmStart(np.zeros((2, 7)), np.array([0, 5])))


def counting_edges(checker) -> list[int]:
    """The number of edges of each ``are_edges_free`` call of ``checker`` from now on."""
    calls: list[int] = []
    inner = checker.are_edges_free

    def counted(A, B, *args, **kwargs):
        calls.append(len(A))
        return inner(A, B, *args, **kwargs)

    checker.are_edges_free = counted
    return calls


def _batched_runs(attr: str, preferred, kwargs: dict, reference_kwargs: dict):
    """A run with the checker's ``attr`` set to ``preferred`` (None: unset) and the
    options ``kwargs``, and a reference run with ``reference_kwargs``, from the same seed;
    asserts the same tree and cost. Returns the planner and both runs' edges per call."""
    space = make_space()
    checker = WallChecker(space)
    if preferred is not None:
        setattr(checker, attr, preferred)
    calls = counting_edges(checker)
    planner, result = plan(checker, seed=1, max_iterations=300, **kwargs)
    reference_checker = WallChecker(space)
    reference_calls = counting_edges(reference_checker)
    reference_planner, reference = plan(reference_checker, seed=1, max_iterations=300,
                                        **reference_kwargs)
    a, b = tree_snapshot(planner), tree_snapshot(reference_planner)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert result.cost == reference.cost
    return planner, calls, reference_calls


@pytest.mark.parametrize(("preferred", "option", "used"), [
    (None, None, 4), (1, None, 1), (3, None, 3), (3, 2, 2), (None, 5, 5)])
def test_parent_batch_from_the_options_else_the_checker(preferred, option, used):
    """The options' ``parent_batch`` wins; without it the checker's
    ``preferred_parent_batch``, else 4. The first checker call of an iteration holds that
    many candidate parents (plus rewiring candidates and goal edges), and the tree is the
    same whatever the batch."""
    planner, calls, reference_calls = _batched_runs(
        "preferred_parent_batch", preferred, {"parent_batch": option}, {"parent_batch": 1})
    assert planner.parent_batch == used
    # the batch is what the run used: against a run at 1, more edges in fewer calls
    # (more candidate parents per call, fewer follow-up calls)
    if used > 1:
        assert len(calls) < len(reference_calls)
        assert sum(calls) > sum(reference_calls)
    else:
        assert calls == reference_calls


@pytest.mark.parametrize(("preferred", "option", "used"), [
    (None, None, 2), (0, None, 0), (1, None, 1), (0, 3, 3), (None, 0, 0)])
def test_later_batch_from_the_options_else_the_checker(preferred, option, used):
    """The further calls' batch (once every checked edge collides): the options'
    ``later_batch``, else the checker's ``preferred_later_batch``, else the parent batch
    (2 here); 0 checks every unchecked candidate in one call. Fewer calls for more edges
    than at 1, and the same tree whatever the batch."""
    planner, calls, reference_calls = _batched_runs(
        "preferred_later_batch", preferred, {"parent_batch": 2, "later_batch": option},
        {"parent_batch": 2, "later_batch": 1})
    assert planner.later_batch == used
    if used != 1:
        assert len(calls) < len(reference_calls)
        assert sum(calls) > sum(reference_calls)
    else:
        assert calls == reference_calls


def test_a_bad_preferred_parent_batch_is_refused():
    checker = WallChecker(make_space())
    checker.preferred_parent_batch = 0
    with pytest.raises(ValueError, match="WallChecker.preferred_parent_batch"):
        RRTStar(make_space(), checker)
    # options changed after their own check are checked again by the planner
    options = RRTStarOptions()
    options.parent_batch = 0
    with pytest.raises(ValueError, match="RRTStarOptions.parent_batch"):
        RRTStar(make_space(), WallChecker(make_space()), options=options)
    # a numpy integer is taken as the int it is
    assert RRTStar(make_space(), WallChecker(make_space()),
                   options=RRTStarOptions(parent_batch=np.int64(3))).parent_batch == 3
    checker = WallChecker(make_space())
    checker.preferred_later_batch = -1
    with pytest.raises(ValueError, match="WallChecker.preferred_later_batch"):
        RRTStar(make_space(), checker)

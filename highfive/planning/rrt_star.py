"""RRT* (Karaman & Frazzoli 2011) over a :class:`~highfive.space.ConfigurationSpace`.

The planner sees only the space (metric, interpolation, sampling) and a collision
checker used through duck typing (``are_configs_free``, ``are_edges_free``,
``stats``); it imports neither Drake nor the collision package (STYLE rule 1).

Collision checks are batched. By default (``RRTStarOptions.delay_collision_checks``)
the planner uses delayed collision checking (OMPL RRTstar delay_cc): the near set
(nearest included) is sorted by the cost through each node, ``cost[i] + d(i, new)``,
and the parent is the first node in that order whose edge to the new configuration
is free, so only a prefix of the near set is checked; after the new node's cost is
known, only the neighbours it would actually improve (``cost[new] + d < cost[i]``)
need their edge for rewiring. To keep one ``are_edges_free`` call per iteration in
the common case, the first call holds the edges of the ``parent_batch`` cheapest
candidates, those of every neighbour that could be improved even at the lowest
possible new cost (a superset of the rewiring candidates, so rewiring needs no call
of its own) and the edges from the new configuration to every not-yet-connected
goal within steering range; a further call checks the next ``parent_batch``
candidates only when none of the checked ones is free. Both modes pick the
cheapest free parent and rewire exactly the improving free neighbours, so they
grow the same tree from the same random sequence (tested); the delayed one checks
fewer edges. With ``delay_collision_checks`` False, every iteration hands the
checker all the edges in ONE call: near_i -> new for every near node (for the
parent and, edges being symmetric, for rewiring) plus new -> goal.

With a non-static checker there is no rewiring and the near set is checked in one
call; the goal edges need the new node's time, known only once its parent is
chosen, so they take a second call in the iterations that have any.

Randomness comes only from the ``rng`` argument; the default sampler draws its
uniform samples (and the goal-bias coin flips) in blocks of 128, so a run is
reproducible for a given seed whatever the wall-clock budget stops it at.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np

from highfive.planning.path import EdgeChecker, segment_durations

if TYPE_CHECKING:
    from highfive.space import ConfigurationSpace

Sampler = Callable[[np.random.Generator, int], np.ndarray]

_TWO_PI = 2.0 * math.pi
_DUPLICATE = 1e-12  # C-space distance under which a new configuration duplicates a node
_IMPROVEMENT = 1e-12  # smallest cost decrease that counts as an improvement
_NO_INDEX = np.empty(0, dtype=np.intp)
_SAMPLE_BLOCK = 128  # uniform samples (and goal-bias draws) drawn from the rng at once


class PlannerStatus(Enum):
    """Outcome of a planning query (after OMPL's PlannerStatus)."""

    SOLVED = "solved"
    TIMEOUT = "timeout"
    INVALID_START = "invalid_start"
    INVALID_GOAL = "invalid_goal"


@dataclass
class RRTStarOptions:
    """Tunables of :class:`RRTStar` (defaults after OMPL's RRTstar).

    Attributes:
        max_iterations: iteration budget (one sample per iteration).
        time_limit_s: wall-clock budget, seconds (checked once per iteration).
        range: steering distance, C-space metric units (mixed m / rad); None means
            ``0.2 * space.extent`` as OMPL does.
        goal_bias: probability (0..1) of sampling a not-yet-connected goal
            configuration instead of the sampler.
        rewire: ``"k_nearest"`` (k = ceil(k_rrt log n), k_rrt = rewire_factor * e *
            (1 + 1/d)) or ``"radius"`` (r = min(gamma (log n / n)^(1/d), range),
            gamma = rewire_factor * (2 (1 + 1/d) mu(X) / zeta_d)^(1/d), Karaman &
            Frazzoli 2011 Thm. 38 with the free volume bounded by the space's volume).
        rewire_factor: multiplier (>= 1 keeps the asymptotic-optimality bound) of
            the theoretical k_rrt or gamma.
        anytime: True: keep improving after the first solution until a budget runs
            out; False: stop at the first (verified) solution.
        stop_after_first_solution_s: optional extra seconds of improvement after the
            first solution (None = until the other budgets).
        goal_tolerance: C-space distance (metric units) under which a new
            configuration counts as the goal configuration itself (it is then
            replaced by the exact goal). Goals farther away but within ``range`` of
            a new node are connected to it by a collision-checked edge.
        delay_collision_checks: delayed collision checking (OMPL RRTstar delay_cc):
            check the near set's edges in increasing order of the cost through each
            node, stopping at the first free one (the parent), and check for
            rewiring only the neighbours the new node improves. Same tree as False
            (same parents and costs for the same random sequence), fewer edge
            checks; False checks the whole near set in one call per iteration.
            Only static checkers are affected.
        parent_batch: with ``delay_collision_checks``, how many candidate parents
            (cheapest first) each checker call tests; further batches are checked
            only when every edge checked so far is in collision.
    """

    max_iterations: int = 20000
    time_limit_s: float = 30.0
    range: float | None = None
    goal_bias: float = 0.05
    rewire: str = "k_nearest"
    rewire_factor: float = 1.1
    anytime: bool = True
    stop_after_first_solution_s: float | None = None
    goal_tolerance: float = 1e-6
    delay_collision_checks: bool = True
    parent_batch: int = 4

    def __post_init__(self) -> None:
        if self.rewire not in ("k_nearest", "radius"):
            raise ValueError(f"rewire must be 'k_nearest' or 'radius', got {self.rewire!r}")
        if self.max_iterations < 0:
            raise ValueError("max_iterations must be >= 0")
        if self.time_limit_s <= 0:
            raise ValueError("time_limit_s must be positive")
        if self.range is not None and self.range <= 0:
            raise ValueError("range must be positive")
        if not 0.0 <= self.goal_bias <= 1.0:
            raise ValueError("goal_bias must be in [0, 1]")
        if self.rewire_factor <= 0:
            raise ValueError("rewire_factor must be positive")
        if self.goal_tolerance < 0:
            raise ValueError("goal_tolerance must be >= 0")
        if self.parent_batch < 1:
            raise ValueError("parent_batch must be >= 1")


@dataclass
class PlanResult:
    """Everything a planning query produced (DESIGN section 4, "Planner result").

    Attributes:
        status: the outcome.
        path: (m, 7) configurations from the start to a goal, (0, 7) if unsolved.
        cost: path length in the space's metric, inf if unsolved.
        iterations: iterations run.
        iterations_to_first_solution: iteration at which the first (verified)
            solution appeared, None if never.
        time_to_first_solution_s: seconds from the call to the first solution.
        wall_time_s: seconds spent in ``plan``.
        checker_stats: snapshot of ``checker.stats`` at the end.
        seed: the seed the caller says made ``rng`` (recorded, not used).
        rejected_samples: iterations whose new configuration could not be joined to
            any near node (every candidate edge in collision).
        rewires: parent changes made by rewiring.
        tree_size: nodes in the final tree (goal nodes included).
        best_cost_history: (time_s, iteration, cost) each time the best verified
            cost changes: it only decreases, unless verification removed a solution.
        time_split: seconds spent in "sampling", "nearest", "collision" (the
            checker), "rewire" (choose parent, insertion, rewiring, goal
            connection), "verification" (the verifier) and "other".
        verification_failed: whether the verifier ever rejected a candidate path.
        verification_failures: how many times it did.
        times: (m,) times in seconds of the path's configurations (the times its
            edges were checked at) when velocity limits were given, else None.
        goal_index: index (into the ``goals`` given to ``plan``) of the reached goal.
    """

    status: PlannerStatus
    path: np.ndarray
    cost: float
    iterations: int
    iterations_to_first_solution: int | None
    time_to_first_solution_s: float | None
    wall_time_s: float
    checker_stats: dict
    seed: int | None
    rejected_samples: int = 0
    rewires: int = 0
    tree_size: int = 0
    best_cost_history: list[tuple[float, int, float]] = field(default_factory=list)
    time_split: dict[str, float] = field(default_factory=dict)
    verification_failed: bool = False
    verification_failures: int = 0
    times: np.ndarray | None = None
    goal_index: int | None = None

    @property
    def solved(self) -> bool:
        return self.status is PlannerStatus.SOLVED


class SearchTree:
    """An RRT* tree in preallocated arrays, grown by doubling.

    Invariants (tested): ``cost[i] == cost[parent[i]] + distance(nodes[parent[i]],
    nodes[i])`` and likewise ``time[i] == time[parent[i]] + duration`` for every
    non-root node; ``children[p]`` lists exactly the nodes whose parent is p.

    Nodes are stored column-major (Fortran order) so that vectorised operations over
    all nodes run along contiguous memory, after ``fixed`` rows (the planner keeps
    its goal configurations there, so that one distance pass over
    ``rows_with_fixed()`` serves both the tree and the goals).

    Attributes:
        size: number of nodes.
        children: per node, the list of its children.
    """

    def __init__(self, dimension: int, capacity: int = 1024, *,
                 fixed: np.ndarray | None = None) -> None:
        fixed = np.empty((0, dimension)) if fixed is None else np.atleast_2d(fixed)
        self._fixed_count = len(fixed)
        self._storage = np.empty((self._fixed_count + capacity, dimension), order="F")
        self._storage[: self._fixed_count] = fixed
        self._nodes = self._storage[self._fixed_count:]
        self._parent = np.full(capacity, -1, dtype=np.intp)
        self._cost = np.zeros(capacity)
        self._time = np.zeros(capacity)
        self._goal = np.full(capacity, -1, dtype=np.intp)
        self.children: list[list[int]] = []
        self.size = 0

    @property
    def nodes(self) -> np.ndarray:
        """(size, 7) configurations (a view)."""
        return self._nodes[: self.size]

    @property
    def parent(self) -> np.ndarray:
        """(size,) parent index, -1 for the root."""
        return self._parent[: self.size]

    @property
    def cost(self) -> np.ndarray:
        """(size,) cost-to-come from the root (metric units)."""
        return self._cost[: self.size]

    @property
    def time(self) -> np.ndarray:
        """(size,) time at which the node is reached along the tree, seconds."""
        return self._time[: self.size]

    @property
    def goal(self) -> np.ndarray:
        """(size,) index of the goal a node is, -1 for ordinary nodes."""
        return self._goal[: self.size]

    def rows_with_fixed(self) -> np.ndarray:
        """(fixed + size, 7): the fixed rows followed by the nodes (a view)."""
        return self._storage[: self._fixed_count + self.size]

    def _grow(self) -> None:
        capacity = 2 * len(self._parent)
        storage = np.empty((self._fixed_count + capacity, self._storage.shape[1]), order="F")
        storage[: self._fixed_count + self.size] = self.rows_with_fixed()
        self._storage = storage
        self._nodes = storage[self._fixed_count:]
        for name, fill in (("_parent", -1), ("_cost", 0.0), ("_time", 0.0), ("_goal", -1)):
            old = getattr(self, name)
            new = np.full(capacity, fill, dtype=old.dtype)
            new[: self.size] = old[: self.size]
            setattr(self, name, new)

    def add(self, q: np.ndarray, parent: int, cost: float, time_s: float, goal: int = -1) -> int:
        """Append a node and return its index."""
        if self.size == len(self._parent):
            self._grow()
        i = self.size
        self._nodes[i] = q
        self._parent[i] = parent
        self._cost[i] = cost
        self._time[i] = time_s
        self._goal[i] = goal
        self.children.append([])
        if parent >= 0:
            self.children[parent].append(i)
        self.size += 1
        return i

    def subtree(self, i: int) -> list[int]:
        """Node i and all its descendants."""
        out = [i]
        stack = [i]
        children = self.children
        while stack:
            kids = children[stack.pop()]
            out.extend(kids)
            stack.extend(kids)
        return out

    def reparent(self, i: int, new_parent: int, new_cost: float, new_time: float) -> int:
        """Attach node i to ``new_parent``; shift the cost and time of its subtree.

        Returns:
            Number of nodes whose cost changed (the subtree's size).
        """
        old = int(self._parent[i])
        self.children[old].remove(i)
        self.children[new_parent].append(i)
        self._parent[i] = new_parent
        idx = self.subtree(i)
        delta_cost = new_cost - self._cost[i]
        delta_time = new_time - self._time[i]
        if len(idx) == 1:
            self._cost[i] = new_cost
            self._time[i] = new_time
        else:
            idx = np.asarray(idx)
            self._cost[idx] += delta_cost
            self._time[idx] += delta_time
            self._cost[i] = new_cost
            self._time[i] = new_time
        return len(idx)

    def path_indices(self, i: int) -> np.ndarray:
        """Indices from the root to node i."""
        out = [i]
        parent = self._parent
        while parent[out[-1]] >= 0:
            out.append(int(parent[out[-1]]))
        return np.asarray(out[::-1], dtype=np.intp)

    def remove_subtree(self, i: int) -> np.ndarray:
        """Delete node i (not the root) and its descendants, compacting the arrays.

        Returns:
            (old size,) map from old to new indices, -1 for removed nodes.
        """
        if i == 0:
            raise ValueError("cannot remove the root")
        keep = np.ones(self.size, dtype=bool)
        keep[self.subtree(i)] = False
        new_index = np.full(self.size, -1, dtype=np.intp)
        new_index[keep] = np.arange(int(keep.sum()))
        n = int(keep.sum())
        self._nodes[:n] = self._nodes[: self.size][keep]
        parent = self._parent[: self.size][keep]
        self._parent[:n] = np.where(parent >= 0, new_index[np.maximum(parent, 0)], -1)
        self._cost[:n] = self._cost[: self.size][keep]
        self._time[:n] = self._time[: self.size][keep]
        self._goal[:n] = self._goal[: self.size][keep]
        self.size = n
        self.children = [[] for _ in range(n)]
        for child, p in enumerate(self._parent[:n].tolist()):
            if p >= 0:
                self.children[p].append(child)
        return new_index


class _TreeMetric:
    """``space.distance`` from every tree node to one configuration, fast.

    Same metric as the space (weighted Euclidean norm of the wrapped difference; a
    test asserts agreement to 1e-12), specialised for the tree's column-major
    storage: only the continuous columns are wrapped (with ``rint``, which gives
    the same magnitude as the space's wrap), in place, and the weighted sum of
    squares is one matrix-vector product. Over 5000 nodes ``space.distance`` takes
    ~175 us here and ``squared`` ~40 us, the largest share of the per-iteration
    overhead.
    """

    def __init__(self, space: ConfigurationSpace) -> None:
        self.continuous = [int(j) for j in np.flatnonzero(space.continuous)]
        self.weights_squared = np.asarray(space.weights, dtype=float) ** 2
        self._buffer = np.empty((0, space.dimension), order="F")

    def squared(self, nodes: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Squared distances (n,) from each row of ``nodes`` to ``q``."""
        n = len(nodes)
        if len(self._buffer) < n:
            self._buffer = np.empty((max(n, 2 * len(self._buffer)), nodes.shape[1]), order="F")
        diff = np.subtract(nodes, q, out=self._buffer[:n])
        for j in self.continuous:
            column = diff[:, j]
            turns = np.rint(column * (1.0 / _TWO_PI))
            turns *= _TWO_PI
            column -= turns
        np.square(diff, out=diff)
        return diff @ self.weights_squared

    def __call__(self, nodes: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Distances (n,) from each row of ``nodes`` to ``q``."""
        return np.sqrt(self.squared(nodes, q))


def _space_volume(space: ConfigurationSpace) -> float:
    span = np.where(space.continuous, _TWO_PI, space.upper - space.lower)
    return float(np.prod(span * space.weights))


def _unit_ball_volume(d: int) -> float:
    return math.pi ** (d / 2.0) / math.gamma(d / 2.0 + 1.0)


class RRTStar:
    """Asymptotically optimal RRT* with goal bias, steering range and anytime mode.

    After S. Karaman and E. Frazzoli, "Sampling-based algorithms for optimal motion
    planning", IJRR 30(7), 2011 (Algorithm 6, with the k-nearest or shrinking-radius
    near set of its Theorems 38 and 39), with OMPL's RRTstar defaults.

    Goals are a set of goal configurations (e.g. collision-free IK solutions of a
    palm pose); reaching any of them solves the query and the returned solution is
    the cheapest goal node. Every candidate best path is re-checked edge by edge
    with the optional ``verifier`` (typically the exact checker at a finer
    resolution) before it counts; a path that fails loses the subtree below its
    first failing edge and planning goes on while budget remains.

    Collision checking is delayed by default (delayed collision checking, OMPL
    RRTstar delay_cc; ``RRTStarOptions.delay_collision_checks``): candidate parents
    are checked cheapest first, in batches of ``parent_batch``, and rewiring checks
    only the neighbours the new node improves. This is the same tree as checking the
    whole near set (the cheapest free parent, the improving free neighbours), for
    fewer edge checks and, in most iterations, still one checker call (see the
    module docstring).

    Moving obstacles: node times are the time along the tree path at full joint
    speed (see :func:`~highfive.planning.path.time_parametrize`) from ``t_start``,
    and every edge is checked at its times. Rewiring would change the times of a
    whole subtree whose edges were checked at the old times, so when the checker
    says it is not static (``checker.is_static`` False; absent means static) the
    planner does not rewire: it still chooses the cheapest parent among the near
    nodes (the edge checked is the one used) but otherwise behaves as RRT.

    Attributes:
        last_tree: the :class:`SearchTree` of the last ``plan`` call (for tests and
            inspection).
    """

    def __init__(self, space: ConfigurationSpace, checker: EdgeChecker, *,
                 options: RRTStarOptions | None = None, sampler: Sampler | None = None,
                 verifier: EdgeChecker | None = None,
                 velocity_limits: np.ndarray | None = None) -> None:
        """Create a planner.

        Args:
            space: the configuration space (metric, interpolation, bounds).
            checker: collision checker answering batched queries (True = free).
            options: tunables; defaults if None.
            sampler: ``sampler(rng, 1) -> (1, 7)`` configurations; default
                ``space.sample``.
            verifier: optional second checker every solution path must pass.
            velocity_limits: (7,) joint speed limits (m/s, rad/s) for node times;
                required when the checker is not static.
        """
        self.space = space
        self.checker = checker
        self.options = options if options is not None else RRTStarOptions()
        self.sampler = sampler
        self.verifier = verifier
        self.velocity_limits = (None if velocity_limits is None
                                else np.asarray(velocity_limits, dtype=float).copy())
        if self.velocity_limits is not None and (
                self.velocity_limits.shape != (space.dimension,)
                or np.any(self.velocity_limits <= 0)):
            raise ValueError("velocity_limits must be 7 positive speeds")
        self.range = float(self.options.range if self.options.range is not None
                           else 0.2 * space.extent)
        d = space.dimension
        self.k_rrt = self.options.rewire_factor * math.e * (1.0 + 1.0 / d)
        self.gamma_rrt = self.options.rewire_factor * (
            2.0 * (1.0 + 1.0 / d) * _space_volume(space) / _unit_ball_volume(d)) ** (1.0 / d)
        self._metric = _TreeMetric(space)
        self.last_tree: SearchTree | None = None

    # -- helpers ---------------------------------------------------------------

    def _durations(self, A, B) -> np.ndarray:
        if self.velocity_limits is None:
            return np.zeros(len(np.atleast_2d(B)))
        return segment_durations(self.space, A, B, self.velocity_limits)

    def _near(self, sq_new: np.ndarray, n: int) -> np.ndarray:
        """Indices of the near set among n nodes, given squared distances to the new node."""
        if self.options.rewire == "k_nearest":
            k = min(n, int(math.ceil(self.k_rrt * math.log(n + 1))))
            if k >= n:
                return np.arange(n)
            return np.argpartition(sq_new, k - 1)[:k]
        d = self.space.dimension
        r = min(self.gamma_rrt * (math.log(n + 1) / (n + 1)) ** (1.0 / d), self.range)
        return np.flatnonzero(sq_new <= r * r)

    # -- planning --------------------------------------------------------------

    def plan(self, start, goals, rng: np.random.Generator, *, seed: int | None = None,
             t_start: float = 0.0) -> PlanResult:
        """Plan from ``start`` to any of ``goals``.

        Args:
            start: (7,) start configuration.
            goals: (g, 7) goal configurations (or one (7,)).
            rng: the only source of randomness.
            seed: the seed that made ``rng``, recorded in the result.
            t_start: scene time at the start configuration, seconds.

        Returns:
            A :class:`PlanResult`; ``INVALID_START`` / ``INVALID_GOAL`` immediately
            when the start / every goal is in collision at ``t_start`` (colliding
            goals are dropped otherwise).
        """
        clock = time.perf_counter
        t0 = clock()
        opts = self.options
        space = self.space
        checker = self.checker
        dim = space.dimension
        split = dict.fromkeys(("sampling", "nearest", "collision", "rewire", "verification"),
                              0.0)
        start = np.asarray(start, dtype=float).reshape(-1)
        goals_all = np.atleast_2d(np.asarray(goals, dtype=float))
        if start.shape != (dim,) or goals_all.ndim != 2 or goals_all.shape[1] != dim:
            raise ValueError("start must be (7,) and goals (g, 7)")
        if len(goals_all) == 0:
            raise ValueError("at least one goal configuration is needed")
        static = bool(getattr(checker, "is_static", True))
        if not static and self.velocity_limits is None:
            raise ValueError("velocity_limits are required with a non-static checker")
        t_start = float(t_start)

        state = _RunState(t0=t0, split=split, seed=seed)
        tree = SearchTree(dim)
        self.last_tree = tree

        tc = clock()
        free = np.asarray(checker.are_configs_free(np.vstack([start, goals_all]), t_start),
                          dtype=bool)
        split["collision"] += clock() - tc
        if not free[0]:
            return self._result(PlannerStatus.INVALID_START, state, tree)
        goal_free = free[1:]
        if not np.any(goal_free):
            return self._result(PlannerStatus.INVALID_GOAL, state, tree)
        goal_ids = np.flatnonzero(goal_free)  # indices into the caller's goals
        goals = goals_all[goal_ids]
        tree = SearchTree(dim, fixed=goals)
        self.last_tree = tree
        goal_node = np.full(len(goals), -1, dtype=np.intp)  # tree node of each goal
        state.goal_ids = goal_ids

        # The root, possibly a goal itself, then direct start -> goal connections.
        d_goals = np.atleast_1d(space.distance(goals, start))
        at_goal = np.flatnonzero(d_goals <= opts.goal_tolerance)
        root_goal = int(at_goal[0]) if len(at_goal) else -1
        root_q = goals[root_goal] if root_goal >= 0 else start
        tree.add(start if root_goal < 0 else root_q, -1, 0.0, t_start, root_goal)
        if root_goal >= 0:
            goal_node[root_goal] = 0
        targets = np.flatnonzero((goal_node < 0) & (d_goals <= self.range))
        if len(targets):
            tc = clock()
            free = np.asarray(checker.are_edges_free(
                np.repeat(start[None, :], len(targets), axis=0), goals[targets],
                t_start, t_start + self._durations(start, goals[targets]) if not static
                else t_start), dtype=bool)
            split["collision"] += clock() - tc
            self._connect_goals(tree, 0, targets[free], goals, d_goals, goal_node)
        self._update_best(tree, goal_node, state, iteration=0)

        metric = self._metric
        block_next = _SAMPLE_BLOCK  # position in the current block of pre-drawn samples
        biased = samples = np.empty(0)
        range_ = self.range
        tol = opts.goal_tolerance
        k_nearest_mode = opts.rewire == "k_nearest"
        range_squared = range_ * range_
        num_goals = len(goals)
        has_connected = bool(np.any(goal_node >= 0))
        delayed = static and opts.delay_collision_checks
        parent_batch = opts.parent_batch
        iteration = 0
        while True:
            now = clock() - t0
            if iteration >= opts.max_iterations or now >= opts.time_limit_s:
                break
            if state.best_node >= 0:
                if not opts.anytime:
                    break
                if (opts.stop_after_first_solution_s is not None
                        and now - state.time_to_first >= opts.stop_after_first_solution_s):
                    break
            iteration += 1

            # Sample (goal bias: a goal not connected yet), then steer from the nearest.
            ts = clock()
            if block_next == _SAMPLE_BLOCK:
                biased = rng.random(_SAMPLE_BLOCK) < opts.goal_bias
                if self.sampler is None:
                    samples = space.sample(rng, _SAMPLE_BLOCK)
                block_next = 0
            unconnected = goal_node < 0
            if biased[block_next] and unconnected.any():
                candidates = np.flatnonzero(unconnected)
                x_rand = goals[candidates[rng.integers(len(candidates))]]
            elif self.sampler is None:
                x_rand = samples[block_next]
            else:
                x_rand = np.asarray(self.sampler(rng, 1), dtype=float).reshape(-1)
            block_next += 1
            tn = clock()
            split["sampling"] += tn - ts
            n = tree.size
            nodes = tree._nodes[:n]
            rows = tree.rows_with_fixed()  # the goals, then the n nodes
            sq_all = metric.squared(rows, x_rand)
            sq_new = sq_all[num_goals:]
            i_nearest = int(np.argmin(sq_new))
            d_nearest = math.sqrt(sq_new[i_nearest])
            if d_nearest <= _DUPLICATE:
                split["nearest"] += clock() - tn
                continue
            steered = d_nearest > range_
            duplicate = False
            if steered:
                x_new = space.clip(space.interpolate(nodes[i_nearest], x_rand,
                                                     range_ / d_nearest))
                sq_all = metric.squared(rows, x_new)
                sq_new = sq_all[num_goals:]
                duplicate = float(sq_new.min()) <= _DUPLICATE**2
            else:
                x_new = x_rand
            new_goal = -1
            d_goals = None  # distances to the goals, only when some goal is within range
            targets = _NO_INDEX
            if float(sq_all[:num_goals].min()) <= range_squared:
                d_goals = np.sqrt(sq_all[:num_goals])
                snap = np.flatnonzero(unconnected & (d_goals <= tol))
                if len(snap):
                    new_goal = int(snap[0])
                    if d_goals[new_goal] > 0.0:
                        x_new = goals[new_goal]
                        steered = True
                        sq_all = metric.squared(rows, x_new)
                        sq_new = sq_all[num_goals:]
                        duplicate = float(sq_new.min()) <= _DUPLICATE**2
                        d_goals = np.sqrt(sq_all[:num_goals])
                targets = np.flatnonzero(unconnected & (d_goals <= range_) & (d_goals > tol))
            if duplicate:
                split["nearest"] += clock() - tn
                continue
            near = self._near(sq_new, n)
            # Unsteered, the nearest node is the nearest to x_new, in any k-nearest set.
            check_nearest = steered or not k_nearest_mode or len(near) == 1
            extra = [i_nearest] if check_nearest and not np.any(near == i_nearest) else []
            if static and has_connected and d_goals is not None:
                # Connected goals within range are rewiring candidates too.
                connected_close = goal_node[(goal_node >= 0) & (d_goals <= range_)]
                extra.extend(int(i) for i in connected_close if not np.any(near == i))
            if extra:
                near = np.concatenate([near, np.asarray(extra, dtype=np.intp)])
            d_near = np.sqrt(sq_new[near])
            tk = clock()
            split["nearest"] += tk - tn

            # Check the near edges near_i -> new (and new -> goal, static checkers).
            m = len(near)
            cost_near = tree._cost[near]
            cost_via = cost_near + d_near
            if static:
                if delayed:
                    # The parent_batch cheapest candidates, plus every neighbour the new
                    # node would improve even at its lowest possible cost (a superset of
                    # the rewiring candidates, whose edges are needed later anyway).
                    order = np.argsort(cost_via, kind="stable")
                    lowest = cost_via[order[0]]
                    ask = np.union1d(order[:parent_batch],
                                     np.flatnonzero(lowest + d_near < cost_near - _IMPROVEMENT))
                else:
                    ask = np.arange(m)
                a = len(ask)
                A = np.empty((a + len(targets), dim))
                A[:a] = nodes[near[ask]]
                A[a:] = x_new
                B = np.empty_like(A)
                B[:a] = x_new
                if len(targets):
                    B[a:] = goals[targets]
                free = np.asarray(checker.are_edges_free(A, B, t_start, t_start), dtype=bool)
                free_goal = free[a:]
                if delayed:
                    verdict = np.full(m, -1, dtype=np.int8)  # -1 unknown, 0 in collision, 1 free
                    verdict[ask] = free[:a]
                else:
                    free_near = free[:a]
            else:
                t_a = tree._time[near]
                t_b = t_a + self._durations(nodes[near], x_new)
                A = nodes[near]
                B = np.empty_like(A)
                B[:] = x_new
                free_near = np.asarray(checker.are_edges_free(A, B, t_a, t_b), dtype=bool)
            tr = clock()
            split["collision"] += tr - tk
            late_checks_s = 0.0  # checker time after tr (counted as "collision")

            # Choose the parent: the cheapest node with a free edge to x_new.
            if delayed:
                j = -1
                pos = 0
                while True:
                    undecided = np.flatnonzero(verdict[order[pos:]] != 0)
                    if not len(undecided):
                        break  # every edge checked and in collision
                    pos += int(undecided[0])
                    if verdict[order[pos]] == 1:
                        j = int(order[pos])
                        break
                    rest = order[pos:]
                    batch = rest[verdict[rest] < 0][:parent_batch]
                    verdict[batch], dt = self._check_near_static(nodes, near[batch], x_new, t_start)
                    late_checks_s += dt
            elif free_near.any():
                j = int(np.argmin(np.where(free_near, cost_via, np.inf)))
            else:
                j = -1
            if j < 0:
                state.rejected += 1
                split["collision"] += late_checks_s
                split["rewire"] += clock() - tr - late_checks_s
                continue

            # Insert, rewire.
            parent = int(near[j])
            new_cost = float(cost_via[j])
            new_time = (float(tree._time[parent] + self._durations(nodes[parent], x_new)[0])
                        if self.velocity_limits is not None else t_start)
            new = tree.add(x_new, parent, new_cost, new_time, new_goal)
            if new_goal >= 0:
                goal_node[new_goal] = new
            changed = new_goal >= 0
            if static:
                candidates = new_cost + d_near < cost_near - _IMPROVEMENT
                candidates[j] = False
                if candidates.any():
                    if delayed:
                        # Normally all known: the first call held a superset of these.
                        unknown = np.flatnonzero(candidates & (verdict < 0))
                        if len(unknown):
                            verdict[unknown], dt = self._check_near_static(
                                nodes, near[unknown], x_new, t_start)
                            late_checks_s += dt
                        candidates &= verdict == 1
                    else:
                        candidates &= free_near
                    for k in np.flatnonzero(candidates).tolist():
                        i = int(near[k])
                        c = new_cost + float(d_near[k])
                        if c < tree._cost[i] - _IMPROVEMENT:  # re-check: costs may have moved
                            t_i = (new_time + float(self._durations(x_new, tree._nodes[i])[0])
                                   if self.velocity_limits is not None else t_start)
                            tree.reparent(i, new, c, t_i)
                            state.rewires += 1
                            changed = True
                if len(targets) and free_goal.any():
                    changed = True
                    self._connect_goals(tree, new, targets[free_goal], goals, d_goals,
                                        goal_node)
            elif d_goals is not None:
                targets = np.flatnonzero((goal_node < 0) & (d_goals <= range_)
                                         & (d_goals > tol))
                if len(targets):
                    tg = clock()
                    t_b = new_time + self._durations(x_new, goals[targets])
                    free_goal = np.asarray(checker.are_edges_free(
                        np.repeat(x_new[None, :], len(targets), axis=0), goals[targets],
                        new_time, t_b), dtype=bool)
                    split["collision"] += clock() - tg
                    self._connect_goals(tree, new, targets[free_goal], goals, d_goals,
                                        goal_node)
                    changed = changed or bool(free_goal.any())
            split["collision"] += late_checks_s
            split["rewire"] += clock() - tr - late_checks_s
            if changed:
                self._update_best(tree, goal_node, state, iteration)
                has_connected = bool(np.any(goal_node >= 0))  # verification may remove

        state.iterations = iteration
        status = PlannerStatus.SOLVED if state.best_node >= 0 else PlannerStatus.TIMEOUT
        return self._result(status, state, tree)

    def _check_near_static(self, nodes: np.ndarray, idx: np.ndarray, x_new: np.ndarray,
                           t: float) -> tuple[np.ndarray, float]:
        """One checker call for the static edges ``nodes[idx] -> x_new``.

        Returns:
            The verdicts (True = free) and the seconds the call took.
        """
        tc = time.perf_counter()
        A = nodes[idx]
        B = np.empty_like(A)
        B[:] = x_new
        free = np.asarray(self.checker.are_edges_free(A, B, t, t), dtype=bool)
        return free, time.perf_counter() - tc

    def _connect_goals(self, tree: SearchTree, node: int, targets: np.ndarray,
                       goals: np.ndarray, d_goals: np.ndarray, goal_node: np.ndarray) -> None:
        """Add the goals ``targets`` (free edges from ``node``) as children of ``node``."""
        q = tree._nodes[node]
        for g in targets.tolist():
            t_g = (float(tree._time[node] + self._durations(q, goals[g])[0])
                   if self.velocity_limits is not None else float(tree._time[node]))
            goal_node[g] = tree.add(goals[g], node, float(tree._cost[node] + d_goals[g]), t_g, g)

    def _update_best(self, tree: SearchTree, goal_node: np.ndarray, state: _RunState,
                     iteration: int) -> None:
        """Re-evaluate the best goal node; verify a cheaper candidate before taking it."""
        connected = goal_node[goal_node >= 0]
        if len(connected) == 0:
            return
        if state.best_node >= 0 and tree._cost[connected].min() >= state.best_cost - _IMPROVEMENT:
            return
        clock = time.perf_counter
        tv = clock()
        while True:
            connected = goal_node[goal_node >= 0]
            if len(connected) == 0:
                best, cost = -1, math.inf
                break
            best = int(connected[np.argmin(tree._cost[connected])])
            cost = float(tree._cost[best])
            if self.verifier is None:
                break
            idx = tree.path_indices(best)
            pairs = [(int(p), int(c)) for p, c in zip(idx[:-1], idx[1:], strict=True)
                     if (int(p), int(c)) not in state.verified]
            if not pairs:
                break
            P = np.asarray([p for p, _ in pairs])
            C = np.asarray([c for _, c in pairs])
            free = np.asarray(self.verifier.are_edges_free(
                tree._nodes[P], tree._nodes[C], tree._time[P], tree._time[C]), dtype=bool)
            state.verified.update(pair for pair, ok in zip(pairs, free, strict=True) if ok)
            if free.all():
                break
            state.verification_failures += 1
            bad_child = int(C[int(np.argmin(free))])
            new_index = tree.remove_subtree(bad_child)
            goal_node[:] = np.where(goal_node >= 0, new_index[np.maximum(goal_node, 0)], -1)
            state.verified = {(int(new_index[p]), int(new_index[c])) for p, c in state.verified
                              if new_index[p] >= 0 and new_index[c] >= 0}
        state.split["verification"] += clock() - tv
        if best < 0:
            state.best_node, state.best_cost = -1, math.inf
            return
        state.best_node = best
        changed = abs(cost - state.best_cost) > _IMPROVEMENT or state.best_cost == math.inf
        state.best_cost = cost  # (float drift below _IMPROVEMENT is not a new entry)
        if changed:
            now = clock() - state.t0
            state.history.append((now, iteration, cost))
            if state.iterations_to_first is None:
                state.iterations_to_first = iteration
                state.time_to_first = now

    def _result(self, status: PlannerStatus, state: _RunState, tree: SearchTree) -> PlanResult:
        dim = self.space.dimension
        path = np.empty((0, dim))
        times = None
        cost = math.inf
        goal_index = None
        if status is PlannerStatus.SOLVED:
            idx = tree.path_indices(state.best_node)
            path = tree._nodes[idx].copy()
            cost = float(tree._cost[state.best_node])
            if self.velocity_limits is not None:
                times = tree._time[idx].copy()
            goal_index = int(state.goal_ids[tree._goal[state.best_node]])
        wall = time.perf_counter() - state.t0
        split = dict(state.split)
        split["other"] = max(0.0, wall - sum(split.values()))
        return PlanResult(
            status=status, path=path, cost=cost, iterations=state.iterations,
            iterations_to_first_solution=state.iterations_to_first,
            time_to_first_solution_s=state.time_to_first, wall_time_s=wall,
            checker_stats=dict(self.checker.stats), seed=state.seed,
            rejected_samples=state.rejected, rewires=state.rewires, tree_size=tree.size,
            best_cost_history=list(state.history), time_split=split,
            verification_failed=state.verification_failures > 0,
            verification_failures=state.verification_failures, times=times,
            goal_index=goal_index)


@dataclass
class _RunState:
    """Mutable bookkeeping of one ``plan`` call."""

    t0: float
    split: dict[str, float]
    seed: int | None
    iterations: int = 0
    rejected: int = 0
    rewires: int = 0
    best_node: int = -1
    best_cost: float = math.inf
    iterations_to_first: int | None = None
    time_to_first: float | None = None
    verification_failures: int = 0
    history: list[tuple[float, int, float]] = field(default_factory=list)
    verified: set[tuple[int, int]] = field(default_factory=set)
    goal_ids: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.intp))

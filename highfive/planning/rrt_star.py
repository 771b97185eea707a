"""RRT* (Karaman & Frazzoli 2011) over a :class:`~highfive.space.ConfigurationSpace`.

The planner sees only the space (metric, interpolation, sampling) and a collision
checker used through the :class:`~highfive.planning.path.EdgeChecker` protocol
(``are_configs_free``, ``are_edges_free``, ``stats``, ``is_static``, ``space``); it
imports neither Drake nor the collision package, so that it depends only on numpy and
:mod:`highfive.space` and runs on pure-numpy checkers.

One iteration is a fixed sequence of named steps (methods of the per-call
``_PlanRun``): sample, steer (nearest node, steering, snapping onto a goal), the
proof (below), near set, candidate edges, validate (the checker call), choose parent,
insert, rewire, connect goals, and update best (which verifies a cheaper candidate
path with the optional verifier). Every checker call of an iteration goes through one
method, and the time split of :class:`PlanResult` is measured around the steps by a
small section timer, not inside them.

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
goal within steering range; a further call checks the next ``later_batch``
candidates (the checker's preference: the parent batch for an exact checker, all the
rest for the two-sided cache) only when none of the checked ones is free. Both modes pick the
cheapest free parent and rewire exactly the improving free neighbours, so they
grow the same tree from the same random sequence (tested); the delayed one checks
fewer edges. With ``delay_collision_checks`` False, every iteration hands the
checker all the edges in ONE call: near_i -> new for every near node (for the
parent and, edges being symmetric, for rewiring) plus new -> goal.

With a non-static checker there is no rewiring, so delayed checking needs only the
parent: the first call holds the ``parent_batch`` cheapest candidates, at their
times, and a further call the next ones while none is free (without delayed checking
the whole near set is checked in one call); the goal edges need the new node's time,
known only once its parent is chosen, so they take a call of their own in the
iterations that have any.

A static checker that offers ``proved_in_collision(q, t)`` (a certified verdict
"in collision" without an exact query, False when it cannot prove it; the cached
checkers' collision proofs), and a checker with moving obstacles that offers
``proved_in_static_collision(q)`` (the same for the obstacles that do not move, a
collision at every time: the new node's time depends on the parent it would get), is
asked about each new configuration before its edges:
every candidate edge ends there (its last checked point is the new configuration up to
rounding and whole turns of the continuous joints, well inside the margins a proof
keeps), so when it is proved in collision the iteration is rejected with no edge check,
as it would have been after checking them all. The verdicts, and so the tree, are the
same; the checker's work, and what a learning checker learns, differ.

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
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from highfive.constants import STEERING_RANGE_FRACTION
from highfive.planning import cnear
from highfive.planning.path import EdgeChecker, segment_durations

if TYPE_CHECKING:
    from highfive.space import ConfigurationSpace

Sampler = Callable[[np.random.Generator, int], np.ndarray]

_TWO_PI = 2.0 * math.pi
_DUPLICATE = 1e-12  # C-space distance under which a new configuration duplicates a node
_IMPROVEMENT = 1e-12  # smallest cost decrease that counts as an improvement
_NO_INDEX = np.empty(0, dtype=np.intp)
_SAMPLE_BLOCK = 128  # uniform samples (and goal-bias draws) drawn from the rng at once


# candidate parents per checker call when neither the options nor the checker say
DEFAULT_PARENT_BATCH = 4


def _check_parent_batch(value, what: str, least: int = 1) -> int:
    """``value`` as a parent batch (an int >= ``least``), else ValueError naming
    ``what``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
        raise ValueError(f"{what} must be an integer >= {least}, got {value!r}")
    return int(value)


def default_steering_range(space: ConfigurationSpace) -> float:
    """OMPL RRTstar's default steering range: a fixed fraction of the space's extent."""
    return STEERING_RANGE_FRACTION * space.extent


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
            :func:`default_steering_range` (0.2 of the space's extent, as OMPL does).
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
            checks; False checks the whole near set in one call per iteration. With
            a non-static checker (no rewiring) only the parent is searched for.
        parent_batch: with ``delay_collision_checks``, how many candidate parents
            (cheapest first) each checker call tests; further batches are checked
            only when every edge checked so far is in collision. None (the default):
            the checker's ``preferred_parent_batch`` (see
            :class:`~highfive.planning.path.EdgeChecker`), else
            :data:`DEFAULT_PARENT_BATCH`. It changes which edges are checked; for a
            checker with exact answers, not the tree (a learning checker whose regions
            are unsound, ``seed``, may answer differently after other checks).
        later_batch: how many candidate parents each further call tests, once every
            edge checked so far is in collision (0: all the unchecked ones). None
            (the default): the checker's ``preferred_later_batch``, else the parent
            batch. The same tree either way, as for ``parent_batch``.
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
    parent_batch: int | None = None
    later_batch: int | None = None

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
        if self.parent_batch is not None:
            _check_parent_batch(self.parent_batch, "parent_batch")
        if self.later_batch is not None:
            _check_parent_batch(self.later_batch, "later_batch", least=0)


@dataclass
class PlanResult:
    """Everything a planning query produced.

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
        proved_rejections: of those, the iterations whose new configuration the
            checker proved in collision without an exact query
            (``proved_in_collision`` in static scenes, ``proved_in_static_collision``
            with moving obstacles): no edge of theirs was checked.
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
        warm_nodes: nodes of the ``warm`` start offered to ``plan``.
        reused_nodes: of those, the nodes kept (their edges still free).
        path_nodes: (m,) the path's nodes in the planner's ``last_tree`` (None unsolved).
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
    proved_rejections: int = 0
    rewires: int = 0
    tree_size: int = 0
    best_cost_history: list[tuple[float, int, float]] = field(default_factory=list)
    time_split: dict[str, float] = field(default_factory=dict)
    verification_failed: bool = False
    verification_failures: int = 0
    times: np.ndarray | None = None
    goal_index: int | None = None
    warm_nodes: int = 0
    reused_nodes: int = 0
    path_nodes: np.ndarray | None = None

    @property
    def solved(self) -> bool:
        return self.status is PlannerStatus.SOLVED


@dataclass(frozen=True)
class WarmStart:
    """Part of an earlier search tree that a plan starts from (replanning that reuses
    work, in the spirit of Dynamic RRT / RRTX: prune what became invalid, regrow).

    The nodes hang below the new plan's root: a node whose ``parent`` is -1 is a child
    of the root. :meth:`RRTStar.plan` recomputes their costs and (timed planners) their
    times from the root, checks all their edges in one checker call, keeps a node only
    when its edge and all the edges above it are free (so a failing edge prunes its
    subtree), and takes a kept node that is one of the goals as connected.

    Attributes:
        nodes: (k, 7) configurations.
        parent: (k,) index into ``nodes`` of each node's parent (-1: the root); parents
            need not come first.
    """

    nodes: np.ndarray
    parent: np.ndarray

    @classmethod
    def below_root(cls, tree: SearchTree) -> WarmStart:
        """Every node of ``tree`` but its root, the root's children below the new root
        (a plan from the same configuration, later or under another prediction)."""
        return cls(tree.nodes[1:].copy(), tree.parent[1:] - 1)  # the old root 0 becomes -1

    @classmethod
    def from_tree(cls, tree: SearchTree, node: int) -> WarmStart:
        """Node ``node`` of ``tree`` and its subtree, ``node`` a child of the new root."""
        keep = np.asarray(tree.subtree(int(node)), dtype=np.intp)
        new_index = np.full(tree.size, -1, dtype=np.intp)
        new_index[keep] = np.arange(len(keep))
        parent = new_index[tree._parent[keep]]
        parent[0] = -1
        return cls(tree._nodes[keep].copy(), parent)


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
        delta_cost = float(new_cost - self._cost[i])
        delta_time = float(new_time - self._time[i])
        # cost[j] += delta_cost, time[j] += delta_time below i, compiled (no Python per node)
        size = cnear.shift_subtree(self.children, i, self._cost, self._time, delta_cost,
                                   delta_time)
        self._cost[i] = new_cost
        self._time[i] = new_time
        return size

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


def weighted_sum(squares: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(n,) sum over k of squares[:, k] * weights[k], from k = 0 on, each product and sum
    rounded: the planner metric's sum, the same bits on every machine (``_cnear.c``'s
    "The sum")."""
    out = squares[:, 0] * weights[0]
    for k in range(1, squares.shape[1]):
        out += squares[:, k] * weights[k]
    return out


class _TreeMetric:
    """``space.distance`` from every tree node to one configuration: the numpy reference.

    Same metric as the space (weighted Euclidean norm of the wrapped difference; a
    test asserts agreement to 1e-12), specialised for the tree's column-major
    storage: only the continuous columns are wrapped (with ``rint``, which gives
    the same magnitude as the space's wrap), in place, and the weighted sum of
    squares is taken column by column from the first (one order on every machine: a
    BLAS product's rounding depends on the CPU's kernel). The planner uses
    :class:`~highfive.planning.cnear.CompiledMetric`, the same values bit for bit
    (``tests/test_near.py``) at a fraction of the cost; this class defines them.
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
        return weighted_sum(diff, self.weights_squared)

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
    says it is not static (``checker.is_static`` False) the planner does not rewire:
    it still chooses the cheapest parent among the near nodes (the edge checked is
    the one used) but otherwise behaves as RRT.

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
            checker: collision checker answering batched queries (True = free); it
                must provide ``is_static`` (see :class:`EdgeChecker`).
            options: tunables; defaults if None.
            sampler: ``sampler(rng, 1) -> (1, 7)`` configurations; default
                ``space.sample``.
            verifier: optional second checker every solution path must pass.
            velocity_limits: (7,) joint speed limits (m/s, rad/s) for node times;
                required when the checker is not static.

        Raises:
            TypeError: the checker has no ``is_static``.
            ValueError: malformed ``velocity_limits``.
        """
        if not hasattr(checker, "is_static"):
            raise TypeError(f"{type(checker).__name__} has no is_static: a planner's checker "
                            "must say whether its answers depend on time (EdgeChecker)")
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
        if self.velocity_limits is not None:
            # read-only: _duration1 uses these checked values without numpy's checks
            self.velocity_limits.flags.writeable = False
        self._checked_limits = self.velocity_limits  # what _duration1 may use as it is
        self._continuous_cols = np.flatnonzero(space.continuous).astype(np.int64)
        self.range = float(self.options.range if self.options.range is not None
                           else default_steering_range(space))
        # the options' batch, else the checker's own (what its calls cost: an exact
        # checker pays per edge, a cache mostly per call), else the default
        if self.options.parent_batch is not None:
            # checked again: the options are mutable after their own check
            self.parent_batch = _check_parent_batch(self.options.parent_batch,
                                                    "RRTStarOptions.parent_batch")
        else:
            self.parent_batch = _check_parent_batch(
                getattr(checker, "preferred_parent_batch", DEFAULT_PARENT_BATCH),
                f"{type(checker).__name__}.preferred_parent_batch")
        # the further calls' batch (0: every unchecked candidate): the options', else the
        # checker's (a cache whose edges cost little beside the call: all of them, since
        # once the cheapest collided the rest mostly do too), else the first call's
        if self.options.later_batch is not None:
            self.later_batch = _check_parent_batch(self.options.later_batch,
                                                   "RRTStarOptions.later_batch", least=0)
        else:
            self.later_batch = _check_parent_batch(
                getattr(checker, "preferred_later_batch", self.parent_batch),
                f"{type(checker).__name__}.preferred_later_batch", least=0)
        d = space.dimension
        self.k_rrt = self.options.rewire_factor * math.e * (1.0 + 1.0 / d)
        self.gamma_rrt = self.options.rewire_factor * (
            2.0 * (1.0 + 1.0 / d) * _space_volume(space) / _unit_ball_volume(d)) ** (1.0 / d)
        self._metric = cnear.CompiledMetric(space)
        self.last_tree: SearchTree | None = None

    # -- helpers ---------------------------------------------------------------

    def _durations(self, A, B) -> np.ndarray:
        if self.velocity_limits is None:
            return np.zeros(len(np.atleast_2d(B)))
        return segment_durations(self.space, A, B, self.velocity_limits)

    def _duration1(self, a, b) -> float:
        """``_durations(a, b)[0]`` for one segment a -> b ((7,) each), compiled
        (``cnear.duration``: the same value; about 1 us instead of numpy's 10-50)."""
        limits = self.velocity_limits
        if limits is None:
            return 0.0
        if limits is not self._checked_limits:  # replaced since construction: numpy's checks
            return float(segment_durations(self.space, a, b, limits)[0])
        return cnear.duration(a, b, limits, self._continuous_cols)

    def _near(self, sq_new: np.ndarray, n: int) -> np.ndarray:
        """Indices of the near set among n nodes, given squared distances to the new node."""
        if self.options.rewire == "k_nearest":
            k = min(n, int(math.ceil(self.k_rrt * math.log(n + 1))))
            if k >= n:
                return np.arange(n)
            return sq_new.argpartition(k - 1)[:k]  # np.argpartition's, without its wrapper
        d = self.space.dimension
        r = min(self.gamma_rrt * (math.log(n + 1) / (n + 1)) ** (1.0 / d), self.range)
        return np.flatnonzero(sq_new <= r * r)

    # -- planning --------------------------------------------------------------

    def plan(self, start, goals, rng: np.random.Generator, *, seed: int | None = None,
             t_start: float = 0.0, warm: WarmStart | None = None) -> PlanResult:
        """Plan from ``start`` to any of ``goals``.

        Args:
            start: (7,) start configuration.
            goals: (g, 7) goal configurations (or one (7,)).
            rng: the only source of randomness.
            seed: the seed that made ``rng``, recorded in the result.
            t_start: scene time at the start configuration, seconds.
            warm: part of an earlier tree to continue from (:class:`WarmStart`): its
                edges are checked, the invalid ones pruned, and the search goes on
                from what is left (a goal among it is a solution at once).

        Returns:
            A :class:`PlanResult`; ``INVALID_START`` / ``INVALID_GOAL`` immediately
            when the start / every goal is in collision at ``t_start`` (colliding
            goals are dropped otherwise).
        """
        t0 = time.perf_counter()
        timer = _SectionTimer(_TIMED_SECTIONS)
        state = _RunState(t0=t0, split=timer.totals, seed=seed)
        dim = self.space.dimension
        start = np.asarray(start, dtype=float).reshape(-1)
        goals_all = np.atleast_2d(np.asarray(goals, dtype=float))
        if start.shape != (dim,) or goals_all.ndim != 2 or goals_all.shape[1] != dim:
            raise ValueError("start must be (7,) and goals (g, 7)")
        if len(goals_all) == 0:
            raise ValueError("at least one goal configuration is needed")
        static = bool(self.checker.is_static)
        if not static and self.velocity_limits is None:
            raise ValueError("velocity_limits are required with a non-static checker")
        t_start = float(t_start)

        tree = SearchTree(dim)
        self.last_tree = tree
        with timer("collision"):
            free = np.asarray(self.checker.are_configs_free(np.vstack([start, goals_all]),
                                                            t_start), dtype=bool)
        if not free[0]:
            return self._result(PlannerStatus.INVALID_START, state, tree)
        goal_free = free[1:]
        if not np.any(goal_free):
            return self._result(PlannerStatus.INVALID_GOAL, state, tree)
        state.goal_ids = np.flatnonzero(goal_free)  # indices into the caller's goals

        run = _PlanRun(self, goals_all[state.goal_ids], rng, state, timer,
                       static=static, t_start=t_start)
        self.last_tree = run.tree
        run.add_root(start)
        if warm is not None and len(warm.nodes):
            state.warm_nodes = len(warm.nodes)
            state.reused_nodes = run.adopt(warm)
        run.update_best(iteration=0)
        run.grow()
        status = PlannerStatus.SOLVED if state.best_node >= 0 else PlannerStatus.TIMEOUT
        return self._result(status, state, run.tree)

    def _result(self, status: PlannerStatus, state: _RunState, tree: SearchTree) -> PlanResult:
        dim = self.space.dimension
        path = np.empty((0, dim))
        times = None
        cost = math.inf
        goal_index = None
        idx = None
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
            rejected_samples=state.rejected, proved_rejections=state.proved_rejections,
            rewires=state.rewires, tree_size=tree.size,
            best_cost_history=list(state.history), time_split=split,
            verification_failed=state.verification_failures > 0,
            verification_failures=state.verification_failures, times=times,
            goal_index=goal_index, warm_nodes=state.warm_nodes,
            reused_nodes=state.reused_nodes, path_nodes=idx)


_TIMED_SECTIONS = ("sampling", "nearest", "collision", "rewire", "verification")


class _SectionTimer:
    """Wall-clock seconds per named section, each second charged to one name.

    ``with timer("collision"): ...`` charges the block's time to "collision". A section
    opened inside another pauses the outer one until it closes, so nested sections
    (a checker call while choosing the parent) are charged to the innermost name only.

    Attributes:
        totals: seconds per section name (the names given at construction).
    """

    __slots__ = ("totals", "_clock", "_open", "_since", "_sections")

    def __init__(self, names, clock: Callable[[], float] = time.perf_counter) -> None:
        self.totals: dict[str, float] = dict.fromkeys(names, 0.0)
        self._clock = clock
        self._open: list[str] = []  # the open sections, innermost last
        self._since = 0.0  # when the innermost open section was last (re)started
        self._sections = {name: _Section(self, name) for name in self.totals}

    def __call__(self, name: str) -> _Section:
        """The context manager of section ``name``."""
        return self._sections[name]

    def switch(self, name: str) -> None:
        """Close the innermost open section (if any) and open ``name`` at the same instant.

        For a sequence of top-level sections without ``with`` blocks (the planner's
        iteration): one clock reading per boundary; close the last one with :meth:`close`.
        """
        now = self._clock()
        if self._open:
            self.totals[self._open[-1]] += now - self._since
            self._open[-1] = name
        else:
            self._open.append(name)
        self._since = now

    def close(self) -> None:
        """Close the innermost open section (as leaving its ``with`` block)."""
        now = self._clock()
        self.totals[self._open.pop()] += now - self._since
        self._since = now


class _Section:
    """One named section of a :class:`_SectionTimer` (reusable, re-entrant)."""

    __slots__ = ("_timer", "_name")

    def __init__(self, timer: _SectionTimer, name: str) -> None:
        self._timer = timer
        self._name = name

    def __enter__(self) -> None:
        timer = self._timer
        now = timer._clock()
        if timer._open:
            timer.totals[timer._open[-1]] += now - timer._since
        timer._open.append(self._name)
        timer._since = now

    def __exit__(self, *exc_info) -> None:
        timer = self._timer
        now = timer._clock()
        timer.totals[timer._open.pop()] += now - timer._since
        timer._since = now


@dataclass
class _RunState:
    """Mutable bookkeeping of one ``plan`` call."""

    t0: float
    split: dict[str, float]
    seed: int | None
    iterations: int = 0
    rejected: int = 0
    proved_rejections: int = 0
    rewires: int = 0
    best_node: int = -1
    best_cost: float = math.inf
    iterations_to_first: int | None = None
    time_to_first: float | None = None
    verification_failures: int = 0
    history: list[tuple[float, int, float]] = field(default_factory=list)
    verified: set[tuple[int, int]] = field(default_factory=set)
    goal_ids: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.intp))
    warm_nodes: int = 0
    reused_nodes: int = 0


class _EdgeBatch(NamedTuple):
    """Edges for one checker call, and what each row stands for.

    Rows ``[0, len(near))`` are the edges ``tree node -> x_new`` of the near-set
    positions ``near``; the rows after them are ``x_new -> goal`` for the goal indices
    ``goals``.

    Attributes:
        A: (e, 7) edge starts.
        B: (e, 7) edge ends.
        t_a: scene time(s) at the starts, seconds (scalar or (e,)).
        t_b: scene time(s) at the ends, seconds (scalar or (e,)).
        near: positions into the iteration's near set of the first rows.
        goals: goal indices of the remaining rows.
    """

    A: np.ndarray
    B: np.ndarray
    t_a: float | np.ndarray
    t_b: float | np.ndarray
    near: np.ndarray = _NO_INDEX
    goals: np.ndarray = _NO_INDEX


class _Step:
    """The working data of one iteration, filled in by its steps in order.

    Attributes:
        x_new: the new configuration (steered, possibly snapped onto a goal).
        sq_new: (n,) squared distances from the tree's nodes to ``x_new``.
        i_nearest: the node nearest to the sample.
        steered: whether ``x_new`` differs from the sample.
        new_goal: the goal ``x_new`` is (snapped within ``goal_tolerance``), or -1.
        d_goals: (g,) distances from ``x_new`` to the goals; None when no goal is
            within steering range.
        targets: not-yet-connected goals within range (not ``x_new`` itself).
        near: the near set's node indices (the nearest node and close connected
            goal nodes added as needed); set by ``near_set``.
        d_near: distances from the near nodes to ``x_new``.
        cost_near: the near nodes' costs.
        cost_via: cost of ``x_new`` through each near node.
        order: delayed checking: near-set positions by increasing ``cost_via``.
        ask: near-set positions of the first checker call (see
            :meth:`_PlanRun.candidate_edges`).
        verdict: per near node, set by ``validate``: delayed checking: -1 not
            checked, 0 in collision, 1 free; otherwise (every near edge checked)
            True = free.
        free_goal: per ``targets`` entry checked by ``validate``, whether free.
        j: near-set position of the chosen parent, -1 if none.
        new: tree index of the inserted node; with ``new_cost`` and ``new_time``,
            set by ``insert``.
    """

    __slots__ = ("x_new", "sq_new", "i_nearest", "steered", "new_goal", "d_goals", "targets",
                 "near", "d_near", "cost_near", "cost_via", "order", "ask", "verdict",
                 "free_goal", "j", "new", "new_cost", "new_time")

    def __init__(self, x_new: np.ndarray, sq_new: np.ndarray, i_nearest: int, steered: bool,
                 new_goal: int, d_goals: np.ndarray | None, targets: np.ndarray) -> None:
        self.x_new = x_new
        self.sq_new = sq_new
        self.i_nearest = i_nearest
        self.steered = steered
        self.new_goal = new_goal
        self.d_goals = d_goals
        self.targets = targets
        self.near = self.d_near = self.cost_near = self.cost_via = _NO_INDEX
        self.order = self.ask = self.verdict = self.free_goal = _NO_INDEX
        self.j = -1
        self.new = -1
        self.new_cost = math.inf
        self.new_time = 0.0


class _PlanRun:
    """One ``plan`` call after its inputs are validated: the tree and the iteration.

    One iteration (:meth:`iterate`) runs the steps :meth:`sample`, :meth:`steer`,
    :meth:`near_set`, :meth:`candidate_edges`, :meth:`validate`,
    :meth:`choose_parent`, :meth:`insert`, :meth:`rewire`, :meth:`connect_goals`
    and :meth:`update_best` (with :meth:`verify_best`), which pass a :class:`_Step`
    along. Every checker call goes through :meth:`check`. The steps keep no time:
    :meth:`iterate` wraps them in the sections of the result's ``time_split``
    ("sampling": sample; "nearest": steer and near set; "collision": candidate edges
    and validate; "rewire": choose parent to connect goals), :meth:`check` is a
    "collision" section wherever it is called from, and :meth:`verify_best` a
    "verification" one.

    Attributes:
        tree: the search tree; its fixed rows are the goals.
        goals: (g, 7) the collision-free goal configurations.
        goal_node: (g,) tree node of each goal, -1 while not connected.
        has_connected: whether any goal is connected (updated after each change).
    """

    def __init__(self, planner: RRTStar, goals: np.ndarray, rng: np.random.Generator,
                 state: _RunState, timer: _SectionTimer, *, static: bool,
                 t_start: float) -> None:
        opts = planner.options
        self.planner = planner
        self.space = planner.space
        self.checker = planner.checker
        self.metric = planner._metric
        self.rng = rng
        self.state = state
        self.timer = timer
        self.static = static
        self.delayed = opts.delay_collision_checks
        # a checker that can prove a configuration in collision without an exact query
        # (the cached checkers' collision proofs): asked first about each new configuration,
        # whose edges all collide when it does (the same verdicts); with moving obstacles
        # only a collision with a static obstacle, which holds at every time (the new
        # node's time depends on the parent it would get)
        self.prove: Callable[[np.ndarray], bool] | None = None
        if static:
            prove_at = getattr(self.checker, "proved_in_collision", None)
            if prove_at is not None:
                self.prove = lambda q: prove_at(q, t_start)
        else:
            self.prove = getattr(self.checker, "proved_in_static_collision", None)
        self.t_start = t_start
        self.timed = planner.velocity_limits is not None  # node times from joint speeds
        self.goals = goals
        self.goal_node = np.full(len(goals), -1, dtype=np.intp)
        self.dim = self.space.dimension
        self.tree = SearchTree(self.dim, fixed=goals)
        self.range = planner.range
        self.range_squared = planner.range * planner.range
        self.tol = opts.goal_tolerance
        self.k_nearest_mode = opts.rewire == "k_nearest"
        self.parent_batch = planner.parent_batch
        self.later_batch = planner.later_batch
        self.has_connected = False
        self._block_next = _SAMPLE_BLOCK  # position in the current block of pre-drawn samples
        self._biased = self._samples = np.empty(0)
        # steering (cnear.steer) and the near set's arrays (cnear.near_prepare): reused
        # from iteration to iteration, grown on demand
        self._continuous = np.flatnonzero(self.space.continuous).astype(np.int64)
        self._lower = np.ascontiguousarray(self.space.lower, dtype=float)
        self._upper = np.ascontiguousarray(self.space.upper, dtype=float)
        self._near_buffers(64)

    def _near_buffers(self, capacity: int) -> None:
        self._near_cap = capacity
        self._b_near = np.empty(capacity, dtype=np.int64)
        self._b_order = np.empty(capacity, dtype=np.int64)
        self._b_ask = np.empty(capacity, dtype=np.int64)
        self._b_improving = np.empty(capacity, dtype=np.int64)
        self._b_verdict = np.empty(capacity, dtype=np.int8)
        self._b_d = np.empty(capacity)
        self._b_cost = np.empty(capacity)
        self._b_via = np.empty(capacity)

    # -- setup and loop ----------------------------------------------------------

    def add_root(self, start: np.ndarray) -> None:
        """Add the root (possibly a goal itself), then direct start -> goal edges."""
        goals, goal_node, tree = self.goals, self.goal_node, self.tree
        d_goals = np.atleast_1d(self.space.distance(goals, start))
        at_goal = np.flatnonzero(d_goals <= self.tol)
        root_goal = int(at_goal[0]) if len(at_goal) else -1
        tree.add(goals[root_goal] if root_goal >= 0 else start, -1, 0.0, self.t_start,
                 root_goal)
        if root_goal >= 0:
            goal_node[root_goal] = 0
        targets = np.flatnonzero((goal_node < 0) & (d_goals <= self.range))
        if len(targets):
            t_b = (self.t_start + self.planner._durations(start, goals[targets])
                   if not self.static else self.t_start)
            free = self.check(_EdgeBatch(np.repeat(start[None, :], len(targets), axis=0),
                                         goals[targets], self.t_start, t_b, goals=targets))
            self._attach_goals(0, targets[free], d_goals)

    def adopt(self, warm: WarmStart) -> int:
        """Hang the nodes of ``warm`` below the root; returns how many were kept.

        Costs and times come from the root down (metric distances, and the joint
        speed limits for timed planners); every edge is checked in one call (a
        "collision" section, at those times), and a node is kept when its edge and
        every edge above it are free and it is not a duplicate of its parent. A kept
        node that is a goal not yet connected becomes that goal's node.
        """
        nodes = np.atleast_2d(np.asarray(warm.nodes, dtype=float))
        parent = np.asarray(warm.parent, dtype=np.intp).reshape(-1)
        k = len(nodes)
        if nodes.shape != (k, self.dim) or parent.shape != (k,) or (
                k and (parent.min() < -1 or parent.max() >= k)):
            raise ValueError("warm start: nodes must be (k, 7) and parent (k,) in [-1, k)")
        # parents first (breadth-first from the root's children; unreachable nodes dropped)
        children: list[list[int]] = [[] for _ in range(k + 1)]
        for i, p in enumerate(parent.tolist()):
            children[p if p >= 0 else k].append(i)
        order: list[int] = []
        queue = children[k]
        while queue:
            order.extend(queue)
            queue = [c for i in queue for c in children[i]]
        if not order:
            return 0
        order_a = np.asarray(order, dtype=np.intp)
        tree = self.tree
        root = tree._nodes[0]
        P = np.where((parent[order_a] < 0)[:, None], root, nodes[np.maximum(parent[order_a], 0)])
        C = nodes[order_a]
        length = np.atleast_1d(self.space.distance(P, C))
        duration = self.planner._durations(P, C) if self.timed else np.zeros(len(C))
        position = np.full(k, -1, dtype=np.intp)
        position[order_a] = np.arange(len(order_a))
        cost = np.empty(len(order_a))
        when = np.empty(len(order_a))
        for r, i in enumerate(order):
            p = int(parent[i])
            base_cost = 0.0 if p < 0 else cost[position[p]]
            base_time = self.t_start if p < 0 else when[position[p]]
            cost[r] = base_cost + length[r]
            when[r] = base_time + duration[r] if self.timed else self.t_start
        t_a = np.where(parent[order_a] < 0, self.t_start,
                       when[position[np.maximum(parent[order_a], 0)]])
        free = self.check(_EdgeBatch(P, C, t_a if self.timed else self.t_start,
                                     when if self.timed else self.t_start))
        kept = 0
        tree_index = np.full(k, -1, dtype=np.intp)
        goal_of = np.full(len(order_a), -1, dtype=np.intp)
        for g in range(len(self.goals)):
            d = np.atleast_1d(self.space.distance(C, self.goals[g]))
            goal_of[(goal_of < 0) & (d <= _DUPLICATE)] = g
        for r, i in enumerate(order):
            p = int(parent[i])
            up = 0 if p < 0 else int(tree_index[p])
            if not (free[r] and up >= 0 and length[r] > _DUPLICATE):
                continue
            g = int(goal_of[r])
            if g >= 0 and self.goal_node[g] >= 0:
                g = -1  # that goal is connected already: an ordinary node here
            tree_index[i] = tree.add(C[r], up, float(cost[r]), float(when[r]), g)
            if g >= 0:
                self.goal_node[g] = tree_index[i]
            kept += 1
        return kept

    def grow(self) -> None:
        """Iterate until a budget runs out (or the first solution, not anytime)."""
        iteration = 0
        self.has_connected = bool(np.any(self.goal_node >= 0))
        while self._budget_left(iteration):
            iteration += 1
            self.iterate(iteration)
        self.state.iterations = iteration

    def _budget_left(self, iteration: int) -> bool:
        """Whether another iteration may start (iterations, time, first-solution stops)."""
        opts, state = self.planner.options, self.state
        now = time.perf_counter() - state.t0
        if iteration >= opts.max_iterations or now >= opts.time_limit_s:
            return False
        if state.best_node >= 0:
            if not opts.anytime:
                return False
            if (opts.stop_after_first_solution_s is not None
                    and now - state.time_to_first >= opts.stop_after_first_solution_s):
                return False
        return True

    def iterate(self, iteration: int) -> None:
        """One RRT* iteration: the steps in order, each in its timer section."""
        timer = self.timer
        timer.switch("sampling")  # sections one after the other (switch), closed below
        try:
            x_rand = self.sample()
            timer.switch("nearest")
            step = self.steer(x_rand)
            if step is None:
                return
            prove = self.prove
            if prove is not None and step.new_goal < 0:
                # every candidate edge ends at x_new: proved in collision, all would
                # collide (checked or not), so the near set is not needed either
                timer.switch("collision")
                if prove(step.x_new):
                    self.state.rejected += 1
                    self.state.proved_rejections += 1
                    return
                timer.switch("nearest")
            self.near_set(step)
            timer.switch("collision")
            self.validate(step, self.candidate_edges(step))
            timer.switch("rewire")
            if not self.choose_parent(step):
                self.state.rejected += 1
                return
            self.insert(step)
            changed = step.new_goal >= 0
            changed |= self.rewire(step)
            changed |= self.connect_goals(step)
        finally:
            timer.close()
        if changed:
            self.update_best(iteration)
            self.has_connected = bool(np.any(self.goal_node >= 0))  # verification may remove

    # -- the steps -----------------------------------------------------------------

    def sample(self) -> np.ndarray:
        """A random configuration; with goal bias, a goal not connected yet."""
        rng = self.rng
        sampler = self.planner.sampler
        if self._block_next == _SAMPLE_BLOCK:
            self._biased = rng.random(_SAMPLE_BLOCK) < self.planner.options.goal_bias
            if sampler is None:
                self._samples = self.space.sample(rng, _SAMPLE_BLOCK)
            self._block_next = 0
        k = self._block_next
        self._block_next += 1
        if self._biased[k]:
            unconnected = self.goal_node < 0
            if unconnected.any():
                candidates = np.flatnonzero(unconnected)
                return self.goals[candidates[rng.integers(len(candidates))]]
        if sampler is None:
            return self._samples[k]
        return np.ascontiguousarray(np.asarray(sampler(rng, 1), dtype=float).reshape(-1))

    def steer(self, x_rand: np.ndarray) -> _Step | None:
        """Steer from the nearest node towards ``x_rand``; snap onto a goal within tolerance.

        Returns:
            The iteration's :class:`_Step` (new configuration, distances, goals in
            range), or None when the new configuration duplicates a node.
        """
        metric, tree = self.metric, self.tree
        num_goals = len(self.goals)
        rows = tree.rows_with_fixed()  # the goals, then the nodes
        # squared distances to the sample; the nearest node (np.argmin's first minimum)
        sq_all, i_nearest, sq_nearest, sq_goal = metric.squared_argmin(rows, x_rand,
                                                                       num_goals)
        sq_new = sq_all[num_goals:]
        d_nearest = math.sqrt(sq_nearest)
        if d_nearest <= _DUPLICATE:
            return None
        steered = d_nearest > self.range
        duplicate = False
        if steered:
            # space.clip(space.interpolate(nearest, x_rand, range / d)), compiled
            x_new = np.empty(self.dim)
            cnear.steer(tree._nodes[i_nearest], x_rand, self.range / d_nearest, self._lower,
                        self._upper, self._continuous, x_new)
            sq_all, _, sq_min, sq_goal = metric.squared_argmin(rows, x_new, num_goals)
            sq_new = sq_all[num_goals:]
            duplicate = sq_min <= _DUPLICATE**2
        else:
            x_new = x_rand
        new_goal = -1
        d_goals = None
        targets = _NO_INDEX
        if sq_goal <= self.range_squared:
            d_goals = np.sqrt(sq_all[:num_goals])
            unconnected = self.goal_node < 0
            snap = np.flatnonzero(unconnected & (d_goals <= self.tol))
            if len(snap):
                new_goal = int(snap[0])
                if d_goals[new_goal] > 0.0:
                    x_new = self.goals[new_goal]
                    steered = True
                    sq_all = metric.squared(rows, x_new)
                    sq_new = sq_all[num_goals:]
                    duplicate = float(sq_new.min()) <= _DUPLICATE**2
                    d_goals = np.sqrt(sq_all[:num_goals])
            targets = np.flatnonzero(unconnected & (d_goals <= self.range)
                                     & (d_goals > self.tol))
        if duplicate:
            return None
        return _Step(x_new=x_new, sq_new=sq_new, i_nearest=i_nearest, steered=steered,
                     new_goal=new_goal, d_goals=d_goals, targets=targets)

    def near_set(self, step: _Step) -> None:
        """The near set (with the nearest node and close connected goals), its costs.

        Delayed checking also orders it (``step.order``, stable by ``cost_via``) and
        picks the near-set positions of the first checker call (``step.ask``, see
        :meth:`candidate_edges`). The arrays are views of buffers reused by the next
        iteration.
        """
        goal_node = self.goal_node
        near = self.planner._near(step.sq_new, self.tree.size)
        # Unsteered, the nearest node is the nearest to x_new, in any k-nearest set.
        check_nearest = step.steered or not self.k_nearest_mode or len(near) == 1
        extra = _NO_INDEX
        if self.static and self.has_connected and step.d_goals is not None:
            # Connected goals within range are rewiring candidates too.
            extra = goal_node[(goal_node >= 0) & (step.d_goals <= self.range)]
        need = len(near) + 1 + len(extra)
        if need > self._near_cap:
            self._near_buffers(max(need, 2 * self._near_cap))
        # near, then the nearest node and the extra goal nodes not in near; their
        # distances, costs and costs through them; delayed: the order and the first ask
        m, a = cnear.near_prepare(step.sq_new, near, step.i_nearest if check_nearest else -1,
                                  extra, self.tree._cost, self.delayed, self.parent_batch,
                                  self._b_near, self._b_d, self._b_cost, self._b_via,
                                  self._b_order, self._b_ask)
        step.near = self._b_near[:m]
        step.d_near = self._b_d[:m]
        step.cost_near = self._b_cost[:m]
        step.cost_via = self._b_via[:m]
        step.ask = self._b_ask[:a]
        if self.delayed:
            step.order = self._b_order[:m]

    def candidate_edges(self, step: _Step) -> _EdgeBatch:
        """The edges of the iteration's first checker call.

        Static checkers: near -> new for the candidate parents (delayed: the
        ``parent_batch`` cheapest, plus every neighbour the new node would improve
        even at its lowest possible cost, a superset of the rewiring candidates;
        otherwise the whole near set), then new -> goal for the goals in range.
        Non-static checkers: near -> new at the edges' times, for the ``parent_batch``
        cheapest candidates (delayed; there is no rewiring) or the whole near set (the
        goal edges need the new node's time, see :meth:`connect_goals`).
        """
        nodes = self.tree._nodes
        near, x_new = step.near, step.x_new
        if not self.static:
            # delayed: the parent_batch cheapest candidates (no rewiring); otherwise all
            pos = (np.sort(step.order[:self.parent_batch]) if self.delayed
                   else np.arange(len(near)))
            return self._near_edges(step, pos)
        # delayed: the sorted union of the parent_batch cheapest candidates and the
        # neighbours the new node improves even at its lowest possible cost (lowest +
        # d_near < cost_near - _IMPROVEMENT); otherwise the whole near set (near_set)
        ask = step.ask
        targets = step.targets
        A = np.empty((len(ask) + len(targets), self.dim))
        B = np.empty_like(A)
        cnear.gather_edges(nodes, near, ask, x_new, self.goals, targets, A, B)
        return _EdgeBatch(A, B, self.t_start, self.t_start, near=ask, goals=targets)

    def validate(self, step: _Step, edges: _EdgeBatch) -> None:
        """Check ``edges`` in one call; record the near verdicts and the goal edges."""
        free = self.check(edges)
        a = len(edges.near)
        if self.delayed:
            step.verdict = self._b_verdict[:len(step.near)]  # reused, as the near arrays
            step.verdict.fill(-1)
            step.verdict[edges.near] = free[:a]
        else:  # the whole near set, in order
            step.verdict = free[:a]
        step.free_goal = free[a:]

    def choose_parent(self, step: _Step) -> bool:
        """The cheapest near node with a free edge to ``x_new`` (``step.j``).

        Delayed checking walks the candidates cheapest first, checking the next
        ``later_batch`` unchecked ones (0: all of them) whenever all checked so far
        collide.

        Returns:
            Whether there is such a node.
        """
        verdict = step.verdict
        if self.delayed:
            order = step.order
            if verdict[order[0]] == 1:  # the cheapest candidate is free (always checked)
                step.j = int(order[0])
                return True
            pos = 0
            while True:
                undecided = np.flatnonzero(verdict[order[pos:]] != 0)
                if not len(undecided):
                    return False  # every edge checked and in collision
                pos += int(undecided[0])
                if verdict[order[pos]] == 1:
                    step.j = int(order[pos])
                    return True
                rest = order[pos:]
                batch = rest[verdict[rest] < 0]
                if self.later_batch:
                    batch = batch[:self.later_batch]
                verdict[batch] = self._check_near(step, batch)
        if not verdict.any():
            return False
        step.j = int(np.argmin(np.where(verdict, step.cost_via, np.inf)))
        return True

    def insert(self, step: _Step) -> None:
        """Add ``x_new`` to the tree below the chosen parent."""
        tree = self.tree
        parent = int(step.near[step.j])
        step.new_cost = float(step.cost_via[step.j])
        step.new_time = (float(tree._time[parent])
                         + self.planner._duration1(tree._nodes[parent], step.x_new)
                         if self.timed else self.t_start)
        step.new = tree.add(step.x_new, parent, step.new_cost, step.new_time, step.new_goal)
        if step.new_goal >= 0:
            self.goal_node[step.new_goal] = step.new

    def rewire(self, step: _Step) -> bool:
        """Reparent onto the new node the free near nodes it improves (static only).

        Returns:
            Whether any node was reparented.
        """
        if not self.static:
            return False
        tree = self.tree
        # the positions p != j with new_cost + d_near[p] < cost_near[p] - _IMPROVEMENT
        count = cnear.improving(step.new_cost, step.d_near, step.cost_near, step.j,
                                self._b_improving)
        if not count:
            return False
        candidates = self._b_improving[:count]
        verdict = step.verdict
        if self.delayed:
            # Normally all known: the first call held a superset of these.
            unknown = candidates[verdict[candidates] < 0]
            if len(unknown):
                verdict[unknown] = self._check_near(step, unknown)
            candidates = candidates[verdict[candidates] == 1]
        else:
            candidates = candidates[verdict[candidates]]
        changed = False
        for k in candidates.tolist():
            i = int(step.near[k])
            c = step.new_cost + float(step.d_near[k])
            if c < tree._cost[i] - _IMPROVEMENT:  # re-check: costs may have moved
                t_i = (step.new_time + self.planner._duration1(step.x_new, tree._nodes[i])
                       if self.timed else self.t_start)
                tree.reparent(i, step.new, c, t_i)
                self.state.rewires += 1
                changed = True
        return changed

    def connect_goals(self, step: _Step) -> bool:
        """Add the goals in range whose edge from the new node is free.

        Static checkers answered these edges in :meth:`validate`; non-static ones
        need the new node's time, so they are checked here in a call of their own.

        Returns:
            Whether any goal was connected.
        """
        if self.static:
            if not (len(step.targets) and step.free_goal.any()):
                return False
            self._attach_goals(step.new, step.targets[step.free_goal], step.d_goals)
            return True
        if step.d_goals is None:
            return False
        targets = np.flatnonzero((self.goal_node < 0) & (step.d_goals <= self.range)
                                 & (step.d_goals > self.tol))
        if not len(targets):
            return False
        ends = self.goals[targets]
        free = self.check(_EdgeBatch(
            np.repeat(step.x_new[None, :], len(targets), axis=0), ends, step.new_time,
            step.new_time + self.planner._durations(step.x_new, ends), goals=targets))
        self._attach_goals(step.new, targets[free], step.d_goals)
        return bool(free.any())

    def update_best(self, iteration: int) -> None:
        """Take a cheaper connected goal node as the best, once its path is verified.

        Records the cost history (and the first solution) when the best cost changes.
        """
        tree, goal_node, state = self.tree, self.goal_node, self.state
        connected = goal_node[goal_node >= 0]
        if len(connected) == 0:
            return
        if state.best_node >= 0 and tree._cost[connected].min() >= state.best_cost - _IMPROVEMENT:
            return
        with self.timer("verification"):
            best, cost = self.verify_best()
        if best < 0:
            state.best_node, state.best_cost = -1, math.inf
            return
        state.best_node = best
        changed = abs(cost - state.best_cost) > _IMPROVEMENT or state.best_cost == math.inf
        state.best_cost = cost  # (float drift below _IMPROVEMENT is not a new entry)
        if changed:
            now = time.perf_counter() - state.t0
            state.history.append((now, iteration, cost))
            if state.iterations_to_first is None:
                state.iterations_to_first = iteration
                state.time_to_first = now

    def verify_best(self) -> tuple[int, float]:
        """The cheapest connected goal node whose tree path passes the verifier.

        Edges already verified are not asked again. A candidate with a failing edge
        loses the subtree below its first failing edge, and the next cheapest
        candidate is tried. Without a verifier, the cheapest connected goal node.

        Returns:
            The node and its cost; (-1, inf) when no connected goal is left.
        """
        tree, goal_node, state = self.tree, self.goal_node, self.state
        verifier = self.planner.verifier
        while True:
            connected = goal_node[goal_node >= 0]
            if len(connected) == 0:
                return -1, math.inf
            best = int(connected[np.argmin(tree._cost[connected])])
            cost = float(tree._cost[best])
            if verifier is None:
                return best, cost
            idx = tree.path_indices(best)
            pairs = [(int(p), int(c)) for p, c in zip(idx[:-1], idx[1:], strict=True)
                     if (int(p), int(c)) not in state.verified]
            if not pairs:
                return best, cost
            P = np.asarray([p for p, _ in pairs])
            C = np.asarray([c for _, c in pairs])
            free = np.asarray(verifier.are_edges_free(
                tree._nodes[P], tree._nodes[C], tree._time[P], tree._time[C]), dtype=bool)
            state.verified.update(pair for pair, ok in zip(pairs, free, strict=True) if ok)
            if free.all():
                return best, cost
            state.verification_failures += 1
            self._remove_subtree(int(C[int(np.argmin(free))]))

    # -- shared helpers ---------------------------------------------------------------

    def check(self, edges: _EdgeBatch) -> np.ndarray:
        """One ``are_edges_free`` call (a "collision" timer section): True = free."""
        with self.timer("collision"):
            return np.asarray(self.checker.are_edges_free(edges.A, edges.B, edges.t_a,
                                                          edges.t_b), dtype=bool)

    def _near_edges(self, step: _Step, positions: np.ndarray) -> _EdgeBatch:
        """The edges ``near[positions] -> x_new``: at the start time in a static scene;
        with moving obstacles from each node's time, for the time the joint speed
        limits take."""
        rows = step.near[positions]
        A = self.tree._nodes[rows]
        B = np.empty_like(A)
        B[:] = step.x_new
        if self.static:
            return _EdgeBatch(A, B, self.t_start, self.t_start, near=positions)
        t_a = self.tree._time[rows]
        return _EdgeBatch(A, B, t_a, t_a + self.planner._durations(A, step.x_new),
                          near=positions)

    def _check_near(self, step: _Step, positions: np.ndarray) -> np.ndarray:
        """Check the edges ``near[positions] -> x_new`` in one call."""
        return self.check(self._near_edges(step, positions))

    def _attach_goals(self, node: int, targets: np.ndarray, d_goals: np.ndarray) -> None:
        """Add the goals ``targets`` (free edges from ``node``) as children of ``node``."""
        tree, goals = self.tree, self.goals
        q = tree._nodes[node]
        for g in targets.tolist():
            t_g = (float(tree._time[node]) + self.planner._duration1(q, goals[g])
                   if self.timed else float(tree._time[node]))
            self.goal_node[g] = tree.add(goals[g], node, float(tree._cost[node] + d_goals[g]),
                                         t_g, g)

    def _remove_subtree(self, node: int) -> None:
        """Remove ``node``'s subtree; renumber the goal nodes and the verified edges."""
        state = self.state
        new_index = self.tree.remove_subtree(node)
        self.goal_node[:] = np.where(self.goal_node >= 0,
                                     new_index[np.maximum(self.goal_node, 0)], -1)
        state.verified = {(int(new_index[p]), int(new_index[c])) for p, c in state.verified
                          if new_index[p] >= 0 and new_index[c] >= 0}

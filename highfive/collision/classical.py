"""The exact ("classical") collision checker: Drake's SceneGraphCollisionChecker.

Every batch goes through Drake's batch API (``CheckConfigsCollisionFree``), which
releases the GIL and spreads the configurations over the machine's cores. Edges are
interpolated here (so the metric and S^1 wrap-around come from
:class:`highfive.space.ConfigurationSpace`) and checked coarse-to-fine in a few rounds:
an edge whose coarse points already collide is not checked further.

Drake's signed-distance query (behind ``CheckConfigsCollisionFree``,
``ClassifyBodyCollisions`` and ``CalcRobotClearance``) fails on a few configurations near
contact. For two boxes (the hand and a wall, a strip of an arch, a torso) whose distance is
within a few 1e-16 m of +-1e-14 m, ``BoxBoxGradient()`` in
``geometry/proximity/distance_to_shape_touching.cc`` fails a ``DRAKE_DEMAND``, which
pydrake raises as ``SystemExit``: the process ends with status 1, Drake's message and no
traceback. For the upper arm (a cylinder) nearly touching the hand, FCL's EPA throws
``RuntimeError`` ("The origin is outside of the polytope"). Every query here that reaches
that code catches the failure and decides the failing configuration without it: with the
penetration query (FCL's separating-axis box-box test, MPR for other pairs) on one of the
checker's own model contexts, so the same pairs are filtered, or pair by pair. Nothing is
perturbed; wherever Drake's query works its answer is returned unchanged.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common import Parallelism
from pydrake.geometry import Role
from pydrake.planning import RobotCollisionType, SceneGraphCollisionChecker

from highfive.collision.kinematics import LEVER_ARMS
from highfive.collision.model import SceneModel, build_scene_model
from highfive.collision.protocol import CheckerStats
from highfive.robot.model import BODY_NAMES
from highfive.scene.model import Scenario
from highfive.space import ConfigurationSpace

# Strides of the coarse-to-fine rounds over an edge's interpolated points.
_ROUNDS = (8, 4, 2, 1)
SINGLE_ROUND_POINTS = 16  # at most this many points: check them all in one call

# Edges checked by probes (``edge_check="certified"``, the verifier's, or "clearance": NOT
# sound, measurements only; see ClassicalChecker.check_edges_by_probes). A point is
# proved free by a probe only with PROBE_MARGIN metres to spare; stretches of at most
# PROBE_DIRECT_POINTS points are checked point by point, longer ones probed (0: every
# stretch probed, down to single points: a certified probe costs about half a point check,
# and the certified check took 0.102 against 0.118 of the point-by-point time on arch,
# 0.144 against 0.165 on missions, 0.082 either way on rooms, with 0 against 2 in
# `python experiments/verify_cost.py S 3`, which also chose the clearance probe's
# PROBE_INFLUENCE, one Drake clearance query capped at that many metres).
PROBE_INFLUENCE = 0.1
PROBE_MARGIN = 1e-6
PROBE_DIRECT_POINTS = 0
# R (7, 6) for self pairs: the base joints (x, y, yaw) move every body alike, so only the
# arm joints move one body relative to another
_SELF_LEVER_ARMS = LEVER_ARMS.copy()
_SELF_LEVER_ARMS[:3] = 0.0
EDGE_CHECKS = ("points", "certified", "clearance")


class DrakeQueryError(RuntimeError):
    """A Drake geometry query failed at a configuration (a Drake assertion or an FCL error)."""


def drake_query(call, *args):
    """Call a Drake query; its failures come back as :class:`DrakeQueryError`.

    pydrake turns a failed ``DRAKE_DEMAND`` into ``SystemExit`` (which ``except Exception``
    does not catch); FCL's own failures arrive as ``RuntimeError``. Both become a
    :class:`DrakeQueryError` carrying Drake's message.
    """
    try:
        return call(*args)
    except SystemExit as err:
        raise DrakeQueryError(str(err)) from None
    except RuntimeError as err:
        raise DrakeQueryError(str(err)) from err


@dataclass
class Witness:
    """One robot-obstacle contact at a configuration.

    Attributes:
        body: robot body name (``base``, ``column``, ``upper_arm``, ``forearm``, ``wrist``,
            ``hand``).
        obstacle: primitive name, or ``self:<body>`` for a self-collision.
        p_W_robot: the robot's deepest point inside the obstacle, world, metres.
        p_W_obstacle: the obstacle's deepest point inside the robot, world, metres.
        depth: penetration depth, metres (>= 0).
    """

    body: str
    obstacle: str
    p_W_robot: np.ndarray
    p_W_obstacle: np.ndarray
    depth: float


def default_threads() -> int:
    """Drake's batch-check threads: 1 unless HIGHFIVE_DRAKE_THREADS says otherwise.

    Measured here: on a shared 2-core machine, a 2-thread OpenMP batch stalls whenever
    the other core is busy (6-8x slower per configuration), and parallel trial workers
    keep both cores busy anyway; one thread per process is the predictable choice.
    """
    try:
        return max(1, int(os.environ.get("HIGHFIVE_DRAKE_THREADS", "1")))
    except ValueError:
        return 1


def make_space(scenario: Scenario, edge_step: float = 0.05) -> ConfigurationSpace:
    return ConfigurationSpace.for_workspace(tuple(scenario.workspace.x),
                                            tuple(scenario.workspace.y), edge_step=edge_step)


class ClassicalChecker:
    """Exact collision checking of the robot against a scene, on Drake's SceneGraph.

    Args:
        scenario: the scene.
        edge_step: largest C-space distance between two checked points on an edge.
        threads: Drake's implicit context parallelism (default: :func:`default_threads`).
        scene_model: a prebuilt model (shares a plant with another checker).
        edge_check: how :meth:`are_edges_free` decides an edge's interpolated points:
            ``"points"``, each point by Drake's collision check (coarse to fine);
            ``"certified"``, the same verdicts with most points proved free by certified
            distance bounds at a nearby point (:meth:`check_edges_by_probes`; the
            verifier's, whose edges are long and mostly free); or ``"clearance"``, proved
            by Drake's clearance instead: NOT sound, kept for measurements (Drake's
            distances can overstate, by 12.5 mm seen).
    """

    is_static: bool
    # the planner's candidate parents per call (EdgeChecker): every edge costs Drake's
    # time, so few; `python experiments/variants.py parent-batch arch|rooms`: 1 and 2 the
    # fastest of 1-16 (rooms 12.23 and 11.86 s, 12.00 at 4; arch 1.68 and 1.74 s, 2.08 at
    # 4), 2 the more often on rooms
    preferred_parent_batch = 2

    def __init__(self, scenario: Scenario, *, edge_step: float = 0.05, threads: int | None = None,
                 scene_model: SceneModel | None = None, space: ConfigurationSpace | None = None,
                 edge_check: str = "points"):
        if edge_check not in EDGE_CHECKS:
            raise ValueError(f"edge_check must be one of {', '.join(EDGE_CHECKS)}, "
                             f"got {edge_check!r}")
        self.edge_check = edge_check
        self.scenario = scenario
        self.model = scene_model or build_scene_model(scenario, visual=False)
        self.space = space or make_space(scenario, edge_step)
        self.threads = threads or default_threads()
        self.checker = SceneGraphCollisionChecker(
            model=self.model.diagram, robot_model_instances=[self.model.robot_instance],
            edge_step_size=self.space.edge_step, env_collision_padding=0.0,
            self_collision_padding=0.0,
            implicit_context_parallelism=Parallelism(self.threads))
        self.is_static = not self.model.moving
        self._query_context = self.model.diagram.CreateDefaultContext()
        # its plant and SceneGraph handles, looked up once (pybind calls of microseconds
        # each, at every witness query)
        plant, sg = self.model.plant, self.model.diagram.scene_graph()
        self._query_handles = (plant, plant.GetMyMutableContextFromRoot(self._query_context),
                               sg.get_query_output_port(),
                               sg.GetMyContextFromRoot(self._query_context))
        # the checker's collision filters apply to this context too
        self._fallback_context = self.checker.MakeStandaloneModelContext()
        self._pairs = None
        self._separation: _SeparationTable | None = None
        self._body_row = {}
        self._geometry_cache: dict = {}  # geometry id -> (body, robot?, name): _geometry_info
        for idx, name in self.model.robot_body_indices.items():
            self._body_row[int(idx)] = BODY_NAMES.index(name)
        plant = self.model.plant
        self._moving_body = {}
        for m, p in enumerate(self.model.moving):
            body = plant.GetBodyByName(p.name)
            self._moving_body[int(body.index())] = m
        self.reset_stats()

    # --- the checker protocol --------------------------------------------------------

    def reset_stats(self) -> None:
        self._checks = 0
        self._calls = 0
        self._time = 0.0
        self._colliding_checks = 0
        self._fallbacks = 0
        self._probes = 0

    @property
    def stats(self) -> CheckerStats:
        return CheckerStats(classical_checks=self._checks, classical_calls=self._calls,
                            classical_time_s=self._time,
                            classical_colliding=self._colliding_checks,
                            classical_fallbacks=self._fallbacks,
                            clearance_queries=self._probes)

    @property
    def exact(self) -> ClassicalChecker:
        """The exact checker behind this one: itself."""
        return self

    def are_configs_free(self, Q, t=0.0, *, obstacle_offsets=None) -> np.ndarray:
        """Exact verdicts for (n, 7) configurations at scene time(s) t; True = free.

        Args:
            Q: (n, 7) configurations.
            t: scene time(s), seconds.
            obstacle_offsets: optional (M, 3) displacements, metres, added to each moving
                obstacle's scripted position (obstacles observed off their known motion).
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if len(Q) == 0:
            return np.zeros(0, dtype=bool)
        full = self.model.full_positions(Q, t)
        if obstacle_offsets is not None:
            offsets = np.asarray(obstacle_offsets, dtype=float).reshape(-1, 3)
            for k, idx in enumerate(self.model.moving_position_indices):
                full[:, idx] += offsets[k]
        return self._counted_batch(full)

    def _counted_batch(self, full: np.ndarray) -> np.ndarray:
        """:meth:`_batch_free` of plant positions, unpadded, timed and counted."""
        start = time.perf_counter()
        out = self._batch_free(full, padded=False)
        self._time += time.perf_counter() - start
        self._checks += len(full)
        self._calls += 1
        self._colliding_checks += int(len(out) - out.sum())
        return out

    def _batch_free(self, full: np.ndarray, *, padded: bool) -> np.ndarray:
        """Drake's batch check of plant positions; failing configurations decided apart.

        A batch on which Drake's query fails is split in halves until each failing
        configuration is alone. Unpadded, that configuration is free iff the penetration
        query finds no robot contact (:meth:`_contacts`). Padded, it is reported not clear:
        Drake fails only on a pair close to contact, so this is the conservative answer.
        """
        try:
            return np.fromiter(drake_query(self.checker.CheckConfigsCollisionFree, list(full)),
                               dtype=bool, count=len(full))
        except DrakeQueryError:
            if len(full) > 1:
                half = len(full) // 2
                return np.concatenate([self._batch_free(full[:half], padded=padded),
                                       self._batch_free(full[half:], padded=padded)])
        self._fallbacks += 1
        if padded:
            return np.zeros(1, dtype=bool)
        return np.array([not self._contacts(full[0])])

    def _contacts(self, full_q: np.ndarray) -> list[tuple]:
        """Robot contacts at one plant position vector, without the signed-distance code.

        Drake's penetration query (FCL's box-box separating-axis test, MPR for other convex
        pairs) on the checker's own model context, whose collision filters are the
        checker's; pairs that do not involve the robot or that the checker filters are
        dropped.

        Returns:
            (geometry A, geometry B, body index A, body index B, depth) per penetrating pair.
        """
        self.checker.UpdateContextPositions(self._fallback_context, full_q)
        query = self._fallback_context.GetQueryObject()
        inspector = query.inspector()
        plant = self.model.plant
        out = []
        for pen in drake_query(query.ComputePointPairPenetration):
            a = plant.GetBodyFromFrameId(inspector.GetFrameId(pen.id_A))
            b = plant.GetBodyFromFrameId(inspector.GetFrameId(pen.id_B))
            if not (self.checker.IsPartOfRobot(a) or self.checker.IsPartOfRobot(b)):
                continue
            if self.checker.IsCollisionFilteredBetween(a.index(), b.index()):
                continue
            out.append((pen.id_A, pen.id_B, int(a.index()), int(b.index()), float(pen.depth)))
        return out

    def are_configs_clear(self, Q, t=0.0, *, padding: float) -> np.ndarray:
        """Exact batch check with every robot pair (environment and self) padded.

        True where every robot body is at least ``padding`` metres from every obstacle and
        from every other robot body it may collide with (implies free). One parallel batch
        call: a cheap source of uniform-clearance certificates.
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if len(Q) == 0:
            return np.zeros(0, dtype=bool)
        full = self.model.full_positions(Q, t)
        start = time.perf_counter()
        self.checker.SetPaddingAllRobotEnvironmentPairs(padding)
        self.checker.SetPaddingAllRobotRobotPairs(padding)
        try:
            out = self._batch_free(full, padded=padding > 0)
        finally:
            self.checker.SetPaddingAllRobotEnvironmentPairs(0.0)
            self.checker.SetPaddingAllRobotRobotPairs(0.0)
        self._time += time.perf_counter() - start
        self._checks += len(Q)
        self._calls += 1
        return out

    def is_config_free(self, q, t: float = 0.0) -> bool:
        return bool(self.are_configs_free(np.asarray(q, float)[None, :], t)[0])

    def are_edges_free(self, A, B, t_a=0.0, t_b=None) -> np.ndarray:
        """Exact verdicts for the edges A[i] -> B[i], interpolated at the space's edge step.

        Times t_a, t_b (scalars or per edge) are interpolated along each edge; t_b
        defaults to t_a (a static snapshot).
        """
        A = np.atleast_2d(np.asarray(A, dtype=float))
        B = np.atleast_2d(np.asarray(B, dtype=float))
        points, edge_index, times = edge_samples(self.space, A, B, t_a, t_b)
        if self.edge_check != "points":
            return self.check_edges_by_probes(points, edge_index, times, len(A))
        return self.check_edge_points(points, edge_index, times, len(A))

    def check_edge_points(self, points, edge_index, times, num_edges, skip=None, *,
                          return_collisions: bool = False):
        """Coarse-to-fine exact check of precomputed edge points.

        Args:
            points: (m, 7) interpolated points, edge after edge.
            edge_index: (m,) the edge of each point (non-decreasing).
            times: (m,) scene time of each point.
            num_edges: number of edges.
            skip: optional (m,) bool, points already known free (not checked).
            return_collisions: also return the indices of the points found in collision.
        """
        free = np.ones(num_edges, dtype=bool)
        hits: list[np.ndarray] = []
        if len(points):
            starts = np.searchsorted(edge_index, np.arange(num_edges))
            local = np.arange(len(points)) - starts[edge_index]
            last = run_ends(edge_index)
            todo = np.ones(len(points), dtype=bool) if skip is None else ~skip
            # a Drake call has a fixed cost: few points go in one round
            rounds = _ROUNDS if todo.sum() > SINGLE_ROUND_POINTS else (1,)
            for stride in rounds:
                pick = todo & free[edge_index] & ((local % stride == 0) | last)
                if not pick.any():
                    continue
                idx = np.flatnonzero(pick)
                ok = self.are_configs_free(points[idx], times[idx])
                todo[idx] = False
                free[edge_index[idx[~ok]]] = False
                hits.append(idx[~ok])
        if return_collisions:
            return free, (np.concatenate(hits) if hits else np.zeros(0, np.int64))
        return free

    def check_edges_by_probes(self, points, edge_index, times, num_edges) -> np.ndarray:
        """The verdicts of :meth:`check_edge_points` on the same points, most of them proved
        free at a nearby probe instead of checked one by one (docs/design.md, "The
        verifier's edges by certified bounds").

        Along an edge, consecutive points differ by at most ``step_j`` in each joint j
        (wrapped on S^1), so a point i steps from a probe at p differs from it by at most
        ``i * step_j`` (triangle inequality), and any point of body k is at most ``i * sum_j
        R_jk step_j`` from where it was (``R``: the lever arms,
        :data:`highfive.collision.kinematics.LEVER_ARMS`); relative to another robot body,
        at most the same sum over the arm joints only; a moving obstacle moved at most
        ``i`` times its largest displacement between consecutive points of the edge. The
        probe gives each robot pair a distance; where every one exceeds its bound by
        :data:`PROBE_MARGIN`, no contact can exist at the point, and it is not asked.

        ``edge_check="certified"`` (:meth:`_certified_reach`): the distances are certified
        lower bounds of every candidate pair's distance, from Drake's poses and the
        primitives' support functions; nothing trusts Drake's distance. Sound.
        ``edge_check="clearance"`` (:meth:`_probe_reach`): Drake's clearance, capped at
        :data:`PROBE_INFLUENCE`. NOT sound: Drake's distance of a robot cylinder to a box
        (FCL's GJK, which stops once an iteration gains less than 1e-6 m) overstates it,
        once by 12.5 mm in a sweep (``tests/test_verifier.py``); kept for measurements.

        Each edge is split at the midpoint of what is left (coarse first, so a collision
        is found early), down to single points (stretches of at most
        :data:`PROBE_DIRECT_POINTS` points, none by default, are checked point by point);
        probes with a distance within the margin go to one batch of Drake's point checks,
        which decides the verdicts.

        Args: as :meth:`check_edge_points` (without ``skip``).
        """
        free = np.ones(num_edges, dtype=bool)
        if len(points) == 0:
            return free
        start = time.perf_counter()
        full = self.model.full_positions(points, times)
        counts = np.bincount(edge_index, minlength=num_edges)
        starts = np.cumsum(counts) - counts
        # per edge: the largest change of each joint, and of each moving obstacle's
        # position, between consecutive points
        inner = np.flatnonzero(edge_index[1:] == edge_index[:-1])
        step = np.zeros((num_edges, 7))
        np.maximum.at(step, edge_index[inner],
                      np.abs(self.space.difference(points[inner], points[inner + 1])))
        env_rate = step @ LEVER_ARMS  # (E, 6) metres per step
        self_rate = (step @ _SELF_LEVER_ARMS).max(axis=1)  # (E,)
        M = len(self.model.moving)
        moved = np.zeros((num_edges, max(M, 1)))
        if M:
            pos = full[:, self.model.moving_position_indices]  # (m, M, 3)
            np.maximum.at(moved, edge_index[inner],
                          np.linalg.norm(pos[inner + 1] - pos[inner], axis=2))
        direct: list[int] = []
        aborted: dict[int, list] = {}
        certified = self.edge_check == "certified"
        if certified:
            table = self._separation_table()
            probe = self._certified_reach
        else:
            probe = self._probe_reach
        for e in range(num_edges):
            base, stack = int(starts[e]), [(0, int(counts[e]) - 1)]
            if certified:  # each pair's rate: its robot body's, or the self rate
                rates = np.where(table.self_pair, self_rate[e], env_rate[e][table.body_row]
                                 + np.append(moved[e], 0.0)[table.moving])
            else:
                rates = (env_rate[e].tolist(), float(self_rate[e]), moved[e].tolist())
            while stack:
                lo, hi = stack.pop()
                if hi - lo < PROBE_DIRECT_POINTS:
                    direct.extend(range(base + lo, base + hi + 1))
                    continue
                mid = (lo + hi) // 2
                reach = probe(full[base + mid], rates)
                if reach < 0:  # within the margin: Drake's check decides
                    direct.append(base + mid)
                    if reach == -2:  # penetrating: the check will very likely fail it
                        aborted[e] = [(lo, mid - 1), (mid + 1, hi)] + stack
                        break
                    reach = 0
                if mid - reach > lo:
                    stack.append((lo, mid - reach - 1))
                if mid + reach < hi:
                    stack.append((mid + reach + 1, hi))
        self._time += time.perf_counter() - start
        self._decide(full, np.asarray(direct, dtype=np.int64), edge_index, free)
        # an edge whose probe penetrated but whose point Drake found free: its points
        # not yet covered, one by one (never seen; kept for the verdicts' sake)
        rest = [base + i for e, spans in aborted.items() if free[e]
                for base in (int(starts[e]),) for lo, hi in spans for i in range(lo, hi + 1)]
        if rest:
            self._decide(full, np.asarray(rest, dtype=np.int64), edge_index, free)
        return free

    def _decide(self, full, idx, edge_index, free) -> None:
        """Drake's point checks of ``full[idx]``; an edge with a colliding point is not free."""
        if len(idx) == 0:
            return
        ok = self._counted_batch(full[idx])
        free[edge_index[idx[~ok]]] = False

    def _separation_table(self) -> _SeparationTable:
        """Every primitive of the candidate pairs as ``_ckernels.separation_bounds`` takes
        them (made once; the static ones posed once, the robot's and the moving ones at
        every probe)."""
        if self._separation is None:
            from pydrake.geometry import Box, Cylinder, Sphere

            pairs = self._candidate_pairs()
            inspector = self.model.diagram.scene_graph().model_inspector()
            context = self.checker.MakeStandaloneModelContext()
            query = context.GetQueryObject()
            plant = self.model.plant
            world = plant.world_body().index()
            rows: dict = {}
            geom, posed, static, bodies = [], [], [], []
            for ga, gb, *_ in pairs:
                for gid in (ga, gb):
                    if gid in rows:
                        continue
                    shape = inspector.GetShape(gid)
                    if isinstance(shape, Box):
                        row = [0.0, shape.width() / 2, shape.depth() / 2, shape.height() / 2]
                    elif isinstance(shape, Cylinder):
                        row = [1.0, shape.radius(), shape.length() / 2, 0.0]
                    elif isinstance(shape, Sphere):
                        row = [2.0, shape.radius(), 0.0, 0.0]
                    else:
                        raise ValueError(f"{inspector.GetName(gid)}: the certified edge check "
                                         f"has no bound for a {type(shape).__name__}")
                    rows[gid] = len(geom)
                    geom.append(row + [0.0] * 12)
                    body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
                    if body.index() != world:
                        posed.append((rows[gid], gid))
                        bodies.append(int(body.index()))
                    else:
                        static.append((rows[gid], gid))
            geom = np.array(geom)
            for row, gid in static:
                _pose_row(geom[row], query.GetPoseInWorld(gid))
            X_BG = np.array([inspector.GetPoseInFrame(gid).GetAsMatrix4() for _, gid in posed]
                            ).reshape(len(posed), 4, 4)
            self._separation = _SeparationTable(
                geom=geom, posed=posed, context=context,
                posed_rows=np.array([row for row, _ in posed], dtype=np.int64),
                posed_bodies=bodies, X_BG=X_BG, plant_context=context.plant_context(),
                body_poses=plant.get_body_poses_output_port(),
                pairs=np.array([[rows[ga], rows[gb]] for ga, gb, *_ in pairs], dtype=np.int64),
                body_row=np.array([self._body_row[int(r)] for _, _, r, _, _ in pairs],
                                  dtype=np.int64),
                moving=np.array([self._moving_body.get(int(o), -1) for _, _, _, o, _ in pairs],
                                dtype=np.int64),
                self_pair=np.array([bool(s) for *_, s in pairs]),
                out=np.empty(len(pairs)))
        return self._separation

    def _certified_reach(self, full_q, rates) -> int:
        """How many points either side of a probe at ``full_q`` are proved free by certified
        lower bounds of every candidate pair's distance (``rates``: each pair's per-step
        bound, metres); -1 when a bound is not above the margin. No Drake distance is
        trusted: the bounds are separations along directions, from Drake's poses."""
        from highfive.collision import _ckernels

        table = self._separation_table()
        self.checker.UpdateContextPositions(table.context, full_q)
        _pose_rows(table)
        self._probes += 1
        return _ckernels.separation_bounds(table.geom, table.pairs, rates, PROBE_MARGIN,
                                           table.out)

    def _probe_reach(self, full_q, rates) -> int:
        """How many points either side of a probe at ``full_q`` are proved free
        (:meth:`check_edges_by_probes`); -1 when a distance is within the margin, -2
        when one is negative.

        Args:
            full_q: the probe's plant positions.
            rates: (env (6,), self, moving (M,)) per-step bounds of the edge, metres.
        """
        env, self_rate, moved = rates
        robots, others, is_self, d = self._robot_clearance(full_q, PROBE_INFLUENCE)
        self._probes += 1
        # pairs not reported are at least the influence apart
        reach = _steps_within(PROBE_INFLUENCE, max(max(env) + max(moved), self_rate))
        body_row, moving_body = self._body_row, self._moving_body
        for r, o, s, dist in zip(robots, others.tolist(), is_self.tolist(), d.tolist(),
                                 strict=True):
            if dist <= PROBE_MARGIN:
                return -2 if dist < 0 else -1
            if s:
                rate = self_rate
            else:
                m = moving_body.get(o)
                rate = env[body_row[r]] + (moved[m] if m is not None else 0.0)
            reach = min(reach, _steps_within(dist, rate))
        return reach

    def is_edge_free(self, q_a, q_b, t_a: float = 0.0, t_b: float | None = None) -> bool:
        return bool(self.are_edges_free(np.asarray(q_a)[None], np.asarray(q_b)[None], t_a, t_b)[0])

    # --- richer queries ----------------------------------------------------------------

    def _set_query_positions(self, q, t):
        plant, plant_context, port, sg_context = self._query_handles
        plant.SetPositions(plant_context, self.model.full_positions(q, t)[0])
        return port.Eval(sg_context)

    def witnesses(self, q, t: float = 0.0, limit: int | None = None) -> list[Witness]:
        """Every robot contact at q (robot-obstacle and self), deepest first; with
        ``limit``, only the first ``limit`` of that list (the same objects: the contacts
        are ordered by depth first, by the same stable sort, and only those are made)."""
        query = self._set_query_positions(q, t)
        info = self._geometry_info
        pairs = []
        for pen in drake_query(query.ComputePointPairPenetration):
            a, b = info(query, pen.id_A), info(query, pen.id_B)
            if a[1] or b[1]:
                pairs.append((pen, a, b))
        if limit is not None and len(pairs) > limit:
            depth = [-float(pen.depth) for pen, _, _ in pairs]
            pairs = [pairs[i] for i in sorted(range(len(pairs)), key=depth.__getitem__)[:limit]]
        out = []
        for pen, a, b in pairs:
            # p_WCa: point of A deepest in B; p_WCb: point of B deepest in A
            if a[1]:
                (body, _, _), (other_body, other_robot, other_name) = a, b
                p_robot, p_obst = pen.p_WCa, pen.p_WCb
            else:
                (body, _, _), (other_body, other_robot, other_name) = b, a
                p_robot, p_obst = pen.p_WCb, pen.p_WCa
            obstacle = f"self:{other_body}" if other_robot else other_name
            out.append(Witness(body, obstacle, np.asarray(p_robot), np.asarray(p_obst),
                               float(pen.depth)))
        out.sort(key=lambda w: -w.depth)
        return out

    def _geometry_info(self, query, gid) -> tuple[str, bool, str]:
        """(body name, part of the robot, geometry name) of a geometry id, looked up once."""
        hit = self._geometry_cache.get(gid)
        if hit is None:
            body = self.model.plant.GetBodyFromFrameId(query.inspector().GetFrameId(gid))
            hit = (body.name(), int(body.index()) in self._body_row,
                   self.model.geometry_names.get(gid, "?"))
            self._geometry_cache[gid] = hit
        return hit

    def colliding_bodies(self, q, t: float = 0.0) -> np.ndarray:
        """(6,) bool: which robot bodies (BODY_NAMES order) collide at q."""
        full = self.model.full_positions(q, t)[0]
        out = np.zeros(len(BODY_NAMES), dtype=bool)
        try:
            kinds = drake_query(self.checker.ClassifyBodyCollisions, full)
        except DrakeQueryError:
            self._fallbacks += 1
            for *_, a, b, _depth in self._contacts(full):
                for idx in (a, b):
                    if idx in self._body_row:
                        out[self._body_row[idx]] = True
            return out
        for idx, row in self._body_row.items():
            out[row] = kinds[idx] != RobotCollisionType.kNoCollision
        return out

    def clearance(self, Q, t=0.0, *, influence: float = 1.0, per_moving: bool = False):
        """Per-body clearance of configurations.

        Returns:
            (env, self_) arrays of shape (n, 6): for each configuration and robot body
            (BODY_NAMES order), the distance to the nearest static obstacle (env) and to
            the nearest other robot body it may collide with (self_), capped at
            ``influence`` metres; negative when penetrating. With ``per_moving``, a third
            array (n, M, 6) of distances to each moving obstacle (None if there is none);
            otherwise moving obstacles count in env.
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        full = self.model.full_positions(Q, t)
        nb = len(BODY_NAMES)
        env = np.full((len(Q), nb), influence)
        self_ = np.full((len(Q), nb), influence)
        M = len(self.model.moving)
        moving = np.full((len(Q), M, nb), influence) if (per_moving and M) else None
        start = time.perf_counter()
        for n, qf in enumerate(full):
            robots, others, is_self, d = self._robot_clearance(qf, influence)
            if len(d) == 0:
                continue
            rows = np.array([self._body_row[i] for i in robots])
            env_rows = ~is_self
            if moving is not None:
                m_of = np.array([self._moving_body.get(o, -1) for o in others])
                on_moving = env_rows & (m_of >= 0)
                if on_moving.any():
                    np.minimum.at(moving[n], (m_of[on_moving], rows[on_moving]), d[on_moving])
                env_rows &= m_of < 0
            np.minimum.at(env[n], rows[env_rows], d[env_rows])
            if is_self.any():
                np.minimum.at(self_[n], rows[is_self], d[is_self])
                orows = np.array([self._body_row.get(o, -1) for o in others])[is_self]
                ok = orows >= 0
                np.minimum.at(self_[n], orows[ok], d[is_self][ok])
        self._time += time.perf_counter() - start
        self._checks += len(Q)
        self._calls += 1
        if per_moving:
            return env, self_, moving
        return env, self_

    def _robot_clearance(self, full_q: np.ndarray, influence: float):
        """Drake's robot clearance at one plant position vector, as arrays.

        Returns:
            (robot body indices, other body indices, is-self flags, padded distances) of
            every pair within ``influence``. Where Drake's query fails, from
            :meth:`_pairwise_clearance` instead.
        """
        try:
            c = drake_query(self.checker.CalcRobotClearance, full_q, influence)
        except DrakeQueryError:
            self._fallbacks += 1
            return self._pairwise_clearance(full_q, influence)
        kinds = c.collision_types()
        return ([int(i) for i in c.robot_indices()],
                np.array([int(i) for i in c.other_indices()], dtype=np.int64),
                np.array([k == RobotCollisionType.kSelfCollision for k in kinds], dtype=bool),
                np.asarray(c.distances(), dtype=float).reshape(-1))

    def _candidate_pairs(self):
        """Every geometry pair with a robot body that the checker does not filter.

        Returns:
            (geometry A, geometry B, robot body index, other body index, is self) per pair.
        """
        if self._pairs is None:
            inspector = self.model.diagram.scene_graph().model_inspector()
            plant = self.model.plant
            geoms = []
            for gid in inspector.GetAllGeometryIds(Role.kProximity):
                body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
                geoms.append((gid, body, self.checker.IsPartOfRobot(body)))
            pairs = []
            for i, (ga, ba, ra) in enumerate(geoms):
                for gb, bb, rb in geoms[i + 1:]:
                    if not (ra or rb) or ba.index() == bb.index():
                        continue
                    if self.checker.IsCollisionFilteredBetween(ba.index(), bb.index()):
                        continue
                    robot, other = (ba, bb) if ra else (bb, ba)
                    pairs.append((ga, gb, robot.index(), other.index(), ra and rb))
            self._pairs = pairs
        return self._pairs

    def _pairwise_clearance(self, full_q: np.ndarray, influence: float):
        """Robot clearance pair by pair, for a configuration where Drake's batch query fails.

        One signed-distance query per unfiltered geometry pair. A pair on which that query
        fails too is close to contact (the only place Drake fails): its distance is minus
        the penetration query's depth for the pair, or 0 if that finds none, which never
        overstates the clearance.
        """
        self.checker.UpdateContextPositions(self._fallback_context, full_q)
        query = self._fallback_context.GetQueryObject()
        contacts = None
        robots, others, is_self, dist = [], [], [], []
        for ga, gb, robot, other, self_pair in self._candidate_pairs():
            try:
                d = drake_query(query.ComputeSignedDistancePairClosestPoints, ga, gb).distance
            except DrakeQueryError:
                if contacts is None:
                    contacts = {frozenset((g1, g2)): depth
                                for g1, g2, *_, depth in self._contacts(full_q)}
                    query = self._fallback_context.GetQueryObject()
                depth = contacts.get(frozenset((ga, gb)))
                d = 0.0 if depth is None else -depth
            d -= self.checker.GetPaddingBetween(robot, other)
            if d <= influence:
                robots.append(int(robot))
                others.append(int(other))
                is_self.append(self_pair)
                dist.append(d)
        return (robots, np.array(others, dtype=np.int64), np.array(is_self, dtype=bool),
                np.array(dist, dtype=float))


@dataclass
class _SeparationTable:
    """The certified edge check's primitives and candidate pairs (rows of ``geom``: kind,
    size, centre, rotation; see ``separation_bounds`` in ``_ckernels.c``)."""

    geom: np.ndarray
    posed: list  # (row, geometry id) of the primitives that move
    context: object
    # the moving primitives' rows, their bodies (indices into the plant's body poses) and
    # their poses in their bodies' frames X_BG (k, 4, 4): a probe poses them from one
    # evaluation of the plant's body poses (_pose_rows)
    posed_rows: np.ndarray
    posed_bodies: list
    X_BG: np.ndarray
    plant_context: object
    body_poses: object  # the plant's body poses output port
    pairs: np.ndarray  # (P, 2) rows of geom
    body_row: np.ndarray  # (P,) the robot body of each pair
    moving: np.ndarray  # (P,) the moving obstacle of each pair, -1: none
    self_pair: np.ndarray  # (P,) robot-robot
    out: np.ndarray  # (P,) the last probe's bounds


def _pose_row(row: np.ndarray, pose) -> None:
    m = pose.GetAsMatrix34()
    row[4:7] = m[:, 3]
    row[7:16] = m[:, :3].reshape(9)


def _pose_rows(table: _SeparationTable) -> None:
    """Pose the moving primitives' rows of ``table.geom`` at its context's positions:
    X_WG = X_WB X_BG (``_ckernels.pose_rows``), the bodies' poses X_WB from one
    evaluation of the plant's body poses (Drake's kinematics, which SceneGraph's poses
    of the geometries compose the same way; the product's rounding, about 1e-16 m, is
    far inside PROBE_MARGIN). Several times cheaper than a ``GetPoseInWorld`` per
    geometry, which ``tests/test_verifier.py`` holds it to."""
    if not table.posed_bodies:
        return
    from highfive.collision import _ckernels

    poses = table.body_poses.Eval(table.plant_context)
    W = np.array([poses[b].GetAsMatrix4() for b in table.posed_bodies])
    _ckernels.pose_rows(W, table.X_BG, table.posed_rows, table.geom)


def _steps_within(distance: float, rate: float) -> int:
    """The most whole steps of ``rate`` metres within ``distance - PROBE_MARGIN`` (the
    margin, 1e-6 m, dwarfs the division's rounding)."""
    if rate <= 0.0:
        return 1 << 30
    return max(int((distance - PROBE_MARGIN) / rate), 0)


def run_starts(e: np.ndarray) -> np.ndarray:
    """(n,) bool: where a run of equal values of e (n,) starts (``np.r_[True, e[1:] !=
    e[:-1]]`` without np.r_'s microseconds; empty for an empty e)."""
    out = np.empty(len(e), dtype=bool)
    if len(e):
        out[0] = True
        np.not_equal(e[1:], e[:-1], out=out[1:])
    return out


def run_ends(e: np.ndarray) -> np.ndarray:
    """(n,) bool: where a run of equal values of e (n,) ends (``np.r_[e[1:] != e[:-1],
    True]``)."""
    out = np.empty(len(e), dtype=bool)
    if len(e):
        out[-1] = True
        np.not_equal(e[1:], e[:-1], out=out[:-1])
    return out


def edge_samples(space: ConfigurationSpace, A, B, t_a=0.0, t_b=None):
    """Interpolated points of many edges, with the scene time of each point."""
    points, edge_index = space.edges_points(A, B)
    n = len(A)
    t_a = np.broadcast_to(np.asarray(t_a, dtype=float), (n,))
    t_b = t_a if t_b is None else np.broadcast_to(np.asarray(t_b, dtype=float), (n,))
    if np.all(t_a == t_b):
        times = t_a[edge_index]
    else:
        counts = np.bincount(edge_index, minlength=n)
        starts = np.cumsum(counts) - counts
        s = (np.arange(len(points)) - starts[edge_index]) / np.maximum(counts - 1, 1)[edge_index]
        times = t_a[edge_index] + s * (t_b - t_a)[edge_index]
    return points, edge_index, times

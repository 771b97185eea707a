"""The exact ("classical") collision checker: Drake's SceneGraphCollisionChecker.

Every batch goes through Drake's batch API (``CheckConfigsCollisionFree``), which
releases the GIL and spreads the configurations over the machine's cores. Edges are
interpolated here (so the metric and S^1 wrap-around come from
:class:`highfive.space.ConfigurationSpace`) and checked coarse-to-fine in a few rounds:
an edge whose coarse points already collide is not checked further.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common import Parallelism
from pydrake.planning import RobotCollisionType, SceneGraphCollisionChecker

from highfive.collision.model import SceneModel, build_scene_model
from highfive.robot.model import BODY_NAMES
from highfive.scene.model import Scenario
from highfive.space import ConfigurationSpace

# Strides of the coarse-to-fine rounds over an edge's interpolated points.
_ROUNDS = (8, 4, 2, 1)
SINGLE_ROUND_POINTS = 16  # at most this many points: check them all in one call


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
    """

    is_static: bool

    def __init__(self, scenario: Scenario, *, edge_step: float = 0.05, threads: int | None = None,
                 scene_model: SceneModel | None = None, space: ConfigurationSpace | None = None):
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
        self._body_row = {}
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

    @property
    def stats(self) -> dict:
        return {"classical_checks": self._checks, "cache_hits": 0, "cache_size": 0,
                "classical_calls": self._calls, "classical_time_s": self._time,
                "classical_colliding": self._colliding_checks}

    def are_configs_free(self, Q, t=0.0) -> np.ndarray:
        """Exact verdicts for (n, 7) configurations at scene time(s) t; True = free."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if len(Q) == 0:
            return np.zeros(0, dtype=bool)
        full = self.model.full_positions(Q, t)
        start = time.perf_counter()
        out = np.fromiter(self.checker.CheckConfigsCollisionFree(list(full)), dtype=bool,
                          count=len(full))
        self._time += time.perf_counter() - start
        self._checks += len(Q)
        self._calls += 1
        self._colliding_checks += int(len(out) - out.sum())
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
            out = np.fromiter(self.checker.CheckConfigsCollisionFree(list(full)), dtype=bool,
                              count=len(full))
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
            last = np.r_[edge_index[1:] != edge_index[:-1], True]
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

    def is_edge_free(self, q_a, q_b, t_a: float = 0.0, t_b: float | None = None) -> bool:
        return bool(self.are_edges_free(np.asarray(q_a)[None], np.asarray(q_b)[None], t_a, t_b)[0])

    # --- richer queries ----------------------------------------------------------------

    def _set_query_positions(self, q, t):
        plant = self.model.plant
        plant_context = plant.GetMyMutableContextFromRoot(self._query_context)
        plant.SetPositions(plant_context, self.model.full_positions(q, t)[0])
        sg = self.model.diagram.scene_graph()
        sg_context = sg.GetMyContextFromRoot(self._query_context)
        return sg.get_query_output_port().Eval(sg_context)

    def witnesses(self, q, t: float = 0.0) -> list[Witness]:
        """Every robot contact at q (robot-obstacle and self), deepest first."""
        query = self._set_query_positions(q, t)
        inspector = query.inspector()
        plant = self.model.plant
        out = []
        for pen in query.ComputePointPairPenetration():
            names = []
            for gid in (pen.id_A, pen.id_B):
                body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
                names.append((body, self.model.geometry_names.get(gid, "?")))
            robot_sides = [int(b.index()) in self._body_row for b, _ in names]
            if not any(robot_sides):
                continue
            # p_WCa: point of A deepest in B; p_WCb: point of B deepest in A
            i = 0 if robot_sides[0] else 1
            body = names[i][0].name()
            other_body, other_name = names[1 - i]
            obstacle = f"self:{other_body.name()}" if robot_sides[1 - i] else other_name
            p_robot = np.asarray(pen.p_WCa if i == 0 else pen.p_WCb)
            p_obst = np.asarray(pen.p_WCb if i == 0 else pen.p_WCa)
            out.append(Witness(body, obstacle, p_robot, p_obst, float(pen.depth)))
        out.sort(key=lambda w: -w.depth)
        return out

    def colliding_bodies(self, q, t: float = 0.0) -> np.ndarray:
        """(6,) bool: which robot bodies (BODY_NAMES order) collide at q."""
        full = self.model.full_positions(q, t)[0]
        kinds = self.checker.ClassifyBodyCollisions(full)
        out = np.zeros(len(BODY_NAMES), dtype=bool)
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
            c = self.checker.CalcRobotClearance(qf, influence)
            if c.size() == 0:
                continue
            rows = np.array([self._body_row[int(i)] for i in c.robot_indices()])
            d = np.asarray(c.distances())
            kinds = c.collision_types()
            is_self = np.array([k == RobotCollisionType.kSelfCollision for k in kinds])
            others = np.array([int(i) for i in c.other_indices()])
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

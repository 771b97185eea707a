"""The cached checker: the learned C-obstacle (and free-space certificates) in front of
Drake's exact check.

Every batch is answered in one vectorised pass over the cache first: configurations in
a known obstacle region are "in collision", configurations covered by a free-space
certificate are "free" (``free_space=True``); only the rest go to Drake's batch check,
and what that finds is learned: each collision's witnesses become obstacle regions, and
clearance queries at uncovered points of free edges become certificates.
"""

from __future__ import annotations

import time

import numpy as np

from highfive.collision.cache import CSpaceCache, cache_key
from highfive.collision.classical import ClassicalChecker, edge_samples
from highfive.collision.regions import build_regions
from highfive.robot.model import BODY_NAMES
from highfive.scene.geometry import export, resolve
from highfive.scene.model import Scenario

MODES = ("certified", "seed")


class CachedChecker:
    """Collision checker with a learned cache of configuration space (the checker protocol).

    Args:
        scenario: the scene.
        mode: ``certified`` (default; every region provably in collision, see
            :mod:`highfive.collision.regions`) or ``seed`` (the seed report's linearised
            regions, not sound; kept for the comparison).
        free_space: also learn and use free-space certificates (the ``cached-free``
            checker; see :mod:`highfive.collision.cache`).
        classical: the exact checker to fall back on (built when None).
        influence: clearance queries look this far, metres (caps certificate size).
        certificate_source: ``padding`` (default: probes are batch checks with every robot
            pair padded by ``padding`` metres; a clear probe is a certificate with that
            clearance for every body) or ``clearance`` (per-body clearance queries, larger
            certificates, but one Python-level Drake call per probe).
        advance_stride: in free-space mode, every this many uncovered points of an edge
            get a clearance query (a certificate) before the remaining ones are checked.
        solver: ``numpy`` (exact closed form) or ``cvxpy`` (Clarabel) for the stroke LP.
        max_regions, max_certificates: cache caps (eviction: fewest hits, then oldest).
    """

    def __init__(self, scenario: Scenario, mode: str = "certified", *, free_space: bool = False,
                 classical: ClassicalChecker | None = None, edge_step: float = 0.05,
                 influence: float = 0.25, advance_stride: int = 4, solver: str = "numpy",
                 certificate_source: str = "padding", padding: float = 0.12,
                 max_regions: int = 20000, max_certificates: int = 20000,
                 learn: bool = True):
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r} (known: {', '.join(MODES)})")
        self.scenario = scenario
        self.mode = mode
        self.free_space = free_space
        self.exact = classical or ClassicalChecker(scenario, edge_step=edge_step)
        self.space = self.exact.space
        self.model = self.exact.model
        self.is_static = self.exact.is_static
        self.influence = influence
        self.advance_stride = advance_stride
        self.solver = solver
        self.learn = learn
        if certificate_source not in ("padding", "clearance"):
            raise ValueError(f"unknown certificate_source {certificate_source!r}")
        self.certificate_source = certificate_source
        self.padding = padding
        self.primitives = {p.name: p for p in resolve(scenario)}
        moving = [p.name for p in self.model.moving]
        self.cache = CSpaceCache(self.space.lower, self.space.upper, moving=moving,
                                 position=self._obstacle_position, max_regions=max_regions,
                                 max_certificates=max_certificates)
        self.key = cache_key(export(scenario))
        self.reset_stats()

    def _obstacle_position(self, name, t):
        return self.primitives[name].position_at(t)

    # --- stats -------------------------------------------------------------------------

    def reset_stats(self) -> None:
        self.exact.reset_stats()
        self._hits = 0
        self._free_hits = 0
        self._queries = 0
        self._build_time = 0.0
        self._regions_built = 0
        self._witnesses = 0
        self._clearance_queries = 0
        self._hits_by_body = np.zeros(len(BODY_NAMES), np.int64)
        self._cache_time = 0.0

    @property
    def stats(self) -> dict:
        ex = self.exact.stats
        return {
            "classical_checks": ex["classical_checks"],
            "cache_hits": self._hits + self._free_hits,
            "cache_collision_hits": self._hits,
            "cache_free_hits": self._free_hits,
            "cache_size": self.cache.num_regions + self.cache.num_certificates,
            "regions": self.cache.num_regions,
            "certificates": self.cache.num_certificates,
            "queries": self._queries,
            "region_build_time_s": self._build_time,
            "regions_built": self._regions_built,
            "clearance_queries": self._clearance_queries,
            "classical_time_s": ex["classical_time_s"],
            "cache_time_s": self._cache_time,
            "hits_by_body": dict(zip(BODY_NAMES, self._hits_by_body.tolist(), strict=True)),
        }

    # --- learning ----------------------------------------------------------------------

    def learn_collisions(self, Q, t=0.0) -> int:
        """Turn exact collisions at configurations Q into regions; returns regions added."""
        Q = np.atleast_2d(Q)
        tt = np.broadcast_to(np.asarray(t, dtype=float), (len(Q),))
        start = time.perf_counter()
        added = 0
        for q, ti in zip(Q, tt, strict=True):
            seen = set()
            for w in self.exact.witnesses(q, float(ti)):
                self._witnesses += 1
                if w.obstacle.startswith("self:") or (w.body, w.obstacle) in seen:
                    continue
                seen.add((w.body, w.obstacle))
                prim = self.primitives.get(w.obstacle)
                if prim is None:
                    continue
                pos = prim.position_at(float(ti)) if prim.moving else None
                k = BODY_NAMES.index(w.body)
                for region in build_regions(k, w.body, prim, q, mode=self.mode, position=pos,
                                            solver=self.solver):
                    added += self.cache.add_region(region, ref=pos) >= 0
        self._build_time += time.perf_counter() - start
        self._regions_built += added
        return added

    def learn_free(self, Q, t=0.0) -> np.ndarray:
        """Clearance queries at Q: certificates where free; returns the free mask."""
        Q = np.atleast_2d(Q)
        tt = np.broadcast_to(np.asarray(t, dtype=float), (len(Q),))
        env, self_, moving = self.exact.clearance(Q, tt, influence=self.influence,
                                                  per_moving=True)
        self._clearance_queries += len(Q)
        d = np.minimum(env, self_)
        free = np.all(d > 0, axis=1)
        if moving is not None:
            free &= np.all(moving > 0, axis=(1, 2))
        idx = np.flatnonzero(free)
        self.cache.add_certificates(Q[idx], d[idx], t0=tt[idx],
                                    d_moving=None if moving is None else moving[idx])
        return free

    def learn_clear(self, Q, t=0.0) -> np.ndarray:
        """Padded exact checks at Q: certificates of clearance ``padding`` where clear.

        Returns the clear mask (clear implies free; not clear says nothing).
        """
        Q = np.atleast_2d(Q)
        tt = np.broadcast_to(np.asarray(t, dtype=float), (len(Q),))
        clear = self.exact.are_configs_clear(Q, tt, padding=self.padding)
        self._clearance_queries += len(Q)
        idx = np.flatnonzero(clear)
        if len(idx):
            M = len(self.model.moving)
            d = np.full((len(idx), len(BODY_NAMES)), self.padding)
            dm = np.full((len(idx), M, len(BODY_NAMES)), self.padding) if M else None
            self.cache.add_certificates(Q[idx], d, t0=tt[idx], d_moving=dm)
        return clear

    # --- the checker protocol ----------------------------------------------------------

    def _lookup(self, Q, t):
        """(known_collision, known_free) masks from the cache."""
        start = time.perf_counter()
        hit, which = self.cache.contains(Q, t, return_region=True)
        if hit.any():
            np.add.at(self._hits_by_body, self.cache.regions["body"][which[hit]], 1)
        free = np.zeros(len(Q), bool)
        if self.free_space and (~hit).any():
            rest = np.flatnonzero(~hit)
            tt = np.broadcast_to(np.asarray(t, dtype=float), (len(Q),))[rest]
            free[rest] = self.cache.certified_free(Q[rest], tt)
        self._cache_time += time.perf_counter() - start
        return hit, free

    def are_configs_free(self, Q, t=0.0) -> np.ndarray:
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        n = len(Q)
        self._queries += n
        hit, free = self._lookup(Q, t)
        self._hits += int(hit.sum())
        self._free_hits += int(free.sum())
        out = free.copy()
        rest = np.flatnonzero(~hit & ~free)
        if len(rest):
            tt = np.broadcast_to(np.asarray(t, dtype=float), (n,))[rest]
            ok = self.exact.are_configs_free(Q[rest], tt)
            out[rest] = ok
            if self.learn and (~ok).any():
                self.learn_collisions(Q[rest[~ok]], tt[~ok])
        return out

    def is_config_free(self, q, t: float = 0.0) -> bool:
        return bool(self.are_configs_free(np.asarray(q, float)[None], t)[0])

    def are_edges_free(self, A, B, t_a=0.0, t_b=None) -> np.ndarray:
        A = np.atleast_2d(np.asarray(A, dtype=float))
        B = np.atleast_2d(np.asarray(B, dtype=float))
        points, edge_index, times = edge_samples(self.space, A, B, t_a, t_b)
        return self._check_points(points, edge_index, times, len(A))

    def _check_points(self, points, edge_index, times, num_edges) -> np.ndarray:
        """Decide edges from their interpolated points: cache first, Drake for the rest.

        Free side (``free_space``): every ``TRACK_STRIDE``-th point of an edge gets a full
        index lookup; the points in between are tested only against the certificates
        found for their two neighbouring looked-up points (consecutive points are one
        edge step apart, so they usually share a certificate). Obstacle side: the
        points not certified free are looked up in the obstacle regions; one hit
        decides its edge. The undecided points of undecided edges go to conservative
        advancement (clearance queries that become certificates, free-space mode) and
        then to the exact coarse-to-fine check; what it finds is learned.
        """
        m = len(points)
        self._queries += m
        free = np.ones(num_edges, dtype=bool)
        known_free = np.zeros(m, dtype=bool)
        start = time.perf_counter()
        if self.free_space and self.cache.num_certificates:
            known_free = self._track_certificates(points, edge_index, times)
        rest = np.flatnonzero(~known_free)
        if len(rest) and self.cache.num_regions:
            hit, which = self.cache.contains(points[rest], times[rest], return_region=True)
            if hit.any():
                self._hits += int(hit.sum())
                np.add.at(self._hits_by_body, self.cache.regions["body"][which[hit]], 1)
                free[np.unique(edge_index[rest[hit]])] = False
        self._cache_time += time.perf_counter() - start
        undecided = free[edge_index] & ~known_free
        if self.free_space and self.learn and undecided.any():
            # conservative advancement: clearance queries at every stride-th uncovered point
            idx = np.flatnonzero(undecided)
            first = np.r_[True, edge_index[idx][1:] != edge_index[idx][:-1]]
            group_start = np.flatnonzero(first)
            local = np.arange(len(idx)) - np.repeat(group_start, np.diff(np.r_[group_start,
                                                                               len(idx)]))
            probe = idx[local % self.advance_stride == 0]
            if self.certificate_source == "padding":
                ok = self.learn_clear(points[probe], times[probe])
            else:
                ok = self.learn_free(points[probe], times[probe])
                bad = probe[~ok]
                if len(bad):
                    free[np.unique(edge_index[bad])] = False
                    self.learn_collisions(points[bad], times[bad])
            known_free[probe[ok]] = True
            rest = np.flatnonzero(free[edge_index] & ~known_free)
            if len(rest):
                start = time.perf_counter()
                known_free[rest] = self._track_certificates(points[rest], edge_index[rest],
                                                            times[rest])
                self._cache_time += time.perf_counter() - start
        self._free_hits += int((known_free & free[edge_index]).sum())
        skip = known_free | ~free[edge_index]
        if (~skip).any():
            ok_edges, collided = self.exact.check_edge_points(
                points, edge_index, times, num_edges, skip=skip, return_collisions=True)
            free &= ok_edges
            if self.learn and len(collided):
                self.learn_collisions(points[collided], times[collided])
        return free

    TRACK_STRIDE = 6

    def _track_certificates(self, points, edge_index, times) -> np.ndarray:
        """Certified-free mask of edge points (see :meth:`_check_points`)."""
        m = len(points)
        if m == 0:
            return np.zeros(0, dtype=bool)
        first = np.r_[True, edge_index[1:] != edge_index[:-1]]
        last = np.r_[edge_index[1:] != edge_index[:-1], True]
        group_start = np.flatnonzero(first)
        local = np.arange(m) - np.repeat(group_start, np.diff(np.r_[group_start, m]))
        probe = (local % self.TRACK_STRIDE == 0) | last
        pidx = np.flatnonzero(probe)
        free = np.zeros(m, dtype=bool)
        pfree, best = self.cache.certified_free(points[pidx], times[pidx],
                                                return_certificate=True)
        free[pidx] = pfree
        # the looked-up point before and after each point, within its edge
        prev_probe = np.maximum.accumulate(np.where(probe, np.arange(m), -1))
        next_probe = np.minimum.accumulate(np.where(probe, np.arange(m), m)[::-1])[::-1]
        cert_of = np.full(m, -1, dtype=np.int64)
        cert_of[pidx] = best
        inner = np.flatnonzero(~probe)
        if len(inner):
            before = cert_of[prev_probe[inner]]
            ok = self.cache.in_certificate(points[inner], before, times[inner])
            after = cert_of[next_probe[inner]]
            todo = ~ok & (after >= 0) & (after != before)
            if todo.any():
                ok[todo] = self.cache.in_certificate(points[inner[todo]], after[todo],
                                                     times[inner[todo]])
            free[inner] = ok
        return free

    def is_edge_free(self, q_a, q_b, t_a: float = 0.0, t_b: float | None = None) -> bool:
        return bool(self.are_edges_free(np.asarray(q_a)[None], np.asarray(q_b)[None], t_a,
                                        t_b)[0])

    # --- shrunk sampling ---------------------------------------------------------------

    def sample_free_space(self, rng: np.random.Generator, n: int | None = None, *,
                          t: float = 0.0, max_rounds: int = 50) -> np.ndarray:
        """Uniform samples from S = C minus the known obstacle regions (rejection).

        Never returns a configuration inside a known region. Shape (7,) if n is None.
        """
        want = 1 if n is None else n
        out = []
        got = 0
        for _ in range(max_rounds):
            batch = self.space.sample(rng, max(2 * (want - got), 8))
            keep = batch[~self.cache.contains(batch, t)]
            out.append(keep)
            got += len(keep)
            if got >= want:
                break
        samples = np.concatenate(out)[:want] if out else np.zeros((0, 7))
        if len(samples) < want:
            raise RuntimeError("known regions cover (almost) the whole space")
        return samples[0] if n is None else samples

    # --- persistence -------------------------------------------------------------------

    def save(self, path) -> None:
        self.cache.save(path, self.key)

    def load(self, path) -> None:
        self.cache.load(path, self.key)

"""The cached checker: the learned C-obstacle (and free-space certificates) in front of
Drake's exact check.

Every batch is answered in one vectorised pass over the cache first: configurations in
a known obstacle region are "in collision", configurations covered by a free-space
certificate are "free" (``free_space=True``); only the rest go to Drake's batch check,
and what that finds is learned: each collision's witnesses become obstacle regions, and
clearance queries at uncovered points of free edges become certificates.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from highfive.collision.bounds import ClearanceBound
from highfive.collision.cache import CERT_MARGIN, CSpaceCache, cache_key, per_row
from highfive.collision.classical import ClassicalChecker, edge_samples, run_starts
from highfive.collision.protocol import CheckerStats
from highfive.collision.regions import DEPTH_SHARE, build_regions, compiled_builder
from highfive.robot.model import BODY_NAMES
from highfive.scene.geometry import export, resolve
from highfive.scene.model import Scenario

MODES = ("certified", "seed")
CERTIFICATE_SOURCES = ("bound", "padding", "clearance")


class ProofRows(NamedTuple):
    """The builder's input rows of the bound's obstacles (static, then moving), for
    :meth:`CachedChecker.prove_collisions`: ``cregions.obstacle_rows`` and the names."""

    kind: np.ndarray  # (K + M,) int64, -1: no region polytope
    size: np.ndarray  # (K + M, 3)
    rpy: np.ndarray  # (K + M, 3)
    pos: np.ndarray  # (K + M, 3) nominal centres (a moving obstacle's is replaced)
    names: list[str]
    valid: np.ndarray  # (K + M,) bool, kind >= 0 (the candidates' filter)


@dataclass
class FreeSide:
    """What the free side of an edge check decided (:meth:`CachedChecker._free_side`).

    Attributes:
        free: (E,) edges not yet known to collide.
        known_free: (m,) points certified free.
        end_free: (m,) points certified by their edge's end certificates (or the index).
        is_probe: (m,) points that got a clearance probe.
        probe: (P,) the probes' point indices; ids: (P,) their certificates (-1: none).
    """

    free: np.ndarray
    known_free: np.ndarray
    end_free: np.ndarray
    is_probe: np.ndarray
    probe: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    ids: np.ndarray | None = None
SOLVERS = ("numpy", "cvxpy")


@dataclass(frozen=True)
class CacheOptions:
    """Tunables of :class:`CachedChecker`, validated once.

    Attributes:
        mode: ``certified`` (default; every region provably in collision, see
            :mod:`highfive.collision.regions`) or ``seed`` (the seed report's linearised
            regions, not sound; kept for the comparison).
        free_space: also learn and use free-space certificates (the ``cached-free``
            checker; see :mod:`highfive.collision.cache`).
        influence: Drake clearance queries look this far, metres (caps certificate size).
        certificate_source: where probes get their clearance: ``bound`` (default: the
            vectorised capsule lower bounds of :mod:`highfive.collision.bounds`, no Drake
            call; a probe whose bound exceeds ``CERT_MARGIN`` for every pair is free and
            becomes a certificate), ``clearance`` (Drake's per-body clearance, one
            Python-level call per probe, with the same margin; a probe deeper than the
            margin in contact rejects its edge) or ``padding`` (batch checks with every
            robot pair padded by ``padding`` metres; a clear probe certifies that
            clearance for every body). Only ``bound`` is sound: the other two trust
            Drake's distances, which can overstate (12.5 mm seen; docs/design.md, "The
            verifier's edges by certified bounds").
        padding: the padded check's clearance, metres.
        bound_influence: distance cap of the analytic bounds, metres.
        advance_stride: in free-space mode, every this many uncovered points of an edge
            get a clearance probe (a certificate) before the remaining ones are checked
            exactly (0: no probes); in the compiled pass with ``LEAP``, the first leap
            (later ones go as far as the previous probe's certificate reached).
        edge_certificates: certify each edge's two ends once (tree nodes and the new
            sample; remembered by configuration) and test the edge's points against
            those two certificates only.
        track_index: also look uncovered edge points up in the certificate index.
        solver: ``numpy`` (exact closed form) or ``cvxpy`` (Clarabel) for the stroke LP.
        max_regions: region cap (eviction: fewest hits, then oldest).
        max_certificates: certificate cap (likewise).
        learn: learn from exact answers at start (:meth:`CachedChecker.set_learning`).
    """

    mode: str = "certified"
    free_space: bool = False
    influence: float = 0.25
    certificate_source: str = "bound"
    padding: float = 0.12
    bound_influence: float = 1.0
    advance_stride: int = 5
    edge_certificates: bool = True
    track_index: bool = False
    solver: str = "numpy"
    max_regions: int = 20000
    max_certificates: int = 100000
    learn: bool = True

    def __post_init__(self) -> None:
        def bad(field_name, value, known=None):
            more = f" (known: {', '.join(known)})" if known else ""
            raise ValueError(f"CacheOptions.{field_name}: {value!r} is not valid{more}")

        if self.mode not in MODES:
            bad("mode", self.mode, MODES)
        if self.certificate_source not in CERTIFICATE_SOURCES:
            bad("certificate_source", self.certificate_source, CERTIFICATE_SOURCES)
        if self.solver not in SOLVERS:
            bad("solver", self.solver, SOLVERS)
        for name in ("influence", "padding", "bound_influence"):
            if not getattr(self, name) > 0:
                bad(name, getattr(self, name))
        if self.advance_stride < 0:
            bad("advance_stride", self.advance_stride)
        for name in ("max_regions", "max_certificates"):
            if getattr(self, name) < 1:
                bad(name, getattr(self, name))


# collision_candidates' answer when there are none (empty arrays: nothing to write into)
def _read_only(*arrays) -> tuple:
    for a in arrays:
        a.flags.writeable = False
    return arrays


_NO_CANDIDATES = _read_only(np.zeros(0, np.int64), np.zeros(0, np.int64),
                            np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0))


def layout_export(scene: dict) -> dict:
    """The scene (:func:`highfive.scene.geometry.export`) without what a learned cache
    does not depend on: the moving obstacles' positions and motions (their names, shapes,
    sizes and orientations stay), the missions and the robot's start."""
    obstacles = [{k: v for k, v in o.items() if k not in ("position", "motion")}
                 if o.get("motion") else o for o in scene["obstacles"]]
    return {"robot_urdf": scene["robot_urdf"], "workspace": scene["workspace"],
            "obstacles": obstacles}


def end_runs(ok: np.ndarray, edge_index: np.ndarray, num_edges: int):
    """(prefix, suffix) (m,) bool: per edge, its points before the first one not ``ok``,
    and its points after the last one not ``ok`` (every point when all are).

    ``edge_index`` (m,) is non-decreasing and every edge has a point."""
    m = len(ok)
    pos = np.arange(m)
    starts = np.searchsorted(edge_index, np.arange(num_edges))
    first_bad = np.minimum.reduceat(np.where(ok, m, pos), starts)
    last_bad = np.maximum.reduceat(np.where(ok, -1, pos), starts)
    return pos < first_bad[edge_index], pos > last_bad[edge_index]


class CachedChecker:
    """Collision checker with a learned cache of configuration space (the checker contract).

    Args:
        scenario: the scene.
        options: the tunables (:class:`CacheOptions`; defaults when None).
        exact: the exact checker to fall back on, whose scene model and space the cache
            shares (built at the default edge step when None).
        overrides: fields of :class:`CacheOptions` to change (``CachedChecker(scenario,
            free_space=True)`` is ``CachedChecker(scenario, CacheOptions(free_space=True))``).
    """

    def __init__(self, scenario: Scenario, options: CacheOptions | None = None, *,
                 exact: ClassicalChecker | None = None, **overrides):
        options = options or CacheOptions()
        if overrides:
            options = dataclasses.replace(options, **overrides)
        self.options = options
        self.scenario = scenario
        self.mode = options.mode
        self.free_space = options.free_space
        self._exact = exact or ClassicalChecker(scenario)
        self.space = self._exact.space
        self.model = self._exact.model
        self.is_static = self._exact.is_static
        self.influence = options.influence
        self.advance_stride = options.advance_stride
        self.edge_certificates = options.edge_certificates
        self.track_index = options.track_index
        self.solver = options.solver
        self.learn = options.learn
        self.certificate_source = options.certificate_source
        self.padding = options.padding
        self.primitives = {p.name: p for p in resolve(scenario)}
        moving = [p.name for p in self.model.moving]
        self.robot_pairs = self._robot_pairs()
        self.cache = CSpaceCache(self.space.lower, self.space.upper, moving=moving,
                                 position=self._obstacle_position,
                                 max_regions=options.max_regions,
                                 max_certificates=options.max_certificates,
                                 robot_pairs=self.robot_pairs)
        self.bound = ClearanceBound(list(self.primitives.values()), self.robot_pairs,
                                    influence=options.bound_influence)
        settings = dict(mode=options.mode, certificate_source=options.certificate_source,
                        edge_step=self.space.edge_step, influence=options.influence,
                        bound_influence=options.bound_influence, padding=options.padding)
        scene = export(scenario)
        self.key = cache_key(scene, **settings)
        # what a cache handed to adopt_cache must have been learned under: the key with
        # the moving obstacles' trajectories left out (layout_export)
        self.cache.layout = cache_key(layout_export(scene), **settings)
        self._node_cert = None  # _ckernels.node_map of the edge ends' ids, made on first use
        self._node_epoch = 0
        self._edge_scene = None  # the fused edge pass's constant arrays (_pass_scene)
        self._proof_rows = None  # prove_collisions' obstacle rows, built on first use
        # collision_candidates' constant arguments (per edge-pass scene) and outputs
        self._candidate_call = None
        self._candidate_out = (np.empty((3, 0), np.int64), np.empty(0))
        # the compiled kernels every check uses (ckernels with the edge pass's scene, read
        # once per checker: 0.4 ms on arch; cregions for the proofs), loaded when the
        # checker is built rather than inside its first check (the first plan's share)
        from highfive.collision import cregions  # noqa: F401

        self._pass_scene()
        self.reset_stats()

    @property
    def exact(self) -> ClassicalChecker:
        """The exact checker behind the cache (its fallback; shares the scene model)."""
        return self._exact

    @property
    def preferred_parent_batch(self) -> int:
        """The planner's candidate parents per call (``EdgeChecker``): 4 for the two-sided
        cache, whose edges cost little beside a call's fixed cost; 2, as the exact
        checker, for the obstacle-only caches, which hand Drake every edge no region
        decides (`python experiments/variants.py parent-batch arch|rooms`: `cached` 0.98
        and 5.37 s at 2 against 1.38 and 6.71 s at 4, `cached-free` 1.12 s at 4 against
        1.22 s at 2 on rooms, within 0.02 s on arch)."""
        return 4 if self.free_space else 2

    @property
    def preferred_later_batch(self) -> int:
        """The candidate parents of each further call, once the first batch collided
        (``EdgeChecker``): all of them (0) for the two-sided cache, whose edges cost
        little beside a call, the parent batch for the obstacle-only caches
        (`python experiments/variants.py later-batch S`)."""
        return 0 if self.free_space else self.preferred_parent_batch

    def set_learning(self, enabled: bool) -> None:
        """Learn from exact answers (True) or keep the cache frozen (False)."""
        self.learn = bool(enabled)

    def adopt_cache(self, cache: CSpaceCache) -> None:
        """Continue with another checker's learned cache, under this checker's obstacle
        trajectories (a replan under a newer prediction of the same scene layout).

        Sound because nothing in the cache depends on a trajectory: a moving obstacle's
        regions and certificates keep the obstacle's position where they were learned
        (regions are transported to it, certificates lose the distance it has moved), so
        they hold for any trajectory of the same obstacle with the same shape. Everything
        else must be the same: refused (ValueError, one line) when the cache was made for
        other moving obstacles, robot pairs or bounds of the space, or under another
        layout (:attr:`CSpaceCache.layout`: the robot, the static obstacles, the moving
        obstacles' shapes and orientations, the collision code and the settings of
        :attr:`key`; a cache learned in another scene would claim its collisions and
        free space here).
        """
        mine = self.cache
        for what, a, b in (("moving obstacles", list(cache.moving), list(mine.moving)),
                           ("robot pairs", cache.robot_pairs, mine.robot_pairs),
                           ("space bounds", cache.lower.tolist() + cache.upper.tolist(),
                            mine.lower.tolist() + mine.upper.tolist())):
            if a != b:
                raise ValueError(f"adopt_cache: the cache has {what} {a}, this checker {b}")
        theirs, ours = getattr(cache, "layout", None), mine.layout
        if theirs is None:
            raise ValueError("adopt_cache: the cache has no layout (not made by a "
                             "CachedChecker); this checker's scene cannot be checked")
        for k in ours:
            if theirs.get(k) != ours[k]:
                raise ValueError(f"adopt_cache: the cache was learned under another {k} "
                                 f"({theirs.get(k)!r}, this checker {ours[k]!r})")
        cache.position = self._obstacle_position
        self.cache = cache
        self._node_cert = None
        self._node_epoch = cache.cert_epoch
        self._edge_scene = None

    def region_bodies(self, region_ids) -> np.ndarray:
        """BODY_NAMES index of the colliding body of each region id (-1 for ids < 0)."""
        ids = np.asarray(region_ids, dtype=np.int64)
        out = np.full(ids.shape, -1, dtype=np.int64)
        ok = ids >= 0
        out[ok] = self.cache.regions["body"][ids[ok]]
        return out

    def _robot_pairs(self) -> list[tuple[int, int]]:
        """Robot body pairs (a < b, BODY_NAMES indices) the exact checker tests."""
        plant = self.model.plant
        index = {n: plant.GetBodyByName(n, self.model.robot_instance).index()
                 for n in BODY_NAMES}
        return [(a, b) for a in range(len(BODY_NAMES)) for b in range(a + 1, len(BODY_NAMES))
                if not self.exact.checker.IsCollisionFilteredBetween(index[BODY_NAMES[a]],
                                                                     index[BODY_NAMES[b]])]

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
        self._proofs = 0
        self._clearance_queries = 0
        self._bound_queries = 0
        self._bound_time = 0.0
        self._hits_by_body = np.zeros(len(BODY_NAMES), np.int64)
        self._cache_time = 0.0

    @property
    def stats(self) -> CheckerStats:
        ex = self.exact.stats
        return CheckerStats(
            classical_checks=ex.classical_checks,
            classical_calls=ex.classical_calls,
            classical_time_s=ex.classical_time_s,
            classical_colliding=ex.classical_colliding,
            classical_fallbacks=ex.classical_fallbacks,
            cache_hits=self._hits + self._free_hits,
            cache_collision_hits=self._hits,
            cache_free_hits=self._free_hits,
            collision_proofs=self._proofs,
            cache_size=self.cache.num_regions + self.cache.num_certificates,
            regions=self.cache.num_regions,
            certificates=self.cache.num_certificates,
            queries=self._queries,
            region_build_time_s=self._build_time,
            regions_built=self._regions_built,
            clearance_queries=self._clearance_queries,
            bound_queries=self._bound_queries,
            bound_time_s=self._bound_time,
            cache_time_s=self._cache_time,
            hits_by_body=dict(zip(BODY_NAMES, self._hits_by_body.tolist(), strict=True)),
        )

    # --- learning ----------------------------------------------------------------------

    def learn_collisions(self, Q, t=0.0) -> int:
        """Turn exact collisions at configurations Q into regions; returns regions added.

        The witnesses of every configuration are found first; their regions are then
        built in one call of the compiled builder (:func:`cregions.build_arrays`) and
        added to the cache in one batch (:meth:`CSpaceCache.add_region_arrays`), or,
        without the compiled builder (or with the cvxpy solver), built one by one in
        Python and added with :meth:`CSpaceCache.add_regions`: the same regions, rows
        and index either way.
        """
        Q = np.atleast_2d(Q)
        tt = per_row(t, len(Q))
        start = time.perf_counter()
        found, refs = [], []  # (body, primitive, q, position) per witness
        primitives = self.primitives
        for q, ti in zip(Q, tt.tolist(), strict=True):
            seen = set()
            # the deepest contact(s) only: measured on rooms, regions from further
            # witnesses of the same configuration avoided no exact check but cost their
            # build time
            for w in self.exact.witnesses(q, ti, limit=self.WITNESSES_PER_COLLISION):
                self._witnesses += 1
                if w.obstacle.startswith("self:") or (w.body, w.obstacle) in seen:
                    continue
                seen.add((w.body, w.obstacle))
                prim = primitives.get(w.obstacle)
                if prim is None:
                    continue
                pos = prim.position_at(ti) if prim.moving else None
                found.append((BODY_NAMES.index(w.body), prim, q, pos))
                refs.append(pos)
        if self.solver == "numpy" and found and compiled_builder() is not None:
            from highfive.collision.cregions import build_arrays

            arrays, body = build_arrays(found, mode=self.mode, depth_share=DEPTH_SHARE)
            added = self.cache.add_region_arrays(arrays, body, [p.name for _, p, _, _ in found],
                                                 refs)
        else:
            new_regions, region_refs = [], []
            for (k, prim, q, pos), ref in zip(found, refs, strict=True):
                for region in build_regions(k, BODY_NAMES[k], prim, q, mode=self.mode,
                                            position=pos, solver=self.solver):
                    new_regions.append(region)
                    region_refs.append(ref)
            added = self.cache.add_regions(new_regions, region_refs)
        self._build_time += time.perf_counter() - start
        self._regions_built += added
        return added

    def collision_candidates(self, Q, t=0.0, *, static_only: bool = False):
        """The (configuration, body, obstacle) pairs that may be in contact at Q (scene
        times t): those whose capsule bound (``ckernels.pair_bounds``, a lower bound on
        the distance from the body's capsule, which contains the body) is not positive,
        obstacles without a region polytope left out; per configuration, smallest bound
        first. ``static_only``: the static obstacles' pairs only (those of the moving ones
        left out; t is not used).

        Returns:
            (qi, bi, ki, where, d): row of Q, body (BODY_NAMES index), obstacle (index into
            the static then the moving primitives of ``bound``), the obstacle's centre
            (m, 3) at the row's time, and the bound (metres, not positive).
        """
        Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
        n = len(Q)
        scene = self._pass_scene()
        made = self._candidate_call
        if made is None or made[0] is not scene:
            made = self._candidate_call = self._make_candidate_call(scene)
        _, call, head, tail, pos, _ = made
        moving, K = self.bound.moving, len(scene.static[0])
        if static_only and moving:
            head, tail = made[5]
            moving = ()
        M = len(moving)
        at = np.empty((n, M, 3))
        if moving:
            tt = per_row(t, n)
            for m, prim in enumerate(moving):
                at[:, m] = np.atleast_2d(prim.position_at(tt)).reshape(n, 3)
        room = n * len(BODY_NAMES) * (K + M)
        ints, d = self._candidate_out
        if ints.shape[1] < room:
            # the outputs are kept for small batches (the planner's single configurations,
            # the residue's few points), made per call for larger ones
            ints, d = np.empty((3, room), np.int64), np.empty(room)
            if n <= self.CANDIDATE_KEEP:
                self._candidate_out = (ints, d)
        count = call(Q, *head, at, *tail, ints[0, :room], ints[1, :room], ints[2, :room],
                     d[:room])
        if count == 0:  # the planner's new configurations, mostly: nothing to copy
            return _NO_CANDIDATES
        qi, bi, ki = ints[0, :count].copy(), ints[1, :count].copy(), ints[2, :count].copy()
        where = pos[ki]
        if moving:
            mov = np.flatnonzero(ki >= K)
            where[mov] = at[qi[mov], ki[mov] - K]
        return qi, bi, ki, where, d[:count].copy()

    # collision_candidates keeps its outputs for batches of up to this many configurations
    CANDIDATE_KEEP = 64

    def _make_candidate_call(self, scene) -> tuple:
        """What :meth:`collision_candidates` hands ``_ckernels.candidates`` on every call,
        gathered once per edge-pass scene: (scene, the function, the arguments before the
        moving obstacles' centres, those after them up to the outputs, the obstacles'
        positions, and the two argument groups with no moving obstacle, for
        ``static_only``)."""
        from highfive.collision import _ckernels as ck
        from highfive.collision.bounds import CAPSULE_RADIUS, compiled_dh

        rows = self._obstacle_rows()
        kinds, centers, rot, sizes, ext = scene.static
        mkinds, mrot, msize, mext = scene.moving
        head = (*compiled_dh(), CAPSULE_RADIUS, kinds, centers, rot, sizes, ext, mkinds)
        K = len(kinds)
        static = ((*head[:-1], mkinds[:0]), (mrot[:0], msize[:0], mext[:0], rows.valid[:K]))
        return scene, ck.candidates, head, (mrot, msize, mext, rows.valid), rows.pos, static

    def _obstacle_rows(self) -> ProofRows:
        """:class:`ProofRows` of the bound's obstacles, made once."""
        if self._proof_rows is None:
            from highfive.collision import cregions

            prims = self.bound.static + self.bound.moving
            kind, size, rpy, pos = cregions.obstacle_rows(prims)
            self._proof_rows = ProofRows(kind, size, rpy, pos, [p.name for p in prims],
                                         np.ascontiguousarray(kind >= 0))
        return self._proof_rows

    @property
    def proves(self) -> bool:
        """Whether :meth:`prove_collisions` can prove anything: ``PROVE`` on, ``certified``
        mode (the ``seed`` regions are not sound), the numpy solver and the compiled
        builder loaded (the regions it builds are the proofs). Where it cannot, the
        checker asks Drake's collisions for witnesses as it did without proofs."""
        return (self.PROVE and self.mode == "certified" and self.solver == "numpy"
                and compiled_builder() is not None)

    def prove_collisions(self, Q, t=0.0, *, static_only: bool = False
                         ) -> tuple[np.ndarray, int]:
        """Configurations proved in collision without Drake, and (when learning) their
        regions kept.

        A configuration q is proved in collision when a certified region built at q
        itself contains q: a region claims only collisions (:mod:`regions`), whatever
        its witness. The regions of q's :meth:`collision_candidates` (every pair in
        contact is one of them) are built in one call of the compiled builder; the first
        that contains q (smallest capsule bound first) is kept in the cache, unless the
        checker is frozen (``set_learning(False)``: the proof decides q, the cache does not
        grow). The others (no candidate, or no region containing q: a shallow contact, a
        self-collision) are left to Drake.

        Only where :attr:`proves` (otherwise nothing is proved). ``static_only``: only
        the static obstacles' candidates, so that a proof holds at every scene time (a
        static obstacle's region does not depend on t).

        Returns:
            (n,) bool, proved in collision; and how many regions were added.
        """
        Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
        n = len(Q)
        proved = np.zeros(n, dtype=bool)
        if n == 0 or not self.proves:
            return proved, 0
        from highfive.collision import cregions

        qi, bi, ki, where, _ = self.collision_candidates(Q, t, static_only=static_only)
        if len(qi) == 0:
            return proved, 0
        start = time.perf_counter()
        rows = self._obstacle_rows()
        K = len(self.bound.static)
        # the candidates' regions, and per configuration the first that contains it
        # (candidates come smallest capsule bound first); kept: each proved
        # configuration's region, and every planar region built (the polygon does not
        # depend on its witness: the one a Drake witness of that pair would give, once
        # per (body, obstacle), whether or not it contains q)
        arrays, keep, proved = cregions.prove_rows(qi, bi, ki, rows.kind, rows.size, rows.rpy,
                                                   where, Q, mode=self.mode,
                                                   depth_share=DEPTH_SHARE)
        added = 0
        if self.learn and keep.any():
            arrays.ok[:] = keep
            obstacle = [rows.names[k] for k in ki.tolist()]
            refs = ([where[j] if k >= K else None for j, k in enumerate(ki.tolist())]
                    if self.bound.moving else None)  # (None: every row's is None)
            added = self.cache.add_region_arrays(arrays, bi, obstacle, refs)
        self._build_time += time.perf_counter() - start
        self._regions_built += added
        self._proofs += int(proved.sum())
        return proved, added

    def _add_certificates(self, Q, proved, env, tt, **kwargs) -> np.ndarray:
        """Certificates at the proved-free rows of Q; ids per row (-1: none)."""
        if proved.all():  # no selection to make (the common case of node ends)
            return self.cache.add_certificates(Q, env, t0=tt, **kwargs)
        idx = np.flatnonzero(proved)
        ids = np.full(len(Q), -1, dtype=np.int64)
        if len(idx):
            ids[idx] = self.cache.add_certificates(
                Q[idx], env[idx], t0=tt[idx],
                **{k: (None if v is None else v[idx]) for k, v in kwargs.items()})
        return ids

    @staticmethod
    def _proved_free(env, self_, moving) -> np.ndarray:
        """Rows whose every clearance exceeds CERT_MARGIN (metres).

        The certificates take CERT_MARGIN off every clearance
        (:meth:`highfive.collision.cache.CSpaceCache.add_certificates`); a configuration
        is called free on the same terms, so a clearance in (0, CERT_MARGIN], within
        the error of the distance computation, proves nothing.

        Args:
            env: (n, 6) clearances to the static obstacles, metres.
            self_: (n, P) or (n, 6) self clearances, metres.
            moving: (n, M, 6) clearances to the moving obstacles, metres, or None.
        """
        free = np.all(env > CERT_MARGIN, axis=1) & np.all(self_ > CERT_MARGIN, axis=1)
        if moving is not None and moving.shape[1]:
            free &= np.all(moving > CERT_MARGIN, axis=(1, 2))
        return free

    def _certify_clearance(self, Q, t, *, return_contact: bool = False):
        """Certificates from Drake's per-body clearance; ids per row (-1: none).

        With ``return_contact``, also the rows where some clearance is below
        -CERT_MARGIN (a contact that deep is certain; shallower ones are left to the
        exact check).
        """
        Q = np.atleast_2d(Q)
        tt = per_row(t, len(Q))
        env, self_, moving = self.exact.clearance(Q, tt, influence=self.influence,
                                                  per_moving=True)
        self._clearance_queries += len(Q)
        pairs = np.array(self.robot_pairs, dtype=int).reshape(-1, 2)
        # a pair's distance is at least each of its bodies' smallest self distance
        d_self = np.maximum(self_[:, pairs[:, 0]], self_[:, pairs[:, 1]])
        free = self._proved_free(env, self_, moving)
        ids = self._add_certificates(Q, free, env, tt, d_self=d_self, d_moving=moving)
        if not return_contact:
            return ids
        contact = (env.min(axis=1) < -CERT_MARGIN) | (self_.min(axis=1) < -CERT_MARGIN)
        if moving is not None:
            contact |= moving.min(axis=(1, 2)) < -CERT_MARGIN
        return ids, contact

    def _certify_bound(self, Q, t) -> np.ndarray:
        Q = np.atleast_2d(Q)
        tt = per_row(t, len(Q))
        start = time.perf_counter()
        added = None
        if self.C_APPEND:  # the pass's probe bounds and the append, compiled (same values)
            from highfive.collision.ckernels import certify_bounds

            Q = np.ascontiguousarray(Q, dtype=float)
            tt = np.ascontiguousarray(tt, dtype=float)
            env, moving, d_self, free = certify_bounds(self._pass_scene(), Q, tt)
            first = self.cache.certs.n
            added = self.cache.append_proved_probes(Q, tt, np.arange(len(Q)), free, env,
                                                    moving, d_self)
        else:
            env, moving, d_self = self.bound.compiled(Q, tt)
            free = self._proved_free(env, d_self, moving)
        if added is None:
            ids = self._add_certificates(Q, free, env, tt, d_self=d_self,
                                         d_moving=moving if moving.shape[1] else None)
        else:  # the same rows, appended in C
            ids = np.full(len(Q), -1, dtype=np.int64)
            ids[free] = np.arange(first, first + added)
        self._bound_queries += len(Q)
        self._bound_time += time.perf_counter() - start
        return ids

    def _certify_padding(self, Q, t) -> np.ndarray:
        Q = np.atleast_2d(Q)
        tt = per_row(t, len(Q))
        clear = self.exact.are_configs_clear(Q, tt, padding=self.padding)
        self._clearance_queries += len(Q)
        M = len(self.model.moving)
        d = np.full((len(Q), len(BODY_NAMES)), self.padding)
        dm = np.full((len(Q), M, len(BODY_NAMES)), self.padding) if M else None
        return self._add_certificates(Q, clear, d, tt, d_moving=dm)

    def learn_free(self, Q, t=0.0) -> np.ndarray:
        """Clearance queries at Q: certificates where every clearance exceeds CERT_MARGIN.

        Returns the mask of configurations proved free (the others are undecided).
        """
        return self._certify_clearance(Q, t) >= 0

    def learn_bound(self, Q, t=0.0) -> np.ndarray:
        """Analytic clearance bounds at Q: certificates where every bound exceeds
        CERT_MARGIN (metres).

        Returns the mask of configurations proved free (the others are undecided).
        """
        return self._certify_bound(Q, t) >= 0

    def learn_clear(self, Q, t=0.0) -> np.ndarray:
        """Padded exact checks at Q: certificates of clearance ``padding`` where clear.

        Returns the clear mask (clear implies free; not clear says nothing).
        """
        return self._certify_padding(Q, t) >= 0

    def certify(self, Q, t=0.0) -> np.ndarray:
        """Certificates at configurations Q from the configured source; ids (-1: none)."""
        return {"bound": self._certify_bound, "padding": self._certify_padding,
                "clearance": self._certify_clearance}[self.certificate_source](Q, t)

    def _end_certificates(self, E, t) -> np.ndarray:
        """Certificate id of each edge end (a tree node or the new sample), made once.

        The ids are kept by key (the end's 7 coordinates and its time, bit for bit) in a
        compiled map (``_ckernels.node_map``), emptied whenever the certificates' ids
        change (an eviction); the ends not in it are certified once each, in order of
        first appearance."""
        X = np.empty((len(E), 8))
        X[:, :7] = E
        X[:, 7] = t
        return self._end_ids(X)

    def _node_map(self):
        """The compiled map of the edge ends' certificate ids (made on first use), emptied
        when the certificates' ids changed (an eviction) since it was last used."""
        from highfive.collision import _ckernels as ck

        if self._node_cert is None:
            self._node_cert = ck.node_map()
        if self.cache.cert_epoch != self._node_epoch:
            ck.node_map_clear(self._node_cert)
            self._node_epoch = self.cache.cert_epoch
        return self._node_cert

    def _end_ids(self, X) -> np.ndarray:
        """:meth:`_end_certificates` of the ends ``X`` (k, 8): each row an end's 7
        coordinates and its time."""
        from highfive.collision import _ckernels as ck

        node_map = self._node_map()
        k = len(X)
        ids = np.empty(k, dtype=np.int64)
        first = np.empty(k, dtype=np.int64)
        missing = ck.node_map_lookup(node_map, X, ids, first)
        if not missing:
            return ids
        for _ in range(3):  # an eviction inside certify() invalidates the ids known so far
            rows = first[:missing].copy()
            epoch = self.cache.cert_epoch
            new_ids = np.ascontiguousarray(self.certify(X[rows, :7], X[rows, 7]),
                                           dtype=np.int64)
            if self.cache.cert_epoch != epoch:
                ck.node_map_clear(node_map)
                self._node_epoch = self.cache.cert_epoch
            ck.node_map_store(node_map, X, rows, new_ids)
            missing = ck.node_map_lookup(node_map, X, ids, first)
            if not missing:
                break
        # ends still unknown after repeated evictions get no certificate (never a stale id)
        ids[ids == ck.NODE_MISSING] = -1
        return ids

    # --- the checker protocol ----------------------------------------------------------

    def _lookup(self, Q, t):
        """(known_collision, known_free) masks from the cache."""
        start = time.perf_counter()
        hit, which = self.cache.contains(Q, t, return_region=True)
        if hit.any():
            np.add.at(self._hits_by_body, self.cache.regions["body"][which[hit]], 1)
        free = np.zeros(len(Q), bool)
        # A small batch with bound certificates skips the certificate index: indexing the
        # certificates added since the last lookup (thousands, in a replan that adopted
        # a cache) costs ~10 ms, bounding a configuration ~10 us, and a configuration
        # the bound does not prove goes to the exact check: the same verdicts.
        small = (len(Q) < self.CERT_INDEX_MIN_BATCH and self.learn
                 and self.certificate_source == "bound")
        if self.free_space and not small and (~hit).any():
            rest = np.flatnonzero(~hit)
            tt = per_row(t, len(Q))[rest]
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
        if len(rest) and self.free_space and self.learn and self.certificate_source == "bound":
            tt = per_row(t, n)[rest]
            proved = self.learn_bound(Q[rest], tt)
            out[rest[proved]] = True
            self._free_hits += int(proved.sum())
            rest = rest[~proved]
        proving = self.proves
        if len(rest) and proving:
            # collision proofs first; Drake's collisions then get no witness (their regions
            # would be the candidates that just failed: see _residue_rounds)
            proved, _ = self.prove_collisions(Q[rest], t if np.ndim(t) == 0
                                              else per_row(t, n)[rest])
            self._hits += int(proved.sum())
            rest = rest[~proved]
        if len(rest):
            # a scalar time stays a scalar (the exact checker broadcasts it)
            tt = t if np.ndim(t) == 0 else per_row(t, n)[rest]
            ok = self.exact.are_configs_free(Q[rest] if len(rest) < n else Q, tt)
            out[rest] = ok
            if self.learn and not proving and not ok.all():
                self.learn_collisions(Q[rest[~ok]], tt if np.ndim(tt) == 0 else tt[~ok])
        return out

    def is_config_free(self, q, t: float = 0.0) -> bool:
        return bool(self.are_configs_free(np.asarray(q, float)[None], t)[0])

    def proved_in_collision(self, q, t: float = 0.0) -> bool:
        """Whether q is proved in collision at scene time t without Drake: a certified
        region built at q itself contains it (:meth:`prove_collisions`, which keeps the
        region when learning). False: not proved (q free, or a contact only Drake finds),
        and always where the checker does not :attr:`proves` (the ``seed`` regions are
        not sound). The planner asks it about each new configuration of a static scene
        before checking the edges that end there."""
        return self._proved_one(q, t, static_only=False)

    def proved_in_static_collision(self, q) -> bool:
        """Whether q is proved in collision with an obstacle that does not move, so at
        every scene time, without Drake: :meth:`proved_in_collision` with only the
        static obstacles' candidates (``prove_collisions(..., static_only=True)``). The
        planner asks it about each new configuration of a scene with moving obstacles,
        where the new node's time depends on the parent it gets: every candidate edge
        ends at q, whatever its time."""
        return self._proved_one(q, 0.0, static_only=True)

    def _proved_one(self, q, t: float, *, static_only: bool) -> bool:
        """One configuration's :meth:`prove_collisions`, counted as a query (and a hit
        when proved)."""
        if not self.proves:
            return False
        self._queries += 1
        proved, _ = self.prove_collisions(np.asarray(q, dtype=float).reshape(1, -1), t,
                                          static_only=static_only)
        if proved[0]:
            self._hits += 1
            return True
        return False

    def are_edges_free(self, A, B, t_a=0.0, t_b=None) -> np.ndarray:
        if not (type(A) is np.ndarray and A.ndim == 2 and A.dtype == np.float64):
            A = np.atleast_2d(np.asarray(A, dtype=float))
        if not (type(B) is np.ndarray and B.ndim == 2 and B.dtype == np.float64):
            B = np.atleast_2d(np.asarray(B, dtype=float))
        if (self.free_space and self.learn and self.edge_certificates
                and not self.track_index and self.certificate_source == "bound"):
            return self._edges_fused(A, B, t_a, t_b)
        if not self.free_space and not self.track_index:
            # the obstacle-only cache: the same pass without certificates or probes
            return self._edges_fused(A, B, t_a, t_b, obstacles_only=True)
        points, edge_index, times = edge_samples(self.space, A, B, t_a, t_b)
        ends = None
        if self.free_space and self.learn and self.edge_certificates:
            n = len(A)
            ta = per_row(t_a, n)
            tb = ta if t_b is None else per_row(t_b, n)
            start = time.perf_counter()
            ends = self._end_certificates(np.concatenate([A, B]), np.concatenate([ta, tb]))
            self._cache_time += time.perf_counter() - start
            ends = (ends[:n], ends[n:])
        return self._check_points(points, edge_index, times, len(A), ends)

    def _pass_scene(self):
        """The compiled edge pass's scene (:func:`ckernels.edge_pass_scene`), made once."""
        if self._edge_scene is None:
            from highfive.collision import ckernels

            self._edge_scene = ckernels.edge_pass_scene(self.space, self.cache, self.bound,
                                                        CERT_MARGIN)
        return self._edge_scene

    def _edges_fused(self, A, B, t_a, t_b, *, obstacles_only: bool = False) -> np.ndarray:
        """The free-space edge check with its first half in one compiled call.

        :func:`highfive.collision.ckernels.edge_pass` interpolates the edges, tests
        its end certificates from each end inwards, bounds the probes' clearance and
        tests the points between probes against the certificates the proved probes
        become, with the same operations as the numpy path of :meth:`_check_points`
        (``tests/test_edge_pass.py`` checks them bit for bit); the proved probes are
        appended as certificates in one call, then the region step and Drake's check of
        the residue run as in :meth:`_check_points`.

        ``obstacles_only`` (the obstacle-only cache): no end certificates, no probes, no
        march; the pass interpolates the edges and scans every point in the region index
        up to each edge's first hit (the verdicts of :meth:`_check_points` without
        ``free_space``: an edge is decided colliding iff one of its points lies in a
        region; the others go to Drake whole).
        """
        from highfive.collision import ckernels

        n = len(A)
        ta = per_row(t_a, n)
        tb = ta if t_b is None or t_b is t_a else per_row(t_b, n)
        if not obstacles_only and self.C_FUSED and self.C_APPEND and self.cache.robot_pairs:
            got = self._edges_fused_c(A, B, ta, tb)
            if got is not None:
                return got
        start = time.perf_counter()
        if obstacles_only:
            ends = np.full(2 * n, -1, dtype=np.int64)
            stride, march = 0, False
        else:
            X = np.empty((2 * n, 8))  # the ends' keys: A's then B's, each with its time
            X[:n, :7] = A
            X[n:, :7] = B
            X[:n, 7] = ta
            X[n:, 7] = tb
            ends = self._end_ids(X)
            stride, march = self.advance_stride, self.MARCH
        # its time (probe bounds included) counts as cache time, not bound time
        r = ckernels.edge_pass(self._pass_scene(), A, B, ta, tb, ends[:n], ends[n:],
                               ckernels.cert_store(self.cache), stride,
                               self.cache.region_tables(), self.REGION_STRIDE, march,
                               self.LEAP)
        return self._after_pass(r, start)

    def _after_pass(self, r, start: float, appended: bool = False) -> np.ndarray:
        """After an edge pass ``r`` (begun at ``start``): its proved probes appended as
        certificates (unless the pass did, ``appended``), its region hits counted, and
        Drake's step for the residue; the edges' verdicts."""
        if len(r.probe):
            if not appended and (not self.C_APPEND or self.cache.append_proved_probes(
                    r.points, r.times, r.probe, r.proved, r.env, r.moving, r.self_,
                    r.proved_count) is None):
                self._add_certificates(r.points[r.probe], r.proved[r.probe], r.env,
                                       r.times[r.probe], d_self=r.self_,
                                       d_moving=r.moving if r.moving.shape[1] else None)
            self._bound_queries += len(r.probe)
        free = r.edge_hit < 0
        if not free.all():
            # one hit per edge decided by a region (the first found)
            self._count_hits(r.edge_hit[~free])
        self._cache_time += time.perf_counter() - start
        self._queries += len(r.points)
        if r.residue == 0:  # _exact_step's counts from the pass: nothing left for Drake
            self._free_hits += r.free_known
            return free
        return self._exact_step(r.points, r.edge_index, r.times, free, r.known_free)

    def _edges_fused_c(self, A, B, ta, tb) -> np.ndarray | None:
        """:meth:`_edges_fused` in one compiled call (``ckernels.edge_pass_fused``): the
        ends' certificates (the map and ``certify``, as :meth:`_end_ids`), the pass and
        the appends of ``append_proved_probes``; then :meth:`_after_pass`. The store
        grows, and evicts, when the separate calls would: the call writes only rows that
        fit; new ends that do not make the store grow first (or, over
        ``max_certificates``, this returns None with nothing done, and the path that
        evicts first runs); probes that do not are appended by :meth:`_after_pass`."""
        from highfive.collision import ckernels

        cache = self.cache
        C = cache.certs
        start = time.perf_counter()
        node_map = self._node_map()
        scene, tables = self._pass_scene(), cache.region_tables()
        while True:
            got = ckernels.edge_pass_fused(
                scene, A, B, ta, tb, node_map, cache.cert_columns(), C.n,
                cache.max_certificates, cache._clock, self.advance_stride, tables,
                self.REGION_STRIDE, self.MARCH, self.LEAP)
            if type(got) is not int:
                break
            if C.n + got > cache.max_certificates:
                self._cache_time += time.perf_counter() - start
                return None  # the ends' certificates evict first: the separate calls
            C.reserve(got)  # the growth certify's append makes
        cache._clock += got.rows - C.n
        C.n = got.rows
        self._bound_queries += got.certified
        return self._after_pass(got.result, start, got.probes_appended)

    def _count_hits(self, which) -> None:
        """One hit for each region that decided an edge (``which``: their rows)."""
        self._hits += len(which)
        cols = self.cache.regions.cols
        if len(which) <= self.SMALL_HITS:
            # np.add.at's counts from a loop (a few us less per call on a planner's batch)
            hits, body, by_body = cols["hits"], cols["body"], self._hits_by_body
            for w in which.tolist():
                hits[w] += 1
                by_body[body[w]] += 1
        else:
            np.add.at(cols["hits"], which, 1)
            np.add.at(self._hits_by_body, cols["body"][which], 1)

    def _check_points(self, points, edge_index, times, num_edges, ends=None) -> np.ndarray:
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
        side = self._free_side(points, edge_index, times, num_edges, ends)
        return self._finish_points(points, edge_index, times, num_edges, side.free,
                                   side.known_free)

    def _free_side(self, points, edge_index, times, num_edges, ends=None) -> FreeSide:
        """The free side of :meth:`_check_points`: end certificates, the certificate
        index, probes and the points between them (see there); no region or Drake step."""
        m = len(points)
        self._queries += m
        free = np.ones(num_edges, dtype=bool)
        known_free = np.zeros(m, dtype=bool)
        start = time.perf_counter()
        if ends is not None:
            # the points from a up to the first one outside a's certificate, then those
            # from b back to the first one outside b's (the compiled pass tests only those)
            cert_a, cert_b = ends[0][edge_index], ends[1][edge_index]
            known_free = end_runs(self.cache.in_certificate(points, cert_a, times),
                                  edge_index, num_edges)[0]
            todo = np.flatnonzero(~known_free & (cert_b >= 0))
            if len(todo):
                ok = known_free.copy()
                ok[todo] = self.cache.in_certificate(points[todo], cert_b[todo], times[todo])
                known_free |= end_runs(ok, edge_index, num_edges)[1] & (cert_b >= 0)
            if self.track_index:
                todo = np.flatnonzero(~known_free)
                if len(todo):
                    known_free[todo] = self._track_certificates(points[todo], edge_index[todo],
                                                                times[todo])
        elif self.free_space and self.cache.num_certificates:
            known_free = self._track_certificates(points, edge_index, times)
        self._cache_time += time.perf_counter() - start
        side = FreeSide(free, known_free, known_free.copy(), np.zeros(m, dtype=bool))
        undecided = free[edge_index] & ~known_free
        if self.free_space and self.learn and self.advance_stride > 0 and undecided.any():
            # probes: a certificate at every stride-th undecided point of each edge; the
            # points between two probes are tested against those two certificates only
            idx = np.flatnonzero(undecided)
            e = edge_index[idx]
            first = np.r_[True, e[1:] != e[:-1]]
            last = np.r_[e[1:] != e[:-1], True]
            group_start = np.flatnonzero(first)
            local = np.arange(len(idx)) - np.repeat(group_start, np.diff(np.r_[group_start,
                                                                               len(idx)]))
            is_probe = (local % self.advance_stride == 0) | last
            probe = idx[is_probe]
            if self.certificate_source == "clearance":
                # a probe decides its edge only on clear evidence: clearance above the
                # margin (certified free) or a contact deeper than it; the others stay
                # undecided and go to the exact check
                ids, contact = self._certify_clearance(points[probe], times[probe],
                                                       return_contact=True)
                bad = probe[contact]
                if len(bad):
                    free[np.unique(edge_index[bad])] = False
                    self.learn_collisions(points[bad], times[bad])
            else:
                ids = self.certify(points[probe], times[probe])
            known_free[probe[ids >= 0]] = True
            side.is_probe[probe] = True
            side.probe, side.ids = probe, ids
            cert = np.full(len(idx), -1, dtype=np.int64)
            cert[is_probe] = ids
            pos = np.arange(len(idx))
            prev = np.maximum.accumulate(np.where(is_probe, pos, -1))
            nxt = np.minimum.accumulate(np.where(is_probe, pos, len(idx))[::-1])[::-1]
            inner = np.flatnonzero(~is_probe)
            if len(inner):
                start = time.perf_counter()
                pts = idx[inner]
                ok = self.cache.in_certificate(points[pts], cert[prev[inner]], times[pts])
                after = cert[nxt[inner]]
                todo = np.flatnonzero(~ok & (after >= 0))
                if len(todo):
                    ok[todo] = self.cache.in_certificate(points[pts[todo]], after[todo],
                                                         times[pts[todo]])
                known_free[pts[ok]] = True
                self._cache_time += time.perf_counter() - start
        return side

    def _finish_points(self, points, edge_index, times, num_edges, free, known_free
                       ) -> np.ndarray:
        """The second half of an edge check: the points not known free are looked up in
        the obstacle regions (one hit decides its edge), the rest of the undecided edges
        go to Drake's coarse-to-fine check, and what it finds is learned."""
        start = time.perf_counter()
        rest = np.flatnonzero(~known_free)
        if len(rest) and self.cache.num_regions:
            hit, which = self.cache.contains(points[rest], times[rest], return_region=True)
            if hit.any():
                self._hits += int(hit.sum())
                np.add.at(self._hits_by_body, self.cache.regions["body"][which[hit]], 1)
                free[np.unique(edge_index[rest[hit]])] = False
        self._cache_time += time.perf_counter() - start
        return self._exact_step(points, edge_index, times, free, known_free)

    def _exact_step(self, points, edge_index, times, free, known_free) -> np.ndarray:
        """Drake's check of the points of the undecided edges that are not known free, and
        the learning of what it finds; the edges' verdicts.

        The learning two-sided cache (``free_space`` and ``learn``) checks the residue
        (short runs of points next to obstacles) in rounds, learning after each
        (:meth:`_residue_rounds`). The obstacle-only caches hand Drake whole edges: the
        exact checker's coarse-to-fine check in one call, then one region per colliding
        edge (their verdicts depend on what they learned when: the ``seed`` regions are
        not sound, so this order is kept as it was measured).
        """
        num_edges = len(free)
        self._free_hits += int((known_free & free[edge_index]).sum())
        skip = known_free | ~free[edge_index]
        if not (~skip).any():
            return free
        if self.learn and self.free_space:
            return self._residue_rounds(points, edge_index, times, free, ~skip)
        if self.proves:
            skip = self._prove_edges(points, edge_index, times, free, skip)
            if skip.all():
                return free
        ok_edges, collided = self.exact.check_edge_points(
            points, edge_index, times, num_edges, skip=skip, return_collisions=True)
        free &= ok_edges
        if self.learn and len(collided):
            # one witness configuration per colliding edge (the first found)
            _, first = np.unique(edge_index[collided], return_index=True)
            collided = collided[first]
            self.learn_collisions(points[collided], times[collided])
        return free

    def _prove_edges(self, points, edge_index, times, free, skip) -> np.ndarray:
        """One collision proof per undecided edge before Drake's check (the obstacle-only
        caches, and a frozen two-sided one): at the point with the smallest capsule bound
        (the deepest-looking contact) among the :meth:`collision_candidates` of every
        ``PROVE_STRIDE``-th of the undecided points. A proved edge is colliding (``free``
        updated in place); returns the new ``skip`` mask (points known free or of decided
        edges)."""
        # every PROVE_STRIDE-th undecided point (a colliding edge's run of colliding points
        # is usually longer; the candidates cost about 1 us a point)
        idx = np.flatnonzero(~skip)[::self.PROVE_STRIDE]
        qi, _, _, _, d = self.collision_candidates(points[idx], times[idx])
        if len(qi) == 0:
            return skip
        first = np.flatnonzero(run_starts(qi))  # each point's smallest bound
        pts = idx[qi[first]]
        e = edge_index[pts]
        order = np.lexsort((d[first], e))
        pick = pts[order][run_starts(e[order])]
        proved, _ = self.prove_collisions(points[pick], times[pick])
        if not proved.any():
            return skip
        free[edge_index[pick[proved]]] = False
        self._hits += int(proved.sum())
        return skip | ~free[edge_index]

    # rounds of the residue check: the middle point of each edge's residue, then every
    # 4th, every 2nd and the rest (ranks within the edge's residue)
    RESIDUE_ROUNDS = ("middle", 4, 2, 1)

    def _residue_rounds(self, points, edge_index, times, free, todo) -> np.ndarray:
        """The exact check of the residue ``todo`` (points of undecided edges not known
        free), learning as it goes.

        An edge's residue is usually a short run of points next to an obstacle, and a
        colliding edge collides inside it: the first round checks the middle point of
        every edge's residue, the next ones every 4th, every 2nd and the rest of those of
        the edges still free (a Drake call costs ~20 us, a configuration ~90 us, so
        rounds are cheap and a colliding edge usually costs one configuration instead of
        its whole residue). After a round, one collision per newly colliding edge is
        learned (a region), and the residue of the edges still undecided is looked up in
        the regions: edges of the same batch usually meet the same obstacle, and a hit
        decides such an edge without Drake. Verdicts are exact either way: a point in a
        region collides, and a free edge has every residue point checked by Drake.
        """
        from highfive.collision import _ckernels as ck

        # the residue's points (idx), each one's rank in its edge's residue and that
        # residue's size; a round's points are those pending of the edges still free that
        # its rank rule takes, in order (_ckernels.residue_pick; tests/test_cached.py holds
        # both to the numpy of the rule)
        edge_index = np.ascontiguousarray(edge_index, dtype=np.int64)
        buf = np.empty((4, len(todo)), dtype=np.int64)
        k = ck.residue_ranks(np.ascontiguousarray(todo, dtype=bool), edge_index, buf[0],
                             buf[1], buf[2])
        idx, rank, size, out = buf[0, :k], buf[1, :k], buf[2, :k], buf[3, :k]
        pending = np.ones(k, dtype=bool)
        proving = self.proves
        exact = self.exact
        for r in self.RESIDUE_ROUNDS:
            count = ck.residue_pick(idx, rank, size, edge_index, free, pending,
                                    0 if r == "middle" else r, out)
            if not count:
                continue
            pick = out[:count].copy()
            if proving:
                # proofs first (a region built at the point contains it); Drake decides
                # the rest, and its collisions are not asked for witnesses: their regions
                # would be the candidates that just failed
                proved, added = self.prove_collisions(points[pick], times[pick])
                ok = ~proved
                rest_pick = np.flatnonzero(ok)
                if len(rest_pick):
                    ok[rest_pick] = exact.are_configs_free(points[pick[rest_pick]],
                                                           times[pick[rest_pick]])
                if ok.all():
                    continue
                free[edge_index[pick[~ok]]] = False
                self._hits += int(len(pick) - len(rest_pick))
            else:
                ok = exact.are_configs_free(points[pick], times[pick])
                if ok.all():
                    continue
                bad = pick[~ok]
                # one witness per newly colliding edge (its first colliding point): the
                # points are in edge order, so the first of each run (what np.unique's
                # return_index gives on sorted values)
                first_bad = np.flatnonzero(run_starts(edge_index[bad]))
                free[edge_index[bad]] = False
                added = self.learn_collisions(points[bad[first_bad]], times[bad[first_bad]])
            if added and (count := ck.residue_pick(idx, rank, size, edge_index, free, pending,
                                                   -1, out)):
                start = time.perf_counter()
                look = out[:count].copy()
                hit, which = self.cache.contains(points[look], times[look], return_region=True)
                if hit.any():
                    # one hit decides its edge (the first found, as in the edge pass);
                    # the points in edge order, as above
                    hit_edges = edge_index[look[hit]]
                    first_hit = np.flatnonzero(run_starts(hit_edges))
                    edges = hit_edges[first_hit]
                    which = which[hit][first_hit]
                    free[edges] = False
                    self._hits += len(edges)  # (contains counted the regions' hits)
                    np.add.at(self._hits_by_body, self.cache.regions["body"][which], 1)
                self._cache_time += time.perf_counter() - start
        return free

    TRACK_STRIDE = 6
    # collision proofs (prove_collisions) before Drake, where the checker ``proves``: no
    # Drake call for what they prove, no witness query for Drake's other collisions
    PROVE = True
    # the obstacle-only edge check looks for its proof among every this many points
    PROVE_STRIDE = 4
    # region hits of at most this many edges are counted by a loop, not np.add.at
    SMALL_HITS = 16
    # the edge pass's proved probes become certificates in one compiled call
    # (CSpaceCache.append_proved_probes); False: through _add_certificates (the same rows)
    C_APPEND = True
    # with C_APPEND (and robot pairs): the ends' certificates, the edge pass and the
    # appends in one compiled call (ckernels.edge_pass_fused; the same rows, ids and
    # verdicts as the calls it replaces)
    C_FUSED = True
    # configuration batches below this size are not looked up in the certificate index
    # (_lookup)
    CERT_INDEX_MIN_BATCH = 64
    # the fused pass's coarse region scan: every REGION_STRIDE-th undecided point of an
    # edge (and its last) before the probes
    REGION_STRIDE = 4
    # and the march over the points still undecided after the probes (edge_pass)
    MARCH = True
    # with MARCH: the probes before the fine scan placed by leaps (edge_pass's ``leap``)
    LEAP = True
    WITNESSES_PER_COLLISION = 1  # regions learned per colliding configuration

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
        """Write the cache to ``path`` (.npz, atomically), stamped with :attr:`key`."""
        self.cache.save(path, self.key)

    def load(self, path) -> None:
        """Replace the cache with one saved by a checker of the same :attr:`key`.

        The key names the robot model, the scene, the collision code, the mode, the
        certificate settings, the edge step and the margins; a file saved under another
        one (say a ``seed`` cache, whose regions are not sound, into a ``certified``
        checker) is refused.

        Raises:
            ValueError: one line naming the field that differs, or why the file is not a
                valid cache (see :meth:`highfive.collision.cache.CSpaceCache.load`); the
                cache is left unchanged.
        """
        self.cache.load(path, self.key)

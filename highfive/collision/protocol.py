"""The checker contract shared by every collision checker, and its typed statistics.

Names follow the true case: ``is_config_free`` is True when q is collision-free.
All batch methods take arrays: (n, 7) configurations, or two (n, 7) arrays of edge
ends. ``t`` is the scene time in seconds (a scalar, or one value per configuration
or per edge end); it only matters in scenes with moving obstacles.

Every checker also states:

* ``space``: its :class:`~highfive.space.ConfigurationSpace` (metric, interpolation and
  the edge step at which ``are_edges_free`` checks an edge);
* ``is_static``: False when some obstacle moves (then ``t`` matters and the planner
  does not rewire);
* ``exact``: the exact checker behind it (itself for the exact checker): the one whose
  verdicts the checker promises to reproduce, used for goal IK and audits;
* ``stats``: a :class:`CheckerStats`, reset by ``reset_stats()``.

The planner (:mod:`highfive.planning`) sees only the calls it needs
(:class:`highfive.planning.path.EdgeChecker`); it never imports this package.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from highfive.space import ConfigurationSpace


@dataclass
class CheckerStats(Mapping):
    """A checker's counters since its last ``reset_stats()``.

    A read-only mapping too (``stats["classical_checks"]``, ``dict(stats)``), so that
    results serialise as plain JSON objects.

    Attributes:
        classical_checks: configurations Drake's exact checker decided.
        classical_calls: Drake batch calls.
        classical_time_s: seconds inside Drake's batch calls.
        classical_colliding: configurations Drake found in collision.
        classical_fallbacks: configurations decided by the exact checker's guarded path
            instead of Drake's batch call (see :mod:`highfive.collision.classical`).
        cache_hits: configurations the cache decided (both kinds).
        cache_collision_hits: ... decided "in collision" by an obstacle region (a
            collision proof included).
        collision_proofs: configurations proved in collision by a region built at
            themselves, without a Drake call (``CachedChecker.prove_collisions``).
        cache_free_hits: ... decided "free" by a certificate or a clearance bound.
        cache_size: regions plus certificates held.
        regions: obstacle regions held.
        certificates: free-space certificates held.
        queries: configurations asked of the cache.
        region_build_time_s: seconds spent building regions from witnesses.
        regions_built: regions built.
        clearance_queries: Drake clearance (or padded) queries for certificates.
        bound_queries: analytic clearance bounds computed.
        bound_time_s: seconds in the analytic bounds outside the edge pass (the bounds
            of its probes, and of the edges' ends where it certifies them, count as
            cache time).
        cache_time_s: seconds in cache lookups.
        hits_by_body: collision hits per robot body name.
    """

    classical_checks: int = 0
    classical_calls: int = 0
    classical_time_s: float = 0.0
    classical_colliding: int = 0
    classical_fallbacks: int = 0
    cache_hits: int = 0
    cache_collision_hits: int = 0
    cache_free_hits: int = 0
    collision_proofs: int = 0
    cache_size: int = 0
    regions: int = 0
    certificates: int = 0
    queries: int = 0
    region_build_time_s: float = 0.0
    regions_built: int = 0
    clearance_queries: int = 0
    bound_queries: int = 0
    bound_time_s: float = 0.0
    cache_time_s: float = 0.0
    hits_by_body: dict[str, int] = field(default_factory=dict)

    def __getitem__(self, key: str):
        if key not in self._names():
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __len__(self) -> int:
        return len(self._names())

    @classmethod
    def _names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


@runtime_checkable
class Checker(Protocol):
    """What every collision checker provides (see the module docstring)."""

    space: ConfigurationSpace
    is_static: bool

    @property
    def exact(self) -> Checker: ...

    def is_config_free(self, q: np.ndarray, t: float = 0.0) -> bool: ...

    def are_configs_free(self, Q: np.ndarray, t=0.0) -> np.ndarray: ...

    def is_edge_free(self, q_a: np.ndarray, q_b: np.ndarray, t_a: float = 0.0,
                     t_b: float | None = None) -> bool: ...

    def are_edges_free(self, A: np.ndarray, B: np.ndarray, t_a=0.0, t_b=None) -> np.ndarray: ...

    @property
    def stats(self) -> CheckerStats: ...

    def reset_stats(self) -> None: ...

"""The checker protocol shared by every collision checker (DESIGN §4).

Names follow the true case: ``is_config_free`` is True when q is collision-free.
All batch methods take arrays: (n, 7) configurations, or two (n, 7) arrays of edge
ends. ``t`` is the scene time in seconds (a scalar, or one value per configuration
or per edge end); it only matters in scenes with moving obstacles.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Checker(Protocol):
    """What the planner may ask of a collision checker."""

    def is_config_free(self, q: np.ndarray, t: float = 0.0) -> bool: ...

    def are_configs_free(self, Q: np.ndarray, t=0.0) -> np.ndarray: ...

    def is_edge_free(self, q_a: np.ndarray, q_b: np.ndarray, t_a: float = 0.0,
                     t_b: float | None = None) -> bool: ...

    def are_edges_free(self, A: np.ndarray, B: np.ndarray, t_a=0.0, t_b=None) -> np.ndarray: ...

    @property
    def stats(self) -> dict: ...

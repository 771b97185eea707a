"""The robot's configuration space: bounds, S^1-aware distance and interpolation.

Contracts (tested in ``tests/test_space.py``):

* ``interpolate(a, b, 0) == a`` and ``interpolate(a, b, 1) == b`` (b up to a
  multiple of 2*pi on the continuous joints: the result is ``a + difference(a, b)``);
* ``distance(q, q) == 0``, ``distance(a, b) == distance(b, a)`` and the triangle
  inequality;
* continuous joints (q3 base yaw, q7 hand roll) are angles on S^1: differences are
  taken the short way round, in [-pi, pi);
* ``edge_step`` is the largest distance between two successive configurations an
  edge check looks at; ``edge_points(a, b)`` returns ``max(1, ceil(d / step)) + 1``
  configurations including both ends.

The metric is the (weighted) Euclidean norm of the wrapped difference, in mixed units
(metres for q1, q2, radians otherwise): with unit weights 1 m of base travel costs as
much as 1 rad of joint motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from highfive.robot.model import CONTINUOUS, JOINT_LOWER, JOINT_UPPER, NUM_JOINTS

TWO_PI = 2.0 * np.pi


def wrap_angle(x):
    """Map angles to [-pi, pi)."""
    return (np.asarray(x, dtype=float) + np.pi) % TWO_PI - np.pi


@dataclass
class ConfigurationSpace:
    """The 7-D configuration space of the robot in one scene.

    Attributes:
        lower: lower bounds, shape (7,); q1, q2 from the scene's workspace (m); the
            continuous joints' entries are only used for sampling (-pi).
        upper: upper bounds, shape (7,).
        continuous: which joints are angles on S^1.
        weights: metric weights per joint (dimensionless).
        edge_step: maximum distance between two checked configurations along an edge.
    """

    lower: np.ndarray
    upper: np.ndarray
    continuous: np.ndarray = field(default_factory=lambda: CONTINUOUS.copy())
    weights: np.ndarray = field(default_factory=lambda: np.ones(NUM_JOINTS))
    edge_step: float = 0.05

    def __post_init__(self) -> None:
        self.lower = np.asarray(self.lower, dtype=float).copy()
        self.upper = np.asarray(self.upper, dtype=float).copy()
        self.continuous = np.asarray(self.continuous, dtype=bool)
        self.weights = np.asarray(self.weights, dtype=float)
        self.lower[self.continuous] = -np.pi
        self.upper[self.continuous] = np.pi
        if self.lower.shape != (NUM_JOINTS,) or self.upper.shape != (NUM_JOINTS,):
            raise ValueError("bounds must have 7 entries")
        if np.any(~np.isfinite(self.lower)) or np.any(~np.isfinite(self.upper)):
            raise ValueError("bounds must be finite (give the workspace for q1, q2)")
        if np.any(self.upper < self.lower):
            raise ValueError("upper bound below lower bound")
        if self.edge_step <= 0:
            raise ValueError("edge_step must be positive")

    @classmethod
    def for_workspace(cls, x: tuple[float, float], y: tuple[float, float], **kwargs):
        """The space for a rectangular workspace of the base (metres)."""
        lower = JOINT_LOWER.copy()
        upper = JOINT_UPPER.copy()
        lower[0], upper[0] = x
        lower[1], upper[1] = y
        return cls(lower, upper, **kwargs)

    @property
    def dimension(self) -> int:
        return NUM_JOINTS

    @property
    def extent(self) -> float:
        """Largest distance between two configurations (the bounding box diagonal)."""
        span = np.where(self.continuous, np.pi, self.upper - self.lower)
        return float(np.linalg.norm(span * self.weights))

    def difference(self, a, b) -> np.ndarray:
        """b - a, with continuous joints wrapped to [-pi, pi); broadcasts."""
        d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
        cols = np.flatnonzero(self.continuous)
        if len(cols):
            d[..., cols] = wrap_angle(d[..., cols])
        return d

    def distance(self, a, b) -> np.ndarray | float:
        """Weighted Euclidean norm of ``difference(a, b)``; broadcasts over leading axes."""
        d = self.difference(a, b) * self.weights
        out = np.sqrt(np.einsum("...i,...i->...", d, d))
        return float(out) if np.ndim(out) == 0 else out

    def interpolate(self, a, b, s):
        """The configuration a fraction ``s`` of the way from a to b (the short way)."""
        a = np.asarray(a, dtype=float)
        s = np.asarray(s, dtype=float)
        d = self.difference(a, b)
        return a + s * d if s.ndim == 0 else a + s[:, None] * d

    def steps(self, a, b) -> np.ndarray:
        """Number of edge segments for each edge: max(1, ceil(distance / edge_step))."""
        d = np.atleast_1d(self.distance(a, b))
        return np.maximum(1, np.ceil(d / self.edge_step - 1e-12)).astype(int)

    def edge_points(self, a, b) -> np.ndarray:
        """All checked configurations of the edge a -> b, both ends included, (m, 7)."""
        n = int(self.steps(a, b)[0])
        return self.interpolate(a, b, np.linspace(0.0, 1.0, n + 1))

    def edges_points(self, A, B) -> tuple[np.ndarray, np.ndarray]:
        """Interpolated configurations of many edges at once.

        Returns:
            (points, edge_index): points (m, 7) stacked edge after edge (both ends of
            each edge included) and, for each point, the index of its edge.
        """
        A = np.atleast_2d(np.asarray(A, dtype=float))
        B = np.atleast_2d(np.asarray(B, dtype=float))
        n = self.steps(A, B)
        counts = n + 1
        edge_index = np.repeat(np.arange(len(A)), counts)
        starts = np.cumsum(counts) - counts
        s = (np.arange(counts.sum()) - starts[edge_index]) / n[edge_index]
        D = self.difference(A, B)
        points = A[edge_index] + s[:, None] * D[edge_index]
        return points, edge_index

    def contains(self, Q) -> np.ndarray:
        """True where q is within the bounds (continuous joints always are)."""
        Q = np.atleast_2d(Q)
        inside = (self.lower - 1e-12 <= Q) & (self.upper + 1e-12 >= Q)
        inside |= self.continuous
        return np.all(inside, axis=-1)

    def clip(self, Q) -> np.ndarray:
        """Project into the bounds (continuous joints wrapped to [-pi, pi))."""
        Q = np.asarray(Q, dtype=float)
        out = np.clip(Q, self.lower, self.upper)
        return np.where(self.continuous, wrap_angle(Q), out)

    def sample(self, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        """Uniform samples from the bounds: shape (7,) if n is None, else (n, 7)."""
        shape = (NUM_JOINTS,) if n is None else (n, NUM_JOINTS)
        return rng.uniform(self.lower, self.upper, size=shape)

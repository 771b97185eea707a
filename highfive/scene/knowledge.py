"""What the planner knows of a scene: announced motions, and predictions of the rest.

An obstacle whose ``motion.announced`` is false moves along its waypoints in the
simulator only. The planner never reads those waypoints: it knows the obstacle's
shape and what it observes of its position (the ``obstacle_poses`` of the closed
loop). :func:`planning_view` turns a scenario and the current predictions into the
*planning scenario* every checker of a planning problem is built from
(:func:`highfive.problem.make_problem`); the true scenario stays the one the
simulator moves, exports (``scene.json``) and audits against.

The prediction is constant velocity (:class:`ObstacleTrack` estimates the velocity
from the observations of the last ``velocity_window_s``) with an uncertainty margin
that grows with the prediction horizon h: ``margin(h) = margin_m + margin_rate_m_per_s
* h``, capped at ``margin_cap_m``. Drake geometry cannot grow with time, so the growth
is piecewise: an unannounced obstacle becomes one inflated copy per horizon band
(``name~k``), band k covering horizons [h_k, h_{k+1}] with the margin of the band's
far end; outside its band a copy is parked ``park_depth_m`` below the floor. The
copies overlap by :data:`BAND_OVERLAP_S` at the band boundaries, so at every time
some copy with at least the band's margin is in place. The layout (names, shapes,
sizes) does not depend on the observations: only the copies' trajectories change
from one prediction to the next, which keeps a learned cache's layout (and its
translation-exact moving-obstacle regions and decaying certificates) valid across
replans.

Without an observation (``predictions`` missing an obstacle) the planner knows the
obstacle where it stands at t = 0 (the first observation a robot makes) and predicts
it to stay there.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from highfive.scene.model import Motion, Obstacle, Scenario

# Seconds by which neighbouring horizon bands overlap (and a copy takes to park).
BAND_OVERLAP_S = 1e-3
# Seconds of constant-velocity extrapolation in the last band (then held).
FAR_HORIZON_S = 600.0
COPY_SEPARATOR = "~"


@dataclass(frozen=True)
class PredictionOptions:
    """How unannounced obstacles are predicted from their observed positions.

    Attributes:
        margin_m: margin at horizon 0 (observation and estimation error), metres.
        margin_rate_m_per_s: margin growth per second of horizon (the speed change the
            constant-velocity model may miss), metres per second.
        margin_cap_m: the largest margin (that of the last band), metres.
        band_ends_s: horizons (seconds, increasing, positive) at which the bands end; a
            last band runs from the last of them to infinity.
        velocity_window_s: the velocity is the finite difference between the newest
            observation and the newest one at least this much older, seconds.
        max_speed_m_s: estimated speeds are clipped to this, metres per second.
        park_depth_m: how far below the floor a copy waits outside its band, metres.
    """

    margin_m: float = 0.05
    margin_rate_m_per_s: float = 0.1
    margin_cap_m: float = 0.25
    band_ends_s: tuple[float, ...] = (0.5, 1.5)
    velocity_window_s: float = 0.2
    max_speed_m_s: float = 3.0
    park_depth_m: float = 50.0

    def __post_init__(self) -> None:
        for name in ("margin_m", "margin_rate_m_per_s", "margin_cap_m", "max_speed_m_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"PredictionOptions.{name} must be >= 0")
        if not self.velocity_window_s > 0 or not self.park_depth_m > 0:
            raise ValueError("PredictionOptions.velocity_window_s and park_depth_m must be "
                             "positive")
        ends = list(self.band_ends_s)
        if any(e <= 0 for e in ends) or any(b <= a for a, b in zip(ends, ends[1:], strict=False)):
            raise ValueError("PredictionOptions.band_ends_s must be positive and increasing")

    @property
    def num_bands(self) -> int:
        return len(self.band_ends_s) + 1

    def margin(self, horizon_s: float) -> float:
        """The margin at a prediction horizon (seconds), metres."""
        return min(self.margin_cap_m, self.margin_m + self.margin_rate_m_per_s
                   * max(0.0, float(horizon_s)))

    def band_margins(self) -> list[float]:
        """Each band's margin: that of its far end (the last band: the cap)."""
        return [self.margin(e) for e in self.band_ends_s] + [self.margin_cap_m]


@dataclass(frozen=True)
class Prediction:
    """A constant-velocity prediction of one obstacle's centre.

    Attributes:
        t_observed: scene time of the newest observation, seconds.
        position: (3,) observed centre at ``t_observed``, metres.
        velocity: (3,) estimated velocity, metres per second.
    """

    t_observed: float
    position: tuple[float, float, float]
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def position_at(self, t: float) -> np.ndarray:
        """Predicted centre at scene time t (t >= t_observed; held before it)."""
        dt = max(0.0, float(t) - self.t_observed)
        return np.asarray(self.position, float) + dt * np.asarray(self.velocity, float)


@dataclass
class ObstacleTrack:
    """The observations of one obstacle and its velocity estimate.

    Attributes:
        name: the obstacle's name.
        options: the prediction's tunables (the velocity window, the speed clip).
        times: observation times, seconds (increasing).
        positions: observed centres, metres.
    """

    name: str
    options: PredictionOptions = field(default_factory=PredictionOptions)
    times: list[float] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)

    def observe(self, t: float, position) -> None:
        """Add the observation of the obstacle's centre at scene time t."""
        t = float(t)
        if self.times and t <= self.times[-1]:
            if t == self.times[-1]:
                return
            raise ValueError(f"{self.name}: observation at {t} s is older than the last "
                             f"({self.times[-1]} s)")
        self.times.append(t)
        self.positions.append(np.asarray(position, dtype=float).reshape(3).copy())
        # only the window (and one observation before it) is ever used
        while len(self.times) > 2 and self.times[1] <= t - self.options.velocity_window_s:
            self.times.pop(0)
            self.positions.pop(0)

    def prediction(self) -> Prediction:
        """The constant-velocity prediction from the newest observations."""
        if not self.times:
            raise ValueError(f"{self.name}: no observation yet")
        t, p = self.times[-1], self.positions[-1]
        velocity = np.zeros(3)
        older = [i for i, s in enumerate(self.times) if s <= t - self.options.velocity_window_s]
        if older:
            i = older[-1]
            velocity = (p - self.positions[i]) / (t - self.times[i])
            speed = float(np.linalg.norm(velocity))
            if speed > self.options.max_speed_m_s:
                velocity *= self.options.max_speed_m_s / speed
        return Prediction(t, tuple(float(v) for v in p), tuple(float(v) for v in velocity))


def unannounced(scenario: Scenario) -> list[Obstacle]:
    """The obstacles whose motion the planner is not told."""
    return [o for o in scenario.obstacles if o.motion is not None and not o.motion.announced]


def observed_obstacles(scenario: Scenario) -> list[tuple[str, bool]]:
    """(name, announced) of every moving obstacle, in the order of the ``obstacle_poses``
    vector (that of :func:`highfive.scene.resolve`). Reads whether a motion has more
    than one waypoint, never the waypoints themselves."""
    return [(o.name, o.motion.announced) for o in scenario.obstacles
            if o.motion is not None and len(o.motion.waypoints) > 1]


def copy_names(name: str, options: PredictionOptions | None = None) -> list[str]:
    """The names of an unannounced obstacle's band copies in the planning scenario."""
    options = options or PredictionOptions()
    return [f"{name}{COPY_SEPARATOR}{k}" for k in range(options.num_bands)]


def initial_prediction(obstacle: Obstacle) -> Prediction:
    """What the robot sees at t = 0: the obstacle where it stands, not moving."""
    return Prediction(0.0, tuple(float(v) for v in obstacle.motion.waypoints[0][1:]))


def _inflated(shape: str, size, margin: float) -> list[float]:
    if shape == "box":
        return [s + 2 * margin for s in size]
    if shape == "sphere":
        return [size[0] + margin]
    return [size[0] + margin, size[1] + 2 * margin]  # cylinder: radius, length


def band_waypoints(prediction: Prediction, band: int, options: PredictionOptions
                   ) -> list[list[float]]:
    """Waypoints [t, x, y, z] of one band copy: on the prediction inside its band, parked
    ``park_depth_m`` below the floor outside it (overlapping its neighbours by
    :data:`BAND_OVERLAP_S`)."""
    t0, eps = prediction.t_observed, BAND_OVERLAP_S
    ends = list(options.band_ends_s)
    starts = [0.0] + ends
    last = band == options.num_bands - 1

    def on(t):
        return [float(t), *(float(v) for v in prediction.position_at(t))]

    def parked(t):
        x, y, _ = prediction.position_at(t)
        return [float(t), float(x), float(y), -options.park_depth_m]

    a = t0 + starts[band]
    b = t0 + (ends[band] if not last else starts[band] + FAR_HORIZON_S)
    wps = [on(t0)] if band == 0 else [parked(a - 2 * eps), on(a - eps)]
    wps.append(on(b if last else b + eps))
    if not last:
        wps.append(parked(b + 2 * eps))
    return wps


def planning_view(scenario: Scenario, predictions: dict[str, Prediction] | None = None,
                  options: PredictionOptions | None = None) -> Scenario:
    """The scenario as the planner knows it.

    Announced obstacles and everything static are unchanged. Each unannounced
    obstacle becomes ``options.num_bands`` inflated copies on its prediction (see the
    module docstring); its true waypoints are not read, except the first, the
    position the robot sees at t = 0 when ``predictions`` has no entry for it.

    Returns:
        ``scenario`` itself when it has no unannounced obstacle, else a new scenario.
    """
    hidden = unannounced(scenario)
    if not hidden:
        return scenario
    options = options or PredictionOptions()
    predictions = predictions or {}
    margins = options.band_margins()
    obstacles: list[Obstacle] = []
    for o in scenario.obstacles:
        if o.motion is None or o.motion.announced:
            obstacles.append(o)
            continue
        prediction = predictions.get(o.name) or initial_prediction(o)
        for k, name in enumerate(copy_names(o.name, options)):
            waypoints = band_waypoints(prediction, k, options)
            obstacles.append(Obstacle(
                name=name, shape=o.shape, size=_inflated(o.shape, o.size, margins[k]),
                position=list(waypoints[0][1:]), rpy=list(o.rpy),
                motion=Motion(waypoints=waypoints, announced=True)))
    return dataclasses.replace(scenario, obstacles=obstacles)


def band_trajectories(scenario: Scenario, predictions: dict[str, Prediction],
                      options: PredictionOptions | None = None) -> dict[str, list[list[float]]]:
    """Waypoints of every band copy of the planning scenario, by copy name."""
    options = options or PredictionOptions()
    out = {}
    for o in unannounced(scenario):
        prediction = predictions.get(o.name) or initial_prediction(o)
        for k, name in enumerate(copy_names(o.name, options)):
            out[name] = band_waypoints(prediction, k, options)
    return out


__all__ = [
    "BAND_OVERLAP_S", "ObstacleTrack", "Prediction", "PredictionOptions", "band_trajectories",
    "band_waypoints", "copy_names", "initial_prediction", "observed_obstacles",
    "planning_view", "unannounced",
]

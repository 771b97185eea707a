"""The composition root: one :class:`Problem` owns everything a planning query needs.

``make_problem(scenario, checker="cached-free", config=ProblemConfig())`` builds, once:

* the scene model (the robot and the scene's primitives in one Drake plant,
  :func:`highfive.collision.model.build_scene_model`);
* the exact checker on that model (Drake's SceneGraph checker at the planner's edge
  step), which the IK goal set, the learned checkers' fallback and the audits share;
* the chosen checker, built from the one checker registry (:data:`CHECKERS`);
* the fine verifier (the exact checker at :data:`~highfive.constants.VERIFY_EDGE_STEP`)
  that every returned path passes;
* the configuration space, and ``goals(mission)``: the mission's IK goal configurations.

Every checker is built from ``Problem.knowledge``, the scenario as the planner knows it
(:func:`highfive.scene.knowledge.planning_view`): obstacles with ``motion.announced:
false`` appear there only as predicted from observations (by default: where they stand
at t = 0), never with their true waypoints. ``Problem.scenario`` stays the true
scenario (missions, start, exports, the simulator's motion).

Command-line tools, the benchmarks, the comparison's workers, the Drake diagram and the
viewers take a :class:`Problem` instead of rebuilding or reaching into checkers (after
OMPL's ``SimpleSetup`` and Drake's ``CollisionCheckerParams``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from highfive.collision import CachedChecker, CacheOptions, Checker, ClassicalChecker, make_space
from highfive.collision.classical import EDGE_CHECKS
from highfive.constants import EDGE_STEP, GOALS_PER_MISSION, VERIFY_EDGE_STEP
from highfive.goals import goal_configurations
from highfive.planning import RRTStar, RRTStarOptions
from highfive.robot.model import VELOCITY_LIMITS
from highfive.scene import ScenarioError, get_scenario
from highfive.scene.knowledge import Prediction, PredictionOptions, planning_view
from highfive.scene.model import Scenario
from highfive.space import ConfigurationSpace


@dataclass(frozen=True)
class CheckerSpec:
    """One entry of the checker registry.

    Attributes:
        name: the name users give (``--checker``).
        summary: one line for ``--help`` and the docs.
        cache: the learned checker's options; None for the exact checker.
        exact_answers: whether the checker's verdicts equal the exact checker's (then the
            planner grows the same tree from the same seed).
    """

    name: str
    summary: str
    cache: CacheOptions | None
    exact_answers: bool = True


# The one checker registry: name -> how to build it.
CHECKERS: dict[str, CheckerSpec] = {spec.name: spec for spec in (
    CheckerSpec("classical", "Drake's exact SceneGraph checker", None),
    CheckerSpec("cached", "certified obstacle regions in front of the exact checker",
                CacheOptions(mode="certified")),
    CheckerSpec("seed", "the seed report's linearised regions (not sound; kept for comparison)",
                CacheOptions(mode="seed"), exact_answers=False),
    CheckerSpec("cached-free", "certified regions plus free-space certificates",
                CacheOptions(mode="certified", free_space=True)),
)}
CHECKER_NAMES = tuple(CHECKERS)


def checker_help() -> str:
    """``name (summary)`` for every registered checker, for ``--help`` texts."""
    return "; ".join(f"{s.name}: {s.summary}" for s in CHECKERS.values())


@dataclass(frozen=True)
class ProblemConfig:
    """How a problem's checkers are built.

    Attributes:
        edge_step: the planner's edge step (C-space metric units).
        verify_edge_step: edge step of the exact re-check of every returned path.
        verify_edge_check: how that re-check decides an edge's points (the verifier's
            ``edge_check``): ``"certified"``, most of them proved free by certified lower
            bounds of every pair's distance at a nearby point, the rest by Drake's collision
            check (the verdicts of checking each; docs/design.md, "The verifier's edges by
            certified bounds"); ``"points"``, each by Drake's collision check; or
            ``"clearance"``, proved by Drake's clearance instead: NOT sound (Drake's
            distances can overstate, by 12.5 mm seen), for measurements only.
        cache: options for the learned checkers, replacing the registry's (the mode and
            free-space switch still come from the checker's name); None: the registry's.
        drake_threads: Drake batch-check threads (None: ``HIGHFIVE_DRAKE_THREADS`` or 1).
    """

    edge_step: float = EDGE_STEP
    verify_edge_step: float = VERIFY_EDGE_STEP
    verify_edge_check: str = "certified"
    cache: CacheOptions | None = None
    drake_threads: int | None = None

    def __post_init__(self) -> None:
        if not self.edge_step > 0:
            raise ValueError(f"edge_step must be positive, got {self.edge_step}")
        if not self.verify_edge_step > 0:
            raise ValueError(f"verify_edge_step must be positive, got {self.verify_edge_step}")
        if self.verify_edge_check not in EDGE_CHECKS:
            raise ValueError(f"verify_edge_check must be one of {', '.join(EDGE_CHECKS)}, "
                             f"got {self.verify_edge_check!r}")


@dataclass
class Problem:
    """A scenario with its scene model, exact checker, chosen checker and verifier.

    Attributes:
        scenario: the scene and its missions.
        checker_name: the registry name of :attr:`checker`.
        config: how the checkers were built.
        exact: the exact checker (the learned checkers' fallback, the IK's checker).
        checker: the planner's checker (``exact`` itself for ``classical``).
        space: the configuration space (metric, interpolation, edge step).
        knowledge: the scenario every checker was built from: ``scenario`` with each
            unannounced obstacle replaced by its prediction (None: ``scenario`` itself).
    """

    scenario: Scenario
    checker_name: str
    config: ProblemConfig
    exact: ClassicalChecker
    checker: Checker
    space: ConfigurationSpace
    knowledge: Scenario | None = None
    _verifier: ClassicalChecker | None = field(default=None, repr=False)

    @property
    def known_scenario(self) -> Scenario:
        """The scenario as the planner knows it (what its checkers are built from)."""
        return self.scenario if self.knowledge is None else self.knowledge

    @property
    def model(self):
        """The scene model (one plant for every checker of the problem)."""
        return self.exact.model

    @property
    def verifier(self) -> ClassicalChecker:
        """The exact checker at ``config.verify_edge_step`` on the same scene model,
        deciding edges by ``config.verify_edge_check``."""
        if self._verifier is None:
            self._verifier = self.exact_checker(self.config.verify_edge_step,
                                                edge_check=self.config.verify_edge_check)
        return self._verifier

    def exact_checker(self, edge_step: float | None = None, *,
                      edge_check: str = "points") -> ClassicalChecker:
        """A new exact checker on the problem's scene model (its own counters)."""
        step = self.config.edge_step if edge_step is None else edge_step
        space = self.space if step == self.space.edge_step else make_space(self.scenario, step)
        return ClassicalChecker(self.known_scenario, scene_model=self.model, space=space,
                                threads=self.config.drake_threads, edge_check=edge_check)

    def new_checker(self, name: str | None = None, *, exact: ClassicalChecker | None = None,
                    **cache_overrides) -> Checker:
        """A fresh checker (own counters, empty cache) of the registry on this problem.

        Args:
            name: registry name (default: this problem's checker).
            exact: the exact checker to build on (default: a new one on the scene model).
            cache_overrides: fields of :class:`~highfive.collision.CacheOptions` to change
                (learned checkers only).
        """
        spec = _spec(self.checker_name if name is None else name)
        exact = self.exact_checker() if exact is None else exact
        if spec.cache is None:
            if cache_overrides:
                raise ValueError(f"checker {spec.name!r} takes no cache options")
            return exact
        options = _cache_options(spec, self.config, **cache_overrides)
        return CachedChecker(self.known_scenario, options, exact=exact)

    def goals(self, mission_index: int, rng: np.random.Generator, n: int = GOALS_PER_MISSION,
              *, t: float = 0.0) -> np.ndarray:
        """The mission's goal configurations: collision-free IK solutions for the palm.

        Raises:
            highfive.goals.NoGoalError: no attempt gave a valid, collision-free solution.
        """
        return goal_configurations(self.scenario, mission_index, rng, n, checker=self.exact,
                                   t=t)

    def planner(self, options: RRTStarOptions | None = None, *, checker: Checker | None = None,
                verifier=None, sampler=None) -> RRTStar:
        """RRT* with the problem's checker (or ``checker``), on that checker's space.

        Args:
            options: planner tunables.
            checker: another checker of the problem (default :attr:`checker`).
            verifier: the checker every solution must pass (default :attr:`verifier`;
                pass ``False`` for none).
            sampler: optional sampler (``sampler(rng, n) -> (n, 7)``).
        """
        checker = self.checker if checker is None else checker
        verifier = self.verifier if verifier is None else (verifier or None)
        return RRTStar(checker.space, checker, options=options, sampler=sampler,
                       verifier=verifier, velocity_limits=VELOCITY_LIMITS)


def _spec(name: str) -> CheckerSpec:
    try:
        return CHECKERS[name]
    except KeyError:
        raise ValueError(f"unknown checker {name!r} (known: {', '.join(CHECKERS)})") from None


def _cache_options(spec: CheckerSpec, config: ProblemConfig, **overrides) -> CacheOptions:
    base = config.cache if config.cache is not None else spec.cache
    # the registry's mode and free space, unless the caller overrides them too
    return dataclasses.replace(base, **{"mode": spec.cache.mode,
                                        "free_space": spec.cache.free_space, **overrides})


def make_problem(scenario: Scenario, checker: str = "cached-free",
                 config: ProblemConfig | None = None, *,
                 predictions: dict[str, Prediction] | None = None,
                 prediction_options: PredictionOptions | None = None) -> Problem:
    """Build the problem of a scenario with the registry's checker called ``checker``.

    Args:
        scenario: the true scenario.
        checker: registry name.
        config: how the checkers are built.
        predictions: the planner's predictions of the unannounced obstacles, by name
            (missing ones: where they stand at t = 0).
        prediction_options: margins and horizon bands of those predictions.

    Raises:
        ValueError: unknown checker name.
    """
    config = config or ProblemConfig()
    spec = _spec(checker)
    known = planning_view(scenario, predictions, prediction_options)
    exact = ClassicalChecker(known, edge_step=config.edge_step, threads=config.drake_threads)
    if spec.cache is None:
        chosen: Checker = exact
    else:
        chosen = CachedChecker(known, _cache_options(spec, config), exact=exact)
    return Problem(scenario, spec.name, config, exact, chosen, exact.space,
                   None if known is scenario else known)


def load_problem(scenario_name_or_file: str, seed: int | None, checker: str,
                 config: ProblemConfig | None = None) -> Problem:
    """The problem for a command-line tool: a scenario name or YAML file, and a checker.

    Raises:
        ValueError: one line naming the bad scenario, file or checker.
    """
    try:
        scenario = get_scenario(scenario_name_or_file, seed)
    except (ScenarioError, OSError) as error:
        raise ValueError(str(error)) from None
    return make_problem(scenario, checker, config)


"""Goal configurations for a high-five: Drake InverseKinematics on the scene's plant.

The goal set of a mission sits above the checkers: every IK solution is verified with
the exact checker of the scene (whose plant the IK also uses).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve

from highfive.constants import GOALS_PER_MISSION
from highfive.scene.geometry import targets
from highfive.space import wrap_angle


class NoGoalError(RuntimeError):
    """No collision-free configuration reaches the mission's target (an INVALID_GOAL)."""


def goal_configurations(scenario, mission_index: int, rng: np.random.Generator,
                        n: int = GOALS_PER_MISSION, *, checker,
                        max_attempts: int | None = None, t: float = 0.0,
                        angle_tolerance_deg: float = 15.0) -> np.ndarray:
    """Collision-free configurations whose palm meets the mission's target.

    Each solution puts the robot's palm centre within the mission's tolerance (default
    3 cm) of the target in front of the human's palm, with the robot's palm normal
    facing the human palm within ``angle_tolerance_deg``; each is verified with the
    exact checker at scene time ``t``.

    Args:
        scenario: the :class:`~highfive.scene.Scenario`.
        mission_index: which mission (0-based).
        rng: the source of random initial guesses (deterministic for a seed).
        n: how many distinct solutions to return.
        checker: the exact :class:`~highfive.collision.classical.ClassicalChecker` of the
            scene (its plant is the IK's).
        max_attempts: IK solves to try before giving up (default 25 * n).

    Returns:
        (k, 7) array, 1 <= k <= n, continuous joints wrapped to [-pi, pi).

    Raises:
        NoGoalError: no attempt produced a valid, collision-free solution.
    """
    target = targets(scenario)[mission_index]
    model = checker.model
    plant = model.plant
    context = plant.CreateDefaultContext()
    palm = plant.GetFrameByName("palm", model.robot_instance)
    world = plant.world_frame()
    tol = target.tolerance
    space = checker.space
    idx = model.robot_position_indices
    max_attempts = max_attempts or 25 * n
    solutions: list[np.ndarray] = []
    p = target.position
    for _attempt in range(max_attempts):
        if len(solutions) >= n:
            break
        ik = InverseKinematics(plant, context, with_joint_limits=True)
        q = ik.q()
        ik.AddPointToPointDistanceConstraint(palm, np.zeros(3), world, p, 0.0, 0.7 * tol)
        if np.linalg.norm(target.normal) > 0:
            ik.AddAngleBetweenVectorsConstraint(
                world, -target.normal, palm, np.array([1.0, 0.0, 0.0]), 0.0,
                math.radians(0.8 * angle_tolerance_deg))
        prog = ik.get_mutable_prog()
        prog.AddBoundingBoxConstraint(space.lower[:2], space.upper[:2], q[idx[:2]])
        guess = np.zeros(plant.num_positions())
        guess[idx] = space.sample(rng)
        heading = (target.normal[:2] if np.linalg.norm(target.normal) > 0
                   else rng.normal(size=2))
        heading = heading / max(np.linalg.norm(heading), 1e-9)
        radius = rng.uniform(0.4, 0.8)
        angle = rng.uniform(-0.8, 0.8)
        c, s = math.cos(angle), math.sin(angle)
        direction = np.array([c * heading[0] - s * heading[1], s * heading[0] + c * heading[1]])
        guess[idx[:2]] = np.clip(p[:2] + radius * direction, space.lower[:2], space.upper[:2])
        guess[idx[2]] = math.atan2(-direction[1], -direction[0]) + rng.uniform(-1.0, 1.0)
        result = Solve(prog, guess)
        if not result.is_success():
            continue
        sol = result.GetSolution(q)[idx]
        sol = np.where(space.continuous, wrap_angle(sol), sol)
        if not space.contains(sol)[0] or not checker.is_config_free(sol, t):
            continue
        if any(space.distance(sol, s_) < 0.05 for s_ in solutions):
            continue
        solutions.append(sol)
    if not solutions:
        raise NoGoalError(f"{scenario.name}: mission {mission_index}: no collision-free "
                          f"configuration puts the palm within {tol} m of the target "
                          f"{np.round(p, 3).tolist()} ({max_attempts} IK attempts)")
    return np.array(solutions)

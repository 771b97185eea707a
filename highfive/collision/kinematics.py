"""Vectorised kinematics of the robot's bodies for the cache: body axes, joint axes,
Jacobians of points on a body's axis, and configuration-independent lever arms.

Joint j (0-based) moves body k when j <= BODY_LAST_JOINT[k]. q1, q2 translate the
whole robot (Jacobian columns e_x, e_y, no curvature); q3..q7 are revolute.
"""

from __future__ import annotations

import numpy as np

from highfive.robot.model import (
    BASE_RADIUS,
    BODY_LAST_JOINT,
    BODY_NAMES,
    COLUMN_RADIUS,
    HAND_SIZE,
    LINK_LENGTHS,
    LINK_RADIUS,
    dh_frames,
)

L = LINK_LENGTHS
# DH frame (index into dh_frames) whose z axis / origin is joint j's axis (j = 2..6).
JOINT_FRAME = {2: 0, 3: 1, 4: 2, 5: 3, 6: 5}
# Each body's axis: from the origin of frame a to the origin of frame b.
BODY_AXIS_FRAMES = {"upper_arm": (1, 2), "forearm": (2, 3), "wrist": (3, 4), "hand": (5, 6),
                    "column": (0, 1)}
# Radius of the largest ball around an axis point that stays inside the body (the
# stroke is kept this far from the body's ends).
BODY_INNER_RADIUS = {"column": COLUMN_RADIUS, "upper_arm": LINK_RADIUS, "forearm": LINK_RADIUS,
                     "wrist": LINK_RADIUS, "hand": HAND_SIZE[0] / 2, "base": BASE_RADIUS}
# Largest distance of any point of the body from its axis.
BODY_OUTER_RADIUS = {"base": BASE_RADIUS, "column": COLUMN_RADIUS, "upper_arm": LINK_RADIUS,
                     "forearm": LINK_RADIUS, "wrist": LINK_RADIUS,
                     "hand": float(np.hypot(HAND_SIZE[0] / 2, HAND_SIZE[1] / 2))}
BODY_LENGTH = {"base": L["l0"], "column": L["l1"], "upper_arm": L["l2"], "forearm": L["l3"],
               "wrist": L["l4"], "hand": L["l5"]}
ARM_BODIES = ("upper_arm", "forearm", "wrist", "hand")
# chain lengths from the shoulder (on the yaw axis) to the start of each arm body
_START_FROM_SHOULDER = {"upper_arm": 0.0, "forearm": L["l2"], "wrist": L["l2"] + L["l3"],
                        "hand": L["l2"] + L["l3"] + L["l4"]}
# chain length from joint j's origin to the shoulder-relative start of each arm body
_JOINT_FROM_SHOULDER = {2: 0.0, 3: 0.0, 4: L["l2"], 5: L["l2"] + L["l3"],
                        6: L["l2"] + L["l3"] + L["l4"]}


def axis_lever(body: str, joint: int, t_max: float) -> float:
    """Bound on the distance from revolute joint ``joint``'s axis to any point of the
    body's axis at stroke <= t_max, valid for every configuration (chain lengths).

    Joint q3's axis is the vertical through the shoulder, so chain lengths are counted
    from the shoulder; q7 is the hand's own axis, so hand axis points have lever 0.
    """
    if joint > BODY_LAST_JOINT[body]:
        return 0.0
    if body == "hand" and joint == 6:
        return 0.0
    start = _START_FROM_SHOULDER[body] - _JOINT_FROM_SHOULDER[joint]
    return max(start, 0.0) + t_max


def lever_arms() -> np.ndarray:
    """R (7, 6): R[j, k] bounds how far any point of body k moves per unit of |dq_j|.

    1 for the prismatic base joints; for a revolute joint, the largest distance of a
    point of body k from the joint's axis (chain length plus body radius); 0 for joints
    that do not move the body.
    """
    R = np.zeros((7, len(BODY_NAMES)))
    for k, body in enumerate(BODY_NAMES):
        R[0, k] = R[1, k] = 1.0
        if body in ("base", "column"):
            R[2, k] = BODY_OUTER_RADIUS[body]
            continue
        for j in range(2, BODY_LAST_JOINT[body] + 1):
            R[j, k] = axis_lever(body, j, BODY_LENGTH[body]) + BODY_OUTER_RADIUS[body]
        if body == "hand":
            R[6, k] = BODY_OUTER_RADIUS["hand"] + 1e-9
    return R


LEVER_ARMS = lever_arms()


def body_axis(q: np.ndarray, body: str):
    """Start point p0 (3,), unit axis u (3,) and the frames of body ``body`` at q (7,)."""
    frames = dh_frames(q)
    a, b = BODY_AXIS_FRAMES[body]
    p0 = frames[a][:3, 3]
    if body == "hand":
        u = frames[5][:3, 2]
    else:
        d = frames[b][:3, 3] - p0
        u = d / np.linalg.norm(d)
    return p0, u, frames


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross is slow for single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def point_jacobian(frames, x: np.ndarray, last_joint: int) -> np.ndarray:
    """d x / d q (3, 7) for a point x rigidly attached after joint ``last_joint``."""
    J = np.zeros((3, 7))
    J[0, 0] = 1.0
    J[1, 1] = 1.0
    for j in range(2, last_joint + 1):
        F = frames[JOINT_FRAME[j]]
        J[:, j] = cross(F[:3, 2], x - F[:3, 3])
    return J


def axis_jacobian(frames, u: np.ndarray, last_joint: int) -> np.ndarray:
    """d u / d q (3, 7) of a unit axis attached after joint ``last_joint``."""
    J = np.zeros((3, 7))
    for j in range(2, last_joint + 1):
        J[:, j] = cross(frames[JOINT_FRAME[j]][:3, 2], u)
    return J

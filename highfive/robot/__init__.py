"""The robot: URDF path, link lengths, joint metadata, DH kinematics.

The high-five goal IK needs the scene's plant and the exact checker, so it lives above
them, in :mod:`highfive.goals`.
"""

from __future__ import annotations

from highfive.robot.model import (
    BODY_LAST_JOINT,
    BODY_NAMES,
    CONTINUOUS,
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    LINK_LENGTHS,
    LINK_RADIUS,
    NUM_JOINTS,
    PRISMATIC,
    URDF_PATH,
    VELOCITY_LIMITS,
    dh_forward_kinematics,
    dh_frames,
    palm_pose,
)

__all__ = [
    "BODY_LAST_JOINT", "BODY_NAMES", "CONTINUOUS", "JOINT_LOWER", "JOINT_NAMES", "JOINT_UPPER",
    "LINK_LENGTHS", "LINK_RADIUS", "NUM_JOINTS", "PRISMATIC", "URDF_PATH", "VELOCITY_LIMITS",
    "dh_forward_kinematics", "dh_frames", "palm_pose",
]


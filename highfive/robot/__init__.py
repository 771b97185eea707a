"""The robot: URDF path, link lengths, joint metadata, DH kinematics, high-five IK."""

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
    "dh_forward_kinematics", "dh_frames", "goal_configurations", "palm_pose",
]


def goal_configurations(*args, **kwargs):
    """See :func:`highfive.robot.ik.goal_configurations` (imported lazily: needs Drake)."""
    from highfive.robot.ik import goal_configurations as _impl

    return _impl(*args, **kwargs)

"""The seed's mobile manipulator (Table I): link lengths, joints, DH kinematics.

The URDF in ``models/highfive.urdf`` is generated from the constants here by
``python -m highfive.robot.urdf`` so that the two can never drift apart; a test
checks that the committed file equals what the generator writes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[2]
MODELS_DIR = REPO_ROOT / "models"
URDF_PATH = MODELS_DIR / "highfive.urdf"
PACKAGE_XML = MODELS_DIR / "package.xml"

LINK_LENGTHS: dict[str, float] = {
    "l0": 0.5,  # floor to base frame (top of the base cylinder), metres
    "l1": 0.3,  # base frame to shoulder (column), metres
    "l2": 0.5,  # upper arm, metres
    "l3": 0.25,  # forearm, metres
    "l4": 0.125,  # wrist link, metres
    "l5": 0.1,  # wrist frame to the end of the hand (frame ``ee``), metres
}
BASE_RADIUS = 0.2
COLUMN_RADIUS = 0.05
LINK_RADIUS = 0.025
HAND_SIZE = (0.01, 0.05, 0.1)  # thickness (x), width (y), length (z) in the hand frame, metres

NUM_JOINTS = 7
JOINT_NAMES = tuple(f"q{i}" for i in range(1, 8))
# Joint limits in SI units; +-inf for the continuous joints (compared on S^1) and for
# the base translation (bounded by each scene's workspace instead).
JOINT_LOWER = np.array([-np.inf, -np.inf, -np.inf, -2.0, -2.5, -2.0, -np.inf])
JOINT_UPPER = np.array([np.inf, np.inf, np.inf, 2.0, 2.5, 2.0, np.inf])
CONTINUOUS = np.array([False, False, True, False, False, False, True])
PRISMATIC = np.array([True, True, False, False, False, False, False])
# Joint speed limits used to time-parametrise paths (m/s for q1, q2; rad/s otherwise).
VELOCITY_LIMITS = np.array([0.5, 0.5, 1.0, 1.0, 1.0, 1.5, 2.0])

# Robot bodies in chain order, with the last joint (0-based index) that moves each.
BODY_NAMES = ("base", "column", "upper_arm", "forearm", "wrist", "hand")
BODY_LAST_JOINT = {"base": 2, "column": 2, "upper_arm": 3, "forearm": 4, "wrist": 5, "hand": 6}


@dataclass(frozen=True)
class DHRow:
    """One row of Table I: theta = offset + q[joint] (joint None: fixed)."""

    d: float
    theta_offset: float
    r: float
    alpha: float
    joint: int | None


def dh_table(lengths: dict[str, float] | None = None) -> list[DHRow]:
    """Table I of the seed, rows 1, 2, 3, 4-I, 4-II, 5."""
    L = LINK_LENGTHS if lengths is None else lengths
    half_pi = np.pi / 2
    return [
        DHRow(L["l1"], half_pi, 0.0, half_pi, 2),
        DHRow(0.0, half_pi, L["l2"], half_pi, 3),
        DHRow(0.0, 0.0, L["l3"], 0.0, 4),
        DHRow(0.0, 0.0, L["l4"], 0.0, 5),
        DHRow(0.0, half_pi, 0.0, half_pi, None),
        DHRow(L["l5"], 0.0, 0.0, 0.0, 6),
    ]


def dh_transform(d: float, theta, r: float, alpha: float) -> np.ndarray:
    """Seed eq. (1): Rot_z(theta) Trans_z(d) Trans_x(r) Rot_x(alpha).

    ``theta`` may be an array of shape (n,); the result then has shape (n, 4, 4).
    """
    theta = np.asarray(theta, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    T = np.zeros(theta.shape + (4, 4))
    T[..., 0, 0] = ct
    T[..., 0, 1] = -st * ca
    T[..., 0, 2] = st * sa
    T[..., 0, 3] = r * ct
    T[..., 1, 0] = st
    T[..., 1, 1] = ct * ca
    T[..., 1, 2] = -ct * sa
    T[..., 1, 3] = r * st
    T[..., 2, 1] = sa
    T[..., 2, 2] = ca
    T[..., 2, 3] = d
    T[..., 3, 3] = 1.0
    return T


def base_transform(q) -> np.ndarray:
    """Seed eq. (2): the base frame at (q1, q2, l0), axes parallel to the world's."""
    q = np.asarray(q, dtype=float)
    T = np.zeros(q.shape[:-1] + (4, 4))
    T[..., 0, 0] = T[..., 1, 1] = T[..., 2, 2] = T[..., 3, 3] = 1.0
    T[..., 0, 3] = q[..., 0]
    T[..., 1, 3] = q[..., 1]
    T[..., 2, 3] = LINK_LENGTHS["l0"]
    return T


_DH_ROWS: list[DHRow] = []  # dh_table() of the default lengths, made once


def _dh_transform_one(d: float, theta, r: float, alpha: float) -> np.ndarray:
    """:func:`dh_transform` of one angle: the same entries, the same operations."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, r * ct],
                     [st, ct * ca, -ct * sa, r * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def dh_frames(q) -> list[np.ndarray]:
    """World poses of DH frames 0 (base), 1, 2, 3, 4-I, 4-II and 5 (``ee``).

    Args:
        q: configuration(s), shape (7,) or (n, 7); radians and metres.

    Returns:
        Seven homogeneous transforms, each (4, 4) or (n, 4, 4).
    """
    q = np.asarray(q, dtype=float)
    if not _DH_ROWS:
        _DH_ROWS.extend(dh_table())
    T = base_transform(q)
    frames = [T]
    if q.ndim == 1:  # one configuration: no broadcasting, one array per transform
        for row in _DH_ROWS:
            theta = row.theta_offset + (q[row.joint] if row.joint is not None else 0.0)
            T = T @ _dh_transform_one(row.d, np.float64(theta), row.r, row.alpha)
            frames.append(T)
        return frames
    for row in _DH_ROWS:
        theta = row.theta_offset + (q[..., row.joint] if row.joint is not None else 0.0)
        theta = np.broadcast_to(theta, q.shape[:-1])
        T = T @ dh_transform(row.d, theta, row.r, row.alpha)
        frames.append(T)
    return frames


def dh_forward_kinematics(q) -> np.ndarray:
    """Pose of the hand frame ``ee`` in world: the full DH product of Table I.

    Args:
        q: configuration(s), shape (7,) or (n, 7).

    Returns:
        X_WE as a (4, 4) (or (n, 4, 4)) homogeneous transform.
    """
    return dh_frames(q)[-1]


def palm_pose(q) -> tuple[np.ndarray, np.ndarray]:
    """Centre of the hand's palm and its outward normal, in world, for q of shape (..., 7)."""
    X_WE = dh_forward_kinematics(q)
    p_WP = X_WE[..., :3, 3] - X_WE[..., :3, 2] * (LINK_LENGTHS["l5"] / 2)
    n_W = X_WE[..., :3, 0]
    return p_WP, n_W

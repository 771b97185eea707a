from __future__ import annotations

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from highfive.robot import JOINT_NAMES, LINK_LENGTHS, URDF_PATH, dh_forward_kinematics
from highfive.robot.model import dh_frames
from highfive.robot.urdf import generate_urdf


def _plant():
    plant = MultibodyPlant(0.0)
    (instance,) = Parser(plant).AddModels(str(URDF_PATH))
    plant.Finalize()
    return plant, instance


def test_committed_urdf_is_generated():
    assert URDF_PATH.read_text() == generate_urdf()


def test_joints_named_and_typed():
    plant, instance = _plant()
    kinds = [plant.GetJointByName(n, instance).type_name() for n in JOINT_NAMES]
    assert kinds == ["prismatic", "prismatic", "revolute", "revolute", "revolute", "revolute",
                     "revolute"]
    for n in ("q3", "q7"):
        j = plant.GetJointByName(n, instance)
        assert np.isinf(j.position_lower_limits()[0]) and np.isinf(j.position_upper_limits()[0])
    for n in ("q4", "q5", "q6"):
        j = plant.GetJointByName(n, instance)
        assert np.all(np.isfinite(j.position_lower_limits()))


def test_dh_product_equals_drake_ee_pose():
    plant, instance = _plant()
    context = plant.CreateDefaultContext()
    ee = plant.GetFrameByName("ee", instance)
    idx = [plant.GetJointByName(n, instance).position_start() for n in JOINT_NAMES]
    rng = np.random.default_rng(7)
    Q = rng.uniform(-2.0, 2.0, size=(1200, 7))
    Q[:, 0:2] *= 2.0
    Q[:, 2] = rng.uniform(-12.0, 12.0, 1200)  # continuous joints far outside [-pi, pi]
    Q[:, 6] = rng.uniform(-12.0, 12.0, 1200)
    X_dh = dh_forward_kinematics(Q)
    worst = 0.0
    for q, X in zip(Q, X_dh, strict=True):
        full = np.zeros(plant.num_positions())
        full[idx] = q
        plant.SetPositions(context, full)
        X_WE = plant.CalcRelativeTransform(context, plant.world_frame(), ee).GetAsMatrix4()
        worst = max(worst, float(np.abs(X_WE - X).max()))
    assert worst < 1e-9


def test_zero_configuration_points_the_arm_straight_up():
    X = dh_forward_kinematics(np.zeros(7))
    assert np.allclose(X[:3, 3], [0, 0, sum(LINK_LENGTHS.values())])


def test_dh_batch_matches_single():
    rng = np.random.default_rng(0)
    Q = rng.normal(size=(5, 7))
    batch = dh_forward_kinematics(Q)
    for q, X in zip(Q, batch, strict=True):
        assert np.allclose(dh_forward_kinematics(q), X)


def test_dh_frames_of_one_configuration_equal_the_batched_ones():
    """The single-configuration path of dh_frames (no broadcasting) gives the batched
    path's transforms bit for bit, at the awkward angles too."""
    rng = np.random.default_rng(3)
    Q = rng.uniform(-4.0, 4.0, (500, 7))
    Q[::5, 2:] = np.pi
    Q[1::5, 2:] = -np.pi / 2
    Q[2::5, 2:] = -0.0
    batched = dh_frames(Q)
    for k, q in enumerate(Q):
        for one, many in zip(dh_frames(q), batched, strict=True):
            assert one.shape == (4, 4)
            assert one.tobytes() == many[k].tobytes()

"""The compiled chain kinematics and IK against MuJoCo's kinematics and the NumPy IK."""

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.sim.kinematics import chain_site_jacobian, chain_site_pose, site_chain
from hiddenkin.sim.reference import FrankaReferenceIK, gripper_joint_targets


def _random_config(scene, rng):
    robot = scene.robot
    d = mujoco.MjData(scene.model)
    d.qpos[:] = scene.model.qpos0
    lo, hi = robot.lo, robot.hi
    d.qpos[robot.ik_qpos] = rng.uniform(lo, hi)
    mujoco.mj_kinematics(scene.model, d)
    mujoco.mj_comPos(scene.model, d)
    return d


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_site_pose_and_jacobian_match_mujoco(door_franka, seed):
    m, robot = door_franka.model, door_franka.robot
    d = _random_config(door_franka, np.random.default_rng(seed))
    chain = site_chain(m, robot.ee_site_id)
    x, q = chain_site_pose(chain, d.qpos)
    np.testing.assert_allclose(x, d.site_xpos[robot.ee_site_id], atol=1e-12)
    ref_q = np.empty(4)
    mujoco.mju_mat2Quat(ref_q, d.site_xmat[robot.ee_site_id])
    ref_q *= np.sign(ref_q[0])
    np.testing.assert_allclose(q, ref_q, atol=1e-9)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, robot.ee_site_id)
    dofs = m.jnt_dofadr[np.searchsorted(m.jnt_qposadr, chain.jnt_qposadr)]
    jac = chain_site_jacobian(chain, d.qpos)
    np.testing.assert_allclose(jac[:3], jacp[:, dofs], atol=1e-12)
    np.testing.assert_allclose(jac[3:], jacr[:, dofs], atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), far=st.booleans())
def test_ik_matches_reference(door_franka, seed, far):
    """Same joint targets as the MuJoCo/NumPy path, near and far targets (clipped steps,
    frozen limit joints)."""
    rng = np.random.default_rng(seed)
    robot = door_franka.robot
    d = _random_config(door_franka, rng)
    pos, quat = robot.ee_pose(d)
    pos = pos + rng.normal(0, 0.3 if far else 0.02, 3)
    quat = quat + rng.normal(0, 0.5 if far else 0.05, 4)
    quat /= np.linalg.norm(quat)
    np.testing.assert_allclose(
        robot.ik(d, pos, quat), FrankaReferenceIK(robot)(d, pos, quat), atol=1e-9
    )


def test_chain_rejects_addresses_off_the_chain(door_franka):
    chain = site_chain(door_franka.model, door_franka.robot.ee_site_id)
    assert len(chain.jnt_qposadr) == 9
    with pytest.raises(ValueError, match="not on the chain"):
        chain.index_of(np.array([door_franka.target_qpos_adr]))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_gripper_targets_match_reference(door_gripper, seed):
    """The compiled closed-form gripper targets equal the NumPy ones, including the
    choice between the two Euler solutions and the unwrapping next to the current angles."""
    rng = np.random.default_rng(seed)
    robot = door_gripper.robot
    d = mujoco.MjData(door_gripper.model)
    d.qpos[robot.qpos_adr[3:6]] = rng.uniform(-7, 7, 3)
    pos = rng.normal(0, 1.0, 3)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    np.testing.assert_allclose(
        robot.joint_targets(d, pos, quat), gripper_joint_targets(robot, d, pos, quat), atol=1e-9
    )

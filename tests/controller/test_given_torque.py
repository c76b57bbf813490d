"""The inverse dynamics with a joint whose torque is given (unpowered: the patient's alone)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controller.inner_loop import SoleLimits, inverse_dynamics
from controller.jacobians import constrained_basis, partition
from controller.kinematics import N_BASE, NominalModel
from controller.messages import JOINT_NAMES
from sim.body import build_body

SUPPORT = 0  # single stance on the left foot
KNEE = JOINT_NAMES.index("knee_r")  # the swinging leg's knee, unpowered


def _single_stance_dynamics(body, q, tau_joints):
    """Pinocchio's constrained dynamics at rest with the left sole fixed (6-D)."""
    model = body.model
    data = model.createData()
    sole = model.frames[model.getFrameId("foot_l_sole")]
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    contacts = pin.StdVec_RigidConstraintModel()
    contacts.append(
        pin.RigidConstraintModel(
            pin.ContactType.CONTACT_6D, model, sole.parentJoint, sole.placement, lwa
        )
    )
    datas = pin.StdVec_RigidConstraintData()
    datas.append(contacts[0].createData())
    pin.initConstraintDynamics(model, data, contacts, datas)
    settings = pin.ProximalSettings(1e-12, 1e-10, 50)
    tau = np.concatenate([np.zeros(6), tau_joints])
    return pin.constraintDynamics(model, data, q, np.zeros(18), tau, contacts, datas, settings)


def _standing_on_the_left_foot():
    """A balanced single-stance pose, its nominal kinematics and basis, and a demand (12,)."""
    body = build_body()
    q = body.neutral_standing()
    q[7 + JOINT_NAMES.index("hip_y_r")] = -0.3  # the right thigh forward, its knee flexed
    q[7 + JOINT_NAMES.index("knee_r")] = 0.6
    for name, angle in (("hip_x_l", -0.2), ("ankle_x_l", 0.2), ("hip_x_r", -0.2)):
        q[7 + JOINT_NAMES.index(name)] = angle  # the left sole under the COG: balanced
    kin = NominalModel(body.model).update(q, np.zeros(18))
    basis = constrained_basis(kin, partition((SUPPORT,)))
    limits = SoleLimits(body.foot.length_m / 2, body.foot.width_m / 2)
    accel_ind = np.random.default_rng(5).normal(0.0, 0.3, 12)  # [rad/s²]
    return body, q, kin, basis, limits, accel_ind


def test_a_given_joint_torque_is_held_and_its_joint_takes_the_motion_that_torque_makes():
    body, q, kin, basis, limits, accel_ind = _standing_on_the_left_foot()
    share = np.array([1.0, 0.0])
    free_tau, _, free_correction = inverse_dynamics(kin, basis, accel_ind, share, limits)
    assert np.linalg.norm(free_correction) < 1e-9  # feasible as demanded with every joint powered
    given = -20.0  # [N·m], the patient's knee torque (extending)
    assert abs(free_tau[KNEE] - given) > 20.0
    tau, _, delta = inverse_dynamics(
        kin, basis, accel_ind, share, limits, given_torque=((KNEE,), np.array([given]))
    )
    correction = np.linalg.norm(delta)
    assert tau[KNEE] == pytest.approx(given, abs=1e-9)
    a = _single_stance_dynamics(body, q, tau)
    planned = basis.S @ accel_ind + basis.drift
    others = [N_BASE + j for j in range(12) if j != KNEE]
    # The knee falls as its own torque lets it; every other joint keeps its demanded motion.
    np.testing.assert_allclose(a[others], planned[others], atol=0.02 * correction)
    assert abs(a[N_BASE + KNEE] - planned[N_BASE + KNEE]) == pytest.approx(correction, rel=0.02)

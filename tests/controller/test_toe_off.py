"""Toe-off: the rear foot's hinge contact on its toe line, in the basis and the inverse dynamics.

The check of the dynamics runs Pinocchio's own constrained dynamics with the rear foot held only
at its two toe corners (3-D point contacts) and the front sole fixed (6-D): the torques of the
controller's inverse dynamics must produce the accelerations it planned.
"""

import numpy as np
import pinocchio as pin
import pytest

from controller.inner_loop import SoleLimits, inverse_dynamics
from controller.jacobians import constrained_basis, partition
from controller.kinematics import NominalModel
from controller.messages import JOINT_NAMES
from sim.body import build_body

RECEIVING = 0  # the left foot takes the load, the right one rolls on its toe
REAR = 1 - RECEIVING


@pytest.fixture(scope="module")
def body():
    return build_body()


def _heel_up_posture(body, pitch_rad: float) -> np.ndarray:
    """Left foot ahead and flat, right foot behind with its heel raised by ``pitch_rad``."""
    q = body.neutral_standing()
    angles = {"hip_y_l": -0.25, "knee_l": 0.2, "ankle_y_l": 0.05, "hip_y_r": 0.2, "knee_r": 0.5}
    angles["ankle_y_r"] = -0.7 + pitch_rad
    for name, value in angles.items():
        q[7 + JOINT_NAMES.index(name)] = value
    return q


def test_the_toe_contact_frees_only_the_pitch_about_the_toe_line(body):
    nominal = NominalModel(body.model)
    toe_x = body.foot.length_m / 2
    rng = np.random.default_rng(3)
    q = _heel_up_posture(body, 0.15)
    part = partition((0, 1), RECEIVING, toe_off=True)
    assert len(part.independent) == 7 and JOINT_NAMES.index("ankle_y_r") in part.independent
    kin = nominal.update(q, np.zeros(18))
    basis = constrained_basis(kin, part, toe_x)
    assert basis.contact_jacobian.shape == (11, 18) and basis.condition < 100.0
    eps = 1e-7
    before = nominal.sole_placements(q)
    pitch_rates = []
    for _ in range(5):
        v = basis.S @ rng.normal(0.0, 1.0, 7)
        after = nominal.sole_placements(pin.integrate(nominal.model, q, eps * v))
        front = pin.log6(before[RECEIVING].inverse() * after[RECEIVING]).vector / eps
        assert np.linalg.norm(front) < 1e-5 * np.linalg.norm(v)
        toe = lambda placement: placement.act(np.array([toe_x, 0.0, 0.0]))  # noqa: E731
        assert np.linalg.norm(toe(after[REAR]) - toe(before[REAR])) / eps < 1e-5 * np.linalg.norm(v)
        rotation = pin.log3(before[REAR].rotation.T @ after[REAR].rotation) / eps
        assert abs(rotation[0]) + abs(rotation[2]) < 1e-5 * np.linalg.norm(v)
        pitch_rates.append(abs(rotation[1]))
    assert max(pitch_rates) > 0.1  # the heel does move


def _toe_corner_dynamics(body, q, v, tau_joints):
    """Accelerations and contact forces of Pinocchio's constrained dynamics: front sole 6-D, rear
    foot at its two toe corners (3-D each)."""
    model = body.model
    data = model.createData()
    contacts = pin.StdVec_RigidConstraintModel()
    front = model.frames[model.getFrameId(f"foot_{'lr'[RECEIVING]}_sole")]
    rear = model.frames[model.getFrameId(f"foot_{'lr'[REAR]}_sole")]
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    contacts.append(
        pin.RigidConstraintModel(
            pin.ContactType.CONTACT_6D, model, front.parentJoint, front.placement, lwa
        )
    )
    half_l, half_w = body.foot.length_m / 2, body.foot.width_m / 2
    for y in (half_w, -half_w):
        corner = rear.placement * pin.SE3(np.eye(3), np.array([half_l, y, 0.0]))
        contacts.append(
            pin.RigidConstraintModel(
                pin.ContactType.CONTACT_3D, model, rear.parentJoint, corner, lwa
            )
        )
    datas = pin.StdVec_RigidConstraintData()
    for c in contacts:
        datas.append(c.createData())
    pin.initConstraintDynamics(model, data, contacts, datas)
    settings = pin.ProximalSettings(1e-12, 1e-10, 50)
    tau = np.concatenate([np.zeros(6), tau_joints])
    a = pin.constraintDynamics(model, data, q, v, tau, contacts, datas, settings)
    return a.copy(), data.lambda_c.copy()


def test_inverse_dynamics_on_the_toe_line_gives_the_planned_motion(body):
    nominal = NominalModel(body.model)
    toe_x = body.foot.length_m / 2
    q = _heel_up_posture(body, 0.15)
    part = partition((0, 1), RECEIVING, toe_off=True)
    kin = nominal.update(q, np.zeros(18))
    basis = constrained_basis(kin, part, toe_x)
    limits = SoleLimits(body.foot.length_m / 2, body.foot.width_m / 2)
    accel_ind = np.array([0.2, -0.1, 0.1, 0.2, 0.0, -0.1, 0.5])  # [rad/s²]
    share = np.array([0.6, 0.4])
    tau, wrenches, delta = inverse_dynamics(kin, basis, accel_ind, share, limits)
    correction = np.linalg.norm(delta)
    assert correction < 1e-3  # (nearly) feasible as demanded
    # The rear sole's centre of pressure lies on its toe line: x = half length in its frame.
    rear = wrenches[REAR]
    local_moment = kin.sole_rotation[REAR].T @ rear[3:]
    local_force = kin.sole_rotation[REAR].T @ rear[:3]
    assert -local_moment[1] / local_force[2] == pytest.approx(toe_x, abs=1e-9)
    assert rear[2] > 0.2 * body.total_mass_kg * 9.81
    a, forces = _toe_corner_dynamics(body, q, np.zeros(18), tau)
    planned = basis.S @ accel_ind + basis.drift
    np.testing.assert_allclose(a, planned, atol=2 * correction + 1e-4)
    np.testing.assert_allclose(
        forces[2] + forces[8] + forces[11], rear[2] + wrenches[RECEIVING][2], rtol=1e-3
    )

"""The inverse dynamics with torque bounds: the CoP programme keeps every driven joint's torque
between them, and the motion it plans is the one those torques make on the plant's dynamics."""

from __future__ import annotations

import numpy as np
import pytest

from controller.inner_loop import inverse_dynamics
from controller.kinematics import N_BASE
from controller.messages import JOINT_NAMES
from tests.controller.test_given_torque import _single_stance_dynamics, _standing_on_the_left_foot


def test_a_bounded_joint_stays_in_its_bounds_and_the_others_take_the_correction() -> None:
    body, q, kin, basis, limits, accel_ind = _standing_on_the_left_foot()
    share = np.array([1.0, 0.0])
    free_tau, _, free_correction = inverse_dynamics(kin, basis, accel_ind, share, limits)
    assert np.linalg.norm(free_correction) < 1e-9  # feasible as demanded without bounds
    hip = JOINT_NAMES.index("hip_x_l")  # the stance hip, which holds the body sideways
    upper = np.full(12, 1000.0)
    upper[hip] = free_tau[hip] - 20.0  # 20 N·m less than the demand needs
    lower = upper - 2000.0
    tau, wrench, delta = inverse_dynamics(
        kin, basis, accel_ind, share, limits, torque_bounds_nm=(lower, upper)
    )
    assert tau[hip] == pytest.approx(upper[hip], abs=1e-9)  # the bound is met, and binds
    assert np.all(tau <= upper + 1e-9) and np.all(tau >= lower - 1e-9)
    assert np.linalg.norm(delta) > 0.1  # [rad/s²]: the motion gave way
    assert wrench[0][2] > limits.min_normal_force_n
    a = _single_stance_dynamics(body, q, tau)
    planned = basis.S @ (accel_ind + delta) + basis.drift
    np.testing.assert_allclose(a[N_BASE:], planned[N_BASE:], atol=1e-6 * np.abs(planned).max())


def test_bounds_that_cannot_all_be_met_give_way_to_the_contact() -> None:
    """When no motion meets every torque bound together with the sole's wrench cone (here a
    knee asked for at least 10 N·m more than its upper bound), the programme drops the torque
    rows rather than plan a sole wrench outside its cone; the supervisor then clips the command."""
    _, _, kin, basis, limits, accel_ind = _standing_on_the_left_foot()
    share = np.array([1.0, 0.0])
    free_tau, free_wrench, _ = inverse_dynamics(kin, basis, accel_ind, share, limits)
    knee = JOINT_NAMES.index("knee_l")
    upper = np.full(12, 1000.0)
    lower = -upper
    upper[knee], lower[knee] = 0.0, 10.0
    tau, wrench, delta = inverse_dynamics(
        kin, basis, accel_ind, share, limits, torque_bounds_nm=(lower, upper)
    )
    np.testing.assert_allclose(tau, free_tau, atol=1e-9)
    np.testing.assert_allclose(wrench, free_wrench, atol=1e-9)
    assert np.linalg.norm(delta) < 1e-9

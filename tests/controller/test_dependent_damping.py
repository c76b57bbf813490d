"""The dependent joints' damping: 60 N·m·s/rad on the heavy joints, at most 160 /s of its own
inertia on a light one, so that a foot which unloads cannot ring behind delayed joint rates."""

from __future__ import annotations

import numpy as np
import pytest

from controller.inner_loop import InnerLoopGains, dependent_damping
from controller.jacobians import constrained_basis, partition
from controller.kinematics import N_BASE, NominalModel
from controller.messages import JOINT_NAMES, N_JOINTS
from sim.body import build_body


def test_each_dependent_joint_is_damped_at_most_at_its_rate_cap() -> None:
    body = build_body()
    kin = NominalModel(body.model).update(body.neutral_standing(), np.zeros(18))
    basis = constrained_basis(kin, partition((0, 1), 0))  # the left foot receives the load
    gains = InnerLoopGains()
    v = np.zeros(N_BASE + N_JOINTS)
    v[basis.partition.dependent_columns[N_BASE:]] = 1.0  # every dependent joint 1 rad/s too fast
    tau = dependent_damping(kin, basis, gains, np.zeros(N_JOINTS), v)
    inertia = np.diag(kin.mass_matrix)[N_BASE:]
    damping = {JOINT_NAMES[j]: -tau[j] for j in basis.partition.dependent_joints}
    assert set(damping) == {"hip_x_l", "hip_z_r", "hip_x_r", "hip_y_r", "ankle_y_r", "ankle_x_r"}
    for name in ("hip_x_l", "hip_x_r", "hip_y_r"):  # 8.5-8.6 kg·m²: the cap does not bind
        assert damping[name] == pytest.approx(gains.dependent_damping_nms)
    for name in ("ankle_y_r", "ankle_x_r", "hip_z_r"):  # 0.04-0.2 kg·m²: 160 /s of it
        rate = damping[name] / inertia[JOINT_NAMES.index(name)]
        assert rate == pytest.approx(gains.dependent_damping_rate_per_s)
        assert damping[name] < 0.6 * gains.dependent_damping_nms
    assert not tau[list(basis.partition.independent_joints)].any()

"""The admittance stage, block 22 ([0118]-[0127], claim 15): patient torque -> joint velocity.

θ̇_patient = Y·τ_intent on the independent joints. Dependent joints have no motion of their own,
so the torques on all joints are averaged into an equivalent admittance ([0126]):

    θ̇_ind = Y [I + J_θdepᵀ J_θdep]⁻¹ [T_ind + J_θdepᵀ T_dep]

Y [rad/(s·N·m)] is common to all joints; Y = 0 is a stiff exoskeleton.

τ_intent is the part of τ_EMG the patient means as a wish to move, not all of it
(`PatientIntent`). While walking, most of a patient's τ_EMG helps carry the programmed motion:
the stance hip_x torque of up to 135 N·m that holds the pelvis up is part of what the inverse
dynamics demands at that joint, and the motors already supply only the rest of it. Yielding to
it turned a held posture into a drift (0.25 rad/s of stance hip abduction at Y = 0.002; the
10-stride `hemiparetic-left` walk fell at 7.0 s). So while walking τ_intent is what τ_EMG does
beyond the torque the planned motion needs at the joint: the part of τ_EMG in the direction of
that demand and up to its size serves the plan, the rest (more than the demand, or against it)
is yielded to. The demand is the inverse dynamics' joint torque of the previous ticks through
the EMG envelope's own filter (`controller.emg.EnvelopeFilter`), so both
sides of the comparison have the same lag and the demand's tick-to-tick ripple (some 40 N·m)
does not pass for intent. Standing, before the plan's first step (which begins with the weight
shift onto the first stance foot) and once the controller stands again, the issue's acceptance
asks for θ̇ = Y·τ_EMG (a push in quiet standing moves the joint at Y·τ, though the 20 N·m ankle
push of the test is below the some 30 N·m its posture demands): there all of τ_EMG is intent.

What this admits, and what it does not yet (Y = 0.0075 and up fall), is measured in the
README's issue-5 paragraph.
"""

from __future__ import annotations

import numpy as np

from controller import linalg
from controller.emg import EnvelopeFilter
from controller.jacobians import ConstrainedBasis


def admittance_velocity(
    admittance: float, emg_torque_nm: np.ndarray, basis: ConstrainedBasis
) -> np.ndarray:
    """θ̇_patient on the independent joints (n_ind,) [rad/s] for the joint torques (12,) [N·m]."""
    part = basis.partition
    if admittance == 0.0:
        return np.zeros(len(part.independent))
    t_ind = emg_torque_nm[list(part.independent)]
    if not part.dependent:
        return admittance * t_ind
    j_dep = basis.joint_dependency
    t_dep = emg_torque_nm[list(part.dependent)]
    lhs = np.eye(len(part.independent)) + j_dep.T @ j_dep
    return admittance * linalg.solve(lhs, t_ind + j_dep.T @ t_dep)


class PatientIntent:
    """τ_intent (see the module doc) from τ_EMG and the inverse dynamics' demanded torque."""

    def __init__(self, dt_s: float, n_joints: int) -> None:
        self.demand = EnvelopeFilter(n_joints, dt_s)  # the demanded torque, filtered [N·m]

    def observe(self, demanded_torque_nm: np.ndarray) -> None:
        """This tick's joint torque (n_joints,) [N·m] of the inverse dynamics, patient's and
        motors' together."""
        self.demand.update(demanded_torque_nm)

    def intent(self, emg_torque_nm: np.ndarray, walking: bool) -> np.ndarray:
        """τ_intent (n_joints,) [N·m]; ``walking``: the controller is moving the body on a plan."""
        emg = np.asarray(emg_torque_nm, dtype=float)
        if not walking:
            return emg
        demand = self.demand.output
        serving = np.where(
            emg * demand > 0.0, np.sign(emg) * np.minimum(abs(emg), abs(demand)), 0.0
        )
        return emg - serving

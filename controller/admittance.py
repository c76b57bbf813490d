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
the EMG envelope's own filter (two first-order low-passes at `DEFAULT_CUTOFF_HZ`), so both
sides of the comparison have the same lag and the demand's tick-to-tick ripple (some 40 N·m)
does not pass for intent. Standing, before the plan's first step (which begins with the weight
shift onto the first stance foot) and once the controller stands again, the issue's acceptance
asks for θ̇ = Y·τ_EMG (a push in quiet standing moves the joint at Y·τ, though the 20 N·m ankle
push of the test is below the some 30 N·m its posture demands): there all of τ_EMG is intent.

Measured (10 strides `hemiparetic-left`, slow gait, seeds 1 / 2 / 3): patient work fraction
0.271 / 0.269 / 0.263 at Y = 0, 0.290 / 0.282 / 0.295 at Y = 0.003 (the patient's positive work
545 J and 564 J at seed 1), 0.274 / 0.285 / 0.275 at Y = 0.005, all walking; at 0.0075 seed 1
falls at 4.7 s and at 0.01 at 4.2 s, in or after the weak left leg's first stance. The standing
rule takes its share: before the first step the patient holds its posture against the plan's
start (0.1-0.2 rad/s yielded); ending the standing rule at the first lift-off instead of the
first step, seed 2 fell at 5.7 s at Y = 0.005; with the walking rule in the whole initial rest,
seed 1 still falls at 0.01 (4.7 s), as the hold opposes the demand and that rule yields to it
too. The walking rule itself yields to little: the patient's torques are a fraction of the
normal gait's and mostly below the demand; of the extra patient work a yield to all of τ_EMG
would bring (open loop, Y = 0.005, seed 1), 71 % is in the stance hip_x and 17 % in the stance
ankle_y, the torques that carry the body.
"""

from __future__ import annotations

import numpy as np

from controller.emg import DEFAULT_CUTOFF_HZ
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
    return admittance * np.linalg.solve(lhs, t_ind + j_dep.T @ t_dep)


class PatientIntent:
    """τ_intent (see the module doc) from τ_EMG and the inverse dynamics' demanded torque."""

    def __init__(self, dt_s: float, n_joints: int) -> None:
        self.blend = 1.0 - np.exp(-2.0 * np.pi * DEFAULT_CUTOFF_HZ * dt_s)
        self.stage_1 = np.zeros(n_joints)
        self.demand_nm = np.zeros(n_joints)  # the filtered demand [N·m]

    def observe(self, demanded_torque_nm: np.ndarray) -> None:
        """This tick's joint torque (n_joints,) [N·m] of the inverse dynamics, patient's and
        motors' together."""
        self.stage_1 += self.blend * (demanded_torque_nm - self.stage_1)
        self.demand_nm += self.blend * (self.stage_1 - self.demand_nm)

    def intent(self, emg_torque_nm: np.ndarray, walking: bool) -> np.ndarray:
        """τ_intent (n_joints,) [N·m]; ``walking``: the controller is moving the body on a plan."""
        emg = np.asarray(emg_torque_nm, dtype=float)
        if not walking:
            return emg
        demand = self.demand_nm
        serving = np.where(
            emg * demand > 0.0, np.sign(emg) * np.minimum(abs(emg), abs(demand)), 0.0
        )
        return emg - serving

"""Auxiliary force control of the double-stance load transfer: block 48 ([0088]-[0101], claim 14).

References: F1_ref = (F1 + F2)·share_1, F2_ref = (F1 + F2)·share_2, where the shares come from the
reference generator (α = (t - t0)/t_ds between steps [0095], from an even balance at the start
[0100] and back to it at the end). The auxiliary torques on the dependent joints follow the
patent's gradient iteration ([0098])

    τ_aux(t + Δ) = τ_aux(t) + (M1_aux - M2_aux)ᵀ k (e1 - e2),

with M_aux = ∂F/∂τ_aux from the constrained dynamics ([0093]): for M a + h = Sᵀτ + Jcᵀ F and
Jc a + J̇c v = 0, ∂F/∂τ = -(Jc M⁻¹ Jcᵀ)⁻¹ Jc M⁻¹ Sᵀ.

Choices: the iteration acts on the vertical force of each foot (the load share; horizontal
forces and moments are left to the dynamics); the gain is normalised,
k = κ / |M1_aux - M2_aux|², so each tick removes the fraction κ of the error whatever the posture
— one of the "values of k that guarantee convergence" of [0099]. τ_aux starts from zero in each
double stance (the inverse-dynamics feed-forward already carries the planned split, so τ_aux only
corrects what the model gets wrong), is bounded, and is zero in single stance.
"""

from __future__ import annotations

import numpy as np

from controller import linalg
from controller.jacobians import ConstrainedBasis
from controller.kinematics import N_BASE, KinematicState
from controller.messages import N_JOINTS


class LoadTransferControl:
    """Gradient iteration on τ_aux that makes the measured load share follow its reference."""

    def __init__(self, rate: float, limit_nm: float = 60.0) -> None:
        self.rate = rate  # κ: fraction of the share error removed per tick
        self.limit_nm = limit_nm
        self.tau_aux = np.zeros(N_JOINTS)

    def reset(self) -> None:
        self.tau_aux = np.zeros(N_JOINTS)

    def update(
        self,
        kin: KinematicState,
        basis: ConstrainedBasis,
        vertical_load_n: np.ndarray,
        share_ref: np.ndarray,
    ) -> tuple[np.ndarray, float]:
        """New τ_aux (12,) [N·m] and the share error e1 - e2 [N]; zero outside double stance."""
        if len(basis.partition.supports) < 2 or not basis.partition.dependent:
            self.reset()
            return self.tau_aux, 0.0
        dependent = basis.partition.dependent_joints
        total = float(vertical_load_n.sum())
        error = share_ref * total - vertical_load_n
        e_diff = float(error[0] - error[1])
        jc = basis.contact_jacobian
        inv_m_jct = linalg.solve(kin.mass_matrix, jc.T)
        dF_dtau = -linalg.solve(jc @ inv_m_jct, inv_m_jct[N_BASE:].T)
        m_aux = dF_dtau[basis.partition.vertical_rows][:, dependent]
        g = m_aux[0] - m_aux[1]
        norm2 = float(g @ g)
        if norm2 > 1e-12:
            self.tau_aux[dependent] += g * (self.rate / norm2) * e_diff
            np.clip(self.tau_aux, -self.limit_nm, self.limit_nm, out=self.tau_aux)
        return self.tau_aux, e_diff

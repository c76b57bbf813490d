"""Extended Jacobian and weighted-least-squares inverse: block 37 ([0064]-[0076], claims 7-12).

The Cartesian task rows (COG x y z, trunk attitude, swing sole in single stance) are stacked
with knee rows ``λ·I_knee`` ([0069]-[0070]) and the system ``J_e θ̇_ind = V + Kp E`` is solved by
weighted least squares ([0071]): each row i is multiplied by its weight w_i (1 for the Cartesian
rows, λ for the knee rows as the patent writes them, optionally a light weight on COG z [0086])
and the least-squares solution is taken through the SVD, so that it stays defined when the plain
Jacobian is singular (straight knees, [0067]).

We always use the extended Jacobian ([0073]); λ = 0 gives back the plain Jacobian (for the
experiment that shows why the extension is needed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller import linalg

_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class TaskRows:
    """A block of rows of the extended system: J θ̇_ind ≈ target, each row with its weight."""

    name: str
    jacobian: np.ndarray  # (k, n_ind)
    target: np.ndarray  # (k,) desired task velocity V + Kp·E
    weight: np.ndarray  # (k,)


@dataclass(frozen=True)
class WlsSolution:
    joint_velocity: np.ndarray  # θ̇_ind_ref (n_ind,) [rad/s]
    condition_plain: float  # condition number of the unweighted Cartesian rows
    condition_extended: float  # condition number of the weighted extended system


def solve_extended(
    tasks: list[TaskRows], n_cartesian_blocks: int, damping: float = 0.0
) -> WlsSolution:
    """θ̇_ind_ref = M (V + Kp E) with M the WLS pseudo-inverse of the extended Jacobian.

    The first ``n_cartesian_blocks`` blocks are the plain Jacobian (J_s or J_d); the rest extend it.
    ``damping`` ε adds Levenberg-Marquardt damping (σ/(σ² + ε²)), the same as rows ε·I with a
    zero target: it bounds the joint rates at singularities the knee rows do not cover (a swing
    leg stretched to reach its footprint); ε = 0 is the undamped WLS.
    """
    jac = np.concatenate([t.jacobian for t in tasks])
    target = np.concatenate([t.target for t in tasks])
    weight = np.concatenate([t.weight for t in tasks])
    weighted = weight[:, None] * jac
    u, s, vt = linalg.svd(weighted)
    tol = s[0] * max(weighted.shape) * _EPS
    inv_s = np.where(s > tol, s / (s * s + damping * damping), 0.0)
    joint_velocity = vt.T @ (inv_s * (u.T @ (weight * target)))
    plain = jac[: sum(len(t.jacobian) for t in tasks[:n_cartesian_blocks])]  # the first blocks
    plain_s = linalg.singular_values(plain)
    return WlsSolution(
        joint_velocity=joint_velocity,
        condition_plain=_condition(plain_s, plain.shape),
        condition_extended=_condition(s, weighted.shape),
    )


def _condition(singular_values: np.ndarray, shape: tuple[int, ...]) -> float:
    """σ_max / σ_min over min(shape) singular values; inf when rank deficient."""
    n = min(shape)
    if len(singular_values) < n or singular_values[n - 1] <= 0.0:
        return float("inf")
    return float(singular_values[0] / singular_values[n - 1])

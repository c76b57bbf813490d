"""Phase-dependent independent joints and the Jacobians with respect to them ([0036]-[0061]).

Instead of Kane's partial velocities the same objects come from the contact Jacobian Jc of the
supporting sole(s) (CONTROL.md section 2): split the velocity vector into independent
coordinates I (joints) and dependent ones D (floating base + dependent joints), solve
``Jc_D v_D = -Jc_I v_I``, so ``v = S v_I``; every task Jacobian with respect to the
independent joints is then ``J_task @ S``, and J_θdep is the dependent-joint block of S.

Choice of independent joints ([0041]: not unique), with feet "1" and "2":

- Single stance, support foot fixed (6 constraints): all 12 joints are independent; the
  floating base is the dependent part (Jc_D is the support sole's base block, always regular).
- Double stance, both feet fixed (12 constraints): the patent's five ([0043]: ankle_x1,
  ankle_y1, knee1, hip_y1, knee2) plus hip_z1 for the hip rotations we model ([0104]); foot 1
  is the foot that receives the load (the next support foot). Measured here: cond(Jc_D) ≈ 19.5
  at any knee flexion from 0 to 0.5 rad, whereas taking all six joints of leg 1 becomes
  singular when knee 2 straightens (cond ≈ 1e17).
- Double stance with toe-off: the rear foot (foot 2) rolls on its toe line in late double stance
  (its heel rises, so the rear leg reaches further than a flat foot lets it). Its contact is a
  hinge: the toe point fixed and no rotation about the sole's x and z axes (5 constraints), the
  pitch about the toe line free; ankle_y_2 joins the independent joints.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, cached_property

import numpy as np
import pinocchio as pin

from controller import linalg
from controller.kinematics import N_BASE, KinematicState
from controller.messages import JOINT_NAMES, N_JOINTS, SIDES

NV = N_BASE + N_JOINTS
DOUBLE_STANCE_INDEPENDENT = ("ankle_x_1", "ankle_y_1", "knee_1", "hip_y_1", "hip_z_1", "knee_2")


@dataclass(frozen=True)
class JointPartition:
    """Independent joints (JOINT_NAMES indices) and the feet constrained to the ground."""

    supports: tuple[int, ...]  # feet on the ground: (0,), (1,) or (0, 1)
    independent: tuple[int, ...]
    dependent: tuple[int, ...]
    toe_foot: int = -1  # the foot rolling on its toe line, -1 when every support is flat

    @cached_property
    def independent_columns(self) -> np.ndarray:
        """Columns of v that are independent (read-only)."""
        return _read_only(np.array([N_BASE + j for j in self.independent]))

    @cached_property
    def dependent_columns(self) -> np.ndarray:
        """Columns of v that are dependent: the floating base, then the dependent joints."""
        return _read_only(np.array(list(range(N_BASE)) + [N_BASE + j for j in self.dependent]))

    @cached_property
    def independent_joints(self) -> np.ndarray:
        """`independent` as an index array (read-only)."""
        return _read_only(np.array(self.independent, dtype=int))

    @cached_property
    def dependent_joints(self) -> np.ndarray:
        """`dependent` as an index array (read-only)."""
        return _read_only(np.array(self.dependent, dtype=int))

    @cached_property
    def vertical_rows(self) -> np.ndarray:
        """Rows of each support's vertical force in the stacked contact forces (read-only): a
        flat sole has 6 forces, a toe line 5."""
        sizes = [5 if f == self.toe_foot else 6 for f in self.supports]
        return _read_only(np.cumsum([0, *sizes[:-1]]) + 2)

    @cached_property
    def independent_selection(self) -> np.ndarray:
        """(18, n_ind) S's rows of the independent columns, the identity; the others zero
        (read-only)."""
        selection = np.zeros((NV, len(self.independent)))
        selection[self.independent_columns, np.arange(len(self.independent))] = 1.0
        return _read_only(selection)


def _read_only(values: np.ndarray) -> np.ndarray:
    values.setflags(write=False)
    return values


FLAT_SOLE_FORCES = _read_only(np.eye(6))  # a flat sole's contact forces are its wrench


@cache
def partition(
    supports: tuple[int, ...], load_receiving_foot: int = 0, toe_off: bool = False
) -> JointPartition:
    """The joint partition for single stance on ``supports[0]`` or double stance on both feet;
    with ``toe_off`` the foot that hands over its load (foot 2) rolls on its toe line."""
    if len(supports) == 1:
        return JointPartition(supports, tuple(range(N_JOINTS)), ())
    if sorted(supports) != [0, 1]:
        raise ValueError(f"supports must be (0,), (1,) or (0, 1), got {supports}")
    side = {"1": SIDES[load_receiving_foot], "2": SIDES[1 - load_receiving_foot]}
    names = [n[:-1] + side[n[-1]] for n in DOUBLE_STANCE_INDEPENDENT]
    if toe_off:
        names.append("ankle_y_" + side["2"])
    independent = tuple(sorted(JOINT_NAMES.index(n) for n in names))
    dependent = tuple(j for j in range(N_JOINTS) if j not in independent)
    toe_foot = 1 - load_receiving_foot if toe_off else -1
    return JointPartition((0, 1), independent, dependent, toe_foot)


@dataclass(frozen=True)
class ConstrainedBasis:
    """v = S v_I and a = S a_I + a_drift for motions that keep the supporting soles fixed."""

    partition: JointPartition
    S: np.ndarray  # (18, n_ind)
    drift: np.ndarray  # (18,) acceleration at a_I = 0 keeping the soles fixed
    contact_jacobian: np.ndarray  # (m, 18): 6 rows per flat sole, 5 for a toe line
    to_sole_wrench: tuple[np.ndarray, ...]  # per support (6, rows): contact forces -> wrench

    def sole_wrenches(self, forces: np.ndarray) -> np.ndarray:
        """(k, 6) world wrench [N, N·m] about each supporting sole centre of stacked forces."""
        out, start = [], 0
        for m in self.to_sole_wrench:
            out.append(m @ forces[start : start + m.shape[1]])
            start += m.shape[1]
        return np.array(out)

    @property
    def condition(self) -> float:
        """cond(Jc_D) of the dependent coordinates (computed on demand: an SVD)."""
        return float(np.linalg.cond(self.contact_jacobian[:, self.partition.dependent_columns]))

    @cached_property
    def joint_dependency(self) -> np.ndarray:
        """J_θdep ([0060]): θ̇_dep = J_θdep θ̇_ind."""
        return self.S[N_BASE + np.array(self.partition.dependent, dtype=int)]


def toe_offset(state: KinematicState, foot: int, toe_x_m: float) -> np.ndarray:
    """World vector (3,) [m] from the sole centre of ``foot`` to the middle of its toe line."""
    return state.sole_rotation[foot][:, 0] * toe_x_m


def toe_jacobian(state: KinematicState, foot: int, toe_x_m: float) -> np.ndarray:
    """(3, 18) world velocity of the middle of the toe line: v_toe = v_sole + ω × r."""
    jac = state.sole_jacobian[foot]
    r = toe_offset(state, foot, toe_x_m)
    return jac[:3] - np.cross(r, jac[3:].T).T


def _contact_rows(state: KinematicState, foot: int, toe: bool, toe_x_m: float):
    """Constraint rows (J, J̇v) of one support and the map of its forces to the sole wrench.

    A flat sole: its 6D velocity is zero; forces = the wrench about the sole centre. A toe line
    (hinge about the sole's y axis through its front edge): the toe point's velocity and the
    angular velocity about the sole's x and z axes are zero; forces = (force at the toe, moments
    about x and z), the wrench about the centre adds r × force.
    """
    jac, drift = state.sole_jacobian[foot], state.sole_drift[foot]
    if not toe:
        return jac, drift, FLAT_SOLE_FORCES
    rotation = state.sole_rotation[foot]
    axes = rotation[:, [0, 2]].T  # sole x and z axes (world)
    r = toe_offset(state, foot, toe_x_m)
    # Classical acceleration of the toe point at a = 0: the sole's spatial acceleration (what
    # Pinocchio returns) + ω × v_sole, + α × r + ω × (ω × r).
    v_sole, omega = jac[:3] @ state.velocity, jac[3:] @ state.velocity
    linear_drift = (
        drift[:3]
        + np.cross(omega, v_sole)
        + np.cross(drift[3:], r)
        + np.cross(omega, np.cross(omega, r))
    )
    rows = np.concatenate([toe_jacobian(state, foot, toe_x_m), axes @ jac[3:]])
    to_wrench = np.zeros((6, 5))
    to_wrench[:3, :3] = np.eye(3)
    to_wrench[3:, :3] = pin.skew(r)  # moment about the centre: r × force
    to_wrench[3:, 3:] = axes.T
    return rows, np.concatenate([linear_drift, axes @ drift[3:]]), to_wrench


def constrained_basis(
    state: KinematicState, part: JointPartition, toe_x_m: float = 0.0
) -> ConstrainedBasis:
    """Solve the contact constraints of ``part.supports`` for the dependent coordinates;
    ``toe_x_m`` [m] is the distance from the sole centre forwards to the toe line."""
    rows = [_contact_rows(state, f, f == part.toe_foot, toe_x_m) for f in part.supports]
    jc = np.concatenate([r[0] for r in rows])
    drift_c = np.concatenate([r[1] for r in rows])
    cols_i, cols_d = part.independent_columns, part.dependent_columns
    jc_d = jc[:, cols_d]
    rhs = -np.concatenate([jc[:, cols_i], drift_c[:, None]], axis=1)
    solved = linalg.solve(jc_d, rhs)
    S = part.independent_selection.copy()
    S[cols_d] = solved[:, :-1]
    drift = np.zeros(NV)
    drift[cols_d] = solved[:, -1]
    return ConstrainedBasis(part, S, drift, jc, tuple(r[2] for r in rows))


def attitude_jacobian(state: KinematicState) -> np.ndarray:
    """(3, 18) world angular velocity of the trunk: ω_world = R_base ω_base."""
    jac = np.zeros((3, NV))
    jac[:, 3:6] = state.base_rotation
    return jac

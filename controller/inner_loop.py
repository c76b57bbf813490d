"""The inner joint-velocity loop: sum block 23, gains Kv (block 24), motor dynamics (block 25).

Sum block 23 adds the outer loop's θ̇_ind_ref, the patient's admittance velocity θ̇_patient
(block 22) and subtracts the measured θ̇_ind ([0132]). Block 24 multiplies by the velocity gain.
Choice where the patent is vague: the gain is expressed as an acceleration bandwidth (a PI on
the velocity error, [1/s] and [1/s²]) and block 25 turns the demanded independent acceleration
into motor torques through the nominal model's constrained inverse dynamics, so that every joint
has the same loop bandwidth whatever inertia it moves (the ankle of a stance leg carries the
whole body, the knee of a swing leg only a shank). Concretely, with v = S v_I:

    a_I = θ̈_ff + Kv (θ̇_ind_ref + θ̇_patient - θ̇_ind) + Ki ∫(θ̇_ind_ref + θ̇_patient - θ̇_ind) dt
    a   = S a_I + a_drift                      (keeps the supporting soles still)
    M a + h = Sᵀ τ + Jcᵀ F                     (floating-base rows give F, joint rows give τ)

In double stance F has more unknowns than the six base equations: it is taken as the
weighted least-squares wrench distribution, each foot's wrench weighted by the inverse of its
planned load share (so the feed-forward already carries the load transfer that block 48 then
corrects from the load cells), and the sole moments weighted as forces at `SOLE_MOMENT_ARM_M`:
moments are expensive, so the body's moment about the feet is carried by the split of the
vertical forces (the ZMP between the feet) and the centre of pressure stays well inside each sole.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy.optimize import lsq_linear, nnls

from controller import linalg
from controller.jacobians import ConstrainedBasis
from controller.kinematics import N_BASE, KinematicState
from controller.messages import JOINT_NAMES, N_JOINTS

MIN_SHARE = 0.01
SOLE_MOMENT_ARM_M = 0.05
STIFF_JOINT_COST = 100.0
_STIFF_SCALE = 1.0 / np.sqrt(STIFF_JOINT_COST)  # a stiff joint's a per unit of x' = sqrt(cost)·a
FREE_JOINT_COST = 0.01  # correction cost of a joint whose torque is given (unpowered)
TOE_FREE_ROWS = [1, 2]  # the CoP x rows of the sole margins
INTERNAL_WRENCH_SCALE = 100.0  # [N per unit of z]: internal wrenches cost 1e-4 of a_I [rad/s²]
ELASTIC_WEIGHT = 1e6  # cost of a violated margin [per (N or N·m)²] when no point meets all
LDP_INFEASIBLE = 1e-14  # -ρ[n] below this: |y| > 1e7 times the farthest row's distance
NNLS_ITERATIONS_PER_SIZE = 50  # nnls's iteration limit per row and column of its matrix
_PER_COMPONENT = np.array([1.0, 1.0, 1.0, *[SOLE_MOMENT_ARM_M**2] * 3])  # force, moment weights
# Joints whose faulty encoder is poorly reconstructed from the foot-position sensor (see derate)
_POORLY_RECONSTRUCTED = np.array([name.startswith(("ankle", "hip_z")) for name in JOINT_NAMES])


@dataclass(frozen=True)
class InnerLoopGains:
    kv_per_s: float = 40.0
    ki_per_s2: float = 300.0
    swing_gain_factor: float = 2.0  # the light swing leg tracks with this multiple of Kv, Ki
    integral_limit_rad_s: float = 0.5  # bound of the integrated velocity error [rad/s·s]
    feedforward_filter_s: float = 0.02  # time constant of the θ̈_ff derivative filter [s]
    dependent_damping_nms: float = 60.0  # largest damping to J_θdep θ̇_ind [N·m·s/rad]
    dependent_damping_rate_per_s: float = 160.0  # largest damping per joint inertia [1/s]
    faulty_encoder_gain_factor: float = 0.25  # of Kv, Ki on a faulty ankle or hip rotation
    stop_cog_gain_factor: float = 0.5  # of Kv along the COG while a stop stands on both feet
    stop_cog_integral_factor: float = 0.1  # of Ki along the COG then


class JointVelocityLoop:
    """Blocks 23-24: velocity error on the independent joints -> demanded acceleration."""

    def __init__(self, dt_s: float, gains: InnerLoopGains) -> None:
        self.dt_s = dt_s
        self.gains = gains
        self.integral = np.zeros(N_JOINTS)
        self.previous_ref = np.zeros(N_JOINTS)
        self.feedforward = np.zeros(N_JOINTS)
        self.previous_independent: tuple[int, ...] = ()
        self.derated = np.ones(N_JOINTS)  # per-joint factor on the PI gains
        self._last_gain_factor = np.zeros(0)  # per independent joint, of the last demand

    def derate(self, faulty: np.ndarray) -> None:
        """Lower the gains of the ankles and hip rotations among ``faulty`` (12,) bool to
        `faulty_encoder_gain_factor`.

        A faulty encoder's joint is fed a reconstructed angle and rate (dead reckoning corrected
        from the foot-position sensor, `controller.sensor_checks`). An ankle's sole lies 7 cm
        below it, so the sensor's millimetre noise is tens of milliradians on its angle each
        tick; a hip rotation the soles hardly see (legs straight) keeps its dead-reckoned angle,
        which drifts. At full gain the loop turns that noise or drift into motion. The hip's
        pitch and roll and the knee see their sole 0.4-0.9 m away, read an order of magnitude
        less noise and carry the body: they keep their gains (with every faulty joint at a
        quarter, a hip pitch fault fell where it had not, README, issue 6).
        """
        derated = faulty & _POORLY_RECONSTRUCTED
        self.derated = np.where(derated, self.gains.faulty_encoder_gain_factor, 1.0)

    def reset(self, joints: list[int]) -> None:
        """Forget the integrated velocity error of `joints` (those of a leg that landed or lifted).

        An error integrated under the old constraints (a swing ankle's, say) means nothing once
        that leg's chain closes on the ground; carried over it would demand a jump of the body.
        The other leg keeps its integrator, so its support torque does not step.
        """
        self.integral[joints] = 0.0

    def acceleration(
        self,
        independent: tuple[int, ...],
        velocity_ref: np.ndarray,
        velocity_patient: np.ndarray,
        velocity_measured: np.ndarray,
        swing_joints: tuple[int, ...] = (),
        slow_rows: np.ndarray | None = None,
    ) -> np.ndarray:
        """a_I (n_ind,) [rad/s²] for the independent joints ``independent`` (JOINT_NAMES idx).

        ``swing_joints`` (a subset of ``independent``) belong to the swinging leg: they move a
        few kilograms, not the body, and track with `swing_gain_factor` times the gains so that
        the foot follows its landing deceleration and touches down slowly ([0101]).
        ``slow_rows`` (k, n_ind), the COG Jacobian during a stop on both feet: in their row
        space the proportional term runs at `stop_cog_gain_factor` of Kv and the integral term
        at `stop_cog_integral_factor` of Ki. At full gains a 2 cm COG error asks for a COG
        acceleration only a centre of pressure 0.7 m away could give: the programme puts the
        whole body on one sole's outer edge, then on the other's, and the stop rocks from foot
        to foot instead of coming to rest. With both at a fifth the COG loop was still lightly
        damped (with the outer Kp, as a third-order loop on the COG alone: ζ ≈ 0.2 at 10 rad/s;
        ζ ≈ 0.7 at a half and a tenth): a patent's-gait stop early in a swing swung ±3.5 cm
        about its rest point, the whole load passing from sole to sole every 0.5-0.7 s, and was
        at rest only 4.4 s after the request (1.3 s now).
        """
        g, idx = self.gains, _indices(independent)
        ref = np.zeros(N_JOINTS)
        ref[idx] = velocity_ref
        if independent != self.previous_independent:
            self.feedforward[:] = 0.0
            self.previous_ref = ref
            self.previous_independent = independent
        blend = self.dt_s / (g.feedforward_filter_s + self.dt_s)
        derivative = (ref - self.previous_ref) / self.dt_s
        self.feedforward += blend * (derivative - self.feedforward)
        self.previous_ref = ref
        error = velocity_ref + velocity_patient - velocity_measured
        self._integrate(idx, error)
        factor = _per_joint(independent, swing_joints, g.swing_gain_factor) * self.derated[idx]
        self._last_gain_factor = factor
        proportional = factor * g.kv_per_s * error
        integral = factor * g.ki_per_s2 * self.integral[idx]
        if slow_rows is not None:
            onto = linalg.pinv(slow_rows) @ slow_rows
            proportional = proportional - (1.0 - g.stop_cog_gain_factor) * (onto @ proportional)
            integral = integral - (1.0 - g.stop_cog_integral_factor) * (onto @ integral)
        pi_term = proportional + integral
        return self.feedforward[idx] + pi_term

    def back_calculate(self, correction: np.ndarray) -> None:
        """Anti-windup: feed back Δa_I [rad/s²] (n_ind,), what block 25 took off the last demand.

        The contact programme (`inverse_dynamics`) replaces a demand the soles cannot carry by
        the closest one they can; the velocity error that follows is not the loop's to integrate.
        Back-calculation (Åström and Hägglund) with tracking time constant Ti = Kv/Ki: the
        integrator integrates e + Δa_I / (factor·Kv). Without it the corrections grew tick after
        tick (|Δa_I| 12 -> 130 rad/s² over 4 s) and the corner T_step 0.7 s / step 0.2 m /
        A 0.22 m / h_z 0.10 m fell at 7.0 s with the programme solved exactly.
        """
        tracking = correction / (self._last_gain_factor * self.gains.kv_per_s)
        self._integrate(_indices(self.previous_independent), tracking)

    def _integrate(self, idx: np.ndarray, rate: np.ndarray) -> None:
        """Add ``rate`` [rad/s] over one tick to the integrals of joints ``idx``, within bounds."""
        limit = self.gains.integral_limit_rad_s
        integral = self.integral[idx] + rate * self.dt_s
        self.integral[idx] = np.minimum(np.maximum(integral, -limit), limit)


@cache
def _indices(joints: tuple[int, ...]) -> np.ndarray:
    """`joints` as an index array (read-only)."""
    indices = np.array(joints)
    indices.setflags(write=False)
    return indices


@cache
def _driven(given: tuple[int, ...]) -> np.ndarray:
    """The joints the motors drive: all but ``given`` (read-only index array)."""
    return _indices(tuple(j for j in range(N_JOINTS) if j not in given))


@cache
def _per_joint(joints: tuple[int, ...], subset: tuple[int, ...], value: float) -> np.ndarray:
    """(len(joints),) `value` for the joints in `subset`, 1 for the others (read-only)."""
    factor = np.array([value if j in subset else 1.0 for j in joints])
    factor.setflags(write=False)
    return factor


def dependent_damping(
    kin: KinematicState,
    basis: ConstrainedBasis,
    gains: InnerLoopGains,
    joint_velocity_demand: np.ndarray,
    v: np.ndarray,
) -> np.ndarray:
    """Torque (12,) [N·m] damping the dependent joints towards their demanded rates.

    ``joint_velocity_demand`` (12,) holds what sum block 23 asks of the independent joints,
    θ̇_ind_ref + θ̇_patient, and J_θdep times it on the dependent ones. With θ̇_ind_ref alone the
    damping resisted every motion the admittance let the patient make: a standing ankle pushed
    at Y = 0.01 rad/(s·N·m) moved at 95.1 % of its equivalent admittance velocity, 99.9 % now.

    While the independent joints move as demanded and the soles stay flat, the dependent rates
    already equal J_θdep times that and this term is zero; it holds the closed chain together
    when a foot rolls or unloads unexpectedly, which pure torque control of the dependent joints
    (the patent's idealisation) would not.

    Each joint's damping is `dependent_damping_nms`, or `dependent_damping_rate_per_s` times its
    own inertia (the diagonal of M, armature included) where that is less: the hips and knees
    keep 60 N·m·s/rad, the ankles get 7-25 and hip_z 32. A joint whose distal bodies are off the
    ground then settles at 160 /s at most, a loop that stays stable behind the campaign's
    largest sensor delay (160 /s × (5 ms + one 1 ms tick) ≈ 1 < π/2). At 60 N·m·s/rad on every
    joint the ankles (0.04-0.16 kg·m²) were damped at 390-1,400 /s, and a rear foot that unloaded
    in double stance rang: with the joint rates 5 ms late, ankle_x swung between its ±150 N·m
    limits at 40 Hz and the foot rocked from edge to edge; the patent's gait fell at 6.3 s.
    Measured on the patent's gait: it now walks with every sensor 2-5 ms late, and the
    mismatch-only campaign draw (seed 21, 100 samples) has 21 falls where it had 28; at a rate
    of 40 /s (= Kv) the delayed walks walk too, but that draw has 35 falls.
    """
    tau = np.zeros(N_JOINTS)
    part = basis.partition
    if part.dependent:
        columns = part.dependent_columns[N_BASE:]
        wanted = joint_velocity_demand[part.dependent_joints]
        measured = v[columns]
        inertia = kin.mass_matrix[columns, columns]
        damping = np.minimum(
            gains.dependent_damping_nms, gains.dependent_damping_rate_per_s * inertia
        )
        tau[part.dependent_joints] = damping * (wanted - measured)
    return tau


@dataclass(frozen=True)
class SoleLimits:
    """Where the centre of pressure may go: a box around the sole centre [m], and min load [N]."""

    half_length_m: float
    half_width_m: float
    usable_fraction: float = 0.8
    min_normal_force_n: float = 5.0
    friction: float = 0.5  # friction coefficient the controller relies on (below the real one)


def inverse_dynamics(
    kin: KinematicState,
    basis: ConstrainedBasis,
    accel_ind: np.ndarray,
    share: np.ndarray,
    soles: SoleLimits,
    stiff_joints: tuple[int, ...] = (),
    given_torque: tuple[tuple[int, ...], np.ndarray] = ((), np.zeros(0)),
    torque_bounds_nm: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Block 25: torques τ (12,) [N·m], planned sole wrenches (k, 6), correction Δa_I [rad/s²].

    The contact is unilateral and frictional, the inverse dynamics alone would assume it is
    not. The sole wrenches are F = F_0 + F_a a_I + N z, with N a basis of the internal wrenches
    of double stance (they change no motion). The demanded acceleration a_I is replaced by the
    closest one, and the internal wrench z by the smallest one, for which every supporting sole
    keeps a compressive load and its wrench inside the contact wrench cone of the usable part of
    the sole (`_sole_margin_rows`) and, given ``torque_bounds_nm`` (lower, upper: (12,) each
    [N·m]), every joint the motors drive keeps its τ between them: a small quadratic programme,
    solved exactly (`_closest_feasible`; everything is affine in a_I and z). The corrections of the
    joints in ``stiff_joints`` (the swinging leg) cost `STIFF_JOINT_COST` times more, so the
    balance is corrected with the stance leg and the body while the swing foot stays on its path.
    ``given_torque`` (joints, torques [N·m]): joints whose torque is not the motors' to choose
    (unpowered ones, moved by the patient's τ_EMG alone): their τ is held at the given value as an
    equality of the same programme, so the other joints' torques do not count on it.
    """
    a_drift = basis.drift
    mass_base = kin.mass_matrix[:N_BASE]
    b_base_0 = mass_base @ a_drift + kin.nonlinear_effects[:N_BASE]
    b_base_a = mass_base @ basis.S
    jc_base_t = basis.contact_jacobian[:, :N_BASE].T
    distribution = _wrench_distribution(jc_base_t, basis, share)
    wrench_0 = distribution @ b_base_0
    wrench_a = distribution @ b_base_a
    internal = _null_space(jc_base_t) * INTERNAL_WRENCH_SCALE
    margins_w, margins_c = _sole_margin_map(basis, kin, soles)
    # Work in x' = sqrt(cost)·a, where the metric is the identity.
    scale = _per_joint(basis.partition.independent, stiff_joints, _STIFF_SCALE)
    joints, torque = given_torque
    if joints:  # their accelerations are what the given torque decides: cheap to correct
        independent = basis.partition.independent
        scale = scale.copy()
        scale[[independent.index(j) for j in joints if j in independent]] = 1.0 / np.sqrt(
            FREE_JOINT_COST
        )
    G = np.concatenate([(margins_w @ wrench_a) * scale, margins_w @ internal], axis=1)
    r = margins_c - margins_w @ wrench_0
    n = len(accel_ind)
    target = np.concatenate([accel_ind / scale, np.zeros(internal.shape[1])])
    jc_joints = basis.contact_jacobian[:, N_BASE:]
    # The joint torques τ = τ_0 + T x, affine in the programme's variables x.
    m_joints = kin.mass_matrix[N_BASE:]
    tau_0 = m_joints @ a_drift + kin.nonlinear_effects[N_BASE:] - jc_joints.T @ wrench_0
    T = np.concatenate(
        [(m_joints @ basis.S - jc_joints.T @ wrench_a) * scale, -jc_joints.T @ internal], axis=1
    )
    torque_rows = 0
    if torque_bounds_nm is not None:  # lower <= τ <= upper on the joints the motors drive
        driven = _driven(joints)
        lower, upper = (bound[driven] for bound in torque_bounds_nm)
        G = np.concatenate([G, -T[driven], T[driven]])
        r = np.concatenate([r, tau_0[driven] - upper, lower - tau_0[driven]])
        torque_rows = 2 * len(driven)
    if joints:
        given = list(joints)
        e = np.asarray(torque) - tau_0[given]
        solution = _closest_feasible_on(target, G, r, T[given], e, torque_rows)
    else:
        solution = _closest_feasible(target, G, r, torque_rows)
    accel = solution[:n] * scale
    wrench = wrench_0 + wrench_a @ accel + internal @ solution[n:]
    tau = tau_0 + T @ solution
    return tau, basis.sole_wrenches(wrench), accel - accel_ind


def _null_space(matrix: np.ndarray) -> np.ndarray:
    """Orthonormal basis (columns) of the null space of a full-row-rank matrix."""
    rows, columns = matrix.shape
    if rows == columns:  # single stance: regular, no internal wrench (no SVD needed)
        return np.zeros((columns, 0))
    _, s, vt = linalg.svd(matrix, full_matrices=True)
    return vt[len(s) :].T


def _wrench_distribution(
    jc_base_t: np.ndarray, basis: ConstrainedBasis, share: np.ndarray
) -> np.ndarray:
    """Matrix P (m, 6): contact forces F = P · (floating-base rows of M a + h).

    ``jc_base_t`` (6, m) is the transposed floating-base block of the soles' contact Jacobian
    (6 rows per flat sole, 5 for a toe line: force and the moments about x and z).
    """
    supports = basis.partition.supports
    if len(supports) == 1:
        return linalg.inv(jc_base_t)
    sizes = [m.shape[1] for m in basis.to_sole_wrench]
    inv_w = np.concatenate(
        [
            max(float(share[f]), MIN_SHARE) * _PER_COMPONENT[:n]
            for f, n in zip(supports, sizes, strict=True)
        ]
    )
    weighted = inv_w[:, None] * jc_base_t.T
    return weighted @ linalg.inv(jc_base_t @ weighted)


def _closest_feasible(
    target: np.ndarray, G: np.ndarray, r: np.ndarray, dropped_if_infeasible: int = 0
) -> np.ndarray:
    """argmin |x - target|² subject to G x >= r, exactly: Lawson and Hanson's least-distance
    programming (Solving Least Squares Problems, 1974, ch. 23) by non-negative least squares.

    The primal active set this replaces stopped with rows violated (87 of the first 3,300 ticks
    of the patent's gait; a sole load planned at -3.9 kN). If no point meets every row, the
    elastic point is returned: argmin |x - target|² + `ELASTIC_WEIGHT`·|s|² subject to
    G x + s >= r, i.e. nearly the least-squares violation |s| (in the rows' units, N and N·m),
    and of those the closest to the target. The last ``dropped_if_infeasible`` rows (the torque
    limits) give way first: if no point meets every row, the programme is solved without them.
    """
    h = r - G @ target
    y, feasible = _least_distance(G, h)
    if not feasible and dropped_if_infeasible:
        keep = len(r) - dropped_if_infeasible
        return _closest_feasible(target, G[:keep], r[:keep])
    if not feasible:
        elastic = np.concatenate([G, np.eye(len(r)) / np.sqrt(ELASTIC_WEIGHT)], axis=1)
        y = _least_distance(elastic, h)[0][: G.shape[1]]  # always feasible
    return target + y


def _least_distance(G: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, bool]:
    """argmin |y| subject to G y >= h, and whether it exists (if not, y is not a solution).

    u = argmin |E u - f| over u >= 0 with E = [Gᵀ; hᵀ], f = (0, ..., 0, 1); the residual
    ρ = E u - f gives y = -ρ[:n] / ρ[n]. Since |ρ|² = -ρ[n] = 1 / (1 + |y|²), ρ ≈ 0 means no
    point at a finite distance (u is then a certificate: Gᵀu = 0, hᵀu = 1).
    """
    n = G.shape[1]
    if (h <= 0.0).all():
        return np.zeros(n), True
    # Solved for y / k, k the distance to the farthest violated row, so |y / k| >= 1 stays
    # near 1 where |ρ| carries its digits (|y| of 1e5 came out wrong unscaled).
    row_norms = np.sqrt(np.add.reduce(G * G, axis=1))
    k = float((h / np.maximum(row_norms, 1e-300)).max())
    h = h / k
    E = np.concatenate([G.T, h[None, :]], axis=0)
    f = np.zeros(n + 1)
    f[n] = 1.0
    u = _nonnegative_least_squares(E, f)
    rho = E @ u - f
    if rho[n] == 0.0:
        return np.zeros(n), False
    return -k * rho[:n] / rho[n], bool(-rho[n] >= LDP_INFEASIBLE)


def _nonnegative_least_squares(E: np.ndarray, f: np.ndarray) -> np.ndarray:
    """argmin |E u - f| over u >= 0: Lawson and Hanson's active set (`nnls`); should it reach its
    iteration limit (never seen in a walk; `nnls` then raises), bounded-variable least squares,
    which returns its best point instead (the same optimum on the recorded tick, 4 ms a solve)."""
    try:
        return nnls(E, f, maxiter=int(NNLS_ITERATIONS_PER_SIZE * sum(E.shape)))[0]
    except RuntimeError:
        return np.asarray(lsq_linear(E, f, bounds=(0.0, np.inf), method="bvls").x)


def _closest_feasible_on(
    target: np.ndarray,
    G: np.ndarray,
    r: np.ndarray,
    E: np.ndarray,
    e: np.ndarray,
    dropped_if_infeasible: int = 0,
) -> np.ndarray:
    """argmin |x - target|² subject to G x >= r and E x = e (E of full row rank): on the
    affine set x = x_p + N y (x_p the least-norm solution, N an orthonormal null-space basis),
    the same programme in y."""
    x_p = np.linalg.lstsq(E, e, rcond=None)[0]
    null = _null_space(E)
    y = _closest_feasible(null.T @ (target - x_p), G @ null, r - G @ x_p, dropped_if_infeasible)
    return x_p + null @ y


def _sole_margin_map(
    basis: ConstrainedBasis, kin: KinematicState, soles: SoleLimits
) -> tuple[np.ndarray, np.ndarray]:
    """Margins (>= 0 when feasible) of the stacked sole wrenches: m = C·F - c.

    Per sole, in its own frame: load above the minimum; CoP x = -m_y/f_z, CoP y = m_x/f_z
    inside the usable box (|CoP| <= l  <=>  l f_z -+ m >= 0); |f_x|, |f_y| <= μ f_z; the yaw
    moment inside the contact wrench cone (`_sole_margin_rows`).
    """
    blocks = []
    to_sole = np.zeros((6, 6))
    for f, to_wrench in zip(basis.partition.supports, basis.to_sole_wrench, strict=True):
        rot_t = kin.sole_rotation[f].T
        to_sole[:3, :3] = rot_t
        to_sole[3:, 3:] = rot_t
        # On a toe line the CoP sits on the sole's front edge: no CoP x rows.
        local = _sole_margin_rows(soles, f == basis.partition.toe_foot)
        blocks.append(local @ to_sole @ to_wrench)
    C = np.zeros((sum(len(b) for b in blocks), len(basis.contact_jacobian)))
    c = np.zeros(len(C))
    row = column = 0
    for b in blocks:
        C[row : row + b.shape[0], column : column + b.shape[1]] = b
        c[row] = soles.min_normal_force_n
        row, column = row + b.shape[0], column + b.shape[1]
    return C, c


@cache
def _sole_margin_rows(soles: SoleLimits, toe: bool = False) -> np.ndarray:
    """Rows of `_sole_margin_map` for one sole wrench (f, m) at the sole centre, in its own
    frame (read-only): load, CoP box and friction pyramid (9 rows), then the yaw moment.

    A flat sole's yaw moment is bounded by the contact wrench cone of its usable rectangle, half
    sides X, Y, with friction pyramids μ at its corners (Caron, Pham and Nakamura, "Stability of
    surface contacts for humanoid robots", ICRA 2015): for every sign pair s, t = ±1, 8 rows
    ±m_z <= μ (X + Y) f_z - s (Y f_x ± μ m_x) - t (X f_y ± μ m_y). The bound shrinks as the CoP
    nears an edge and is zero at a corner, where the sole can only pivot (the constant
    |m_z| <= 0.02·f_z it replaces let the stance foot of a fast, wide swing spin on its corner).
    A toe line drops the CoP x rows and bounds the yaw moment about its middle, m_z - X f_y,
    by the cone of its two corners (X, ±Y): 4 rows |f_x ∓ (m_z - X f_y)/Y| <= μ (f_z ± m_x/Y).
    """
    lx = soles.usable_fraction * soles.half_length_m
    ly = soles.usable_fraction * soles.half_width_m
    mu = soles.friction
    local = np.array(
        [
            [0, 0, 1, 0, 0, 0],
            [0, 0, lx, 0, 1, 0],
            [0, 0, lx, 0, -1, 0],
            [0, 0, ly, -1, 0, 0],
            [0, 0, ly, 1, 0, 0],
            [-1, 0, mu, 0, 0, 0],
            [1, 0, mu, 0, 0, 0],
            [0, -1, mu, 0, 0, 0],
            [0, 1, mu, 0, 0, 0],
        ],
        dtype=float,
    )
    if toe:
        # Two corners (X, ±Y), the yaw moment about the line's middle m_z - X f_y.
        x = soles.half_length_m
        yaw = np.array(
            [[a * ly, a * s * x, mu * ly, s * mu, 0, -a * s] for a in (1, -1) for s in (1, -1)]
        )
        local = np.delete(local, TOE_FREE_ROWS, axis=0)
    else:
        yaw = np.array(
            [
                [-s * ly, -t * lx, mu * (lx + ly), side * s * mu, side * t * mu, side]
                for side in (1, -1)
                for s in (1, -1)
                for t in (1, -1)
            ]
        )
    local = np.concatenate([local, yaw])
    local.setflags(write=False)
    return local

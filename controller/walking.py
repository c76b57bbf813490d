"""The unitary walking controller of EP 2 497 610 A1 (Fig. 23): one control law for the whole gait.

Per tick, in a fixed order:

1. reference generation (blocks 18/31): `ReferenceGenerator.step()`, its COG planned for the
   angular momentum of the planned motion (`controller.momentum_plan`, computed once, in
   `prepare` before the first tick), shifted sideways after the body's slow lateral drift
   (`controller.lateral_shift`);
2. stance state machine ([0081]) on planned timing and measured touchdown / lift-off;
3. estimator (block 32) from `Measurements` and the nominal model only;
4. the Jacobians of the Cartesian tasks with respect to the phase's independent joints
   ([0057]-[0061]), stacked with the knee rows into the extended Jacobian and solved by damped
   weighted least squares (block 37): θ̇_ind_ref = M (V + Kp E) ([0078]) with, on COG x y,
   Choi's ZMP term for stability ([0080]; present, gain 0 by default: on this plant it did not
   help) and, on the knee rows, the knee-maxima deterrent ([0082]); the knee rows are switched
   in near the straight knee (claim 12), and after each phase switch θ̇_ind_ref is blended from
   the previous joint rates over `PHASE_BLEND_S`;
5. inner loop (blocks 22-25): admittance velocity (Y stiffened near the equilibrium boundary,
   `controller.stiffening`; while walking on the patient's τ_EMG beyond the previous ticks'
   inverse-dynamics torque, `controller.admittance.PatientIntent`), velocity PI (the swing leg
   at a multiple of the gains), constrained inverse dynamics whose accelerations and sole
   wrenches are kept feasible (compressive, CoP inside the sole, inside the friction pyramid)
   by a small QP;
6. auxiliary force control of the load transfer on the dependent joints (block 48).

Tasks: single stance: COG x y z, trunk roll pitch yaw, swing-sole position and orientation
(kept flat and pointing forward) + 2 knee rows for 12 independent joints; double stance: COG x
y z and trunk attitude + 2 knee rows for 6 independent joints. The COG is held at the height the
legs reach in double stance (`walking_height`), with the height row at full weight (the patent's
light weight, [0086], is a gain here). The walk starts from the measured standing posture: the
plan descends from the standing COG height to c_z over the initial rest, its knee nominal
bending the knees (`crouch_knee_flexion`; a straight knee's height row is singular), and rises
back to standing from the last lift-off; what remains between the measured COG and the plan's
first COG is blended away over `COG_START_BLEND_S`. Measured on the patent's gait (10 strides,
seed 0): with c_z held from the first tick the knees had bent to 0.21 rad only by the first step,
which started 24.5 mm above c_z, and the walk ended 30 mm above it; COG height error 15.6 → 9.5
mm RMS, the c_z that walk 3 strides widen from 0.032-0.034 m below standing to 0.030-0.038 m.

Toe-off: a flat rear foot stops the body's advance once its ankle reaches the dorsiflexion
limit (the plant's end stop then acts with a torque the inverse dynamics does not know). So in
the double stances between steps, from the tick the rear ankle comes near that limit until
lift-off, the rear foot rolls on its toe line — a hinge contact in the constrained basis and the
CoP QP, its ankle pitch an extra independent joint held just inside the limit by one more task
row, so the heel rises as far as the body's advance needs. The leg then lifts off with its heel
up, and the swing reference starts from where the sole is: the offset of the sole centre and its
pitch decay together over `SWING_FLATTEN_S` (a rotation about the toe, so the toe does not dig
in) while the planned swing lifts the foot.

The patient's own torques act on the joints too: the motors supply the inverse-dynamics torque
minus the patient's share measured by EMG (τ_EMG), so that the patient's effort is neither fought
by the velocity loop nor added twice; the position loop still holds the reference motion (Y = 0
stays stiff), and the EMG error is all that remains a disturbance. Y then decides how far the
motion yields to the effort.

Joints the exoskeleton does not power (``unpowered``, moved by the patient alone) enter the
extended Jacobian as extra rows ([0077], [0119]-[0120], claim 13) while they are independent:
θ̇_j = measured θ̇_j with weight 1, so the other joints solve the Cartesian tasks around the
patient's motion instead of commanding one the joint cannot make; and the inverse dynamics holds
their torque at the patient's τ_EMG (an equality of its QP, their accelerations free), so the
other joints' torques do not count on one the joint cannot give.

ZMP term, sign: ċ_cmd = ċ_ref + Kp (c_ref - ĉ) + Kzmp (p̂ - p_ref): a measured ZMP behind its
reference slows the COG, which moves the ZMP forward (LIPM: p = c - c̈/ω²).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache

import numpy as np
import pinocchio as pin

from controller.admittance import PatientIntent, admittance_velocity
from controller.estimator import GRAVITY_MPS2, Estimate, Estimator
from controller.extended_jacobian import TaskRows, solve_extended
from controller.force_transfer import LoadTransferControl
from controller.gait import GaitParameters
from controller.inner_loop import (
    InnerLoopGains,
    JointVelocityLoop,
    SoleLimits,
    dependent_damping,
    inverse_dynamics,
)
from controller.jacobians import ConstrainedBasis, attitude_jacobian, constrained_basis, partition
from controller.kinematics import KNEE_COLUMNS, N_BASE, NominalModel
from controller.knee_deterrent import KneeMaximaDeterrent
from controller.lateral_shift import LateralShift
from controller.messages import JOINT_NAMES, N_JOINTS, SIDES, Command, Measurements
from controller.momentum_plan import MomentumPlanner
from controller.references import ReferenceGenerator, ReferenceSample, StandingPosture, Support
from controller.safe_stop import StopPlan
from controller.settings import ControllerSettings
from controller.smoothstep import smoothstep
from controller.stance import GaitEvents, Stance, transition
from controller.stiffening import Stiffening

COG_START_BLEND_S = 1.0
PHASE_BLEND_S = 0.04
STANCE_CODES = {state: i for i, state in enumerate(Stance)}
PRESS_DOWN_SPEED_MPS = 0.1
KNEE_ROWS_FULL_RAD = 0.15
KNEE_ROWS_OFF_RAD = 0.35
TOE_OFF_MAX_SHARE = 0.5  # the rear foot rolls only once its planned load share is below this
TOE_OFF_ANKLE_MARGIN_RAD = 0.05  # the rolling foot's ankle is held this far inside its limit
STOP_AFTER_TOUCHDOWN_S = 0.25  # a stop requested this long into a single stance: step first
TORQUE_LIMIT_MARGIN_NM = 0.01  # the command keeps this far inside each limit (rounding: 1e-12)
ANKLE_Y = tuple(JOINT_NAMES.index("ankle_y_" + side) for side in SIDES)
_STEPPING = (Stance.DOUBLE, Stance.SINGLE_LEFT, Stance.SINGLE_RIGHT)  # a next foot to place
_PLANNED_SUPPORT = {Support.DOUBLE: (0, 1), Support.LEFT: (0,), Support.RIGHT: (1,)}
SWING_FLATTEN_S = 0.15  # after a toe-off the swing sole flattens over this time [s]


@dataclass(frozen=True)
class OuterLoopGains:
    """Kp of block 34 [1/s], the ZMP gain [1/s] and the knee-deterrent gain [1/s]."""

    cog_xy: float = 8.0
    cog_z: float = 8.0
    attitude: float = 15.0
    swing_position: float = 25.0
    swing_orientation: float = 20.0
    zmp: float = 0.0
    knee_deterrent: float = 2.0
    cog_z_weight: float = 1.0
    damping: float = 0.05
    knee_margin_rad: float = 0.035  # the deterrent keeps the straightest knee this far from 0


@dataclass(frozen=True)
class WalkingGains:
    outer: OuterLoopGains = field(default_factory=OuterLoopGains)
    inner: InnerLoopGains = field(default_factory=InnerLoopGains)
    load_transfer_rate: float = 0.002
    plan_momentum: bool = True  # plan the COG for the multibody ZMP (`controller.momentum_plan`)


def knee_row_activation(knee_flexion_rad: np.ndarray) -> np.ndarray:
    """Share (0-1) of λ given to each knee row: 1 near the straight knee, 0 once well flexed.

    The patent's alternative [0074] (claim 12): the extended Jacobian replaces the plain one
    only when a knee nears the singular straight posture; here the switch is a smooth ramp
    between `KNEE_ROWS_FULL_RAD` and `KNEE_ROWS_OFF_RAD` so the solution stays continuous.
    Where the knee is well flexed the plain Jacobian is regular and the Cartesian tasks are met
    exactly; the quasi-arbitrary knee references then no longer pull against them.
    """
    s = (knee_flexion_rad - KNEE_ROWS_FULL_RAD) / (KNEE_ROWS_OFF_RAD - KNEE_ROWS_FULL_RAD)
    return 1.0 - smoothstep(s)[0]


def walking_height(standing_m: float, leg_m: float, step_m: float) -> float:
    """The COG height [m] above the ground of a gait: the cart-table height z_c and c_z at once.

    In double stance the legs (``leg_m``: the pelvis's height above the soles in standing) are
    half a step from the pelvis on either side, so it is lower by leg - sqrt(leg² - (step/2)²)
    than in standing. The walk holds the COG there throughout, with a full-weight height row,
    so the body moves at the constant height the preview's cart-table model assumes. Before
    (c_z just below standing, reached only in single stance, with a light height row [0086]),
    each step was a vault the plan did not contain: the COG sank 3 cm in double stance and
    climbed back in single stance, paying for the climb with its forward speed, and every step
    of 0.4 m or more fell.
    """
    return standing_m - (leg_m - np.sqrt(leg_m**2 - (step_m / 2) ** 2))


def crouch_knee_flexion(drop_m: float, leg_m: float) -> float:
    """Knee flexion [rad] that lowers the pelvis by ``drop_m`` [m] below its standing height
    ``leg_m`` [m], thigh and shank taken as equal and tilted alike: drop = leg (1 - cos(θ/2))."""
    return 2.0 * math.acos(1.0 - min(max(drop_m / leg_m, 0.0), 1.0))


class WalkingController:
    """Measurements in, motor torques out; reads nothing of the plant but its sensors."""

    def __init__(
        self,
        model: pin.Model,
        gait: GaitParameters,
        settings: ControllerSettings,
        dt_s: float,
        soles: SoleLimits,
        gains: WalkingGains | None = None,
        unpowered: tuple[int, ...] = (),
    ) -> None:
        self.nominal = NominalModel(model)
        self.lower_limit_rad = model.lowerPositionLimit[7:].copy()
        self.torque_limit_nm = model.effortLimit[6:] - TORQUE_LIMIT_MARGIN_NM
        self.unpowered = tuple(sorted(unpowered))
        usable = soles.usable_fraction
        self.stiffening = Stiffening(usable * soles.half_length_m, usable * soles.half_width_m)
        self.patient_intent = PatientIntent(dt_s, N_JOINTS)
        self.gait = gait
        self.settings = settings
        self.dt_s = dt_s
        self.gains = gains or WalkingGains()
        self.soles = soles
        self.weight_n = self.nominal.total_mass_kg * GRAVITY_MPS2
        self.velocity_loop = JointVelocityLoop(dt_s, self.gains.inner)
        self.load_transfer = LoadTransferControl(self.gains.load_transfer_rate)
        self.knees = KneeMaximaDeterrent(
            dt_s, 2.0 * gait.t_step_s, self.gains.outer.knee_margin_rad
        )
        self.stance = Stance.STARTING
        self.references: ReferenceGenerator | None = None
        self.estimator: Estimator | None = None
        self.lateral: LateralShift | None = None
        self.receiving_foot = 0
        self.joint_velocity_ref = np.zeros(N_JOINTS)  # last full θ̇_ref, dependent joints too
        self.blend_from = np.zeros(N_JOINTS)
        self.switch_t_s = -np.inf
        self.swing_step = -1  # plan step index of the current (or last) single stance
        self.completed_step = -1  # plan step index of the last touchdown
        self.t0_s = 0.0
        self.start_offset_m: np.ndarray | None = None
        self.stop_requested = False
        self.stop_decided = False  # whether a requested stop starts at once or waits
        self.stop_waits_in: Stance | None = None  # ... till the stance leaves this state
        self.stop: StopPlan | None = None
        self.last_reference: ReferenceSample | None = None
        self.toe_off = False
        self.swing_start: tuple[np.ndarray, float] | None = None  # sole offset [m], pitch [rad]

    @property
    def finished(self) -> bool:
        return self.stance is Stance.STANDING

    def request_stop(self) -> None:
        """Stop safely: the plan is frozen and `StopPlan` takes over (the swing foot put down,
        the COG brought to rest between the soles, then standing) and the load-transfer control
        is switched off (`controller.safe_stop`). From the next tick on, except that a request
        `STOP_AFTER_TOUCHDOWN_S` or more into a single stance first completes the planned step
        (the stop starts at its touchdown), and one in a double stance whose rear foot already
        rolls on its toe first lets that foot lift off (the stop starts in the single stance).

        Measured on the patent's gait (2 strides, 20 requests at phase-uniform instants of the
        second stride): stopped at once, the requests 41-78 % of the way through a single stance
        fell, 8 of 8, the swing foot put down short of its footprint and then unloaded and slid;
        with the step completed they are at rest 1.35-1.65 s after the request. The two requests
        0.11 s into a double stance fell too: the COG, planned to rest at the capture point over
        the front sole, left the rear leg 0.47 m behind it, the rear heel up and both ankles at
        their dorsiflexion stops, and sank 5 cm in a lunge; from the lift-off 0.06 s later they
        stop like the other early swings. On the slow gait the 20 stops of the tests stay at
        rest within 1.5 s either way.
        """
        self.stop_requested = True
        self.disable_load_transfer()

    def disable_load_transfer(self) -> None:
        """Switch off the auxiliary force control (block 48): τ_aux stays zero from now on."""
        self.load_transfer = LoadTransferControl(0.0)

    def distrust_encoders(self, faulty: np.ndarray) -> None:
        """The encoders of the joints ``faulty`` (12,) bool read reconstructed values: a faulty
        ankle's or hip rotation's velocity loop runs at lower gains (`JointVelocityLoop.derate`)."""
        self.velocity_loop.derate(faulty)

    def _stop_waits(self, t_s: float) -> bool:
        """Whether a requested stop still waits for the touchdown ending this single stance, or
        for the lift-off ending this double stance."""
        if not self.stop_decided:  # at the request's first tick
            self.stop_decided = True
            into_stance_s = t_s - self.switch_t_s  # switch_t_s: this stance's start
            if (self.stance.swing_foot >= 0 and into_stance_s >= STOP_AFTER_TOUCHDOWN_S) or (
                self.stance is Stance.DOUBLE and self.toe_off
            ):
                self.stop_waits_in = self.stance
        return self.stance is self.stop_waits_in

    def _reference(self, meas: Measurements) -> ReferenceSample:
        assert self.references is not None
        if (
            self.stop_requested
            and self.stop is None
            and self.last_reference is not None
            and not self._stop_waits(meas.t_s)
        ):
            soles = np.asarray(meas.foot_position_m, dtype=float)
            self.stop = StopPlan(self.last_reference, soles, self.stance, meas.t_s)
        if self.stop is None:
            assert self.lateral is not None
            self.last_reference = self.lateral.shifted(self.references.step())
            return self.last_reference
        soles, com = np.asarray(meas.foot_position_m), np.asarray(meas.com_position_m)
        return self.stop.sample(meas.t_s, self.stance, soles, com)

    def _plan(self, joint_angle_rad: np.ndarray, soles_world_m: np.ndarray, momentum: bool):
        """The walk's reference generator from a standing posture, and its pendulum height;
        ``momentum``: with the planned angular momentum in its COG plan (if the gains say so)."""
        q0 = self.nominal.configuration(np.zeros(3), np.eye(3), joint_angle_rad)
        soles = self.nominal.sole_placements(q0)
        com0 = pin.centerOfMass(self.nominal.model, self.nominal.data, q0)
        standing = float(com0[2] - soles[0].translation[2])
        leg = float(self.nominal.data.oMi[1].translation[2] - soles[0].translation[2])
        z_c = walking_height(standing, leg, self.gait.step_length_m)
        walking_m = z_c if self.gait.cog_height_m is None else self.gait.cog_height_m
        gait = self.gait.model_copy(update={"cog_height_m": walking_m})
        planner = None
        if momentum and self.gains.plan_momentum:
            planner = MomentumPlanner(self.nominal, joint_angle_rad)
        posture = StandingPosture(standing, crouch_knee_flexion(standing - walking_m, leg))
        generator = ReferenceGenerator(gait, self.dt_s, soles_world_m, z_c, planner, posture)
        return generator, z_c

    def planned_duration_s(self, q0: np.ndarray) -> float:
        """Duration [s] of the planned walk from the standing configuration q0 [nq]."""
        return self._plan(q0[7:], self.nominal.sole_positions_m(q0), False)[0].duration_s

    def progress_labels(self) -> tuple[str | None, str | None]:
        """(stride, phase) for progress displays."""
        if self.references is None:
            return None, self.stance.value
        # Steps 2k - 1 and 2k make stride k; the first and last (half) steps count with the
        # first and last strides.
        stride = min(max(self.completed_step, 0) // 2 + 1, self.gait.strides)
        return f"{stride}/{self.gait.strides}", self.stance.value.replace("_", " ")

    def prepare(self, meas: Measurements) -> None:
        """Plan the walk from the standing reading ``meas`` before the first tick (with the planned
        angular momentum this takes 1-2.5 s, far beyond a tick's budget); `step` plans on its
        first tick instead if this was not called."""
        if self.references is None:
            self._start(meas)

    def _start(self, meas: Measurements) -> None:
        soles_world = np.asarray(meas.foot_position_m, dtype=float)
        self.references, z_c = self._plan(np.asarray(meas.joint_angle_rad), soles_world, True)
        self.estimator = Estimator(self.nominal, self.dt_s, z_c)
        self.lateral = LateralShift(self.dt_s, math.sqrt(GRAVITY_MPS2 / z_c))
        est = self.estimator.reset(meas)
        self.receiving_foot = 1 - self.references.footsteps[0].foot
        self.t0_s = meas.t_s
        self.start_cog_m = est.cog_m.copy()

    def step(self, meas: Measurements) -> Command:
        if self.references is None or self.estimator is None:
            self._start(meas)
        assert self.references is not None and self.estimator is not None
        assert self.lateral is not None
        ref = self._reference(meas)
        self._advance_stance(ref, meas)
        supports = self.stance.support_feet
        self._switch_toe_off(self._toe_off_now(ref, meas), meas.t_s)
        toe_x = self.soles.half_length_m
        toe_foot = 1 - self.receiving_foot if self.toe_off else -1
        est = self.estimator.update(meas, supports, toe_foot, toe_x)
        if self.stop is None and self.stance in _STEPPING:
            self.lateral.update(ref, est.cog_m, est.cog_velocity_mps)
        part = partition(supports, self.receiving_foot, self.toe_off)
        basis = constrained_basis(est.kin, part, toe_x)
        tasks, cog_ref = self._tasks(ref, est, basis, meas.t_s - self.t0_s)
        if self.toe_off:
            tasks.insert(-1, self._ankle_hold_row(est, basis, toe_foot))
        extension = 1 + sum(t.name == "unpowered" for t in tasks)
        solution = solve_extended(tasks, len(tasks) - extension, self.gains.outer.damping)
        velocity_ind = self._blend_phase_switch(meas.t_s, part.independent, solution.joint_velocity)
        velocity_ref = _on_all_joints(velocity_ind, basis)
        self.joint_velocity_ref = velocity_ref
        v_ind = est.v[part.independent_columns]
        stiffening = self.stiffening.factor(
            meas.t_s,
            self.settings.admittance,
            est.cog_m,
            est.cog_velocity_mps,
            est.kin.sole_position_m,
            est.kin.sole_rotation,
        )
        admittance = self.settings.admittance * stiffening
        walking = ref.step_index >= 0 and self.stance is not Stance.STANDING
        intent = self.patient_intent.intent(meas.emg_torque_nm, walking)
        v_patient = admittance_velocity(admittance, intent, basis)
        swing = self.stance.swing_foot
        swing_joints = self._leg_joints(swing) if swing >= 0 else ()
        stopping_on_both_feet = self.stop is not None and swing < 0
        cog_rows = next(t.jacobian for t in tasks if t.name == "cog")  # J_com S, from _tasks
        accel = self.velocity_loop.acceleration(
            part.independent,
            velocity_ind,
            v_patient,
            v_ind,
            swing_joints,
            cog_rows if stopping_on_both_feet else None,
        )
        share = np.asarray(ref.load_share_ref, dtype=float)
        given = (self.unpowered, np.asarray(meas.emg_torque_nm)[list(self.unpowered)])
        tau_aux, share_error = self.load_transfer.update(est.kin, basis, est.vertical_load_n, share)
        demanded = _on_all_joints(velocity_ind + v_patient, basis)  # what sum block 23 asks
        damping = dependent_damping(est.kin, basis, self.gains.inner, demanded, est.v)
        added = tau_aux + damping - meas.emg_torque_nm  # on top of the inverse dynamics
        bounds = (-self.torque_limit_nm - added, self.torque_limit_nm - added)
        tau, wrench, accel_correction = inverse_dynamics(
            est.kin, basis, accel, share, self.soles, swing_joints, given, bounds
        )
        self.velocity_loop.back_calculate(accel_correction)
        self.patient_intent.observe(tau)
        tau = tau + added
        return Command(
            joint_torque_nm=tau,
            diagnostics={
                "stance": float(STANCE_CODES[self.stance]),
                "cog_ref_m": cog_ref,
                "cog_est_m": est.cog_m,
                "cog_velocity_est_mps": est.cog_velocity_mps,
                "zmp_ref_m": np.asarray(ref.zmp_ref_m, dtype=float),
                "zmp_est_m": est.zmp_m,
                "cop_measured_m": est.cop_measured_m,
                "sole_ref_m": np.asarray(ref.sole_m, dtype=float),
                "sole_est_m": est.kin.sole_position_m,
                "knee_nominal_rad": np.asarray(ref.knee_nominal_rad, dtype=float),
                "trunk_rpy_ref_rad": np.asarray(ref.trunk_rpy_rad, dtype=float),
                "load_share_ref": share,
                "load_share_error_n": share_error,
                "joint_velocity_ref_rad_s": velocity_ref,
                "tau_aux_nm": tau_aux.copy(),
                "planned_cop_m": _planned_cop(wrench, supports, est),
                "jacobian_condition_plain": solution.condition_plain,
                "jacobian_condition_extended": solution.condition_extended,
                "acceleration_correction_rad_s2": math.sqrt(accel_correction.dot(accel_correction)),
                "admittance_rad_per_s_nm": admittance,
                "patient_velocity_rad_s": _on_all_joints(v_patient, basis),
                "patient_intent_torque_nm": intent,
                "stiffening_engaged": float(self.stiffening.engaged),
                "capture_point_margin_est_m": self.stiffening.margin_m,
                "stiffening_events": float(len(self.stiffening.events)),
            },
        )

    def _toe_off_now(self, ref: ReferenceSample, meas: Measurements) -> bool:
        """Whether the rear foot rolls on its toe line at this tick.

        In the double stances between steps (not at the start, the stop or a safe stop), once
        the plan has moved at least half of the load off it (its CoP pinned to the toe line
        must not carry the body's balance) and its ankle comes within 2·`TOE_OFF_ANKLE_MARGIN_RAD`
        of its dorsiflexion limit (the flat foot can let the body go no further); then until
        lift-off.
        """
        if self.stance is not Stance.DOUBLE or self.stop is not None:
            return False
        if self.toe_off:
            return True
        rear = 1 - self.receiving_foot
        if ref.load_share_ref[rear] > TOE_OFF_MAX_SHARE:
            return False
        ankle = ANKLE_Y[rear]
        angle = float(meas.joint_angle_rad[ankle])
        return angle < self.lower_limit_rad[ankle] + 2.0 * TOE_OFF_ANKLE_MARGIN_RAD

    def _switch_toe_off(self, toe_off: bool, t_s: float) -> None:
        """Enter or leave the toe contact: a new joint partition, so blend as at a phase switch."""
        if toe_off == self.toe_off:
            return
        self.toe_off = toe_off
        self.velocity_loop.reset([ANKLE_Y[1 - self.receiving_foot]])
        self.blend_from = self.joint_velocity_ref.copy()
        self.switch_t_s = t_s

    def _ankle_hold_row(self, est: Estimate, basis: ConstrainedBasis, foot: int) -> TaskRows:
        """The rolling foot's ankle held `TOE_OFF_ANKLE_MARGIN_RAD` inside its dorsiflexion limit:
        the heel rises as far as the body's advance needs, and no further."""
        ankle = ANKLE_Y[foot]
        row = np.zeros((1, len(basis.partition.independent)))
        row[0, basis.partition.independent.index(ankle)] = 1.0
        hold = self.lower_limit_rad[ankle] + TOE_OFF_ANKLE_MARGIN_RAD
        target = self.gains.outer.swing_orientation * (hold - est.q[7 + ankle])
        return TaskRows("ankle hold", row, np.array([target]), np.ones(1))

    @staticmethod
    @cache
    def _leg_joints(foot: int) -> tuple[int, ...]:
        """JOINT_NAMES indices of the leg of foot 0 (left) or 1 (right)."""
        return tuple(j for j, name in enumerate(JOINT_NAMES) if name.endswith("_" + SIDES[foot]))

    def _blend_phase_switch(
        self, t_s: float, independent: tuple[int, ...], solution: np.ndarray
    ) -> np.ndarray:
        """θ̇_ind_ref, blended over `PHASE_BLEND_S` from the joint rates before a phase switch.

        Each phase has its own task set, so the least-squares optimum jumps when the stance
        changes; without the blend the jump would reach the joints as an acceleration spike.
        """
        s, _ = smoothstep((t_s - self.switch_t_s) / PHASE_BLEND_S)
        if s >= 1.0:
            return solution
        return (1.0 - s) * self.blend_from[list(independent)] + s * solution

    def _advance_stance(self, ref: ReferenceSample, meas: Measurements) -> None:
        assert self.references is not None and self.estimator is not None
        load = np.asarray(meas.foot_force_n, dtype=float)[:, 2] / self.weight_n
        events = GaitEvents(
            planned_support=_PLANNED_SUPPORT[ref.support],
            planned_phase_time_s=ref.phase_time_s,
            planned_phase_duration_s=ref.phase_duration_s,
            last_step=self.swing_step == len(self.references.footsteps) - 1,
            plan_finished=self.references.finished,
            load_fraction=(float(load[0]), float(load[1])),
            new_step=ref.step_index > self.completed_step,
        )
        if self.stop is None:
            new = transition(self.stance, events)
        else:
            soles = np.asarray(meas.foot_position_m)
            new = self.stop.next_stance(self.stance, events.load_fraction, soles, meas.t_s)
        if new is self.stance:
            return
        changed_leg = self.stance.swing_foot if new.swing_foot < 0 else new.swing_foot
        if changed_leg >= 0:
            self.velocity_loop.reset(list(self._leg_joints(changed_leg)))
        if self.stance.swing_foot >= 0 and len(new.support_feet) == 2:
            landed = self.stance.swing_foot
            self.receiving_foot = landed
            self.completed_step = self.swing_step
        if new.swing_foot >= 0:
            self.swing_step = ref.step_index
        self.blend_from = self.joint_velocity_ref.copy()
        self.switch_t_s = meas.t_s
        self.load_transfer.reset()
        self.swing_start = None
        self.stance = new

    def _tasks(
        self, ref: ReferenceSample, est: Estimate, basis: ConstrainedBasis, t_s: float
    ) -> tuple[list[TaskRows], np.ndarray]:
        g = self.gains.outer
        S = basis.S
        if self.start_offset_m is None:
            self.start_offset_m = self.start_cog_m - np.asarray(ref.cog_m, dtype=float)
        blend, blend_rate = smoothstep(t_s / COG_START_BLEND_S)
        cog_ref = np.asarray(ref.cog_m, dtype=float) + (1.0 - blend) * self.start_offset_m
        cog_vel = (
            np.asarray(ref.cog_velocity_mps, dtype=float)
            - (blend_rate / COG_START_BLEND_S) * self.start_offset_m
        )
        zmp_term = g.zmp * (est.zmp_m - np.asarray(ref.zmp_ref_m, dtype=float))
        gain = np.array([g.cog_xy, g.cog_xy, g.cog_z])
        cog_target = cog_vel + gain * (cog_ref - est.cog_m)
        cog_target[:2] += zmp_term
        rotation_ref = pin.rpy.rpyToMatrix(*np.asarray(ref.trunk_rpy_rad, dtype=float))
        attitude_error = pin.log3(rotation_ref @ est.kin.base_rotation.T)
        tasks = [
            TaskRows(
                "cog",
                est.kin.com_jacobian @ S,
                cog_target,
                np.array([1.0, 1.0, g.cog_z_weight]),
            ),
            TaskRows(
                "attitude", attitude_jacobian(est.kin) @ S, g.attitude * attitude_error, np.ones(3)
            ),
        ]
        swing = self.stance.swing_foot
        if swing >= 0:
            tasks.append(self._swing_rows(ref, est, S, swing, t_s + self.t0_s - self.switch_t_s))
        knee_angles = est.q[[KNEE_COLUMNS[0] + 1, KNEE_COLUMNS[1] + 1]]
        knee_error = self.knees.update(knee_angles)
        knee_rows = _knee_rows(basis.partition.independent)
        knee_target = np.asarray(ref.knee_nominal_velocity_rad_s) + g.knee_deterrent * knee_error
        if self.stop is not None:
            knee_target = self.stop.knee_rates(knee_angles, swing >= 0, g.knee_deterrent)
        weight = self.settings.knee_weight * knee_row_activation(knee_angles)
        tasks.extend(self._unpowered_rows(basis, est))
        tasks.append(TaskRows("knees", knee_rows, knee_target, weight))
        return tasks, cog_ref

    def _unpowered_rows(self, basis: ConstrainedBasis, est: Estimate) -> list[TaskRows]:
        """Rows θ̇_j = measured θ̇_j for the unpowered independent joints ([0077], claim 13)."""
        independent = basis.partition.independent
        joints = [j for j in self.unpowered if j in independent]
        if not joints:
            return []
        rows = np.zeros((len(joints), len(independent)))
        rows[np.arange(len(joints)), [independent.index(j) for j in joints]] = 1.0
        target = est.v[[N_BASE + j for j in joints]]
        return [TaskRows("unpowered", rows, target, np.ones(len(joints)))]

    def _swing_rows(
        self, ref: ReferenceSample, est: Estimate, S: np.ndarray, swing: int, lifted_s: float
    ) -> TaskRows:
        """Swing-sole rows; ``lifted_s`` [s] is the time since lift-off."""
        g = self.gains.outer
        rotation = est.kin.sole_rotation[swing]
        if self.swing_start is None:
            offset = est.sole_filtered_m[swing] - np.asarray(ref.sole_m[swing], dtype=float)
            pitch = float(np.arctan2(-rotation[2, 0], rotation[0, 0]))
            self.swing_start = (offset, pitch) if pitch > 0.0 else (np.zeros(3), 0.0)
        offset, lift_pitch = self.swing_start
        s, s_rate = smoothstep(lifted_s / SWING_FLATTEN_S)
        target_pos = np.asarray(ref.sole_m[swing], dtype=float) + (1.0 - s) * offset
        target_vel = np.asarray(ref.sole_velocity_mps[swing], dtype=float)
        target_vel = target_vel - (s_rate / SWING_FLATTEN_S) * offset
        position_error = target_pos - est.sole_filtered_m[swing]
        linear = target_vel + g.swing_position * position_error
        if ref.swing_foot != swing:
            # Late touchdown: the plan has landed this foot; press it down until contact.
            linear[2] = -PRESS_DOWN_SPEED_MPS
        # Pointing forward, flat once the lift-off pitch has decayed: error log3(R_ref R̂ᵀ).
        pitch = (1.0 - s) * lift_pitch
        rotation_ref = pin.rpy.rpyToMatrix(0.0, pitch, 0.0)
        pitch_rate = -lift_pitch * s_rate / SWING_FLATTEN_S
        angular = np.array([0.0, pitch_rate, 0.0]) + g.swing_orientation * pin.log3(
            rotation_ref @ rotation.T
        )
        target = np.concatenate([linear, angular])
        return TaskRows("swing", est.kin.sole_jacobian[swing] @ S, target, np.ones(6))


@cache
def _knee_rows(independent: tuple[int, ...]) -> np.ndarray:
    """(2, n_ind) rows selecting the knees among the independent joints (read-only)."""
    cols = [N_BASE + j for j in independent]
    rows = np.zeros((2, len(cols)))
    for row, column in enumerate(KNEE_COLUMNS):
        rows[row, cols.index(column)] = 1.0
    rows.setflags(write=False)
    return rows


def _on_all_joints(velocity_ind: np.ndarray, basis: ConstrainedBasis) -> np.ndarray:
    """(12,) joint rates [rad/s] of independent rates (n_ind,): θ̇_dep = J_θdep θ̇_ind."""
    out = np.zeros(N_JOINTS)
    part = basis.partition
    out[part.independent_joints] = velocity_ind
    if part.dependent:
        out[part.dependent_joints] = basis.joint_dependency @ velocity_ind
    return out


_COP_FROM_MOMENT = np.array([-1.0, 1.0])  # (m_y, m_x) / f_z -> CoP (x, y) offset


def _planned_cop(wrench: np.ndarray, supports: tuple[int, ...], est: Estimate) -> np.ndarray:
    """Centre of pressure (x, y) [m] of the sole wrenches the inverse dynamics planned."""
    force = wrench[:, 2]
    total = force.sum()
    if total <= 0.0:
        return est.cog_m[:2].copy()
    # Each sole's CoP: its centre + (-m_y, m_x) / f_z.
    offset = wrench[:, [4, 3]] * _COP_FROM_MOMENT / np.maximum(force, 1.0)[:, None]
    points = est.kin.sole_position_m[list(supports), :2] + offset
    return force @ points / total

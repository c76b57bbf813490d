"""The reference generator (blocks 18/31 of Fig. 23; [0045]-[0056], claims 5-6), run on line.

From the gait parameters it plans the footsteps (`controller.footsteps`) and produces, tick by
tick, every Cartesian reference of the outer loop: COG x, y from ZMP preview control
(`controller.preview`), COG z = c_z ([0055]), trunk attitude (0, δ, 0) ([0054]), both sole
centres with the swing trajectory (`controller.swing`), the load share of the double-stance
force transfer ([0095], [0100]) and the nominal knee flexion (`controller.knee_nominal`).

Choices where the patent is vague (and why):

- The preview horizon is 2.0 s (the patent's experiment suggests about 1.6 s; measured on the
  default gait at 1 ms, 1.6 s leaves 7 mm of ZMP error at z_c = 1.1 m and 11 mm at 1.3 m, where
  2.0 s keeps it under 4 mm from 0.5 to 1.3 m). The walk starts with a rest of the same length,
  so the COG starts at rest and the preview sees the first step coming; the final rest of 2 s
  lets the COG settle over the centre of the feet (to < 0.3 mm).
- Preview weights Qe = 1, R = 1e-7 (Kajita et al. 2003 use 1e-6 at 5 ms; 1e-7 cuts the ZMP
  error by 40-50 % at 1-5 ms ticks). The cart-table height z_c is `com_height_m` for the walk (the
  gains are computed once).
- A parameter change (`request`) takes effect at the next step boundary (the start of a step's
  double stance): the steps from there on are re-planned at once, and the preview window fades
  from the old ZMP reference to the new one over 0.5 s (`controller.zmp_track`; the fade must
  stay shorter than the shortest step, 0.6 s), so the COG, a state of the servo, stays smooth
  and its cart-table ZMP stays on the support foot while it adapts (measured: within 5 mm of
  the new reference again about 1.1 s after the request, for step 0.5 -> 0.3 m with T_step
  0.9 -> 1.1 s). c_z and δ move to their new values along a smootherstep over the first new step;
  the trunk lean also rises from 0 (upright standing) to δ over the initial rest.
- The knee nominal is blended from 0 (straight) over the first step and back to 0 over the last
  one, with a smootherstep weight; its phase follows `knee_nominal.step_phase`.
- Given a `MomentumPlanner`, the servo plans the COG for p_ref - d, d the CoP shift of the
  planned motion's angular momentum (Kajita et al. 2003's second pass, `controller.momentum_plan`):
  at construction, and from the current state at each `request`, a copy of the generator runs
  the rest of the walk on p_ref alone, and its references give d. The samples keep p_ref.

`step()` returns the sample of the current tick (the first call: t = 0) and then advances.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from controller.footsteps import (
    TIME_TOLERANCE_S,
    Footstep,
    Phase,
    PhaseKind,
    Support,
    plan_walk,
    replan,
)
from controller.gait import GAIT_RANGES, GaitParameters
from controller.knee_nominal import step_phase, textbook_knee
from controller.momentum_plan import SAMPLE_S, MomentumPlanner
from controller.preview import PreviewGains, PreviewServo, preview_gains
from controller.swing import SwingTrajectory
from controller.zmp_track import ZmpTrack

__all__ = [
    "ReferenceGenerator",
    "ReferenceInputError",
    "ReferenceSample",
    "StandingPosture",
    "Support",
]

PREVIEW_HORIZON_S = 2.0
PREVIEW_ZMP_WEIGHT = 1.0
PREVIEW_JERK_WEIGHT = 1e-7
INITIAL_REST_S = PREVIEW_HORIZON_S
FINAL_REST_S = 2.0
REPLAN_FADE_S = 0.5
DT_RANGE_S = (1e-4, 0.02)


class ReferenceInputError(ValueError):
    """An invalid argument of the reference generator; carries the field, value and range."""

    def __init__(self, field: str, value: object, valid: str) -> None:
        super().__init__(f"{field} must be {valid} (got {value!r})")
        self.field = field
        self.value = value
        self.valid = valid


@dataclass(frozen=True)
class ReferenceSample:
    """Every reference at one tick, SI units, world frame (x forward, y left, z up).

    Feet are indexed 0 = left, 1 = right. Arrays are read-only.
    """

    t_s: float
    support: Support
    step_index: int  # latest step started (-1 before the first)
    phase_time_s: float  # time since the start of the current planned phase
    phase_duration_s: float
    load_share_ref: np.ndarray  # (2,) fraction of the total vertical load on [left, right]
    cog_m: np.ndarray  # (3,) [m]
    cog_velocity_mps: np.ndarray  # (3,) [m/s]
    cog_acceleration_mps2: np.ndarray  # (3,) [m/s²]
    zmp_ref_m: np.ndarray  # (2,) [m]
    sole_m: np.ndarray  # (2, 3) sole-centre references [m]
    sole_velocity_mps: np.ndarray  # (2, 3) [m/s]
    swing_foot: int  # 0 or 1 in single stance, -1 in double stance
    knee_nominal_rad: np.ndarray  # (2,) knee flexion, MODEL convention (+ = flexion) [rad]
    knee_nominal_velocity_rad_s: np.ndarray  # (2,) [rad/s]
    trunk_rpy_rad: np.ndarray  # (3,) roll, pitch, yaw = (0, δ, 0) [rad]
    trunk_rate_rad_s: np.ndarray  # (3,) [rad/s] (non-zero only while δ changes)


@dataclass(frozen=True)
class StandingPosture:
    """Where the walk starts and ends: the COG height of upright standing [m], and the knee
    flexion [rad] that lowers the COG to the walking height c_z."""

    cog_height_m: float
    walking_knee_rad: float


def _read_only(values: np.ndarray) -> np.ndarray:
    values.setflags(write=False)
    return values


def _smootherstep(s: float) -> tuple[float, float, float]:
    """10s³ - 15s⁴ + 6s⁵, clipped to [0, 1], and its first two derivatives d/ds (zero at ends)."""
    s = min(max(s, 0.0), 1.0)
    return (
        s**3 * (10.0 - 15.0 * s + 6.0 * s * s),
        30.0 * s * s * (1.0 - s) ** 2,
        60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
    )


def _ramp(
    start: float, end: float, t_s: float, t0_s: float, duration_s: float
) -> tuple[float, float, float]:
    """Value, rate [/s] and second derivative [/s²] at t_s of a smootherstep from ``start`` at
    t0_s to ``end`` duration_s later (held before and after)."""
    if start == end:
        return end, 0.0, 0.0
    weight, weight_rate, weight_curvature = _smootherstep((t_s - t0_s) / duration_s)
    change = end - start
    return (
        start + change * weight,
        change * weight_rate / duration_s,
        change * weight_curvature / duration_s**2,
    )


@lru_cache(maxsize=8)
def _gains(dt_s: float, com_height_m: float) -> PreviewGains:
    horizon = math.ceil(PREVIEW_HORIZON_S / dt_s - 1e-9)
    return preview_gains(dt_s, com_height_m, PREVIEW_ZMP_WEIGHT, PREVIEW_JERK_WEIGHT, horizon)


class ReferenceGenerator:
    """On-line reference generator for one walk from even standing back to even standing.

    params: the gait; dt_s: tick [s]; initial_soles_m: (2, 3) [left, right] sole centres at the
    start [m]; com_height_m: cart-table height z_c [m], also c_z when params.cog_height_m is None;
    momentum: the planner of the multibody share d of the ZMP (`controller.momentum_plan`), or
    None to plan on the cart-table model alone; standing: the upright posture the walk starts
    from and ends in, or None to hold c_z and straight knee nominals in the rests as well.
    """

    def __init__(
        self,
        params: GaitParameters,
        dt_s: float,
        initial_soles_m: np.ndarray,
        com_height_m: float,
        momentum: MomentumPlanner | None = None,
        standing: StandingPosture | None = None,
    ) -> None:
        _check_inputs(dt_s, initial_soles_m, com_height_m)
        self.standing = standing
        self.dt_s = float(dt_s)
        self.com_height_m = float(com_height_m)
        self._plan = plan_walk(params, np.asarray(initial_soles_m), INITIAL_REST_S, FINAL_REST_S)
        gains = _gains(self.dt_s, self.com_height_m)
        self._horizon = gains.horizon_steps
        self._fade_ticks = round(REPLAN_FADE_S / self.dt_s)
        self._servo = PreviewServo(gains, self._plan.phases[0].zmp_start_m)
        self._knee = textbook_knee()
        self._tick = 0
        self._phase_index = 0
        self._zmp = ZmpTrack(self._sample_zmp_reference(), self._horizon)
        self._momentum = momentum
        self._servo_zmp = self._zmp
        if momentum is not None:
            self._servo_zmp = ZmpTrack(self._servo_zmp_reference(), self._horizon)

    @property
    def footsteps(self) -> list[Footstep]:
        return list(self._plan.footsteps)

    @property
    def duration_s(self) -> float:
        """Planned duration of the walk, including the final rest [s]."""
        return self._plan.duration_s

    @property
    def t_s(self) -> float:
        """Time of the sample the next `step()` returns [s]."""
        return self._tick * self.dt_s

    @property
    def finished(self) -> bool:
        return self.t_s >= self.duration_s - TIME_TOLERANCE_S

    def request(self, params: GaitParameters) -> float | None:
        """Use `params` from the next step boundary on; returns that boundary's time [s].

        The current step is not changed. Returns None (and changes nothing) when the last step
        has already started.
        """
        t_now = self.t_s
        upcoming = [s for s in self._plan.footsteps if s.t_start_s > t_now + TIME_TOLERANCE_S]
        if not upcoming:
            return None
        first = upcoming[0].index
        self._plan = replan(self._plan, first, params)
        self._zmp.replace(self._sample_zmp_reference(), self._tick, self._fade_ticks)
        self._phase_index = self._plan.phase_index_at(t_now)
        if self._momentum is not None:
            self._servo_zmp.replace(self._servo_zmp_reference(), self._tick, self._fade_ticks)
        return self._plan.footsteps[first].t_start_s

    def step(self) -> ReferenceSample:
        """The references of the current tick; then advance one tick."""
        t_s = self.t_s
        phases = self._plan.phases
        while (
            self._phase_index + 1 < len(phases)
            and phases[self._phase_index + 1].t_start_s <= t_s + TIME_TOLERANCE_S
        ):
            self._phase_index += 1
        sample = self._sample(t_s, phases[self._phase_index])
        self._advance()
        return sample

    def _advance(self) -> None:
        """One tick of the preview servo."""
        self._servo.advance(self._servo_zmp.now(self._tick), self._servo_zmp.ahead(self._tick))
        self._tick += 1

    def _sample_times_s(self) -> np.ndarray:
        return np.arange(math.ceil(self.duration_s / self.dt_s) + self._horizon + 2) * self.dt_s

    def _sample_zmp_reference(self) -> np.ndarray:
        return self._plan.zmp_reference(self._sample_times_s())

    def _servo_zmp_reference(self) -> np.ndarray:
        """The ZMP reference the servo plans the COG for, p_ref - d (K, 2) [m], d from now on
        (Kajita's second pass): the samples keep p_ref, where the CoP should be."""
        assert self._momentum is not None
        first = self._first_pass()
        every = max(round(SAMPLE_S / self.dt_s), 1)
        postures = []
        while not first.finished:
            if (first._tick - self._tick) % every == 0:
                postures.append(first.step())
            else:
                first._advance()
        offsets = self._momentum.offsets_m(postures, every * self.dt_s)
        planned_s = np.array([posture.t_s for posture in postures])
        times_s = self._sample_times_s()
        reference = self._sample_zmp_reference()
        for axis in range(2):
            reference[:, axis] -= np.interp(times_s, planned_s, offsets[:, axis], 0.0, 0.0)
        return reference

    def _first_pass(self) -> ReferenceGenerator:
        """A copy of this generator from now on that plans on p_ref alone (Kajita's first)."""
        first = copy.copy(self)
        first._servo = copy.deepcopy(self._servo)
        first._zmp = copy.copy(self._zmp)
        first._servo_zmp = first._zmp
        first._momentum = None
        return first

    def _step_of(self, phase: Phase) -> Footstep | None:
        if phase.step_index < 0:
            return None
        return self._plan.footsteps[phase.step_index]

    def _sample(self, t_s: float, phase: Phase) -> ReferenceSample:
        alpha = phase.fraction(t_s)
        load = phase.load_start + alpha * (phase.load_end - phase.load_start)
        step = self._step_of(phase)
        soles = phase.soles_m.copy()
        sole_velocity = np.zeros((2, 3))
        swing_foot = -1
        if phase.kind is PhaseKind.SWING and step is not None:
            swing_foot = step.foot
            trajectory = SwingTrajectory(
                step.lift_position_m,
                step.position_m,
                step.parameters.swing_height_m,
                step.swing_duration_s,
            )
            soles[swing_foot], sole_velocity[swing_foot] = trajectory.at(t_s - step.t_lift_s)
        cog_z, cog_vz, cog_az = self._cog_z(t_s, phase)
        lean, lean_rate, _ = self._blended(t_s, phase, _trunk_lean, 0.0)
        knee, knee_rate = self._knee_nominal(t_s, phase)
        cog_state = self._servo.state_m
        cog = np.array((cog_state[0, 0], cog_state[0, 1], cog_z))
        cog_velocity = np.array((cog_state[1, 0], cog_state[1, 1], cog_vz))
        cog_acceleration = np.array((cog_state[2, 0], cog_state[2, 1], cog_az))
        return ReferenceSample(
            t_s=t_s,
            support=phase.support,
            step_index=phase.step_index,
            phase_time_s=max(t_s - phase.t_start_s, 0.0),
            phase_duration_s=phase.duration_s,
            load_share_ref=_read_only(load),
            cog_m=_read_only(cog),
            cog_velocity_mps=_read_only(cog_velocity),
            cog_acceleration_mps2=_read_only(cog_acceleration),
            zmp_ref_m=_read_only(self._zmp.now(self._tick)),
            sole_m=_read_only(soles),
            sole_velocity_mps=_read_only(sole_velocity),
            swing_foot=swing_foot,
            knee_nominal_rad=_read_only(knee),
            knee_nominal_velocity_rad_s=_read_only(knee_rate),
            trunk_rpy_rad=_read_only(np.array([0.0, lean, 0.0])),
            trunk_rate_rad_s=_read_only(np.array([0.0, lean_rate, 0.0])),
        )

    def _cog_height(self, params: GaitParameters) -> float:
        return self.com_height_m if params.cog_height_m is None else params.cog_height_m

    def _cog_z(self, t_s: float, phase: Phase) -> tuple[float, float, float]:
        """COG z reference, rate and acceleration: c_z while stepping. Given a `standing` posture
        it descends from standing height over the initial rest, and rises back to it from the
        last step's lift-off to the final rest (the body comes to rest over that foot, where the
        stance knee straightens)."""
        if self.standing is None:
            return self._blended(t_s, phase, self._cog_height, None)
        step = self._step_of(phase)
        if step is None or not step.last or t_s < step.t_lift_s:
            return self._blended(t_s, phase, self._cog_height, self.standing.cog_height_m)
        duration = self._plan.duration_s - self._plan.final_rest_s - step.t_lift_s
        walking = self._cog_height(step.parameters)
        return _ramp(walking, self.standing.cog_height_m, t_s, step.t_lift_s, duration)

    def _blended(
        self,
        t_s: float,
        phase: Phase,
        value_of: Callable[[GaitParameters], float],
        standing: float | None,
    ) -> tuple[float, float, float]:
        """Value, rate and second derivative of a parameter's reference.

        Over each step it moves along a smootherstep (zero rate and curvature at both ends) from
        the previous step's value to its own; over the initial rest from `standing` (None: no
        change) to the first step's value.
        """
        steps = self._plan.footsteps
        if phase.step_index < 0:
            end = value_of(steps[0].parameters)
            start = end if standing is None else standing
            t0, duration = 0.0, self._plan.initial_rest_s
        else:
            step = steps[phase.step_index]
            end = value_of(step.parameters)
            start = value_of(steps[step.index - 1].parameters) if step.index > 0 else end
            t0, duration = step.t_start_s, step.duration_s
        return _ramp(start, end, t_s, t0, duration)

    def _knee_nominal(self, t_s: float, phase: Phase) -> tuple[np.ndarray, np.ndarray]:
        """Both knees' nominal flexion [rad] and rate [rad/s]: Winter's along the gait, blended
        in over the first step and out over the last one. Given a `standing` posture, the knees
        first bend over the initial rest to the flexion of the walking height (the COG height
        row cannot bend a straight knee: its Jacobian column vanishes there), and the first step
        blends from that flexion."""
        step = self._step_of(phase)
        crouch = 0.0 if self.standing is None else self.standing.walking_knee_rad
        if step is None and crouch > 0.0:
            duration = self._plan.initial_rest_s
            weight, weight_rate, _ = _smootherstep(t_s / duration)
            return np.full(2, crouch * weight), np.full(2, crouch * weight_rate / duration)
        if step is None or phase.kind in (PhaseKind.CLOSING, PhaseKind.FINAL_REST):
            return np.zeros(2), np.zeros(2)
        duration = step.duration_s
        s = min(max((t_s - step.t_start_s) / duration, 0.0), 1.0)
        previous = self._plan.footsteps[step.index - 1] if step.index > 0 else step
        advance, advance_rate = step_phase(s, duration / previous.duration_s)
        base = np.zeros(2)
        base[step.foot] = 0.5
        phase_of_leg = base + 0.5 * advance
        flexion, flexion_per_cycle = self._knee.at(phase_of_leg)
        phase_rate = 0.5 * advance_rate / duration
        weight, weight_rate = 1.0, 0.0
        if step.index == 0:
            weight, weight_rate, _ = _smootherstep(s)
        if step.last:
            fade, fade_rate, _ = _smootherstep(s)
            weight, weight_rate = (
                weight * (1.0 - fade),
                weight_rate * (1.0 - fade) - weight * fade_rate,
            )
        weight_rate /= duration
        start = crouch if step.index == 0 and not step.last else 0.0
        value = start + weight * (flexion - start)
        rate = weight * flexion_per_cycle * phase_rate + weight_rate * (flexion - start)
        return value, rate


def _trunk_lean(params: GaitParameters) -> float:
    return params.trunk_lean_rad


def _check_inputs(dt_s: float, initial_soles_m: np.ndarray, com_height_m: float) -> None:
    low, high = DT_RANGE_S
    if not (isinstance(dt_s, int | float) and low <= dt_s <= high):
        raise ReferenceInputError("dt_s", dt_s, f"between {low:g} and {high:g} s")
    cog = GAIT_RANGES["cog_height_m"]
    if not (isinstance(com_height_m, int | float) and cog.low <= com_height_m <= cog.high):
        raise ReferenceInputError("com_height_m", com_height_m, cog.describe())
    soles = np.asarray(initial_soles_m)
    if soles.shape != (2, 3) or not np.all(np.isfinite(soles)):
        raise ReferenceInputError(
            "initial_soles_m", initial_soles_m, "a finite (2, 3) array [left, right] [m]"
        )
    if soles[0, 1] <= soles[1, 1]:
        raise ReferenceInputError(
            "initial_soles_m", initial_soles_m, "left sole (row 0) to the left (+y) of the right"
        )

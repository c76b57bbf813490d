"""The controlled safe stop: references that end any phase of the walk standing on both feet.

When the walking controller is asked to stop (`WalkingController.request_stop`; a request late
in a single stance first completes the planned step) the walk plan is frozen and these
references replace it, built from the last planned sample and the measured soles at the request:

1. a swinging foot is brought to rest from its planned velocity within `FOOT_STOP_S` (stopping it
   dead pushes the body forward) and put down there, except that a foot still behind the
   stance foot is first carried forward (at `SWING_MOVE_SPEED_MPS`, `SWING_CLEARANCE_M` above
   the ground) to beside it: put down behind, it leaves the forward-moving COG ahead of the
   front foot with nothing to stop it. It is lowered along a smoothstep at no more than
   `SWING_DOWN_SPEED_MPS` on average, arriving at rest just below the ground, until its load
   cell reads a touchdown for `LANDED_S`, or `TOUCHDOWN_TIMEOUT_S` past the planned descent.
   Meanwhile the COG, which had the planned velocity v0 at the request, comes to rest at the
   capture point of the linear inverted pendulum, ξ = c0 + v0/ω: c(t) = ξ - (v0/ω) e^(-ωt), the
   pendulum's own motion with its ZMP held at ξ, so stopping asks no more of the centre of
   pressure than the walk did;
2. on both feet the COG height reference becomes the measured height at the touchdown (a stance
   a step long cannot reach the walk's pulled-erect c_z), the COG finishes its approach to ξ,
   and the load reference splits the weight between the soles by the lever rule (the ZMP under
   the reference COG). After a stop begun in single stance, ξ lies close to the stance sole
   (about 6 cm from its centre, the other sole carrying nothing): over `SHIFT_S` the resting
   point moves along the line between the soles until each carries at least `MIN_SHARE`.
   Choices, measured on stops at 20 instants of a stride: moving the COG all the way to the
   middle made the body rock from foot to foot (13 of 20 at rest within 1.5 s with the move,
   18 without, before the knee hold below); without the `MIN_SHARE` shift the two stops early
   in a swing stood on one foot, the other sliding inwards unloaded, and did not come to rest
   in 2 s; the shift after a stop requested on both feet (the rear foot rolled on its toe, or
   a front foot landed early) made 4 of 20 fall or not come to rest, so there it is not made;
3. `SETTLE_S` after the touchdown the stance is STANDING and the references hold still.

On both feet the load share is only the inverse dynamics' feed-forward: the walking controller
switches its load-transfer control (block 48) off at the request. Measured with the knee hold
below: with it, stops late in a single stance, which land a step length ahead, rocked from
foot to foot (the vertical loads swapping 1.2 kN / 0 every 0.2-0.4 s) and 3 of 20 did not come
to rest; without it 18 of 20 are at rest within 1.5 s.

The knee rows (`knee_rates`) stop feeding back the walk's knee-maxima deterrent, whose envelope
filter (a 1 s time constant) keeps driving the knees for a second after the walk has stopped:
their targets are zero while the foot is lowered and, on both feet, hold each knee at its angle
at the touchdown, the posture whose COG height the reference holds. Measured on the 20 stops:
with the deterrent the stance knee kept straightening at 0.2-0.3 rad/s for up to 1.3 s after
the touchdown (8 of 20 not at rest within 1.5 s); knee rates of zero on both feet let the COG
sink 3 cm and the rear foot slide after a stop in double stance; the hold gives 17 of 20.
With all three (hold, no load transfer, shift) the 20 stops are at rest within 1.32 s, every
sole within 5 mm of the ground, no fall alarm.

On both feet the velocity loop also runs its COG directions at a half of Kv and a tenth of Ki
(`InnerLoopGains.stop_cog_gain_factor`, `stop_cog_integral_factor`): at full gains a stop late
in a swing (a campaign trial) rocked the whole weight from one sole's outer edge to the other's
every 0.3-0.4 s, the programme planning the centre of pressure at the edge of one sole, then of
the other, and fell 2.3 s after the request; at a fifth of both that stop was at rest after
1.17 s and the slow gait's 20 stops within 1.25 s, but on the patent's gait the stops early in
a swing kept swinging sideways (at rest 2.5 and 4.4 s after the request). Now, with `SETTLE_S`
at 0.5 s (0.7 s before): slow gait, 20 stops at rest within 1.07 s; patent's gait, 20 of 20 at
rest, 14 of them within 1.5 s, all within 1.65 s (8 within 1.5 s and up to 4.4 s before).
"""

from __future__ import annotations

import math

import numpy as np

from controller.estimator import GRAVITY_MPS2
from controller.fall_alarm import MIN_PENDULUM_HEIGHT_M
from controller.footsteps import Support
from controller.references import ReferenceSample
from controller.smoothstep import smoothstep
from controller.stance import TOUCHDOWN_LOAD_FRACTION, Stance

SWING_DOWN_SPEED_MPS = 0.2
SWING_MOVE_SPEED_MPS = 0.6
SWING_CLEARANCE_M = 0.03
FOOT_STOP_S = 0.25  # the swing foot comes to rest from its planned velocity in at least this
MIN_DESCENT_S = 0.15
BELOW_GROUND_M = 0.01  # the lowered foot aims this far below the stance sole: it lands pressing
LANDED_S = 0.02  # the lowered foot must carry load this long (an impact alone bounces)
LANDED_HEIGHT_M = 0.01  # ... with its sole centre this close to the ground [m]
TOUCHDOWN_TIMEOUT_S = 0.3
MIN_SWING_DOWN_S = 0.02  # no touchdown sooner: a foot that has just lifted still reads load
SETTLE_S = 0.5
MIN_SHARE = 0.3  # on both feet the COG comes to rest where each sole carries at least this
SHIFT_S = 0.4  # ... moving there over this time after the touchdown [s]


def _frozen(values: np.ndarray) -> np.ndarray:
    out = np.array(values, dtype=float)
    out.flags.writeable = False
    return out


class StopPlan:
    """References of a safe stop requested at t0_s [s] from the stance ``stance``."""

    def __init__(
        self, last: ReferenceSample, soles_measured_m: np.ndarray, stance: Stance, t0_s: float
    ) -> None:
        self.last = last
        self.t0_s = t0_s
        self.soles_m = np.array(soles_measured_m, dtype=float)
        self.swing = stance.swing_foot
        self.cog0_m = np.array(last.cog_m, dtype=float)
        self.velocity0_mps = np.array(last.cog_velocity_mps, dtype=float)
        self.velocity0_mps[2] = 0.0
        self.share0 = np.array(last.load_share_ref, dtype=float)
        height = float(self.cog0_m[2] - np.min(self.soles_m[:, 2]))
        self.omega = math.sqrt(GRAVITY_MPS2 / max(height, MIN_PENDULUM_HEIGHT_M))
        self.capture_m = self.cog0_m + self.velocity0_mps / self.omega
        self.touchdown_s: float | None = None if self.swing >= 0 else 0.0
        self.loaded_since_s: float | None = None
        self.height_m = float(self.cog0_m[2])  # COG height reference on both feet [m]
        self.on_both_feet = False  # the double-stance references have been set up
        self.knee_hold_rad: np.ndarray | None = None  # knee flexions held on both feet [rad]
        if self.swing >= 0:
            stance_sole, swing_sole = self.soles_m[1 - self.swing], self.soles_m[self.swing]
            ground = stance_sole[2]
            self.sole_start_m = swing_sole.copy()
            self.sole_velocity0_mps = np.array(last.sole_velocity_mps[self.swing], dtype=float)
            self.sole_velocity0_mps[2] = 0.0
            self.sole_target_m = swing_sole + 0.5 * FOOT_STOP_S * self.sole_velocity0_mps
            behind = swing_sole[0] < stance_sole[0]
            if behind:
                self.sole_target_m[0] = max(self.sole_target_m[0], stance_sole[0])
            self.sole_target_m[2] = ground - BELOW_GROUND_M
            distance = float(np.linalg.norm(self.sole_target_m[:2] - swing_sole[:2]))
            self.move_s = max(distance / SWING_MOVE_SPEED_MPS, FOOT_STOP_S)
            self.carry_z_m = max(swing_sole[2], ground + SWING_CLEARANCE_M)
            self.lift_first = bool(behind)
            top = self.carry_z_m if behind else swing_sole[2]
            lower_s = max(
                max(top - self.sole_target_m[2], 0.0) / SWING_DOWN_SPEED_MPS, MIN_DESCENT_S
            )
            self.lower_from_s = self.move_s if behind else 0.0
            self.descent_s = max(self.lower_from_s + lower_s, self.move_s)

    def knee_rates(self, knee_flexion_rad: np.ndarray, swinging: bool, gain: float) -> np.ndarray:
        """(2,) knee-row targets [rad/s] for knee flexions [rad] and a feedback gain [1/s]."""
        if swinging:
            self.knee_hold_rad = None
            return np.zeros(2)
        if self.knee_hold_rad is None:
            self.knee_hold_rad = np.array(knee_flexion_rad, dtype=float)
        return gain * (self.knee_hold_rad - knee_flexion_rad)

    def _decelerating(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """COG position, velocity, acceleration of the deceleration at t [s] after the request."""
        decay = math.exp(-self.omega * t)
        v0 = self.velocity0_mps
        return self.capture_m - v0 / self.omega * decay, v0 * decay, -self.omega * v0 * decay

    def next_stance(
        self,
        stance: Stance,
        load_fraction: tuple[float, float],
        soles_measured_m: np.ndarray,
        t_s: float,
    ) -> Stance:
        """The stance after this tick: the lowered foot's touchdown ends single stance. A touchdown
        needs the load and the sole (as the foot-position sensor sees it) within `LANDED_HEIGHT_M`
        of the ground."""
        t = t_s - self.t0_s
        if stance.swing_foot >= 0:
            swing = stance.swing_foot
            ground = self.soles_m[1 - swing, 2]
            down = float(soles_measured_m[swing][2]) - ground < LANDED_HEIGHT_M
            loaded = (
                t > MIN_SWING_DOWN_S and down and load_fraction[swing] > (TOUCHDOWN_LOAD_FRACTION)
            )
            if not loaded:
                self.loaded_since_s = None
            elif self.loaded_since_s is None:
                self.loaded_since_s = t
            landed = self.loaded_since_s is not None and t - self.loaded_since_s >= LANDED_S
            if landed or t > self.descent_s + TOUCHDOWN_TIMEOUT_S:
                self.touchdown_s = t
                return Stance.STOPPING
            return stance
        if self.touchdown_s is None:
            self.touchdown_s = t
        if stance is Stance.STANDING or t >= self.touchdown_s + SETTLE_S:
            return Stance.STANDING
        return Stance.STOPPING

    def _fraction_on_left(self, cog_xy_m: np.ndarray) -> float:
        """Where the COG lies between the soles: 0 over the right, 1 over the left."""
        left, right = self.soles_m[0, :2], self.soles_m[1, :2]
        axis = left - right
        return float((cog_xy_m - right) @ axis / (axis @ axis))

    def _shift_inwards(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(2,) offset [m] and its rate [m/s] that move the COG's resting point, ξ, along the
        line between the soles until each sole carries `MIN_SHARE` of the weight, over `SHIFT_S`
        from t = 0 [s] (the touchdown)."""
        if self.swing < 0:  # requested on both feet: the walk's own load split
            return np.zeros(2), np.zeros(2)
        axis = self.soles_m[0, :2] - self.soles_m[1, :2]
        fraction = self._fraction_on_left(self.capture_m[:2])
        wanted = min(max(fraction, MIN_SHARE), 1.0 - MIN_SHARE)
        s, rate = smoothstep(t / SHIFT_S)
        offset = (wanted - fraction) * axis
        return s * offset, rate / SHIFT_S * offset

    def _swing_sole(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(3,) swing-sole position [m] and velocity [m/s] at t [s] after the request.

        x, y: a cubic from the measured position with the planned velocity to the target at rest
        over `move_s`; z: lifted to the clearance first if the foot is carried forward, then
        lowered along a smoothstep.
        """
        start, target, v0 = self.sole_start_m, self.sole_target_m, self.sole_velocity0_mps
        duration = self.move_s
        u = min(max(t / duration, 0.0), 1.0)
        h10, h01 = u - 2 * u**2 + u**3, 3 * u**2 - 2 * u**3
        d10, d01 = 1 - 4 * u + 3 * u**2, 6 * u - 6 * u**2
        position, velocity = start.copy(), np.zeros(3)
        position[:2] = start[:2] + h10 * duration * v0[:2] + h01 * (target[:2] - start[:2])
        velocity[:2] = d10 * v0[:2] + d01 / duration * (target[:2] - start[:2])
        if t >= duration:
            velocity[:2] = 0.0
        top = start[2]
        if self.lift_first:
            lift, lift_rate = smoothstep(2.0 * t / duration)
            top = start[2] + lift * (self.carry_z_m - start[2])
            velocity[2] = 2.0 * lift_rate / duration * (self.carry_z_m - start[2])
            position[2] = top
            if t < self.lower_from_s:
                return position, velocity
        lowering = self.descent_s - self.lower_from_s
        lowered, rate = smoothstep((t - self.lower_from_s) / lowering)
        position[2] = top + lowered * (target[2] - top)
        velocity[2] = rate / lowering * (target[2] - top)
        return position, velocity

    def sample(
        self, t_s: float, stance: Stance, soles_measured_m: np.ndarray, com_measured_m: np.ndarray
    ) -> ReferenceSample:
        """The stop's references at t_s [s] for the current stance; soles and COM as measured."""
        t = t_s - self.t0_s
        last = self.last
        cog, velocity, acceleration = self._decelerating(t)
        cog, velocity, acceleration = cog.copy(), velocity.copy(), acceleration.copy()
        soles = self.soles_m.copy()
        sole_velocity = np.zeros((2, 3))
        share = self.share0.copy()
        swing = stance.swing_foot
        if swing >= 0:
            support = Support.single(1 - swing)
            soles[swing], sole_velocity[swing] = self._swing_sole(t)
            share = np.eye(2)[1 - swing]
            phase_time, phase_duration = t, self.descent_s
        else:
            support = Support.DOUBLE
            if self.touchdown_s is None:
                self.touchdown_s = t
            soles = np.array(soles_measured_m, dtype=float)
            if not self.on_both_feet:
                self.on_both_feet = True
                self.soles_m = soles
                self.height_m = min(float(com_measured_m[2]), float(self.cog0_m[2]))
            cog[2] = self.height_m
            shift_m, shift_rate = self._shift_inwards(t - self.touchdown_s)
            cog[:2] += shift_m
            velocity[:2] += shift_rate
            left = min(max(self._fraction_on_left(cog[:2]), 0.0), 1.0)
            share = np.array([left, 1.0 - left])
            phase_time, phase_duration = t - self.touchdown_s, SETTLE_S
        return ReferenceSample(
            t_s=t_s,
            support=support,
            step_index=last.step_index,
            phase_time_s=phase_time,
            phase_duration_s=phase_duration,
            load_share_ref=_frozen(share),
            cog_m=_frozen(cog),
            cog_velocity_mps=_frozen(velocity),
            cog_acceleration_mps2=_frozen(acceleration),
            zmp_ref_m=_frozen(cog[:2]),
            sole_m=_frozen(soles),
            sole_velocity_mps=_frozen(sole_velocity),
            swing_foot=swing,
            knee_nominal_rad=last.knee_nominal_rad,
            knee_nominal_velocity_rad_s=_frozen(np.zeros(2)),
            trunk_rpy_rad=last.trunk_rpy_rad,
            trunk_rate_rad_s=_frozen(np.zeros(3)),
        )

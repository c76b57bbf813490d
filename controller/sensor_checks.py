"""Sensor fault detection on each reading, and the reading the controller may safely use.

Checks, per tick (bounds in `SensorCheckLimits`):

- EMG, per channel: non-finite; saturated (|τ| beyond ``emg_saturation_nm``); dropped out (the
  reading is bit-identical to the previous one: a live channel always carries noise). With a
  live raw surface EMG (``emg_raw_v``) the joint's two raw channels are checked the same way,
  since the processed τ_EMG of a frozen raw signal still moves while its envelope settles;
- encoders, per joint: non-finite angle or velocity; impossible jump (the angle moved more in
  one tick than the velocity limit allows, by ``encoder_jump_margin_rad``) or far outside the
  joint's range; stale (angle and velocity bit-identical to the previous reading);
- load cells, per foot: non-finite; negative normal force (below ``-loadcell_negative_n``);
  stuck (force and torque bit-identical for more than ``loadcell_stuck_s``); and, for both
  together, a total normal force inconsistent with m·g (off by more than
  ``loadcell_weight_fraction`` of the weight for longer than ``loadcell_inconsistent_s``);
- any other channel (IMU, foot position, COM sensor) non-finite.

The checks that compare a reading with the previous one (dropout, jump, stale, stuck) only run on
a new sample (a later ``t_s``): at the start a delayed sensor repeats its first reading.

A channel found faulty stays faulty (latched). `SensorChecks.sanitised` gives the controller a
reading without it: faulty EMG channels read 0 (the admittance velocity vanishes: stiff), a faulty
encoder reads its last angle advanced by the controller's joint-rate reference (dead reckoning)
and that rate, corrected, when the checks have the body model, towards the angle that puts the
two soles where the foot-position sensor sees them (`_foot_correction`), a faulty load cell
reads the vertical force m·g minus the other foot's, its CoP at the sole centre (a faulty cell
always leads to a safe stop, whose touchdown also needs the sole near the ground: without that
condition the substitute read the lowered foot as landed whenever the stance foot's load
dipped; reading no load instead made the stop land on its timeout and the estimator's CoP sit
under the other foot, and the stop after a stuck swing-foot cell fell), and any other non-finite
entry its last finite value. No NaN or Inf passes.

The foot correction: the sole-to-sole vector in the world, R_IMU·(p_left(q) - p_right(q)), is
a function of the 12 joint angles alone, and every joint lies on the chain between the soles;
the foot-position sensor measures it (1 mm noise) independently of the encoders. Each tick one
damped Gauss-Newton step on the faulty angles reduces its error, and a complementary filter
(`FOOT_CORRECTION_S`) blends the result into the dead-reckoned angle; the reported rate is the
filtered angle's rate. Choice: the damping (`FOOT_CORRECTION_DAMPING_M2`) keeps a joint the
soles hardly see (a hip rotation with straight legs) near its dead-reckoned angle. Measured on
faults of the swing knee (encoder-nan) and swing ankle (encoder-stale) in mid swing: with dead
reckoning alone they drifted in the stop that follows and the fall alarm fired 0.84 s and
0.96 s after the fault; with the correction both stops are at rest on both feet 0.95-0.96 s
after it (an encoder-jump on the stance hip: 0.95 s, was 0.91 s).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from controller.messages import FOOT_NAMES, JOINT_NAMES, N_JOINTS, Measurements

FOOT_CORRECTION_S = 0.02  # time constant of the foot-position correction of a faulty encoder [s]
FOOT_CORRECTION_DAMPING_M2 = 1e-4  # Gauss-Newton damping [m²]: (1 cm/rad)²
_OTHER_CHANNELS = ("trunk_rpy_rad", "trunk_rate_rad_s", "foot_position_m", "com_position_m")


@dataclass(frozen=True)
class SensorCheckLimits:
    """Detection bounds of the sensor checks (SI units)."""

    emg_saturation_nm: float = 200.0
    encoder_jump_margin_rad: float = 0.05
    encoder_range_margin_rad: float = 0.3
    loadcell_negative_n: float = 30.0
    loadcell_stuck_s: float = 0.05
    loadcell_weight_fraction: float = 0.6
    loadcell_inconsistent_s: float = 0.25


@dataclass(frozen=True)
class SensorFinding:
    """A fault found at this tick: sensor ('emg', 'encoder', 'loadcell', 'other'), kind, text."""

    sensor: str
    kind: str
    detail: str


def _read_only(values: np.ndarray) -> np.ndarray:
    values.flags.writeable = False
    return values


class SensorChecks:
    """Runs the checks on each reading; remembers which channels are faulty."""

    def __init__(
        self,
        dt_s: float,
        weight_n: float,
        lower_rad: np.ndarray,
        upper_rad: np.ndarray,
        velocity_limit_rad_s: np.ndarray,
        limits: SensorCheckLimits | None = None,
        model: pin.Model | None = None,
    ) -> None:
        """``model``: the controller's body model, for the foot correction of faulty encoders
        (without it they are dead-reckoned only)."""
        self.dt_s = dt_s
        self.model = model
        self.data = model.createData() if model is not None else None
        self.sole_frames = (
            tuple(model.getFrameId(f"{name}_sole") for name in FOOT_NAMES) if model else ()
        )
        self.weight_n = weight_n
        self.limits = limits or SensorCheckLimits()
        self.lower_rad = np.asarray(lower_rad, dtype=float)
        self.upper_rad = np.asarray(upper_rad, dtype=float)
        margin = self.limits.encoder_jump_margin_rad
        self.max_step_rad = np.asarray(velocity_limit_rad_s, dtype=float) * dt_s + margin
        self.emg_faulty = np.zeros(N_JOINTS, dtype=bool)
        self.encoder_faulty = np.zeros(N_JOINTS, dtype=bool)
        self.loadcell_faulty = np.zeros(2, dtype=bool)
        self._previous: Measurements | None = None
        self._last_clean: Measurements | None = None
        self._stuck_ticks = np.zeros(2, dtype=int)
        self._inconsistent_ticks = 0

    def check(self, meas: Measurements) -> list[SensorFinding]:
        """The faults newly found in this reading (channels already faulty are not repeated)."""
        previous = self._previous
        fresh = previous if previous is not None and meas.t_s > previous.t_s else None
        found = self._check_emg(meas, fresh)
        found += self._check_encoders(meas, fresh)
        found += self._check_load_cells(meas, fresh)
        for name in _OTHER_CHANNELS:
            if not np.isfinite(getattr(meas, name)).all():
                found.append(SensorFinding("other", "nonfinite", f"{name} is not finite"))
        self._previous = meas
        return found

    def _check_emg(self, meas: Measurements, before: Measurements | None) -> list[SensorFinding]:
        emg = np.asarray(meas.emg_torque_nm, dtype=float)
        reasons = {
            "emg-nan": ~np.isfinite(emg),
            "emg-saturation": np.abs(np.nan_to_num(emg)) > self.limits.emg_saturation_nm,
        }
        raw = np.asarray(meas.emg_raw_v, dtype=float)
        reasons["emg-nan"] |= ~np.isfinite(raw).reshape(-1, 2).all(axis=1)
        if before is not None:
            if (np.isfinite(raw) & (raw != 0.0)).any():
                # A live surface EMG never repeats a sample exactly; its processed τ_EMG may
                # (an idle muscle's envelope maps to exactly 0), so the raw pair is what counts.
                same = raw == np.asarray(before.emg_raw_v, dtype=float)
                reasons["emg-dropout"] = same.reshape(-1, 2).all(axis=1)
            else:
                reasons["emg-dropout"] = emg == np.asarray(before.emg_torque_nm)
        return self._latch(self.emg_faulty, reasons, "emg", JOINT_NAMES)

    def _check_encoders(
        self, meas: Measurements, before: Measurements | None
    ) -> list[SensorFinding]:
        angle = np.asarray(meas.joint_angle_rad, dtype=float)
        velocity = np.asarray(meas.joint_velocity_rad_s, dtype=float)
        finite = np.isfinite(angle) & np.isfinite(velocity)
        margin = self.limits.encoder_range_margin_rad
        safe = np.where(finite, angle, 0.0)
        outside = (safe < self.lower_rad - margin) | (safe > self.upper_rad + margin)
        reasons = {"encoder-nan": ~finite, "encoder-jump": outside & finite}
        if before is not None:
            angle_before = np.asarray(before.joint_angle_rad)
            step = np.where(finite & np.isfinite(angle_before), angle - angle_before, 0.0)
            reasons["encoder-jump"] |= np.abs(step) > self.max_step_rad
            reasons["encoder-stale"] = (angle == angle_before) & (
                velocity == np.asarray(before.joint_velocity_rad_s)
            )
        return self._latch(self.encoder_faulty, reasons, "encoder", JOINT_NAMES)

    def _check_load_cells(
        self, meas: Measurements, before: Measurements | None
    ) -> list[SensorFinding]:
        force = np.asarray(meas.foot_force_n, dtype=float)
        torque = np.asarray(meas.foot_torque_nm, dtype=float)
        finite = np.isfinite(force).all(axis=1) & np.isfinite(torque).all(axis=1)
        normal = np.where(finite, force[:, 2], 0.0)
        if before is not None:
            same = (force == before.foot_force_n).all(axis=1)
            same &= (torque == before.foot_torque_nm).all(axis=1)
            self._stuck_ticks = np.where(same, self._stuck_ticks + 1, 0)
        reasons = {
            "loadcell-nan": ~finite,
            "loadcell-negative": normal < -self.limits.loadcell_negative_n,
            "loadcell-stuck": self._stuck_ticks * self.dt_s > self.limits.loadcell_stuck_s,
        }
        found = self._latch(self.loadcell_faulty, reasons, "loadcell", FOOT_NAMES)
        total = float(normal.sum())
        off = abs(total - self.weight_n) > self.limits.loadcell_weight_fraction * self.weight_n
        self._inconsistent_ticks = self._inconsistent_ticks + 1 if off else 0
        inconsistent = self._inconsistent_ticks * self.dt_s > self.limits.loadcell_inconsistent_s
        if inconsistent and not self.loadcell_faulty.any():
            self.loadcell_faulty[:] = True
            detail = f"total normal force {total:.0f} N against m·g {self.weight_n:.0f} N"
            found.append(SensorFinding("loadcell", "loadcell-inconsistent", detail))
        return found

    @staticmethod
    def _latch(
        faulty: np.ndarray, reasons: dict[str, np.ndarray], sensor: str, names: tuple[str, ...]
    ) -> list[SensorFinding]:
        found = []
        for kind, hit in reasons.items():
            for i in np.flatnonzero(hit & ~faulty):
                faulty[i] = True
                found.append(SensorFinding(sensor, kind, f"{kind} on {names[i]}"))
        return found

    def sanitised(self, meas: Measurements, joint_rate_ref_rad_s: np.ndarray) -> Measurements:
        """The reading with every faulty or non-finite channel replaced (see the module doc)."""
        last = self._last_clean or meas
        updates: dict[str, np.ndarray] = {}
        emg = np.asarray(meas.emg_torque_nm, dtype=float)
        if self.emg_faulty.any() or not np.isfinite(emg).all():
            updates["emg_torque_nm"] = _read_only(
                np.where(self.emg_faulty | ~np.isfinite(emg), 0.0, emg)
            )
        angle = np.asarray(meas.joint_angle_rad, dtype=float)
        velocity = np.asarray(meas.joint_velocity_rad_s, dtype=float)
        bad = self.encoder_faulty | ~np.isfinite(angle) | ~np.isfinite(velocity)
        if bad.any():
            rate = np.nan_to_num(np.asarray(joint_rate_ref_rad_s, dtype=float))
            reckoned = np.where(bad, np.asarray(last.joint_angle_rad) + rate * self.dt_s, angle)
            if self.model is not None:
                correction = self._foot_correction(reckoned, bad, meas, last)
                reckoned[bad] += correction
                rate[bad] += correction / self.dt_s
            reckoned = np.clip(reckoned, self.lower_rad, self.upper_rad)
            updates["joint_angle_rad"] = _read_only(np.where(bad, reckoned, angle))
            updates["joint_velocity_rad_s"] = _read_only(np.where(bad, rate, velocity))
        force = np.asarray(meas.foot_force_n, dtype=float)
        torque = np.asarray(meas.foot_torque_nm, dtype=float)
        cells = self.loadcell_faulty | ~np.isfinite(force).all(axis=1)
        cells |= ~np.isfinite(torque).all(axis=1)
        if cells.any():
            updates |= self._substitute_load_cells(meas, cells)
        for name in _OTHER_CHANNELS:
            value = np.asarray(getattr(meas, name))
            if not np.isfinite(value).all():
                updates[name] = _read_only(np.where(np.isfinite(value), value, getattr(last, name)))
        clean = replace(meas, **updates) if updates else meas  # type: ignore[arg-type]
        self._last_clean = clean
        return clean

    def _foot_correction(
        self, angle: np.ndarray, bad: np.ndarray, meas: Measurements, last: Measurements
    ) -> np.ndarray:
        """Filtered Gauss-Newton change [rad] of the faulty angles ``angle[bad]`` that brings the
        modelled sole-to-sole vector to the measured one (see the module doc)."""
        assert self.model is not None and self.data is not None
        rpy, feet = np.asarray(meas.trunk_rpy_rad), np.asarray(meas.foot_position_m)
        if not (np.isfinite(rpy).all() and np.isfinite(feet).all()):
            rpy, feet = np.asarray(last.trunk_rpy_rad), np.asarray(last.foot_position_m)
        rotation = pin.rpy.rpyToMatrix(*rpy)
        q = np.concatenate([np.zeros(3), pin.Quaternion(rotation).coeffs(), angle])
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        left, right = self.sole_frames
        error = data.oMf[left].translation - data.oMf[right].translation - (feet[0] - feet[1])
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        columns = 6 + np.flatnonzero(bad)
        jac_left = pin.getFrameJacobian(model, data, left, lwa)[:3, columns]
        jacobian = jac_left - pin.getFrameJacobian(model, data, right, lwa)[:3, columns]
        normal = jacobian.T @ jacobian + FOOT_CORRECTION_DAMPING_M2 * np.eye(len(columns))
        step = -np.linalg.solve(normal, jacobian.T @ error)
        return min(self.dt_s / FOOT_CORRECTION_S, 1.0) * step

    def _substitute_load_cells(self, meas: Measurements, cells: np.ndarray) -> dict:
        """Faulty load cells read zero torque and centre of pressure, and a vertical force of m·g
        less the other foot's (zero when both are faulty or the other carries the weight)."""
        force = np.nan_to_num(np.array(meas.foot_force_n, dtype=float))
        torque = np.nan_to_num(np.array(meas.foot_torque_nm, dtype=float))
        cop = np.nan_to_num(np.array(meas.foot_cop_m, dtype=float))
        force[cells] = 0.0
        torque[cells] = 0.0
        cop[cells] = 0.0
        if cells.sum() == 1:
            faulty = int(np.flatnonzero(cells)[0])
            force[faulty, 2] = max(self.weight_n - force[1 - faulty, 2], 0.0)
        return {
            "foot_force_n": _read_only(force),
            "foot_torque_nm": _read_only(torque),
            "foot_cop_m": _read_only(cop),
        }

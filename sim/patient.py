"""The simulated patient: voluntary joint torques that act on the plant's joints ([0119], [0130]).

A profile gives, per joint and side, the fraction (0-1) of the torques of a normal gait at the
same phase that the patient produces. The normal-gait pattern is the inverse dynamics of the
project's reference gait on its own body, measured on the plant (`REFERENCE_TORQUE_CSV`, made by
`sessions.reference_torques`, in N·m per kg of body + exoskeleton); it is scaled by the patient's
own body mass: a fraction of 1 is what the reference gait needs per kilogram, for the patient's
kilograms, while the exoskeleton carries its own. (Scaled by body + exoskeleton instead, the
torques are 1.6 times larger and the EMG error they carry, a disturbance to the controller,
made the 3-stride hemiparetic walk fall at 5.6 s.)

What the patient feels and does, per control tick:

- gait phase, per leg, from the patient's own foot contact: a touchdown (the foot loaded after
  at least `MIN_SWING_S` unloaded) starts that leg's stride, which lasts the programmed stride
  2·T_step; the walk's first lift-off starts the lifting leg's stride at the reference gait's
  lift-off phase (the first phase with the foot unloaded in `REFERENCE_ANGLE_CSV`, 64 %), so the
  first swing is the patient's too. The patient acts on a phase `delay_s` old (neural delay).
  Before a leg's first stride, a stride after its last, and once the walk's last planned step
  has landed (``steps``: the patient knows how many steps the therapist asked for), the leg
  makes no voluntary gait effort: the exoskeleton starts and ends the walk. Standing (until a
  foot first lifts, and again once the last step has landed) the patient holds the standing
  posture of that moment, with the postural stiffness and damping
  `POSTURE_STIFFNESS_NM_PER_RAD`, `POSTURE_DAMPING_NMS_PER_RAD` scaled by the effort fraction;
- feedback in stance: while a leg's foot is loaded its joints add an impedance around the
  patient's own intended trajectory at the same (delayed) phase, K·(θ_int - θ) + B·(θ̇_int - θ̇),
  K and B scaled by the effort fraction. θ_int is the joint angle of the reference gait's
  strides (`REFERENCE_ANGLE_CSV`, the same walk as the torque pattern, so pattern and intent
  agree), never the controller's state in this trial. K = `STANCE_STIFFNESS_NM_PER_RAD_KG`
  = 1 N·m/rad per kg of body (75 N·m/rad at 75 kg), the low end of the 1-5 N·m/rad/kg that
  human knee quasi-stiffness spans in stance, for every joint (a choice; hip and ankle stance
  stiffness are of the same order); B = `STANCE_DAMPING_NMS_PER_RAD_KG` = 0.067 N·m·s/rad/kg,
  B/K = 0.067 s as in the standing hold. Choices where the brief left room, measured on 10
  hemiparetic-left strides at Y = 0.001 (seed 1), which walk with these: K = 3 fell at 22.0 s;
  at K = 3 on the angle felt `delay_s` before (a reflex instead of the muscle's own
  visco-elasticity, which has no neural delay) it fell at 21.0 s; with the impedance in swing
  too at 14.2 s (K = 3) and 20.3 s (K = 1.5), so a swinging leg has only its feedforward;
- variability: each stride's amplitude is drawn once per leg, 1 + ``variability``·N(0, 1)
  clipped to 0-2, from the generator the patient is given (seeded: runs repeat);
- spasticity (``spastic_knee``): a stretch reflex resisting fast knee flexion,
  -gain·(θ̇_knee - threshold) above the threshold, without voluntary control;
- ``intended_step_ratio`` > 1: a patient who wants a longer step than the programmed one puts
  this multiple of the normal hip_y torque into the swinging leg;
- constant efforts (`ConstantEffort`) on named joints, for tests and demonstrations.

The sum is the neural drive (what the surface EMG sees, `sim.emg`); the muscles turn it into
joint torque through a first-order contraction with time constant `CONTRACTION_TIME_S`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller.messages import JOINT_NAMES, LEG_JOINTS, N_JOINTS, joint_index
from sim.errors import SimParameterError

REFERENCE_TORQUE_CSV = Path(__file__).parent / "data" / "reference_gait_joint_torques_2pct.csv"
REFERENCE_ANGLE_CSV = Path(__file__).parent / "data" / "reference_gait_joint_angles_2pct.csv"
MIRRORED_JOINTS = frozenset({"hip_z", "hip_x", "ankle_x"})  # right-leg sign is the opposite
MIN_SWING_S = 0.2  # a foot unloaded at least this long, then loaded, is a touchdown [s]
CONTRACTION_TIME_S = 0.04  # muscle force follows the neural drive with this lag [s]
POSTURE_STIFFNESS_NM_PER_RAD = 300.0  # a healthy patient's hold of the standing posture
POSTURE_DAMPING_NMS_PER_RAD = 20.0
STANCE_STIFFNESS_NM_PER_RAD_KG = 1.0  # joint stiffness around the intended stance, per kg
STANCE_DAMPING_NMS_PER_RAD_KG = 0.067  # joint damping around the intended stance, per kg


class PatientError(SimParameterError):
    """An invalid patient setting (unknown profile or joint, out-of-range effort)."""


@dataclass(frozen=True)
class PatientProfile:
    """Who the patient is: effort fractions per joint (JOINT_NAMES order) and their traits."""

    name: str
    description: str
    effort: tuple[float, ...]  # (12,) fraction 0-1 of the normal-gait torque
    delay_s: float = 0.05  # neural delay of the voluntary effort [s]
    variability: float = 0.05  # stride-to-stride relative standard deviation of the amplitude
    spastic_knee: str | None = None  # "l" or "r": that knee resists fast flexion
    spastic_threshold_rad_s: float = 1.0  # flexion speed where the reflex starts [rad/s]
    spastic_gain_nms_per_rad: float = 15.0  # reflex torque per rad/s above the threshold
    spastic_max_nm: float = 40.0  # reflex torque saturation [N·m]
    intended_step_ratio: float = 1.0  # intended / programmed step length


def _legs(left: float, right: float) -> tuple[float, ...]:
    return tuple(left if name.endswith("_l") else right for name in JOINT_NAMES)


PROFILES: dict[str, PatientProfile] = {
    p.name: p
    for p in (
        PatientProfile("passive", "no voluntary effort", _legs(0.0, 0.0), variability=0.0),
        PatientProfile("healthy", "full normal-gait effort on both legs", _legs(1.0, 1.0)),
        PatientProfile(
            "hemiparetic-left", "left leg 20 %, right 90 %", _legs(0.2, 0.9), 0.12, 0.15
        ),
        PatientProfile(
            "hemiparetic-right", "right leg 20 %, left 90 %", _legs(0.9, 0.2), 0.12, 0.15
        ),
        PatientProfile("weak-bilateral", "30 % on both legs", _legs(0.3, 0.3), 0.1, 0.1),
        PatientProfile(
            "spastic-knee-right",
            "70 % effort; the right knee resists fast flexion",
            _legs(0.7, 0.7),
            0.08,
            0.1,
            spastic_knee="r",
        ),
        PatientProfile(
            "long-step",
            "80 % effort, wants a step 1.4 times the programmed one (more swing hip effort)",
            _legs(0.8, 0.8),
            intended_step_ratio=1.4,
        ),
    )
}


def patient_profile(name: str) -> PatientProfile:
    """The profile called ``name``; `PatientError` listing the valid names otherwise."""
    try:
        return PROFILES[name]
    except KeyError:
        raise PatientError("patient profile", repr(name), f"one of {', '.join(PROFILES)}") from None


@dataclass(frozen=True)
class ConstantEffort:
    """A constant voluntary torque [N·m] on one joint from t_s [s] for duration_s [s]."""

    joint: str
    torque_nm: float
    t_s: float
    duration_s: float

    def __post_init__(self) -> None:
        if self.joint not in JOINT_NAMES:
            raise PatientError("joint", self.joint, f"one of {', '.join(JOINT_NAMES)}")


def _stride_table(path: Path) -> np.ndarray:
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    if not np.allclose(table[:, 0], np.linspace(0.0, 100.0, len(table))):
        raise PatientError("reference gait phases", path.name, "0-100 % evenly")
    return table


def reference_torque_table() -> np.ndarray:
    """(51, 7) stride percent 0-100 and the six leg joints' torques [N·m/kg], left-leg signs."""
    return _stride_table(REFERENCE_TORQUE_CSV)


def reference_angle_table() -> np.ndarray:
    """(51, 8) stride percent 0-100, the six leg joints' angles [rad] in left-leg signs and the
    share of the reference strides with that foot loaded (0-1)."""
    return _stride_table(REFERENCE_ANGLE_CSV)


class Patient:
    """Voluntary torques of one simulated patient, from what the patient feels of the gait."""

    def __init__(
        self,
        profile: PatientProfile,
        body_mass_kg: float,
        stride_s: float,
        dt_s: float,
        rng: np.random.Generator,
        efforts: tuple[ConstantEffort, ...] = (),
        steps: int | None = None,
    ) -> None:
        self.profile = profile
        self.steps = steps
        self.stride_s = stride_s
        self.dt_s = dt_s
        self.rng = rng
        self.efforts = efforts
        self._effort = np.asarray(profile.effort, dtype=float).reshape(2, 6)
        if self._effort.any():
            table, angles = reference_torque_table(), reference_angle_table()
        else:  # a passive patient needs no pattern
            table = np.array([[0.0] * 7, [100.0] + [0.0] * 6])
            angles = np.array([[0.0] * 7 + [1.0], [100.0] + [0.0] * 6 + [1.0]])
        mirror = np.array([-1.0 if j in MIRRORED_JOINTS else 1.0 for j in LEG_JOINTS])
        left = table[:, 1:] * body_mass_kg
        self._pattern = (left, left * mirror)  # (phases, 6) per side on a uniform grid, N·m
        intent = angles[:, 1:7]
        rate = np.gradient(intent, angles[:, 0] / 100.0, axis=0) / stride_s
        self._intent = (intent, intent * mirror)  # (phases, 6) intended angles per side [rad]
        self._intent_rate = (rate, rate * mirror)  # their rates [rad/s]
        unloaded = np.flatnonzero(angles[:, 7] < 0.5)
        self._lift_off_phase = angles[unloaded[0], 0] / 100.0 if unloaded.size else 1.0
        self._stiffness = STANCE_STIFFNESS_NM_PER_RAD_KG * body_mass_kg * self._effort
        self._damping = STANCE_DAMPING_NMS_PER_RAD_KG * body_mass_kg * self._effort
        self._hip_y = LEG_JOINTS.index("hip_y")
        self._knee = joint_index(f"knee_{profile.spastic_knee}") if profile.spastic_knee else -1
        self._blend = 1.0 - np.exp(-dt_s / CONTRACTION_TIME_S)
        self.reset()

    def reset(self, standing_rad: np.ndarray | None = None) -> None:
        """Start again, holding the joint angles ``standing_rad`` (12,) [rad] out of the gait."""
        self.standing_rad = np.zeros(N_JOINTS) if standing_rad is None else standing_rad.copy()
        self.drive_nm = np.zeros(N_JOINTS)  # neural drive, what the EMG sees [N·m]
        self.torque_nm = np.zeros(N_JOINTS)  # muscle torque on the joints [N·m]
        self._strides: list[list[tuple[float, float]]] = [[], []]  # (start, amplitude) per leg
        self._landings = 0
        self._unloaded_since = [np.inf, np.inf]
        self.standing = True

    def update(
        self,
        t_s: float,
        joint_angle_rad: np.ndarray,
        joint_velocity_rad_s: np.ndarray,
        in_contact: np.ndarray,
    ) -> np.ndarray:
        """Advance one tick; the muscle torques (12,) [N·m] to apply until the next one."""
        drive = np.zeros(N_JOINTS)
        for leg in (0, 1):
            self._feel_contact(leg, t_s, bool(in_contact[leg]), joint_angle_rad)
        for leg in (0, 1):
            legs = slice(6 * leg, 6 * leg + 6)
            gait = self._voluntary(
                leg, t_s, not in_contact[leg], joint_angle_rad[legs], joint_velocity_rad_s[legs]
            )
            if gait is None and not self.standing:
                gait = np.zeros(6)
            elif gait is None:
                error = joint_angle_rad[legs] - self.standing_rad[legs]
                hold = -POSTURE_STIFFNESS_NM_PER_RAD * error
                gait = self._effort[leg] * (
                    hold - POSTURE_DAMPING_NMS_PER_RAD * joint_velocity_rad_s[legs]
                )
            drive[legs] = gait
        if self._knee >= 0:
            p = self.profile
            excess = max(0.0, float(joint_velocity_rad_s[self._knee]) - p.spastic_threshold_rad_s)
            drive[self._knee] -= min(p.spastic_max_nm, p.spastic_gain_nms_per_rad * excess)
        for effort in self.efforts:
            if effort.t_s <= t_s < effort.t_s + effort.duration_s:
                drive[joint_index(effort.joint)] += effort.torque_nm
        self.drive_nm = drive
        self.torque_nm = self.torque_nm + self._blend * (drive - self.torque_nm)
        return self.torque_nm

    def _feel_contact(self, leg: int, t_s: float, loaded: bool, angle_rad: np.ndarray) -> None:
        if not loaded:
            if self.standing and not self._landings and not self._strides[leg]:
                # the walk's first lift-off: this leg enters its stride at the lift-off phase
                start = t_s - self._lift_off_phase * self.stride_s
                self._strides[leg].append((start, self._amplitude()))
            self._unloaded_since[leg] = min(self._unloaded_since[leg], t_s)
            self.standing = False
            return
        if t_s - self._unloaded_since[leg] >= MIN_SWING_S:
            amplitude = self._amplitude()
            self._landings += 1
            if self.steps is not None and self._landings >= self.steps:
                amplitude = 0.0  # the last step: the walk is over, back to standing
                self.standing = True
                self.standing_rad = np.array(angle_rad, dtype=float)
            self._strides[leg].append((t_s, amplitude))
        self._unloaded_since[leg] = np.inf

    def _amplitude(self) -> float:
        return float(np.clip(1.0 + self.profile.variability * self.rng.normal(), 0, 2))

    def _voluntary(
        self, leg: int, t_s: float, swinging: bool, angle_rad: np.ndarray, rate_rad_s: np.ndarray
    ) -> np.ndarray | None:
        """The leg's voluntary gait drive (6,) [N·m] at the phase the patient acts on, with the
        stance impedance on the leg's joint angles [rad] and rates [rad/s] while its foot is
        loaded; None out of the gait (before the leg's first stride, after the last)."""
        felt = t_s - self.profile.delay_s
        past = next((td for td in reversed(self._strides[leg]) if td[0] <= felt), None)
        if past is None:
            return None
        start, amplitude = past
        phase = (felt - start) / self.stride_s
        if phase > 1.0 or amplitude == 0.0:
            return None
        pattern = self._pattern[leg]
        position = min(phase, 1.0) * (len(pattern) - 1)
        i = min(int(position), len(pattern) - 2)
        f = position - i

        def at(table: np.ndarray) -> np.ndarray:
            return (1.0 - f) * table[i] + f * table[i + 1]

        torque = at(pattern)
        torque *= amplitude * self._effort[leg]
        if swinging:
            torque[self._hip_y] *= self.profile.intended_step_ratio
        else:
            torque += self._stiffness[leg] * (at(self._intent[leg]) - angle_rad)
            torque += self._damping[leg] * (at(self._intent_rate[leg]) - rate_rad_s)
        return torque

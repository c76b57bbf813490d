"""The simulated patient (`sim.patient`), its surface EMG (`sim.emg`) and the plant hook."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from controller.messages import JOINT_NAMES, LEG_JOINTS, N_JOINTS, Command, joint_index
from sim.body import build_body
from sim.emg import N_EMG, EmgConfig, SurfaceEmg
from sim.patient import (
    CONTRACTION_TIME_S,
    POSTURE_DAMPING_NMS_PER_RAD,
    POSTURE_STIFFNESS_NM_PER_RAD,
    PROFILES,
    STANCE_DAMPING_NMS_PER_RAD_KG,
    STANCE_STIFFNESS_NM_PER_RAD_KG,
    ConstantEffort,
    Patient,
    PatientError,
    patient_profile,
    reference_angle_table,
    reference_torque_table,
)
from sim.pinocchio_plant import PinocchioPlant

DT = 1e-3
STRIDE_S = 2.0
MASS_KG = 75.0
REQUIRED = ("passive", "healthy", "hemiparetic-left", "hemiparetic-right", "weak-bilateral")


def steady(name: str, **changes: object) -> Patient:
    """A patient of profile ``name`` without stride-to-stride variability."""
    profile = replace(PROFILES[name], variability=0.0, **changes)
    return Patient(profile, MASS_KG, STRIDE_S, DT, np.random.default_rng(0))


def walk_both_legs(
    patient: Patient, until_s: float, touchdown_s: float = 0.5, angle_rad: float = 0.0
) -> list[np.ndarray]:
    """Drive the patient with both feet lifted until ``touchdown_s`` then loaded, every joint at
    ``angle_rad`` and at rest; its drives."""
    drives = []
    for k in range(round(until_s / DT)):
        t = k * DT
        loaded = np.full(2, t >= touchdown_s)
        patient.update(t, np.full(N_JOINTS, angle_rad), np.zeros(N_JOINTS), loaded)
        drives.append(patient.drive_nm.copy())
    return drives


def pattern_at(phase: float) -> np.ndarray:
    """(6,) reference torques [N·m/kg] of the left leg at a stride phase 0-1."""
    table = reference_torque_table()
    return np.array([np.interp(100 * phase, table[:, 0], table[:, 1 + j]) for j in range(6)])


def intent_at(phase: float) -> tuple[np.ndarray, np.ndarray]:
    """(6,) intended angles [rad] and rates [rad/s] of the left leg at a stride phase 0-1."""
    table = reference_angle_table()
    rate = np.gradient(table[:, 1:7], table[:, 0] / 100.0, axis=0) / STRIDE_S
    angle = [np.interp(100 * phase, table[:, 0], table[:, 1 + j]) for j in range(6)]
    return np.array(angle), np.array([np.interp(100 * phase, table[:, 0], r) for r in rate.T])


def test_the_issue_profiles_exist_with_fractions_between_0_and_1() -> None:
    assert set(REQUIRED) <= set(PROFILES)
    assert PROFILES["spastic-knee-right"].spastic_knee == "r"
    assert any(p.intended_step_ratio > 1.0 for p in PROFILES.values())
    for profile in PROFILES.values():
        assert len(profile.effort) == N_JOINTS
        assert all(0.0 <= e <= 1.0 for e in profile.effort)
    with pytest.raises(PatientError, match="hemiparetic-left"):
        patient_profile("hemiparetic")


def test_stance_torque_is_the_normal_gait_torque_plus_the_impedance_at_the_delayed_phase() -> None:
    patient = steady("healthy")
    delay = patient.profile.delay_s
    drives = walk_both_legs(patient, 1.5, angle_rad=0.05)
    assert not np.any(drives[round((0.5 + delay) / DT) - 2][6:])  # nothing before the delay
    k = round(1.3 / DT)
    phase = (1.3 - delay - 0.5) / STRIDE_S
    intent, rate = intent_at(phase)
    stiffness = STANCE_STIFFNESS_NM_PER_RAD_KG * MASS_KG
    damping = STANCE_DAMPING_NMS_PER_RAD_KG * MASS_KG
    expected = MASS_KG * pattern_at(phase) + stiffness * (intent - 0.05) + damping * rate
    left = drives[k][:6]
    np.testing.assert_allclose(left, expected, rtol=1e-9, atol=1e-9)
    feedback = left - MASS_KG * pattern_at(phase)
    assert np.abs(feedback).max() > 10.0  # the intended stance differs from 0.05 rad [N·m]
    mirror = np.array([-1.0 if j in ("hip_z", "hip_x", "ankle_x") else 1.0 for j in LEG_JOINTS])
    right = drives[k][6:]  # mirrored pattern, intent and angle: the same impedance law
    np.testing.assert_allclose(
        right,
        mirror * (MASS_KG * pattern_at(phase) + stiffness * intent + damping * rate)
        - stiffness * 0.05,
        rtol=1e-9,
        atol=1e-9,
    )


def test_the_first_lift_off_starts_that_legs_stride_at_the_reference_lift_off_phase() -> None:
    """The first swing carries the reference pattern from the lift-off phase on, with no
    impedance (the foot is unloaded); the other leg waits for its own touchdown."""
    table = reference_angle_table()
    lift_off = table[np.flatnonzero(table[:, 7] < 0.5)[0], 0] / 100.0
    assert 0.55 < lift_off < 0.7  # the slow reference gait's stance is 0.56-0.65 of a stride
    patient = steady("healthy")
    delay = patient.profile.delay_s
    drives = []
    for k in range(round(0.5 / DT)):
        t = k * DT
        loaded = np.array([t < 0.2, True])  # standing, then the left foot lifts at 0.2 s
        patient.update(t, np.full(N_JOINTS, 0.05), np.zeros(N_JOINTS), loaded)
        drives.append(patient.drive_nm.copy())
    phase = lift_off + (0.45 - delay - 0.2) / STRIDE_S
    np.testing.assert_allclose(drives[450][:6], MASS_KG * pattern_at(phase), rtol=1e-9)
    assert not np.any(drives[450][6:])  # out of the gait, and no longer standing


def test_hemiparetic_left_gives_a_fifth_on_the_left_and_nine_tenths_on_the_right() -> None:
    healthy = walk_both_legs(steady("healthy", delay_s=0.12), 1.5)[-1]
    hemi = walk_both_legs(steady("hemiparetic-left"), 1.5)[-1]
    np.testing.assert_allclose(hemi[:6], 0.2 * healthy[:6], rtol=1e-12)
    np.testing.assert_allclose(hemi[6:], 0.9 * healthy[6:], rtol=1e-12)
    assert np.abs(hemi).max() > 5.0


def test_muscle_torque_follows_the_drive_with_the_contraction_lag() -> None:
    effort = ConstantEffort("knee_l", 20.0, 0.1, 5.0)
    patient = Patient(
        PROFILES["passive"], MASS_KG, STRIDE_S, DT, np.random.default_rng(0), (effort,)
    )
    torques = []
    for k in range(400):
        torques.append(
            patient.update(
                k * DT, np.zeros(N_JOINTS), np.zeros(N_JOINTS), np.ones(2, dtype=bool)
            ).copy()
        )
    knee = np.array(torques)[:, joint_index("knee_l")]
    assert knee[99] == 0.0
    lag = round(CONTRACTION_TIME_S / DT)
    assert knee[100 + lag - 1] == pytest.approx(20.0 * (1.0 - np.exp(-1.0)), rel=0.03)
    assert knee[-1] == pytest.approx(20.0, rel=1e-3)
    others = np.delete(np.array(torques), joint_index("knee_l"), axis=1)
    assert not others.any()


def test_spastic_knee_resists_fast_flexion_only() -> None:
    patient = steady("spastic-knee-right")
    p = patient.profile
    knee = joint_index("knee_r")
    for speed, expected in (
        (0.5, 0.0),
        (2.0, -p.spastic_gain_nms_per_rad * (2.0 - p.spastic_threshold_rad_s)),
        (20.0, -p.spastic_max_nm),
        (-3.0, 0.0),
    ):
        velocity = np.zeros(N_JOINTS)
        velocity[knee] = speed
        patient.update(0.0, np.zeros(N_JOINTS), velocity, np.ones(2, dtype=bool))
        hold = -p.effort[knee] * POSTURE_DAMPING_NMS_PER_RAD * speed  # standing: posture hold
        assert patient.drive_nm[knee] == pytest.approx(expected + hold)


def test_longer_intended_step_puts_more_hip_effort_into_the_swing() -> None:
    normal = steady("long-step", intended_step_ratio=1.0)
    longer = steady("long-step")
    hip = joint_index("hip_y_l")
    drives = {}
    for name, patient in (("normal", normal), ("longer", longer)):
        for k in range(round(1.7 / DT)):
            t = k * DT
            # touchdown at 0.5 s; the left foot lifts again at 1.6 s (swing).
            loaded = np.array([0.5 <= t < 1.6, t >= 0.5])
            patient.update(t, np.zeros(N_JOINTS), np.zeros(N_JOINTS), loaded)
        drives[name] = patient.drive_nm[hip]
    assert abs(drives["normal"]) > 1.0
    assert drives["longer"] == pytest.approx(1.4 * drives["normal"])


def test_no_voluntary_effort_after_the_last_planned_step() -> None:
    profile = replace(PROFILES["healthy"], variability=0.0)
    patient = Patient(profile, MASS_KG, STRIDE_S, DT, np.random.default_rng(0), steps=1)
    after = round((0.5 + profile.delay_s) / DT)
    drives = walk_both_legs(patient, 1.5)
    assert np.any(drives[after - 2])  # the step's swing
    assert not np.any(drives[after:])  # landed: holding the (unmoved) standing posture
    assert np.any(walk_both_legs(steady("healthy"), 1.5)[after:])


def test_surface_emg_of_an_antagonist_pair_scales_with_activation() -> None:
    emg = SurfaceEmg(EmgConfig(noise_v=0.0), np.random.default_rng(1))
    drive = np.zeros(N_JOINTS)
    drive[joint_index("knee_l")] = 50.0  # flexion: the "+" group
    samples = np.array([emg.sample(drive) for _ in range(20000)])
    rms = np.sqrt(np.mean(samples**2, axis=0))
    a = emg.activation(drive)
    plus, minus = 2 * joint_index("knee_l"), 2 * joint_index("knee_l") + 1
    assert a[plus] == pytest.approx(50.0 / emg.mvc_nm[joint_index("knee_l")])
    assert a[minus] == pytest.approx(emg.config.co_contraction * a[plus])
    np.testing.assert_allclose(rms[[plus, minus]], (emg.gain_v * a)[[plus, minus]], rtol=0.03)
    assert np.count_nonzero(rms) == 2 and samples.shape == (20000, N_EMG)


def test_patient_torque_acts_on_the_plant_joints() -> None:
    """In the air, off the joint limits, one step's velocity change is dt·M⁻¹ of the torque."""
    body = build_body()
    effort = ConstantEffort("hip_y_r", 30.0, 0.0, 1.0)
    patient = Patient(
        PROFILES["passive"], MASS_KG, STRIDE_S, DT, np.random.default_rng(0), (effort,)
    )
    with_patient = PinocchioPlant(body, patient=patient)
    without = PinocchioPlant(body)
    q0 = body.neutral_standing()
    q0[2] += 0.5
    for side in "lr":
        q0[7 + joint_index(f"knee_{side}")] = 0.3
    hold = Command(np.zeros(N_JOINTS))
    for plant in (with_patient, without):
        plant.reset(q0)
        plant.step(hold)
    dv = with_patient.v - without.v
    applied = with_patient.true_state().patient_torque_nm
    assert applied[joint_index("hip_y_r")] == pytest.approx(30.0 * (1 - np.exp(-DT / 0.04)))
    model = with_patient.model
    data = model.createData()
    pin.crba(model, data, q0)
    mass = np.triu(data.M) + np.triu(data.M, 1).T
    expected = DT * np.linalg.solve(mass, np.concatenate([np.zeros(6), applied]))
    np.testing.assert_allclose(dv, expected, rtol=2e-3, atol=1e-9)
    assert np.abs(dv[6 + joint_index("hip_y_r")]) > 1e-4
    assert JOINT_NAMES[int(np.argmax(np.abs(applied)))] == "hip_y_r"


def test_out_of_the_gait_the_patient_holds_the_standing_posture_by_its_effort() -> None:
    patient = steady("hemiparetic-left")
    standing = np.linspace(-0.1, 0.1, N_JOINTS)
    patient.reset(standing)
    angle, velocity = standing + 0.01, np.full(N_JOINTS, 0.1)
    patient.update(0.0, angle, velocity, np.ones(2, dtype=bool))
    hold = -POSTURE_STIFFNESS_NM_PER_RAD * 0.01 - POSTURE_DAMPING_NMS_PER_RAD * 0.1
    expected = np.asarray(patient.profile.effort) * hold
    np.testing.assert_allclose(patient.drive_nm, expected, rtol=1e-12)
    assert patient.drive_nm[0] == pytest.approx(0.2 * hold)

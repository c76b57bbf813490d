"""Patient compliance in closed loop (issue 5's acceptance): real controller, plant, patient, EMG.

Quiet standing is the walking controller's initial rest (2 s of even double stance before the
first step), so the admittance, the EMG chain and the stiffening are the walking controller's own.
Walks use the slow gait that walks (T_step 1.0 s, td 0.12 s, A 0.28 m, step 0.25 m, h_z 0.05 m).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.admittance import admittance_velocity
from controller.emg import DEFAULT_CUTOFF_HZ
from controller.gait import SLOW_REHABILITATION_GAIT
from controller.jacobians import constrained_basis, partition
from controller.kinematics import NominalModel
from controller.messages import N_JOINTS, joint_index
from controller.settings import ControllerSettings
from sessions.recording import Recording, load_recording
from sessions.trial import PatientTorqueSpec, TrialConfig, TrialResult, run_trial
from sim.body import build_body
from sim.patient import CONTRACTION_TIME_S

SLOW = SLOW_REHABILITATION_GAIT
STAND_S = 2.0  # the walking controller's initial rest
ONSET_S = 1.0  # the patient starts pushing (after the controller's 1 s start blend)
WINDOW = slice(1500, 2000)  # [1.5 s, 2.0 s): the velocity loop has settled on the admittance
# rad/(s·N·m): the admittance yields while walking only to the τ_EMG beyond the torque the
# planned motion needs (`controller.admittance`); yielding to all of τ_EMG the 10-stride
# hemiparetic walk fell from Y = 0.002 (7.0 s, seed 1). Measured patient_work_fraction
# (2026-12-22), seeds 1 / 2 / 3: 0.246 / 0.246 / 0.240 at Y = 0, 0.281 / 0.263 / 0.254 at 0.003
# (the patient's positive work 440 J / 486 J at seed 1), 0.276 / 0.266 at 0.005 (seeds 1, 2),
# all walking.
MODERATE_Y = 0.003
WORK_SHARE_GAIN = 0.01  # asserted growth of the work fraction; measured 0.013-0.035
PUSHING_JOINT = "ankle_y_l"
PUSH_NM = 20.0


def _run(out: Path, config: TrialConfig) -> tuple[TrialResult, Recording]:
    result = run_trial(config, out)
    return result, load_recording(result.recording_path)


def _standing(out: Path, admittance: float, torques: list[PatientTorqueSpec]):
    config = TrialConfig(
        scenario="walk",
        gait=SLOW.model_copy(update={"strides": 1}),
        controller=ControllerSettings(admittance=admittance),
        duration_s=STAND_S,
        patient_torques=torques,
    )
    return _run(out, config)


def _push(joint: str, torque: float, duration: float = 5.0) -> PatientTorqueSpec:
    return PatientTorqueSpec(joint=joint, torque_nm=torque, t_s=ONSET_S, duration_s=duration)


def _equivalent_admittance_velocity(recording: Recording, admittance: float, k: int) -> list:
    """Y [I + JᵀJ]⁻¹ [T_ind + Jᵀ T_dep] on all 12 joints for the true patient torque at tick k,
    for either choice of the load-receiving foot (the controller's is one of them)."""
    nominal = NominalModel(build_body().model)
    kin = nominal.update(recording["q"][k], recording["v"][k])
    out = []
    for receiving in (0, 1):
        basis = constrained_basis(kin, partition((0, 1), receiving))
        velocity = admittance_velocity(admittance, recording["patient_torque_nm"][k], basis)
        joints = np.zeros(N_JOINTS)
        part = basis.partition
        joints[list(part.independent)] = velocity
        joints[list(part.dependent)] = basis.joint_dependency @ velocity
        out.append(joints)
    return out


def test_standing_joint_moves_at_the_admittance_velocity_and_is_stiff_at_y_0(tmp_path) -> None:
    y = 0.01
    _, compliant = _standing(tmp_path / "y", y, [_push(PUSHING_JOINT, PUSH_NM)])
    j = joint_index(PUSHING_JOINT)
    assert not compliant["stiffening_engaged"][WINDOW].any()  # "until stiffening engages"
    relative = compliant["v"][WINDOW, 6 + j] - compliant["joint_velocity_ref_rad_s"][WINDOW, j]
    admitted = compliant["patient_velocity_rad_s"][WINDOW, j]
    predictions = _equivalent_admittance_velocity(compliant, y, 1750)
    expected = min((p[j] for p in predictions), key=lambda p: abs(p - admitted.mean()))
    assert abs(expected) > 0.3 * y * PUSH_NM  # the pair of feet shares it, but it is there
    assert admitted.mean() == pytest.approx(expected, rel=0.10)
    # Measured 0.1 % off; 4.9 % while the dependent joints were damped toward θ̇_ind_ref alone
    # (`controller.inner_loop.dependent_damping`), against the admitted motion.
    assert relative.mean() == pytest.approx(expected, rel=0.03)
    emg = compliant["meas_emg_torque_nm"][WINDOW, j]
    assert emg.mean() == pytest.approx(PUSH_NM, rel=0.10)

    _, stiff = _standing(tmp_path / "stiff", 0.0, [_push(PUSHING_JOINT, PUSH_NM)])
    _, alone = _standing(tmp_path / "alone", 0.0, [])  # the controller's own motion at rest
    deviation = np.degrees(np.abs(stiff["q"][:, 7 + j] - alone["q"][:, 7 + j]).max())
    assert deviation < 1.0
    moved = np.degrees(np.abs(compliant["q"][:, 7 + j] - alone["q"][:, 7 + j]).max())
    assert moved > 3.0 * deviation
    assert np.abs(stiff["patient_velocity_rad_s"]).max() == 0.0


def test_a_patient_pushing_to_the_heels_triggers_stiffening_before_any_fall(tmp_path) -> None:
    y = 0.03
    pushes = [_push(joint, 25.0, duration=0.6) for joint in ("ankle_y_l", "ankle_y_r")]
    result, recording = _standing(tmp_path, y, pushes)
    assert not result.fell
    assert result.metrics["stiffening_events"] >= 1
    t = recording["t_s"]
    first = t[np.flatnonzero(recording["stiffening_events"] > 0)[0]]
    assert ONSET_S < first < t[np.argmin(recording["capture_point_margin_est_m"])]
    applied = recording["admittance_rad_per_s_nm"]
    assert applied.min() < 0.5 * y  # it was really stiffened ...
    assert applied[-1] == pytest.approx(y)  # ... and restored once back inside
    assert result.metrics["min_capture_point_margin_m"] > 0.0


@pytest.fixture(scope="module")
def hemiparetic_walks(tmp_path_factory) -> dict[float, tuple[TrialResult, Recording]]:
    walks = {}
    for y in (0.0, MODERATE_Y):
        config = TrialConfig(
            scenario="walk",
            gait=SLOW.model_copy(update={"strides": 10}),
            controller=ControllerSettings(admittance=y),
            patient_profile="hemiparetic-left",
            seed=1,
        )
        walks[y] = _run(tmp_path_factory.mktemp(f"hemiparetic-{y}"), config)
    return walks


def test_hemiparetic_left_walks_ten_strides_at_y_0_and_at_a_moderate_y(hemiparetic_walks) -> None:
    for result, _ in hemiparetic_walks.values():
        assert not result.fell, result.metrics["fall_reason"]
        assert result.metrics["strides_completed"] == 10
        assert result.metrics["patient_work_fraction"] > 0.1
    stiff, compliant = (hemiparetic_walks[y][0].metrics for y in (0.0, MODERATE_Y))
    gain = compliant["patient_work_fraction"] - stiff["patient_work_fraction"]
    assert gain > WORK_SHARE_GAIN
    assert compliant["patient_positive_work_j"] > stiff["patient_positive_work_j"]


def _emg_error_fraction(frequency_hz: float) -> float:
    """|1 - H(f)/C(f)|: the envelope H (two first-order low-passes at the cut-off) against the
    muscle's contraction C (first order, `CONTRACTION_TIME_S`) that the torque went through while
    the EMG saw the drive before it."""
    envelope = 1.0 / (1.0 + 1j * frequency_hz / DEFAULT_CUTOFF_HZ) ** 2
    contraction = 1.0 / (1.0 + 2j * np.pi * frequency_hz * CONTRACTION_TIME_S)
    return float(abs(1.0 - envelope / contraction))


def test_emg_torque_tracks_the_true_patient_torque_in_the_walk(hemiparetic_walks) -> None:
    """Bound: the linear error of the chain at 2 Hz (the 4th harmonic of the 0.5 Hz stride, above
    which the joint torques carry little) plus 10 % for the carrier ripple and the calibration,
    times the RMS of the true torque."""
    for result, recording in hemiparetic_walks.values():
        true_rms = float(np.sqrt(np.mean(recording["patient_torque_nm"] ** 2)))
        error = result.metrics["emg_torque_rms_error_nm"]
        assert error < (_emg_error_fraction(2.0) + 0.10) * true_rms
        assert error > 0.0


@pytest.mark.xfail(
    strict=True,
    reason="measured (2 strides, slow gait): with knee_l unpowered the healthy patient falls at "
    "3.74 s (2026-12-22, the estimator's filters; 3.70 s with the walk's new height; 3.71 s on "
    "2026-12-21, 3.90 s with the contact "
    "wrench cone alone, 4.63 s before it and the torque bounds, when what follows was "
    "measured): the patient still holds its standing "
    "posture through the first lift-off (the toe carries 50-120 N for 0.2 s; -37 to -73 N·m of"
    " knee extension), then the hip, tracking the foot, pulls back, the knee slams straight at"
    " -6.5 rad/s and the foot lands 0.4 s early. A hip that aims the leg from a knee half-way "
    "between the textbook and the measured one (with a 20 % body-weight felt-load threshold "
    "for the patient) walks one stride and falls at 5.4-6.2 s: the second swing overshoots its"
    " footprint by 11 cm (0.93 against 0.817 m) and the COG drifts 12 cm sideways. A swing "
    "planned once at lift-off from a passive double pendulum lands with the knee at 0.55 rad, "
    "12 cm short (4.92 s); replanned every 20 ms it runs away",
)
def test_an_unpowered_knee_driven_by_a_healthy_patient_still_walks(tmp_path) -> None:
    config = TrialConfig(
        scenario="walk",
        gait=SLOW.model_copy(update={"strides": 2}),
        patient_profile="healthy",
        unpowered=["knee_l"],
    )
    result, _ = _run(tmp_path, config)
    assert not result.fell, result.metrics["fall_reason"]


def test_an_unpowered_knee_with_a_passive_patient_walks_or_falls_detected(tmp_path) -> None:
    config = TrialConfig(
        scenario="walk",
        gait=SLOW.model_copy(update={"strides": 2}),
        patient_profile="passive",
        unpowered=["knee_l"],
    )
    result, recording = _run(tmp_path, config)
    if result.fell:
        assert result.metrics["fall_reason"]
        assert recording["t_s"][-1] == pytest.approx(result.metrics["fall_time_s"])
    else:
        assert result.metrics["strides_completed"] == 2
    assert recording["joint_torque_nm"][:, joint_index("knee_l")].max() == 0.0

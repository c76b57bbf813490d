"""The estimator against the plant's truth, the knee-maxima deterrent and the knee-row switch."""

import numpy as np
import pinocchio as pin

from controller.estimator import AttitudeFilter, Estimator, SolePositionFilter
from controller.kinematics import NominalModel
from controller.knee_deterrent import KneeMaximaDeterrent
from controller.posture import PostureController
from controller.walking import KNEE_ROWS_FULL_RAD, KNEE_ROWS_OFF_RAD, knee_row_activation
from sim.body import build_body
from sim.config import PlantConfig, SensorConfig
from sim.mismatch import ModelMismatch, perturbed_model
from sim.pinocchio_plant import PinocchioPlant


def test_estimated_cog_and_base_match_the_plant_truth_while_standing():
    body = build_body()
    plant = PinocchioPlant(body, PlantConfig(sensors=SensorConfig.ideal()))
    meas = plant.reset()
    estimator = Estimator(NominalModel(body.model), plant.dt_control_s, 0.87)
    est = estimator.reset(meas)
    truth = plant.true_state()
    np.testing.assert_allclose(est.q[:3], truth.q[:3], atol=1e-9)
    np.testing.assert_allclose(est.cog_m, truth.com_m, atol=1e-6)
    np.testing.assert_allclose(est.vertical_load_n.sum(), body.total_mass_kg * 9.81, rtol=0.01)


def test_cog_bias_is_found_for_a_patient_whose_segments_are_not_the_model():
    """Every human segment's centre of mass 1.4 cm ahead and to the left, the trunk 15 % heavier
    (campaign mismatch samples 105 and 136's kind): the nominal model's kinematic COG is then
    about 8 mm off each way; the estimate, corrected by the COM sensor through the filter's bias
    state, stays within 2 mm of the true COG while standing for a second."""
    body = build_body()
    mismatch = ModelMismatch(
        segment_mass_scale=(1.15, 1.0, 1.0, 1.0), com_offset_m=(0.014, 0.014, 0.0)
    )
    plant = PinocchioPlant(body, model=perturbed_model(body, mismatch))
    q0 = body.neutral_standing()
    meas = plant.reset(q0)
    posture = PostureController(body.model, q0)
    estimator = Estimator(NominalModel(body.model), plant.dt_control_s, 0.87)
    est = estimator.reset(meas)
    errors = []
    for _ in range(1000):
        truth = plant.true_state().com_m
        errors.append(est.cog_m[:2] - truth[:2])
        meas = plant.step(posture.step(meas))
        est = estimator.update(meas, (0, 1))
    assert (np.abs(est.kin.com_m[:2] - truth[:2]) > 0.006).all()
    assert np.abs(errors).max() < 0.002  # [m]
    np.testing.assert_allclose(est.cog_bias_m, est.kin.com_m[:2] - truth[:2], atol=0.001)


def test_kalman_estimates_of_cog_and_zmp_in_quiet_standing_with_noisy_sensors():
    body = build_body()
    plant = PinocchioPlant(body)  # default sensor noise: 1e-4 rad encoders, 1 N load cells
    q0 = body.neutral_standing()
    meas = plant.reset(q0)
    posture = PostureController(body.model, q0)
    estimator = Estimator(NominalModel(body.model), plant.dt_control_s, 0.87)
    estimator.reset(meas)
    cog_errors, zmp_errors, rpy_errors = [], [], []
    for _ in range(500):
        meas = plant.step(posture.step(meas))
        est = estimator.update(meas, (0, 1))
        truth = plant.true_state()
        cog_errors.append(est.cog_m - truth.com_m)
        # Quiet standing: the ZMP is under the COG.
        zmp_errors.append(est.zmp_m - truth.com_m[:2])
        trunk = pin.Quaternion(truth.q[3:7]).matrix()
        rpy_errors.append(est.trunk_rpy_rad - pin.rpy.matrixToRpy(trunk))
    # The base is placed from the foot-position sensor (σ = 1 mm per foot, two feet averaged:
    # σ ≈ 0.7 mm); 400 samples stay within about 4 σ.
    assert np.abs(np.array(cog_errors)[100:]).max() < 0.003  # [m]
    assert np.abs(np.array(zmp_errors)[100:]).max() < 0.005  # [m]
    # The IMU's attitude noise is 1 mrad per tick (a 400-sample maximum near 3.5 mrad).
    assert np.abs(np.array(rpy_errors)[100:]).max() < 0.5e-3  # [rad]


def test_sole_filter_follows_a_moving_sole_within_a_sixth_of_the_sensor_noise():
    """A sole swinging forward at 1 m/s, sensed with the default 1 mm of noise per tick, its
    kinematic velocity known to 2 mm/s: the filtered position carries neither lag nor more
    than a sixth of the sensor's noise."""
    rng = np.random.default_rng(3)
    dt, filt = 1e-3, SolePositionFilter(1e-3)
    velocity = np.array([[1.0, 0.0, 0.2], [0.0, 0.0, 0.0]])
    true = np.array([[0.0, 0.1, 0.0], [0.0, -0.1, 0.0]])
    filt.reset(true)
    errors = []
    for _ in range(1000):
        filt.moved(velocity + 0.002 * rng.standard_normal((2, 3)))
        true = true + dt * velocity
        errors.append(filt.update(true + 0.001 * rng.standard_normal((2, 3))) - true)
    settled = np.array(errors)[200:]
    assert np.sqrt((settled**2).mean()) < 0.17e-3  # [m]
    # A low-pass filter of the same τ (50 ms) would lag 5 cm behind at 1 m/s.
    assert np.abs(settled.mean(axis=0)).max() < 0.3e-3  # [m]


def test_attitude_filter_follows_a_turning_trunk_within_a_sixth_of_the_imu_noise():
    """The trunk pitching at 0.5 rad/s and rolling at -0.2 rad/s; attitude noise 1 mrad, gyro
    noise 5 mrad/s (the defaults): the filtered attitude is within a sixth of the attitude's
    noise."""
    rng = np.random.default_rng(4)
    dt, filt = 1e-3, AttitudeFilter(1e-3)
    rate = np.array([-0.2, 0.5, 0.0])  # trunk frame [rad/s]
    rotation = np.eye(3)
    filt.reset(np.zeros(3))
    errors = []
    for _ in range(600):
        rotation = rotation @ pin.exp3(dt * rate)
        sensed = pin.rpy.matrixToRpy(rotation) + 0.001 * rng.standard_normal(3)
        estimate = filt.update(sensed, rate + 0.005 * rng.standard_normal(3))
        errors.append(pin.log3(rotation.T @ estimate))
    settled = np.array(errors)[300:]
    assert np.sqrt((settled**2).mean()) < 0.17e-3  # [rad]


def test_deterrent_drives_the_straightest_knee_to_its_margin():
    deterrent = KneeMaximaDeterrent(dt_s=0.01, stride_s=1.0, margin_rad=0.035)
    t = np.arange(0.0, 5.0, 0.01)
    for k in t:  # a knee that never straightens more than 0.2 rad, the other one 0.02 rad
        left = 0.2 + 0.5 * (1 + np.sin(2 * np.pi * k))
        right = 0.02 + 0.3 * np.sin(np.pi * k) ** 2
        flexion = np.array([left, right])
        error = deterrent.update(flexion)
    np.testing.assert_allclose(error, [0.035 - 0.2, 0.035 - 0.02], atol=0.01)
    assert error[0] < 0.0 < error[1]  # extend the first knee a little, flex the second


def test_deterrent_filters_the_straightest_knee_of_the_last_stride():
    """The envelope follows min(flexion over the last stride) through its low-pass filter."""
    deterrent = KneeMaximaDeterrent(dt_s=0.01, stride_s=0.5, margin_rad=0.035)
    flexion = np.abs(np.cumsum(np.random.default_rng(0).normal(0.0, 0.02, (400, 2)), axis=0))
    envelope = flexion[0].copy()
    for k, sample in enumerate(flexion):
        error = deterrent.update(sample)
        envelope += deterrent.blend * (flexion[max(0, k - 49) : k + 1].min(axis=0) - envelope)
        np.testing.assert_allclose(error, 0.035 - envelope, rtol=0.0, atol=1e-15)


def test_knee_rows_are_switched_in_near_the_straight_knee_only():
    angles = np.array([0.0, KNEE_ROWS_FULL_RAD, 0.25, KNEE_ROWS_OFF_RAD, 1.0])
    share = knee_row_activation(angles)
    np.testing.assert_allclose(share[[0, 1, 3, 4]], [1.0, 1.0, 0.0, 0.0])
    assert 0.0 < share[2] < 1.0
    fine = knee_row_activation(np.linspace(0.0, 0.5, 501))
    assert np.all(np.diff(fine) <= 0.0) and np.abs(np.diff(fine)).max() < 0.02  # smooth ramp

"""The lateral step adjustment: the plan's sideways offset follows the capture-point error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.lateral_shift import LIMIT_M, TIME_CONSTANT_S, LateralShift
from controller.references import ReferenceSample, Support

DT_S = 0.001
OMEGA_PER_S = math.sqrt(9.81 / 0.857)


def _sample() -> ReferenceSample:
    """A single-stance sample on the left foot, the right one swinging."""
    return ReferenceSample(
        t_s=3.0,
        support=Support.LEFT,
        step_index=1,
        phase_time_s=0.2,
        phase_duration_s=0.72,
        load_share_ref=np.array([1.0, 0.0]),
        cog_m=np.array([0.40, 0.08, 0.857]),
        cog_velocity_mps=np.array([0.55, -0.05, 0.0]),
        cog_acceleration_mps2=np.zeros(3),
        zmp_ref_m=np.array([0.57, 0.14]),
        sole_m=np.array([[0.57, 0.17, 0.0], [0.30, -0.17, 0.04]]),
        sole_velocity_mps=np.array([[0.0, 0.0, 0.0], [1.2, 0.0, 0.1]]),
        swing_foot=1,
        knee_nominal_rad=np.array([0.1, 0.6]),
        knee_nominal_velocity_rad_s=np.zeros(2),
        trunk_rpy_rad=np.zeros(3),
        trunk_rate_rad_s=np.zeros(3),
    )


def _follow(shift: LateralShift, error_m: float, seconds: float) -> None:
    """Hold the body's capture point ``error_m`` [m] sideways of the unshifted plan."""
    plan = _sample()
    for _ in range(round(seconds / DT_S)):
        shifted = shift.shifted(plan)
        cog = plan.cog_m + np.array([0.0, error_m, 0.0])
        shift.update(shifted, cog, plan.cog_velocity_mps)


def test_the_offset_follows_a_steady_drift_with_its_time_constant() -> None:
    """First order, time constant τ + 1/ω: the shifted plan's capture point moves with the rate."""
    shift = LateralShift(DT_S, OMEGA_PER_S)
    tau = TIME_CONSTANT_S + 1.0 / OMEGA_PER_S
    _follow(shift, 0.04, tau)
    assert shift.offset_m == pytest.approx(0.04 * (1.0 - math.exp(-1.0)), rel=1e-3)
    _follow(shift, 0.04, 8.0 * tau)
    assert shift.offset_m == pytest.approx(0.04, rel=1e-3)


def test_the_capture_point_counts_the_sideways_velocity() -> None:
    """A COG on its reference but moving 0.1 m/s outwards is ξ = 0.1/ω ahead of the plan."""
    shift = LateralShift(DT_S, OMEGA_PER_S)
    plan = _sample()
    velocity = plan.cog_velocity_mps + np.array([0.0, 0.1, 0.0])
    shift.update(plan, plan.cog_m, velocity)
    assert shift.rate_mps == pytest.approx(0.1 / OMEGA_PER_S / TIME_CONSTANT_S)


def test_the_offset_is_bounded() -> None:
    shift = LateralShift(DT_S, OMEGA_PER_S)
    _follow(shift, -1.0, 10.0 * TIME_CONSTANT_S)
    assert shift.offset_m == pytest.approx(-LIMIT_M)


def test_the_shift_moves_cog_zmp_and_soles_sideways_only() -> None:
    shift = LateralShift(DT_S, OMEGA_PER_S)
    _follow(shift, 0.03, 1.0)
    plan, moved = _sample(), shift.shifted(_sample())
    sideways = np.array([0.0, shift.offset_m, 0.0])
    np.testing.assert_allclose(moved.cog_m - plan.cog_m, sideways, atol=1e-15)
    np.testing.assert_allclose(moved.zmp_ref_m - plan.zmp_ref_m, sideways[:2], atol=1e-15)
    np.testing.assert_allclose(moved.sole_m - plan.sole_m, [sideways, sideways], atol=1e-15)
    rate = np.array([0.0, shift.rate_mps, 0.0])
    np.testing.assert_allclose(moved.cog_velocity_mps - plan.cog_velocity_mps, rate, atol=1e-15)
    np.testing.assert_allclose(moved.sole_velocity_mps - plan.sole_velocity_mps, [rate, rate])
    np.testing.assert_array_equal(moved.load_share_ref, plan.load_share_ref)
    assert shift.offset_m > 0.01

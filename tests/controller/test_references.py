"""The on-line reference generator: ZMP tracking, rest at both ends, LIP periodic gait, swing,
knee nominal, trunk, load share, and parameter changes at step boundaries without jumps."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.footsteps import Support
from controller.gait import GaitParameters
from controller.preview import GRAVITY_MPS2
from controller.references import (
    FINAL_REST_S,
    ReferenceGenerator,
    ReferenceInputError,
    ReferenceSample,
    StandingPosture,
)

DT = 0.001
Z_C = 0.86
SOLES = np.array([[0.07, 0.17, 0.0], [0.07, -0.17, 0.0]])
GAIT = GaitParameters(strides=4, trunk_lean_rad=0.1)
CHANGED = GaitParameters(
    strides=4,
    t_step_s=1.1,
    td_s=0.12,
    step_length_m=0.3,
    foot_distance_m=0.28,
    swing_height_m=0.1,
    trunk_lean_rad=0.05,
    cog_height_m=0.9,
)
# (position, its rate, a bound on how fast that rate may change [unit/s²]): well above what the
# references need (swing foot < 10 m/s², knee < 60 rad/s², COG jerk < 30 m/s³), far below what a
# jump in the rate would show (a rate jump δ in one 1 ms tick reads as δ / 1 ms).
SIGNALS_WITH_RATES = [
    ("cog_m", "cog_velocity_mps", 5.0),
    ("cog_velocity_mps", "cog_acceleration_mps2", 100.0),
    ("sole_m", "sole_velocity_mps", 20.0),
    ("knee_nominal_rad", "knee_nominal_velocity_rad_s", 100.0),
    ("trunk_rpy_rad", "trunk_rate_rad_s", 1.0),
]


def _walk(generator: ReferenceGenerator) -> list[ReferenceSample]:
    samples = []
    while not generator.finished:
        samples.append(generator.step())
    return samples


def _stack(samples: list[ReferenceSample], name: str) -> np.ndarray:
    return np.array([getattr(sample, name) for sample in samples])


@pytest.fixture(scope="module")
def walk() -> tuple[ReferenceGenerator, list[ReferenceSample]]:
    generator = ReferenceGenerator(GAIT, DT, SOLES, Z_C)
    return generator, _walk(generator)


def _index(samples: list[ReferenceSample], t_s: float) -> int:
    return round(t_s / DT)


def test_cart_table_zmp_tracks_the_reference_within_5_mm(walk) -> None:
    _, samples = walk
    reference = _stack(samples, "zmp_ref_m")
    cog, acc = _stack(samples, "cog_m"), _stack(samples, "cog_acceleration_mps2")
    zmp = cog[:, :2] - Z_C / GRAVITY_MPS2 * acc[:, :2]
    # The plan's ZMP reference never jumps (fastest: A or step in 2·td), so no tick is excused.
    assert np.abs(np.diff(reference, axis=0)).max() <= 0.5 / 0.18 * DT * 1.001
    error = np.abs(zmp - reference).max(axis=0)
    assert error.max() < 0.005
    assert error.max() > 1e-4  # the COG does move: the check is not vacuous


def test_cog_starts_and_ends_at_rest_over_the_centre_of_the_feet(walk) -> None:
    generator, samples = walk
    first, last = samples[0], samples[-1]
    assert first.t_s == 0.0
    np.testing.assert_allclose(first.cog_m, [*SOLES[:, :2].mean(axis=0), Z_C])
    np.testing.assert_allclose(first.cog_velocity_mps, 0.0)
    np.testing.assert_allclose(first.cog_acceleration_mps2, 0.0)
    early = samples[_index(samples, 0.5)]
    assert np.abs(early.cog_m[:2] - first.cog_m[:2]).max() < 1e-3  # barely moved at 0.5 s
    final_centre = last.sole_m[:, :2].mean(axis=0)
    assert last.sole_m[0, 0] == pytest.approx(last.sole_m[1, 0])  # feet side by side
    assert np.abs(last.cog_m[:2] - final_centre).max() < 5e-4
    assert np.abs(last.cog_velocity_mps).max() < 1e-3
    assert last.t_s == pytest.approx(generator.duration_s - DT, abs=DT / 2)
    assert generator.finished


def _stride_window(generator: ReferenceGenerator, first_step: int) -> slice:
    steps = generator.footsteps
    start = round(steps[first_step].t_start_s / DT)
    stop = round(steps[first_step + 2].t_start_s / DT)
    return slice(start, stop)


def _periodic_lip(zmp: np.ndarray, period_s: float, z_c: float) -> np.ndarray:
    """Periodic solution of c'' = ω² (c - p) for one period of a periodic ZMP p (Fourier)."""
    omega2 = GRAVITY_MPS2 / z_c
    frequencies = np.fft.rfftfreq(len(zmp), d=period_s / len(zmp))
    gain = omega2 / (omega2 + (2 * np.pi * frequencies) ** 2)
    return np.fft.irfft(np.fft.rfft(zmp) * gain, n=len(zmp))


def test_periodic_gait_matches_the_linear_inverted_pendulum(walk) -> None:
    generator, samples = walk
    window = _stride_window(generator, 4)  # steps 4-5: far from both ends of the walk
    t = _stack(samples, "t_s")[window]
    cog = _stack(samples, "cog_m")[window]
    cog_velocity = _stack(samples, "cog_velocity_mps")[window]
    zmp = _stack(samples, "zmp_ref_m")[window]
    stride_s = 2 * GAIT.t_step_s
    assert t[-1] - t[0] == pytest.approx(stride_s - DT)
    # Forward speed: step / T_step on average over the stride.
    assert cog_velocity[:, 0].mean() == pytest.approx(GAIT.speed_mps, rel=0.01)
    # Lateral sway: the periodic LIP response to the planned ZMP.
    lip_y = _periodic_lip(zmp[:, 1], stride_s, Z_C)
    assert np.abs(cog[:, 1] - lip_y).max() < 0.003
    sway = cog[:, 1].max() - cog[:, 1].min()
    assert sway == pytest.approx(lip_y.max() - lip_y.min(), rel=0.03)
    assert 0.05 < sway < GAIT.foot_distance_m  # the COG sways, inside the feet
    # Forward: the same with the mean advance removed (period T_step).
    trend = GAIT.speed_mps * (t - t[0])
    lip_x = _periodic_lip(zmp[:, 0] - trend, stride_s, Z_C)
    detrended = cog[:, 0] - trend
    offset = (detrended - lip_x).mean()
    assert np.abs(detrended - lip_x - offset).max() < 0.003


def test_swing_foot_reaches_h_z_and_lands_with_zero_velocity(walk) -> None:
    generator, samples = walk
    soles, velocity = _stack(samples, "sole_m"), _stack(samples, "sole_velocity_mps")
    swing_foot = _stack(samples, "swing_foot")
    for step in generator.footsteps:
        mid = _index(samples, 0.5 * (step.t_lift_s + step.t_land_s))
        assert soles[mid, step.foot, 2] == pytest.approx(GAIT.swing_height_m, abs=1e-5)
        assert swing_foot[mid] == step.foot
        lift, land = _index(samples, step.t_lift_s), _index(samples, step.t_land_s)
        np.testing.assert_allclose(soles[land, step.foot], step.position_m, atol=1e-12)
        np.testing.assert_allclose(velocity[[lift, land], step.foot], 0.0, atol=1e-12)
        # Just before landing the foot is already almost still (cosine profiles).
        assert np.abs(velocity[land - 1, step.foot]).max() < 0.02
        # The support foot does not move.
        support = soles[lift:land, step.support_foot]
        np.testing.assert_allclose(support, support[:1].repeat(len(support), 0))
        np.testing.assert_allclose(velocity[lift:land, step.support_foot], 0.0)
    assert soles[:, :, 2].min() >= -1e-12


def test_knee_nominal_is_straight_at_rest_and_textbook_in_the_periodic_gait(walk) -> None:
    generator, samples = walk
    steps = generator.footsteps
    knee = _stack(samples, "knee_nominal_rad")
    before = _index(samples, steps[0].t_start_s)
    after = _index(samples, steps[-1].t_land_s)
    np.testing.assert_allclose(knee[: before + 1], 0.0)
    np.testing.assert_allclose(knee[after:], 0.0, atol=1e-12)
    for foot in (0, 1):
        # A full cycle of this leg from one of its landings in the periodic gait.
        landing = next(s for s in steps[3:] if s.foot == foot).t_land_s
        start, stop = _index(samples, landing), _index(samples, landing + 2 * GAIT.t_step_s)
        cycle = knee[start:stop, foot]
        assert math.degrees(cycle.max()) == pytest.approx(59.8, abs=0.5)
        peak_phase = cycle.argmax() / (stop - start)
        assert peak_phase == pytest.approx(0.74, abs=0.015)  # Winter: swing peak at 74 %
        assert math.degrees(cycle[0]) < 1.0  # nearly straight at heel strike


def test_from_a_standing_posture_the_walk_crouches_to_c_z_and_stands_back_up() -> None:
    standing = StandingPosture(cog_height_m=0.89, walking_knee_rad=0.53)
    generator = ReferenceGenerator(GAIT, DT, SOLES, Z_C, standing=standing)
    samples = _walk(generator)
    steps = generator.footsteps
    cog_z, knee = _stack(samples, "cog_m")[:, 2], _stack(samples, "knee_nominal_rad")
    first, lift = _index(samples, steps[0].t_start_s), _index(samples, steps[-1].t_lift_s)
    rest = _index(samples, generator.duration_s - FINAL_REST_S)
    assert cog_z[0] == pytest.approx(0.89) and knee[0].tolist() == [0.0, 0.0]
    # Over the initial rest the knees bend to the walking flexion while the COG descends to c_z.
    assert cog_z[first] == pytest.approx(Z_C, abs=1e-9)
    np.testing.assert_allclose(knee[first], 0.53, atol=1e-9)
    np.testing.assert_allclose(cog_z[first:lift], Z_C, atol=1e-9)
    # From the last lift-off the COG rises back to standing, which it holds in the final rest.
    np.testing.assert_allclose(cog_z[rest:], 0.89, atol=1e-9)
    assert np.all(np.diff(cog_z[lift:rest]) >= 0.0)
    np.testing.assert_allclose(knee[rest:], 0.0, atol=1e-12)
    _assert_no_jumps(samples)


def test_trunk_lean_load_share_and_phase_fields(walk) -> None:
    generator, samples = walk
    steps = generator.footsteps
    trunk = _stack(samples, "trunk_rpy_rad")
    assert trunk[0, 1] == 0.0  # upright standing at the start
    walking = slice(_index(samples, steps[0].t_start_s), len(samples))
    np.testing.assert_allclose(
        trunk[walking], [[0.0, GAIT.trunk_lean_rad, 0.0]] * len(trunk[walking])
    )
    load = _stack(samples, "load_share_ref")
    np.testing.assert_allclose(load.sum(axis=1), 1.0)
    np.testing.assert_allclose(load[[0, -1]], 0.5)
    support = [sample.support for sample in samples]
    for k, sample in enumerate(samples):
        if support[k] is Support.LEFT:
            assert tuple(load[k]) == (1.0, 0.0) and sample.swing_foot == 1
        elif support[k] is Support.RIGHT:
            assert tuple(load[k]) == (0.0, 1.0) and sample.swing_foot == 0
        else:
            assert sample.swing_foot == -1
        assert 0.0 <= sample.phase_time_s <= sample.phase_duration_s + DT
    # First double stance: the left share falls linearly from 0.5 ([0100]).
    quarter = _index(samples, steps[0].t_start_s + 0.25 * GAIT.double_stance_s)
    assert load[quarter, 0] == pytest.approx(0.5 * 0.75, abs=1e-3)
    indices = _stack(samples, "step_index")
    assert indices[0] == -1 and indices[-1] == len(steps) - 1
    assert np.all(np.diff(indices) >= 0)


def _assert_no_jumps(samples: list[ReferenceSample], **limits: float) -> None:
    """Every position agrees with its rate (trapezoid rule) and no rate jumps between ticks;
    ``limits`` replace bounds of `SIGNALS_WITH_RATES` by the rate's name."""
    for position_name, rate_name, rate_change_limit in SIGNALS_WITH_RATES:
        rate_change_limit = limits.get(rate_name, rate_change_limit)
        position, rate = _stack(samples, position_name), _stack(samples, rate_name)
        predicted = DT * 0.5 * (rate[1:] + rate[:-1])
        assert np.abs(np.diff(position, axis=0) - predicted).max() < 1e-5, position_name
        assert np.abs(np.diff(rate, axis=0)).max() < rate_change_limit * DT, rate_name
    for name, limit in (("load_share_ref", DT / 0.18), ("zmp_ref_m", 0.5 / 0.18 * DT)):
        assert np.abs(np.diff(_stack(samples, name), axis=0)).max() <= limit * 1.001, name


def test_references_are_continuous_over_a_whole_walk(walk) -> None:
    _assert_no_jumps(walk[1])


def test_a_change_requested_mid_step_applies_at_the_next_boundary_without_jumps() -> None:
    plain = ReferenceGenerator(GAIT, DT, SOLES, Z_C)
    plain_samples = _walk(plain)
    generator = ReferenceGenerator(GAIT, DT, SOLES, Z_C)
    step = generator.footsteps[4]
    request_s = step.t_lift_s + 0.3  # mid single stance
    samples = [generator.step() for _ in range(_index([], request_s))]
    boundary_s = generator.request(CHANGED)
    assert boundary_s == pytest.approx(step.t_land_s)
    samples += _walk(generator)
    steps = generator.footsteps
    # Nothing changes in the current step: the plan, and every reference but the COG (the
    # preview reacts at once to the new future, smoothly), are those of the unchanged walk.
    for before, after in zip(plain.footsteps[:5], steps[:5], strict=True):
        assert after.t_land_s == before.t_land_s
        np.testing.assert_array_equal(after.position_m, before.position_m)
    boundary = _index(samples, boundary_s)
    for name in ("sole_m", "knee_nominal_rad", "trunk_rpy_rad", "load_share_ref", "zmp_ref_m"):
        np.testing.assert_allclose(
            _stack(samples[:boundary], name), _stack(plain_samples[:boundary], name), atol=1e-12
        )
    assert [s.support for s in samples[:boundary]] == [s.support for s in plain_samples[:boundary]]
    # From the boundary on, the new parameters.
    new = steps[5]
    assert new.parameters == CHANGED
    assert new.t_start_s == pytest.approx(boundary_s)
    assert new.duration_s == pytest.approx(1.1) and new.t_lift_s - new.t_start_s == pytest.approx(
        0.24
    )
    assert new.position_m[0] - steps[4].position_m[0] == pytest.approx(0.3)
    assert new.position_m[1] == pytest.approx(-0.14)
    mid_swing = _index(samples, 0.5 * (new.t_lift_s + new.t_land_s))
    assert samples[mid_swing].sole_m[new.foot, 2] == pytest.approx(0.1, abs=1e-5)
    settled = samples[_index(samples, steps[6].t_start_s)]
    assert settled.cog_m[2] == pytest.approx(0.9) and settled.trunk_rpy_rad[1] == pytest.approx(
        0.05
    )
    # No jump in any reference, in position or velocity, anywhere.
    _assert_no_jumps(samples)
    # The COG adapts within what the feet can carry: its cart-table ZMP stays on the support
    # foot (half-sizes of a 0.26 x 0.10 m sole) and tracks the new plan again within 1.5 s.
    cog = _stack(samples, "cog_m")
    zmp = cog[:, :2] - Z_C / GRAVITY_MPS2 * _stack(samples, "cog_acceleration_mps2")[:, :2]
    for k, sample in enumerate(samples):
        if sample.swing_foot >= 0:
            offset = np.abs(zmp[k] - sample.sole_m[1 - sample.swing_foot, :2])
            assert np.all(offset <= [0.13, 0.05]), sample.t_s
    error = np.abs(zmp - _stack(samples, "zmp_ref_m")).max(axis=1)
    request = _index(samples, request_s)
    assert error[:request].max() < 0.005
    assert error[request + _index(samples, 1.5) :].max() < 0.005
    assert np.abs(samples[-1].cog_velocity_mps).max() < 1e-3


def test_a_change_after_the_last_step_started_is_refused() -> None:
    generator = ReferenceGenerator(GaitParameters(strides=1), 0.005, SOLES, Z_C)
    last = generator.footsteps[-1]
    while generator.t_s < last.t_start_s + 0.1:
        generator.step()
    before = generator.footsteps
    assert generator.request(CHANGED) is None
    assert generator.footsteps == before


def test_a_change_during_the_initial_rest_applies_to_the_whole_walk() -> None:
    generator = ReferenceGenerator(GAIT, 0.005, SOLES, Z_C)
    for _ in range(10):
        generator.step()
    assert generator.request(CHANGED) == pytest.approx(generator.footsteps[0].t_start_s)
    assert all(step.parameters == CHANGED for step in generator.footsteps)
    assert len(generator.footsteps) == 2 * CHANGED.strides + 2


def test_samples_are_frozen_and_read_only(walk) -> None:
    sample = walk[1][100]
    with pytest.raises(dataclasses.FrozenInstanceError):
        sample.t_s = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        sample.cog_m[0] = 1.0


@pytest.mark.parametrize(
    ("arguments", "field"),
    [
        ({"dt_s": 0.0}, "dt_s"),
        ({"dt_s": math.nan}, "dt_s"),
        ({"com_height_m": 3.0}, "com_height_m"),
        ({"initial_soles_m": np.zeros(3)}, "initial_soles_m"),
        ({"initial_soles_m": SOLES[::-1]}, "initial_soles_m"),
        ({"initial_soles_m": np.full((2, 3), np.nan)}, "initial_soles_m"),
    ],
)
def test_invalid_arguments_are_rejected_by_name(arguments: dict, field: str) -> None:
    chosen = {"params": GAIT, "dt_s": DT, "initial_soles_m": SOLES, "com_height_m": Z_C}
    chosen.update(arguments)
    with pytest.raises(ReferenceInputError, match=f"^{field} must be") as caught:
        ReferenceGenerator(**chosen)
    assert caught.value.field == field


@settings(max_examples=10, deadline=None)
@given(
    t_step_s=st.floats(0.6, 2.0),
    double_stance_fraction=st.floats(0.05, 0.6),
    foot_distance_m=st.floats(0.15, 0.45),
    step_length_m=st.floats(0.0, 0.7),
    swing_height_m=st.floats(0.02, 0.15),
    com_height_m=st.floats(0.5, 1.3),
    dt_s=st.sampled_from([0.002, 0.005, 0.007]),
)
def test_any_valid_gait_walks_from_rest_to_rest(
    t_step_s: float,
    double_stance_fraction: float,
    foot_distance_m: float,
    step_length_m: float,
    swing_height_m: float,
    com_height_m: float,
    dt_s: float,
) -> None:
    td_s = max(0.02, min(0.4, double_stance_fraction * t_step_s / 2))
    gait = GaitParameters(
        t_step_s=t_step_s,
        td_s=td_s,
        foot_distance_m=foot_distance_m,
        step_length_m=step_length_m,
        swing_height_m=swing_height_m,
        strides=1,
    )
    generator = ReferenceGenerator(gait, dt_s, SOLES, com_height_m)
    samples = _walk(generator)
    assert len(generator.footsteps) == 4
    load = _stack(samples, "load_share_ref")
    np.testing.assert_allclose(load.sum(axis=1), 1.0)
    assert load.min() >= 0.0
    soles = _stack(samples, "sole_m")
    assert soles[:, :, 2].min() >= -1e-12
    assert soles[:, :, 2].max() <= swing_height_m + 1e-9
    last = samples[-1]
    np.testing.assert_allclose(last.sole_m[:, 1], [foot_distance_m / 2, -foot_distance_m / 2])
    assert last.sole_m[0, 0] == pytest.approx(SOLES[1, 0] + 3 * step_length_m)
    assert np.abs(last.cog_m[:2] - last.sole_m[:, :2].mean(axis=0)).max() < 1e-3
    assert np.abs(last.cog_velocity_mps).max() < 2e-3
    assert last.cog_m[2] == pytest.approx(com_height_m)

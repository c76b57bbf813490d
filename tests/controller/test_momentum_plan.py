"""The planned angular momentum in the ZMP plan: the postures of the plan, the CoP shift d they
give, and the reference generator's second pass planning the COG for p_ref - d."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controller.gait import GaitParameters
from controller.kinematics import NominalModel
from controller.messages import FOOT_NAMES
from controller.momentum_plan import KNEE_MIN_RAD, SAMPLE_S, MomentumPlanner
from controller.preview import GRAVITY_MPS2
from controller.references import ReferenceGenerator, ReferenceSample
from sim.body import BodyModel, build_body
from tests.controller.test_references import CHANGED, _assert_no_jumps, _stack, _walk

DT = 0.001
Z_C = 0.857  # the walking height the controller picks for the default body and step 0.5 m
GAIT = GaitParameters(strides=2)  # the patent's gait


@pytest.fixture(scope="module")
def body() -> BodyModel:
    return build_body()


def _planner(body: BodyModel) -> MomentumPlanner:
    return MomentumPlanner(NominalModel(body.model), body.neutral_standing()[7:])


def _generator(body: BodyModel, gait: GaitParameters, planner: MomentumPlanner | None):
    soles = NominalModel(body.model).sole_positions_m(body.neutral_standing())
    return ReferenceGenerator(gait, DT, soles, Z_C, planner)


@pytest.fixture(scope="module")
def first_pass(body: BodyModel) -> list[ReferenceSample]:
    """The plan without d, every `SAMPLE_S`."""
    return _walk(_generator(body, GAIT, None))[:: round(SAMPLE_S / DT)]


def _cart_table_zmp(samples: list[ReferenceSample]) -> np.ndarray:
    cog, acceleration = _stack(samples, "cog_m"), _stack(samples, "cog_acceleration_mps2")
    return cog[:, :2] - Z_C / GRAVITY_MPS2 * acceleration[:, :2]


def test_the_planned_postures_follow_the_plan(body, first_pass) -> None:
    """Away from touchdown the posture meets the COG and the soles; the knee rows and the light
    COG-height row give way by at most a few centimetres (the module docstring's compromise)."""
    model, data = body.model, body.model.createData()
    configurations = _planner(body).solve(first_pass)
    soles = [model.getFrameId(f"{name}_sole") for name in FOOT_NAMES]
    cog_error, sole_error = [], []
    for q, sample in zip(configurations, first_pass, strict=True):
        cog_error.append(pin.centerOfMass(model, data, q) - sample.cog_m)
        pin.framesForwardKinematics(model, data, q)
        sole_error.append(
            max(
                np.linalg.norm(data.oMf[f].translation - sample.sole_m[k])
                for k, f in enumerate(soles)
            )
        )
    cog, sole = np.array(cog_error), np.array(sole_error)
    assert np.median(np.abs(cog[:, :2]).max(axis=1)) < 0.001
    assert np.median(sole) < 0.005
    assert np.abs(cog).max() < 0.05 and sole.max() < 0.05
    assert min(q[[10, 16]].min() for q in configurations) >= KNEE_MIN_RAD - 1e-12


def test_d_moves_the_cop_forward_early_in_single_stance_and_back_late(body, first_pass) -> None:
    """The pattern measured on the plant (+10 cm early, -9 cm late; README): the swinging leg
    swings forward, then is braked."""
    d = _planner(body).offsets_m(first_pass, SAMPLE_S)
    t = np.array([s.t_s for s in first_pass])
    assert np.all(d[:, 1] == 0.0)
    steps = _generator(body, GAIT, None).footsteps[1:-1]
    assert len(steps) == 4
    for step in steps:
        single = np.flatnonzero((t >= step.t_lift_s) & (t < step.t_land_s))
        third = len(single) // 3
        assert d[single[:third], 0].mean() > 0.03
        assert d[single[-third:], 0].mean() < -0.03
        assert 0.04 < np.sqrt(np.mean(d[single, 0] ** 2)) < 0.08


def test_the_servo_plans_the_cog_for_p_ref_minus_d(body, first_pass) -> None:
    """The samples keep p_ref (where the CoP should be); the COG's cart-table ZMP is p_ref - d
    along the walk, so that with d the CoP lands on p_ref; sideways it is unchanged."""
    planned = _walk(_generator(body, GAIT, _planner(body)))
    plain = _walk(_generator(body, GAIT, None))
    np.testing.assert_array_equal(_stack(planned, "zmp_ref_m"), _stack(plain, "zmp_ref_m"))
    d = _planner(body).offsets_m(first_pass, SAMPLE_S)
    t = np.array([s.t_s for s in planned])
    d_x = np.interp(t, [s.t_s for s in first_pass], d[:, 0])
    error = _cart_table_zmp(planned) - _stack(planned, "zmp_ref_m")
    assert np.abs(d_x).max() > 0.08  # d is there to plan for
    assert np.sqrt(np.mean((error[:, 0] + d_x) ** 2)) < 0.001
    assert np.abs(error[:, 0] + d_x).max() < 0.008
    assert np.abs(error[:, 1]).max() < 0.005


def test_a_change_mid_step_replans_d_without_jumps(body) -> None:
    """A change at the next step boundary: the second pass is planned again from the current
    state; the references stay continuous and the COG's cart-table ZMP stays on the stance
    sole (half-sizes of a 0.26 x 0.10 m sole, widened by the largest d). d changes within a
    touchdown's 25 ms, so the COG's jerk is bounded at 200 m/s³ here, not 100 (measured: 75
    over the patent's gait, 112 after this change); a jump in the acceleration of 0.2 m/s²
    would read 200."""
    gait = GaitParameters(strides=3)
    generator = _generator(body, gait, _planner(body))
    step = generator.footsteps[2]
    samples = [generator.step() for _ in range(round((step.t_lift_s + 0.3) / DT))]
    assert generator.request(CHANGED.model_copy(update={"strides": 3})) == pytest.approx(
        step.t_land_s
    )
    samples += _walk(generator)
    _assert_no_jumps(samples, cog_acceleration_mps2=200.0)
    zmp = _cart_table_zmp(samples)
    # The new steps are planned with their own d: the COG's cart-table ZMP leaves p_ref there.
    new_steps = np.array([s.t_s >= step.t_land_s + 0.5 and s.swing_foot >= 0 for s in samples])
    offset_from_reference = zmp[new_steps, 0] - _stack(samples, "zmp_ref_m")[new_steps, 0]
    assert np.abs(offset_from_reference).max() > 0.03
    for k, sample in enumerate(samples):
        if sample.swing_foot >= 0:
            offset = np.abs(zmp[k] - sample.sole_m[1 - sample.swing_foot, :2])
            assert np.all(offset <= [0.13 + 0.10, 0.05]), sample.t_s
    assert np.abs(samples[-1].cog_velocity_mps).max() < 1e-3

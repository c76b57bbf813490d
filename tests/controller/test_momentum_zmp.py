"""The swinging leg's angular momentum in the ZMP plan: what is measured, what is learned, and
what the preview servo does with it."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from controller.footsteps import Footstep
from controller.gait import GaitParameters
from controller.messages import JOINT_NAMES
from controller.momentum_zmp import BINS, LEARNING_RATE, MomentumZmpProfile
from controller.preview import GRAVITY_MPS2
from controller.references import ReferenceGenerator
from sim.body import BodyParameters, build_body

DT = 0.001
STEP_S = 2.0
HIP = JOINT_NAMES.index("hip_y_l")
_SOLES = np.array([[0.07, 0.17, 0.0], [0.07, -0.17, 0.0]])  # sole centres at the start [m]


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return build_body(BodyParameters()).model


def _swinging_hip(model: pin.Model, t_s: float, amplitude_rad: float):
    """q, v with the left hip swinging as amplitude·sin(2π t / STEP_S), all else at rest."""
    q, v = pin.neutral(model), np.zeros(model.nv)
    w = 2.0 * math.pi / STEP_S
    q[7 + HIP] = amplitude_rad * math.sin(w * t_s)
    v[6 + HIP] = amplitude_rad * w * math.cos(w * t_s)
    return q, v


def _step(index: int = 1, last: bool = False) -> Footstep:
    """The left foot swinging over a step of STEP_S from t = 0 (the right one supporting)."""
    return Footstep(
        index=index,
        foot=0,
        position_m=np.zeros(3),
        lift_position_m=np.zeros(3),
        t_start_s=0.0,
        t_lift_s=0.2,
        t_land_s=STEP_S,
        parameters=GaitParameters(),
        last=last,
    )


def _learn(profile: MomentumZmpProfile, model: pin.Model, amplitude_rad: float) -> bool:
    step = _step()
    for k in range(round(STEP_S / DT)):
        q, v = _swinging_hip(model, k * DT, amplitude_rad)
        profile.observe(q, v, step, k * DT)
    return profile.observe(*_swinging_hip(model, STEP_S, amplitude_rad), None, STEP_S)


def _true_offset_m(model: pin.Model, t_s: np.ndarray, amplitude_rad: float) -> np.ndarray:
    """-L̇_y / (m g) of the whole body (only the leg moves) by a central difference."""
    data = model.createData()
    weight = sum(i.mass for i in model.inertias) * 9.81

    def momentum(t: float) -> float:
        pin.computeCentroidalMomentum(model, data, *_swinging_hip(model, t, amplitude_rad))
        return float(data.hg.angular[1])

    h = 1e-4
    return np.array([-(momentum(t + h) - momentum(t - h)) / (2 * h) / weight for t in t_s])


def test_the_leg_momentum_is_the_whole_bodys_when_only_that_leg_moves(model) -> None:
    rng = np.random.default_rng(3)
    q, v = pin.neutral(model), np.zeros(model.nv)
    q[7:] = rng.uniform(-0.3, 0.3, 12)
    left = [6 + j for j, name in enumerate(JOINT_NAMES) if name.endswith("_l")]
    v[left] = rng.uniform(-2.0, 2.0, len(left))
    data = model.createData()
    pin.computeCentroidalMomentum(model, data, q, v)
    profile = MomentumZmpProfile(model, DT)
    assert abs(data.hg.angular[1]) > 0.5  # N·m·s: the leg does carry momentum
    assert profile.leg_momentum(q, v, 0) == pytest.approx(data.hg.angular[1], rel=1e-9)
    assert profile.leg_momentum(q, v, 1) == pytest.approx(0.0, abs=1e-12)


def test_a_learned_step_is_the_legs_share_of_the_cop_within_a_tenth(model) -> None:
    """A hip swinging ±0.4 rad over 2 s moves the CoP by ±2.8 cm. Beyond the first tenth of the
    step (where the L̇ filter starts from zero) the profile follows it within 10 % of its RMS: the
    20 ms filter's lag is 3.6° of this motion (6 %), the 7-bin smoothing attenuates it by 1 %."""
    profile = MomentumZmpProfile(model, DT)
    assert _learn(profile, model, 0.4)
    assert profile.learned.tolist() == [False, True]  # the right foot supported the step
    centres = (np.arange(BINS) + 0.5) / BINS * STEP_S
    truth = _true_offset_m(model, centres, 0.4)
    later = centres > 0.1 * STEP_S
    rms = np.sqrt(np.mean(truth[later] ** 2))
    assert 0.015 < rms < 0.03
    error = np.sqrt(np.mean((profile.profile[1][later] - truth[later]) ** 2))
    assert error < 0.10 * rms
    assert not profile.profile[0].any()


def test_each_new_step_moves_the_profile_by_the_learning_rate(model) -> None:
    profile = MomentumZmpProfile(model, DT)
    _learn(profile, model, 0.2)
    first = profile.profile[1].copy()
    _learn(profile, model, 0.4)  # the leg's momentum is linear in the hip's rate at q ≈ const
    expected = first * (1.0 - LEARNING_RATE + 2.0 * LEARNING_RATE)
    scale = np.sqrt(np.mean(expected**2))
    assert np.sqrt(np.mean((profile.profile[1] - expected) ** 2)) < 0.05 * scale


def test_the_first_and_the_last_step_are_not_learned_from(model) -> None:
    profile = MomentumZmpProfile(model, DT)
    for step in (_step(index=0), _step(index=3, last=True)):
        for k in range(round(STEP_S / DT)):
            profile.observe(*_swinging_hip(model, k * DT, 0.4), step, k * DT)
    assert not profile.observe(*_swinging_hip(model, STEP_S, 0.4), None, STEP_S)
    assert not profile.learned.any()


def test_corrections_follow_the_learned_foot_only_in_the_steps_between_first_and_last(
    model,
) -> None:
    profile = MomentumZmpProfile(model, DT)
    _learn(profile, model, 0.4)
    generator = ReferenceGenerator(GaitParameters(strides=3), DT, _SOLES, 0.86)
    steps = generator.footsteps
    t = np.arange(0.0, generator.duration_s, DT)
    correction = profile.corrections_m(t, steps)
    assert not correction[:, 1].any()
    for step in steps:
        inside = (t >= step.t_start_s) & (t < step.t_land_s)
        applied = step.index > 0 and not step.last and step.support_foot == 1
        assert bool(np.abs(correction[inside, 0]).max() > 0.01) == applied, step.index
    assert not correction[t < steps[0].t_start_s].any()


def test_the_servo_plans_for_the_offset_zmp_and_the_samples_keep_the_plans() -> None:
    """A constant 3 cm offset in the steps between first and last: the COG's cart-table ZMP
    follows p_ref - 3 cm there (within 5 mm, after the 0.5 s fade-in), while the samples'
    ZMP reference, where the CoP should be, is the plan's."""
    gait = GaitParameters(strides=3)
    plain = ReferenceGenerator(gait, DT, _SOLES, 0.86)
    shifted = ReferenceGenerator(gait, DT, _SOLES, 0.86)
    steps = shifted.footsteps

    def offset(t_s: np.ndarray, footsteps: list[Footstep]) -> np.ndarray:
        out = np.zeros((len(t_s), 2))
        for s in footsteps:
            if s.index > 0 and not s.last:
                out[(t_s >= s.t_start_s) & (t_s < s.t_land_s), 0] = 0.03
        return out

    shifted.offset_zmp(offset)
    a, b = [], []
    while not plain.finished:
        a.append(plain.step())
        b.append(shifted.step())
    zmp_ref = np.array([s.zmp_ref_m for s in b])
    assert np.array_equal(zmp_ref, np.array([s.zmp_ref_m for s in a]))
    cog = np.array([s.cog_m for s in b])
    acc = np.array([s.cog_acceleration_mps2 for s in b])
    cart_table = cog[:, 0] - 0.86 / GRAVITY_MPS2 * acc[:, 0]
    t = np.array([s.t_s for s in b])
    middle = np.zeros(len(t), dtype=bool)
    for s in steps:
        if s.index > 0 and not s.last:
            middle |= (t > s.t_start_s + 0.3 * s.duration_s) & (t < s.t_land_s - 0.3 * s.duration_s)
    assert middle.sum() > 500
    error = cart_table[middle] - (zmp_ref[middle, 0] - 0.03)
    assert np.abs(error).max() < 0.005
    moved = np.abs(cog[:, 0] - np.array([s.cog_m[0] for s in a])).max()
    assert moved > 0.01  # the COG plan did change

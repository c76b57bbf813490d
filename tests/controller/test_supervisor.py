"""The safety supervisor: its transition function, the command limits, the sensor checks, the
watchdog (injected clock), the fall alarm's geometry, and, in closed loop on the Pinocchio plant,
every fault kind, a safe stop from 20 instants of a stride, a push no body can take and nominal
walks over random valid gaits.

The closed-loop tests walk once to the instants they need and fork the process there (the plant's
contact solver cannot be copied): each child runs its fault or stop on an identical copy of the
walk, so 20 stops cost one stride plus 20 × 1.5 s.
"""

from __future__ import annotations

import itertools
import json
import os
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from controller.command_limits import POSITION_TOLERANCE_RAD, CommandLimits
from controller.fall_alarm import FallAlarm
from controller.gait import SLOW_REHABILITATION_GAIT, GaitParameters
from controller.inner_loop import SoleLimits
from controller.messages import FOOT_NAMES, JOINT_NAMES, Measurements
from controller.sensor_checks import SensorCheckLimits, SensorChecks
from controller.settings import ControllerSettings
from controller.supervisor import (
    SafetyState,
    Supervisor,
    SupervisorConfig,
    SupervisorError,
    Trigger,
    transition,
)
from controller.walking import WalkingController
from sessions.fall import FallDetector
from sessions.trial import PushSpec, TrialConfig, run_trial
from sim.body import build_body
from sim.faults import FaultInjector, FaultKind, SensorFault
from sim.pinocchio_plant import PinocchioPlant

S, T = SafetyState, Trigger
SLOW = SLOW_REHABILITATION_GAIT
BODY = build_body()
SOLES = SoleLimits(BODY.foot.length_m / 2, BODY.foot.width_m / 2)
WEIGHT_N = BODY.total_mass_kg * 9.81
SECOND_STRIDE_S = 2.0 + 0.24 + 2.0  # rest, first double stance, first stride [s]

# -- the transition function: every (state, trigger) pair ------------------------------------

STOPS = (T.ENCODER_FAULT, T.LOADCELL_FAULT, T.SENSOR_FAULT, T.WATCHDOG, T.STOP)
EXPECTED: dict[tuple[SafetyState, Trigger], SafetyState] = {}
for state in (S.NORMAL, S.DEGRADED, S.STOPPING):
    EXPECTED |= {(state, trigger): S.STOPPING for trigger in STOPS}
    EXPECTED[(state, T.STOOD_STILL)] = S.STOPPED
    EXPECTED[(state, T.RESTART)] = state
EXPECTED[(S.NORMAL, T.EMG_FAULT)] = S.DEGRADED
EXPECTED[(S.DEGRADED, T.EMG_FAULT)] = S.DEGRADED
EXPECTED[(S.STOPPING, T.EMG_FAULT)] = S.STOPPING
for state in (S.STOPPED, S.ESTOP):
    for trigger in Trigger:
        EXPECTED[(state, trigger)] = state
    EXPECTED[(state, T.RESTART)] = S.NORMAL
for state in SafetyState:
    EXPECTED[(state, T.FALL)] = EXPECTED[(state, T.ESTOP)] = S.ESTOP


@pytest.mark.parametrize(("state", "trigger"), list(itertools.product(SafetyState, Trigger)))
def test_every_transition(state: SafetyState, trigger: Trigger) -> None:
    assert transition(state, trigger) is EXPECTED[(state, trigger)]


# -- command limits ---------------------------------------------------------------------------

LIMITS = CommandLimits(BODY.model)
finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=300, deadline=None)
@given(
    torque=arrays(np.float64, 12, elements=finite_or_not),
    angle_scale=arrays(np.float64, 12, elements=st.floats(-1.5, 1.5)),
    velocity_scale=arrays(np.float64, 12, elements=st.floats(-2.0, 2.0)),
)
def test_limits_hold_for_any_demand_and_joint_state(
    torque: np.ndarray, angle_scale: np.ndarray, velocity_scale: np.ndarray
) -> None:
    limits = CommandLimits(BODY.model)
    middle = (limits.lower_rad + limits.upper_rad) / 2
    half = (limits.upper_rad - limits.lower_rad) / 2
    angle = middle + angle_scale * half
    velocity = velocity_scale * limits.velocity_rad_s
    out = limits.apply(torque, angle, velocity)
    assert np.all(np.isfinite(out))
    assert np.all(np.abs(out) <= limits.torque_nm)
    high = angle > limits.upper_rad + POSITION_TOLERANCE_RAD
    low = angle < limits.lower_rad - POSITION_TOLERANCE_RAD
    assert np.all(out[high] <= 0.0) and np.all(out[low] >= 0.0)
    fast = np.abs(velocity) > limits.velocity_rad_s
    assert np.all(out[fast] * velocity[fast] <= 0.0)
    inside = np.isfinite(torque) & ~high & ~low & ~fast & (np.abs(torque) <= limits.torque_nm)
    assert np.array_equal(out[inside], torque[inside]), "a demand within every limit passes"
    same_sign = ~np.isfinite(torque) | (out == 0.0) | (np.sign(out) == np.sign(torque))
    assert np.all(same_sign), "saturated, never wrapped"
    counts = limits.counts
    assert counts.nonfinite == int(np.count_nonzero(~np.isfinite(torque)))
    saturated = np.isfinite(torque) & (np.abs(torque) > limits.torque_nm) & (out != 0.0)
    assert counts.torque == int(np.count_nonzero(saturated))


def test_limits_count_each_kind() -> None:
    limits = CommandLimits(BODY.model)
    angle = (limits.lower_rad + limits.upper_rad) / 2
    velocity = np.zeros(12)
    torque = np.zeros(12)
    torque[0], torque[1] = np.nan, 1e4
    angle_out = angle.copy()
    angle_out[2] = limits.upper_rad[2] + 0.1
    torque[2] = 5.0
    velocity[3], torque[3] = 2 * limits.velocity_rad_s[3], 5.0
    out = limits.apply(torque, angle_out, velocity)
    assert out[0] == 0.0 and out[1] == limits.torque_nm[1] and out[2] == 0.0 and out[3] == 0.0
    assert limits.counts == type(limits.counts)(nonfinite=1, position=1, velocity=1, torque=1)


# -- sensor checks ----------------------------------------------------------------------------


def _stream(n: int, seed: int = 0) -> list[Measurements]:
    """Readings of a body standing on both feet, with sensor noise (live channels)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        force = np.array([[0.0, 0.0, WEIGHT_N / 2]] * 2) + rng.normal(size=(2, 3))
        out.append(
            Measurements(
                t_s=0.001 * k,
                joint_angle_rad=np.full(12, 0.1) + 1e-4 * rng.normal(size=12),
                joint_velocity_rad_s=2e-3 * rng.normal(size=12),
                foot_force_n=force,
                foot_torque_nm=0.1 * rng.normal(size=(2, 3)),
                foot_cop_m=np.zeros((2, 2)),
                trunk_rpy_rad=1e-3 * rng.normal(size=3),
                trunk_rate_rad_s=1e-3 * rng.normal(size=3),
                foot_position_m=np.array([[0.0, 0.14, 0.0], [0.0, -0.14, 0.0]]),
                com_position_m=np.array([0.0, 0.0, 0.9]),
                emg_torque_nm=0.05 * rng.normal(size=12),
            )
        )
    return out


def _checks() -> SensorChecks:
    limits = CommandLimits(BODY.model)
    return SensorChecks(0.001, WEIGHT_N, limits.lower_rad, limits.upper_rad, limits.velocity_rad_s)


DETECTED_AS = {
    FaultKind.EMG_DROPOUT: "emg-dropout",
    FaultKind.EMG_NAN: "emg-nan",
    FaultKind.ENCODER_NAN: "encoder-nan",
    FaultKind.ENCODER_JUMP: "encoder-jump",
    FaultKind.ENCODER_STALE: "encoder-stale",
    FaultKind.LOADCELL_STUCK: "loadcell-stuck",
    FaultKind.LOADCELL_NEGATIVE: "loadcell-negative",
}
BOUND_TICKS = {kind: 1 for kind in FaultKind} | {FaultKind.LOADCELL_STUCK: 51}


@pytest.mark.parametrize("kind", list(FaultKind))
def test_each_fault_is_found_within_its_bound_and_never_passed_on(kind: FaultKind) -> None:
    target = "foot_l" if kind.value.startswith("loadcell") else "knee_l"
    onset = 20
    readings = _stream(120)
    injector = FaultInjector([SensorFault(kind, target, readings[onset].t_s)])
    checks = _checks()
    found_at = None
    for k, meas in enumerate(readings):
        faulty = injector.corrupt(meas)
        kinds = [f.kind for f in checks.check(faulty)]
        clean = checks.sanitised(faulty, np.zeros(12))
        for name in ("joint_angle_rad", "joint_velocity_rad_s", "foot_force_n", "emg_torque_nm"):
            assert np.all(np.isfinite(getattr(clean, name))), (k, name)
        if k < onset:
            assert kinds == [], (k, kinds)
        elif DETECTED_AS[kind] in kinds and found_at is None:
            found_at = k
    assert found_at is not None
    assert found_at - onset <= BOUND_TICKS[kind]
    if kind.value.startswith("emg"):
        assert checks.emg_faulty[JOINT_NAMES.index(target)]
    elif kind.value.startswith("encoder"):
        assert checks.encoder_faulty[JOINT_NAMES.index(target)]
    else:
        assert checks.loadcell_faulty[0]


def test_a_stuck_load_cell_is_found_after_50_ms_and_reads_the_weight_less_the_other_foot() -> None:
    readings = _stream(80)
    checks = _checks()
    stuck = [
        replace(
            m,
            foot_force_n=np.vstack([readings[0].foot_force_n[0], m.foot_force_n[1]]),
            foot_torque_nm=np.vstack([readings[0].foot_torque_nm[0], m.foot_torque_nm[1]]),
        )
        for m in readings
    ]
    found = [k for k, m in enumerate(stuck) if checks.check(m)]
    assert found == [51], "found on the first reading more than 50 ms after the last change"
    clean = checks.sanitised(stuck[-1], np.zeros(12))
    other = stuck[-1].foot_force_n[1]
    assert np.array_equal(clean.foot_force_n[0], [0.0, 0.0, WEIGHT_N - other[2]])
    assert np.all(clean.foot_torque_nm[0] == 0.0) and np.all(clean.foot_cop_m[0] == 0.0)
    assert np.array_equal(clean.foot_force_n[1], other)


def test_loads_inconsistent_with_mg_are_found_after_their_duration() -> None:
    readings = [replace(m, foot_force_n=np.asarray(m.foot_force_n) * 0.2) for m in _stream(400)]
    limits = SensorCheckLimits()
    checks = _checks()
    found = [(k, f.kind) for k, m in enumerate(readings) for f in checks.check(m)]
    # The first reading counts one tick: the 251st is the first more than 0.25 s off.
    assert found == [(round(limits.loadcell_inconsistent_s / 0.001), "loadcell-inconsistent")]


def test_a_delayed_sensor_repeating_its_first_reading_is_not_stale() -> None:
    readings = _stream(5)
    checks = _checks()
    repeated = [readings[0]] * 4 + readings[1:]
    assert [f for m in repeated for f in checks.check(m)] == []


def test_a_dead_reckoned_encoder_follows_the_joint_rate_reference() -> None:
    readings = _stream(12)
    checks = _checks()
    knee = JOINT_NAMES.index("knee_l")
    rate = np.zeros(12)
    rate[knee] = 0.5
    good_angle = readings[4].joint_angle_rad[knee]
    for k, meas in enumerate(readings):
        if k >= 5:
            angle = np.array(meas.joint_angle_rad)
            angle[knee] = np.nan
            meas = replace(meas, joint_angle_rad=angle)
        checks.check(meas)
        clean = checks.sanitised(meas, rate)
    assert clean.joint_angle_rad[knee] == pytest.approx(good_angle + 7 * 0.5 * 0.001)
    assert clean.joint_velocity_rad_s[knee] == 0.5


def test_a_faulty_encoder_is_brought_to_the_angle_the_foot_position_sensor_sees() -> None:
    # The left knee keeps flexing at 0.5 rad/s after its encoder fails, while the rate reference
    # says 0: dead reckoning stays at the last good angle, the foot correction follows the knee.
    model, data = BODY.model, BODY.model.createData()
    soles = [model.getFrameId(f"{name}_sole") for name in FOOT_NAMES]
    knee = JOINT_NAMES.index("knee_l")
    limits = CommandLimits(model)
    corrected = SensorChecks(
        0.001, WEIGHT_N, limits.lower_rad, limits.upper_rad, limits.velocity_rad_s, model=model
    )
    reckoned = _checks()
    rng = np.random.default_rng(4)
    q = BODY.neutral_standing()
    rpy = pin.rpy.matrixToRpy(pin.Quaternion(q[3:7]).toRotationMatrix())
    onset, speed = 100, 0.5
    rates = []
    for k, meas in enumerate(_stream(300)):
        q[7 + knee] = BODY.neutral_standing()[7 + knee] + speed * 0.001 * max(k - onset, 0)
        pin.framesForwardKinematics(model, data, q)
        feet = np.array([data.oMf[f].translation for f in soles]) + 1e-3 * rng.normal(size=(2, 3))
        angle = q[7:] + 1e-4 * rng.normal(size=12)  # encoder noise: a live encoder is not stale
        velocity = 2e-3 * rng.normal(size=12)
        velocity[knee] += speed if k > onset else 0.0
        if k >= onset:
            angle[knee] = velocity[knee] = np.nan
        meas = replace(
            meas,
            joint_angle_rad=angle,
            joint_velocity_rad_s=velocity,
            foot_position_m=feet,
            trunk_rpy_rad=rpy,
        )
        for checks in (corrected, reckoned):
            checks.check(meas)
        clean = corrected.sanitised(meas, np.zeros(12))
        plain = reckoned.sanitised(meas, np.zeros(12))
        rates.append(clean.joint_velocity_rad_s[knee])
    truth = q[7 + knee]
    assert plain.joint_angle_rad[knee] == pytest.approx(truth - 0.1, abs=1e-3), "dead reckoning"
    # A filter of 20 ms on a ramp of 0.5 rad/s lags 0.01 rad.
    assert abs(clean.joint_angle_rad[knee] - truth) < 0.02
    assert np.mean(rates[-100:]) == pytest.approx(speed, abs=0.1)


# -- fall alarm geometry ----------------------------------------------------------------------


def test_the_fall_alarm_reads_the_capture_point_the_cog_height_and_the_tilt() -> None:
    meas = _stream(1)[0]
    alarm = FallAlarm(SOLES.half_length_m, SOLES.half_width_m)
    still = np.zeros(3)
    assert alarm.check(meas, np.array([0.0, 0.0, 0.9]), still) is None
    omega = np.sqrt(9.81 / 0.9)
    edge = SOLES.half_length_m
    slow = np.array([(edge + 0.1) * omega, 0.0, 0.0])
    fast = np.array([(edge + 0.2) * omega, 0.0, 0.0])
    assert alarm.check(meas, np.array([0.0, 0.0, 0.9]), slow) is None
    assert "capture point" in (alarm.check(meas, np.array([0.0, 0.0, 0.9]), fast) or "")
    assert "COG" in (alarm.check(meas, np.array([0.0, 0.0, 0.7]), still) or "")
    tilted = replace(meas, trunk_rpy_rad=np.array([0.0, 0.6, 0.0]))
    assert "tilted" in (alarm.check(tilted, np.array([0.0, 0.0, 0.9]), still) or "")


# -- operator commands and the watchdog, on the real controller and plant -----------------------


class SteppedClock:
    """An injected clock: each reading is `step_s` later than the previous one."""

    def __init__(self, step_s: float) -> None:
        self.t_s = 0.0
        self.step_s = step_s

    def __call__(self) -> float:
        self.t_s += self.step_s
        return self.t_s


def _supervised(
    config: SupervisorConfig | None = None, clock: Callable[[], float] = time.thread_time
):
    plant = PinocchioPlant(BODY, seed=7)
    walk = WalkingController(BODY.model, SLOW, ControllerSettings(), plant.dt_control_s, SOLES)
    supervisor = Supervisor(walk, BODY.model, plant.dt_control_s, SOLES, config, clock)
    return plant, walk, supervisor


def test_the_walk_is_planned_before_the_first_tick_from_a_finite_reading_only() -> None:
    plant, walk, supervisor = _supervised()
    meas = plant.reset()
    supervisor.prepare(replace(meas, joint_angle_rad=np.full(len(JOINT_NAMES), np.nan)))
    assert walk.references is None  # left to the first tick, whose checks replace the NaN
    supervisor.prepare(meas)
    assert walk.references is not None
    plan = walk.references
    supervisor.step(meas)
    assert walk.references is plan  # the first tick walks on that plan


def test_the_watchdog_stops_after_k_overruns_in_a_row() -> None:
    config = SupervisorConfig(compute_budget_s=0.002, overruns_in_a_row=4)
    clock = SteppedClock(0.0015)  # start and end readings 1.5 ms apart: within the budget
    plant, walk, supervisor = _supervised(config, clock)
    meas = plant.reset()
    for _ in range(10):
        meas = plant.step(supervisor.step(meas))
    assert supervisor.overruns == 0 and supervisor.state is S.NORMAL
    clock.step_s = 0.0025  # now every tick overruns
    for k in range(6):
        meas = plant.step(supervisor.step(meas))
        if k < 3:
            assert supervisor.state is S.NORMAL, k
    assert supervisor.overruns == 6
    assert supervisor.state is S.STOPPING and walk.stop_requested
    assert [e.kind for e in supervisor.events] == ["watchdog"]


def test_a_faulty_ankle_or_hip_rotation_tracks_at_a_quarter_of_the_velocity_gains() -> None:
    plant, walk, supervisor = _supervised()
    meas = plant.reset()
    for _ in range(5):
        meas = plant.step(supervisor.step(meas))
    ankle, rotation, hip = (JOINT_NAMES.index(n) for n in ("ankle_x_r", "hip_z_l", "hip_y_l"))
    angle = np.array(meas.joint_angle_rad)
    angle[[ankle, rotation, hip]] = np.nan
    meas = plant.step(supervisor.step(replace(meas, joint_angle_rad=angle)))
    assert supervisor.state is S.STOPPING
    factor = np.ones(12)
    factor[[ankle, rotation]] = 0.25  # the faulty hip pitch carries the body: it keeps its gains
    np.testing.assert_array_equal(walk.velocity_loop.derated, factor)
    # The loop's PI term on that joint is a quarter of a healthy joint's for the same error.
    loop = walk.velocity_loop
    loop.integral[:] = 0.0
    joints = tuple(range(12))
    accel = loop.acceleration(joints, np.full(12, 0.1), np.zeros(12), np.zeros(12))
    pi = accel - loop.feedforward
    assert pi[ankle] == pytest.approx(0.25 * pi[hip], rel=1e-12)


def test_the_e_stop_has_priority_and_there_is_no_restart_without_a_command() -> None:
    plant, walk, supervisor = _supervised()
    meas = plant.reset()
    with pytest.raises(SupervisorError):
        supervisor.restart(walk)
    supervisor.request_stop()
    supervisor.emergency_stop()
    for _ in range(50):
        command = supervisor.step(meas)
        assert np.all(np.abs(command.joint_torque_nm) <= LIMITS.torque_nm)
        meas = plant.step(command)
    assert supervisor.state is S.ESTOP
    assert {e.kind for e in supervisor.events} == {"estop", "stop"}
    fresh = WalkingController(BODY.model, SLOW, ControllerSettings(), plant.dt_control_s, SOLES)
    supervisor.restart(fresh)
    assert supervisor.state is S.NORMAL and supervisor.controller is fresh


# -- closed loop: fork a supervised walk at given instants --------------------------------------

Child = Callable[[PinocchioPlant, Supervisor, Measurements], dict[str, Any]]


def _fork_at(instants: list[float], child: Child, seed: int = 3) -> list[dict[str, Any]]:
    """Walk the slow gait (2 strides) under the supervisor; at each instant [s] fork a child that
    runs ``child(plant, supervisor, meas)`` on its copy and returns a JSON-able result."""
    gait = SLOW.model_copy(update={"strides": 2})
    plant = PinocchioPlant(BODY, seed=seed)
    walk = WalkingController(BODY.model, gait, ControllerSettings(), plant.dt_control_s, SOLES)
    # CPU time, as the trials: wall time on a shared machine counts the others' work.
    supervisor = Supervisor(walk, BODY.model, plant.dt_control_s, SOLES, clock=time.thread_time)
    meas = plant.reset(BODY.neutral_standing())
    pending = sorted(instants)
    running: list[tuple[int, int]] = []
    results: list[dict[str, Any]] = []

    def collect() -> None:
        pid, fd = running.pop(0)
        with os.fdopen(fd) as pipe:
            text = pipe.read()
        os.waitpid(pid, 0)
        results.append(json.loads(text) if text else {"error": "the child died"})

    k = 0
    while pending:
        if k * plant.dt_control_s >= pending[0] - 1e-9:
            pending.pop(0)
            read_fd, write_fd = os.pipe()
            pid = os.fork()
            if pid == 0:  # the child: run, report, and leave without pytest's teardown
                os.close(read_fd)
                try:
                    text = json.dumps(child(plant, supervisor, meas))
                except BaseException as exc:  # report anything, never return into pytest
                    text = json.dumps({"error": repr(exc)})
                os.write(write_fd, text.encode())
                os._exit(0)
            os.close(write_fd)
            running.append((pid, read_fd))
            if len(running) >= 2:
                collect()
        meas = plant.step(supervisor.step(meas))
        k += 1
    while running:
        collect()
    return results


def _run(
    plant: PinocchioPlant, supervisor: Supervisor, meas: Measurements, seconds: float
) -> dict[str, Any]:
    """Run on for ``seconds``; what a test needs to know about it."""
    t0 = meas.t_s
    detector = FallDetector(BODY, float(BODY.neutral_standing()[2]))
    out: dict[str, Any] = {"t0_s": t0, "fell": None, "nonfinite": 0, "over_limit": 0}
    for _ in range(round(seconds / plant.dt_control_s)):
        command = supervisor.step(meas)
        torque = np.asarray(command.joint_torque_nm)
        out["nonfinite"] += int(np.count_nonzero(~np.isfinite(torque)))
        out["over_limit"] += int(np.count_nonzero(np.abs(torque) > LIMITS.torque_nm))
        state = plant.true_state()
        fall = detector.check(state)
        if fall is not None:
            out["fell"] = fall.reason
            break
        if supervisor.events and "first_response" not in out:
            out["first_response"] = supervisor.state.value
        if supervisor.state is S.STOPPED and "stopped_after_s" not in out:
            out["stopped_after_s"] = meas.t_s - t0
            out["loads_n"] = state.foot_force_world_n[:, 2].tolist()
        meas = plant.step(command)
    state = plant.true_state()
    out["final_state"] = supervisor.state.value
    out["events"] = [[e.t_s, e.kind] for e in supervisor.events]
    out["sole_height_max_m"] = float(state.sole_position_m[:, 2].max())
    out["joint_speed_max_rad_s"] = float(np.abs(state.v[6:]).max())
    q = state.q[7:]
    margin = np.maximum(LIMITS.lower_rad - q, q - LIMITS.upper_rad)
    out["beyond_position_limit_rad"] = float(max(margin.max(), 0.0))
    return out


STOP_INSTANTS = [SECOND_STRIDE_S + 0.1 * i for i in range(20)]  # phase-uniform over a stride


@pytest.fixture(scope="module")
def stops() -> list[dict[str, Any]]:
    def child(plant: PinocchioPlant, supervisor: Supervisor, meas: Measurements):
        supervisor.request_stop()
        return _run(plant, supervisor, meas, 2.0)

    return _fork_at(STOP_INSTANTS, child)


def test_a_safe_stop_from_any_phase_keeps_every_limit_and_does_not_fall_within_2_s(
    stops: list[dict[str, Any]],
) -> None:
    assert len(stops) == 20
    for stop in stops:
        assert "error" not in stop, stop
        assert stop["fell"] is None, stop
        assert stop["nonfinite"] == 0 and stop["over_limit"] == 0, stop
        assert stop["beyond_position_limit_rad"] <= POSITION_TOLERANCE_RAD, stop
        assert [kind for _, kind in stop["events"]][:1] == ["stop"], stop


def test_a_safe_stop_from_any_phase_ends_on_both_feet_without_a_fall_alarm(
    stops: list[dict[str, Any]],
) -> None:
    for stop in stops:
        # Both feet down: each sole centre within 1 cm of the ground (a foot resting 2 degrees
        # off flat on its heel or toe has its centre 5 mm up).
        assert stop["sole_height_max_m"] < 0.01, stop
        assert "fall" not in [kind for _, kind in stop["events"]], stop


def test_a_safe_stop_from_any_phase_is_at_rest_within_1_5_s(stops: list[dict[str, Any]]) -> None:
    late = [s["t0_s"] for s in stops if s.get("stopped_after_s", np.inf) > 1.5]
    assert late == []


def test_a_stop_late_in_a_swing_does_not_rock_from_foot_to_foot(tmp_path: Path) -> None:
    """A campaign trial (seed 11, trial 62) whose stop, at full velocity gains along the COG,
    rocked the whole weight from one sole's outer edge to the other's every 0.3-0.4 s and fell
    2.3 s later (fall alarm at 7.90 s)."""
    gait = SLOW.model_copy(update={"strides": 2})
    config = TrialConfig(scenario="walk", gait=gait, seed=697504078, stop_at_s=5.578)
    m = run_trial(config, tmp_path).metrics
    assert not m["fell"] and m["final_state"] == "stopped", m["safety_events"]
    stopped = next(e["t_s"] for e in m["safety_events"] if e["kind"] == "stopped")
    assert stopped - 5.578 <= 1.5


def test_a_stop_in_mid_swing_of_the_patents_gait_completes_the_step_and_ends_standing(
    tmp_path: Path,
) -> None:
    """Requested 0.39 s into the first single stance (2 strides, seed 0). Stopped at once it fell
    at 6.34 s: the left foot was put down 0.33 m ahead, carried nothing and slid, and the COG
    drifted sideways off the right sole. With the step completed it is at rest 1.53 s after the
    request (measured)."""
    config = TrialConfig(scenario="walk", gait=GaitParameters(strides=2), stop_at_s=4.37)
    m = run_trial(config, tmp_path).metrics
    assert not m["fell"] and m["final_state"] == "stopped", m["safety_events"]
    stopped = next(e["t_s"] for e in m["safety_events"] if e["kind"] == "stopped")
    assert stopped - 4.37 <= 2.0


def test_a_stop_late_in_a_double_stance_of_the_patents_gait_waits_for_the_lift_off(
    tmp_path: Path,
) -> None:
    """Requested 0.11 s into the second double stance (2 strides, seed 0), when the rear foot
    already rolls on its toe. Stopped at once it fell at 6.76 s: the COG, sent to rest over the
    front sole, left the rear leg 0.47 m behind it and sank 5 cm in a lunge. From the lift-off
    it is at rest 1.75 s after the request (measured)."""
    config = TrialConfig(scenario="walk", gait=GaitParameters(strides=2), stop_at_s=4.82)
    m = run_trial(config, tmp_path).metrics
    assert not m["fell"] and m["final_state"] == "stopped", m["safety_events"]
    stopped = next(e["t_s"] for e in m["safety_events"] if e["kind"] == "stopped")
    assert stopped - 4.82 <= 2.0


FAULT_TARGETS = {
    FaultKind.EMG_DROPOUT: "knee_r",
    FaultKind.EMG_NAN: "hip_y_l",
    FaultKind.ENCODER_NAN: "knee_l",
    FaultKind.ENCODER_JUMP: "hip_x_r",
    FaultKind.ENCODER_STALE: "ankle_y_l",
    FaultKind.LOADCELL_STUCK: "foot_l",
    FaultKind.LOADCELL_NEGATIVE: "foot_r",
}
FAULT_AT_S = SECOND_STRIDE_S + 0.4  # mid single stance on the right foot, the left swinging
RESPONSE = {"emg": "degraded", "encoder": "stopping", "loadcell": "stopping"}


@pytest.fixture(scope="module")
def faulted() -> dict[str, dict[str, Any]]:
    results = {}
    for kind, target in FAULT_TARGETS.items():

        def child(plant: PinocchioPlant, supervisor: Supervisor, meas: Measurements, kind=kind):
            fault = SensorFault(kind, FAULT_TARGETS[kind], meas.t_s + plant.dt_control_s)
            plant.sensors.injector = FaultInjector([fault])
            return _run(plant, supervisor, meas, 2.0) | {"fault_s": fault.t_s}

        results[kind.value] = _fork_at([FAULT_AT_S], child)[0] | {"target": target}
    return results


@pytest.mark.parametrize("kind", list(FaultKind))
def test_each_fault_kind_is_detected_in_closed_loop_within_its_bound_and_answered(
    kind: FaultKind, faulted: dict[str, dict[str, Any]]
) -> None:
    run = faulted[kind.value]
    assert "error" not in run, run
    assert run["nonfinite"] == 0 and run["over_limit"] == 0, run
    first = next((t for t, k in run["events"] if k == DETECTED_AS[kind]), None)
    assert first is not None, run
    assert first - run["fault_s"] <= BOUND_TICKS[kind] * 0.001 + 1e-9, run
    sensor = kind.value.split("-")[0]
    assert run["events"][0][1] == DETECTED_AS[kind], "nothing else raised first"
    assert run["first_response"] == RESPONSE[sensor], run


@pytest.mark.parametrize("kind", list(FaultKind))
def test_no_fall_and_no_fall_alarm_within_2_s_of_a_fault(
    kind: FaultKind, faulted: dict[str, dict[str, Any]]
) -> None:
    run = faulted[kind.value]
    assert run["fell"] is None, run
    assert "fall" not in [k for _, k in run["events"]], run


# -- the fall alarm in closed loop --------------------------------------------------------------


def test_the_fall_alarm_fires_on_a_push_far_above_the_capture_point_bound(tmp_path: Path) -> None:
    # 120 N·s to the right in single stance on the right foot, outwards: the capture-point bound
    # m·ω·d of the standing body is about 75 N·s sideways (sessions.robustness).
    push = PushSpec(t_s=2.6, force_n=[0.0, -400.0, 0.0], duration_s=0.3)
    config = TrialConfig(scenario="walk", gait=SLOW, seed=2, pushes=[push])
    m = run_trial(config, tmp_path).metrics
    assert m["fell"], "a push no body can take"
    alarms = [e["t_s"] for e in m["safety_events"] if e["kind"] == "fall"]
    assert alarms and 2.6 < alarms[0] < m["fall_time_s"], "announced before the body hit"
    assert m["final_state"] == "estop" and m["nonfinite_commands"] == 0


walking_gaits = st.builds(
    GaitParameters,
    t_step_s=st.floats(0.9, 1.1),
    td_s=st.floats(0.1, 0.12),
    foot_distance_m=st.floats(0.26, 0.30),
    step_length_m=st.floats(0.0, 0.3),
    swing_height_m=st.floats(0.04, 0.06),
    strides=st.just(1),
)


@settings(max_examples=2, deadline=None, derandomize=True)
@given(gait=walking_gaits, seed=st.integers(0, 1000))
def test_no_fall_alarm_on_nominal_walks_over_random_valid_gaits(
    gait: GaitParameters, seed: int, tmp_path_factory: pytest.TempPathFactory
) -> None:
    out = tmp_path_factory.mktemp("nominal")
    m = run_trial(TrialConfig(scenario="walk", gait=gait, seed=seed), out).metrics
    alarms = [e for e in m["safety_events"] if e["kind"] == "fall"]
    assert m["fell"] or not alarms, (gait, alarms)
    assert m["nonfinite_commands"] == 0
    assert m["capture_point_outside_max_m"] < SupervisorConfig().fall.capture_margin_m

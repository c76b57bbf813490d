"""run_trial on the walk scenario: the real walking controller on the Pinocchio plant.

One slow walk (step 0.3 m, A 0.28 m, T_step 0.9 s, 2 strides) is run once for the module and
checked in detail; other walks check one acceptance point each (the knee rows at λ = 0, a
patient heavier than the model; the patent's gait and the corners of the parameter space are in
`test_walk_acceptance`); the shortest tests run the walk's first 2.6 s (rest, first double
stance, first lift-off) for determinism, and a push far beyond what a body can take for the
fall.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from controller.gait import GaitParameters
from controller.messages import JOINT_NAMES
from controller.settings import ControllerSettings
from controller.stance import Stance
from controller.walking import STANCE_CODES
from sessions.clinical_kinematics import N_BASE_Q, SWING_FOOT_OF_CODE
from sessions.recording import Recording, load_recording
from sessions.trial import FALL_WATCH_S, SETTLE_S, PushSpec, TrialConfig, TrialResult, run_trial
from sim.body import build_body

SLOW = GaitParameters(step_length_m=0.3, foot_distance_m=0.28, t_step_s=0.9, strides=2)
FIRST_LIFT_OFF_S = 2.18  # initial rest 2 s + double stance 2 td
ISSUE_4_METRICS = (
    "fell",
    "fall_time_s",
    "strides_completed",
    "duration_s",
    "mean_speed_mps",
    "cadence_steps_per_min",
    "step_length_mean_m",
    "step_width_mean_m",
    "double_support_fraction",
    "cog_tracking_rms_m",
    "zmp_tracking_rms_m",
    "min_capture_point_margin_m",
    "cog_height_rms_error_m",
    "knee_max_angle_deg",
    "knee_peak_flexion_deg",
    "swing_foot_clearance_max_m",
    "foot_slip_max_m",
    "load_transfer_rms_error_n",
    "peak_torque_nm",
    "torque_limit_violations",
    "control_tick_us_median",
    "real_time_factor",
)


@pytest.fixture(scope="module")
def slow_walk(tmp_path_factory: pytest.TempPathFactory) -> tuple[TrialResult, Recording]:
    out = tmp_path_factory.mktemp("slow-walk")
    result = run_trial(TrialConfig(scenario="walk", gait=SLOW, seed=1), out)
    return result, load_recording(result.recording_path)


def _swing_clearance_m(recording: Recording) -> float:
    """Highest lowest sole corner of the swinging foot, from the joint angles (kinematics)."""
    body = build_body()
    data = body.model.createData()
    ankles = [body.model.getJointId(f"ankle_x_{side}") for side in "lr"]
    stance = np.rint(recording["stance"]).astype(int)
    highest = -np.inf
    for k in np.flatnonzero(np.isin(stance, list(SWING_FOOT_OF_CODE))):
        pin.forwardKinematics(body.model, data, recording["q"][k])
        foot = data.oMi[ankles[SWING_FOOT_OF_CODE[stance[k]]]]
        corners = foot.rotation @ body.foot.corners_m.T + foot.translation[:, None]
        highest = max(highest, float(corners[2].min()))
    return highest


def _touchdown_ticks(stance: np.ndarray) -> list[int]:
    codes = np.rint(stance).astype(int)
    return [
        k + 1
        for k in range(len(codes) - 1)
        if codes[k] in SWING_FOOT_OF_CODE and codes[k + 1] not in SWING_FOOT_OF_CODE
    ]


def test_a_slow_walk_completes_with_the_programmed_gait(
    slow_walk: tuple[TrialResult, Recording],
) -> None:
    result, recording = slow_walk
    m = result.metrics
    assert not m["fell"], m["fall_reason"]
    assert m["strides_completed"] == SLOW.strides
    # Over strides 1-2 the plan's own COG averages 0.329 m/s (1.3 % below step / T_step: the
    # start and stop are near); 10 % leaves room for the COG tracking error of a 2-stride walk.
    assert m["mean_speed_mps"] == pytest.approx(SLOW.speed_mps, rel=0.10)
    # Footprints within 3 cm of the plan; touchdowns within the state machine's 80 ms timeout.
    assert m["step_length_mean_m"] == pytest.approx(SLOW.step_length_m, abs=0.03)
    assert m["step_width_mean_m"] == pytest.approx(SLOW.foot_distance_m, abs=0.03)
    assert m["cadence_steps_per_min"] == pytest.approx(SLOW.cadence_steps_per_min, rel=0.05)
    assert m["knee_max_angle_deg"] <= 1.0
    assert m["foot_slip_max_m"] <= 0.01
    # It ended standing, and stopped SETTLE_S after the controller said so.
    stance = np.rint(recording["stance"]).astype(int)
    standing = np.flatnonzero(stance == STANCE_CODES[Stance.STANDING])
    assert standing.size and standing[-1] == recording.ticks - 1
    settled_s = recording["t_s"][-1] - recording["t_s"][standing[0]]
    assert settled_s == pytest.approx(SETTLE_S, abs=1.5 * recording.control_dt_s)


def test_the_walk_is_planned_before_the_first_tick(
    slow_walk: tuple[TrialResult, Recording],
) -> None:
    """The plan (1-2.5 s with the planned angular momentum) is made in `prepare`, outside the
    ticks: made in the first tick, the compute watchdog counted it as an overrun."""
    assert slow_walk[0].metrics["watchdog_overruns"] == 0


def _lift_off_ticks(stance: np.ndarray) -> list[tuple[int, int]]:
    """(tick, lifting foot) of every lift-off from a double stance between steps."""
    codes = np.rint(stance).astype(int)
    double = STANCE_CODES[Stance.DOUBLE]
    return [
        (k + 1, SWING_FOOT_OF_CODE[codes[k + 1]])
        for k in range(len(codes) - 1)
        if codes[k] == double and codes[k + 1] in SWING_FOOT_OF_CODE
    ]


def test_the_rear_foot_rolls_onto_its_toe_before_it_lifts_off(
    slow_walk: tuple[TrialResult, Recording],
) -> None:
    """Toe-off: the rear ankle nears its dorsiflexion limit late in each double stance, so the
    heel rises before lift-off instead of the ankle riding on its end stop. Measured: the stance
    foot then carries at most 1.4 body weights in the first 150 ms of single stance (1.7 with
    both soles kept flat)."""
    _, recording = slow_walk
    lift_offs = _lift_off_ticks(recording["stance"])
    assert len(lift_offs) >= 4
    weight_n = build_body().total_mass_kg * 9.81
    for tick, foot in lift_offs:
        assert recording["sole_rpy_rad"][tick, foot, 1] > 0.004  # heel up [rad]
        stance_load = recording["foot_force_world_n"][tick : tick + 150, 1 - foot, 2]
        assert stance_load.max() < 1.45 * weight_n


def test_a_slow_walk_stays_within_the_actuator_torque_limits(
    slow_walk: tuple[TrialResult, Recording],
) -> None:
    # The safety supervisor (issue 6) saturates every command at the actuator limits; the metric
    # counts the ticks where the walking controller demanded more.
    assert slow_walk[0].metrics["torque_limit_violations"] == 0


def test_walk_metrics_are_what_its_recording_says(
    slow_walk: tuple[TrialResult, Recording],
) -> None:
    result, recording = slow_walk
    m = result.metrics
    assert set(ISSUE_4_METRICS) <= set(m)
    assert json.loads((result.recording_path.parent / "metrics.json").read_text()) == m
    assert m["duration_s"] == pytest.approx(recording.ticks * recording.control_dt_s)
    assert m["fell"] == (m["fall_time_s"] is not None)
    ticks = _touchdown_ticks(recording["stance"])
    assert m["steps_completed"] == len(ticks) >= 3, "the walk must get to its third step"
    assert m["strides_completed"] == (len(ticks) - 1) // 2
    first, _, last = m["steady_strides"].partition("-")
    steps = range(2 * int(first) - 1, 2 * int(last or first) + 1)
    soles, com, t = recording["sole_position_m"], recording["com_true_m"], recording["t_s"]
    lengths, widths = [], []
    for step in steps:
        k = ticks[step]
        landing = step % 2  # step 0 swings the left foot, the feet alternate
        lengths.append(soles[k, landing, 0] - soles[k, 1 - landing, 0])
        widths.append(soles[k, 0, 1] - soles[k, 1, 1])
    assert m["step_length_mean_m"] == pytest.approx(np.mean(lengths))
    assert m["step_width_mean_m"] == pytest.approx(np.mean(widths))
    start, stop = ticks[steps[0] - 1], ticks[steps[-1]]
    speed = (com[stop, 0] - com[start, 0]) / (t[stop] - t[start])
    assert m["mean_speed_mps"] == pytest.approx(speed)
    assert m["cadence_steps_per_min"] == pytest.approx(60.0 * len(steps) / (t[stop] - t[start]))
    knees = recording["q"][:, [N_BASE_Q + JOINT_NAMES.index(f"knee_{s}") for s in "lr"]]
    assert m["knee_max_angle_deg"] == pytest.approx(-np.degrees(knees.min()))
    assert m["knee_peak_flexion_deg"] == pytest.approx(np.degrees(knees.max()))
    knee_limit_deg = np.degrees(
        build_body().model.upperPositionLimit[N_BASE_Q + JOINT_NAMES.index("knee_l")]
    )
    assert 10.0 < m["knee_peak_flexion_deg"] <= knee_limit_deg + 0.1  # a swing knee flexes
    torque = recording["joint_torque_nm"]
    for j, name in enumerate(JOINT_NAMES):
        assert m["peak_torque_nm"][name] == pytest.approx(np.abs(torque[:, j]).max())
    limit = build_body().model.effortLimit[6:]
    over = np.any(np.abs(recording["demanded_torque_nm"]) > limit, axis=1)
    assert np.all(np.abs(recording["command_torque_nm"]) <= limit + 1e-9)  # saturated
    assert m["torque_limit_violations"] == int(over.sum())
    assert m["foot_slip_max_m"] == pytest.approx(recording["slip_m"].max())
    assert m["swing_foot_clearance_max_m"] == pytest.approx(_swing_clearance_m(recording))
    cog_error = com[:, :2] - recording["cog_ref_m"][:, :2]
    assert m["cog_tracking_rms_m"] == pytest.approx(np.sqrt(np.mean(np.sum(cog_error**2, 1))))
    assert m["cog_height_rms_error_m"] == pytest.approx(
        np.sqrt(np.mean((com[:, 2] - recording["cog_ref_m"][:, 2]) ** 2))
    )
    vertical = recording["foot_force_world_n"][:, :, 2]
    loaded = vertical.sum(axis=1) > 1.0
    cop = recording["cop_world_m"][loaded, :, :2]
    zmp = (vertical[loaded, :, None] * cop).sum(axis=1) / vertical[loaded].sum(axis=1)[:, None]
    zmp_error = np.linalg.norm(zmp - recording["zmp_ref_m"][loaded], axis=1)
    assert m["zmp_tracking_rms_m"] == pytest.approx(np.sqrt(np.mean(zmp_error**2)))
    transfer = np.rint(recording["stance"]) == STANCE_CODES[Stance.DOUBLE]
    share = recording["load_share_ref"][transfer, 0]
    error = vertical[transfer, 0] - share * vertical[transfer].sum(axis=1)
    assert m["load_transfer_rms_error_n"] == pytest.approx(np.sqrt(np.mean(error**2)))


def test_the_knee_rows_keep_the_inverse_kinematics_regular_at_straight_knees(
    slow_walk: tuple[TrialResult, Recording], tmp_path: Path
) -> None:
    """The extended Jacobian earns its place ([0068]-[0076]): over the λ = 0.2 walk the plain
    Jacobian goes singular whenever a knee straightens, the extended one stays bounded; with
    λ = 0 the controller inverts the plain one and the walk falls."""
    recording = slow_walk[1]
    assert recording["jacobian_condition_plain"].max() > 1e6
    assert recording["jacobian_condition_extended"].max() < 1e3
    plain = TrialConfig(
        scenario="walk", gait=SLOW, seed=1, controller=ControllerSettings(knee_weight=0.0)
    )
    result = run_trial(plain, tmp_path)
    assert result.metrics["fell"]
    without_rows = load_recording(result.recording_path)["jacobian_condition_extended"]
    assert without_rows.max() > 1e6


def test_a_patient_heavier_than_the_controller_model_still_walks(tmp_path: Path) -> None:
    """The plant's human segments 10 % heavier; the controller keeps its nominal model."""
    result = run_trial(TrialConfig(scenario="walk", gait=SLOW, plant_mass_scale=1.1), tmp_path)
    m = result.metrics
    assert not m["fell"], m["fall_reason"]
    assert m["strides_completed"] == SLOW.strides
    assert m["cog_tracking_rms_m"] <= 0.02


def _short_walk(out: Path, seed: int, duration_s: float) -> Recording:
    config = TrialConfig(scenario="walk", gait=SLOW, seed=seed, duration_s=duration_s)
    return load_recording(run_trial(config, out).recording_path)


def test_same_seed_same_recording_and_a_duration_bounds_the_walk(tmp_path: Path) -> None:
    first = _short_walk(tmp_path / "a", 5, 2.6)
    second = _short_walk(tmp_path / "b", 5, 2.6)
    assert first.ticks == second.ticks == 2600
    assert first.channels.keys() == second.channels.keys()
    for name, values in first.channels.items():
        assert np.array_equal(values, second[name], equal_nan=True), name
    swinging = np.rint(first["stance"][-1]) == STANCE_CODES[Stance.SINGLE_RIGHT]
    assert swinging, "2.6 s reaches the first single stance (left foot lifted)"
    other = _short_walk(tmp_path / "c", 6, 0.2)
    assert not np.array_equal(other["meas_joint_angle_rad"], first["meas_joint_angle_rad"][:200])


def test_a_push_no_body_can_take_ends_the_walk_in_a_fall(tmp_path: Path) -> None:
    # 120 N·s to the right, outwards from the right foot the body stands on at 2.5 s.
    push = PushSpec(t_s=2.5, force_n=[0.0, -400.0, 0.0], duration_s=0.3)
    config = TrialConfig(scenario="walk", gait=SLOW, seed=2, pushes=[push])
    result = run_trial(config, tmp_path)
    m: dict[str, Any] = result.metrics
    assert result.fell and m["fell"] is True
    assert 2.5 < m["fall_time_s"] < 4.5, m["fall_reason"]
    recording = load_recording(result.recording_path)
    dt = recording.control_dt_s
    assert recording["t_s"][-1] == pytest.approx(m["fall_time_s"])
    assert recording.ticks == round(m["fall_time_s"] / dt) + 1
    assert m["duration_s"] == pytest.approx(recording.ticks * dt)
    assert set(ISSUE_4_METRICS) <= set(m)
    lateral = recording["com_velocity_true_mps"][round(2.8 / dt), 1]
    assert lateral < -0.5  # the push moved the body to the right [m/s]
    assert json.loads((tmp_path / "metrics.json").read_text()) == m


def test_a_walk_cut_short_while_falling_runs_on_until_the_body_lands(tmp_path: Path) -> None:
    """The same push, the walk given 2.9 s: the fall alarm fires before its end, so the trial
    runs on (up to `FALL_WATCH_S`) and says it fell, not that a walk ended standing."""
    push = PushSpec(t_s=2.5, force_n=[0.0, -400.0, 0.0], duration_s=0.3)
    config = TrialConfig(scenario="walk", gait=SLOW, seed=2, pushes=[push], duration_s=2.9)
    m: dict[str, Any] = run_trial(config, tmp_path).metrics
    alarms = [e["t_s"] for e in m["safety_events"] if e["kind"] == "fall"]
    assert alarms and alarms[0] < 2.9
    assert m["fell"] is True
    assert 2.9 < m["fall_time_s"] < 2.9 + FALL_WATCH_S

"""Issue 4's acceptance walks: the patent's experiment and the corners of the parameter space.

Each is one closed-loop trial (seed 0) judged by its metrics. What does not walk yet is a
strict xfail with what was measured, so it fails the suite the day it starts to walk.
"""

from __future__ import annotations

from itertools import product
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.gait import GaitParameters
from controller.references import INITIAL_REST_S
from controller.stance import Stance
from controller.walking import STANCE_CODES
from sessions.perturbations import MismatchSpec
from sessions.trial import TrialConfig, run_trial

pytestmark = pytest.mark.slow

DEFAULTS = TrialConfig()
BODY_WEIGHT_N = (DEFAULTS.patient_mass_kg + DEFAULTS.exo_mass_kg) * 9.81  # patient + exoskeleton


@pytest.fixture(scope="module")
def patents_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    """T_step 0.9 s, td 0.09 s, A 0.34 m, step 0.5 m, λ 0.2, 10 strides (the defaults): metrics
    and the folder holding its recording."""
    out = tmp_path_factory.mktemp("patents-experiment")
    return run_trial(TrialConfig(scenario="walk", gait=GaitParameters()), out).metrics, out


@pytest.fixture(scope="module")
def patents_experiment(patents_run: tuple[dict[str, Any], Path]) -> dict[str, Any]:
    return patents_run[0]


def test_the_patents_experiment_walks_ten_strides_start_to_stop(
    patents_experiment: dict[str, Any],
) -> None:
    m, gait = patents_experiment, GaitParameters()
    assert not m["fell"], f"fell at {m['fall_time_s']} s: {m['fall_reason']}"
    assert m["strides_completed"] == 10
    assert m["mean_speed_mps"] == pytest.approx(gait.step_length_m / gait.t_step_s, rel=0.05)
    assert m["cog_tracking_rms_m"] <= 0.02
    assert m["knee_max_angle_deg"] <= 1.0
    assert m["foot_slip_max_m"] <= 0.01
    assert m["torque_limit_violations"] == 0


@pytest.mark.xfail(
    strict=True,
    reason="issue 4 open: the measured load share of the patent's experiment is 415 N RMS from "
    "α(t) (seed 0; 398-449 N at seeds 1-4): each 0.18 s double stance rocks the total load "
    "between 0.2 and 2.3 body weights (README)",
)
def test_the_patents_experiment_transfers_the_load_along_alpha(
    patents_experiment: dict[str, Any],
) -> None:
    assert patents_experiment["load_transfer_rms_error_n"] <= 0.15 * BODY_WEIGHT_N


def test_the_patents_experiment_keeps_the_stance_cop_off_the_sole_edges(
    patents_run: tuple[dict[str, Any], Path],
) -> None:
    """In single stance, strides 2-9: the stance sole's CoP lies more than 10 cm fore or aft of
    the sole centre (the usable sole ends at ±10.8 cm) on under 10 % of the ticks: 34 % before
    the planned angular momentum entered the COG plan (`controller.momentum_plan`), 3-5 % with
    it (seeds 0-4)."""
    recording = np.load(patents_run[1] / "recording.npz")
    t, stance = recording["t_s"], np.rint(recording["stance"]).astype(int)
    steady = (t > 8.0) & (t < 18.0)
    offsets = [
        recording["cop_world_m"][steady & (stance == STANCE_CODES[state]), foot, 0]
        - recording["sole_position_m"][steady & (stance == STANCE_CODES[state]), foot, 0]
        for state, foot in ((Stance.SINGLE_LEFT, 0), (Stance.SINGLE_RIGHT, 1))
    ]
    offset = np.abs(np.concatenate(offsets))
    assert len(offset) > 5000
    assert np.mean(offset > 0.10) < 0.10


def test_the_patents_experiment_crouches_to_its_walking_height_before_the_first_step(
    patents_run: tuple[dict[str, Any], Path],
) -> None:
    """The reference descends from standing to c_z over the initial rest while the knee nominal
    bends the knees (a straight knee's COG height row is singular): the first step starts within
    5 mm of c_z, where it started 24.5 mm above it, and the whole walk's COG height error is 9.4
    mm RMS (measured, seed 0)."""
    recording = np.load(patents_run[1] / "recording.npz")
    start = int(np.searchsorted(recording["t_s"], INITIAL_REST_S))
    error = recording["com_true_m"][:, 2] - recording["cog_ref_m"][:, 2]
    assert abs(error[start]) < 0.005
    assert patents_run[0]["cog_height_rms_error_m"] < 0.012


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_the_patents_experiment_meets_its_bounds_at_other_seeds(seed: int, tmp_path: Path) -> None:
    """The sensor noise and the plant's random draws of seeds 1-4: COG RMS 11.3, 8.7, 8.7, 12.5
    mm and slip 4.9, 2.9, 2.8, 4.9 mm (measured); up to 20.2 mm and 23.9 mm before the planned
    angular momentum."""
    m = run_trial(TrialConfig(scenario="walk", gait=GaitParameters(), seed=seed), tmp_path).metrics
    assert not m["fell"], f"fell at {m['fall_time_s']} s: {m['fall_reason']}"
    assert m["strides_completed"] == 10
    assert m["cog_tracking_rms_m"] <= 0.02
    assert m["foot_slip_max_m"] <= 0.01
    assert m["torque_limit_violations"] == 0


def test_the_patents_gait_walks_with_a_patient_heavier_than_the_model(tmp_path: Path) -> None:
    """The plant's human segments 10 % heavier than the controller's model, 3 strides."""
    config = TrialConfig(scenario="walk", gait=GaitParameters(strides=3), plant_mass_scale=1.1)
    m = run_trial(config, tmp_path).metrics
    assert not m["fell"], f"fell at {m['fall_time_s']} s: {m['fall_reason']}"
    assert m["strides_completed"] == 3
    assert m["cog_tracking_rms_m"] <= 0.02


def test_the_patents_gait_walks_with_every_sensor_five_ms_late(tmp_path: Path) -> None:
    """Encoders, load cells and the rest read 5 ms late (the campaign's largest delay), 2
    strides. It fell at 6.3 s while the dependent joints were damped at 60 N·m·s/rad each: the
    unloading rear foot's ankle_x then swung between its torque limits at 40 Hz
    (`controller.inner_loop.dependent_damping`); now COG RMS 11.8 mm, slip 3.2 mm (measured)."""
    config = TrialConfig(
        scenario="walk",
        gait=GaitParameters(strides=2),
        mismatch=MismatchSpec(sensor_delay_s=0.005),
    )
    m = run_trial(config, tmp_path).metrics
    assert not m["fell"], f"fell at {m['fall_time_s']} s: {m['fall_reason']}"
    assert m["strides_completed"] == 2
    assert m["cog_tracking_rms_m"] <= 0.02
    assert m["foot_slip_max_m"] <= 0.01


# The corners of T_step 0.7-1.4 s, step 0.2-0.55 m, A 0.22-0.40 m, h_z 0.04-0.10 m that fall,
# with what was measured (fall time, strides completed of 2; 2026-12-25).
FALLS = {
    (0.7, 0.55, 0.22, 0.04): "falls at 4.3 s (0 strides)",
    (0.7, 0.55, 0.22, 0.10): "falls at 4.1 s (0 strides)",
    (0.7, 0.55, 0.40, 0.04): "falls at 4.4 s (0 strides)",
    (0.7, 0.55, 0.40, 0.10): "falls at 4.2 s (0 strides)",
    (1.4, 0.55, 0.22, 0.04): "falls at 4.6 s (0 strides)",
    (1.4, 0.55, 0.22, 0.10): "falls at 4.6 s (0 strides)",
    (1.4, 0.55, 0.40, 0.04): "falls at 4.4 s (0 strides)",
    (1.4, 0.55, 0.40, 0.10): "falls at 4.4 s (0 strides)",
}
CORNERS = [
    pytest.param(
        corner,
        id="T{}-step{}-A{}-hz{}".format(*corner),
        marks=[pytest.mark.xfail(strict=True, reason=f"issue 4 open: {FALLS[corner]}")]
        if corner in FALLS
        else [],
    )
    for corner in product((0.7, 1.4), (0.20, 0.55), (0.22, 0.40), (0.04, 0.10))
]


@pytest.mark.parametrize("corner", CORNERS)
def test_it_walks_two_strides_at_each_corner_of_the_parameter_space(
    corner: tuple[float, float, float, float], tmp_path: Path
) -> None:
    """td = min(0.12 s, 0.12·T_step); 2 strides, start to stop, at the programmed gait. T_step
    0.7 s on feet 0.40 m apart carries the largest lateral sway: it fell with the single-stance
    ZMP reference on the sole centre."""
    t_step, step, width, swing_height = corner
    gait = GaitParameters(
        t_step_s=t_step,
        td_s=min(0.12, 0.12 * t_step),
        step_length_m=step,
        foot_distance_m=width,
        swing_height_m=swing_height,
        strides=2,
    )
    m = run_trial(TrialConfig(scenario="walk", gait=gait), tmp_path).metrics
    assert not m["fell"], f"fell at {m['fall_time_s']} s: {m['fall_reason']}"
    assert m["strides_completed"] == 2
    assert m["mean_speed_mps"] == pytest.approx(gait.speed_mps, rel=0.10)
    assert m["step_width_mean_m"] == pytest.approx(width, abs=0.03)

"""One trial: a scenario run in closed loop on the plant, written to a folder.

``run_trial(config, out_dir)`` builds the patient + exoskeleton body, the Pinocchio plant (its
human segments scaled by ``plant_mass_scale``; the controller keeps the nominal model), the
scenario's controller, runs the loop (`sessions.loop`) and writes ``out_dir/recording.npz`` and
``out_dir/metrics.json`` (SI units). Scenarios are registered in `SCENARIOS` by name:

- ``stand``: quiet standing under the posture controller for ``duration_s`` (default 5 s);
- ``walk``: the patent's walking controller (`controller.walking`) from even standing through
  ``gait.strides`` strides back to even standing. It lasts the planned walk plus
  `WALK_MARGIN_S` (``duration_s``, when given, cuts it shorter) and stops `SETTLE_S` after the
  controller reports the walk finished; once the supervisor's fall alarm has fired it runs up to
  `FALL_WATCH_S` past that end, so that a body still falling at the end lands in the recording
  and the metrics say it fell. Its metrics add the gait metrics of
  `sessions.gait_metrics` to the plant's. The walking controller runs under the safety
  supervisor (`controller.supervisor`): ``stop_at_s`` schedules a safe stop, ``faults`` corrupt
  the sensors (`sessions.perturbations`), and the metrics add ``safety_events``,
  ``final_state``, ``nonfinite_commands`` (non-finite torques sent to the plant) and the
  supervisor's counters. ``mismatch`` perturbs the plant's model, friction and sensor delay.

A trial has a simulated patient (`sim.patient`: ``patient_profile``, plus constant
``patient_torques`` on named joints; a passive one without them is not simulated) whose muscle
torques act on the plant, and whose surface EMG, calibrated before the run
(`sessions.emg_calibration`), gives the controller τ_EMG; joints in
``unpowered`` get no motor torque (the walking controller adds them to its extended Jacobian).
The compliance metrics (`sessions.compliance_metrics`) are added to every trial's.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pydantic import Field, field_validator, model_validator

from controller.emg import EmgProcessor
from controller.gait import GaitParameters
from controller.inner_loop import SoleLimits
from controller.messages import JOINT_NAMES, joint_index
from controller.parameters import StrictParameters, ValidRange
from controller.posture import PostureController
from controller.settings import ControllerSettings
from controller.supervisor import Supervisor, SupervisorConfig
from controller.walking import WalkingController
from sessions.compliance_metrics import compliance_metrics
from sessions.emg_calibration import calibrate_patient_emg
from sessions.fall import FallDetector
from sessions.gait_metrics import walking_metrics
from sessions.loop import Controller, ControllerError, LoopResult, Progress, Push, run_closed_loop
from sessions.perturbations import FaultSpec, MismatchSpec
from sessions.recording import Recorder, Recording
from sim.body import (
    EXO_MASS_RANGE_KG,
    HEIGHT_RANGE_M,
    MASS_RANGE_KG,
    BodyModel,
    BodyParameters,
    build_body,
)
from sim.config import PlantConfig, SensorConfig
from sim.emg import EmgConfig, SurfaceEmg
from sim.errors import PlantError
from sim.mismatch import perturbed_model
from sim.patient import PROFILES, ConstantEffort, Patient, patient_profile
from sim.pinocchio_plant import PinocchioPlant
from sim.plant import TrueState

PUSH_FORCE_LIMIT_N = 5000.0
STAND_DURATION_S = 5.0  # quiet standing when no duration is given [s]
WALK_MARGIN_S = 0.5  # a walk may run this long past its plan (late touchdowns) [s]
SETTLE_S = 0.25  # standing still after the walk, recorded before the trial stops [s]
FALL_WATCH_S = 2.0  # after a fall alarm, how long past its end a walk runs to see it land [s]


class TrialError(RuntimeError):
    """A trial that could not run to its end (not a fall: a fall is a result)."""

    def __init__(self, message: str, t_s: float) -> None:
        super().__init__(message)
        self.t_s = t_s


class PushSpec(StrictParameters):
    """A push on the trunk: world-frame force [N] from t_s for duration_s."""

    RANGES: ClassVar[dict[str, ValidRange]] = {
        "t_s": ValidRange(0.0, 3600.0, "s", "push start"),
        "duration_s": ValidRange(0.0, 5.0, "s", "push duration"),
    }

    t_s: float
    force_n: list[float]
    duration_s: float

    @field_validator("force_n")
    @classmethod
    def _force(cls, value: list[float]) -> list[float]:
        if len(value) != 3 or not all(abs(f) <= PUSH_FORCE_LIMIT_N for f in value):
            raise ValueError(
                f"force_n must be [fx, fy, fz] with each component between "
                f"{-PUSH_FORCE_LIMIT_N:g} and {PUSH_FORCE_LIMIT_N:g} N (got {value})"
            )
        return value


PATIENT_TORQUE_LIMIT_NM = 200.0
PATIENT_RNG_STREAM = 5  # the patient and the EMG draw from their own seeded stream


class PatientTorqueSpec(StrictParameters):
    """A constant voluntary torque of the patient [N·m] on one joint from t_s for duration_s."""

    RANGES: ClassVar[dict[str, ValidRange]] = {
        "torque_nm": ValidRange(-PATIENT_TORQUE_LIMIT_NM, PATIENT_TORQUE_LIMIT_NM, "N·m", "torque"),
        "t_s": ValidRange(0.0, 3600.0, "s", "patient torque start"),
        "duration_s": ValidRange(0.0, 3600.0, "s", "patient torque duration"),
    }

    joint: str
    torque_nm: float
    t_s: float
    duration_s: float

    @field_validator("joint")
    @classmethod
    def _known_joint(cls, value: str) -> str:
        if value not in JOINT_NAMES:
            raise ValueError(f"joint must be one of {', '.join(JOINT_NAMES)} (got {value!r})")
        return value


TRIAL_RANGES: dict[str, ValidRange] = {
    "duration_s": ValidRange(0.01, 600.0, "s", "duration"),
    "patient_height_m": ValidRange(*HEIGHT_RANGE_M, "m", "patient height"),
    "patient_mass_kg": ValidRange(*MASS_RANGE_KG, "kg", "patient mass"),
    "exo_mass_kg": ValidRange(*EXO_MASS_RANGE_KG, "kg", "exoskeleton mass"),
    "plant_mass_scale": ValidRange(0.5, 1.5, "", "plant mass scale"),
    "seed": ValidRange(0, 2**32 - 1, "", "random seed"),
    "stop_at_s": ValidRange(0.0, 600.0, "s", "safe stop time"),
}


class TrialConfig(StrictParameters):
    """What to run: scenario, patient, perturbations. SI units; ranges in `TRIAL_RANGES`.

    ``duration_s`` None lets the scenario decide (standing: `STAND_DURATION_S`; a walk: as long
    as its strides take); a walk given a duration stops there if its plan lasts longer.
    """

    RANGES: ClassVar[dict[str, ValidRange]] = TRIAL_RANGES

    scenario: str = "stand"
    duration_s: float | None = None
    gait: GaitParameters = Field(default_factory=GaitParameters)
    controller: ControllerSettings = Field(default_factory=ControllerSettings)
    patient_height_m: float = 1.78
    patient_mass_kg: float = 75.0
    exo_mass_kg: float = 45.0
    plant_mass_scale: float = 1.0
    pushes: list[PushSpec] = Field(default_factory=list)
    seed: int = 0
    faults: list[FaultSpec] = Field(default_factory=list)
    stop_at_s: float | None = None
    mismatch: MismatchSpec | None = None
    patient_profile: str = "passive"
    patient_torques: list[PatientTorqueSpec] = Field(default_factory=list)
    unpowered: list[str] = Field(default_factory=list)

    @field_validator("patient_profile")
    @classmethod
    def _known_profile(cls, value: str) -> str:
        if value not in PROFILES:
            raise ValueError(
                f"patient_profile must be one of {', '.join(PROFILES)} (got {value!r})"
            )
        return value

    @field_validator("unpowered")
    @classmethod
    def _known_joints(cls, value: list[str]) -> list[str]:
        unknown = [j for j in value if j not in JOINT_NAMES]
        if unknown:
            raise ValueError(
                f"unpowered must name joints among {', '.join(JOINT_NAMES)} (got {unknown[0]!r})"
            )
        return sorted(set(value))

    @field_validator("scenario")
    @classmethod
    def _known_scenario(cls, value: str) -> str:
        return known_scenario(value)

    @model_validator(mode="after")
    def _one_plant_model(self) -> TrialConfig:
        if self.mismatch is not None and self.plant_mass_scale != 1.0:
            raise ValueError(
                "plant_mass_scale must be 1 when mismatch is given (the mismatch scales the "
                f"segment masses itself; got {self.plant_mass_scale:g})"
            )
        return self


@dataclass(frozen=True)
class ScenarioRun:
    """What a scenario hands the loop: its controller, how long, from where, when to stop, and
    the metrics it adds to the plant's (from the recorded channels)."""

    controller: Controller
    duration_s: float
    q0: np.ndarray
    stop_when: Callable[[TrueState], bool] | None = None
    metrics: Callable[[Recording], dict[str, Any]] | None = None


def _stand(config: TrialConfig, body: BodyModel, dt_s: float) -> ScenarioRun:
    """Quiet standing on both feet under the posture-holding controller."""
    q0 = body.neutral_standing()
    duration = STAND_DURATION_S if config.duration_s is None else config.duration_s
    return ScenarioRun(PostureController(body.model, q0), duration, q0)


class _StopAfterSettling:
    """``stop_when`` of a walk: true `SETTLE_S` after the controller first reports it finished,
    or at the last tick before ``end_s`` [s] (ticks of ``dt_s``) unless the supervisor's fall
    alarm has fired."""

    def __init__(self, supervisor: Supervisor, end_s: float, dt_s: float) -> None:
        self.supervisor = supervisor
        self.last_tick_s = end_s - dt_s
        self.finished_at_s: float | None = None

    def __call__(self, state: TrueState) -> bool:
        if state.t_s >= self.last_tick_s - 1e-9 and not self._fall_alarm():
            return True
        if self.finished_at_s is None:
            if not self.supervisor.finished:
                return False
            self.finished_at_s = state.t_s
        return state.t_s >= self.finished_at_s + SETTLE_S - 1e-9

    def _fall_alarm(self) -> bool:
        return any(event.kind == "fall" for event in self.supervisor.events)


def _walk(config: TrialConfig, body: BodyModel, dt_s: float) -> ScenarioRun:
    """A walk of ``gait.strides`` strides from even standing back to it (the patent's trial)."""
    q0 = body.neutral_standing()
    soles = SoleLimits(body.foot.length_m / 2, body.foot.width_m / 2)
    unpowered = tuple(joint_index(j) for j in config.unpowered)
    controller = WalkingController(
        body.model, config.gait, config.controller, dt_s, soles, unpowered=unpowered
    )
    duration = controller.planned_duration_s(q0) + WALK_MARGIN_S
    if config.duration_s is not None:
        duration = min(duration, config.duration_s)
    # The watchdog reads the calling thread's CPU clock: on a shared machine, wall time would
    # count the other processes' work as overruns (and a trial would stop early, differently each
    # run). The process's CPU clock took 0.36 ms a call on average here (most fast, some several
    # ms), two calls a tick: 23 % of a trial's time (a 1-stride walk: 24.6 s, 18.8 s this way).
    supervisor = Supervisor(
        controller,
        body.model,
        dt_s,
        soles,
        SupervisorConfig(stop_at_s=config.stop_at_s),
        clock=time.thread_time,
    )

    def metrics(recording: Recording) -> dict[str, Any]:
        return walking_metrics(recording, body, config.gait) | safety_metrics(supervisor, recording)

    stop_when = _StopAfterSettling(supervisor, duration, dt_s)
    return ScenarioRun(supervisor, duration + FALL_WATCH_S, q0, stop_when, metrics)


def safety_metrics(supervisor: Supervisor, recording: Recording) -> dict[str, Any]:
    """The supervisor's events, final state and counters; non-finite torques the plant got."""
    counts = supervisor.limit_counts
    return {
        "safety_events": [
            {"t_s": e.t_s, "kind": e.kind, "detail": e.detail} for e in supervisor.events
        ],
        "final_state": supervisor.state.value,
        "nonfinite_commands": int(np.count_nonzero(~np.isfinite(recording["command_torque_nm"]))),
        "supervisor_nonfinite_caught": counts.nonfinite,
        "supervisor_position_limited": counts.position,
        "supervisor_velocity_limited": counts.velocity,
        "supervisor_torque_saturations": counts.torque,
        "watchdog_overruns": supervisor.overruns,
        "capture_point_outside_max_m": supervisor.fall_alarm.capture_outside_max_m,
    }


SCENARIOS: dict[str, Callable[[TrialConfig, BodyModel, float], ScenarioRun]] = {
    "stand": _stand,
    "walk": _walk,
}


def known_scenario(value: str) -> str:
    """``value`` if it names a scenario, else a ValueError listing them (sorted)."""
    if value not in SCENARIOS:
        raise ValueError(f"scenario must be one of {', '.join(sorted(SCENARIOS))} (got {value!r})")
    return value


@dataclass(frozen=True)
class TrialResult:
    metrics: dict[str, Any]
    recording_path: Path
    fell: bool
    cancelled: bool


def trial_metrics(
    channels: dict[str, np.ndarray], loop: LoopResult, plant: PinocchioPlant
) -> dict[str, Any]:
    """Metrics of a run from its recorded channels and the plant's counters (SI units)."""
    final = plant.true_state()
    vertical = channels["foot_force_world_n"][:, :, 2].sum(axis=1)
    com = channels["com_true_m"]
    return {
        "fell": loop.fell,
        "fall_time_s": loop.fall.t_s if loop.fall else None,
        "fall_reason": loop.fall.reason if loop.fall else None,
        "cancelled": loop.cancelled,
        "duration_s": loop.simulated_s,
        "plant_mass_kg": float(sum(inertia.mass for inertia in plant.model.inertias)),
        "grf_vertical_mean_n": float(vertical.mean()),
        "grf_vertical_std_n": float(vertical.std()),
        "foot_slip_max_m": float(channels["slip_m"].max()),
        "penetration_max_m": float(channels["penetration_m"].max()),
        "com_horizontal_travel_m": float(np.linalg.norm(com[-1, :2] - com[0, :2])),
        "control_tick_us_median": loop.control_tick_us_median,
        "control_tick_us_p99": loop.control_tick_us_p99,
        "real_time_factor": loop.real_time_factor,
        "actuator_saturations": final.saturation_count,
        "nan_commands": final.nan_command_count,
        "contact_unconverged_steps": plant.contact.unconverged_count,
    }


def _patient(config: TrialConfig, dt_s: float) -> tuple[Patient, SurfaceEmg] | None:
    """The trial's simulated patient and its EMG electrodes (own seeded random stream); None
    for a passive patient without constant torques (nothing to simulate or to measure)."""
    if config.patient_profile == "passive" and not config.patient_torques:
        return None
    rng = np.random.default_rng([config.seed, PATIENT_RNG_STREAM])
    efforts = tuple(
        ConstantEffort(e.joint, e.torque_nm, e.t_s, e.duration_s) for e in config.patient_torques
    )
    patient = Patient(
        patient_profile(config.patient_profile),
        config.patient_mass_kg,
        2.0 * config.gait.t_step_s,
        dt_s,
        rng,
        efforts,
        steps=2 * config.gait.strides + 2 if config.scenario == "walk" else None,
    )
    return patient, SurfaceEmg(EmgConfig(), rng)


def run_trial(
    config: TrialConfig,
    out_dir: Path,
    progress: Callable[[Progress], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> TrialResult:
    """Run one trial; write ``out_dir/recording.npz`` and ``out_dir/metrics.json``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    body = build_body(
        BodyParameters(
            config.patient_height_m,
            config.patient_mass_kg,
            config.exo_mass_kg,
            unpowered=frozenset(config.unpowered),
        )
    )
    plant_config = PlantConfig(mass_scale=config.plant_mass_scale)
    plant_model = None
    if config.mismatch is not None:
        mismatch = config.mismatch.to_mismatch()
        plant_model = perturbed_model(body, mismatch)
        plant_config = replace(
            plant_config,
            friction_coefficient=mismatch.friction_coefficient,
            sensors=SensorConfig(delay_s=mismatch.sensor_delay_s),
        )
    dt_s = plant_config.control_dt_s
    patient, emg, processor = None, None, None
    simulated = _patient(config, dt_s)
    if simulated is not None:
        patient, emg = simulated
        processor = EmgProcessor(calibrate_patient_emg(emg, dt_s), dt_s)
    plant = PinocchioPlant(
        body,
        plant_config,
        config.seed,
        patient=patient,
        emg=emg,
        faults=tuple(f.to_fault() for f in config.faults),
        model=plant_model,
    )
    setup = SCENARIOS[config.scenario](config, body, plant.dt_control_s)
    recorder = Recorder(plant.dt_control_s, config=config.model_dump(mode="json"))
    pushes = [
        Push(p.t_s, (p.force_n[0], p.force_n[1], p.force_n[2]), p.duration_s) for p in config.pushes
    ]
    try:
        loop = run_closed_loop(
            plant,
            setup.controller,
            setup.duration_s,
            recorder,
            progress=progress,
            cancel=cancel,
            pushes=pushes,
            stop_when=setup.stop_when,
            fall_detector=FallDetector(body, float(setup.q0[2])),
            q0=setup.q0,
            emg=processor,
        )
    except PlantError as exc:
        raise TrialError(f"the simulation failed: {exc}", exc.t_s) from exc
    except ControllerError as exc:
        raise TrialError(str(exc), exc.t_s) from exc
    finally:
        plant.close()
    recording_path = recorder.save(out_dir / "recording.npz")
    channels = recorder.channels()
    metrics = trial_metrics(channels, loop, plant)
    metrics |= compliance_metrics(Recording(channels, recorder.meta()))
    if setup.metrics is not None:
        metrics |= setup.metrics(Recording(channels, recorder.meta()))
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    return TrialResult(metrics, recording_path, loop.fell, loop.cancelled)

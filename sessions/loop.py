"""The closed loop: sensors -> controller -> actuators -> plant, one control period per tick.

Fixed cycle order at every tick k (t = k·dt_control): pushes due at t are applied; the plant's
true state at t is recorded with the measurements the controller gets and the command it
returns; the plant advances one control period. The run ends at the duration, at a fall
(``fell=True`` and the recording up to the fall, not an exception), when ``stop_when(state)``
holds, or when ``cancel()`` returns true (checked every tick). A controller that raises (a
defect or a numerical failure, not a fall) ends the run with `ControllerError`, which carries
the tick's time, so a trial or a campaign reports it in one line instead of a traceback.

An EMG processor (`controller.emg.EmgProcessor`), when given, turns each reading's raw surface
EMG into the τ_EMG the controller receives (``Measurements.emg_torque_nm``).

Before the first tick a controller with a ``prepare(meas)`` method gets the standing reading to
plan from (the walking controller's plan takes seconds; progress says "planning the walk").
Only the controller's ``step`` is timed for the control tick time; the real-time factor is the
simulated time over the wall time of the whole loop, the planning included. Timings stay out
of the recording, so the same seed gives a bit-identical recording.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np

from controller.emg import EmgProcessor
from controller.messages import Command, Measurements
from sessions.fall import Fall, FallDetector
from sessions.recording import Recorder, RecordingError
from sim.plant import Plant, TrueState

PROGRESS_EVERY_S = 0.05  # simulated time between progress reports [s]


class ControllerError(RuntimeError):
    """The controller raised at a tick: the original exception's text, and the tick's time [s]."""

    def __init__(self, message: str, t_s: float) -> None:
        super().__init__(message)
        self.t_s = t_s


def _failed(exc: Exception, t_s: float) -> ControllerError:
    return ControllerError(f"the controller failed ({type(exc).__name__}: {exc})", t_s)


class Controller(Protocol):
    def step(self, meas: Measurements) -> Command: ...


@dataclass(frozen=True)
class Push:
    """A push on the trunk: world-frame force [N] from t_s [s] for duration_s [s]."""

    t_s: float
    force_n: tuple[float, float, float]
    duration_s: float


@dataclass(frozen=True)
class Progress:
    """Where a running trial is: fraction 0-1 of its duration, simulated time [s]."""

    fraction: float
    t_s: float
    stride: str | None = None
    phase: str | None = None
    state: TrueState | None = None  # the plant's true state at the last recorded tick (live views)


@dataclass(frozen=True)
class LoopResult:
    ticks: int
    simulated_s: float
    fell: bool
    fall: Fall | None
    cancelled: bool
    stopped: bool
    control_tick_us_median: float
    control_tick_us_p99: float
    real_time_factor: float
    wall_time_s: float


def state_channels(meas: Measurements, command: Command, state: TrueState) -> dict[str, Any]:
    """The recording channels of one tick (names carry units; ``meas_`` = what sensors said)."""
    channels: dict[str, Any] = {
        "t_s": state.t_s,
        "q": state.q,
        "v": state.v,
        "com_true_m": state.com_m,
        "com_velocity_true_mps": state.com_velocity_mps,
        "foot_force_world_n": state.foot_force_world_n,
        "foot_torque_world_nm": state.foot_torque_world_nm,
        "cop_world_m": state.foot_cop_world_m,
        "sole_position_m": state.sole_position_m,
        "sole_rpy_rad": state.sole_rpy_rad,
        "in_contact": state.in_contact,
        "joint_torque_nm": state.joint_torque_nm,
        "command_torque_nm": np.asarray(command.joint_torque_nm, dtype=float),
        "penetration_m": state.penetration_max_m,
        "slip_m": state.slip_max_m,
        "meas_joint_angle_rad": meas.joint_angle_rad,
        "meas_joint_velocity_rad_s": meas.joint_velocity_rad_s,
        "meas_foot_force_n": meas.foot_force_n,
        "meas_foot_torque_nm": meas.foot_torque_nm,
        "meas_foot_cop_m": meas.foot_cop_m,
        "meas_trunk_rpy_rad": meas.trunk_rpy_rad,
        "meas_trunk_rate_rad_s": meas.trunk_rate_rad_s,
        "meas_foot_position_m": meas.foot_position_m,
        "meas_com_m": meas.com_position_m,
    }
    if state.patient_torque_nm is not None:  # a simulated patient: its truth and its EMG
        channels["patient_torque_nm"] = state.patient_torque_nm
        channels["meas_emg_torque_nm"] = meas.emg_torque_nm
    for name, value in command.diagnostics.items():
        if name in channels:
            raise RecordingError(f"diagnostic {name!r} clashes with a recorded channel", name)
        channels[name] = value
    return channels


def _processed(meas: Measurements, emg: EmgProcessor | None) -> Measurements:
    """The reading with τ_EMG from its raw EMG, when there is an EMG chain."""
    if emg is None:
        return meas
    return replace(meas, emg_torque_nm=emg.update(meas.emg_raw_v))


def _labels(controller: Controller) -> tuple[str | None, str | None]:
    """Stride and phase labels, if the controller offers ``progress_labels()``."""
    labels = getattr(controller, "progress_labels", None)
    return labels() if callable(labels) else (None, None)


def run_closed_loop(
    plant: Plant,
    controller: Controller,
    duration_s: float,
    recorder: Recorder,
    progress: Callable[[Progress], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    pushes: Sequence[Push] = (),
    stop_when: Callable[[TrueState], bool] | None = None,
    fall_detector: FallDetector | None = None,
    q0: np.ndarray | None = None,
    emg: EmgProcessor | None = None,
) -> LoopResult:
    """Reset the plant (to q0, default standing) and run the loop for duration_s [s]."""
    dt = plant.dt_control_s
    n_ticks = round(duration_s / dt)
    pending = sorted(pushes, key=lambda p: p.t_s)
    report_every = max(1, round(PROGRESS_EVERY_S / dt))
    tick_ns = np.zeros(n_ticks, dtype=np.int64)
    fall: Fall | None = None
    cancelled = stopped = False
    started = time.perf_counter()
    meas = _processed(plant.reset(q0), emg)
    prepare = getattr(controller, "prepare", None)
    if callable(prepare):
        if progress is not None:
            progress(Progress(0.0, 0.0, None, "planning the walk"))
        try:
            prepare(meas)
        except Exception as exc:  # as at a tick: the trial ends here and says so
            raise _failed(exc, 0.0) from exc
    ticks = 0
    for k in range(n_ticks):
        t = k * dt
        while pending and pending[0].t_s <= t + 1e-9:
            push = pending.pop(0)
            plant.apply_push(np.array(push.force_n, dtype=float), push.duration_s)
        state = plant.true_state()
        t0 = time.perf_counter_ns()
        try:
            command = controller.step(meas)
        except Exception as exc:  # whatever it is, the trial ends here and says so
            raise _failed(exc, t) from exc
        tick_ns[k] = time.perf_counter_ns() - t0
        recorder.append(state_channels(meas, command, state))
        ticks = k + 1
        fall = fall_detector.check(state) if fall_detector is not None else None
        if fall is not None:
            break
        if stop_when is not None and stop_when(state):
            stopped = True
            break
        if cancel is not None and cancel():
            cancelled = True
            break
        meas = _processed(plant.step(command), emg)
        if progress is not None and (k + 1) % report_every == 0:
            stride, phase = _labels(controller)
            progress(Progress(min(1.0, (k + 1) / n_ticks), (k + 1) * dt, stride, phase, state))
    wall = time.perf_counter() - started
    simulated = ticks * dt
    if progress is not None:
        stride, phase = _labels(controller)
        last = state if ticks else None
        done = 1.0 if stopped or not n_ticks else ticks / n_ticks
        progress(Progress(done, simulated, stride, phase, last))
    used = tick_ns[:ticks] / 1e3
    return LoopResult(
        ticks=ticks,
        simulated_s=simulated,
        fell=fall is not None,
        fall=fall,
        cancelled=cancelled,
        stopped=stopped,
        control_tick_us_median=float(np.median(used)) if ticks else 0.0,
        control_tick_us_p99=float(np.percentile(used, 99)) if ticks else 0.0,
        real_time_factor=simulated / wall if wall > 0 else float("inf"),
        wall_time_s=wall,
    )

"""The safety supervisor: wraps the walking controller (same ``step(meas) -> Command``) and keeps
the patient safe whatever the sensors, the controller or the operator do.

States and the one transition function (`transition`); every other state change is refused:

    NORMAL --EMG fault--> DEGRADED (admittance 0: the faulty EMG channels read 0, stiff)
    NORMAL / DEGRADED --encoder, load-cell or other sensor fault, watchdog, stop--> STOPPING
    STOPPING --standing on both feet, joints still--> STOPPED   (a finished walk too)
    any --fall alarm or e-stop--> ESTOP
    STOPPED / ESTOP --restart (explicit)--> NORMAL               (never automatic)

Per tick, in a fixed order: operator commands (e-stop, stop); sensor checks
(`controller.sensor_checks`, responses within the tick); the fall alarm on the measurements and
the controller's last COG estimate (`controller.fall_alarm`); state transitions; the command of
the state (NORMAL, DEGRADED, STOPPING, STOPPED: the walking controller on the sanitised reading,
stopping when asked via ``request_stop``; ESTOP: the joints held where they were by a damped
joint PD with gravity compensation); the compute-time watchdog (an injected clock; K overruns
of the budget in a row -> protective stop); and last the joint limits on the command
(`controller.command_limits`). A load-cell fault also switches off the force-transfer control
(``disable_load_transfer``) before the planned stop, and an encoder fault tells the controller
which joints now read reconstructed values (``distrust_encoders``). Nothing non-finite reaches
the controller (and its Pinocchio calls) or leaves as a command.

Choice: ESTOP holds the posture rather than cutting the motors (a category-0 stop would drop
the patient); a fall alarm takes the same path since a controlled stop can no longer help.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from enum import Enum
from typing import Protocol

import numpy as np
import pinocchio as pin

from controller.command_limits import CommandLimits, LimitCounts
from controller.estimator import GRAVITY_MPS2
from controller.fall_alarm import FallAlarm, FallAlarmLimits
from controller.inner_loop import SoleLimits
from controller.messages import Command, Measurements
from controller.posture import PostureController
from controller.sensor_checks import SensorCheckLimits, SensorChecks

STILL_JOINT_SPEED_RAD_S = 0.1  # every joint slower than this [rad/s]: the body stands still


class SafetyState(Enum):
    NORMAL = "normal"
    DEGRADED = "degraded"
    STOPPING = "stopping"
    STOPPED = "stopped"
    ESTOP = "estop"


SAFETY_CODES = {state: i for i, state in enumerate(SafetyState)}


class Trigger(Enum):
    EMG_FAULT = "emg-fault"
    ENCODER_FAULT = "encoder-fault"
    LOADCELL_FAULT = "loadcell-fault"
    SENSOR_FAULT = "sensor-fault"
    WATCHDOG = "watchdog"
    STOP = "stop"
    STOOD_STILL = "stood-still"
    FALL = "fall"
    ESTOP = "estop"
    RESTART = "restart"


_STOP_TRIGGERS = (
    Trigger.ENCODER_FAULT,
    Trigger.LOADCELL_FAULT,
    Trigger.SENSOR_FAULT,
    Trigger.WATCHDOG,
    Trigger.STOP,
)


def _finite(meas: Measurements) -> bool:
    """Whether every channel of the reading is finite."""
    return all(
        np.isfinite(np.asarray(getattr(meas, f.name), dtype=float)).all() for f in fields(meas)
    )


def transition(state: SafetyState, trigger: Trigger) -> SafetyState:
    """The supervisor's next state; the only place where it changes."""
    if trigger in (Trigger.ESTOP, Trigger.FALL):
        return SafetyState.ESTOP
    if trigger is Trigger.RESTART:
        restartable = state in (SafetyState.STOPPED, SafetyState.ESTOP)
        return SafetyState.NORMAL if restartable else state
    if state in (SafetyState.STOPPED, SafetyState.ESTOP):
        return state
    if trigger is Trigger.STOOD_STILL:
        return SafetyState.STOPPED
    if trigger is Trigger.EMG_FAULT:
        return SafetyState.DEGRADED if state is SafetyState.NORMAL else state
    if trigger in _STOP_TRIGGERS:
        return SafetyState.STOPPING
    return state


class SupervisorError(RuntimeError):
    """An operator command the supervisor refuses; carries the state it was in."""

    def __init__(self, message: str, state: SafetyState) -> None:
        super().__init__(f"{message} (state {state.value})")
        self.state = state


class StoppableController(Protocol):
    """What the supervisor needs of the controller it wraps."""

    @property
    def finished(self) -> bool: ...

    def step(self, meas: Measurements) -> Command: ...

    def request_stop(self) -> None: ...

    def disable_load_transfer(self) -> None: ...

    def distrust_encoders(self, faulty: np.ndarray) -> None: ...


@dataclass(frozen=True)
class SafetyEvent:
    """Something the supervisor saw or did: when [s], what (a fault kind, 'fall', ...), details."""

    t_s: float
    kind: str
    detail: str


@dataclass(frozen=True)
class SupervisorConfig:
    """Compute budget per tick [s] and overruns in a row allowed; detection bounds.

    The simulated loop runs slower than real time on a shared machine, so the default budget is
    generous (20 ms for a 1 ms tick); on hardware it is the control period.
    """

    compute_budget_s: float = 0.02
    overruns_in_a_row: int = 5
    sensors: SensorCheckLimits = field(default_factory=SensorCheckLimits)
    fall: FallAlarmLimits = field(default_factory=FallAlarmLimits)
    stop_at_s: float | None = None  # a stop command scheduled at this time (CLI --stop-at)


class Supervisor:
    """The safety layer between the sensors, the walking controller and the actuators."""

    def __init__(
        self,
        controller: StoppableController,
        model: pin.Model,
        dt_s: float,
        soles: SoleLimits,
        config: SupervisorConfig | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.controller = controller
        self.model = model
        self.dt_s = dt_s
        self.config = config or SupervisorConfig()
        self.clock = clock
        self.limits = CommandLimits(model)
        weight = float(sum(i.mass for i in model.inertias)) * GRAVITY_MPS2
        self.checks = SensorChecks(
            dt_s,
            weight,
            self.limits.lower_rad,
            self.limits.upper_rad,
            self.limits.velocity_rad_s,
            self.config.sensors,
            model,
        )
        self.fall_alarm = FallAlarm(soles.half_length_m, soles.half_width_m, self.config.fall)
        self.state = SafetyState.NORMAL
        self.events: list[SafetyEvent] = []
        self.overruns = 0
        self._overruns_in_a_row = 0
        self._stop_pending = False
        self._estop_pending = False
        self._raised: set[Trigger] = set()
        self._hold: PostureController | None = None
        self._diagnostics: dict = {}
        self._rate_ref = np.zeros(len(self.limits.torque_nm))
        self._t_s = 0.0

    # -- operator commands ------------------------------------------------------------------

    def request_stop(self) -> None:
        """Controlled safe stop from the next tick on."""
        self._stop_pending = True

    def emergency_stop(self) -> None:
        """E-stop from the next tick on; it has priority over everything else."""
        self._estop_pending = True

    def restart(self, controller: StoppableController) -> None:
        """Explicit restart with a new controller (a new walk); only from STOPPED or ESTOP."""
        new = transition(self.state, Trigger.RESTART)
        if new is self.state:
            raise SupervisorError("a restart needs the supervisor stopped or e-stopped", self.state)
        self._log(Trigger.RESTART, self._t_s, "restart", "restart command")
        self.state = new
        self.controller = controller
        self.checks = SensorChecks(
            self.dt_s,
            self.checks.weight_n,
            self.limits.lower_rad,
            self.limits.upper_rad,
            self.limits.velocity_rad_s,
            self.config.sensors,
            self.model,
        )
        self._raised.clear()
        self._hold = None
        self._stop_pending = self._estop_pending = False
        self._overruns_in_a_row = 0

    # -- status -----------------------------------------------------------------------------

    @property
    def finished(self) -> bool:
        """Stopped, or the walk is over without a stop (the trial may end)."""
        if self.state is SafetyState.STOPPED:
            return True
        return self.controller.finished and self.state in (
            SafetyState.NORMAL,
            SafetyState.DEGRADED,
        )

    @property
    def limit_counts(self) -> LimitCounts:
        return self.limits.counts

    def progress_labels(self) -> tuple[str | None, str | None]:
        labels = getattr(self.controller, "progress_labels", None)
        stride, phase = labels() if callable(labels) else (None, None)
        if self.state is SafetyState.NORMAL:
            return stride, phase
        return stride, f"{phase or ''} [{self.state.value}]".strip()

    # -- before the first tick ------------------------------------------------------------

    def prepare(self, meas: Measurements) -> None:
        """Let the controller plan from the standing reading ``meas`` before the first tick, so
        the watchdog times ticks, not the planning; a reading with a non-finite value is left to
        the first tick, whose checks replace it before the controller plans from it."""
        prepare = getattr(self.controller, "prepare", None)
        if callable(prepare) and _finite(meas):
            prepare(meas)

    # -- the tick ---------------------------------------------------------------------------

    def step(self, meas: Measurements) -> Command:
        t = self._t_s = meas.t_s
        stop_at = self.config.stop_at_s
        if stop_at is not None and t >= stop_at - 1e-9 and Trigger.STOP not in self._raised:
            self._stop_pending = True
        if self._estop_pending:
            self._raise(Trigger.ESTOP, t, "estop", "e-stop command")
        if self._stop_pending:
            self._raise(Trigger.STOP, t, "stop", "stop command")
        sensor_triggers = {
            "emg": Trigger.EMG_FAULT,
            "encoder": Trigger.ENCODER_FAULT,
            "loadcell": Trigger.LOADCELL_FAULT,
            "other": Trigger.SENSOR_FAULT,
        }
        for found in self.checks.check(meas):
            self._raise(sensor_triggers[found.sensor], t, found.kind, found.detail, once=False)
        clean = self.checks.sanitised(meas, self._rate_ref)
        if "cog_est_m" in self._diagnostics:
            reason = self.fall_alarm.check(
                clean,
                np.asarray(self._diagnostics["cog_est_m"]),
                np.asarray(self._diagnostics["cog_velocity_est_mps"]),
            )
            if reason is not None:
                self._raise(Trigger.FALL, t, "fall", reason)
        held = self.state is SafetyState.ESTOP
        command = self._held(clean) if held else self._controlled(clean)
        torque = self.limits.apply(
            command.joint_torque_nm, clean.joint_angle_rad, clean.joint_velocity_rad_s
        )
        diagnostics = {
            **self._diagnostics,
            "safety_state": float(SAFETY_CODES[self.state]),
            "demanded_torque_nm": np.asarray(command.joint_torque_nm, dtype=float).copy(),
        }
        return Command(joint_torque_nm=torque, diagnostics=diagnostics)

    def _controlled(self, clean: Measurements) -> Command:
        started = self.clock()
        command = self.controller.step(clean)
        elapsed = self.clock() - started
        self._diagnostics = dict(command.diagnostics)
        rate = self._diagnostics.get("joint_velocity_ref_rad_s")
        self._rate_ref = np.zeros_like(self._rate_ref) if rate is None else np.asarray(rate)
        if elapsed > self.config.compute_budget_s:
            self.overruns += 1
            self._overruns_in_a_row += 1
        else:
            self._overruns_in_a_row = 0
        if self._overruns_in_a_row >= self.config.overruns_in_a_row:
            budget_ms = 1e3 * self.config.compute_budget_s
            detail = f"{self._overruns_in_a_row} ticks in a row over {budget_ms:g} ms"
            self._raise(Trigger.WATCHDOG, clean.t_s, "watchdog", detail)
        speed = float(np.max(np.abs(clean.joint_velocity_rad_s)))
        if self.controller.finished and speed < STILL_JOINT_SPEED_RAD_S:
            self._raise(Trigger.STOOD_STILL, clean.t_s, "stopped", f"joint speeds < {speed:.3f}")
        return command

    def _held(self, clean: Measurements) -> Command:
        if self._hold is None:
            q = pin.neutral(self.model)
            q[7:] = clean.joint_angle_rad
            self._hold = PostureController(self.model, q)
        self._rate_ref = np.zeros_like(self._rate_ref)
        return self._hold.step(clean)

    def _raise(self, trigger: Trigger, t_s: float, kind: str, detail: str, once: bool = True):
        """Apply a trigger (once per run unless ``once`` is False) and log it."""
        if once and trigger in self._raised:
            return
        self._raised.add(trigger)
        self._log(trigger, t_s, kind, detail)

    def _log(self, trigger: Trigger, t_s: float, kind: str, detail: str) -> None:
        before = self.state
        self.state = transition(before, trigger)
        self.events.append(SafetyEvent(t_s, kind, detail))
        if self.state is SafetyState.STOPPING and before is not SafetyState.STOPPING:
            self.controller.request_stop()
        if trigger is Trigger.LOADCELL_FAULT:
            self.controller.disable_load_transfer()
        if trigger is Trigger.ENCODER_FAULT:
            self.controller.distrust_encoders(self.checks.encoder_faulty.copy())

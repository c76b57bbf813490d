"""The stance state machine ([0081]): one transition function, synchronised to gait events.

States: STARTING (first double stance, from an even balance [0100]) -> SINGLE_LEFT / SINGLE_RIGHT
(the named foot supports) <-> DOUBLE (load transfer) -> STOPPING (last double stance, back to an
even balance [0106]) -> STANDING.

Events come from the planned gait (the reference generator's support) and from the load cells:
- lift-off: the plan starts a new step (after an early touchdown the plan may still be in the
  single stance just completed: that is not a lift-off) and the swinging foot's measured load has
  fallen below `LIFT_OFF_LOAD_FRACTION` of body weight, or the plan is `LIFT_OFF_TIMEOUT_S` past
  due (the swing reference starts at rest on the ground, so a late lift-off is harmless);
- touchdown: the swinging foot's load cell reads more than `TOUCHDOWN_LOAD_FRACTION` of body
  weight after half of the planned swing (an early contact switches at once, [0101]), or the
  planned swing is over by `TOUCHDOWN_TIMEOUT_S` (a late contact does not hold the gait hostage:
  the swing reference then presses the foot down and force control takes over).

    STARTING --lift-off--> SINGLE_x --touchdown--> DOUBLE --lift-off--> SINGLE_y ...
    SINGLE_x --touchdown of the last step--> STOPPING --plan finished--> STANDING
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class Stance(Enum):
    STARTING = "starting"
    DOUBLE = "double"
    SINGLE_LEFT = "single_left"
    SINGLE_RIGHT = "single_right"
    STOPPING = "stopping"
    STANDING = "standing"

    @property
    def support_feet(self) -> tuple[int, ...]:
        """Feet fixed to the ground in this state: 0 = left, 1 = right."""
        if self is Stance.SINGLE_LEFT:
            return (0,)
        if self is Stance.SINGLE_RIGHT:
            return (1,)
        return (0, 1)

    @property
    def swing_foot(self) -> int:
        """The swinging foot, or -1 when both feet are on the ground."""
        return _SWING_FOOT.get(self, -1)


_SWING_FOOT = {Stance.SINGLE_LEFT: 1, Stance.SINGLE_RIGHT: 0}


LIFT_OFF_LOAD_FRACTION = 0.05
LIFT_OFF_TIMEOUT_S = 0.03
TOUCHDOWN_LOAD_FRACTION = 0.08
TOUCHDOWN_TIMEOUT_S = 0.08


@dataclass(frozen=True)
class GaitEvents:
    """What the state machine needs at one tick."""

    planned_support: tuple[int, ...]  # feet the plan puts on the ground now
    planned_phase_time_s: float  # time since the planned phase began
    planned_phase_duration_s: float
    last_step: bool  # the current (or latest) planned single stance is the plan's last one
    plan_finished: bool
    load_fraction: tuple[float, float]  # measured vertical load / body weight, [left, right]
    new_step: bool  # the planned single stance is a step not yet completed by a touchdown


def transition(state: Stance, ev: GaitEvents) -> Stance:
    """The next stance state; the only place where the gait phase changes."""
    if state is Stance.STOPPING:
        return Stance.STANDING if ev.plan_finished else state
    if state in (Stance.STARTING, Stance.DOUBLE):
        if len(ev.planned_support) == 1 and ev.new_step:
            swing = 1 - ev.planned_support[0]
            unloaded = ev.load_fraction[swing] < LIFT_OFF_LOAD_FRACTION
            if unloaded or ev.planned_phase_time_s > LIFT_OFF_TIMEOUT_S:
                return Stance.SINGLE_LEFT if ev.planned_support[0] == 0 else Stance.SINGLE_RIGHT
        return state
    if state in (Stance.SINGLE_LEFT, Stance.SINGLE_RIGHT):
        swing = state.swing_foot
        swing_planned = len(ev.planned_support) == 1 and ev.planned_support[0] != swing
        if swing_planned:
            progress = ev.planned_phase_time_s / max(ev.planned_phase_duration_s, 1e-9)
            if progress > 0.5 and ev.load_fraction[swing] > TOUCHDOWN_LOAD_FRACTION:
                return Stance.STOPPING if ev.last_step else Stance.DOUBLE
            return state
        late = ev.planned_phase_time_s > TOUCHDOWN_TIMEOUT_S
        if ev.load_fraction[swing] > TOUCHDOWN_LOAD_FRACTION or late:
            return Stance.STOPPING if ev.last_step else Stance.DOUBLE
        return state
    return state

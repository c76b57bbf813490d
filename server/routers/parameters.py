"""The ranges, units and labels of every therapist control and the gait presets, for the browser."""

from __future__ import annotations

from fastapi import APIRouter

from controller.gait import GAIT_RANGES, SLOW_REHABILITATION_GAIT, GaitParameters
from controller.parameters import ValidRange
from controller.settings import CONTROL_RANGES, ControllerSettings
from server.deps import CurrentUser
from server.routers._common import errors
from server.schemas import (
    PATIENT_RANGES,
    TRIAL_CONTROL_FIELDS,
    TRIAL_GAIT_FIELDS,
    ParametersPublic,
    PatientCreate,
    PresetPublic,
    RangePublic,
)
from sessions.models import TRIAL_STATUSES
from sessions.trial import SCENARIOS

router = APIRouter(prefix="/api", tags=["parameters"])


def _table(ranges: dict[str, ValidRange], defaults: dict[str, object]) -> dict[str, RangePublic]:
    def default(name: str) -> float | None:
        value = defaults.get(name)
        return float(value) if isinstance(value, int | float) else None

    return {
        name: RangePublic(
            minimum=r.low, maximum=r.high, unit=r.unit, label=r.label, default=default(name)
        )
        for name, r in ranges.items()
    }


def _preset(label: str, gait: GaitParameters) -> PresetPublic:
    """The therapist's seven controls of ``gait`` with the default control settings."""
    given = gait.model_dump() | ControllerSettings().model_dump()
    names = [n for n in TRIAL_GAIT_FIELDS if n != "strides"] + list(TRIAL_CONTROL_FIELDS)
    return PresetPublic(label=label, values={name: float(given[name]) for name in names})


PRESETS = {
    "patent": _preset(
        "Patent's gait (EP 2 497 610 experiment; falls in this simulation so far)",
        GaitParameters(),
    ),
    "slow": _preset("Slow rehabilitation gait", SLOW_REHABILITATION_GAIT),
}


@router.get("/parameters", response_model=ParametersPublic, responses=errors(401))
async def parameters(_: CurrentUser) -> ParametersPublic:
    """GAIT_RANGES, CONTROL_RANGES and the patient ranges: the numbers the server enforces; the
    presets: the patent's gait and `SLOW_REHABILITATION_GAIT` (measured to walk)."""
    return ParametersPublic(
        gait=_table(GAIT_RANGES, GaitParameters().model_dump()),
        control=_table(CONTROL_RANGES, ControllerSettings().model_dump()),
        patient=_table(PATIENT_RANGES, PatientCreate(code="x").model_dump()),
        scenarios=sorted(SCENARIOS),
        statuses=list(TRIAL_STATUSES),
        presets=PRESETS,
    )

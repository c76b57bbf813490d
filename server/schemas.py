"""The JSON the API reads and writes: separate Create / Update / Public models per resource.

Names say their unit (``height_m``, ``t_step_s``). Numbers a therapist types are validated by
the same `StrictParameters` rules as the controller (no bool/string coercion, unknown fields
refused, ranges and messages from `GAIT_RANGES`, `CONTROL_RANGES` and the body model).
"""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any, ClassVar, Final, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    JsonValue,
    StringConstraints,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from controller.gait import GAIT_RANGES, GaitParameters
from controller.parameters import StrictParameters, ValidRange, problems
from controller.settings import CONTROL_RANGES, ControllerSettings
from sessions.trial import SCENARIOS, TRIAL_RANGES, known_scenario
from sim.body import HEIGHT_RANGE_M, MASS_RANGE_KG
from sim.patient import PROFILES

PATIENT_RANGES: Final = {
    "height_m": ValidRange(*HEIGHT_RANGE_M, "m", "body height"),
    "mass_kg": ValidRange(*MASS_RANGE_KG, "kg", "body mass"),
}
TRIAL_GAIT_FIELDS: Final = (
    "t_step_s",
    "td_s",
    "foot_distance_m",
    "step_length_m",
    "swing_height_m",
    "strides",
)
TRIAL_CONTROL_FIELDS: Final = ("admittance", "knee_weight")
DEFAULT_SCENARIO: Final = "walk" if "walk" in SCENARIOS else "stand"
_SCENARIO_NAMES: list[JsonValue] = [name for name in sorted(SCENARIOS)]


def _plain_text(value: str) -> str:
    """Refuse NUL characters and lone surrogates, which no database column can hold."""
    if "\x00" in value:
        raise ValueError("must not contain NUL characters")
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError("must be valid Unicode text") from None
    return value


PlainText = Annotated[str, AfterValidator(_plain_text)]
PatientCode = Annotated[
    str,
    StringConstraints(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,31}$"),
    Field(description="pseudonymous code: 1-32 letters, digits, '_', '.', '-'"),
]


def _known_profile(value: str, info: ValidationInfo) -> str:
    if value not in PROFILES:
        raise ValueError(f"{info.field_name} must be one of {', '.join(PROFILES)} (got {value!r})")
    return value


ProfileName = Annotated[
    str,
    AfterValidator(_known_profile),
    Field(
        description="simulated patient profile (sim.patient.PROFILES)",
        json_schema_extra={"enum": list(PROFILES)},
    ),
]
Notes = Annotated[PlainText, StringConstraints(max_length=4000)]
Email = Annotated[
    PlainText, StringConstraints(pattern=r"^[^@\s]{1,64}@[^@\s]{1,189}$", max_length=254)
]
Password = Annotated[PlainText, StringConstraints(min_length=1, max_length=1024)]
NewPassword = Annotated[PlainText, StringConstraints(min_length=12, max_length=1024)]
SearchText = Annotated[PlainText, StringConstraints(max_length=32)]
TrialStatus = Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
Role = Literal["therapist", "admin"]


def _ranged(table: dict[str, ValidRange], name: str, default: Any = None) -> Any:
    valid = table[name]
    return Field(
        default,
        description=f"{valid.label} [{valid.unit}]" if valid.unit else valid.label,
        json_schema_extra={"minimum": valid.low, "maximum": valid.high},
    )


class ApiModel(BaseModel):
    """Request bodies: unknown fields refused, no coercion (``true`` is not the id 1)."""

    model_config = ConfigDict(extra="forbid", strict=True)


class ErrorResponse(BaseModel):
    detail: str


class LoginRequest(ApiModel):
    email: Email
    password: Password


class ClinicPublic(BaseModel):
    id: int
    name: str


class UserPublic(BaseModel):
    id: int
    email: str
    role: Role
    disabled: bool
    created_at: dt.datetime


class UserCreate(ApiModel):
    email: Email
    role: Role = "therapist"
    password: NewPassword


class UserUpdate(ApiModel):
    role: Role | None = None
    disabled: bool | None = None


class MeResponse(BaseModel):
    user: UserPublic
    clinic: ClinicPublic
    csrf_token: str = Field(description="send as X-CSRF-Token on every state-changing request")
    session_expires_at: dt.datetime = Field(description="end of the session at the latest")
    idle_timeout_s: float


class PatientCreate(StrictParameters):
    RANGES: ClassVar[dict[str, ValidRange]] = PATIENT_RANGES

    code: PatientCode
    height_m: float = _ranged(PATIENT_RANGES, "height_m", 1.78)
    mass_kg: float = _ranged(PATIENT_RANGES, "mass_kg", 75.0)
    profile: ProfileName = "passive"
    notes: Notes = ""


class PatientUpdate(StrictParameters):
    RANGES: ClassVar[dict[str, ValidRange]] = PATIENT_RANGES

    code: PatientCode | None = None
    height_m: float | None = _ranged(PATIENT_RANGES, "height_m")
    mass_kg: float | None = _ranged(PATIENT_RANGES, "mass_kg")
    profile: ProfileName | None = None
    notes: Notes | None = None


class PatientPublic(BaseModel):
    id: int
    code: str
    height_m: float
    mass_kg: float
    profile: str
    notes: str
    created_at: dt.datetime
    updated_at: dt.datetime


class SessionCreate(ApiModel):
    date: dt.date | None = Field(None, description="defaults to today")
    therapist_id: int | None = Field(None, description="defaults to the caller")
    notes: Notes = ""


class SessionUpdate(ApiModel):
    date: dt.date | None = None
    notes: Notes | None = None


class TrialCreate(StrictParameters):
    """A trial to run: the therapist's seven controls and the number of strides; omitted values
    take the reference generator's defaults, ``patient_profile`` the patient's profile.

    ``scenario`` is one of `sessions.trial.SCENARIOS`; ``duration_s`` bounds the run (a walk
    otherwise lasts as long as its strides take; quiet standing is for short checks).
    """

    RANGES: ClassVar[dict[str, ValidRange]] = {
        **{name: GAIT_RANGES[name] for name in TRIAL_GAIT_FIELDS},
        **CONTROL_RANGES,
        "duration_s": TRIAL_RANGES["duration_s"],
    }

    t_step_s: float | None = _ranged(GAIT_RANGES, "t_step_s")
    td_s: float | None = _ranged(GAIT_RANGES, "td_s")
    foot_distance_m: float | None = _ranged(GAIT_RANGES, "foot_distance_m")
    step_length_m: float | None = _ranged(GAIT_RANGES, "step_length_m")
    swing_height_m: float | None = _ranged(GAIT_RANGES, "swing_height_m")
    admittance: float | None = _ranged(CONTROL_RANGES, "admittance")
    knee_weight: float | None = _ranged(CONTROL_RANGES, "knee_weight")
    strides: int | None = _ranged(GAIT_RANGES, "strides")
    patient_profile: ProfileName | None = None
    scenario: str = Field(default=DEFAULT_SCENARIO, json_schema_extra={"enum": _SCENARIO_NAMES})
    duration_s: float | None = _ranged(TRIAL_RANGES, "duration_s")

    @field_validator("scenario")
    @classmethod
    def _known_scenario(cls, value: str) -> str:
        return known_scenario(value)

    @model_validator(mode="after")
    def _gait_rules(self) -> TrialCreate:
        try:
            self.gait()
            self.controller()
        except ValidationError as exc:
            raise ValueError("; ".join(p.message for p in problems(exc))) from None
        return self

    def gait(self) -> GaitParameters:
        given = {name: getattr(self, name) for name in TRIAL_GAIT_FIELDS}
        return GaitParameters(**{k: v for k, v in given.items() if v is not None})

    def controller(self) -> ControllerSettings:
        given = {name: getattr(self, name) for name in TRIAL_CONTROL_FIELDS}
        return ControllerSettings(**{k: v for k, v in given.items() if v is not None})


class TrialParameters(BaseModel):
    """The parameters a trial ran with, every default filled in (a valid `TrialCreate`)."""

    t_step_s: float
    td_s: float
    foot_distance_m: float
    step_length_m: float
    swing_height_m: float
    admittance: float
    knee_weight: float
    strides: int
    patient_profile: str
    scenario: str
    duration_s: float | None


class RecordingPublic(BaseModel):
    sha256: str = Field(description="SHA-256 of the recording file")
    size_bytes: int


class TrialPublic(BaseModel):
    id: int
    session_id: int
    status: TrialStatus
    progress_percent: float
    stride: str | None = Field(description="stride label of the running walk, e.g. 3/10")
    phase: str | None
    parameters: TrialParameters
    patient_profile: str
    metrics: dict[str, Any] | None = Field(description="metrics.json of the run; fell = a fall")
    error: str | None
    recording: RecordingPublic | None
    created_at: dt.datetime
    started_at: dt.datetime | None
    finished_at: dt.datetime | None


class SessionPublic(BaseModel):
    id: int
    patient_id: int
    date: dt.date
    therapist_id: int
    therapist_email: str
    notes: str
    created_at: dt.datetime
    trials: list[TrialPublic]


class AuditEventPublic(BaseModel):
    seq: int
    at: dt.datetime
    actor: str
    actor_user_id: int | None
    action: str
    entity: str
    entity_id: int | None
    old_value: dict[str, Any] | None
    new_value: dict[str, Any] | None
    hash: str


class AuditCheckPublic(BaseModel):
    ok: bool
    events_checked: int
    broken_at_seq: int | None
    reason: str


class RangePublic(BaseModel):
    minimum: float
    maximum: float
    unit: str
    label: str
    default: float | None


class PresetPublic(BaseModel):
    """A named gait the browser offers: the therapist's seven controls."""

    label: str
    values: dict[str, float]


class ParametersPublic(BaseModel):
    """Every range the browser shows, from the same tables the server enforces, and the gait
    presets, from the same constants the simulation and the tests use."""

    gait: dict[str, RangePublic]
    control: dict[str, RangePublic]
    patient: dict[str, RangePublic]
    scenarios: list[str]
    statuses: list[str]
    presets: dict[str, PresetPublic]

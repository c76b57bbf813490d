"""The gait flags shared by every command that plans or runs a walk (`exogait reference`, ...).

Each flag maps to one field of `controller.gait.GaitParameters`; the help text shows the unit and
the valid range from `GAIT_RANGES`, and a bad value exits with one line naming the flag and its
range (`server.cli.CliError`). Flags left out keep the patent's defaults.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from pydantic import ValidationError

from controller.gait import GAIT_RANGES, GaitParameters
from controller.parameters import problems
from server.cli import CliError

PATENT_GAIT = GaitParameters()
GAIT_FLAGS: dict[str, tuple[str, str]] = {
    "t_step_s": ("--t-step", "S"),
    "td_s": ("--td", "S"),
    "foot_distance_m": ("--foot-distance", "M"),
    "step_length_m": ("--step-length", "M"),
    "swing_height_m": ("--swing-height", "M"),
    "trunk_lean_rad": ("--trunk-lean", "RAD"),
    "cog_height_m": ("--cog-height", "M"),
    "strides": ("--strides", "N"),
}


def _parser_of(field: str) -> Callable[[str], float | int]:
    valid = GAIT_RANGES[field]
    whole = GaitParameters.model_fields[field].annotation is int
    kind = "a whole number" if whole else "a number"

    def parse(text: str) -> float | int:
        try:
            return int(text) if whole else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be {kind} {valid.describe()} (got {text!r})"
            ) from None

    return parse


def add_gait_arguments(
    parser: argparse.ArgumentParser,
    defaults: GaitParameters = PATENT_GAIT,
    named: str = "the patent's experiment",
) -> None:
    """Add the gait flags (--t-step, --td, ..., --strides) to a command's parser; the help shows
    the values of ``defaults`` (called ``named``), which the command uses for flags left out."""
    group = parser.add_argument_group(f"gait parameters (defaults: {named})")
    for field, (flag, metavar) in GAIT_FLAGS.items():
        valid = GAIT_RANGES[field]
        default = getattr(defaults, field)
        shown = "from the body" if default is None else f"{default:g} {valid.unit}".rstrip()
        group.add_argument(
            flag,
            dest=field,
            metavar=metavar,
            type=_parser_of(field),
            default=None,
            help=f"{valid.label}, {valid.describe()}; default {shown}",
        )


def _with_flags(message: str) -> str:
    for field in sorted(GAIT_FLAGS, key=len, reverse=True):
        message = message.replace(field, GAIT_FLAGS[field][0])
    return message


def gait_from_args(args: argparse.Namespace) -> GaitParameters:
    """The validated gait parameters of parsed flags; `CliError` naming the flag if invalid."""
    given = {
        field: getattr(args, field)
        for field in GAIT_FLAGS
        if getattr(args, field, None) is not None
    }
    try:
        return GaitParameters(**given)
    except ValidationError as exc:
        raise CliError(_with_flags(problems(exc)[0].message)) from None

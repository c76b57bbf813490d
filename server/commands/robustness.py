"""`exogait robustness`: a campaign of walks under pushes, model mismatch and sensor faults.

Runs the trials of `sessions.robustness` on a local process pool (``--workers``) or on a Dask
distributed cluster (``--scheduler tcp://HOST:PORT``), shows progress on stderr, and writes to
``DIR``: ``summary.json`` (every figure and every trial's outcome), ``summary.txt`` (the table)
and the plots ``pushes.png`` (impulse against stride phase per direction, survived or fell, with
the capture-point bound), ``fall_rates.png`` (with the 95 % upper bounds) and
``mismatch_samples.png``. The walks use the patent's gait (T_step 0.9 s, td 0.09 s, A 0.34 m,
step 0.5 m, h_z 0.06 m), 2 strides, the gait of issue 6's acceptance; the gait flags change it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pydantic import ValidationError

from controller.gait import GaitParameters
from controller.parameters import problems
from server.cli import CliError
from server.commands._gait_args import GAIT_FLAGS, add_gait_arguments
from sessions.robustness import (
    CAMPAIGN_GAIT,
    CampaignConfig,
    CampaignError,
    TrialOutcome,
    plan_campaign,
    run_campaign,
    summarise,
    summary_table,
    write_plots,
)

MAX_TRIALS = 10_000
MAX_WORKERS = 256


def _count(flag: str, high: int, low: int = 0):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = low - 1
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(
                f"{flag} must be a whole number between {low} and {high} (got {text!r})"
            )
        return value

    return parse


def _impulse(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 < value <= 1000.0:
        raise argparse.ArgumentTypeError(
            f"must be a number of N·s between 0 and 1000, above 0 (got {text!r})"
        )
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.01 <= value <= 600.0:
        raise argparse.ArgumentTypeError(f"must be between 0.01 and 600 s (got {text!r})")
    return value


def _progress(done: int, total: int, outcome: TrialOutcome) -> None:
    verdict = "error" if outcome.error else ("FELL" if outcome.fell else "ok")
    print(
        f"\rrobustness {done}/{total} trials  last: {outcome.spec.family} #{outcome.spec.index} "
        f"{verdict:<5}   ",
        end="",
        file=sys.stderr,
        flush=True,
    )


def run(args: argparse.Namespace) -> int:
    given = {f: getattr(args, f) for f in GAIT_FLAGS if getattr(args, f) is not None}
    try:
        gait = GaitParameters(**(CAMPAIGN_GAIT.model_dump() | given))
    except ValidationError as exc:
        message = problems(exc)[0].message
        for field in sorted(GAIT_FLAGS, key=len, reverse=True):
            message = message.replace(field, GAIT_FLAGS[field][0])
        raise CliError(message) from None
    try:
        config = CampaignConfig(
            pushes=args.pushes,
            mismatch=args.mismatch,
            faults=args.faults,
            gait=gait,
            max_impulse_ns=args.max_impulse,
            fixed_impulse_ns=args.impulse,
            duration_s=args.duration_s,
            seed=args.seed,
        )
    except CampaignError as exc:
        raise CliError(str(exc)) from None
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"--out: cannot write to {args.out}: {exc.strerror}") from None
    specs = plan_campaign(config)
    try:
        outcomes = run_campaign(specs, args.workers, args.scheduler, _progress)
    except CampaignError as exc:
        print(file=sys.stderr)
        raise CliError(str(exc)) from None
    print(file=sys.stderr)
    summary = summarise(config, outcomes)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    table = summary_table(summary)
    (out / "summary.txt").write_text(table)
    write_plots(summary, out)
    print(table, end="", file=sys.stderr)
    print(f"wrote {out}", file=sys.stderr)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "robustness",
        help="campaign of walks under pushes, model mismatch and sensor faults",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="folder to write to")
    for flag, default, what in (
        ("--pushes", 40, "push trials"),
        ("--mismatch", 20, "model-mismatch samples"),
        ("--faults", 7, "sensor-fault trials (every kind in turn)"),
    ):
        parser.add_argument(
            flag,
            type=_count(flag, MAX_TRIALS),
            default=default,
            metavar="N",
            help=f"number of {what}, between 0 and {MAX_TRIALS}; default {default}",
        )
    parser.add_argument(
        "--workers",
        type=_count("--workers", MAX_WORKERS, low=1),
        default=1,
        metavar="N",
        help=f"local worker processes, between 1 and {MAX_WORKERS}; default 1",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run on this Dask distributed scheduler (tcp://HOST:PORT) instead of locally",
    )
    parser.add_argument(
        "--max-impulse",
        type=_impulse,
        default=60.0,
        metavar="NS",
        help="largest random push impulse [N·s]; default 60",
    )
    parser.add_argument(
        "--impulse",
        type=_impulse,
        default=None,
        metavar="NS",
        help="every push this impulse [N·s], lateral, alternating left and right",
    )
    parser.add_argument(
        "--duration-s",
        dest="duration_s",
        type=_seconds,
        default=None,
        metavar="S",
        help="cut every walk this short, between 0.01 and 600 s (quick checks)",
    )
    parser.add_argument(
        "--seed",
        type=_count("--seed", 2**31 - 1),
        default=0,
        metavar="N",
        help="random seed of the campaign; default 0",
    )
    add_gait_arguments(parser, CAMPAIGN_GAIT, "the patent's experiment, 2 strides")
    parser.set_defaults(func=run)

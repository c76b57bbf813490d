"""The robustness campaign: many walks under pushes, model mismatch and sensor faults, in parallel.

`plan_campaign` draws the trials (seeded, reproducible):

- pushes: a trunk push of `PUSH_DURATION_S` in one of four directions (forward, backward, left,
  right), its impulse uniform in [0, ``max_impulse_ns``] N·s, at a uniformly random phase of the
  second stride (``fixed_impulse_ns`` makes every push that impulse, lateral, alternating sides);
- mismatch: Latin-hypercube samples of the plant (`sessions.perturbations.MismatchSpec`: segment
  masses ±20 %, inertias ±30 %, segment COM offsets ±2 cm, exoskeleton mass ±10 %, ground
  friction 0.5-1.0, sensor delay 0-5 ms); the controller keeps its nominal model;
- faults: each kind in turn (`sim.faults.FaultKind`), on a random joint or foot, at a random time
  of the second stride.

`run_campaign` runs them on a local process pool, or on a Dask distributed cluster when given a
scheduler address, and reports progress as trials finish. `summarise` turns the outcomes into
the figures: the largest push survived in 95 % of the trials per direction, fall rates with
their one-sided 95 % Clopper-Pearson upper bound, fault detection and its latency, and the
capture-point bound m·ω·d of each direction (the impulse that moves the capture point of a
body at rest, ξ = c + ċ/ω, a distance d to the edge of the support polygon).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.stats import beta, qmc

from controller.estimator import GRAVITY_MPS2
from controller.gait import GaitParameters
from sessions.perturbations import MismatchSpec
from sessions.trial import PushSpec, TrialConfig, TrialError, run_trial
from sim.body import build_body
from sim.faults import FaultKind

PUSH_DURATION_S = 0.1
DIRECTIONS = {
    "forward": (1.0, 0.0),
    "backward": (-1.0, 0.0),
    "left": (0.0, 1.0),
    "right": (0.0, -1.0),
}
SURVIVAL_QUANTILE = 0.95
CONFIDENCE = 0.95
INITIAL_REST_S = 2.0  # the walk's plan starts with this rest (controller.references) [s]
CAMPAIGN_GAIT = GaitParameters(strides=2)  # the patent's experiment (issue 6), 2 strides


class CampaignError(RuntimeError):
    """A campaign that cannot run (bad sizes, unreachable scheduler); carries the reason."""


@dataclass(frozen=True)
class CampaignConfig:
    """What to run: trial counts, the gait, push impulses [N·s], seed."""

    pushes: int = 40
    mismatch: int = 20
    faults: int = 7
    gait: GaitParameters = CAMPAIGN_GAIT
    max_impulse_ns: float = 60.0
    fixed_impulse_ns: float | None = None
    duration_s: float | None = None  # cut every walk this short (tests) [s]
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("pushes", "mismatch", "faults"):
            count = getattr(self, name)
            if not 0 <= count <= 10_000:
                raise CampaignError(f"--{name} must be between 0 and 10000 (got {count})")
        if self.pushes + self.mismatch + self.faults == 0:
            raise CampaignError("the campaign has no trials: give --pushes, --mismatch or --faults")


@dataclass(frozen=True)
class TrialSpec:
    """One trial of the campaign: its family, what was drawn, and the trial configuration."""

    index: int
    family: str  # "push", "mismatch" or "fault"
    drawn: dict[str, Any]
    config: dict[str, Any]


@dataclass(frozen=True)
class TrialOutcome:
    """What a trial gave: fell, the supervisor's events and final state, or the error."""

    spec: TrialSpec
    fell: bool
    fall_time_s: float | None
    final_state: str | None
    safety_events: list[dict[str, Any]] = field(default_factory=list)
    nonfinite_commands: int = 0
    error: str | None = None


def _stride_window(gait: GaitParameters) -> tuple[float, float]:
    """Start and length [s] of the second stride (the first periodic one)."""
    stride = 2.0 * gait.t_step_s
    return INITIAL_REST_S + gait.double_stance_s + stride, stride


def plan_campaign(config: CampaignConfig) -> list[TrialSpec]:
    """The campaign's trials, drawn from the seed."""
    rng = np.random.default_rng(config.seed)
    start, stride = _stride_window(config.gait)
    base = {"scenario": "walk", "gait": config.gait.model_dump(), "duration_s": config.duration_s}
    specs: list[TrialSpec] = []

    def add(family: str, drawn: dict[str, Any], extra: dict[str, Any]) -> None:
        seed = int(rng.integers(0, 2**31))
        specs.append(TrialSpec(len(specs), family, drawn, base | {"seed": seed} | extra))

    names = list(DIRECTIONS)
    drawn: dict[str, Any]
    for i in range(config.pushes):
        if config.fixed_impulse_ns is None:
            direction = names[int(rng.integers(len(names)))]
            impulse = float(rng.uniform(0.0, config.max_impulse_ns))
        else:
            direction, impulse = ("left", "right")[i % 2], config.fixed_impulse_ns
        phase = float(rng.uniform())
        ux, uy = DIRECTIONS[direction]
        force = impulse / PUSH_DURATION_S
        push = PushSpec(
            t_s=start + phase * stride,
            force_n=[ux * force, uy * force, 0.0],
            duration_s=PUSH_DURATION_S,
        )
        drawn = {"direction": direction, "impulse_ns": impulse, "phase": phase}
        add("push", drawn, {"pushes": [push.model_dump()]})
    if config.mismatch:
        unit = qmc.LatinHypercube(d=len(MismatchSpec.RANGES), seed=rng).random(config.mismatch)
        for row in unit:
            sample = {
                name: float(r.low + u * (r.high - r.low))
                for u, (name, r) in zip(row, MismatchSpec.RANGES.items(), strict=True)
            }
            add("mismatch", dict(sample), {"mismatch": MismatchSpec(**sample).model_dump()})
    kinds = list(FaultKind)
    for i in range(config.faults):
        kind = kinds[i % len(kinds)]
        target = kind.targets[int(rng.integers(len(kind.targets)))]
        t_s = start + float(rng.uniform()) * stride
        drawn = {"kind": kind.value, "target": target, "t_s": t_s}
        add("fault", drawn, {"faults": [drawn]})
    return specs


def run_one(spec: TrialSpec) -> TrialOutcome:
    """Run one trial in a scratch folder (its recording is not kept)."""
    config = TrialConfig.model_validate(spec.config)
    with tempfile.TemporaryDirectory(prefix="exogait-robustness-") as scratch:
        try:
            m = run_trial(config, Path(scratch)).metrics
        except TrialError as exc:
            return TrialOutcome(spec, True, exc.t_s, None, error=str(exc))
    return TrialOutcome(
        spec,
        bool(m["fell"]),
        m["fall_time_s"],
        m.get("final_state"),
        list(m.get("safety_events", [])),
        int(m.get("nonfinite_commands", 0)),
    )


def run_campaign(
    specs: list[TrialSpec],
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[int, int, TrialOutcome], None] | None = None,
) -> list[TrialOutcome]:
    """Run every trial locally (``workers`` processes) or on the Dask scheduler at ``scheduler``;
    ``progress(done, total, outcome)`` after each. Outcomes come back in trial order."""
    outcomes: list[TrialOutcome] = []
    finished = _on_dask(specs, scheduler) if scheduler else _on_pool(specs, workers)
    for outcome in finished:
        outcomes.append(outcome)
        if progress is not None:
            progress(len(outcomes), len(specs), outcome)
    return sorted(outcomes, key=lambda o: o.spec.index)


def _on_pool(specs: list[TrialSpec], workers: int) -> Iterator[TrialOutcome]:
    if workers <= 1:
        yield from map(run_one, specs)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for future in as_completed([pool.submit(run_one, s) for s in specs]):
            yield future.result()


def _on_dask(specs: list[TrialSpec], scheduler: str) -> Iterator[TrialOutcome]:
    from distributed import Client
    from distributed import as_completed as dask_completed

    try:
        client = Client(scheduler, timeout="10s")
    except OSError as exc:
        raise CampaignError(f"--scheduler: cannot reach {scheduler}: {exc}") from None
    try:
        futures = client.map(run_one, specs, pure=False)
        for future in dask_completed(futures):
            yield future.result()
    finally:
        client.close()


def clopper_pearson_upper(failures: int, trials: int, confidence: float = CONFIDENCE) -> float:
    """One-sided upper confidence bound of a failure probability (exact binomial)."""
    if trials == 0:
        return 1.0
    if failures >= trials:
        return 1.0
    return float(beta.ppf(confidence, failures + 1, trials - failures))


def largest_survived_ns(impulses: list[float], survived: list[bool]) -> float | None:
    """The largest impulse J [N·s] such that the pushes of at most J were survived in at least
    `SURVIVAL_QUANTILE` of the trials (None when no push was)."""
    best = None
    order = np.argsort(impulses)
    kept = 0
    for count, k in enumerate(order, start=1):
        kept += int(survived[k])
        if kept >= SURVIVAL_QUANTILE * count:
            best = float(impulses[k])
    return best


def capture_point_bounds_ns(gait: GaitParameters) -> dict[str, float]:
    """m·ω·d per direction [N·s]: the impulse that moves the capture point of the standing body
    (nominal model) to the edge of its double-stance support polygon, d from the COM."""
    body = build_body()
    mass = body.total_mass_kg
    q0 = body.neutral_standing()
    data = body.model.createData()
    com = pin.centerOfMass(body.model, data, q0)
    omega = math.sqrt(GRAVITY_MPS2 / float(com[2]))
    half_length, half_width = body.foot.length_m / 2, body.foot.width_m / 2
    lateral = gait.foot_distance_m / 2 + half_width
    distances = {"forward": half_length, "backward": half_length, "left": lateral, "right": lateral}
    return {name: mass * omega * d for name, d in distances.items()}


def _detected(outcome: TrialOutcome) -> tuple[bool, float | None]:
    kind, t_s = outcome.spec.drawn["kind"], outcome.spec.drawn["t_s"]
    for event in outcome.safety_events:
        if event["kind"] == kind and event["t_s"] >= t_s - 1e-9:
            return True, event["t_s"] - t_s
    return False, None


def summarise(config: CampaignConfig, outcomes: list[TrialOutcome]) -> dict[str, Any]:
    """The campaign's figures (SI units)."""
    summary: dict[str, Any] = {"config": _config_json(config), "trials": len(outcomes)}
    for family in ("push", "mismatch", "fault"):
        group = [o for o in outcomes if o.spec.family == family]
        falls = sum(o.fell for o in group)
        summary[family] = {
            "trials": len(group),
            "falls": falls,
            "fall_rate": falls / len(group) if group else None,
            "fall_rate_upper_95": clopper_pearson_upper(falls, len(group)) if group else None,
            "errors": sum(o.error is not None for o in group),
            "nonfinite_commands": sum(o.nonfinite_commands for o in group),
        }
    pushes = [o for o in outcomes if o.spec.family == "push"]
    summary["push"]["largest_survived_95_ns"] = {
        name: largest_survived_ns(
            [o.spec.drawn["impulse_ns"] for o in pushes if o.spec.drawn["direction"] == name],
            [not o.fell for o in pushes if o.spec.drawn["direction"] == name],
        )
        for name in DIRECTIONS
    }
    summary["push"]["capture_point_bound_ns"] = capture_point_bounds_ns(config.gait)
    faults = [o for o in outcomes if o.spec.family == "fault"]
    latencies = []
    by_kind: dict[str, dict[str, int]] = {}
    for o in faults:
        found, latency = _detected(o)
        row = by_kind.setdefault(o.spec.drawn["kind"], {"trials": 0, "detected": 0, "falls": 0})
        row["trials"] += 1
        row["detected"] += int(found)
        row["falls"] += int(o.fell)
        if latency is not None:
            latencies.append(latency)
    summary["fault"]["by_kind"] = by_kind
    summary["fault"]["detected"] = sum(r["detected"] for r in by_kind.values())
    summary["fault"]["latency_max_s"] = max(latencies) if latencies else None
    nominal = [o for o in outcomes if not o.fell and o.spec.family != "fault"]
    summary["false_fall_alarms"] = sum(
        any(e["kind"] == "fall" for e in o.safety_events) for o in nominal
    )
    summary["outcomes"] = [_outcome_json(o) for o in outcomes]
    return summary


def _config_json(config: CampaignConfig) -> dict[str, Any]:
    out = asdict(config)
    out["gait"] = config.gait.model_dump()
    return out


def _outcome_json(o: TrialOutcome) -> dict[str, Any]:
    return {
        "index": o.spec.index,
        "family": o.spec.family,
        "drawn": o.spec.drawn,
        "fell": o.fell,
        "fall_time_s": o.fall_time_s,
        "final_state": o.final_state,
        "safety_events": o.safety_events,
        "nonfinite_commands": o.nonfinite_commands,
        "error": o.error,
    }


def summary_table(summary: dict[str, Any]) -> str:
    """The summary as a plain-text table (one line per figure)."""
    lines = ["family    trials  falls  fall rate  95% upper"]
    for family in ("push", "mismatch", "fault"):
        s = summary[family]
        if not s["trials"]:
            continue
        lines.append(
            f"{family:<9} {s['trials']:>6} {s['falls']:>6} {s['fall_rate']:>10.3f} "
            f"{s['fall_rate_upper_95']:>10.3f}"
        )
    push = summary["push"]
    if push["trials"]:
        lines.append("")
        lines.append("push direction  survived by 95 % [N·s]  capture-point bound m·ω·d [N·s]")
        for name in DIRECTIONS:
            best = push["largest_survived_95_ns"][name]
            shown = "-" if best is None else f"{best:.1f}"
            bound = push["capture_point_bound_ns"][name]
            lines.append(f"{name:<15} {shown:>22} {bound:>33.1f}")
    fault = summary["fault"]
    if fault["trials"]:
        lines.append("")
        lines.append("fault kind          trials  detected  falls")
        for kind, row in fault["by_kind"].items():
            lines.append(f"{kind:<19} {row['trials']:>6} {row['detected']:>9} {row['falls']:>6}")
        if fault["latency_max_s"] is not None:
            lines.append(f"largest detection latency {1e3 * fault['latency_max_s']:.1f} ms")
    lines.append("")
    lines.append(f"fall alarms on trials that did not fall: {summary['false_fall_alarms']}")
    return "\n".join(lines) + "\n"


def write_plots(summary: dict[str, Any], out_dir: Path) -> list[Path]:
    """Survived impulse by direction and phase, fall rates with bounds, mismatch samples."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    outcomes = summary["outcomes"]
    pushes = [o for o in outcomes if o["family"] == "push"]
    if pushes:
        fig, axes = plt.subplots(1, len(DIRECTIONS), figsize=(14, 3.6), sharey=True)
        for ax, name in zip(axes, DIRECTIONS, strict=True):
            rows = [o for o in pushes if o["drawn"]["direction"] == name]
            for fell, colour, label in (
                (False, "tab:green", "survived"),
                (True, "tab:red", "fell"),
            ):
                pts = [
                    (o["drawn"]["phase"], o["drawn"]["impulse_ns"])
                    for o in rows
                    if o["fell"] == fell
                ]
                if pts:
                    ax.scatter(*zip(*pts, strict=True), c=colour, s=18, label=label)
            bound = summary["push"]["capture_point_bound_ns"][name]
            ax.axhline(bound, color="k", ls="--", lw=1, label="m·ω·d")
            ax.set_title(name)
            ax.set_xlim(0.0, 1.0)
            ax.set_xlabel("phase of the stride (0-1)")
        axes[0].set_ylabel("push impulse [N·s]")
        axes[-1].legend(fontsize=8)
        fig.tight_layout()
        written.append(out_dir / "pushes.png")
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    families = [f for f in ("push", "mismatch", "fault") if summary[f]["trials"]]
    fig, ax = plt.subplots(figsize=(5, 3.4))
    rates = [summary[f]["fall_rate"] for f in families]
    uppers = [summary[f]["fall_rate_upper_95"] for f in families]
    ax.bar(families, rates, color="tab:blue", label="fall rate")
    above = np.subtract(uppers, rates)
    ax.errorbar(
        families, rates, yerr=[np.zeros(len(rates)), above], fmt="none", ecolor="k", capsize=6
    )
    ax.set_ylim(0, 1)
    ax.set_ylabel("falls / trials")
    ax.legend(fontsize=8)
    fig.tight_layout()
    written.append(out_dir / "fall_rates.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    samples = [o for o in outcomes if o["family"] == "mismatch"]
    if samples:
        names = list(MismatchSpec.RANGES)
        fig, axes = plt.subplots(1, len(names), figsize=(16, 3.2), sharey=True)
        for ax, name in zip(axes, names, strict=True):
            lo, hi = MismatchSpec.RANGES[name].low, MismatchSpec.RANGES[name].high
            values = [o["drawn"][name] for o in samples]
            colours = ["tab:red" if o["fell"] else "tab:green" for o in samples]
            ax.scatter(values, range(len(values)), c=colours, s=12)
            ax.set_xlim(lo, hi)
            ax.set_title(name.replace("_", " "), fontsize=7)
            ax.tick_params(labelsize=6)
        axes[0].set_ylabel("sample")
        fig.tight_layout()
        written.append(out_dir / "mismatch_samples.png")
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    return written

"""Time one tick of the reference generator (`ReferenceGenerator.step`) at the control period.

Plans the patent's walk (T_step 0.9 s, td 0.09 s, A 0.34 m, step 0.5 m) from the default body's
standing feet and times every `step()` call of the whole walk, then a walk with a parameter
change requested mid-step (the cross-fade costs a second preview product while it lasts), then
both with the planned angular momentum (`controller.momentum_plan`, the default body's model):
its construction runs the first pass and the inverse kinematics of the whole walk, and a change
plans the rest of the walk again. Prints the construction time and the median / 99th
percentile per tick in µs.

Usage: .venv/bin/python benchmarks/reference_step.py [--dt S] [--strides N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from controller.gait import GaitParameters
from controller.kinematics import NominalModel
from controller.momentum_plan import MomentumPlanner
from controller.references import ReferenceGenerator
from sim.body import build_body

SOLES_M = np.array([[0.068, 0.17, 0.0], [0.068, -0.17, 0.0]])
COM_HEIGHT_M = 0.86


def _time_walk(
    generator: ReferenceGenerator, change_at_s: float | None
) -> tuple[np.ndarray, float]:
    """Every step()'s time [µs], and the change's `request` [ms] (0 without one)."""
    ticks, request_ms = [], 0.0
    while not generator.finished:
        if change_at_s is not None and generator.t_s >= change_at_s:
            start = time.perf_counter()
            generator.request(GaitParameters(step_length_m=0.4, t_step_s=1.0))
            request_ms = (time.perf_counter() - start) * 1e3
            change_at_s = None
        start = time.perf_counter()
        generator.step()
        ticks.append(time.perf_counter() - start)
    return np.array(ticks) * 1e6, request_ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dt", type=float, default=0.001, help="tick [s] (default 0.001)")
    parser.add_argument("--strides", type=int, default=10, help="strides (default 10)")
    args = parser.parse_args()
    gait = GaitParameters(strides=args.strides)
    body = build_body()
    nominal = NominalModel(body.model)
    standing = body.neutral_standing()[7:]
    cases = [
        (f"{walk}{momentum}", change_at_s, momentum != "")
        for momentum in ("", ", planned momentum")
        for walk, change_at_s in (("plain walk", None), ("walk with a mid-step change", 6.3))
    ]
    for label, change_at_s, planned in cases:
        start = time.perf_counter()
        planner = MomentumPlanner(nominal, standing) if planned else None
        generator = ReferenceGenerator(gait, args.dt, SOLES_M, COM_HEIGHT_M, planner)
        built_ms = (time.perf_counter() - start) * 1e3
        ticks_us, request_ms = _time_walk(generator, change_at_s)
        change = f", request {request_ms:.0f} ms" if change_at_s is not None else ""
        print(
            f"{label}: construction {built_ms:.1f} ms (gains cached after the first){change}, "
            f"{len(ticks_us)} ticks at dt = {args.dt:g} s, step() median "
            f"{np.median(ticks_us):.1f} µs, p99 {np.percentile(ticks_us, 99):.1f} µs, "
            f"max {ticks_us.max():.0f} µs"
        )


if __name__ == "__main__":
    main()

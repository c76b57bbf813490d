"""The CoP/friction programme of the inverse dynamics (`controller.inner_loop._closest_feasible`).

The data are one tick of the patent's gait (step 0.5 m, seed 0, t = 2.875 s, the double stance
just after the first touchdown, both soles flat): the demanded independent accelerations and
internal wrenches x₀ (6 + 6, scaled as in `inverse_dynamics`) and the sole margins G x >= r
(22 rows: load, CoP, friction and torsion of both soles), recorded from `inverse_dynamics`.
The programme is feasible: Lawson and Hanson's least-distance programming (non-negative least
squares) finds a point meeting every row (margin >= -3e-11) at |x - x₀| = 43.6; the active set
returns one at 14.9 that misses a row by 3,893.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.inner_loop import _closest_feasible

CASE = Path(__file__).parent / "data" / "cop_programme_double_stance.npz"


@pytest.mark.xfail(
    strict=True,
    reason="issue 4 open: the primal active set stops with rows violated (here by 3,893: a sole "
    "load planned at -3.9 kN) on 87 of the first 3,300 ticks of the patent's gait and on 50 of "
    "10,490 ticks of the slow rehabilitation walk (worst -201). Solved exactly (Lawson-Hanson "
    "NNLS) nothing is violated, but the corner T_step 0.7 s / step 0.2 m / A 0.22 m / h_z 0.10 m "
    "then falls at 7.1 s and the patent's gait still falls at 4.35 s (README, issue 4)",
)
def test_the_cop_programme_returns_a_point_that_meets_every_margin() -> None:
    case = np.load(CASE)
    target, G, r = case["target"], case["G"], case["r"]
    x = _closest_feasible(target, G, r)
    assert (G @ x - r).min() >= -1e-6 * np.abs(r).max()

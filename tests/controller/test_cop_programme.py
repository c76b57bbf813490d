"""The CoP/friction programme of the inverse dynamics (`controller.inner_loop._closest_feasible`).

The data are one tick of the patent's gait (step 0.5 m, seed 0, t = 2.875 s, the double stance
just after the first touchdown, both soles flat): the demanded independent accelerations and
internal wrenches x₀ (6 + 6, scaled as in `inverse_dynamics`) and the sole margins G x >= r
(22 rows: load, CoP, friction and torsion of both soles), recorded from `inverse_dynamics`
when the yaw moment still had a constant bound (the wrench cone's rows came later).
The programme is feasible: Lawson and Hanson's least-distance programming (non-negative least
squares), which `_closest_feasible` is, finds a point meeting every row (margin >= -2e-13) at
|x - x₀| = 43.6; the primal active set it replaced returned one at 14.9 that missed a row by
3,893 (a sole load planned at -3.9 kN). An independent solve (SLSQP) finds the same optimum.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize, nnls

from controller import inner_loop
from controller.inner_loop import _closest_feasible

CASE = Path(__file__).parent / "data" / "cop_programme_double_stance.npz"


def _case() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    case = np.load(CASE)
    return case["target"], case["G"], case["r"]


def test_the_cop_programme_returns_a_point_that_meets_every_margin() -> None:
    target, G, r = _case()
    x = _closest_feasible(target, G, r)
    assert (G @ x - r).min() >= -1e-6 * np.abs(r).max()


def test_the_point_is_the_closest_one() -> None:
    """KKT: x - x₀ = Gᵀλ over the rows met with equality, λ >= 0; and SLSQP agrees."""
    target, G, r = _case()
    x = _closest_feasible(target, G, r)
    active = np.flatnonzero(G @ x - r < 1e-6 * np.abs(r).max())
    _, residual = nnls(G[active].T, x - target)  # λ >= 0 by construction
    assert residual <= 1e-6 * np.linalg.norm(x - target)
    independent = minimize(
        lambda z: float(np.sum((z - target) ** 2)),
        target,
        jac=lambda z: 2.0 * (z - target),
        constraints=[{"type": "ineq", "fun": lambda z: G @ z - r, "jac": lambda z: G}],
        method="SLSQP",
        options={"ftol": 1e-12, "maxiter": 500},
    )
    assert (G @ independent.x - r).min() >= -1e-6 * np.abs(r).max()
    assert np.linalg.norm(x - target) == pytest.approx(43.6, abs=0.05)
    assert np.linalg.norm(x - target) == pytest.approx(
        np.linalg.norm(independent.x - target), rel=1e-6
    )
    np.testing.assert_allclose(x, independent.x, atol=1e-6 * np.linalg.norm(x - target))


def test_an_infeasible_programme_returns_the_least_violation() -> None:
    """x₁ >= 1 and -x₁ >= 0 cannot both hold: the elastic point splits the violation."""
    G = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])
    r = np.array([1.0, 0.0, -1.0])
    x = _closest_feasible(np.array([3.0, 2.0]), G, r)
    np.testing.assert_allclose(x, [0.5, 2.0], atol=1e-5)


def test_at_the_iteration_limit_the_programme_still_returns_the_closest_point(monkeypatch) -> None:
    """`nnls` raises at its iteration limit; the bounded-variable fallback finds the same point."""
    monkeypatch.setattr(inner_loop, "NNLS_ITERATIONS_PER_SIZE", 0.1)  # 3 iterations: 11 needed
    target, G, r = _case()
    x = _closest_feasible(target, G, r)
    assert (G @ x - r).min() >= -1e-6 * np.abs(r).max()
    assert np.linalg.norm(x - target) == pytest.approx(43.6, abs=0.05)

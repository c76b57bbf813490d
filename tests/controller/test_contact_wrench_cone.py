"""The sole margins of the inverse dynamics' CoP programme are the contact wrench cone of the
usable sole: a wrench meets them exactly when four corner forces inside their friction pyramids
produce it (`controller.inner_loop._sole_margin_rows`)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from controller.inner_loop import SoleLimits, _sole_margin_rows

SOLES = SoleLimits(half_length_m=0.135, half_width_m=0.049)
X = SOLES.usable_fraction * SOLES.half_length_m
Y = SOLES.usable_fraction * SOLES.half_width_m
MU = SOLES.friction


def _corner_forces_exist(
    wrench: np.ndarray, corners: list[tuple[float, float]] | None = None
) -> bool:
    """Whether forces at ``corners`` (x, y) [m] (by default the usable box's four), each with
    |f_x|, |f_y| <= μ f_z, sum to ``wrench`` (f, m at the sole centre): a linear programme."""
    if corners is None:
        corners = [(sx * X, sy * Y) for sx in (-1, 1) for sy in (-1, 1)]
    n = len(corners)
    resultant = np.zeros((6, 3 * n))  # wrench of the corner forces (f_x, f_y, f_z each)
    for k, (px, py) in enumerate(corners):
        p = np.array([px, py, 0.0])
        resultant[:3, 3 * k : 3 * k + 3] = np.eye(3)
        resultant[3:, 3 * k : 3 * k + 3] = [[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]]
    pyramid = np.zeros((4 * n, 3 * n))
    for k in range(n):
        for j, (axis, sign) in enumerate(((0, 1), (0, -1), (1, 1), (1, -1))):
            pyramid[4 * k + j, 3 * k + axis] = sign
            pyramid[4 * k + j, 3 * k + 2] = -MU
    result = linprog(
        np.zeros(3 * n),
        A_ub=pyramid,
        b_ub=np.zeros(4 * n),
        A_eq=resultant,
        b_eq=wrench,
        bounds=[(None, None), (None, None), (0.0, None)] * n,
        method="highs",
    )
    return result.status == 0


def _moment(p: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Moment p × f [N·m] of force f [N] at p [m] about the sole centre."""
    return np.cross(p, f)


def test_the_margins_hold_exactly_when_corner_forces_can_carry_the_wrench() -> None:
    """800 wrenches of 1 kN with the CoP anywhere in the box, tangential forces up to μ f_z and
    yaw moments up to μ (X + Y) f_z: the rows and the corner programme agree on every one."""
    rows = _sole_margin_rows(SOLES)
    rng = np.random.default_rng(4)
    agree, feasible = 0, 0
    for _ in range(800):
        f_z = 1000.0
        cop = rng.uniform([-X, -Y], [X, Y])
        f_t = rng.uniform(-MU, MU, 2) * f_z
        force = np.array([f_t[0], f_t[1], f_z])
        moment = _moment(np.array([cop[0], cop[1], 0.0]), force)
        moment[2] = rng.uniform(-1.0, 1.0) * MU * (X + Y) * f_z
        wrench = np.concatenate([force, moment])
        by_rows = bool(np.all(rows @ wrench >= -1e-9))
        by_corners = _corner_forces_exist(wrench)
        agree += by_rows == by_corners
        feasible += by_corners
    assert agree == 800
    assert 100 <= feasible <= 700  # both sides of the cone's boundary are sampled


@pytest.mark.parametrize(
    ("cop", "bound"),
    [((0.0, 0.0), MU * (X + Y)), ((X, 0.0), MU * Y), ((0.0, Y), MU * X), ((X, Y), 0.0)],
    ids=["centre", "front-edge", "side-edge", "corner"],
)
def test_the_yaw_moment_allowed_shrinks_to_zero_at_a_corner(
    cop: tuple[float, float], bound: float
) -> None:
    """With no tangential force, |m_z| <= μ (X + Y) f_z at the centre, μ Y f_z on the front edge,
    μ X f_z on a side edge and 0 at a corner (per newton of load)."""
    rows = _sole_margin_rows(SOLES)
    force = np.array([0.0, 0.0, 1.0])
    moment = _moment(np.array([cop[0], cop[1], 0.0]), force)
    rest, yaw = rows[:, :5] @ np.concatenate([force, moment[:2]]), rows[:, 5]
    assert np.all(rest[yaw == 0.0] >= -1e-12)  # the CoP is inside the box
    largest_positive = np.min(rest[yaw < 0.0] / -yaw[yaw < 0.0])
    largest_negative = np.min(rest[yaw > 0.0] / yaw[yaw > 0.0])
    assert [largest_positive, largest_negative] == pytest.approx([bound, bound], abs=1e-12)


def _toe_forces_exist(wrench: np.ndarray) -> bool:
    """Whether forces at the toe line's two corners (half_length, ±Y) carry ``wrench``."""
    return _corner_forces_exist(wrench, [(SOLES.half_length_m, sy * Y) for sy in (-1, 1)])


def test_a_toe_lines_margins_hold_exactly_when_its_two_corners_can_carry_the_wrench() -> None:
    """A foot rolling on its toe line: the CoP on the line, anywhere across it."""
    rows = _sole_margin_rows(SOLES, toe=True)
    rng = np.random.default_rng(5)
    agree, feasible = 0, 0
    for _ in range(800):
        f_z = 1000.0
        force = np.array([*rng.uniform(-MU, MU, 2) * f_z, f_z])
        moment = _moment(np.array([SOLES.half_length_m, rng.uniform(-Y, Y), 0.0]), force)
        moment[2] += rng.uniform(-1.0, 1.0) * MU * Y * f_z
        wrench = np.concatenate([force, moment])
        by_corners = _toe_forces_exist(wrench)
        agree += bool(np.all(rows @ wrench >= -1e-9)) == by_corners
        feasible += by_corners
    assert agree == 800
    assert 100 <= feasible <= 700

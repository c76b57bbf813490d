"""The multibody share of the ZMP, computed from the planned motion (Kajita et al. 2003, stage 2).

The preview servo plans the COG on the cart-table model, p = c - z_c·c̈/g. The real centre of
pressure also moves with the rate of change of the body's angular momentum about its COG: along
the walk by d = -L̇_y / (m·g) [m] at a constant COG height. On the patent's gait d is 7.2 cm RMS
in single stance (+10 cm early, -9 cm late; measured on a run, seed 0), against a usable sole of
±11 cm: a plan without it leaves the stance CoP on the toe or heel edge a third of the time and
the COG on a ±2 cm limit cycle.

Kajita et al. plan twice: the first pass gives the whole-body motion, its multibody ZMP gives d,
and the second pass plans the COG for p_ref - d, so that the cart-table ZMP plus d lands where
the plan wants the CoP. Here the first pass is the reference generator's own run without d; its
references every `SAMPLE_S` (COG, trunk attitude, both sole poses, the nominal knee flexion) are
turned into joint motion by inverse kinematics on the controller's nominal model, and L_y of that
motion is differentiated (central differences) and smoothed over `SMOOTHING_S`.

The inverse kinematics is Gauss-Newton on weighted least squares over the 18 task rows (COG x y
z, trunk attitude, both sole positions and orientations) and 2 knee rows, θ_knee = the nominal
flexion, at `KNEE_WEIGHT` [m/rad], with the COG height at `COG_HEIGHT_WEIGHT` and the knees kept
at least `KNEE_MIN_RAD` flexed. Without the knee rows the swing knee snaps straight just before
touchdown (its reach is hypersensitive to the pelvis height there: 1 cm moves the knee 0.3 rad),
a 0.8 m spike in d that the real controller, whose knee rows keep the knee bent, never makes.
With them the planned d correlates 0.85 with the d measured on a run without it (patent's gait,
seed 0; 0.37 at knee weight 0.02). The price is a posture that gives way on the COG height (it
stands about 3 cm higher) and, around touchdown, on the soles (up to 3 cm): the motion is a
model of the walk, not its plan.

Sideways, d_y = L̇_x / (m·g) is left out: the planned one correlates only 0.44 with the measured
one, and with it two of the short-step corners (step 0.2 m, A 0.40 m, h_z 0.10 m, at T_step 0.7 and
1.4 s) fell; along the walk only, all eight walk.

Why not learn d while walking (tried first, `git show bd7947f:controller/momentum_zmp.py`): a d
learned from the run contains the balance feedback's own reaction and arrives a step late; each
learned variant lost a walk that works without it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
import pinocchio as pin

from controller.kinematics import KNEE_COLUMNS, NominalModel
from controller.preview import GRAVITY_MPS2

SAMPLE_S = 0.005  # spacing of the planned postures [s]
SMOOTHING_S = 0.025  # width of the moving average over d [s]
COG_HEIGHT_WEIGHT = 0.1
KNEE_WEIGHT = 0.1
KNEE_MIN_RAD = 0.05
INITIAL_KNEE_BEND_RAD = 0.3  # first guess of a standing posture: knees bent, off the singularity
MAX_ITERATIONS = 8
FIRST_ITERATIONS = 50
STEP_TOLERANCE = 1e-4  # largest joint change [rad or m] that ends the iterations (d within 0.3 mm)
REGULARISATION = 1e-8
_KNEE_Q = tuple(c + 1 for c in KNEE_COLUMNS)  # knee indices in q (the base takes 7, not 6)


class PlannedPosture(Protocol):
    """The references of one planned instant that fix the whole-body posture."""

    @property
    def t_s(self) -> float: ...  # plan time [s]

    @property
    def cog_m(self) -> np.ndarray: ...  # (3,) [m]

    @property
    def trunk_rpy_rad(self) -> np.ndarray: ...  # (3,) [rad]

    @property
    def sole_m(self) -> np.ndarray: ...  # (2, 3) [left, right] sole centres [m]

    @property
    def knee_nominal_rad(self) -> np.ndarray: ...  # (2,) knee flexion [rad]


class MomentumPlanner:
    """Turns planned references into d, the CoP shift of the planned angular momentum [m].

    nominal: the controller's nominal model (its `pin.Data` is not used: the planner keeps its
    own); standing_joints_rad: (12,) the posture the walk starts from (the first guess of the
    inverse kinematics).
    """

    def __init__(self, nominal: NominalModel, standing_joints_rad: np.ndarray) -> None:
        self.model = nominal.model
        self.data = self.model.createData()
        self.weight_n = nominal.total_mass_kg * GRAVITY_MPS2
        self.soles = nominal.sole_frames
        guess = pin.neutral(self.model)
        guess[7:] = standing_joints_rad
        for knee in _KNEE_Q:
            guess[knee] = max(guess[knee], INITIAL_KNEE_BEND_RAD)
            guess[knee - 1] -= guess[knee] / 2  # hip flexion and ankle dorsiflexion keep the
            guess[knee + 1] -= guess[knee] / 2  # sole flat and the trunk upright
        self._solved_t_s = np.zeros(1)  # plan times [s] of the last solve's postures
        self._solved = [guess]  # and their configurations
        self._weights = np.ones(20)
        self._weights[2] = COG_HEIGHT_WEIGHT
        self._weights[18:] = KNEE_WEIGHT

    def offsets_m(self, postures: Sequence[PlannedPosture], spacing_s: float) -> np.ndarray:
        """d (K, 2) [m] at K postures planned ``spacing_s`` [s] apart (K >= 2); along the walk
        only (the sideways share is left at 0, see the module docstring)."""
        configurations = self.solve(postures)
        momentum = [self._momentum_y(configurations, i, spacing_s) for i in range(len(postures))]
        rate = np.gradient(momentum, spacing_s)  # L̇_y [N·m]
        offsets = np.zeros((len(configurations), 2))
        offsets[:, 0] = _moving_average(-rate / self.weight_n, round(SMOOTHING_S / spacing_s))
        return offsets

    def solve(self, postures: Sequence[PlannedPosture]) -> list[np.ndarray]:
        """The configurations q [nq] of the postures, each solved from its predecessor; the first
        from the last solve's posture nearest in time (first: the standing guess), with more
        iterations."""
        nearest = int(np.argmin(np.abs(self._solved_t_s - postures[0].t_s)))
        out = [self._posture(postures[0], self._solved[nearest], FIRST_ITERATIONS)]
        for posture in postures[1:]:
            guess = out[-1]
            if len(out) > 1:  # extrapolated along the motion
                guess = pin.integrate(self.model, guess, pin.difference(self.model, out[-2], guess))
            out.append(self._posture(posture, guess, MAX_ITERATIONS))
        self._solved_t_s = np.array([posture.t_s for posture in postures])
        self._solved = out
        return out

    def _posture(self, posture: PlannedPosture, q: np.ndarray, iterations: int) -> np.ndarray:
        q = q.copy()
        trunk = pin.rpy.rpyToMatrix(*posture.trunk_rpy_rad)
        for _ in range(iterations):
            error, jacobian = self._tasks(posture, trunk, q)
            step = self._step(error, jacobian, q)
            q = pin.integrate(self.model, q, step)
            for knee in _KNEE_Q:
                q[knee] = max(q[knee], KNEE_MIN_RAD)
            if np.max(np.abs(step)) < STEP_TOLERANCE:
                break
        return q

    def _step(self, error: np.ndarray, jacobian: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The Gauss-Newton step; a knee at its bound that the step would straighten is held."""
        free = np.ones(self.model.nv, dtype=bool)
        while True:
            columns = jacobian[:, free]
            normal = columns.T @ columns + REGULARISATION * np.eye(int(free.sum()))
            step = np.zeros(self.model.nv)
            step[free] = np.linalg.solve(normal, columns.T @ error)
            held = [
                column
                for column, knee in zip(KNEE_COLUMNS, _KNEE_Q, strict=True)
                if free[column] and q[knee] <= KNEE_MIN_RAD + 1e-9 and step[column] < 0.0
            ]
            if not held:
                return step
            free[held] = False

    def _tasks(
        self, posture: PlannedPosture, trunk: np.ndarray, q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Weighted errors (20,) and their Jacobian (20, nv) at q, world-aligned frames."""
        model, data = self.model, self.data
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        com = pin.centerOfMass(model, data, q, False)
        base = data.oMi[1].rotation
        errors = [posture.cog_m - com, base @ pin.log3(base.T @ trunk)]
        rows = [
            pin.jacobianCenterOfMass(model, data, q, False),
            pin.getJointJacobian(model, data, 1, lwa)[3:],
        ]
        for frame, target in zip(self.soles, posture.sole_m, strict=True):
            placement = data.oMf[frame]
            errors += [
                target - placement.translation,
                placement.rotation @ pin.log3(placement.rotation.T),
            ]
            rows.append(pin.getFrameJacobian(model, data, frame, lwa))
        knee_rows = np.zeros((2, model.nv))
        knee_rows[[0, 1], list(KNEE_COLUMNS)] = 1.0
        errors.append(np.asarray(posture.knee_nominal_rad) - q[list(_KNEE_Q)])
        rows.append(knee_rows)
        return self._weights * np.concatenate(errors), self._weights[:, None] * np.vstack(rows)

    def _momentum_y(self, configurations: list[np.ndarray], i: int, spacing_s: float) -> float:
        """L_y about the COG [N·m·s] at posture i, its velocity from central differences."""
        before = configurations[max(i - 1, 0)]
        after = configurations[min(i + 1, len(configurations) - 1)]
        span = (min(i + 1, len(configurations) - 1) - max(i - 1, 0)) * spacing_s
        velocity = pin.difference(self.model, before, after) / span
        pin.computeCentroidalMomentum(self.model, self.data, configurations[i], velocity)
        return float(self.data.hg.angular[1])


def _moving_average(values: np.ndarray, width: int) -> np.ndarray:
    """values (K,) averaged over the ``width`` // 2 neighbours on each side (the ends repeated)."""
    half = width // 2
    padded = np.concatenate([np.repeat(values[0], half), values, np.repeat(values[-1], half)])
    return np.convolve(padded, np.ones(2 * half + 1) / (2 * half + 1), "valid")

"""The swinging leg's angular momentum in the ZMP plan: a per-step profile, learned while walking.

The preview servo plans the COG on the cart-table model, p = c - z_c·c̈/g. The real centre of
pressure also moves with the rate of change of the body's angular momentum about its COG, L̇:
along the walk by d = -L̇_y / (m·g) [m]. On the patent's gait (seed 0, 3 strides, measured) d is
7.2 cm RMS over single stance, +10 cm early in it and -9 cm late, against a usable sole of
±11 cm; of it, 4.6 cm RMS is the swinging leg's momentum (correlation 0.89 with the whole), 3.6
cm the trunk's and 1.0 cm the stance leg's. A plan that ignores it leaves the stance ankle's
CoP on the toe or the heel edge (beyond ±10 cm) a third of the time.

Kajita et al. (2003) correct it with a second preview pass over the multibody ZMP of the
planned motion. Here the swinging leg's share is measured instead — from the nominal model at
the estimated state, L̇ as a filtered derivative — and kept as a profile over the step (per
stance foot, in `BINS` bins of the step's fraction from its double stance to the next
touchdown, smoothed). At each step boundary the finished step's profile is averaged into that
foot's (weight `LEARNING_RATE`), and the servo plans the coming steps' COG for the ZMP
reference p_ref - d̂: the cart-table ZMP plus the leg's share lands where the plan wants the CoP.
The first and the last step (from and to rest) are neither learned from nor corrected; a change
of gait parameters keeps the profile (it is per step fraction) and it re-learns in a few steps.

What was tried first (patent's gait, seeds 0-4, 10 strides; the short-step corners, 2 strides):
the whole body's momentum, sideways as well (d_y = L̇_x / (m·g)), cut the COG error to 10-13 mm
but made the sway of two slow corners run away (T_step 1.4 s, step 0.2 m: A 0.40 m fell at
8.7 s, A 0.22 m / h_z 0.10 m at 9.9 s); the whole body's along the walk alone grew step by step
(d 6.2 -> 10.5 cm RMS: what the balance feedback does with the trunk is in it) and seed 0 fell at
7.5 s; the swinging leg's with its sideways share, seed 0 at 9.0 s, drifting sideways.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from controller.footsteps import Footstep

BINS = 60
LEARNING_RATE = 0.5  # weight of the newest step in a foot's profile
RATE_FILTER_S = 0.02  # time constant of the L̇ derivative filter [s]
SMOOTHING_BINS = 7  # width of the triangle a finished step's profile is smoothed with
GRAVITY_MPS2 = 9.81
_CENTRES = (np.arange(BINS) + 0.5) / BINS  # step fractions of the bins' centres


def _smoothed(profile: np.ndarray) -> np.ndarray:
    """The profile (BINS,) averaged over `SMOOTHING_BINS` neighbouring bins (a triangle; the
    ends repeated): a touchdown's impact is an impulse in L̇, not a shift of the CoP that a COG
    plan can or should make room for."""
    half = SMOOTHING_BINS // 2
    kernel = np.concatenate([np.arange(1, half + 2), np.arange(half, 0, -1)]).astype(float)
    padded = np.concatenate([np.repeat(profile[0], half), profile, np.repeat(profile[-1], half)])
    return np.convolve(padded, kernel / kernel.sum(), "valid")


def _corrected(step: Footstep | None) -> bool:
    """Whether the profile is learned from and applied to ``step``: all but the first and last."""
    return step is not None and step.index > 0 and not step.last


class MomentumZmpProfile:
    """Learns d̂ per stance foot over the step fraction and gives the ZMP corrections [m]."""

    def __init__(self, model: pin.Model, dt_s: float) -> None:
        self.model = model
        self.data = model.createData()
        self.dt_s = dt_s
        self.weight_n = float(sum(i.mass for i in model.inertias)) * GRAVITY_MPS2
        self.blend = dt_s / (RATE_FILTER_S + dt_s)
        self.profile = np.zeros((2, BINS))  # d̂ [m] by stance foot and bin
        self.learned = np.zeros(2, dtype=bool)
        # Each leg's first joint below the trunk: after computeCentroidalMomentum, data.h of a
        # joint is the momentum of the subtree it carries (the whole leg), in its own frame.
        self._leg_roots = tuple(
            next(
                j
                for j in range(2, model.njoints)
                if model.parents[j] == 1 and model.names[j].endswith(side)
            )
            for side in ("_l", "_r")
        )
        self._step: Footstep | None = None
        self._sum = np.zeros(BINS)
        self._count = np.zeros(BINS)
        self._momentum: float | None = None  # the swinging leg's L_y about the COG [N·m·s]
        self._rate_nm = 0.0  # its filtered rate L̇_y [N·m]

    def offset_m(self) -> float:
        """The swinging leg's share d of the CoP at the last tick [m]."""
        return -self._rate_nm / self.weight_n

    def leg_momentum(self, q: np.ndarray, v: np.ndarray, foot: int) -> float:
        """L_y [N·m·s] of the leg of ``foot`` about the whole body's COG (world frame)."""
        pin.computeCentroidalMomentum(self.model, self.data, q, v)
        root = self._leg_roots[foot]
        h = self.data.oMi[root].act(self.data.h[root])  # at the world origin
        com, linear = self.data.com[0], h.linear
        return float(h.angular[1] - (com[2] * linear[0] - com[0] * linear[2]))

    def observe(self, q: np.ndarray, v: np.ndarray, step: Footstep | None, t_s: float) -> bool:
        """Add the tick at plan time ``t_s`` [s] of ``step`` (None: not stepping), at the
        estimated state q [nq], v [nv]; True when a step has just been learned, so the
        corrections changed."""
        changed = False
        if step is not self._step:
            changed = self._finish()
            self._step = step if _corrected(step) else None
            self._momentum, self._rate_nm = None, 0.0
        if self._step is None:
            return changed
        momentum = self.leg_momentum(q, v, self._step.foot)
        if self._momentum is not None:
            rate = (momentum - self._momentum) / self.dt_s
            self._rate_nm += self.blend * (rate - self._rate_nm)
        self._momentum = momentum
        fraction = (t_s - self._step.t_start_s) / self._step.duration_s
        k = min(max(int(fraction * BINS), 0), BINS - 1)
        self._sum[k] += self.offset_m()
        self._count[k] += 1
        return changed

    def _finish(self) -> bool:
        """Average the step just ended into its stance foot's profile (if it filled every bin)."""
        learned = self._step is not None and bool(self._count.all())
        if self._step is not None and learned:
            foot = self._step.support_foot
            rate = LEARNING_RATE if self.learned[foot] else 1.0
            self.profile[foot] += rate * (_smoothed(self._sum / self._count) - self.profile[foot])
            self.learned[foot] = True
        self._sum[:] = 0.0
        self._count[:] = 0.0
        return learned

    def corrections_m(self, t_s: np.ndarray, footsteps: list[Footstep]) -> np.ndarray:
        """d̂ (K, 2) [m] (y = 0) at the plan times ``t_s`` (K,) [s]: the profile of each step's
        stance foot (linear between the bins' centres), zero outside the corrected steps and for
        a foot not learned yet."""
        out = np.zeros((len(t_s), 2))
        for step in footsteps:
            foot = step.support_foot
            if not (_corrected(step) and self.learned[foot]):
                continue
            inside = (t_s >= step.t_start_s) & (t_s < step.t_land_s)
            fraction = (t_s[inside] - step.t_start_s) / step.duration_s
            out[inside, 0] = np.interp(fraction, _CENTRES, self.profile[foot])
        return out

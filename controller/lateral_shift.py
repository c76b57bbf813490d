"""Lateral step adjustment: the plan follows the body's slow sideways drift.

A sole's usable width is ±3.9 cm, and in single stance its centre of pressure rides on the
outer edge for most of the patent's gait (the swinging 27 kg leg pulls the multibody ZMP
outwards of the cart-table one), so the stance foot cannot pull back a COG that has drifted
sideways; a drift of 2-4 cm, from sensor noise or a model the plant does not match, grew from
step to step until a lift-off left the COG outside the next foot (the patent's gait fell after
6 strides at seed 1).

People correct that with where they put the next foot. Here the whole remaining plan — COG and
ZMP references and the swing foot's target — is shifted sideways by an offset that follows the
lateral divergent component of motion (capture point, ξ = c + ċ/ω) of the body against the
shifted plan, bounded by `LIMIT_M`: a first-order lag of time constant `TIME_CONSTANT_S` + 1/ω
(2.3 s on the patent's gait: the shifted plan's capture point moves with the offset's rate).
The next foot then lands under the body instead of where the body should have been; what the
feedback corrects faster than that is left to it. The plan is unchanged in x: a straight walk
does not mind where it is sideways. The walking controller updates the offset only while a
next foot is to be placed: in the final stop, a moving COG reference rocked the body from foot
to foot until it fell (seed 0, at 23.9 s of 24). With 0.5 s instead of 2 s the offset chased
an outward drift off the stance foot.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from controller.references import ReferenceSample

TIME_CONSTANT_S = 2.0
LIMIT_M = 0.15


class LateralShift:
    """The plan's lateral offset [m] and its rate [m/s]."""

    def __init__(self, dt_s: float, omega_per_s: float) -> None:
        self.dt_s = dt_s
        self.omega_per_s = omega_per_s
        self.offset_m = 0.0
        self.rate_mps = 0.0

    def update(self, ref: ReferenceSample, cog_m: np.ndarray, cog_velocity_mps: np.ndarray) -> None:
        """One tick: the offset follows the lateral capture-point error against ``ref``, the
        shifted plan (`shifted`), from the estimated COG [m] and its velocity [m/s]."""
        measured = cog_m[1] + cog_velocity_mps[1] / self.omega_per_s
        planned = ref.cog_m[1] + ref.cog_velocity_mps[1] / self.omega_per_s
        self.rate_mps = (measured - planned) / TIME_CONSTANT_S
        offset = self.offset_m + self.rate_mps * self.dt_s
        self.offset_m = min(max(offset, -LIMIT_M), LIMIT_M)

    def shifted(self, ref: ReferenceSample) -> ReferenceSample:
        """``ref`` with its COG, ZMP and sole references moved sideways by the offset."""
        shift = np.array([0.0, self.offset_m, 0.0])
        rate = np.array([0.0, self.rate_mps, 0.0])
        return replace(
            ref,
            cog_m=ref.cog_m + shift,
            cog_velocity_mps=ref.cog_velocity_mps + rate,
            zmp_ref_m=ref.zmp_ref_m + shift[:2],
            sole_m=ref.sole_m + shift,
            sole_velocity_mps=ref.sole_velocity_mps + rate,
        )

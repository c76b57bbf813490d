"""The smooth blend used wherever one signal fades into another (plans, phase switches, ramps)."""

from __future__ import annotations

from typing import TypeVar

import numpy as np

Blend = TypeVar("Blend", float, np.ndarray)


def smoothstep(s: Blend) -> tuple[Blend, Blend]:
    """(3s² - 2s³, its derivative d/ds) with s clipped to [0, 1]; floats or arrays.

    Value and slope are continuous, with zero slope at both ends.
    """
    if isinstance(s, float | int):  # one number: no numpy call (this runs several times a tick)
        x = min(max(s, 0.0), 1.0)
        return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)
    c = np.minimum(np.maximum(s, 0.0), 1.0)  # np.clip's values, without its dispatch
    return c * c * (3.0 - 2.0 * c), 6.0 * c * (1.0 - c)

"""The EMG processing chain: raw surface EMG of antagonist pairs -> patient torque τ_EMG [N·m].

Per channel (24: the "+" and "-" muscle groups of each joint, channel 2·j and 2·j + 1):

1. rectification: |x|·sqrt(π/2), which for the zero-mean Gaussian surface EMG is an unbiased
   sample of its standard deviation;
2. envelope: two identical first-order low-passes in cascade (cut-off ``cutoff_hz``, critically
   damped second order): smooth enough to average the carrier, fast enough for gait;
3. noise floor: the amplifier's rest level is removed in quadrature, e = sqrt(max(s² - r², 0));
4. calibrated map: τ_EMG,j = k_+ e_+ - k_- e_- with k from a calibration (`calibrate`).

The controller only ever sees τ_EMG, never the patient's true torque.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.messages import N_JOINTS

N_EMG = 2 * N_JOINTS
RECTIFIED_TO_STD = float(np.sqrt(np.pi / 2.0))
DEFAULT_CUTOFF_HZ = 6.0


class EmgCalibrationError(ValueError):
    """A calibration that cannot map EMG to torque (no contraction above the rest level)."""

    def __init__(self, message: str, channels: list[int]) -> None:
        super().__init__(message)
        self.channels = channels


@dataclass(frozen=True)
class EmgCalibration:
    """Rest level [V] and gain [N·m/V] of each of the 24 channels."""

    rest_v: np.ndarray  # (24,)
    torque_per_v: np.ndarray  # (24,)


def envelope(raw_v: np.ndarray, dt_s: float, cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> np.ndarray:
    """(T, 24) envelopes [V] of raw EMG (T, 24), starting from 0 (offline, for calibration)."""
    chain = EmgProcessor(EmgCalibration(np.zeros(N_EMG), np.zeros(N_EMG)), dt_s, cutoff_hz)
    return np.array([chain.smooth(x) for x in raw_v])


def calibrate(
    rest_v: np.ndarray, contraction_v: np.ndarray, torque_nm: float, dt_s: float
) -> EmgCalibration:
    """Calibration from a rest recording and an isometric one per direction.

    ``rest_v`` (T, 24) is recorded relaxed; ``contraction_v`` (2, T, 24) while every joint holds
    +``torque_nm`` (block 0) and then -``torque_nm`` (block 1). The steady envelopes (second
    half of each block) give per joint k_+ e_+ - k_- e_- = ±torque, two equations for k_+, k_-.
    """
    half = len(rest_v) // 2
    rest = envelope(rest_v, dt_s)[half:].mean(axis=0)
    levels = []
    for block in contraction_v:
        steady = envelope(block, dt_s)[len(block) // 2 :].mean(axis=0)
        levels.append(np.sqrt(np.maximum(steady**2 - rest**2, 0.0)))
    gains = np.zeros(N_EMG)
    bad = []
    for j in range(N_JOINTS):
        e = np.array(
            [[levels[0][2 * j], -levels[0][2 * j + 1]], [levels[1][2 * j], -levels[1][2 * j + 1]]]
        )
        if abs(np.linalg.det(e)) < 1e-18:
            bad.append(j)
            continue
        gains[2 * j : 2 * j + 2] = np.linalg.solve(e, [torque_nm, -torque_nm])
    if bad:
        raise EmgCalibrationError(f"EMG calibration: no contraction seen on joints {bad}", bad)
    return EmgCalibration(rest, gains)


class EnvelopeFilter:
    """Two first-order low-passes in series at ``cutoff_hz`` [Hz], one tick of ``dt_s`` [s] per
    `update`: the EMG envelope's filter, and the filter of whatever is compared with it."""

    def __init__(self, size: int, dt_s: float, cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> None:
        self.blend = 1.0 - np.exp(-2.0 * np.pi * cutoff_hz * dt_s)
        self.stage_1 = np.zeros(size)
        self.stage_2 = np.zeros(size)

    @property
    def output(self) -> np.ndarray:
        """The filtered signal (size,) (the filter's own array: copy it to keep it)."""
        return self.stage_2

    def update(self, sample: np.ndarray) -> np.ndarray:
        """`output` after this tick's sample (size,)."""
        self.stage_1 += self.blend * (sample - self.stage_1)
        self.stage_2 += self.blend * (self.stage_1 - self.stage_2)
        return self.stage_2


class EmgProcessor:
    """Rectify, envelope and map one tick of raw EMG (24,) [V] to τ_EMG (12,) [N·m]."""

    def __init__(
        self, calibration: EmgCalibration, dt_s: float, cutoff_hz: float = DEFAULT_CUTOFF_HZ
    ) -> None:
        self.calibration = calibration
        self.filter = EnvelopeFilter(N_EMG, dt_s, cutoff_hz)

    def smooth(self, raw_v: np.ndarray) -> np.ndarray:
        """Envelope (24,) [V] after this tick's sample."""
        return self.filter.update(RECTIFIED_TO_STD * np.abs(raw_v)).copy()

    def update(self, raw_v: np.ndarray) -> np.ndarray:
        """τ_EMG (12,) [N·m] after this tick's sample."""
        level = self.smooth(raw_v)
        rest = self.calibration.rest_v
        active = np.sqrt(np.maximum(level**2 - rest**2, 0.0)) * self.calibration.torque_per_v
        return active[0::2] - active[1::2]

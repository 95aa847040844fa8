"""Joint position measurement like a digital drive's: quantised positions, velocity by
differencing.

The plant's exact ``q`` is rounded to the encoder's resolution (``resolution_rad``,
the size of one count at the link side); the velocity the controller gets is the
backward difference of two successive quantised positions over the sample period,
``(q_k − q_{k−1}) / Δt``, as a drive that measures only positions reports it. So the
velocity signal carries the quantisation as noise of amplitude ``resolution / Δt`` and
lags the true velocity by half a sample. A resolution of 0 keeps exact positions and
still differentiates them (the lag without the noise).

The first sample after a reset reports zero velocity (there is no previous position).
"""
from __future__ import annotations

import numpy as np

from ..errors import ConfigError


class EncoderModel:
    """Quantise and differentiate joint positions (see the module docstring)."""

    def __init__(self, resolution_rad: float, sample_period_s: float):
        if not (np.isfinite(resolution_rad) and resolution_rad >= 0.0):
            raise ConfigError(f"encoder resolution must be finite and >= 0 rad, got {resolution_rad!r}")
        if not (np.isfinite(sample_period_s) and sample_period_s > 0.0):
            raise ConfigError(f"encoder sample period must be finite and > 0 s, got {sample_period_s!r}")
        self.resolution_rad = float(resolution_rad)
        self.sample_period_s = float(sample_period_s)
        self._last_q: np.ndarray | None = None

    def reset(self) -> None:
        self._last_q = None

    def quantise(self, q_rad) -> np.ndarray:
        q = np.asarray(q_rad, dtype=float)
        if self.resolution_rad == 0.0:
            return q.copy()
        return np.round(q / self.resolution_rad) * self.resolution_rad

    def measure(self, q_rad) -> tuple[np.ndarray, np.ndarray]:
        """(measured position, differenced velocity) of one sample."""
        q = self.quantise(q_rad)
        if self._last_q is None or self._last_q.shape != q.shape:
            velocity = np.zeros_like(q)
        else:
            velocity = (q - self._last_q) / self.sample_period_s
        self._last_q = q
        return q, velocity

"""Joint velocity estimate for ``joint_states``: FRI sends positions only.

Backward difference of the measured positions over the robot's own time stamps,
then a first-order low-pass (exponential smoothing)::

    v_raw[k] = (q[k] − q[k−1]) / Δt[k]
    v[k]     = v[k−1] + α (v_raw[k] − v[k−1]),   α = 1 − exp(−2π f_c Δt[k])

with cut-off ``f_c`` (Hz). Δt comes from the monitoring time stamps; when they are
missing, not increasing, or a gap is longer than ``max_gap_s`` (lost messages, a
restarted session) the filter restarts: the first sample after a (re)start
reports zero velocity. At f_c = 50 Hz the phase lag at 5 Hz is ~6° and the
position-quantisation noise of the encoders is attenuated about tenfold at
the 1 kHz Nyquist band.
"""
from __future__ import annotations

import math

import numpy as np

from ...errors import ConfigError


class VelocityFilter:
    def __init__(self, size: int, cutoff_hz: float = 200.0, max_gap_s: float = 0.05):
        if not (math.isfinite(cutoff_hz) and cutoff_hz > 0):
            raise ConfigError(f"velocity filter cut-off must be > 0 Hz, got {cutoff_hz!r}")
        if not (math.isfinite(max_gap_s) and max_gap_s > 0):
            raise ConfigError(f"velocity filter max gap must be > 0 s, got {max_gap_s!r}")
        self.size = int(size)
        self.cutoff_hz = float(cutoff_hz)
        self.max_gap_s = float(max_gap_s)
        self.reset()

    def reset(self) -> None:
        self._q = None
        self._t = None
        self._v = np.zeros(self.size)

    def update(self, q_rad, t_s: float) -> np.ndarray:
        """The velocity estimate (rad/s) after position sample ``q_rad`` taken at ``t_s``."""
        q = np.asarray(q_rad, dtype=float)
        if self._q is None or self._t is None or not np.all(np.isfinite(q)):
            self._restart(q, t_s)
            return self._v.copy()
        dt = t_s - self._t
        if not (0.0 < dt <= self.max_gap_s):
            self._restart(q, t_s)
            return self._v.copy()
        raw = (q - self._q) / dt
        alpha = 1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * dt)
        self._v = self._v + alpha * (raw - self._v)
        self._q, self._t = q, t_s
        return self._v.copy()

    def _restart(self, q: np.ndarray, t_s: float) -> None:
        self._q = q if np.all(np.isfinite(q)) else None
        self._t = t_s
        self._v = np.zeros(self.size)

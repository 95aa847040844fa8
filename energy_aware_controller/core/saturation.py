"""Per-joint torque saturation (the last stage of eq. 2's command)."""
from __future__ import annotations

import numpy as np


def saturate_torque_nm(torque_nm: np.ndarray, limit_nm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clip each joint torque to ±limit; returns (clipped torque, bool mask of clipped joints)."""
    clipped = np.clip(torque_nm, -limit_nm, limit_nm)
    return clipped, clipped != torque_nm

"""Shared test fixtures: model paths and small builders (no ROS)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
IIWA_CONFIG = REPO / "config" / "iiwa7.yaml"


def panda_urdf() -> Path:
    """example-robot-data's Panda, installed by the cmeel wheel."""
    import site

    for base in [*site.getsitepackages()]:
        path = Path(base) / "cmeel.prefix" / "share" / "example-robot-data" / "robots" / "panda_description" \
            / "urdf" / "panda.urdf"
        if path.is_file():
            return path
    raise FileNotFoundError("example-robot-data's panda.urdf not found")


def random_configuration(rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray,
                         margin: float = 0.3) -> np.ndarray:
    return rng.uniform(lower + margin, upper - margin)


def random_spd(rng: np.random.Generator, scale: float, anisotropy: float = 3.0) -> np.ndarray:
    """A random symmetric positive definite 3x3 with eigenvalues in [scale, anisotropy*scale]."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q @ np.diag(rng.uniform(scale, anisotropy * scale, 3)) @ q.T

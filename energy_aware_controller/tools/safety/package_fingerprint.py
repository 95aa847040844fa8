"""The package fingerprint: two processes with the same one compute the same metrics for a case."""
from __future__ import annotations

import hashlib
import platform
from functools import lru_cache
from pathlib import Path

import energy_aware_controller

_PACKAGE_ROOT = Path(energy_aware_controller.__file__).resolve().parent  # every subpackage's sources
# libraries whose arithmetic is in a case's numbers
_NUMERIC_LIBRARIES = ("numpy", "numba", "llvmlite", "mujoco", "pin")


@lru_cache(maxsize=1)
def package_fingerprint() -> str:
    """sha256 over this package's Python sources and packaged data (URDF, config) and the
    versions of Python and of the numeric libraries: two processes with the same
    fingerprint compute the same metrics for a case."""
    from importlib.metadata import PackageNotFoundError, version

    digest = hashlib.sha256(f"python {platform.python_version()}\n".encode())
    for name in _NUMERIC_LIBRARIES:
        try:
            digest.update(f"{name} {version(name)}\n".encode())
        except PackageNotFoundError:
            digest.update(f"{name} absent\n".encode())
    for path in fingerprint_files():
        relative = path.relative_to(_PACKAGE_ROOT).as_posix() if path.is_relative_to(_PACKAGE_ROOT) else path.name
        digest.update(relative.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def fingerprint_files() -> list[Path]:
    """The files the fingerprint hashes: every Python source of the package, the URDF and
    the controller's configuration."""
    from ...description import config_path, iiwa7_urdf_path

    return sorted(_PACKAGE_ROOT.rglob("*.py")) + [Path(iiwa7_urdf_path()), Path(config_path("iiwa7.yaml"))]

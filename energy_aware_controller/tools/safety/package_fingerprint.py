"""The package fingerprint: two processes with the same one compute the same metrics for a case."""
from __future__ import annotations

import hashlib
import platform
from functools import lru_cache
from pathlib import Path

_PACKAGE_ROOT = Path(__file__).resolve().parents[1]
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
    from ...description import config_path, iiwa7_urdf_path

    files = sorted(_PACKAGE_ROOT.rglob("*.py")) + [Path(iiwa7_urdf_path()), Path(config_path("iiwa7.yaml"))]
    for path in files:
        relative = path.relative_to(_PACKAGE_ROOT).as_posix() if path.is_relative_to(_PACKAGE_ROOT) else path.name
        digest.update(relative.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]

"""Where the packaged robot description and configuration files live.

Works from the source tree and from an installed (colcon / ament) package.
"""
from __future__ import annotations

from pathlib import Path

PACKAGE_NAME = "energy_aware_controller"
_SOURCE_ROOT = Path(__file__).resolve().parents[1]


def share_directory() -> Path:
    """The package's share directory (source tree first, then the ament index)."""
    if (_SOURCE_ROOT / "package.xml").is_file() and (_SOURCE_ROOT / "urdf").is_dir():
        return _SOURCE_ROOT
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError as exc:  # pragma: no cover - only without ament_index
        raise FileNotFoundError(
            f"cannot locate the {PACKAGE_NAME} share directory: not in a source tree "
            "and ament_index_python is not importable"
        ) from exc
    return Path(get_package_share_directory(PACKAGE_NAME))


def iiwa7_urdf_path() -> Path:
    """The KUKA LBR iiwa 7 R800 URDF shipped with the package."""
    return share_directory() / "urdf" / "iiwa7.urdf"


def config_path(name: str) -> Path:
    """A file under the package's config/ directory, e.g. ``config_path("iiwa7.yaml")``."""
    return share_directory() / "config" / name


def resolve_urdf(path: str | Path | None) -> Path:
    """An explicit URDF path, or the packaged iiwa 7 when ``path`` is empty/None.

    Raises:
        FileNotFoundError: the given file does not exist.
    """
    if path is None or str(path) == "":
        return iiwa7_urdf_path()
    resolved = Path(path).expanduser()
    if not resolved.is_absolute() and not resolved.exists():
        candidate = share_directory() / resolved
        if candidate.exists():
            resolved = candidate
    if not resolved.is_file():
        raise FileNotFoundError(f"robot description file not found: {str(path)!r}")
    return resolved

"""Reading the package's YAML files (configuration, experiments, trajectories)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from ..errors import ConfigError


def read_yaml(path: str | Path, what: str) -> Any:
    """The parsed content of a YAML file; ``what`` names the kind of file in errors.

    Raises:
        ConfigError: the file cannot be read, or is not valid YAML (naming the file).
    """
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read {what} file {str(path)!r}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{what} file {str(path)!r} is not valid YAML: {exc}") from None


def read_yaml_mapping(path: str | Path, what: str) -> dict:
    """:func:`read_yaml`, requiring a mapping at the top level."""
    document = read_yaml(path, what)
    if not isinstance(document, dict):
        raise ConfigError(f"{what} file {str(Path(path))!r} must be a mapping, got {type(document).__name__}")
    return document

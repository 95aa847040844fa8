"""Where a recording goes: the ``output_path`` parameter turned into one ``.mcap`` file."""
from __future__ import annotations

import datetime as _dt
from pathlib import Path

from energy_aware_controller.recording.mcap_file import RecordingError

FILE_PREFIX = "eac_"


def timestamped_name(now: _dt.datetime | None = None) -> str:
    """``eac_YYYYmmdd_HHMMSS.mcap`` (local time)."""
    return f"{FILE_PREFIX}{(now or _dt.datetime.now()).strftime('%Y%m%d_%H%M%S')}.mcap"


def resolve_output_path(value: str, overwrite: bool = False,
                        now: _dt.datetime | None = None) -> Path:
    """The file to record to, with its directory created.

    * ``""``: a timestamped file in the current directory;
    * an existing directory, or a path ending in ``/``: a timestamped file in it;
    * anything else: that file, with ``.mcap`` appended if it has another suffix
      (readers pick the storage format by the suffix).

    Raises:
        RecordingError: the directory cannot be created, or the file exists and
            ``overwrite`` is false.
    """
    raw = str(value).strip()
    path = Path(raw).expanduser() if raw else Path.cwd()
    if not raw or raw.endswith("/") or path.is_dir():
        path = path / timestamped_name(now)
    elif path.suffix != ".mcap":
        path = path.with_name(path.name + ".mcap")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RecordingError(f"cannot create the directory of recording file {str(path)!r}: "
                             f"{exc.strerror or exc}") from None
    if path.exists() and not overwrite:
        raise RecordingError(f"recording file {str(path)!r} exists already "
                             "(set overwrite:=true to replace it)")
    return path.resolve()

"""The MuJoCo viewer of a running simulation (ROS-free): opened only where a display
works, synchronised at most 30 times a second of wall time, dropped when its window
is closed."""
from __future__ import annotations

import time
from typing import Callable

SYNC_PERIOD_S = 1.0 / 30.0


def display_problem() -> str:
    """Why the MuJoCo viewer cannot open here ('' if it can): GLFW is tried first, because
    MuJoCo's own failure to initialise it ends the process before Python sees an error."""
    try:
        import glfw
    except ImportError as exc:
        return f"no GLFW: {exc}"
    import warnings

    with warnings.catch_warnings(record=True) as caught:  # glfw reports its errors as warnings
        warnings.simplefilter("always")
        try:
            ok = glfw.init()
        except Exception as exc:  # noqa: BLE001 - any GLFW failure means no viewer
            return f"could not initialize GLFW: {exc}"
    if not ok:
        details = "; ".join(str(w.message) for w in caught)
        return "could not initialize GLFW" + (f": {details}" if details else " (no display?)")
    glfw.terminate()
    return ""


class SimViewer:
    """A passive viewer of ``model``/``data``; :meth:`open` returns None (and says why
    through ``warn``/``error``) where none can open."""

    def __init__(self, handle, info: Callable[[str], None]):
        self._handle = handle
        self._info = info
        self._last_sync = 0.0

    @classmethod
    def open(cls, model, data, info: Callable[[str], None], warn: Callable[[str], None],
             error: Callable[[str], None]) -> "SimViewer | None":
        problem = display_problem()
        if problem:
            warn(f"viewer requested but unavailable ({problem}); running headless")
            return None
        try:
            import mujoco.viewer

            return cls(mujoco.viewer.launch_passive(model, data), info)
        except Exception as exc:  # no display, no GL: stay headless
            error(f"viewer requested but unavailable ({exc}); running headless")
            return None

    def sync(self) -> bool:
        """Show the current data (at most every :data:`SYNC_PERIOD_S`); False once the
        window was closed (the viewer is then no more)."""
        now = time.monotonic()
        if now - self._last_sync < SYNC_PERIOD_S:
            return True
        self._last_sync = now
        if not self._handle.is_running():
            self._info("viewer closed; running headless")
            return False
        self._handle.sync()
        return True

    def close(self) -> None:
        self._handle.close()

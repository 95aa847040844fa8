"""Child node processes, each in its own process group, always stopped by group id."""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Sequence

PACKAGE = "energy_aware_controller"


def executable(name: str) -> Path:
    """The installed console script ``<prefix>/lib/energy_aware_controller/<name>``."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE / name
    if not path.is_file():
        raise FileNotFoundError(f"executable {name!r} not installed at {path}; run scripts/setup")
    return path


class Child:
    """One running node; its output goes to ``log_path``."""

    def __init__(self, name: str, args: Sequence[str], log_path: Path):
        self.name = name
        self.log_path = log_path
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
        log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(log_path, "wb") as log:
            self.popen = subprocess.Popen([str(executable(name)), *args], stdout=log, stderr=subprocess.STDOUT,
                                          env=env, start_new_session=True)

    def alive(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        return self.log_path.read_text(errors="replace")

    def _signal(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.popen.pid, sig)

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGINT the group, then SIGTERM, then SIGKILL; returns the exit code."""
        for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.popen.poll() is not None:
                break
            self._signal(sig)
            try:
                self.popen.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        self._signal(signal.SIGKILL)  # anything the node left in its group
        return self.popen.poll()


class Children:
    """Started children, stopped in reverse order of start (a context manager)."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.started: list[Child] = []

    def start(self, name: str, args: Sequence[str], tag: str = "") -> Child:
        child = Child(name, args, self.log_dir / f"{tag or name}-{time.strftime('%H%M%S')}.log")
        self.started.append(child)
        return child

    def stop(self, child: Child) -> int | None:
        code = child.stop()
        if child in self.started:
            self.started.remove(child)
        return code

    def __enter__(self) -> "Children":
        return self

    def __exit__(self, *exc) -> None:
        while self.started:
            self.started.pop().stop()

"""Start package executables as child processes and always stop them by process group.

Every test that runs a node uses :func:`running_node` (a context manager) so that the
node is terminated (SIGINT, then SIGTERM, then SIGKILL) with its whole process group,
even when the test fails, and nothing is left to disturb the next test or CI.
"""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Iterator, Sequence

PACKAGE = "energy_aware_controller"


def executable(name: str) -> Path:
    """Path of an installed console script: <prefix>/lib/energy_aware_controller/<name>."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE / name
    if not path.is_file():
        raise FileNotFoundError(f"executable {name!r} not installed at {path}; run scripts/setup")
    return path


class NodeProcess:
    """A running node; ``output()`` returns what it printed so far (stdout + stderr)."""

    def __init__(self, popen: subprocess.Popen, log_path: Path):
        self.popen = popen
        self.log_path = log_path

    @property
    def pid(self) -> int:
        return self.popen.pid

    def output(self) -> str:
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.popen.poll() is None

    def wait_for_output(self, text: str, timeout_s: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if not self.alive():
                return text in self.output()
            time.sleep(0.05)
        return False

    def signal_group(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.popen.pid, sig)

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGINT the group, escalate to SIGTERM and SIGKILL; returns the exit code."""
        for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            if self.popen.poll() is not None:
                break
            self.signal_group(sig)
            try:
                self.popen.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        # children of the node (if any) go with the group
        self.signal_group(signal.SIGKILL)
        return self.popen.poll()


def start_node(name: str, args: Sequence[str] = (), env: dict | None = None,
               log_dir: Path | None = None) -> NodeProcess:
    """Start ``ros2 run energy_aware_controller <name> <args>`` in its own process group."""
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix=f"eac-{name}-"))
    log_path = log_dir / f"{name}-{time.monotonic_ns()}.log"
    log_file = open(log_path, "wb")
    full_env = dict(os.environ)
    full_env["PYTHONUNBUFFERED"] = "1"
    full_env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
    if env:
        full_env.update(env)
    popen = subprocess.Popen(
        [str(executable(name)), *args],
        stdout=log_file, stderr=subprocess.STDOUT, env=full_env,
        start_new_session=True,
    )
    log_file.close()
    return NodeProcess(popen, log_path)


@contextlib.contextmanager
def running_node(name: str, args: Sequence[str] = (), env: dict | None = None,
                 log_dir: Path | None = None) -> Iterator[NodeProcess]:
    proc = start_node(name, args, env, log_dir)
    try:
        yield proc
    finally:
        proc.stop()

"""Node processes for the tools and tests: each in its own process group, always stopped.

A :class:`NodeProcess` runs an installed executable of the package
(``<prefix>/lib/energy_aware_controller/<name>``, what ``ros2 run`` starts) with its
output in a log file, and is stopped by its process group — SIGINT, then SIGTERM,
then SIGKILL — so nothing it started outlives it. :class:`Children` stops every
process it started, in reverse order, when its ``with`` block ends, however it ends.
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
    """The installed console script ``<prefix>/lib/energy_aware_controller/<name>``."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE / name
    if not path.is_file():
        raise FileNotFoundError(f"executable {name!r} not installed at {path}; run scripts/setup")
    return path


class NodeProcess:
    """One running node; ``output()`` is what it printed so far (stdout and stderr)."""

    def __init__(self, name: str, args: Sequence[str], log_path: Path, env: dict | None = None):
        self.name = name
        self.log_path = log_path
        full_env = dict(os.environ, PYTHONUNBUFFERED="1")
        full_env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
        full_env.update(env or {})
        log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(log_path, "wb") as log:
            self.popen = subprocess.Popen([str(executable(name)), *args], stdout=log, stderr=subprocess.STDOUT,
                                          env=full_env, start_new_session=True)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        return self.log_path.read_text(errors="replace")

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

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGINT the group, then SIGTERM, then SIGKILL; returns the exit code."""
        for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.popen.poll() is not None:
                break
            self.signal_group(sig)
            try:
                self.popen.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        self.signal_group(signal.SIGKILL)  # anything the node left in its group
        return self.popen.poll()


NODE_LOG_DIR_VARIABLE = "EAC_NODE_LOG_DIR"


def start_node(name: str, args: Sequence[str] = (), env: dict | None = None,
               log_dir: Path | None = None) -> NodeProcess:
    """Start ``ros2 run energy_aware_controller <name> <args>`` in its own process group;
    its log goes to ``log_dir``, else to ``$EAC_NODE_LOG_DIR`` (the test session sets it to
    a pytest temporary directory, which pytest prunes), else to a new temporary directory."""
    log_dir = Path(log_dir or os.environ.get(NODE_LOG_DIR_VARIABLE) or tempfile.mkdtemp(prefix=f"eac-{name}-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    return NodeProcess(name, args, log_dir / f"{name}-{time.monotonic_ns()}.log", env)


@contextlib.contextmanager
def running_node(name: str, args: Sequence[str] = (), env: dict | None = None,
                 log_dir: Path | None = None) -> Iterator[NodeProcess]:
    process = start_node(name, args, env, log_dir)
    try:
        yield process
    finally:
        process.stop()


class Children:
    """Started nodes, stopped in reverse order of start when the ``with`` block ends."""

    def __init__(self, log_dir: Path):
        self.log_dir = Path(log_dir)
        self.started: list[NodeProcess] = []

    def start(self, name: str, args: Sequence[str], tag: str = "") -> NodeProcess:
        child = NodeProcess(name, args, self.log_dir / f"{tag or name}-{time.strftime('%H%M%S')}.log")
        self.started.append(child)
        return child

    def stop(self, child: NodeProcess) -> int | None:
        code = child.stop()
        if child in self.started:
            self.started.remove(child)
        return code

    def stop_together(self, *children: NodeProcess, timeout_s: float = 10.0) -> None:
        """SIGINT all of ``children`` at once, then stop each (waiting, then escalating):
        a sim and its controller stopped one after the other would each see the other
        vanish first (the sim's brakes engage, the controller's watchdog trips) and log
        it as an error."""
        for child in children:
            if child.popen.poll() is None:
                child.signal_group(signal.SIGINT)
        for child in children:
            with contextlib.suppress(subprocess.TimeoutExpired):
                child.popen.wait(timeout=timeout_s)
            self.stop(child)

    def __enter__(self) -> "Children":
        return self

    def __exit__(self, *exc) -> None:
        while self.started:
            self.started.pop().stop()

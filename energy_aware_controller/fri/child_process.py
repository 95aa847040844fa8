"""A child process of a node, from the node's side: what the FRI client's and the FRI
robot emulator's processes share (:mod:`.client.process`, :mod:`.emulator.process`).

* the child is ``python -m <module>`` started with ``subprocess`` (fork + exec at once:
  nothing of rclpy is carried over), importing the package from where this process
  did (:data:`PACKAGE_PARENT` first on its ``PYTHONPATH``), with the file descriptors
  of its channel passed on;
* at start it sends its address, or why it cannot start, as its first message on the
  channel (:func:`await_address`);
* it is ended by a stop message if it has one, then SIGTERM, then SIGKILL, each given
  :data:`STOP_TIMEOUT_S` (:func:`end_child`);
* an exit the node did not ask for is told with its exit code or signal and the reason
  the child sent (:func:`unexpected_exit`).
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path
from typing import Callable

import energy_aware_controller

from ..errors import ConfigError

# where the package was imported from: the first entry of the child's PYTHONPATH
PACKAGE_PARENT = str(Path(energy_aware_controller.__file__).absolute().parents[1])
STOP_TIMEOUT_S = 2.0


def describe_exit(code: int | None) -> str:
    """A ``Popen.returncode`` in words: an exit code, or the signal that killed it."""
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def start_child(module: str, arguments: list[str], pass_fds: tuple[int, ...]) -> subprocess.Popen:
    """``python -m module arguments``, unbuffered, with ``pass_fds`` open in it."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (PACKAGE_PARENT, env.get("PYTHONPATH", "")) if p)
    return subprocess.Popen([sys.executable, "-m", module, *arguments], pass_fds=pass_fds, env=env)


def await_address(channel: socket.socket, process: subprocess.Popen, timeout_s: float, what: str,
                  decode: Callable[[bytes], tuple], address_kind, fatal_kind) -> tuple[str, int]:
    """The ``(host, port)`` the child ``what`` sent as its first message (``decode``
    gives a message's ``(kind, value)``).

    Raises:
        ConfigError: the child sent ``fatal_kind`` (its reason), ended, sent anything
            else, or sent nothing within ``timeout_s``.
    """
    channel.settimeout(timeout_s)
    try:
        message = channel.recv(1 << 16)
    except socket.timeout:
        raise ConfigError(f"the {what} did not start within {timeout_s} s") from None
    finally:
        channel.settimeout(None)
    if not message:
        code = process.wait(timeout=STOP_TIMEOUT_S)
        raise ConfigError(f"the {what} ended during start-up ({describe_exit(code)})")
    kind, value = decode(message)
    if kind == fatal_kind:
        raise ConfigError(str(value))
    if kind != address_kind:
        raise ConfigError(f"the {what} sent {kind!r} instead of its address")
    return tuple(value)


def end_child(process: subprocess.Popen | None, ask_to_stop: Callable[[], None] | None = None) -> None:
    """End a running child: ``ask_to_stop`` first if given, then SIGTERM, then SIGKILL,
    each given :data:`STOP_TIMEOUT_S`."""
    if process is None or process.poll() is not None:
        return
    ladder = [lambda: process.send_signal(signal.SIGTERM), process.kill]
    if ask_to_stop is not None:
        ladder.insert(0, ask_to_stop)
    for step in ladder[:-1]:
        step()
        try:
            process.wait(timeout=STOP_TIMEOUT_S)
            return
        except subprocess.TimeoutExpired:
            pass
    ladder[-1]()
    process.wait(timeout=STOP_TIMEOUT_S)


def unexpected_exit(process: subprocess.Popen, what: str, fatal: str) -> str:
    """The child ended (its channel closed) without being asked: wait for it (kill it if it
    lingers) and say how it ended and why (``fatal``: what it sent before it ended)."""
    try:
        code = process.wait(timeout=STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:  # closed its channel but lives on: end it
        process.kill()
        code = process.wait(timeout=STOP_TIMEOUT_S)
    reason = fatal.strip() or "it reported no error (see its output above)"
    return f"the {what} (pid {process.pid}) ended unexpectedly ({describe_exit(code)}): {reason}"

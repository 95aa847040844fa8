"""The node side of a child process (fri/child_process.py), shared by the FRI client's
and the FRI robot emulator's processes: start-up answers, the stop ladder, and how an
unexpected exit is told. The children here are small Python programs of the test."""
import os
import pickle
import signal
import socket
import subprocess
import sys
import time

import pytest

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.fri import child_process

pytestmark = pytest.mark.integration

IGNORES_SIGTERM = ("import signal, sys, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
                   "sys.stdout.write('ready\\n'); sys.stdout.flush(); time.sleep(60)")


def started(program: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", program], **kwargs)


def child_on_a_channel(program: str):
    """A child writing ``program``'s messages to its end of a socket pair (fd 3 in it)."""
    ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    prelude = f"import os, pickle, socket, sys, time; channel = socket.socket(fileno={theirs.fileno()}); "
    process = started(prelude + program, pass_fds=(theirs.fileno(),))
    theirs.close()
    return ours, process


def address_of(channel, process, timeout_s=10.0):
    return child_process.await_address(channel, process, timeout_s, "test child", pickle.loads, "address", "fatal")


def test_the_address_the_child_sends_first_is_returned():
    channel, process = child_on_a_channel("channel.send(pickle.dumps(('address', ('127.0.0.1', 30200))))")
    try:
        assert address_of(channel, process) == ("127.0.0.1", 30200)
    finally:
        process.wait(timeout=10)
        channel.close()


@pytest.mark.parametrize("program, message", [
    ("channel.send(pickle.dumps(('fatal', 'port 30200 is taken')))", r"^port 30200 is taken$"),
    ("channel.send(pickle.dumps(('report', None)))", r"the test child sent 'report' instead of its address"),
    ("sys.exit(3)", r"the test child ended during start-up \(exit code 3\)"),
    ("os.kill(os.getpid(), 9)", r"the test child ended during start-up \(killed by SIGKILL\)"),
], ids=["its reason", "another message", "an exit code", "a signal"])
def test_a_child_that_does_not_start_is_a_config_error_saying_why(program, message):
    channel, process = child_on_a_channel(program)
    try:
        with pytest.raises(ConfigError, match=message):
            address_of(channel, process)
    finally:
        child_process.end_child(process)
        channel.close()


def test_a_child_silent_past_the_start_timeout_is_a_config_error_naming_it():
    channel, process = child_on_a_channel("time.sleep(60)")
    try:
        start = time.monotonic()
        with pytest.raises(ConfigError, match=r"the test child did not start within 0.3 s"):
            address_of(channel, process, timeout_s=0.3)
        assert time.monotonic() - start < 2.0
    finally:
        child_process.end_child(process)
        channel.close()


def test_a_child_ignoring_sigterm_is_killed_after_the_stop_timeout(monkeypatch):
    monkeypatch.setattr(child_process, "STOP_TIMEOUT_S", 0.3)
    process = started(IGNORES_SIGTERM, stdout=subprocess.PIPE, text=True)
    assert process.stdout.readline() == "ready\n"
    asked = []
    child_process.end_child(process, ask_to_stop=lambda: asked.append(time.monotonic()))
    assert asked, "the stop message comes first"
    assert process.returncode == -signal.SIGKILL
    process.stdout.close()


def test_a_child_ending_on_sigterm_is_not_killed():
    process = started("import time; time.sleep(60)")
    child_process.end_child(process)
    assert process.returncode == -signal.SIGTERM


def test_a_child_that_stops_when_asked_gets_no_signal():
    process = started("import sys; sys.stdin.readline()", stdin=subprocess.PIPE, text=True)

    def ask() -> None:
        process.stdin.write("stop\n")
        process.stdin.flush()
    child_process.end_child(process, ask_to_stop=ask)
    assert process.returncode == 0
    process.stdin.close()


def test_an_unexpected_exit_says_how_it_ended_and_why():
    process = started("import os; os.kill(os.getpid(), 9)")
    text = child_process.unexpected_exit(process, "FRI client process", "loop failed: ZeroDivisionError")
    assert text == (f"the FRI client process (pid {process.pid}) ended unexpectedly (killed by SIGKILL): "
                    "loop failed: ZeroDivisionError")
    process = started("import sys; sys.exit(2)")
    assert child_process.unexpected_exit(process, "test child", "  ").endswith(
        "(exit code 2): it reported no error (see its output above)")


# --- the child's side (fri/child_side.py) ---

def test_a_report_is_due_once_a_period_and_collections_once_theirs(monkeypatch):
    from energy_aware_controller.fri import child_side

    collections = []
    monkeypatch.setattr(child_side.gc, "collect", lambda: collections.append(1))
    work = child_side.PeriodicWork(parent_pid=os.getppid(), report_period_s=0.05, collection_period_s=1.0)
    due = [t for t in (0.0, 0.01, 0.049, 0.05, 0.06, 0.1001) if work.report_due(100.0 + t)]
    assert due == [0.0, 0.05, 0.1001]
    for t in (0.0, 0.5, 0.99, 1.0, 1.5, 2.01):
        work.collect_if_due(100.0 + t)
    assert len(collections) == 3  # at 0, 1.0 and 2.01


def test_the_parent_check_tells_a_parent_from_another_process():
    from energy_aware_controller.fri.child_side import PeriodicWork

    assert PeriodicWork(os.getppid(), 0.05).parent_alive()
    gone = []
    orphan = PeriodicWork(os.getppid() + 100_000, 0.05, on_parent_gone=lambda: gone.append(1))
    assert not orphan.parent_alive()
    assert not orphan.report_due(1.0) and gone == [1]  # no report to a parent gone: it is told instead


def test_a_child_whose_parent_is_already_gone_ends_at_once():
    # the parent pid named is not this child's parent: as if the node died before prctl
    program = ("import sys, time; from energy_aware_controller.fri.child_side import die_with_parent; "
               "die_with_parent(1 if __import__('os').getppid() != 1 else 2); "
               "sys.stdout.write('survived'); time.sleep(30)")
    completed = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=20)
    assert completed.returncode == 0 and "survived" not in completed.stdout, completed


def test_a_child_of_a_live_parent_carries_on():
    program = ("import os, sys; from energy_aware_controller.fri.child_side import die_with_parent; "
               "die_with_parent(os.getppid()); sys.stdout.write('carried on')")
    completed = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=20)
    assert completed.returncode == 0 and completed.stdout == "carried on", completed

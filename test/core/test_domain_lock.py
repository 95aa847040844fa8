"""The test session's ROS domain is held with a lock: two sessions never share one."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from energy_aware_controller.ros_domain import lock_free_domain

pytestmark = pytest.mark.core

HOLDER = """
import sys
from energy_aware_controller.ros_domain import lock_free_domain
domain, handle = lock_free_domain({lock_dir!r})
print(domain, flush=True)
sys.stdin.readline()  # hold the lock until the test says so
"""


def test_this_session_holds_the_lock_of_its_domain():
    domain = int(os.environ["ROS_DOMAIN_ID"])
    assert 1 <= domain <= 101
    import fcntl
    import tempfile
    with open(Path(tempfile.gettempdir()) / f"eac-ros-domain-{domain}.lock", "a") as other:
        with pytest.raises(OSError):
            fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)


def test_concurrent_sessions_get_distinct_domains_and_a_full_machine_is_an_error(tmp_path):
    """Sessions in other processes hold domains; a new one gets a domain none of them
    holds; when all are held the error names the lock directory; a session that ends
    frees its domain."""
    test_dir = str(Path(__file__).resolve().parents[1])
    holders, domains = [], []
    try:
        for _ in range(3):
            holder = subprocess.Popen([sys.executable, "-c", HOLDER.format(test_dir=test_dir, lock_dir=str(tmp_path))],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
            holders.append(holder)
            domains.append(int(holder.stdout.readline()))
        assert len(set(domains)) == 3
        mine, handle = lock_free_domain(str(tmp_path))
        assert mine not in domains
        handle.close()
        held = [lock_free_domain(str(tmp_path)) for _ in range(101 - 3)]  # this process takes the rest
        with pytest.raises(RuntimeError, match=str(tmp_path)):
            lock_free_domain(str(tmp_path))
        holders[0].stdin.close()  # the first holder ends: its lock goes with it
        holders[0].wait(10)
        again, handle = lock_free_domain(str(tmp_path))
        assert again == domains[0]
        handle.close()
        for _, h in held:
            h.close()
    finally:
        for holder in holders:
            if holder.poll() is None:
                holder.stdin.close()
                holder.wait(10)


HOLD = """
import os, sys
from energy_aware_controller.ros_domain import hold_ros_domain
note = hold_ros_domain()
print(os.environ["ROS_DOMAIN_ID"], os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "-"), note, sep="|", flush=True)
sys.stdin.readline()
"""


def _start_holder(tmp_path, **variables):
    env = {key: value for key, value in os.environ.items()
           if key not in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY")}
    env.update(TMPDIR=str(tmp_path), **variables)
    holder = subprocess.Popen([sys.executable, "-c", HOLD], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True, env=env)
    domain, discovery, note = holder.stdout.readline().rstrip("\n").split("|")
    return holder, int(domain), discovery, note


def test_the_experiments_and_benchmarks_hold_a_locked_domain_unless_the_user_chose_one(tmp_path):
    """hold_ros_domain (the experiments' runner and the benchmarks): without ROS_DOMAIN_ID
    a domain whose lock it holds while it runs, so a second holder gets another one, and
    discovery on localhost; the user's ROS_DOMAIN_ID and discovery range are kept, no lock."""
    import fcntl
    holders = []
    try:
        first, domain_1, discovery_1, note_1 = _start_holder(tmp_path)
        holders.append(first)
        second, domain_2, _, _ = _start_holder(tmp_path)
        holders.append(second)
        assert domain_1 != domain_2
        assert discovery_1 == "LOCALHOST" and "locked" in note_1 and f"ROS_DOMAIN_ID={domain_1}" in note_1
        with open(tmp_path / f"eac-ros-domain-{domain_1}.lock", "a") as other:
            with pytest.raises(OSError):
                fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
        users, domain_3, discovery_3, note_3 = _start_holder(tmp_path, ROS_DOMAIN_ID="7",
                                                             ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
        holders.append(users)
        assert (domain_3, discovery_3) == (7, "SUBNET") and "(yours)" in note_3
        assert not (tmp_path / "eac-ros-domain-7.lock").exists()
    finally:
        for holder in holders:
            holder.stdin.close()
            holder.wait(10)

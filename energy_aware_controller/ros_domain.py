"""A ROS domain of this machine that no other holder of these locks uses.

Test sessions, the experiments and the benchmarks each run their nodes on a domain of
their own, discovery on localhost only, so that two of them on one machine never hear
each other. A domain is held with an exclusive lock on
``$TMPDIR/eac-ros-domain-<id>.lock`` (``flock``: the kernel releases it when the
holding process ends, even when it is killed), taken for the holder's lifetime; a
random draw instead would put two of them on one domain about once in a hundred.
No ROS import: this runs before rclpy is loaded (the middleware reads the variables
when it starts).
"""
from __future__ import annotations

import fcntl
import os
import random
import tempfile

DOMAIN_IDS = range(1, 102)  # valid on every platform
_HELD = None  # (domain, locked file) of this process, from hold_ros_domain()


def lock_free_domain(lock_dir: str | None = None) -> tuple[int, object]:
    """(a ROS domain id no other holder of these locks has, its locked file object).

    The lock lasts as long as the file object stays open (and this process lives).

    Raises:
        RuntimeError: every domain id is held (the message names the lock directory).
    """
    lock_dir = tempfile.gettempdir() if lock_dir is None else lock_dir
    ids = list(DOMAIN_IDS)
    start = random.SystemRandom().randrange(len(ids))  # spread holders: fewer lock attempts
    for domain in ids[start:] + ids[:start]:
        handle = open(os.path.join(lock_dir, f"eac-ros-domain-{domain}.lock"), "a")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError(f"every ROS domain id {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} is locked by another "
                       f"session (locks in {lock_dir})")


def hold_ros_domain(environ=None) -> str:
    """Unless the user chose them: ``ROS_DOMAIN_ID`` a locked free domain (held until this
    process ends) and discovery on localhost. Child processes inherit the variables.
    Returns what was chosen, for a log line."""
    global _HELD
    env = os.environ if environ is None else environ
    notes = []
    if "ROS_DOMAIN_ID" in env:
        notes.append(f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} (yours)")
    else:
        if _HELD is None:
            _HELD = lock_free_domain()
        env["ROS_DOMAIN_ID"] = str(_HELD[0])
        notes.append(f"ROS_DOMAIN_ID={_HELD[0]} (free on this machine, locked; set ROS_DOMAIN_ID to choose)")
    if "ROS_AUTOMATIC_DISCOVERY_RANGE" not in env and "ROS_LOCALHOST_ONLY" not in env:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        notes.append("discovery LOCALHOST")
    else:
        notes.append(f"discovery {env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOCALHOST_ONLY')}")
    return ", ".join(notes)

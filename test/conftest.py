"""Session-wide isolation: every pytest session gets its own ROS domain, localhost only.

Set before rclpy is imported anywhere, and inherited by every child process a test starts.
The domain is one no other session on this machine holds: each session takes an
exclusive lock on ``$TMPDIR/eac-ros-domain-<id>.lock`` (fcntl, released by the kernel
when the process ends, even when it is killed) and keeps it for its lifetime.
"""
import os

import pytest

from energy_aware_controller.ros_domain import lock_free_domain

_DOMAIN_LOCK = None  # the open, locked file: held until the session's process exits


if "EAC_TEST_DOMAIN_FIXED" not in os.environ:
    _domain, _DOMAIN_LOCK = lock_free_domain()
    os.environ["ROS_DOMAIN_ID"] = str(_domain)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
# MuJoCo picks its OpenGL backend when first imported: offscreen rendering (the experiment
# videos) needs EGL, chosen before any test module imports mujoco
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session", autouse=True)
def node_log_dir(tmp_path_factory):
    """Node logs of the session in a pytest temporary directory (pytest keeps the last three
    sessions' and removes older ones), not one new directory under /tmp per node started."""
    from energy_aware_controller.processes import NODE_LOG_DIR_VARIABLE
    path = tmp_path_factory.mktemp("node-logs")
    os.environ[NODE_LOG_DIR_VARIABLE] = str(path)
    return path

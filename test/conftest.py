"""Session-wide isolation: every pytest session gets its own ROS domain, localhost only.

Set before rclpy is imported anywhere, and inherited by every child process a test starts.
"""
import os
import random

if "EAC_TEST_DOMAIN_FIXED" not in os.environ:
    # 1..101 are valid on every platform; pick one per session so parallel sessions
    # on the same machine (another developer, CI) do not hear each other.
    os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 101))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")

"""One call of the CLI-stall benchmark (:mod:`.cli_stall`), a short-lived process of its own.

``python -m energy_aware_controller.tools.bench.cli_stall_call KIND UP_S LATE_S``:

* ``python``: imports rclpy and a message package and spins on the CPU for ``UP_S``
  (the CPU cost of a call, no DDS participant);
* ``node``: ``rclpy.init``, one node, spun for ``UP_S``, destroyed;
* ``subscriber``: as ``node``, plus a reliable subscription to ``joint_states``;
* ``service``: as ``node``, plus a ``get_parameters`` call to ``/controller``;
* ``late-subscriber``, ``late-service``: the same, with the reader or client created
  ``LATE_S`` after the node (as a CLI call, which first waits for discovery).

Exits non-zero when the service is not found or does not answer within 5 s.
"""
from __future__ import annotations

import os
import sys
import time

KINDS = ("python", "node", "subscriber", "service", "late-subscriber", "late-service")


def spin_for(node, seconds: float) -> None:
    import rclpy

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)


def call(kind: str, up_s: float, late_s: float) -> None:
    import rclpy
    from sensor_msgs.msg import JointState  # noqa: F401  (the message package's import cost)

    if kind == "python":
        end = time.monotonic() + up_s
        while time.monotonic() < end:
            pass
        return
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node(f"stall_call_{os.getpid()}")
    if kind.startswith("late-"):  # the reader or client comes once the participant is over 1 s old
        spin_for(node, late_s)
        kind = kind[len("late-"):]
    if kind == "subscriber":
        node.create_subscription(JointState, "joint_states", lambda message: None,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    if kind == "service":
        from rcl_interfaces.srv import GetParameters

        client = node.create_client(GetParameters, "/controller/get_parameters")
        if not client.wait_for_service(timeout_sec=5.0):
            raise SystemExit("/controller/get_parameters not found")
        future = client.call_async(GetParameters.Request(names=["energy_limit_j"]))
        rclpy.spin_until_future_complete(node, future, timeout_sec=5.0)
        if future.result() is None:
            raise SystemExit("get_parameters got no answer")
    spin_for(node, up_s)
    node.destroy_node()
    rclpy.shutdown()


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 3 or args[0] not in KINDS:
        raise SystemExit(f"usage: cli_stall_call {{{','.join(KINDS)}}} UP_S LATE_S, got {args!r}")
    call(args[0], float(args[1]), float(args[2]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

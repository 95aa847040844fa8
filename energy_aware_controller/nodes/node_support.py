"""What every node of the package shares: spinning, throttled logs, contained callbacks."""
from __future__ import annotations

import functools
import gc
import os
import time

import rclpy
from rclpy.node import Node
from rclpy.task import Future


def spin(node: Node, stop: Future | None = None) -> None:
    """Run ``node`` on rclpy's EventsExecutor until shutdown or until ``stop`` is done.

    EventsExecutor is about twice as fast as the default executor. In this wheel
    its ``spin()`` / ``spin_once()`` without a timeout never run callbacks, so spin in
    bounded slices (``spin_until_future_complete`` on a future nothing completes, with
    a timeout) and check ``rclpy.ok()`` and ``stop`` between them. A node with a
    ``spin_slice(executor, seconds)`` method runs its own slices instead.
    """
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor()
    executor.add_node(node)
    stop = stop if stop is not None else Future()
    spin_slice = getattr(node, "spin_slice", None)  # a node that paces itself (the sim in real time)
    try:
        while rclpy.ok() and not stop.done():
            if spin_slice is not None:
                spin_slice(executor, 0.5)
            else:
                executor.spin_until_future_complete(stop, timeout_sec=0.5)
    except Exception:
        if rclpy.ok():
            raise
        # a callback raced the shutdown (SIGINT/SIGTERM) and found the context gone
    finally:
        executor.shutdown(timeout_sec=1.0)


class Throttle:
    """At most one log line per key per period; counts what it swallowed.

    Returns the line to log (or None): the caller logs it itself, because rclpy's
    logger insists on one severity per call site. Without a message it returns just
    the suffix to append ("" or " (+N more like it)").
    """

    def __init__(self, period_s: float = 1.0):
        self.period_s = period_s
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def __call__(self, key: str, message: str = "") -> str | None:
        now = time.monotonic()
        if now - self._last.get(key, float("-inf")) < self.period_s:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return None
        suppressed = self._suppressed.pop(key, 0)
        self._last[key] = now
        return message + (f" (+{suppressed} more like it)" if suppressed else "")


def contained(callback):
    """Log (throttled) instead of raising: no input may take the node down.

    The node must have ``self._throttle`` (a :class:`Throttle`) and ``self._log``.
    """

    @functools.wraps(callback)
    def wrapper(self, *args):
        try:
            return callback(self, *args)
        except Exception as exc:  # noqa: BLE001 - the last line of defence
            line = self._throttle(f"crash-{callback.__name__}",
                                  f"{callback.__name__} failed and was skipped: {exc!r}")
            if line:
                self._log.error(line)
        return None

    return wrapper


# set by the user: the transports are theirs (Fast DDS's variable, a profiles file)
_USER_TRANSPORT_VARIABLES = ("FASTDDS_BUILTIN_TRANSPORTS", "FASTRTPS_DEFAULT_PROFILES_FILE",
                             "FASTDDS_DEFAULT_PROFILES_FILE")
_FASTDDS_RMWS = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")
DDS_TRANSPORT_VARIABLE = "EAC_DDS_TRANSPORT"  # "udp" (default) or "default" (Fast DDS's own: SHM + UDP)
LOCALHOST_UDP_PROFILE = "fastdds_udp_localhost.xml"  # in the package's config/
WRITER_HEARTBEAT_PROFILE = "fastdds_writer_heartbeat.xml"  # in the package's config/

_TRANSPORT_LINES = {
    "udp": f"DDS transport: UDPv4 only, no shared memory (a new participant cannot stall this node's "
           f"publishing; {DDS_TRANSPORT_VARIABLE}=default keeps Fast DDS's defaults)",
    "udp-localhost": f"DDS transport: this host only, UDPv4 only, no shared memory (profile "
                     f"{LOCALHOST_UDP_PROFILE} in place of ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; a new "
                     f"participant cannot stall this node's publishing; {DDS_TRANSPORT_VARIABLE}=default keeps "
                     "Fast DDS's defaults)",
    "default": f"DDS transport: Fast DDS's defaults with shared memory ({DDS_TRANSPORT_VARIABLE}=default): a new "
               "participant, e.g. a ros2 CLI call, can stall this node's publishing for ~0.33 s",
    "user": "DDS transport: as the user set it (FASTDDS_BUILTIN_TRANSPORTS, a Fast DDS profiles file, or "
            "ROS_STATIC_PEERS with LOCALHOST): shared memory, if on, can stall this node's publishing when a new "
            "participant appears",
    "other-rmw": "DDS transport: the RMW implementation's own (not Fast DDS)",
}


def choose_dds_transport(environ=None, localhost_profile=None, writer_profile=None) -> str:
    """Keep Fast DDS's shared-memory transport out of this process; returns what was chosen.

    Fast DDS opens a peer's shared-memory port on the first message it sends there and
    first checks that the port's listeners are alive. When the listener was verified a
    moment ago and has not counted since (an idle listener counts every third of
    ``healthy_check_timeout_ms``), the check sleeps that third, 333 ms by default, in the
    sending thread, with the participant's send resources held: every publish of the
    process waits. Each new participant (a ``ros2`` CLI call, a node starting) brings
    such new ports, used first for discovery and then for each reader or service client
    of ours it has, often over a second later. Over UDPv4 a first send is a ``sendto``.

    * default range (SUBNET) or SYSTEM_DEFAULT: ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``, and the
      packaged profile ``config/fastdds_writer_heartbeat.xml`` ("udp");
    * ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (or ``ROS_LOCALHOST_ONLY=1``): rmw_fastrtps
      then installs shared memory itself, whatever the variable says, so the packaged
      profile ``config/fastdds_udp_localhost.xml`` (the same localhost-only discovery over
      UDPv4) is loaded with the range SYSTEM_DEFAULT ("udp-localhost");
    * left alone when the user set ``FASTDDS_BUILTIN_TRANSPORTS`` or a profiles file, or
      ``ROS_STATIC_PEERS`` with LOCALHOST ("user"), for another RMW ("other-rmw"), or with
      ``EAC_DDS_TRANSPORT=default`` ("default").

    Both packaged profiles give the reliable writers a 0.1 s heartbeat (Fast DDS: 3 s), so that
    a missed message is resent, and a stopping node's last messages acknowledged
    (:mod:`.publisher_flush`), within 0.1 s.

    Must run before ``rclpy.init`` (rcl and the participant read the variables then).

    Raises:
        ConfigError: ``EAC_DDS_TRANSPORT`` is neither ``udp`` nor ``default``.
    """
    from ..errors import ConfigError

    env = os.environ if environ is None else environ
    choice = env.get(DDS_TRANSPORT_VARIABLE, "udp").strip().lower()
    if choice not in ("udp", "default"):
        raise ConfigError(f"{DDS_TRANSPORT_VARIABLE} must be 'udp' or 'default', got {env[DDS_TRANSPORT_VARIABLE]!r}")
    if env.get("RMW_IMPLEMENTATION", "") not in _FASTDDS_RMWS:
        return "other-rmw"
    if any(env.get(name) for name in _USER_TRANSPORT_VARIABLES):
        return "user"
    if choice == "default":
        return "default"
    discovery_range = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip().upper()
    if discovery_range == "LOCALHOST" or (not discovery_range and env.get("ROS_LOCALHOST_ONLY", "") == "1"):
        if env.get("ROS_STATIC_PEERS"):  # rmw_fastrtps adds them in its LOCALHOST set-up, the profile cannot
            return "user"
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = _packaged_profile(localhost_profile, LOCALHOST_UDP_PROFILE)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
        env.pop("ROS_LOCALHOST_ONLY", None)
        return "udp-localhost"
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = _packaged_profile(writer_profile, WRITER_HEARTBEAT_PROFILE)
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    return "udp"


def _packaged_profile(path, name: str) -> str:
    """``path``, or the package's ``config/<name>``; it must exist.

    Raises:
        ConfigError: the file is missing.
    """
    from ..errors import ConfigError

    if path is None:
        from ..description import config_path

        path = config_path(name)
    if not os.path.isfile(path):
        raise ConfigError(f"the Fast DDS profile {path} is missing (run scripts/setup); "
                          f"{DDS_TRANSPORT_VARIABLE}=default runs with Fast DDS's own settings instead")
    return str(path)


_PR_SET_TIMERSLACK = 29  # linux/prctl.h


def tighten_timer_slack() -> bool:
    """Ask Linux for 1 ns timer slack for this thread and the threads it starts later.

    The default slack (50 µs) lets the kernel fire a timed wait up to 50 µs late so it
    can batch wake-ups; at a 1 ms cycle that is 5 % of the period, on every timer, every
    timed wait of the executor and every DDS thread. Called before ``rclpy.init`` so
    the middleware's threads inherit it. Not Linux (or no libc): nothing changes;
    returns whether it took effect.
    """
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def run_node(node_class, name: str, args=None) -> int:
    """The ``main()`` of a node: init, build, spin on the EventsExecutor, always clean up.

    Timer slack is tightened first (:func:`tighten_timer_slack`) and the DDS transport
    chosen (:func:`choose_dds_transport`, logged once the node exists); the start-up heap is
    frozen (``gc.freeze``) before spinning.

    A configuration problem at start-up (ConfigError, a missing file, a parameter of
    the wrong type or out of range) is one FATAL line naming it and exit code 1, not a
    traceback; Ctrl-C / shutdown exit 0.

    SIGINT and SIGTERM only ask the spin to stop: the handler runs between two Python
    lines, often in the middle of a callback, and shutting rclpy down there made that
    callback's next publish fail ("publisher's context is invalid", logged as an ERROR).
    The node is destroyed and rclpy shut down once the executor has stopped, and once
    its reliable publishers' last messages are acknowledged (:func:`_flush`).
    """
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException

    from ..errors import ConfigError

    tighten_timer_slack()
    try:
        transport = choose_dds_transport()
    except ConfigError as exc:
        rclpy.logging.get_logger(name).fatal(f"cannot start: {exc}")
        return 1
    rclpy.init(args=args)
    # SIGINT / SIGTERM end the spin between callbacks (a KeyboardInterrupt raised inside a
    # callback would be logged by the executor as a FATAL callback failure)
    import signal

    stop = Future()
    node = None

    def request_shutdown(signum, frame):
        if not stop.done():
            stop.set_result(signum)
        request_stop = getattr(node, "request_stop", None)  # a node that paces itself stops at once
        if request_stop is not None:
            request_stop()

    signal.signal(signal.SIGINT, request_shutdown)
    signal.signal(signal.SIGTERM, request_shutdown)
    try:
        node = node_class()
        node.get_logger().info(_TRANSPORT_LINES[transport])
        # what start-up built lives as long as the node: out of the collector's sight, so
        # a full collection later scans only what came since (a scan of the start-up heap
        # of pinocchio, numba and rclpy lasts many 1 kHz cycles)
        gc.collect()
        gc.freeze()
        spin(node, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, FileNotFoundError, ParameterException) as exc:
        rclpy.logging.get_logger(name).fatal(f"cannot start: {exc}")
        return 1
    finally:
        if node is not None:
            if rclpy.ok():
                _flush(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _flush(node: Node) -> None:
    """The node's last reliable messages reach its subscribers before it goes
    (:mod:`.publisher_flush`); the topics it gave up on are logged."""
    from .publisher_flush import FLUSH_TIMEOUT_S, flush_publishers

    started = time.monotonic()
    unacknowledged = flush_publishers(node)
    waited_s = time.monotonic() - started
    if waited_s > 0.2 and not unacknowledged:
        node.get_logger().info(f"stopping: waited {waited_s:.1f} s for the subscribers to acknowledge the last "
                               "messages")
    if unacknowledged:
        node.get_logger().warning(
            f"stopping: the last messages on {', '.join(unacknowledged)} were not acknowledged by every "
            f"subscriber within {FLUSH_TIMEOUT_S:g} s; a slow or vanished subscriber may miss them")

"""Recorder node: writes chosen topics to one MCAP file that ros2 bag, rosbags and Foxglove read.

Subscribes with ``raw=True`` so messages are stored as the CDR bytes that arrived (minus
rclpy's slack bytes, see ``recording/cdr.py``). Topic types come from the ROS graph: a
topic is subscribed as soon as a publisher of it appears, and with a QoS that matches all
its publishers (reliable only if every publisher is, transient-local only if every
publisher is). Log times are the node clock (``use_sim_time`` makes them simulation time).

SIGINT and SIGTERM close the file properly; after SIGKILL it holds every chunk closed
before (see ``recording/mcap_file.py``). An unwritable path or a full disk is logged once
with the path, and the node exits with code 1.
"""
from __future__ import annotations

import importlib
import signal
import sys

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidTopicNameException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from energy_aware_controller.core.errors import ConfigError
from energy_aware_controller.nodes.parameters import declare_parameters
from energy_aware_controller.recording import (McapRecording, RecordingError,
                                               message_definition, resolve_output_path)
from energy_aware_controller.recording.cdr import CdrLayout

DEFAULT_TOPICS = ["joint_states", "effort_commands", "goal_pose", "/controller/energy",
                  "/controller/current_pose", "/diagnostics", "external_wrench"]

PARAMETERS = {
    # name: (default, description)
    "topics": (DEFAULT_TOPICS, "Topics to record; relative names resolve in the node's "
               "namespace. Topics that appear later are recorded from then on."),
    "output_path": ("", "Recording file (.mcap appended if missing), or a directory "
                    "(ending in '/' or existing) for a timestamped eac_YYYYmmdd_HHMMSS.mcap; "
                    "empty: timestamped file in the current directory."),
    "overwrite": (False, "Replace an existing output file instead of refusing to start."),
    "chunk_size_kib": (256, "Close a chunk when its uncompressed size exceeds this (KiB, >= 1)."),
    "chunk_interval_s": (0.5, "Close a chunk when it is this old (s, > 0): after SIGKILL at "
                         "most this much recording is lost."),
    "compression": ("zstd", "Chunk compression: zstd, lz4 or none."),
    "queue_depth": (1000, "Subscription queue depth (messages, >= 1)."),
    "discovery_period_s": (0.5, "How often the ROS graph is checked for new publishers (s, > 0)."),
}


def message_class(type_name: str):
    """``sensor_msgs/msg/JointState`` → the Python message class.

    Raises:
        ConfigError: the package or type is not importable.
    """
    package, _, name = type_name.partition("/msg/")
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError):
        raise ConfigError(f"message type {type_name!r} is not installed for Python") from None


def matching_qos(publishers, depth: int) -> QoSProfile:
    """A subscription QoS every one of ``publishers`` (TopicEndpointInfo) can serve."""
    profiles = [p.qos_profile for p in publishers]
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class RecorderNode(Node):
    """Records ``topics`` to ``output_path``; see the module docstring."""

    def __init__(self):
        super().__init__("recorder")
        p = declare_parameters(self, PARAMETERS)
        if p["queue_depth"] < 1 or p["discovery_period_s"] <= 0 or p["chunk_size_kib"] < 1:
            raise ConfigError(f"queue_depth, chunk_size_kib must be >= 1 and discovery_period_s "
                              f"> 0, got {p['queue_depth']}, {p['chunk_size_kib']}, "
                              f"{p['discovery_period_s']}")
        self._depth = int(p["queue_depth"])
        self._pending_topics = list(dict.fromkeys(self.resolve_topic_name(t) for t in p["topics"]))
        self.failed = False
        self.stop_requested = False

        path = resolve_output_path(p["output_path"], overwrite=p["overwrite"])
        self.recording = McapRecording(path, chunk_size_bytes=int(p["chunk_size_kib"]) * 1024,
                                       chunk_interval_s=p["chunk_interval_s"],
                                       compression=p["compression"])
        self.get_logger().info(f"recording to {str(path)!r}: {', '.join(self._pending_topics)}")

        # wall-clock timers: they must run even when use_sim_time waits for /clock
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p["discovery_period_s"], self._discover, clock=steady)
        self.create_timer(p["chunk_interval_s"] / 2.0, self._flush_if_due, clock=steady)
        self._discover()

    def _discover(self) -> None:
        for topic in list(self._pending_topics):
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            self._pending_topics.remove(topic)
            type_name = publishers[0].topic_type
            if len({p.topic_type for p in publishers}) > 1:
                self.get_logger().warning(f"{topic}: publishers of several types; recording "
                                          f"{type_name} only")
            try:
                self._subscribe(topic, type_name, matching_qos(publishers, self._depth))
            except ConfigError as exc:
                self.get_logger().error(f"not recording {topic}: {exc}")

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        definition = message_definition(type_name)
        msg_type = message_class(type_name)
        layout = CdrLayout(type_name, definition)
        channel_id = self.recording.add_topic(topic, type_name, definition)

        def on_message(raw: bytes) -> None:
            self._write(channel_id, layout.trim(raw))

        self.create_subscription(msg_type, topic, on_message, qos, raw=True)
        self.get_logger().info(f"recording {topic} ({type_name}, "
                               f"{qos.reliability.name.lower()}, {qos.durability.name.lower()})")

    def _write(self, channel_id: int, data: bytes) -> None:
        try:
            self.recording.write(channel_id, self.get_clock().now().nanoseconds, data)
        except RecordingError as exc:
            self._fail(exc)

    def _flush_if_due(self) -> None:
        try:
            self.recording.flush_if_due()
        except RecordingError as exc:
            self._fail(exc)

    def _fail(self, exc: RecordingError) -> None:
        self.get_logger().error(str(exc))
        self.failed = True
        self.stop_requested = True

    def close(self) -> None:
        """Finish the file and log what was received and written."""
        try:
            self.recording.close()
        except RecordingError as exc:
            self.get_logger().error(str(exc))
            self.failed = True
        self.get_logger().info(f"closed recording: {self.recording.summary_line()}")
        if self._pending_topics:
            self.get_logger().info(f"never published: {', '.join(self._pending_topics)}")


def main(args=None) -> int:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = RecorderNode()

        def request_stop(signum, _frame):
            node.stop_requested = True

        signal.signal(signal.SIGINT, request_stop)
        signal.signal(signal.SIGTERM, request_stop)
        executor = EventsExecutor()
        executor.add_node(node)
        # spin_once needs a timeout (without one EventsExecutor never runs callbacks);
        # the timeout also bounds how late a stop request is seen
        while rclpy.ok() and not node.stop_requested:
            executor.spin_once(timeout_sec=0.1)
    except (ConfigError, RecordingError, ParameterException, InvalidTopicNameException) as exc:
        rclpy.logging.get_logger("recorder").error(str(exc))
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 1 if node is not None and node.failed else 0


if __name__ == "__main__":
    sys.exit(main())

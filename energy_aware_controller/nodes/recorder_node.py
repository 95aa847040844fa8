"""Recorder node: writes chosen topics to one MCAP file that ros2 bag, rosbags and Foxglove read.

Subscribes with ``raw=True`` so messages are stored as the CDR bytes that arrived (minus
rclpy's slack bytes, see ``ros_wire/cdr.py``). Topic types come from the ROS graph: a
topic is subscribed as soon as a publisher of it appears, and with a QoS that matches all
its publishers (reliable only if every publisher is, transient-local only if every
publisher is), keeping all (a lagging recorder holds what back-pressure allows rather than
overflowing a queue unreported). Log times are the node clock (``use_sim_time`` makes them
simulation time).

Messages the middleware reports lost before they reached the recorder (the message-lost
QoS event) are counted per topic and reported in a throttled warning, in the recorder's
``/diagnostics`` status, in its closing line and in the file's metadata record
(``recording/mcap_file.py``).

SIGINT and SIGTERM close the file properly, after taking every message that had reached
the middleware before the signal (``nodes/subscription_drain.py``); after SIGKILL it holds
every chunk closed before (see ``recording/mcap_file.py``). An unwritable path or a full disk is logged once
with the path, and the node exits with code 1.
"""
from __future__ import annotations

import importlib
import signal
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSSubscriptionEventType
from rclpy.exceptions import InvalidTopicNameException, ParameterException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.config.node_parameters.recorder import RECORDER_PARAMETERS
from energy_aware_controller.nodes.parameters import declare_specs
from energy_aware_controller.recording import McapRecording, RecordingError, resolve_output_path
from energy_aware_controller.ros_wire.cdr import CdrLayout, message_definition
from energy_aware_controller.nodes.node_support import Throttle
from energy_aware_controller.nodes.recorder_qos import matching_qos, offered_qos_profiles
from energy_aware_controller.nodes.subscription_drain import subscription_taker, take_arrived_before

DRAIN_TIMEOUT_S = 5.0  # at most this long taking, after a stop request, what had arrived before it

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


class RecorderNode(Node):
    """Records ``topics`` to ``output_path``; see the module docstring."""

    def __init__(self):
        super().__init__("recorder")
        p = declare_specs(self, RECORDER_PARAMETERS)
        if (p["queue_depth"] < 0 or p["discovery_period_s"] <= 0 or p["chunk_size_kib"] < 1
                or p["diagnostics_period_s"] <= 0):
            raise ConfigError(f"queue_depth must be >= 0, chunk_size_kib >= 1, and discovery_period_s, "
                              f"diagnostics_period_s > 0, got {p['queue_depth']}, {p['chunk_size_kib']}, "
                              f"{p['discovery_period_s']}, {p['diagnostics_period_s']}")
        self._throttle = Throttle()
        self._lost_events: dict[str, object] = {}
        self._subscriptions_by_topic: dict[str, object] = {}
        self._handlers_by_topic: dict[str, object] = {}
        self._depth = int(p["queue_depth"])
        self._pending_topics = list(dict.fromkeys(self.resolve_topic_name(t) for t in p["topics"]))
        self.failed = False
        self.stop_requested = False
        self.stop_requested_ns: int | None = None  # system clock, as the middleware stamps receptions

        path = resolve_output_path(p["output_path"], overwrite=p["overwrite"])
        self.recording = McapRecording(path, chunk_size_bytes=int(p["chunk_size_kib"]) * 1024,
                                       chunk_interval_s=p["chunk_interval_s"],
                                       compression=p["compression"])
        self.get_logger().info(f"recording to {str(path)!r}: {', '.join(self._pending_topics)}")

        # wall-clock timers: they must run even when use_sim_time waits for /clock
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p["discovery_period_s"], self._discover, clock=steady)
        self.create_timer(p["chunk_interval_s"] / 2.0, self._flush_if_due, clock=steady)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(p["diagnostics_period_s"], self._publish_diagnostics, clock=steady)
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
                self._subscribe(topic, type_name, matching_qos(publishers, self._depth),
                                offered_qos_profiles(publishers))
            except ConfigError as exc:
                self.get_logger().error(f"not recording {topic}: {exc}")

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile, offered: str = "") -> None:
        definition = message_definition(type_name)
        msg_type = message_class(type_name)
        layout = CdrLayout(type_name, definition)
        channel_id = self.recording.add_topic(topic, type_name, definition, offered)

        def on_message(raw: bytes) -> None:
            self._write(channel_id, layout.trim(raw))

        subscription = self.create_subscription(msg_type, topic, on_message, qos, raw=True)
        self._subscriptions_by_topic[topic] = subscription
        self._handlers_by_topic[topic] = on_message
        self._watch_lost(topic, subscription)
        self.get_logger().info(f"recording {topic} ({type_name}, "
                               f"{qos.reliability.name.lower()}, {qos.durability.name.lower()}, "
                               f"{qos.history.name.lower()})")

    def _write(self, channel_id: int, data: bytes) -> None:
        try:
            self.recording.write(channel_id, self.get_clock().now().nanoseconds, data)
        except RecordingError as exc:
            self._fail(exc)

    def _watch_lost(self, topic: str, subscription) -> None:
        """Count the messages of ``topic`` the middleware reports lost (the message-lost QoS
        event: samples that never reached this subscription), polled by :meth:`_poll_lost`.

        Polled rather than given to the executor as an event callback: with rclpy's
        EventsExecutor the first lost message left the recorder blocked in the event's
        ``take_data``, recording nothing more and never stopping.
        """
        try:
            with subscription.handle:
                self._lost_events[topic] = _rclpy.EventHandle(
                    subscription.handle, QoSSubscriptionEventType.RCL_SUBSCRIPTION_MESSAGE_LOST)
        except Exception as exc:  # UnsupportedEventTypeError: the middleware cannot say
            self.get_logger().warning(f"{topic}: lost messages cannot be counted with this middleware ({exc})")

    def _poll_lost(self) -> None:
        for topic, event in self._lost_events.items():
            with event:
                info = event.take_event()
            change = int(info.total_count_change) if info is not None else 0
            if change <= 0:
                continue
            self.recording.count_lost(topic, change)
            line = self._throttle(f"lost-{topic}", f"{topic}: {change} message(s) lost before reaching the "
                                  f"recorder ({int(info.total_count)} in all): the recording of it has gaps")
            if line:
                self.get_logger().warning(line)

    def _publish_diagnostics(self) -> None:
        self._poll_lost()
        recording = self.recording
        lost = recording.lost
        values = [KeyValue(key="file", value=str(recording.path)),
                  KeyValue(key="lost", value=str(lost))]
        for topic, c in sorted(recording.counts.items()):
            subscription = self._subscriptions_by_topic.get(topic)
            if subscription is not None:
                values.append(KeyValue(key=f"publishers:{topic}", value=str(subscription.get_publisher_count())))
            values += [KeyValue(key=f"received:{topic}", value=str(c.received)),
                       KeyValue(key=f"written:{topic}", value=str(c.written)),
                       KeyValue(key=f"lost:{topic}", value=str(c.lost))]
        if self.failed:
            level, message = DiagnosticStatus.ERROR, "recording failed (see the log)"
        elif lost:
            level, message = DiagnosticStatus.WARN, (
                f"{lost} messages lost before reaching the recorder: "
                + ", ".join(f"{t} {c.lost}" for t, c in sorted(recording.counts.items()) if c.lost))
        else:
            level, message = DiagnosticStatus.OK, "recording"
        array = DiagnosticArray(status=[DiagnosticStatus(
            level=level, name=f"recorder: {self.get_fully_qualified_name()}", message=message,
            hardware_id=str(recording.path), values=values)])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)

    def _flush_if_due(self) -> None:
        self._poll_lost()
        try:
            self.recording.flush_if_due()
        except RecordingError as exc:
            self._fail(exc)

    def _fail(self, exc: RecordingError) -> None:
        self.get_logger().error(str(exc))
        self.failed = True
        self.stop_requested = True

    def drain(self) -> None:
        """Take, topic by topic, what had arrived before the stop request and is still
        waiting in the middleware (:mod:`.subscription_drain`)."""
        if self.failed or self.stop_requested_ns is None:
            return
        deadline_s = time.monotonic() + DRAIN_TIMEOUT_S
        taken = sum(take_arrived_before(subscription_taker(subscription), self._handlers_by_topic[topic],
                                        self.stop_requested_ns, deadline_s)
                    for topic, subscription in self._subscriptions_by_topic.items())
        if time.monotonic() >= deadline_s:
            self.get_logger().warning(f"stopping: gave up after {DRAIN_TIMEOUT_S:g} s taking the messages that "
                                      f"had arrived before the stop request ({taken} taken); the rest are not "
                                      "in the file")
        elif taken:
            self.get_logger().info(f"stopping: recorded {taken} messages that were waiting in the middleware")

    def close(self) -> None:
        """Finish the file and log what was received, written and lost."""
        self._poll_lost()
        try:
            self.recording.close()
        except RecordingError as exc:
            self.get_logger().error(str(exc))
            self.failed = True
        line = f"closed recording: {self.recording.summary_line()}"
        if self.recording.lost:
            self.get_logger().warning(line)
        else:
            self.get_logger().info(line)
        if self._pending_topics:
            self.get_logger().info(f"never published: {', '.join(self._pending_topics)}")


def main(args=None) -> int:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = RecorderNode()

        def request_stop(signum, _frame):
            if not node.stop_requested:
                node.stop_requested_ns = time.time_ns()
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
            if rclpy.ok():
                node.drain()
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 1 if node is not None and node.failed else 0


if __name__ == "__main__":
    sys.exit(main())

"""The sim node as a real process over real DDS, driven by an in-test rclpy node.

Timing assertions are deliberately loose (2 loaded cores): they tell "waits for a
command" from "steps on its own", never measure latency.
"""
from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from energy_aware_controller.model.robot_model import RobotModel
from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD
from energy_aware_controller.processes import running_node
from ros_probe import ros_init, spin_until

pytestmark = pytest.mark.ros

Q0 = np.array(IIWA7_START_POSE_RAD)


def _serialized_command(values) -> bytes:
    return serialize_message(Float64MultiArray(data=[float(v) for v in values]))


def stamp_s(msg: JointState) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class Driver:
    """The test's side of the loop: records states, clock and diagnostics, commands."""

    def __init__(self, robot: RobotModel):
        self.robot = robot
        self.node = Node("sim_test_driver")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.states: list[JointState] = []
        self.arrivals: list[float] = []  # steady-clock arrival time of each state
        self.clocks: list[Clock] = []
        self.diagnostics: list[DiagnosticStatus] = []
        self.respond = None  # None, or a function q -> command sent for each state
        self.node.create_subscription(JointState, "joint_states", self._on_state, qos_profile_sensor_data)
        self.node.create_subscription(Clock, "/clock", self.clocks.append, qos_profile_sensor_data)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        self.command_pub = self.node.create_publisher(Float64MultiArray, "effort_commands", 10)
        self.wrench_pub = self.node.create_publisher(WrenchStamped, "external_wrench", 10)
        self.joint_torque_pub = self.node.create_publisher(Float64MultiArray, "external_joint_torques", 10)

    def _on_state(self, msg: JointState) -> None:
        self.states.append(msg)
        self.arrivals.append(time.monotonic())
        if self.respond is not None:
            self.send(self.respond(np.asarray(msg.position)))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.diagnostics.extend(s for s in msg.status if s.name.startswith("sim"))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return self.robot.gravity_torque_nm(q)

    def send(self, values) -> None:
        self.command_pub.publish(Float64MultiArray(data=[float(v) for v in values]))

    def send_stamped(self, values, sec: int, nanosec: int) -> None:
        """A command that says which state it answers (as the controller's do)."""
        if nanosec < 0:
            sec, nanosec = sec - 1, nanosec + 1_000_000_000
        message = Float64MultiArray(data=[float(v) for v in values])
        message.layout.dim = [MultiArrayDimension(label=f"stamp:{sec:010d}.{nanosec:09d}", size=7, stride=7)]
        self.command_pub.publish(message)

    def push(self, body: str, force, torque=(0.0, 0.0, 0.0)) -> None:
        msg = WrenchStamped()
        msg.header.frame_id = body
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = map(float, force)
        msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = map(float, torque)
        self.wrench_pub.publish(msg)

    def wait_for_sim_subscriptions(self, timeout_s: float = 10.0) -> bool:
        pubs = (self.command_pub, self.wrench_pub, self.joint_torque_pub)
        return self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs), timeout_s)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, predicate, timeout_s: float = 10.0) -> bool:
        return spin_until(self.executor, predicate, timeout_s)

    def flange_position_m(self, q: np.ndarray) -> np.ndarray:
        data = self.robot.model.createData()
        pin.framesForwardKinematics(self.robot.model, data, q)
        return data.oMf[self.robot.frame_id("link_ee")].translation.copy()

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()


@pytest.fixture(scope="module")
def ros():
    ros_init()
    yield
    rclpy.try_shutdown()


@pytest.fixture
def driver(ros):
    d = Driver(RobotModel.from_urdf(iiwa7_urdf_path()))
    yield d
    d.close()


def sim_args(**params) -> list[str]:
    args = ["--ros-args"]
    for name, value in params.items():
        args += ["-p", f"{name}:={value}"]
    return args


LOCKSTEP_TOLERANCE_S = 0.25  # scheduling and transit on a loaded machine


def test_lockstep_waits_for_each_command_and_checks_them(driver):
    with running_node("sim", sim_args(clock_mode="lockstep", lockstep_timeout_s=1.5,
                                      command_timeout_s=10.0, clock_period_s=0.0)) as sim:
        assert driver.spin_until(lambda: driver.states, 15.0), sim.output()
        assert driver.wait_for_sim_subscriptions()
        first = driver.states[-1]
        assert list(first.name) == [f"A{i}" for i in range(1, 8)]
        np.testing.assert_allclose(first.position, Q0, atol=1e-12)

        # no command: the sim waits (no new state for a good while) ...
        count = len(driver.states)
        driver.spin_for(0.5)  # an observation window: no state may come in it
        waited = driver.states[count:]
        assert len(waited) <= 1, "lockstep stepped without a command before its timeout"

        # ... and steps at once, by publish_every_n_steps = 1 step, when one comes
        before = driver.states[-1]
        driver.send(driver.gravity(np.asarray(before.position)))
        assert driver.spin_until(lambda: driver.states[-1] is not before, 1.2), sim.output()
        assert stamp_s(driver.states[-1]) == pytest.approx(stamp_s(before) + 0.001, abs=1e-9)
        assert sim.wait_for_output("brakes released")

        # bad commands are refused with their reason and answer nothing
        before = driver.states[-1]
        driver.send([1.0, 2.0, 3.0])
        assert sim.wait_for_output("effort_commands refused: 3 values, expected 7"), sim.output()
        driver.send([0.0, float("nan"), 0, 0, 0, 0, 0])
        assert sim.wait_for_output("effort_commands refused: non-finite value")
        driver.spin_for(0.2)  # an observation window: no state may come in it
        assert driver.states[-1] is before

        # a command beyond the limits is clamped, applied and reported
        driver.send([500.0, *driver.gravity(np.asarray(before.position))[1:]])
        assert driver.spin_until(lambda: driver.states[-1] is not before, 1.2)
        assert driver.states[-1].effort[0] == pytest.approx(176.0)
        assert sim.wait_for_output("clamped to the torque limits on ['A1']")

        # no answer within the timeout: the same state again, sim time waits for the answer;
        # on the steady clock the sim counts with, within [timeout, timeout + its check period
        # (a quarter of the timeout) + LOCKSTEP_TOLERANCE_S] of the state before
        before = driver.states[-1]
        count = len(driver.states)
        assert driver.spin_until(lambda: len(driver.states) > count, 5.0)
        again = driver.states[-1]
        gap_s = driver.arrivals[count] - driver.arrivals[count - 1]
        assert 1.5 - 0.05 <= gap_s <= 1.5 + 1.5 / 4 + LOCKSTEP_TOLERANCE_S, f"published again after {gap_s:.3f} s"
        assert again.header.stamp == before.header.stamp
        np.testing.assert_array_equal(again.position, before.position)
        assert sim.wait_for_output("lockstep: no answer within 1.5 s")
        assert driver.spin_until(lambda: any(s.level >= DiagnosticStatus.WARN
                                             and "clamped" in s.message for s in driver.diagnostics), 3.0)
        assert driver.spin_until(
            lambda: driver.clocks and driver.clocks[-1].clock == driver.states[-1].header.stamp, 3.0), \
            "/clock (clock_period_s 0) should carry the time of the last joint state"

        # an answer stamped for another state is not taken; the answer to this one is
        stamp = before.header.stamp
        driver.send_stamped(driver.gravity(np.asarray(before.position)), stamp.sec, stamp.nanosec - 1000000)
        driver.spin_for(0.3)  # an observation window: the sim must not step in it
        assert driver.states[-1].header.stamp == stamp
        driver.send_stamped(driver.gravity(np.asarray(before.position)), stamp.sec, stamp.nanosec)
        assert driver.spin_until(lambda: driver.states[-1].header.stamp != stamp, 1.2), sim.output()
        assert stamp_s(driver.states[-1]) == pytest.approx(stamp_s(before) + 0.001, abs=1e-9)
        assert sim.alive()


def test_lockstep_applies_stamped_inputs_at_their_sim_time(driver):
    """A joint torque stamped 0.1 s ahead acts from the step that starts at 0.1 s: the first
    state that moves is the one stamped 0.101 s, in every run."""
    with running_node("sim", sim_args(clock_mode="lockstep", lockstep_timeout_s=0.5)) as sim:
        assert driver.wait_for_sim_subscriptions()
        assert driver.spin_until(lambda: driver.states, 15.0), sim.output()
        torque = Float64MultiArray(data=[0.0] * 6 + [2.0])
        torque.layout.dim = [MultiArrayDimension(label="stamp:0000000000.100000000", size=7, stride=7)]
        driver.joint_torque_pub.publish(torque)
        driver.spin_for(0.3)
        driver.respond = driver.gravity
        driver.send(driver.gravity(np.asarray(driver.states[-1].position)))
        assert driver.spin_until(lambda: driver.states and stamp_s(driver.states[-1]) > 0.15, 20.0), sim.output()
        moving = [round(stamp_s(s), 6) for s in driver.states if abs(s.velocity[6]) > 1e-3]
        assert moving and moving[0] == pytest.approx(0.101, abs=1e-9), moving[:3]
        assert sim.alive()


# sim time: the timeout counts from the step at which the last command was taken, which in
# lockstep can be a few lockstep timeouts (one 1 ms step each) after the state it answers
COMMAND_TIMEOUT_TOLERANCE_S = 0.010


REALTIME_TRANSIT_S = 0.1


def test_command_timeout_brakes_and_commands_release(driver):
    # real time: in lockstep sim time waits for the commands, so they never time out
    with running_node("sim", sim_args(clock_mode="realtime", command_timeout_s=0.05)) as sim:
        driver.respond = driver.gravity
        assert driver.wait_for_sim_subscriptions()
        assert driver.spin_until(lambda: len(driver.states) > 300, 20.0), sim.output()
        q = np.asarray(driver.states[-1].position)
        assert np.abs(q - Q0).max() < 1e-3, "gravity compensation should hold the start pose"

        answered = []  # stamps of the states the driver answered (sim time)

        def gravity_answer(q):
            answered.append(stamp_s(driver.states[-1]))
            return driver.gravity(q)
        driver.respond = gravity_answer
        assert driver.spin_until(lambda: len(answered) > 20, 10.0), sim.output()
        # the engagement judged is the one that follows the answers stopping: an earlier one
        # is in the output too when this process itself stalled for longer than the timeout
        # while answering (a full garbage collection can), and the sim released its brakes
        # again at the next answer
        engaged = "command timeout): brakes engaged, holding position"
        engaged_before = sim.output().count(engaged)
        driver.respond = None
        last_answer_s = answered[-1]
        assert driver.spin_until(lambda: sim.output().count(engaged) > engaged_before, 10.0), sim.output()
        # states of the braked sim: 20 more than had arrived at its log line (the last ones
        # judged below then come after any that were on their way before it braked)
        braked = len(driver.states)
        assert driver.spin_until(lambda: len(driver.states) >= braked + 20, 5.0), sim.output()
        held = [np.asarray(s.position) for s in driver.states[-5:]]
        assert all(np.array_equal(h, held[0]) for h in held), \
            f"the arm's positions are not held: {[h.tolist() for h in held]}\n{sim.output()[-2000:]}"
        assert not np.any(driver.states[-1].velocity)
        # on the sim's clock: braked no sooner than command_timeout_s after the last answered
        # state and no later than that plus the tolerance and the answer's way to the sim (in
        # real time the sim counts from the step at which the answer arrived, up to
        # REALTIME_TRANSIT_S of sim time after the state it answers on a loaded machine)
        braked_s = next(stamp_s(s) for s in driver.states if stamp_s(s) > last_answer_s and not np.any(s.velocity))
        assert 0.05 - 1e-9 <= braked_s - last_answer_s <= 0.05 + COMMAND_TIMEOUT_TOLERANCE_S + REALTIME_TRANSIT_S, \
            f"braked {braked_s - last_answer_s:.4f} s of sim time after the last command (timeout 0.05 s)"
        assert driver.spin_until(lambda: any(s.level == DiagnosticStatus.ERROR
                                             for s in driver.diagnostics), 3.0)

        released_before = sim.output().count("brakes released")
        resumed = len(answered)

        def nudging_answer(q):
            # gravity plus a small torque on A7: once released the arm moves for certain (the
            # gravity answer alone can hold it so exactly that its velocity stays zero)
            return gravity_answer(q) + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.05])
        driver.respond = nudging_answer
        assert driver.spin_until(lambda: sim.output().count("brakes released") > released_before, 10.0)
        assert driver.spin_until(lambda: len(answered) > resumed + 5, 10.0)
        # released on the step the first new command acts on: the next state moves again. The
        # log line can reach this process before the states published after it, so the first
        # moving state is waited for; how late it is, is judged on the sim's clock below
        first_command_s = answered[resumed]

        def first_moving_s():
            return next((stamp_s(s) for s in driver.states if stamp_s(s) > first_command_s and np.any(s.velocity)),
                        None)
        assert driver.spin_until(lambda: first_moving_s() is not None, 5.0), \
            f"no state moved after the first command (answered the state at {first_command_s:.3f} s)\n" \
            f"{sim.output()[-2000:]}"
        moving_s = first_moving_s()
        assert moving_s - first_command_s <= COMMAND_TIMEOUT_TOLERANCE_S + REALTIME_TRANSIT_S, \
            f"brakes released {moving_s - first_command_s:.4f} s of sim time after the first command"
        assert sim.alive()


def test_external_wrench_and_joint_torques_act(driver):
    with running_node("sim", sim_args(clock_mode="lockstep", lockstep_timeout_s=0.005)) as sim:
        driver.respond = driver.gravity
        assert driver.wait_for_sim_subscriptions()
        assert driver.spin_until(lambda: len(driver.states) > 50, 20.0), sim.output()
        start = driver.flange_position_m(np.asarray(driver.states[-1].position))
        driver.push("link_ee", (0.0, 20.0, 0.0))
        assert sim.wait_for_output("external wrench on link_ee")
        count = len(driver.states)
        assert driver.spin_until(lambda: len(driver.states) > count + 150, 20.0)
        moved = driver.flange_position_m(np.asarray(driver.states[-1].position)) - start
        assert moved[1] > 5e-3, moved
        driver.push("link_ee", (0.0, 0.0, 0.0))

        driver.push("no_such_link", (1.0, 0.0, 0.0))
        assert sim.wait_for_output("external_wrench refused: unknown body 'no_such_link'")

        q7 = driver.states[-1].position[6]
        driver.joint_torque_pub.publish(Float64MultiArray(data=[0.0] * 6 + [2.0]))
        assert sim.wait_for_output("external joint torques")
        count = len(driver.states)
        assert driver.spin_until(lambda: len(driver.states) > count + 150, 20.0)
        assert driver.states[-1].position[6] > q7 + 0.01
        driver.joint_torque_pub.publish(Float64MultiArray(data=[1.0] * 3))
        assert sim.wait_for_output("external_joint_torques refused: external joint torques must have 7 values")
        assert sim.alive()


def test_realtime_mode_follows_the_wall_clock(driver):
    with running_node("sim", sim_args(clock_mode="realtime", publish_every_n_steps=2)) as sim:
        assert driver.spin_until(lambda: driver.states, 15.0), sim.output()
        driver.states.clear()
        driver.clocks.clear()
        assert driver.spin_until(lambda: driver.states, 5.0)
        start_wall = time.monotonic()
        first_s = stamp_s(driver.states[0])
        # sim time advances (a bounded wait, however loaded the machine) ...
        assert driver.spin_until(lambda: stamp_s(driver.states[-1]) - first_s >= 0.5, 20.0), sim.output()
        wall = time.monotonic() - start_wall
        stamps = [stamp_s(s) for s in driver.states]
        # ... and never runs ahead of the wall clock (real-time pacing), give or take how long the
        # first state waited in the test's executor (its 10 ms spin slices) before it was read
        assert stamps[-1] - stamps[0] <= wall + 0.025, (stamps[-1] - stamps[0], wall)
        steps = np.round(np.diff(stamps) / 0.001)
        assert np.all(steps % 2 == 0) and np.all(steps > 0), "publish every 2 steps"
        # /clock: every clock_period_s (default 10 ms) of sim time, each with the time of the
        # state that reaches it (a multiple of the 2 ms publish period; after a late state
        # the next /clock can come sooner). Best-effort subscription: one may be lost.
        clocks = np.array([c.clock.sec + 1e-9 * c.clock.nanosec for c in driver.clocks])
        assert len(clocks) > 10
        np.testing.assert_allclose(np.round(clocks / 0.002) * 0.002, clocks, atol=1e-9)
        # the first state at or after each 10 ms boundary of sim time goes out as /clock: one
        # per 10 ms bin, bins strictly increasing (a bin is skipped only by a catch-up or a loss)
        bins = np.floor(clocks / 0.01 + 1e-9)
        assert np.all(np.diff(bins) >= 1), np.diff(clocks)
        assert len(clocks) >= 0.5 * (bins[-1] - bins[0] + 1), (len(clocks), bins[-1] - bins[0] + 1)
        assert sim.wait_for_output("brakes on until the first effort command")


def test_realtime_pacing_steps_once_per_tick_and_catches_up_with_one_state(ros, monkeypatch):
    """The real-time tick in-process (no DDS timing): on time or a little early it takes
    one step and publishes it; 40 ms late it takes the 40 steps at once and publishes
    only the newest state (an older one would be stale before anyone read it). A
    command takes the next step at once, and the deadline only publishes it."""
    from energy_aware_controller.nodes.sim_node import SimNode

    import energy_aware_controller.nodes.sim_node as sim_node_module

    node = SimNode()
    fake_now = {"s": time.monotonic()}

    class FakeTime:  # the node's monotonic clock, set by the test: no scheduling noise
        monotonic = staticmethod(lambda: fake_now["s"])

        def __getattr__(self, name):
            return getattr(time, name)
    monkeypatch.setattr(sim_node_module, "time", FakeTime())
    node._pacer.clock = FakeTime.monotonic
    try:
        published = []
        publish = node._publish_state

        def record():
            publish()
            published.append(node._step_count)
        node._publish_state = record
        start = node._step_count
        node._pacer.steps_at_wall_start = start

        def tick_at(elapsed_steps: float) -> None:  # the tick runs this many steps after the start
            node._pacer.wall_start = fake_now["s"] - elapsed_steps * 0.001
            node._realtime_tick()
        tick_at(1.2)                                   # on time (a little late)
        assert node._step_count == start + 1 and published == [start + 1]
        tick_at(1.9)                                   # the next one 0.3 step early: still one step
        assert node._step_count == start + 2 and published[-1] == start + 2
        tick_at(42.9)                                  # 40 steps late: all at once, one state
        assert node._step_count == start + 42 and published[-2:] == [start + 2, start + 42]

        # a command steps ahead to the next state at once; its deadline only publishes it
        node._on_command(_serialized_command([0.0] * 7))
        assert node._step_count == start + 43 and published[-1] == start + 42
        node._on_command(_serialized_command([0.0] * 7))  # a second one: kept, no more steps
        assert node._step_count == start + 43
        tick_at(43.1)
        assert node._step_count == start + 43 and published[-1] == start + 43
        tick_at(44.1)                                  # no command came: the deadline steps
        assert node._step_count == start + 44 and published[-1] == start + 44
    finally:
        node.destroy_node()


def test_the_old_payload_names_are_taken_with_a_warning_naming_the_shared_ones(driver):
    """The sim's payload has the controller's names (payload.mass_kg, payload.com_in_ee_m);
    a launch file with the old ones still starts, the values taken, a WARN naming the new name."""
    from rcl_interfaces.srv import GetParameters

    with running_node("sim", sim_args(clock_mode="lockstep", payload_mass_kg=2.0,
                                      payload_com_in_flange_m="[0.0, 0.0, 0.1]")) as sim:
        assert sim.wait_for_output("simulating", timeout_s=30.0), sim.output()[-2000:]
        output = sim.output()
        assert "parameter payload_mass_kg is deprecated: use payload.mass_kg" in output, output[-2000:]
        assert "parameter payload_com_in_flange_m is deprecated: use payload.com_in_ee_m" in output, output[-2000:]
        client = driver.node.create_client(GetParameters, "/sim/get_parameters")
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(GetParameters.Request(names=["payload.mass_kg", "payload.com_in_ee_m"]))
        assert driver.spin_until(future.done, 10.0)
        mass, com = future.result().values
        assert mass.double_value == 2.0
        assert list(com.double_array_value) == [0.0, 0.0, 0.1]
        driver.node.destroy_client(client)

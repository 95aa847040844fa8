"""A KUKA controller on the FRI wire, backed by a MuJoCo iiwa 7 (ROS-free).

Plays the robot side of FRI for tests and for running the whole hardware path
without a robot. Usable in-process (:class:`FriRobotEmulator`: ``start()`` runs
its own thread) and wrapped by the ``fri_robot`` node.

Every send period (1–10 ms of simulated time, paced by the wall clock; when this
process is late it does not catch up with a burst of cycles — the simulated time
falls behind instead, see :meth:`FriRobotEmulator.run`) it

1. judges the monitoring messages whose reply deadline has passed: answered in
   time if a command reflecting its sequence counter **arrived** within
   ``reply_deadline_cycles`` send periods of the moment the message was sent
   (default 1: before the next message, as the real robot expects). Arrival is
   the kernel's receive time stamp (:mod:`.receive_timestamps`) and the
   deadline runs from the actual ``sendto``, so the emulator's own scheduling
   delays — reading its socket late, or sending a late message right after
   the previous one to catch up with the wall clock — are not held against the
   client: a real controller never has them. Larger values let tests on a
   loaded machine keep a 1 ms send period without Python scheduling hiccups
   ending the session; a timely reply to a newer message also covers the older
   ones still waiting (a client that skipped stale messages is keeping up:
   ``superseded_replies``) — except those whose monitoring message or reply the
   loss impairment dropped, which are missed at once. A reply after its
   deadline counts as missed and as late;
2. updates the connection quality from the share of timely replies over the
   last ``quality_window`` messages that expected one: ≥ 98 % EXCELLENT,
   ≥ 80 % GOOD, ≥ 50 % FAIR, else POOR (KUKA's thresholds are not public);
3. steps the session state machine::

       IDLE ─(session opened)→ MONITORING_WAIT ─(quality ≥ GOOD)→ MONITORING_READY
       ─(overlay started, ``commanding_delay_s`` later)→ COMMANDING_WAIT
       ─(``commanding_wait_cycles`` valid commands)→ COMMANDING_ACTIVE

   quality below GOOD while READY or commanding falls back to MONITORING_WAIT
   (the overlay is aborted; with ``auto_start_commanding`` it restarts once the
   quality is back). A safety stop ends in IDLE with ``safetyState`` =
   SAFETY_STOP_LEVEL_1 and the drives OFF until :meth:`reset_safety_stop`;
4. advances the MuJoCo plant by one send period. In COMMANDING_ACTIVE with
   TORQUE mode the joint torque is (FRI.md, "Torque mode and gravity")::

       τ = g(q) + K (q_cmd − q) − D q̇ + τ_FRI      (clipped to the drive limits)

   with the joint impedance K, D of the "Java application" (default 0, 0) and
   ``τ_ext`` (:meth:`set_external_torque`) added to the plant. τ_FRI is the
   newest command's torque, but never one older than ``reply_deadline_cycles``
   (then zero: the arm floats on the robot's gravity compensation). In every other
   state the arm is position-held (brakes / the application's position hold):
   the plant is not stepped and q̇ = 0;
5. sends the monitoring message: measured q, measured torque (the drive
   torque; when held, g(q) − τ_ext), external torque (= τ_ext, a perfect
   estimate), commanded q (FRI 1.x) and τ, ipo q (commanding states only:
   the position held at COMMANDING_WAIT, then the client's commanded
   positions), the simulated time stamp, robot and connection info.

Safety (checked on every command in COMMANDING_WAIT / ACTIVE): a commanded
position further than ``max_position_deviation_rad`` from the position measured
in the monitoring message it answers, outside the joint limits, or moving faster
than ``velocity_limit_factor`` × the joint velocity limit from the previous
commanded one (over the messages between the two), or a non-finite torque, stops
the session. (Against the message answered rather than the position at arrival,
so that a scheduling stall of this Python process or the client's — which a real
controller never has — does not end the session; commands answering messages
more than 256 cycles old get only the limit and finiteness checks.) A command without ``jointPosition`` (or without
``jointTorque`` in TORQUE mode) aborts the overlay.

Impairments for tests: ``loss_probability`` drops each datagram (both ways),
``duplicate_probability`` sends a monitoring message twice, ``delay_s`` holds
every received command that long before the robot sees it.
"""
from __future__ import annotations

import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from ..core.errors import ConfigError, InputError
from ..core.robot_model import RobotModel
from ..description import iiwa7_urdf_path
from ..sim.mujoco_plant import PlantOptions, build_plant
from .gravity import gravity_function
from .client import TurnaroundHistogram
from .receive_timestamps import enable_receive_timestamps, receive_with_timestamp
from .schema import schema_for
from .wire import (MONITORING_MESSAGE_ID, NUMBER_OF_JOINTS, decode_command, encode_monitoring,
                   next_counter)

DEFAULT_INITIAL_POSITION_RAD = (0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0)
QUALITY_THRESHOLDS = ((0.98, "EXCELLENT"), (0.80, "GOOD"), (0.50, "FAIR"))


@dataclass(frozen=True)
class EmulatorConfig:
    """The emulated robot's settings (what a Sunrise application would configure)."""

    fri_version: str = "1.15"
    send_period_ms: int = 1
    receive_multiplier: int = 1
    client_host: str = "127.0.0.1"
    client_port: int = 30200
    bind_host: str = "127.0.0.1"
    bind_port: int = 0
    client_command_mode: str = "TORQUE"
    stiffness_nm_per_rad: tuple[float, ...] = (0.0,) * NUMBER_OF_JOINTS
    damping_nms_per_rad: tuple[float, ...] = (0.0,) * NUMBER_OF_JOINTS
    initial_position_rad: tuple[float, ...] = DEFAULT_INITIAL_POSITION_RAD
    auto_start_commanding: bool = True
    commanding_delay_s: float = 0.1
    commanding_wait_cycles: int = 10
    quality_window: int = 200
    reply_deadline_cycles: int = 1
    max_position_deviation_rad: float = 0.1
    velocity_limit_factor: float = 2.0
    loss_probability: float = 0.0
    duplicate_probability: float = 0.0
    delay_s: float = 0.0
    seed: int = 0
    urdf_path: str = ""

    def __post_init__(self) -> None:
        schema = schema_for(self.fri_version)
        if int(self.send_period_ms) != self.send_period_ms or not 1 <= self.send_period_ms <= 10:
            raise ConfigError(f"send_period_ms must be an integer in 1..10, got {self.send_period_ms!r}")
        if not 0 <= int(self.receive_multiplier) <= 100:
            raise ConfigError(f"receive_multiplier must be in 0..100, got {self.receive_multiplier!r}")
        if self.client_command_mode not in schema.enums["ClientCommandMode"]:
            raise ConfigError(f"client_command_mode {self.client_command_mode!r} is not one of "
                              f"{list(schema.enums['ClientCommandMode'])} (FRI {self.fri_version})")
        for name in ("stiffness_nm_per_rad", "damping_nms_per_rad", "initial_position_rad"):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.shape != (NUMBER_OF_JOINTS,) or not np.all(np.isfinite(values)):
                raise ConfigError(f"{name} needs {NUMBER_OF_JOINTS} finite values, got {getattr(self, name)!r}")
            if name != "initial_position_rad" and np.any(values < 0):
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("loss_probability", "duplicate_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)!r}")
        for name in ("delay_s", "commanding_delay_s"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ConfigError(f"{name} must be finite and >= 0, got {getattr(self, name)!r}")
        for name in ("max_position_deviation_rad", "velocity_limit_factor"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ConfigError(f"{name} must be finite and > 0, got {getattr(self, name)!r}")
        if self.quality_window < 10:
            raise ConfigError(f"quality_window must be >= 10 messages, got {self.quality_window!r}")
        if not 1 <= self.reply_deadline_cycles <= 1000:
            raise ConfigError(f"reply_deadline_cycles must be in 1..1000, got {self.reply_deadline_cycles!r}")
        if self.commanding_wait_cycles < 1:
            raise ConfigError(f"commanding_wait_cycles must be >= 1, got {self.commanding_wait_cycles!r}")


@dataclass
class EmulatorCounters:
    monitoring_sent: int = 0
    monitoring_dropped: int = 0
    monitoring_duplicated: int = 0
    commands_received: int = 0
    commands_dropped: int = 0
    bad_commands: int = 0
    timely_replies: int = 0
    late_replies: int = 0
    missed_replies: int = 0
    superseded_replies: int = 0
    stale_torque_dropped: int = 0
    overruns: int = 0  # cycles started more than half a period late (simulated time fell behind)
    overlay_aborts: int = 0
    safety_stops: int = 0
    torque_clipped: int = 0


@dataclass
class EmulatorStatus:
    session_state: str = "IDLE"
    quality: str = "POOR"
    safety_state: str = "NORMAL_OPERATION"
    sequence_counter: int = 0
    stop_reason: str = ""
    last_error: str = ""
    counters: EmulatorCounters = field(default_factory=EmulatorCounters)
    state_history: list = field(default_factory=list)


class FriRobotEmulator:
    """See module docstring. ``start()``/``stop()`` run it in a thread; ``address`` is its socket."""

    def __init__(self, config: EmulatorConfig = EmulatorConfig()):
        self.config = config
        self.schema = schema_for(config.fri_version)
        urdf = Path(config.urdf_path) if config.urdf_path else iiwa7_urdf_path()
        self.robot = RobotModel.from_urdf(urdf)
        if len(self.robot.joint_names) != NUMBER_OF_JOINTS:
            raise ConfigError(f"{urdf} has {len(self.robot.joint_names)} joints, FRI needs {NUMBER_OF_JOINTS}")
        self.model = build_plant(urdf, PlantOptions())
        self.data = mujoco.MjData(self.model)
        self._gravity_nm = gravity_function(self.robot)
        self._steps_per_cycle = max(1, round(config.send_period_ms / 1000.0 / self.model.opt.timestep))
        self._period_s = config.send_period_ms / 1000.0
        self._multiplier = max(1, int(config.receive_multiplier))
        self._rng = random.Random(config.seed)
        self._states = self.schema.enums["FRISessionState"]
        self._mode = self.schema.enum_value("ClientCommandMode", config.client_command_mode)
        self._torque_mode = self._mode == self.schema.enum_value("ClientCommandMode", "TORQUE")
        self._K = np.asarray(config.stiffness_nm_per_rad, dtype=float)
        self._D = np.asarray(config.damping_nms_per_rad, dtype=float)
        self._effort = self.robot.limits.effort_nm
        self._lower, self._upper = self.robot.limits.lower_rad, self.robot.limits.upper_rad
        self._max_step_rad = (config.velocity_limit_factor * self.robot.limits.velocity_rad_per_s
                              * self._period_s * self._multiplier)
        self.status = EmulatorStatus()
        self.latency = TurnaroundHistogram()
        self._lock = threading.Lock()
        self._external_torque = np.zeros(NUMBER_OF_JOINTS)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((config.bind_host, int(config.bind_port)))
        except OSError as exc:
            self._sock.close()
            raise ConfigError(f"cannot bind UDP {config.bind_host}:{config.bind_port}: {exc}") from None
        self._sock.setblocking(False)
        enable_receive_timestamps(self._sock)
        self._drained_until_ns = 0  # every reply that arrived before this was read
        self._deadline_ns = int(round(config.reply_deadline_cycles * self._period_s * 1e9))
        self.address = self._sock.getsockname()
        self._client = (config.client_host, int(config.client_port))
        self._thread: threading.Thread | None = None
        self._running = threading.Event()
        self._monitoring = self._monitoring_template()
        self._monitoring_checked = False
        self._commanding_enabled = config.auto_start_commanding
        self.set_impairments(config.loss_probability, config.duplicate_probability, config.delay_s)
        self.reset(config.initial_position_rad)

    # --- control from tests / the node ---

    def reset(self, q_rad) -> None:
        """Arm at rest at ``q_rad``, session back to IDLE, counters kept."""
        with self._lock:
            self.data.qpos[:] = np.asarray(q_rad, dtype=float)
            self.data.qvel[:] = 0.0
            mujoco.mj_forward(self.model, self.data)
            self._state = self._states["IDLE"]
            self._safety = "NORMAL_OPERATION"
            self._state_since_s = 0.0
            self._sim_time_s = 0.0
            self._sequence = 0
            self._reflected = 0
            self._pending: list[tuple[int, bytes]] = []  # (arrival ns + delay_s, datagram)
            self._cycle_index = 0
            self._outstanding: dict[int, int] = {}  # sequence -> time.time_ns() it was sent
            self._window: list[bool] = []
            self._wait_valid = 0
            self._stop_request = ""
            self._abort_request = ""
            self._q_hold = self.data.qpos.copy()
            self._q_cmd = self.data.qpos.copy()
            self._q_cmd_prev: np.ndarray | None = None
            self._q_cmd_prev_cycle = 0  # sequence counter the previous checked command reflected
            self._sent_q: dict[int, np.ndarray] = {}
            self._tau_cmd = np.zeros(NUMBER_OF_JOINTS)
            self._tau_cmd_cycle = 0
            self._tau_drive = self._gravity_nm(self.data.qpos)
            self._record_state()

    def reset_safety_stop(self) -> None:
        """Acknowledge a safety stop: the session reopens (IDLE → MONITORING_WAIT)."""
        with self._lock:
            self._safety = "NORMAL_OPERATION"
            self._stop_request = ""
            self.status.stop_reason = ""

    def set_commanding(self, enabled: bool) -> None:
        """Start (or end) the application's FRI overlay motion."""
        self._commanding_enabled = bool(enabled)

    def set_impairments(self, loss_probability: float, duplicate_probability: float = 0.0,
                        delay_s: float = 0.0) -> None:
        """Change packet loss / duplication / delay while running (see module docstring)."""
        for name, value in (("loss_probability", loss_probability),
                            ("duplicate_probability", duplicate_probability)):
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {value!r}")
        if not (np.isfinite(delay_s) and delay_s >= 0):
            raise ConfigError(f"delay_s must be finite and >= 0, got {delay_s!r}")
        self._loss, self._duplicate, self._delay_s = float(loss_probability), float(duplicate_probability), float(delay_s)

    def set_external_torque(self, torque_nm) -> None:
        """Joint torques (N m) applied by "the environment" while the arm is free."""
        torque = np.asarray(torque_nm, dtype=float)
        if torque.shape != (NUMBER_OF_JOINTS,) or not np.all(np.isfinite(torque)):
            raise InputError(f"external torque needs {NUMBER_OF_JOINTS} finite values, got {torque_nm!r}")
        self._external_torque = torque

    def joint_position_rad(self) -> np.ndarray:
        with self._lock:
            return self.data.qpos.copy()

    def joint_velocity_rad_per_s(self) -> np.ndarray:
        with self._lock:
            return self.data.qvel.copy()

    def commanded_torque_nm(self) -> np.ndarray:
        """The FRI torque (jointTorque) the robot applies now (zero outside COMMANDING_ACTIVE)."""
        with self._lock:
            return self._tau_cmd.copy()

    @property
    def sim_time_s(self) -> float:
        return self._sim_time_s

    # --- thread ---

    def start(self) -> tuple[str, int]:
        self._running.set()
        self._thread = threading.Thread(target=self.run, name="fri_robot", daemon=True)
        self._thread.start()
        return self.address

    def stop(self) -> None:
        self._running.clear()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def close(self) -> None:
        self.stop()
        self._sock.close()

    def __enter__(self) -> "FriRobotEmulator":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self) -> None:
        """The robot's cycle, paced by the wall clock until ``stop()``."""
        self._running.set()
        next_s = time.monotonic()
        while self._running.is_set():
            while True:
                wait_s = next_s - time.monotonic()
                if wait_s <= 0:
                    break
                readable, _, _ = select.select([self._sock], [], [], wait_s)
                if readable:
                    self._drain()
            self._drain()
            try:
                self.cycle()
            except Exception as exc:  # keep playing the robot; report
                self.status.last_error = f"emulator cycle failed: {exc!r}"
            next_s += self._period_s
            earliest_s = time.monotonic() + 0.5 * self._period_s
            if next_s < earliest_s:
                # late (this process was not scheduled): no catch-up burst. A burst would
                # advance the plant several periods faster than the client can see and
                # answer, i.e. with torques older in simulated time than a real robot, which
                # is never late, ever applies; the simulated time lags the wall clock instead
                self.status.counters.overruns += 1
                next_s = earliest_s

    def _drain(self) -> None:
        self._drained_until_ns = time.time_ns()
        while True:
            try:
                data, _, arrival_ns = receive_with_timestamp(self._sock)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self.status.last_error = f"receive failed: {exc}"
                return
            self.receive_command(data, arrival_ns=arrival_ns)

    # --- one received command ---

    def receive_command(self, data: bytes, arrival_ns: int | None = None) -> None:
        """A datagram from the client (impairments applied here); ``arrival_ns``: when it
        arrived, ``time.time_ns()`` clock, default now."""
        counters = self.status.counters
        if self._loss and self._rng.random() < self._loss:
            counters.commands_dropped += 1
            self._lost_reply(data)
            return
        arrival_ns = time.time_ns() if arrival_ns is None else arrival_ns
        if self._delay_s > 0:  # the robot sees it delay_s later
            self._pending.append((arrival_ns + int(self._delay_s * 1e9), data))
            return
        self._process_command(data, arrival_ns)

    def _lost_reply(self, data: bytes) -> None:
        """A reply the impairment dropped is missed for sure (no later reply may cover it)."""
        try:
            reflected = decode_command(self.schema, data).header.reflectedSequenceCounter
        except InputError:
            return
        with self._lock:
            if self._outstanding.pop(reflected, None) is not None:
                self.status.counters.missed_replies += 1
                self._window.append(False)

    def _release_delayed(self) -> None:
        now_ns = time.time_ns()
        due = [item for item in self._pending if item[0] <= now_ns]
        self._pending = [item for item in self._pending if item[0] > now_ns]
        for arrival_ns, data in due:
            self._process_command(data, arrival_ns)

    def _process_command(self, data: bytes, arrival_ns: int) -> None:
        counters = self.status.counters
        try:
            command = decode_command(self.schema, data)
        except InputError as exc:
            counters.bad_commands += 1
            self.status.last_error = str(exc)
            return
        counters.commands_received += 1
        header = command.header
        self._reflected = header.sequenceCounter
        reflected = header.reflectedSequenceCounter
        sent_ns = self._outstanding.pop(reflected, None)
        if sent_ns is not None and arrival_ns - sent_ns <= self._deadline_ns:
            counters.timely_replies += 1
            self._window.append(True)
            self.latency.add(arrival_ns - sent_ns)
            # a client that skipped older waiting messages to answer this newer one in
            # time is keeping up: those whose deadline this reply still met count as
            # answered (the others are missed)
            for seq in [seq for seq in self._outstanding if seq < reflected]:
                superseded = arrival_ns - self._outstanding.pop(seq) <= self._deadline_ns
                counters.superseded_replies += superseded
                counters.missed_replies += not superseded
                self._window.append(superseded)
        elif sent_ns is not None:  # arrived after its deadline, before this emulator judged it
            counters.late_replies += 1
            counters.missed_replies += 1
            self._window.append(False)
        else:
            counters.late_replies += 1
        if self._state in (self._states["COMMANDING_WAIT"], self._states["COMMANDING_ACTIVE"]):
            self._check_command(command)

    def _check_command(self, command) -> None:
        data = command.commandData
        if not data.HasField("jointPosition") or (self._torque_mode and not data.HasField("jointTorque")):
            self._abort_request = "command without jointPosition" + (" / jointTorque" if self._torque_mode else "")
            return
        q_cmd = np.asarray(data.jointPosition.value, dtype=float)
        reflected = command.header.reflectedSequenceCounter
        q = self._sent_q.get(reflected)  # what the client saw when it answered
        if not np.all(np.isfinite(q_cmd)):
            self._stop_request = f"commanded position {q_cmd.tolist()} is not finite"
            return
        deviation = np.abs(q_cmd - q) if q is not None else np.zeros(NUMBER_OF_JOINTS)
        if np.any(deviation > self.config.max_position_deviation_rad):
            joint = int(np.argmax(deviation))
            self._stop_request = (f"commanded position of A{joint + 1} {q_cmd[joint]:.4f} rad is "
                                  f"{deviation[joint]:.4f} rad from the measured {q[joint]:.4f} rad "
                                  f"(limit {self.config.max_position_deviation_rad} rad)")
            return
        outside = np.flatnonzero((q_cmd < self._lower) | (q_cmd > self._upper))
        if outside.size:
            joint = int(outside[0])
            self._stop_request = (f"commanded position of A{joint + 1} {q_cmd[joint]:.4f} rad is outside "
                                  f"[{self._lower[joint]:.4f}, {self._upper[joint]:.4f}]")
            return
        if self._q_cmd_prev is not None and q is not None:
            cycles = max(1, reflected - self._q_cmd_prev_cycle)  # lost messages: more time passed
            step = np.abs(q_cmd - self._q_cmd_prev)
            limit = self._max_step_rad * cycles
            if np.any(step > limit):
                joint = int(np.argmax(step - limit))
                self._stop_request = (f"commanded position of A{joint + 1} jumped {step[joint]:.4f} rad in "
                                      f"{cycles} cycle(s) (limit {limit[joint]:.4f} rad)")
                return
        if self._torque_mode:
            tau = np.asarray(data.jointTorque.value, dtype=float)
            if not np.all(np.isfinite(tau)):
                self._stop_request = f"commanded torque {tau.tolist()} is not finite"
                return
            if self._state == self._states["COMMANDING_ACTIVE"]:
                self._tau_cmd = tau
                self._tau_cmd_cycle = self._cycle_index
        if q is not None:
            self._q_cmd_prev = q_cmd
            self._q_cmd_prev_cycle = reflected
        if self._state == self._states["COMMANDING_ACTIVE"]:
            self._q_cmd = q_cmd
        else:
            self._wait_valid += 1

    # --- one robot cycle ---

    def cycle(self) -> None:
        """Judge the last reply, step the session and the plant, send a monitoring message."""
        with self._lock:
            if self._pending:
                self._release_delayed()
            self._judge_reply()
            self._step_session()
            self._step_plant()
            self._send_monitoring()

    def _judge_reply(self) -> None:
        """Messages past their deadline without a reply count as missed (only those whose
        deadline passed before the socket was last read: a reply may still wait in it)."""
        self._cycle_index += 1
        latest_sent_ns = self._drained_until_ns - self._deadline_ns
        expired = [seq for seq, sent_ns in self._outstanding.items() if sent_ns < latest_sent_ns]
        for seq in expired:
            del self._outstanding[seq]
            self.status.counters.missed_replies += 1
            self._window.append(False)
        if len(self._window) > self.config.quality_window:
            del self._window[:len(self._window) - self.config.quality_window]

    def _quality(self) -> str:
        share = sum(self._window) / self.config.quality_window
        for threshold, name in QUALITY_THRESHOLDS:
            if share >= threshold:
                return name
        return "POOR"

    def _set_state(self, name: str, reason: str = "") -> None:
        self._state = self._states[name]
        self._state_since_s = self._sim_time_s
        if name in ("IDLE", "MONITORING_WAIT", "MONITORING_READY"):
            self._q_hold = self.data.qpos.copy()
            self._q_cmd = self._q_hold.copy()
            self._q_cmd_prev = None
            self._tau_cmd = np.zeros(NUMBER_OF_JOINTS)
        if name == "COMMANDING_WAIT":
            self._q_hold = self.data.qpos.copy()
            self._q_cmd = self._q_hold.copy()
            self._q_cmd_prev = None
            self._wait_valid = 0
        if name == "IDLE":
            self._window = []
            self._outstanding.clear()
        self._record_state(reason)

    def _record_state(self, reason: str = "") -> None:
        name = self.schema.enum_name("FRISessionState", self._state)
        self.status.session_state = name
        self.status.state_history.append((self._sim_time_s, name, reason))

    def _step_session(self) -> None:
        quality = self._quality()
        self.status.quality = quality
        good = quality in ("GOOD", "EXCELLENT")
        states = self._states
        state = self._state
        elapsed = self._sim_time_s - self._state_since_s
        if self._stop_request and self._safety == "NORMAL_OPERATION" and state != states["IDLE"]:
            self.status.counters.safety_stops += 1
            self._safety = "SAFETY_STOP_LEVEL_1"
            self.status.stop_reason = self._stop_request
            self._set_state("IDLE", self._stop_request)
            return
        self._stop_request = ""
        if state == states["IDLE"]:
            if self._safety == "NORMAL_OPERATION":
                self._set_state("MONITORING_WAIT", "session opened")
            return
        if state == states["MONITORING_WAIT"]:
            if good:
                self._set_state("MONITORING_READY", f"quality {quality}")
            return
        if not good:
            if state != states["MONITORING_READY"]:
                self.status.counters.overlay_aborts += 1
            self._set_state("MONITORING_WAIT", f"quality {quality}")
            return
        if state == states["MONITORING_READY"]:
            if self._commanding_enabled and elapsed >= self.config.commanding_delay_s:
                self._set_state("COMMANDING_WAIT", "overlay started")
            return
        if self._abort_request or not self._commanding_enabled:
            reason = self._abort_request or "overlay ended by the application"
            self._abort_request = ""
            self.status.counters.overlay_aborts += 1
            self._set_state("MONITORING_READY", reason)
            return
        if state == states["COMMANDING_WAIT"] and self._wait_valid >= self.config.commanding_wait_cycles:
            self._set_state("COMMANDING_ACTIVE", f"{self._wait_valid} valid commands")

    def _step_plant(self) -> None:
        data = self.data
        active = self._state == self._states["COMMANDING_ACTIVE"]
        external = self._external_torque
        if not active:
            data.qvel[:] = 0.0
            self._tau_drive = self._gravity_nm(data.qpos) - external
            self._sim_time_s += self._period_s
            return
        stale = self._cycle_index - self._tau_cmd_cycle > self.config.reply_deadline_cycles
        if stale and self._tau_cmd.any():
            self._tau_cmd = np.zeros(NUMBER_OF_JOINTS)  # never apply a torque older than the reply deadline
            self.status.counters.stale_torque_dropped += 1
        tau_fri = self._tau_cmd if self._torque_mode else np.zeros(NUMBER_OF_JOINTS)
        for _ in range(self._steps_per_cycle):
            q, qd = data.qpos, data.qvel
            tau = self._gravity_nm(q) + self._K * (self._q_cmd - q) - self._D * qd + tau_fri
            clipped = np.clip(tau, -self._effort, self._effort)
            if np.any(clipped != tau):
                self.status.counters.torque_clipped += 1
            data.ctrl[:] = clipped
            data.qfrc_applied[:] = external
            mujoco.mj_step(self.model, data)
        self._tau_drive = np.array(data.ctrl)
        self._sim_time_s += self._period_s

    def _monitoring_template(self):
        """The monitoring message, built once: every cycle only refills its values (a new
        message per cycle costs this process a good share of its period)."""
        schema = self.schema
        message = schema.monitoring_message()
        message.header.messageIdentifier = MONITORING_MESSAGE_ID
        info = message.robotInfo
        info.numberOfJoints = NUMBER_OF_JOINTS
        info.driveState.extend([0] * NUMBER_OF_JOINTS)
        info.operationMode = schema.enum_value("OperationMode", "TEST_MODE_1")
        info.controlMode = schema.enum_value("ControlMode", "JOINT_IMPEDANCE_CONTROLMODE")
        monitor = message.monitorData
        joint_arrays = [monitor.measuredJointPosition, monitor.measuredTorque, monitor.commandedTorque,
                        monitor.externalTorque]
        if schema.is_v1:
            joint_arrays.append(monitor.commandedJointPosition)
        for values in joint_arrays:
            values.value.extend([0.0] * NUMBER_OF_JOINTS)
        connection = message.connectionInfo
        connection.sendPeriod = int(self.config.send_period_ms)
        connection.receiveMultiplier = self._multiplier
        ipo = message.ipoData
        ipo.clientCommandMode = self._mode
        ipo.overlayType = schema.enum_value("OverlayType", "JOINT")
        ipo.trackingPerformance = 1.0
        return message

    def _send_monitoring(self) -> None:
        schema = self.schema
        message = self._monitoring
        self._sequence = next_counter(self._sequence)
        header = message.header
        header.sequenceCounter = self._sequence
        header.reflectedSequenceCounter = self._reflected
        info = message.robotInfo
        info.safetyState = schema.enum_value("SafetyState", self._safety)
        drive = "ACTIVE" if self._safety == "NORMAL_OPERATION" else "OFF"
        info.driveState[:] = [schema.enum_value("DriveState", drive)] * NUMBER_OF_JOINTS
        monitor = message.monitorData
        q = self.data.qpos
        monitor.measuredJointPosition.value[:] = q.tolist()
        monitor.measuredTorque.value[:] = self._tau_drive.tolist()
        if schema.is_v1:
            monitor.commandedJointPosition.value[:] = self._q_cmd.tolist()
        monitor.commandedTorque.value[:] = self._tau_cmd.tolist()
        monitor.externalTorque.value[:] = self._external_torque.tolist()
        monitor.timestamp.sec = int(self._sim_time_s)
        monitor.timestamp.nanosec = int(round((self._sim_time_s % 1.0) * 1e9)) % 1_000_000_000
        connection = message.connectionInfo
        connection.sessionState = self._state
        connection.quality = schema.enum_value("FRIConnectionQuality", self.status.quality)
        ipo = message.ipoData
        if self._state in (self._states["COMMANDING_WAIT"], self._states["COMMANDING_ACTIVE"]):
            ipo.jointPosition.value[:] = self._q_cmd.tolist()
        else:
            ipo.ClearField("jointPosition")  # only in the commanding states (FRI.md)
        if self._monitoring_checked:
            payload = message.SerializeToString()
        else:  # the wire checks once, on the first message (the rest differ only in values)
            payload = encode_monitoring(message)
            self._monitoring_checked = True

        self.status.sequence_counter = self._sequence
        self._sent_q[self._sequence] = q.copy()
        self._sent_q.pop(self._sequence - 256, None)
        self.status.safety_state = self._safety
        expects_reply = self._state != self._states["IDLE"] and self._sequence % self._multiplier == 0
        counters = self.status.counters
        if self._loss and self._rng.random() < self._loss:
            counters.monitoring_dropped += 1
            if expects_reply:  # dropped by the impairment: its reply is missed for sure
                counters.missed_replies += 1
                self._window.append(False)
            return
        copies = 2 if self._duplicate and self._rng.random() < self._duplicate else 1
        sent_ns = None
        for copy in range(copies):
            # the deadline runs from the sendto of the first copy: a reply can arrive
            # before sendto returns (it wakes the client, which may run first)
            before_ns = time.time_ns()
            try:
                self._sock.sendto(payload, self._client)
            except OSError as exc:  # nobody listening yet (ICMP refused) and the like
                self.status.last_error = f"send to {self._client} failed: {exc}"
                break
            if copy == 0:
                sent_ns = before_ns
            else:
                counters.monitoring_duplicated += 1
            counters.monitoring_sent += 1
        if expects_reply:
            self._outstanding[self._sequence] = time.time_ns() if sent_ns is None else sent_ns

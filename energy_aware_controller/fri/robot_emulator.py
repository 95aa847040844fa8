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
4. advances the MuJoCo plant (a :class:`..sim.simulation.Simulation`, the one the
   ``sim`` node steps) by one send period. In COMMANDING_ACTIVE the
   client command mode decides (docs/real_robot.md, §1 and §7)::

       TORQUE:    τ = g(q) + K (q_cmd − q) − D q̇ + τ_FRI
       WRENCH:    τ = g(q) + K (q_cmd − q) − D q̇ + J_flange(q)ᵀ w_FRI
       (clipped to the drive limits)
       POSITION / JOINT_POSITION: q follows q_cmd (the robot's position
       controller, taken as ideal: q = q_cmd of the newest command)

   with the joint impedance K, D of the "Java application" (default 0, 0) and
   ``τ_ext`` (:meth:`set_external_torque`) added to the plant. τ_FRI is the
   newest command's torque, w_FRI its ``cartesianWrenchFeedForward``
   ``[Fx, Fy, Fz, τx, τy, τz]`` (N, N m) along / about the axes of the flange
   frame (the motion center without a tool) and J_flange the flange's 6×7
   Jacobian in that frame; neither is ever older than ``reply_deadline_cycles``
   (then zero: the arm floats on the robot's gravity compensation). The torque law
   is evaluated every physics step, its clipping counted (``torque_clipped``). In
   every other state the arm is position-held (brakes / the application's position
   hold: the Simulation's brake, q̇ = 0) and the plant is not stepped. Other command
   modes (NO_COMMAND_MODE, CARTESIAN_POSE) are not emulated and refused at
   construction;
5. sends the monitoring message: measured q, measured torque (the drive
   torque; when held, g(q) − τ_ext), external torque (= τ_ext, a perfect
   estimate), commanded q (FRI 1.x) and τ, ipo q (commanding states only),
   the simulated time stamp, robot and connection info. The ipo position is
   the robot application's planned path without the overlay (docs/real_robot.md, "The ipo
   position"): the emulated application holds still, so ipo is the position
   measured when the overlay started, constant until it ends. A
   joint-position client sending ``ipo + offset`` therefore commands a bounded
   offset, not an integral.

Replies are judged against the message they answer: the session state that
message was sent in (not the state when the reply arrives) decides whether it is
a monitoring reply or a command, so a late reply to the last MONITORING_READY
message is a valid monitoring reply. Header checks on every command: its
``reflectedSequenceCounter`` must be one of the last 256 monitoring messages
sent (else ``unknown_reflected``), and its own ``sequenceCounter`` must advance
(``client_counter_stalls`` when it repeats or goes back; a client restarting its
counter is followed after the session fell back to MONITORING_WAIT). Either is
reported (``last_error``) and the reply is not timely: it costs quality, as the
real robot judges the exchange by these counters.

Safety (checked on every command answering a COMMANDING_WAIT / ACTIVE message,
as the robot checks): a commanded position outside the joint limits, or moving
faster than ``velocity_limit_factor`` × the joint velocity limit from the
previous commanded one (the ipo position for the first; over the messages
between the two), or a non-finite torque or wrench, stops the session. There
is no commanded-versus-measured position check: in TORQUE mode with stiffness
0 the commanded position may lie far from the measured one. A command
without ``jointPosition`` (or without ``jointTorque`` in TORQUE mode, without
``cartesianWrenchFeedForward`` in WRENCH mode) aborts the overlay.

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

import numpy as np
import pinocchio as pin

from ..core.errors import ConfigError, InputError
from ..core.iiwa7 import IIWA7_FRI_EMULATOR_START_POSE_RAD
from ..core.robot_model import RobotModel
from ..description import iiwa7_urdf_path
from ..sim.mujoco_plant import PlantOptions
from ..sim.simulation import Simulation
from .gravity import gravity_function
from .histogram import MicrosecondHistogram
from .receive_timestamps import enable_receive_timestamps, receive_with_timestamp
from .schema import schema_for
from .wire import (MONITORING_MESSAGE_ID, NUMBER_OF_JOINTS, FramingError, decode_command, encode_monitoring,
                   encode_payload, next_counter)

QUALITY_THRESHOLDS = ((0.98, "EXCELLENT"), (0.80, "GOOD"), (0.50, "FAIR"))
DEFAULT_ROBOT_PORT = 30201  # the emulator's own UDP port (the client keeps KUKA's 30200 on the same host)
EMULATED_COMMAND_MODES = ("TORQUE", "POSITION", "JOINT_POSITION", "WRENCH")
SENT_HISTORY = 256  # monitoring messages remembered for judging the replies that reflect them
WRENCH_VALUES = 6


@dataclass(frozen=True)
class EmulatorConfig:
    """The emulated robot's settings (what a Sunrise application would configure)."""

    fri_version: str = "1.15"
    send_period_ms: int = 1
    receive_multiplier: int = 1
    client_host: str = "127.0.0.1"
    client_port: int = 30200
    bind_host: str = "127.0.0.1"
    bind_port: int = DEFAULT_ROBOT_PORT
    client_command_mode: str = "TORQUE"
    stiffness_nm_per_rad: tuple[float, ...] = (0.0,) * NUMBER_OF_JOINTS
    damping_nms_per_rad: tuple[float, ...] = (0.0,) * NUMBER_OF_JOINTS
    initial_position_rad: tuple[float, ...] = IIWA7_FRI_EMULATOR_START_POSE_RAD
    auto_start_commanding: bool = True
    commanding_delay_s: float = 0.1
    commanding_wait_cycles: int = 10
    quality_window: int = 200
    reply_deadline_cycles: int = 1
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
        if self.client_command_mode not in EMULATED_COMMAND_MODES:
            emulated = [mode for mode in EMULATED_COMMAND_MODES if mode in schema.enums["ClientCommandMode"]]
            raise ConfigError(f"client_command_mode {self.client_command_mode!r} is not emulated; "
                              f"the emulator emulates {emulated} (FRI {self.fri_version})")
        if not 0 <= int(self.bind_port) <= 65535 or not 1 <= int(self.client_port) <= 65535:
            raise ConfigError(f"bind_port must be in 0..65535 and client_port in 1..65535, "
                              f"got {self.bind_port!r} / {self.client_port!r}")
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
        if not (np.isfinite(self.velocity_limit_factor) and self.velocity_limit_factor > 0):
            raise ConfigError(f"velocity_limit_factor must be finite and > 0, got {self.velocity_limit_factor!r}")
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
    framing_errors: int = 0  # FRI 2.7: wrong length field or CRC (also counted in bad_commands)
    unknown_reflected: int = 0  # reflectedSequenceCounter of no recent monitoring message
    client_counter_stalls: int = 0  # the client's sequenceCounter repeated or went back
    monitoring_replies_after_switch: int = 0  # replies to a monitoring-state message arriving while commanding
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


@dataclass(frozen=True)
class PacingSummary:
    """How well the send loop kept its grid of slots (see :meth:`FriRobotEmulator.run`)."""

    period_ms: float
    slots: int  # slots since the start: sent + skipped
    sent: int
    on_time: int  # sent at most half a period after the slot
    late: int  # sent, but more than half a period after the slot
    skipped: int  # slots the loop was too late to send at all
    on_time_share: float  # on_time / slots
    lateness_p99_us: float
    lateness_max_us: float
    gap_p99_us: float  # between consecutive sends
    gap_max_us: float


class Pacing:
    """Lateness of every send against its slot and the gaps between sends (1 µs bins)."""

    def __init__(self, period_s: float):
        self.period_ns = int(round(period_s * 1e9))
        self.lateness = MicrosecondHistogram(20_000)  # beyond 20 ms: the last bin (max stays exact)
        self.gaps = MicrosecondHistogram(20_000)
        self.on_time = self.late = self.skipped = 0
        self._last_send_ns = 0

    def start(self) -> None:
        """A new run: the first send has no gap before it."""
        self._last_send_ns = 0

    def sent(self, slot_ns: int, send_ns: int) -> None:
        lateness_ns = send_ns - slot_ns
        self.lateness.add(lateness_ns)
        if lateness_ns <= self.period_ns // 2:
            self.on_time += 1
        else:
            self.late += 1
        if self._last_send_ns:
            self.gaps.add(send_ns - self._last_send_ns)
        self._last_send_ns = send_ns

    def summary(self) -> PacingSummary:
        sent = self.on_time + self.late
        slots = sent + self.skipped
        lateness_p99, gap_p99 = self.lateness.percentile_us(99), self.gaps.percentile_us(99)
        return PacingSummary(period_ms=self.period_ns / 1e6, slots=slots, sent=sent, on_time=self.on_time,
                             late=self.late, skipped=self.skipped,
                             on_time_share=self.on_time / slots if slots else float("nan"),
                             lateness_p99_us=lateness_p99, lateness_max_us=round(self.lateness.max_us, 1),
                             gap_p99_us=gap_p99, gap_max_us=round(self.gaps.max_us, 1))


PREPARE_MARGIN_S = 0.0003  # a cycle without a reply to the newest message is prepared this long before its slot


class FriRobotEmulator:
    """See module docstring. ``start()``/``stop()`` run it in a thread; ``address`` is its socket."""

    def __init__(self, config: EmulatorConfig = EmulatorConfig()):
        self.config = config
        self.schema = schema_for(config.fri_version)
        urdf = Path(config.urdf_path) if config.urdf_path else iiwa7_urdf_path()
        self.robot = RobotModel.from_urdf(urdf)
        if len(self.robot.joint_names) != NUMBER_OF_JOINTS:
            raise ConfigError(f"{urdf} has {len(self.robot.joint_names)} joints, FRI needs {NUMBER_OF_JOINTS}")
        # the plant: stepped, reset and position-set only through the shared Simulation
        self.sim = Simulation.from_urdf(urdf, PlantOptions(), self.robot.joint_names)
        self._gravity_nm = gravity_function(self.robot)
        self._steps_per_cycle = max(1, round(config.send_period_ms / 1000.0 / self.sim.timestep_s))
        self._period_s = config.send_period_ms / 1000.0
        self._multiplier = max(1, int(config.receive_multiplier))
        self._rng = random.Random(config.seed)
        self._states = self.schema.enums["FRISessionState"]
        self._mode = self.schema.enum_value("ClientCommandMode", config.client_command_mode)
        modes = self.schema.enums["ClientCommandMode"]
        self._torque_mode = self._mode == modes["TORQUE"]
        self._wrench_mode = self._mode == modes["WRENCH"]
        self._position_mode = self._mode == modes.get("POSITION", modes.get("JOINT_POSITION"))
        self._commanding_states = (self._states["COMMANDING_WAIT"], self._states["COMMANDING_ACTIVE"])
        self._flange_frame = self.robot.model.nframes - 1  # the last frame of the chain: the flange
        self._pin_data = self.robot.model.createData()
        self._K = np.asarray(config.stiffness_nm_per_rad, dtype=float)
        self._D = np.asarray(config.damping_nms_per_rad, dtype=float)
        if not (np.array_equal(self.sim.torque_upper_nm, self.robot.limits.effort_nm)
                and np.array_equal(self.sim.torque_lower_nm, -self.robot.limits.effort_nm)):
            raise ConfigError(f"the plant's torque limits {self.sim.torque_upper_nm.tolist()} N m are not "
                              f"the URDF efforts {self.robot.limits.effort_nm.tolist()} N m of {urdf}")
        self._lower, self._upper = self.robot.limits.lower_rad, self.robot.limits.upper_rad
        self._max_step_rad = (config.velocity_limit_factor * self.robot.limits.velocity_rad_per_s
                              * self._period_s * self._multiplier)
        self.status = EmulatorStatus()
        self.latency = MicrosecondHistogram()
        self.pacing = Pacing(self._period_s)
        self._send_monotonic_ns = 0
        self._prepared = None  # (datagram, expects a reply) of the cycle prepared for the next slot
        self._newest_answered = False  # a reply to the newest message sent has been read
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
            self.sim.reset(q_rad)
            self.sim.set_external_joint_torques(self._external_torque)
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
            self._q_hold = self.sim.q_rad
            self._q_cmd = self.sim.q_rad
            self._q_cmd_prev: np.ndarray | None = None
            self._q_cmd_prev_cycle = 0  # sequence counter the previous checked command reflected
            self._sent_state: dict[int, int] = {}  # sequence counter -> session state it was sent in
            self._client_counter: int | None = None  # the newest command's sequenceCounter
            self._tau_cmd = np.zeros(NUMBER_OF_JOINTS)
            self._wrench_cmd = np.zeros(WRENCH_VALUES)
            self._tau_cmd_cycle = 0
            self._tau_drive = self._gravity_nm(self.sim.q_rad)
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
        self._loss, self._duplicate = float(loss_probability), float(duplicate_probability)
        self._delay_s = float(delay_s)

    def set_external_torque(self, torque_nm) -> None:
        """Joint torques (N m) applied by "the environment" while the arm is free."""
        torque = np.asarray(torque_nm, dtype=float)
        if torque.shape != (NUMBER_OF_JOINTS,) or not np.all(np.isfinite(torque)):
            raise InputError(f"external torque needs {NUMBER_OF_JOINTS} finite values, got {torque_nm!r}")
        with self._lock:
            self._external_torque = torque
            self.sim.set_external_joint_torques(torque)

    def joint_position_rad(self) -> np.ndarray:
        with self._lock:
            return self.sim.q_rad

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

    def stop_requested(self) -> None:
        """End :meth:`run` after the current cycle (safe from a signal handler)."""
        self._running.clear()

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

    def run(self, control=None, after_cycle=None) -> None:
        """The robot's cycle until ``stop()``, on a fixed grid of send slots of the
        monotonic clock (one every send period from the start).

        Each cycle is computed ahead of its slot and only sent at it: steps 1–4 and
        the message of step 5 (:meth:`_prepare_cycle`) run as soon as the reply to the
        newest message has arrived, or ``PREPARE_MARGIN_S`` before the slot without
        one; at the slot the ready datagram leaves (:meth:`_transmit`). What a
        message carries is what it carried when the cycle ran at the slot: the
        plant was advanced with the newest reply's command either way. A reply that
        arrives less than the margin before the slot acts from the next cycle on
        (as one arriving after the slot did), and still counts as in time if it
        met its deadline. Why: the cycle's work (~0.1–0.5 ms in Python, more when
        caches went cold during the wait) then does not delay the send.

        A slot's message leaves as soon as its time has come; one that leaves more
        than half a period after its slot is late (``pacing.late``). When the loop
        finds itself past the half of the next slot (this process was not scheduled),
        it skips to the next slot still ahead — no catch-up burst: a burst would
        advance the plant several periods faster than the client can see and answer,
        i.e. with torques older in simulated time than a real robot, which is never
        late, ever applies; the simulated time lags the wall clock instead
        (``overruns``, ``pacing.skipped``).

        ``control``: ``(socket, handler)`` watched besides the UDP socket (the
        emulator process's channel); ``after_cycle()`` runs after each send.
        """
        self._running.set()
        period_ns = int(round(self._period_s * 1e9))
        half_ns = period_ns // 2
        margin_ns = min(int(PREPARE_MARGIN_S * 1e9), half_ns)
        watched = [self._sock] if control is None else [self._sock, control[0]]
        pacing = self.pacing
        slot_ns = time.monotonic_ns()
        pacing.start()
        while self._running.is_set():
            self._wait(watched, control, slot_ns - margin_ns, until_answered=True)
            self._drain()
            try:
                with self._lock:
                    self._prepare_cycle()
            except Exception as exc:  # keep playing the robot; report
                self.status.last_error = f"emulator cycle failed: {exc!r}"
                self._prepared = None
            self._wait(watched, control, slot_ns, until_answered=False)
            self._send_monotonic_ns = 0
            try:
                with self._lock:
                    self._transmit()
            except Exception as exc:
                self.status.last_error = f"emulator send failed: {exc!r}"
            pacing.sent(slot_ns, self._send_monotonic_ns or time.monotonic_ns())
            if after_cycle is not None:
                after_cycle()
            slot_ns += period_ns
            late_ns = time.monotonic_ns() - slot_ns
            if late_ns > half_ns:
                skipped = late_ns // period_ns + (late_ns % period_ns > half_ns)
                self.status.counters.overruns += 1
                pacing.skipped += int(skipped)
                slot_ns += int(skipped) * period_ns

    def _wait(self, watched, control, until_ns: int, until_answered: bool) -> None:
        """Serve the sockets until ``until_ns`` (monotonic); with ``until_answered``
        also return once a reply to the newest message has been read."""
        while not (until_answered and self._newest_answered):
            wait_ns = until_ns - time.monotonic_ns()
            if wait_ns <= 0:
                return
            readable, _, _ = select.select(watched, [], [], wait_ns / 1e9)
            if self._sock in readable:
                self._drain()
            if control is not None and control[0] in readable:
                control[1]()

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
            counters.framing_errors += isinstance(exc, FramingError)
            self.status.last_error = str(exc)
            return
        counters.commands_received += 1
        header = command.header
        self._reflected = header.sequenceCounter
        reflected = header.reflectedSequenceCounter
        answered_state = self._sent_state.get(reflected)
        if answered_state is None:  # reflects no message this robot sent lately
            counters.unknown_reflected += 1
            self.status.last_error = (f"command {header.sequenceCounter} reflects sequence counter {reflected}, "
                                      f"which none of the last {SENT_HISTORY} monitoring messages carried "
                                      f"(newest {self._sequence})")
            return
        if reflected == self._sequence:
            self._newest_answered = True
        if not self._client_counter_advances(header.sequenceCounter):
            self._outstanding.pop(reflected, None)  # answered wrongly: a missed reply
            counters.missed_replies += 1
            self._window.append(False)
            return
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
        commanding = self._commanding_states
        if answered_state in commanding and self._state in commanding:
            self._check_command(command)
        elif self._state in commanding:
            # a reply to a message of a monitoring state, arriving after the switch: judged as
            # the monitoring reply it is (no command content is required of it)
            counters.monitoring_replies_after_switch += 1

    def _client_counter_advances(self, counter: int) -> bool:
        """The client's counter must advance with every command (gaps are lost replies)."""
        last = self._client_counter
        if last is not None and not 0 < (counter - last) % 2**32 < 2**31:
            self.status.counters.client_counter_stalls += 1
            self.status.last_error = (f"client sequence counter {counter} does not advance "
                                      f"(previous command carried {last})")
            return False
        self._client_counter = counter
        return True

    def _check_command(self, command) -> None:
        data = command.commandData
        missing = [name for name, needed in (("jointPosition", True), ("jointTorque", self._torque_mode),
                                             ("cartesianWrenchFeedForward", self._wrench_mode))
                   if needed and not data.HasField(name)]
        if missing:
            self._abort_request = "command without " + " / ".join(missing)
            return
        q_cmd = np.asarray(data.jointPosition.value, dtype=float)
        reflected = command.header.reflectedSequenceCounter
        if not np.all(np.isfinite(q_cmd)):
            self._stop_request = f"commanded position {q_cmd.tolist()} is not finite"
            return
        outside = np.flatnonzero((q_cmd < self._lower) | (q_cmd > self._upper))
        if outside.size:
            joint = int(outside[0])
            self._stop_request = (f"commanded position of A{joint + 1} {q_cmd[joint]:.4f} rad is outside "
                                  f"[{self._lower[joint]:.4f}, {self._upper[joint]:.4f}]")
            return
        if self._q_cmd_prev is not None:
            cycles = max(1, (reflected - self._q_cmd_prev_cycle) % 2**32)  # lost messages: more time passed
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
        if self._wrench_mode:
            wrench = np.asarray(data.cartesianWrenchFeedForward.element, dtype=float)
            if wrench.shape != (WRENCH_VALUES,) or not np.all(np.isfinite(wrench)):
                self._stop_request = (f"commanded wrench {wrench.tolist()} is not {WRENCH_VALUES} finite values")
                return
            if self._state == self._states["COMMANDING_ACTIVE"]:
                self._wrench_cmd = wrench
                self._tau_cmd_cycle = self._cycle_index
        if 0 < (reflected - self._q_cmd_prev_cycle) % 2**32 < 2**31 or self._q_cmd_prev is None:
            self._q_cmd_prev = q_cmd
            self._q_cmd_prev_cycle = reflected
        if self._state == self._states["COMMANDING_ACTIVE"]:
            self._q_cmd = q_cmd
        else:
            self._wait_valid += 1

    # --- one robot cycle ---

    def cycle(self) -> None:
        """Judge the last reply, step the session and the plant, send a monitoring message
        (steps 1–5 at once; :meth:`run` prepares them ahead of the slot instead)."""
        with self._lock:
            self._prepare_cycle()
            self._transmit()

    def _prepare_cycle(self) -> None:
        """Steps 1–4 and step 5's datagram, ready for :meth:`_transmit`."""
        if self._pending:
            self._release_delayed()
        self._judge_reply()
        self._step_session()
        self._step_plant()
        self._build_monitoring()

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
            self._q_hold = self.sim.q_rad
            self._q_cmd = self._q_hold.copy()
            self._q_cmd_prev = None
            self._tau_cmd = np.zeros(NUMBER_OF_JOINTS)
            self._wrench_cmd = np.zeros(WRENCH_VALUES)
        if name in ("IDLE", "MONITORING_WAIT"):
            self._client_counter = None  # a restarted client is followed from here
        if name == "COMMANDING_WAIT":
            # the application's planned path starts (and, holding still, stays) here: the ipo
            # position; the first command's jump is judged from it
            self._q_hold = self.sim.q_rad
            self._q_cmd = self._q_hold.copy()
            self._q_cmd_prev = self._q_hold.copy()
            self._q_cmd_prev_cycle = self._sequence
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
        """Step 4: hold the arm, set it to the commanded position, or step the torque law
        (the external torque ``τ_ext`` is in ``self.sim`` already, set_external_torque)."""
        sim = self.sim
        active = self._state == self._states["COMMANDING_ACTIVE"]
        external = self._external_torque
        if not active:  # held by the brakes: q̇ = 0, the plant is not stepped
            sim.engage_brake()
            self._tau_drive = self._gravity_nm(sim.q_rad) - external
            self._sim_time_s += self._period_s
            return
        sim.release_brake()
        if self._position_mode:  # the robot's position controller, taken as ideal
            # q_cmd passed the command checks (7 finite values): the unchecked set
            q_before = sim.q_rad
            sim.set_state_finite(self._q_cmd, (self._q_cmd - q_before) / self._period_s)
            self._tau_drive = self._gravity_nm(self._q_cmd) - external  # q = q_cmd now
            self._sim_time_s += self._period_s
            return
        stale = self._cycle_index - self._tau_cmd_cycle > self.config.reply_deadline_cycles
        if stale and (self._tau_cmd.any() or self._wrench_cmd.any()):
            # never apply a torque or wrench older than the reply deadline
            self._tau_cmd = np.zeros(NUMBER_OF_JOINTS)
            self._wrench_cmd = np.zeros(WRENCH_VALUES)
            self.status.counters.stale_torque_dropped += 1
        tau_fri = self._tau_cmd if self._torque_mode else np.zeros(NUMBER_OF_JOINTS)
        wrench = self._wrench_cmd if self._wrench_mode and self._wrench_cmd.any() else None
        for _ in range(self._steps_per_cycle):
            q, qd = sim.q_rad, sim.qd_rad_per_s
            tau = self._gravity_nm(q) + self._K * (self._q_cmd - q) - self._D * qd + tau_fri
            if wrench is not None:
                tau = tau + self._flange_jacobian(q).T @ wrench
            # tau is finite float64 (finite state and commands): the unchecked step; the
            # Simulation clamps it to the drive limits (the URDF efforts)
            if sim.step_finite(tau).any_clamped:
                self.status.counters.torque_clipped += 1
        self._tau_drive = sim.applied_torque_nm
        self._sim_time_s += self._period_s

    def _flange_jacobian(self, q: np.ndarray) -> np.ndarray:
        """The flange's 6×7 Jacobian [v; ω] in the flange frame (the wrench's axes)."""
        model = self.robot.model
        return pin.computeFrameJacobian(model, self._pin_data, np.asarray(q, dtype=float), self._flange_frame,
                                        pin.ReferenceFrame.LOCAL)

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

    def _build_monitoring(self) -> None:
        """Step 5's message, serialised (``self._prepared``; None when the loss
        impairment drops it): everything but the ``sendto``."""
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
        monitor.measuredJointPosition.value[:] = self.sim.q_rad.tolist()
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
        if self._state in self._commanding_states:
            ipo.jointPosition.value[:] = self._q_hold.tolist()  # the planned path, not the client's command
        else:
            ipo.ClearField("jointPosition")  # only in the commanding states (docs/fri_protocol.md)
        if self._monitoring_checked:
            payload = encode_payload(schema, message.SerializeToString())
        else:  # the wire checks once, on the first message (the rest differ only in values)
            payload = encode_monitoring(message)
            self._monitoring_checked = True

        self.status.sequence_counter = self._sequence
        self._sent_state[self._sequence] = self._state
        self._sent_state.pop((self._sequence - SENT_HISTORY) % 2**32, None)
        self.status.safety_state = self._safety
        expects_reply = self._state != self._states["IDLE"] and self._sequence % self._multiplier == 0
        self._newest_answered = False
        counters = self.status.counters
        if self._loss and self._rng.random() < self._loss:
            counters.monitoring_dropped += 1
            if expects_reply:  # dropped by the impairment: its reply is missed for sure
                counters.missed_replies += 1
                self._window.append(False)
            self._prepared = None
            return
        self._prepared = (payload, expects_reply)

    def _transmit(self) -> None:
        """Send the prepared datagram (the deadline of its reply runs from here)."""
        prepared, self._prepared = self._prepared, None
        if prepared is None:
            return
        payload, expects_reply = prepared
        counters = self.status.counters
        copies = 2 if self._duplicate and self._rng.random() < self._duplicate else 1
        sent_ns = None
        for copy in range(copies):
            # the deadline runs from the sendto of the first copy: a reply can arrive
            # before sendto returns (it wakes the client, which may run first)
            before_ns = time.time_ns()
            if copy == 0:
                self._send_monotonic_ns = time.monotonic_ns()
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

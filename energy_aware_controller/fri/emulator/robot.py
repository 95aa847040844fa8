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
   the kernel's receive time stamp (:mod:`..receive_timestamps`) and the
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
4. advances the MuJoCo plant (a :class:`...sim.simulation.Simulation`, the one the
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

:class:`FriRobotEmulator` owns the state; its cycle's parts are its bases, one module
each: :mod:`.send_loop` (the slots, :meth:`FriRobotEmulator.run`), :mod:`.session`
(steps 1–3), :mod:`.command_application` (step 4), :mod:`.monitoring` (step 5) and
:mod:`.command_reception` (the replies and their checks).
"""
from __future__ import annotations

import random
import socket
import threading
from pathlib import Path

import numpy as np

from ...errors import ConfigError, InputError
from ...model.robot_model import RobotModel
from ...description import iiwa7_urdf_path
from ...sim.mujoco_plant import PlantOptions
from ...sim.simulation import Simulation
from ..gravity import gravity_function
from ..histogram import MicrosecondHistogram
from ..receive_timestamps import enable_receive_timestamps
from ..schema import schema_for
from ..wire import NUMBER_OF_JOINTS
from .command_application import WRENCH_VALUES, CommandApplication
from .command_reception import CommandReception
from .config import EmulatorConfig
from .monitoring import MonitoringSender
from .pacing import Pacing
from .send_loop import SendLoop
from .session import SessionMachine
from .status import EmulatorStatus


class FriRobotEmulator(SendLoop, CommandReception, SessionMachine, CommandApplication, MonitoringSender):
    """See module docstring. ``start()``/``stop()`` run it in a thread; ``address`` is its socket."""

    # EmulatorConfig is a frozen dataclass: one shared default instance is safe
    def __init__(self, config: EmulatorConfig = EmulatorConfig()):  # noqa: B008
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

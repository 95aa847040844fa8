"""A recorded ``.mcap`` file → :class:`~.run_data.RunData`, read with mcap's own readers
(``mcap.reader`` + ``mcap_ros2.decoder``), independent of our writer code.

Time axes: the header stamp where the message has one (joint states, poses, wrenches),
else the log time (the recorder's clock, simulation time in lockstep runs). The
recorder's clock follows ``/clock`` only as fast as it processes it, so under load its
log times lag and bunch. ``effort_commands`` carry the stamp of the joint state they
answer (a ``stamp:`` layout label) and get it, and so do the controller's ``~/energy``
and ``~/constraints`` (their second layout dimension); recordings without those stamps
come one per joint state (one per tick), so when there are no more of them than joint
states they get the stamps of the last joint states instead (which a lost message
shifts).
The runner's ``/experiment`` message (std_msgs/String, JSON) says which experiment
the file holds; files without it can still be read.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from ...control.controller import ENERGY_LABELS
from ...ros_wire.per_tick_messages import stamp_from_label
from .run_data import XYZ, RunData, TimeSeries

EXPERIMENT_TOPIC = "/experiment"
TOPICS = {
    "joint_states": "/joint_states",
    "effort_commands": "/effort_commands",
    "energy": "/controller/energy",
    "current_pose": "/controller/current_pose",
    "constraints": "/controller/constraints",
    "goal_pose": "/goal_pose",
    "external_wrench": "/external_wrench",
    "external_joint_torques": "/external_joint_torques",
    "experiment": EXPERIMENT_TOPIC,
}


def _stamp_s(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _labels(msg) -> tuple[str, ...]:
    if msg.layout.dim and msg.layout.dim[0].label:
        return tuple(part.strip() for part in msg.layout.dim[0].label.split(","))
    return ()


def read_experiment_info(path: str | Path) -> dict | None:
    """The runner's ``/experiment`` JSON record, or None."""
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=[EXPERIMENT_TOPIC]):
            try:
                return json.loads(msg.data)
            except (TypeError, ValueError):
                return None
    return None


def read_run(path: str | Path, joint_names: tuple[str, ...] | None = None) -> RunData:
    """Read the topics of :data:`TOPICS` from ``path``.

    Raises:
        ValueError: the file holds no joint states.
    """
    path = Path(path)
    q_t, q, dq = [], [], []
    energy_t, energy, energy_labels = [], [], ENERGY_LABELS
    pose_t, pose = [], []
    goal_t, goal = [], []
    c_t, c_values, c_labels = [], [], ()
    wrenches: dict[str, tuple[list, list]] = {}
    jt_t, jt = [], []
    cmd_t, cmd, cmd_stamped = [], [], []
    energy_stamped = constraints_stamped = False
    names = tuple(joint_names) if joint_names else None
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages(topics=list(TOPICS.values())):
            topic = channel.topic
            log_s = message.log_time * 1e-9
            if topic == TOPICS["joint_states"]:
                if names is None:
                    names = tuple(msg.name)
                order = [list(msg.name).index(n) for n in names]
                q_t.append(_stamp_s(msg.header))
                q.append([msg.position[i] for i in order])
                dq.append([msg.velocity[i] for i in order] if len(msg.velocity) else [0.0] * len(order))
            elif topic == TOPICS["effort_commands"]:
                stamp_ns = _command_stamp_ns(msg)
                if stamp_ns is not None:
                    cmd_stamped.append(True)
                cmd_t.append(stamp_ns * 1e-9 if stamp_ns is not None else log_s)
                cmd.append(list(msg.data))
            elif topic == TOPICS["energy"]:
                energy_labels = _labels(msg) or energy_labels
                stamp_s = _tick_stamp_s(msg)
                energy_stamped = energy_stamped or stamp_s is not None
                energy_t.append(log_s if stamp_s is None else stamp_s)
                energy.append(list(msg.data))
            elif topic == TOPICS["current_pose"]:
                pose_t.append(_stamp_s(msg.header))
                p = msg.pose.position
                pose.append([p.x, p.y, p.z])
            elif topic == TOPICS["goal_pose"]:
                goal_t.append(_stamp_s(msg.header))
                p = msg.pose.position
                goal.append([p.x, p.y, p.z])
            elif topic == TOPICS["constraints"]:
                labels = _labels(msg)
                if c_labels and labels and labels != c_labels:
                    continue  # a reconfiguration changed the layout: keep the first one
                c_labels = labels or c_labels
                stamp_s = _tick_stamp_s(msg)
                constraints_stamped = constraints_stamped or stamp_s is not None
                c_t.append(log_s if stamp_s is None else stamp_s)
                c_values.append(list(msg.data))
            elif topic == TOPICS["external_wrench"]:
                times, forces = wrenches.setdefault(msg.header.frame_id, ([], []))
                f = msg.wrench.force
                times.append(_stamp_s(msg.header))
                forces.append([f.x, f.y, f.z])
            elif topic == TOPICS["external_joint_torques"]:
                jt_t.append(log_s)
                jt.append(list(msg.data))
    if not q_t:
        raise ValueError(f"{path}: no messages on {TOPICS['joint_states']}")

    def series(times, values, labels):
        if not times:
            return TimeSeries.empty(labels)
        order = np.argsort(np.asarray(times), kind="stable")
        return TimeSeries(np.asarray(times)[order], np.asarray(values, dtype=float)[order], labels)

    q_t_sorted = np.sort(np.asarray(q_t))
    unstamped = ((() if energy_stamped else (energy_t,)) + (() if constraints_stamped else (c_t,))
                 + (() if cmd_stamped else (cmd_t,)))
    for times in unstamped:
        if 0 < len(times) <= len(q_t_sorted):
            times[:] = list(q_t_sorted[len(q_t_sorted) - len(times):])
    return RunData(
        joint_names=names,
        joint_positions=series(q_t, q, names),
        joint_velocities=series(q_t, dq, names),
        energy=series(energy_t, energy, energy_labels),
        flange=series(pose_t, pose, XYZ),
        goal=series(goal_t, goal, XYZ),
        constraints=series(c_t, c_values, c_labels),
        wrench_pushes={link: series(t, f, XYZ) for link, (t, f) in wrenches.items()},
        joint_torque_pushes=series(jt_t, jt, names) if jt_t else None,
        source=str(path),
        effort_commands=_commands(cmd_t, cmd, names, series),
    )


def _tick_stamp_s(msg) -> float | None:
    """The stamp of the tick a controller output belongs to (``layout.dim[1]``, ``stamp:``), or None."""
    if len(msg.layout.dim) < 2:
        return None
    try:
        stamp_ns = stamp_from_label(msg.layout.dim[1].label)
    except ValueError:
        return None
    return None if stamp_ns is None else stamp_ns * 1e-9


def _command_stamp_ns(msg) -> int | None:
    """The stamp of the joint state a command answers (``stamp:`` layout label), or None."""
    if not msg.layout.dim:
        return None
    try:
        return stamp_from_label(msg.layout.dim[0].label)
    except ValueError:
        return None


def _commands(times, values, names, series):
    """The effort_commands of the joint count, or None when none were recorded."""
    rows = [(t, v) for t, v in zip(times, values) if len(v) == len(names)]
    if not rows:
        return None
    return series([t for t, _ in rows], [v for _, v in rows], names)

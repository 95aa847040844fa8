"""``ros2 run energy_aware_controller experiments`` — the paper's three experiments end to end.

For each experiment (``config/experiments/*.yaml``) it starts, each in its own process
group: the recorder (MCAP), the MuJoCo ``sim`` in lockstep, the ``controller`` (Table I
parameters plus the experiment's overrides) and, for experiment 1, the ``trajectory``
node; everyone on simulation time. Its own rclpy node (:mod:`.push_player`) follows ``/clock`` and plays
the "human" pushes (``external_wrench``, ``external_joint_torques``). Afterwards it
reads every recording back, computes the criteria and writes ``results/``: figures,
``summary.md``, ``summary.json``.

    experiments                       # all three, results/ in the current directory
    experiments --experiments 1,3 --quick --output /tmp/results

Without ROS_DOMAIN_ID set, it takes a domain no other session of this package on the
machine holds (a lock, :mod:`...ros_domain`) and restricts discovery to localhost, so it
does not disturb (or hear) other ROS systems; it says which.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import yaml

from ...description import config_path
from ...ros_domain import hold_ros_domain
from ...processes import Children
from .push_player import LEAD_S, QUEUE_STALL_S, PushPlayer
from .run_data import RunData, TimeSeries
from .scenario import EXPERIMENT_KEYS, Experiment, experiment_path, load_experiment, scaled_trajectory_document

RECORDED_TOPICS = ["/joint_states", "/effort_commands", "/goal_pose", "/controller/energy",
                   "/controller/current_pose", "/controller/constraints", "/diagnostics", "/external_wrench",
                   "/external_joint_torques", "/experiment"]
READY_TOPICS = ["/joint_states", "/controller/energy", "/controller/current_pose", "/controller/constraints",
                "/experiment"]
GOAL_READERS = 3
"""goal_pose's readers the trajectory waits for: the controller, the recorder and this runner."""
# real time: the sim publishes a state every this many 1 ms physics steps and the controller
# is told that period: at 1 kHz a controller on a loaded machine with few cores may answer
# only about every other state, and the caps would assume half the period the loop runs at
REALTIME_STEPS_PER_STATE = 2
SIM_TIMESTEP_S = 0.001  # the sim's default physics step
LOCKSTEP_T0_S = 0.5           # lockstep: the experiment's time zero (the controller's first tick is at 0)
TRAJECTORY_HOLD_S = 0.5       # the trajectory's first pose is held this long after time zero
# The controller's watchdog runs on wall time; in lockstep on a loaded machine a 50 ms
# pause between states is normal, and a re-activation would drop the goal mid-experiment.
WATCHDOG_TIMEOUT_S = 2.0
SETTLE_S = 0.3                # sim time after the controller starts before the experiment's time zero


def crop(run: RunData, t0: float) -> RunData:
    """The run from ``t0`` on (the experiment's time zero)."""
    def cut(series: TimeSeries | None) -> TimeSeries | None:
        if series is None:
            return None
        keep = series.time_s >= t0
        return TimeSeries(series.time_s[keep], series.values[keep], series.labels)
    return replace(run, joint_positions=cut(run.joint_positions), joint_velocities=cut(run.joint_velocities),
                   energy=cut(run.energy), flange=cut(run.flange), goal=cut(run.goal),
                   constraints=cut(run.constraints),
                   wrench_pushes={k: cut(v) for k, v in run.wrench_pushes.items()},
                   joint_torque_pushes=cut(run.joint_torque_pushes))


class Progress:
    def __init__(self, stream=sys.stdout):
        self.stream = stream
        self.started = time.monotonic()

    def line(self, text: str) -> None:
        print(f"[{time.monotonic() - self.started:6.1f} s] {text}", file=self.stream, flush=True)


def _write_overrides(experiment: Experiment, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    document = {"/**/controller": {"ros__parameters": dict(experiment.controller_overrides)}}
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def default_loop_delay_ticks(clock_mode: str, delay_steps: int) -> int:
    """The controller's ``loop_delay_ticks`` for a run: the sim's command delay, plus 2 in
    real time (an answer lands one or two steps after the state it answers), at most 3."""
    return min(delay_steps + (0 if clock_mode == "lockstep" else 2), 3)


def run_experiment(experiment: Experiment, output: Path, progress: Progress,
                   wall_timeout_s: float | None = None, clock_mode: str = "lockstep", delay_steps: int = 0,
                   encoder_resolution_rad: float = 0.0, loop_delay_ticks: int | None = None) -> tuple[Path, float]:
    """Run one experiment with the real nodes; returns (recording, experiment time zero).

    Lockstep: the sim starts paused at t = 0; every node is started and connected first,
    then the sim runs; the controller's first tick is at t = 0, time zero at LOCKSTEP_T0_S,
    and goals and pushes are stamped for their sim time: the run is the same every time.
    Real time: the sim runs from its start, time zero is when everything is up."""
    import rclpy

    tag = f"exp{experiment.number}"
    work = output / "run"
    mcap = output / f"{tag}_{experiment.key}.mcap"
    overrides = _write_overrides(experiment, work / f"{tag}_controller_overrides.yaml")
    sim_time = ["-p", "use_sim_time:=true"]
    lockstep = clock_mode == "lockstep"
    # the loop's delay for the controller's stability caps (unless given): the sim's own,
    # plus in real time the ticks an answer that lands after the next state costs
    loop_delay = default_loop_delay_ticks(clock_mode, delay_steps) if loop_delay_ticks is None else loop_delay_ticks
    loop_period_s = SIM_TIMESTEP_S * (1 if lockstep else REALTIME_STEPS_PER_STATE)
    wall_timeout_s = wall_timeout_s or 60.0 + 30.0 * experiment.duration_s
    rclpy.init()
    player = PushPlayer(experiment)
    try:
        with Children(work / "logs") as children:
            topics = "[" + ", ".join(RECORDED_TOPICS) + "]"
            children.start("recorder", ["--ros-args", "-r", "__node:=recorder", *sim_time,
                                        "-p", f"output_path:={mcap}", "-p", "overwrite:=true",
                                        "-p", f"topics:={topics}"], f"{tag}-recorder")
            q0 = "[" + ", ".join(f"{v:.6f}" for v in experiment.initial_positions_rad) + "]"
            sim_args = ["--ros-args", "-p", f"clock_mode:={clock_mode}", "-p", f"initial_positions_rad:={q0}",
                        "-p", f"command_delay_steps:={delay_steps}",
                        "-p", f"encoder_resolution_rad:={encoder_resolution_rad}"]
            if lockstep:
                sim_args += ["-p", "paused:=true"]
            else:
                sim_args += ["-p", f"publish_every_n_steps:={REALTIME_STEPS_PER_STATE}"]
            sim = children.start("sim", sim_args, f"{tag}-sim")
            player.publish_info({"key": experiment.key, "number": experiment.number,
                                 "time_scale": experiment.time_scale, "t0": None})
            progress.line(f"experiment {experiment.number} ({experiment.title}): started recorder and sim "
                          f"({clock_mode}, command delay {delay_steps} steps, encoder "
                          f"{encoder_resolution_rad:g} rad)")
            deadline = time.monotonic() + 60.0
            while not (player.subscribed("/joint_states", "recorder") and player.subscribed("/experiment", "recorder")):
                player.spin(0.1)
                if time.monotonic() > deadline or not sim.alive():
                    raise RuntimeError(f"recorder/sim not ready after 60 s; logs in {work / 'logs'}")
            trajectory = None
            if experiment.trajectory:
                from ...trajectory.pose_trajectory import named_trajectory_path
                start_s = 0.0 if lockstep else None
                document = scaled_trajectory_document(named_trajectory_path(experiment.trajectory),
                                                      experiment.time_scale,
                                                      (LOCKSTEP_T0_S if lockstep else 0.0) + TRAJECTORY_HOLD_S)
                trajectory_file = work / f"{tag}_trajectory.yaml"
                trajectory_file.write_text(yaml.safe_dump(document, sort_keys=False))
                if lockstep:  # every goal of the run sent ahead, before the sim runs
                    goals_lead_s = LOCKSTEP_T0_S + experiment.duration_s + 1.0
                    trajectory = children.start("trajectory", ["--ros-args", *sim_time,
                                                               "-p", f"trajectory_file:={trajectory_file}",
                                                               "-p", f"lead_s:={goals_lead_s}",
                                                               "-p", f"start_time_s:={start_s}",
                                                               "-p", f"wait_for_subscribers:={GOAL_READERS}"],
                                                f"{tag}-trajectory")
            controller = children.start("controller", ["--ros-args", "--params-file", str(config_path("iiwa7.yaml")),
                                                       "--params-file", str(overrides), *sim_time,
                                                       "-p", f"watchdog_timeout_s:={WATCHDOG_TIMEOUT_S}",
                                                       "-p", f"loop_delay_ticks:={loop_delay}",
                                                       "-p", f"loop_period_s:={loop_period_s}"],
                                        f"{tag}-controller")
            deadline = time.monotonic() + 60.0

            def connected() -> bool:
                ready = all(player.subscribed(t, "recorder") for t in READY_TOPICS)
                # the controller publishes ~/current_pose and ~/constraints only to readers its
                # writers have matched, which can come after this node's graph shows the recorder's
                ready = ready and all(int(player.diagnostic_value("controller", key) or 0) >= 1
                                      for key in ("current_pose_subscribers", "constraints_subscribers"))
                if trajectory is not None:
                    ready = ready and player.subscribed("/goal_pose", "controller") \
                        and player.publishes("/goal_pose", "trajectory")
                return ready and player.subscribed("/joint_states", "controller")

            while not connected():
                player.spin(0.1)
                if time.monotonic() > deadline or not controller.alive():
                    raise RuntimeError(f"controller not ready or not recorded after 60 s; logs in {work / 'logs'}")
            if lockstep:
                # everything sent ahead is in the sim's and the controller's queues before time starts
                while not player.pushes_matched():
                    player.spin(0.05)
                    if time.monotonic() > deadline:
                        raise RuntimeError(f"the sim's push subscriptions did not match in 60 s; logs in "
                                           f"{work / 'logs'}")
                t0 = LOCKSTEP_T0_S
                player.t0 = t0
                pushes = player.publish_all_pushes()
                goals = int(round((LOCKSTEP_T0_S + experiment.duration_s + 1.0) / 0.01)) if trajectory else 0

                def held() -> tuple[int, int]:
                    return (int(player.diagnostic_value("sim", "pending_inputs") or 0),
                            int(player.diagnostic_value("controller", "pending_goals") or 0))

                # a loaded machine takes the queue in slowly: wait while it grows, give up once it
                # has not grown for QUEUE_STALL_S
                last, grown_at = held(), time.monotonic()
                while not (last[0] >= pushes and last[1] >= goals - 1):
                    player.spin(0.2)
                    now_held = held()
                    if now_held != last:
                        last, grown_at = now_held, time.monotonic()
                    elif time.monotonic() - grown_at > QUEUE_STALL_S:
                        raise RuntimeError(f"the sim holds {last[0]} of {pushes} pushes, the controller {last[1]} "
                                           f"of {goals} goals, and neither took one in {QUEUE_STALL_S:.0f} s; "
                                           f"logs in {work / 'logs'}")
                progress.line(f"experiment {experiment.number}: {pushes} pushes and {goals} goals queued; "
                              "starting the sim")
                player.set_parameter("sim", "paused", False)
            else:
                while player.sim_time_s is None:
                    player.spin(0.05)
                if experiment.trajectory:
                    # the trajectory starts once the controller, the recorder and this runner have
                    # matched its goal_pose (a goal sent before that reaches nobody); its first
                    # goal's stamp is the experiment's time zero
                    children.start("trajectory", ["--ros-args", *sim_time, "-p", f"trajectory_file:={trajectory_file}",
                                                  "-p", f"lead_s:={LEAD_S}",
                                                  "-p", f"wait_for_subscribers:={GOAL_READERS}"],
                                   f"{tag}-trajectory")
                    goal_deadline = time.monotonic() + 60.0
                    while player.first_goal_stamp_s is None:
                        player.spin(0.05)
                        if time.monotonic() > goal_deadline:
                            raise RuntimeError(f"no goal from the trajectory node after 60 s; logs in {work / 'logs'}")
                    t0 = player.first_goal_stamp_s
                else:
                    t0 = player.sim_time_s + SETTLE_S
                player.t0 = t0
            while player.sim_time_s is None or player.sim_time_s < t0:
                player.spin(0.05)
            player.publish_info({"key": experiment.key, "number": experiment.number,
                                 "time_scale": experiment.time_scale, "t0": t0, "clock_mode": clock_mode,
                                 "command_delay_steps": delay_steps, "encoder_resolution_rad": encoder_resolution_rad})
            progress.line(f"experiment {experiment.number}: running {experiment.duration_s:.1f} s of sim time "
                          f"from t0 = {t0:.2f} s")
            end = t0 + experiment.duration_s
            wall_deadline = time.monotonic() + wall_timeout_s
            next_report = 0.1
            while player.sim_time_s < end:
                player.spin(0.2)
                done = (player.sim_time_s - t0) / experiment.duration_s
                if done >= next_report:
                    progress.line(f"experiment {experiment.number}: {100 * min(done, 1):3.0f} % "
                                  f"(sim {player.sim_time_s - t0:5.1f} s)")
                    next_report += 0.1
                if time.monotonic() > wall_deadline:
                    raise RuntimeError(f"experiment {experiment.number} did not finish in {wall_timeout_s:.0f} s "
                                       f"of wall time; logs in {work / 'logs'}")
                for child in (sim, controller):
                    if not child.alive():
                        raise RuntimeError(f"{child.name} exited early; see {child.log_path}")
            progress.line(f"experiment {experiment.number}: done, closing the recording")
            children.stop_together(sim, controller)
    finally:
        player.destroy()
        rclpy.try_shutdown()
    return mcap, t0


def analyse_recording(mcap: Path, experiment: Experiment, output: Path, t0: float | None = None):
    from .analysis import analyse
    from .mcap_input import read_experiment_info, read_run

    run = read_run(mcap)
    if t0 is None:
        info = read_experiment_info(mcap) or {}
        t0 = info.get("t0")
    if t0 is not None:
        run = crop(run, t0)
    return analyse(run, experiment, output)


def _video(mcap: Path, experiment: Experiment, output: Path, t0: float, progress: Progress):
    """The experiment's video and still (tools/experiments/video.py), or None with the reason shown."""
    from .video import VideoError, render_experiment_video

    try:
        gif, still = render_experiment_video(mcap, experiment, output, t0)
    except VideoError as exc:
        progress.line(f"experiment {experiment.number}: no video: {exc}")
        return None
    progress.line(f"experiment {experiment.number}: video {gif.name}, still {still.name}")
    return gif, still


def parse_experiments(text: str) -> list[int]:
    try:
        numbers = sorted({int(part) for part in text.split(",") if part.strip()})
    except ValueError:
        raise argparse.ArgumentTypeError(f"--experiments takes numbers like 1,3, got {text!r}") from None
    bad = [n for n in numbers if not 1 <= n <= len(EXPERIMENT_KEYS)]
    if bad or not numbers:
        raise argparse.ArgumentTypeError(f"experiments are 1..{len(EXPERIMENT_KEYS)}, got {text!r}")
    return numbers


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Run the paper's experiments headless in lockstep simulation, "
                                                 "record them to MCAP, write figures and a pass/fail summary.")
    parser.add_argument("--experiments", type=parse_experiments, default=[1, 2, 3], help="e.g. 1,3 (default: all)")
    parser.add_argument("--quick", action="store_true", help="shortened form (every time scaled, see the YAML)")
    parser.add_argument("--output", type=Path, default=Path("results"), help="output directory (default results/)")
    parser.add_argument("--clock-mode", choices=("lockstep", "realtime"), default="lockstep",
                        help="the sim's clock: lockstep (default, reproducible) or realtime (as a user watching it)")
    parser.add_argument("--delay", type=int, default=0, choices=range(0, 4),
                        help="the sim applies each command this many steps late (default 0)")
    parser.add_argument("--encoder-resolution", type=float, default=0.0,
                        help="joint positions quantised to this resolution (rad) and velocities differenced "
                             "(default 0: exact)")
    parser.add_argument("--loop-delay-ticks", type=int, default=None, choices=range(0, 4),
                        help="the controller's loop_delay_ticks (default: the sim's delay, plus 2 in real time, "
                             "at most 3)")
    args = parser.parse_args(argv)
    from .summary import write_summary

    progress = Progress()
    progress.line(f"ROS isolation: {hold_ros_domain()}")
    output = args.output.resolve()
    output.mkdir(parents=True, exist_ok=True)
    results = []
    videos: dict[int, tuple[Path, Path] | None] = {}
    try:
        for number in args.experiments:
            experiment = load_experiment(experiment_path(EXPERIMENT_KEYS[number - 1]))
            if args.quick:
                experiment = experiment.quick()
            mcap, t0 = run_experiment(experiment, output, progress, clock_mode=args.clock_mode,
                                      delay_steps=args.delay, encoder_resolution_rad=args.encoder_resolution,
                                      loop_delay_ticks=args.loop_delay_ticks)
            progress.line(f"experiment {number}: analysing {mcap.name}")
            result = analyse_recording(mcap, experiment, output, t0)
            results.append(result)
            progress.line(f"experiment {number}: {'PASS' if result.passed else 'FAIL'}; figures "
                          + ", ".join(p.name for p in result.figures))
            videos[number] = _video(mcap, experiment, output, t0, progress)
    except KeyboardInterrupt:
        progress.line("interrupted")
        return 130
    except RuntimeError as exc:
        progress.line(f"error: {exc}")
        return 1
    finally:
        if results:
            md, js = write_summary(results, output, "Shortened runs (--quick)." if args.quick else "", videos)
            progress.line(f"wrote {md} and {js}")
    return 0 if all(r.passed for r in results) else 2


if __name__ == "__main__":
    raise SystemExit(main())

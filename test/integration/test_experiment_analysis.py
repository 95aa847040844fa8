"""Experiment analysis on synthetic data with known answers, and the plot command on a
small MCAP file written here with mcap_ros2's writer (no DDS)."""
from pathlib import Path

import numpy as np
import pytest

from energy_aware_controller.control.controller import ENERGY_LABELS
from energy_aware_controller.model.iiwa7 import IIWA7_JOINT_NAMES
from energy_aware_controller.tools.experiments import criteria, oscillation
from energy_aware_controller.tools.experiments.run_data import XYZ, RunData, TimeSeries
from energy_aware_controller.tools.experiments.scenario import (Criteria, Experiment, PushProfile, load_experiment,
                                                                packaged_experiments)
from helpers import IIWA_URDF

pytestmark = pytest.mark.integration

RATE_HZ = 1000.0
JOINTS = IIWA7_JOINT_NAMES


def approach(t):
    """A clean approach to 20 mm from a wall, settling exponentially: no reversal."""
    return 0.02 + 0.1 * np.exp(-t / 0.5)


def test_clean_approach_has_zero_oscillation_index():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    result = criteria.oscillation_index(t, approach(t), 0.05, 5e-3)
    assert result.reversals == 0
    assert result.high_frequency_rms < 1e-3  # 1 mm/s, vs ~0.2 m/s for the wobble below
    assert result.samples_in_zone > 0


def test_oscillating_contact_has_high_oscillation_index():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    wobble = approach(t) + 0.004 * np.sin(2 * np.pi * 12.0 * t) * (t > 1.0)
    result = criteria.oscillation_index(t, wobble, 0.05, 5e-3)
    assert result.reversals > 50          # 12 Hz for 4 s: ~96 reversals
    assert result.high_frequency_rms > 0.1   # 4 mm at 12 Hz: ~0.21 m/s RMS


def test_slow_drift_outside_the_zone_is_not_counted():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    far = 0.2 + 0.05 * np.sin(2 * np.pi * 1.0 * t)  # never below the activation distance
    assert criteria.oscillation_index(t, far, 0.05, 5e-3).reversals == 0


def test_count_reversals_ignores_the_dead_band():
    assert oscillation.count_reversals(np.array([1.0, 0.0001, -0.0001, 1.0]), 0.01) == 0
    assert oscillation.count_reversals(np.array([1.0, -1.0, 1.0]), 0.01) == 2


def test_spearman_of_monotone_decreasing_is_minus_one():
    d = np.linspace(0.2, 0.05, 50)
    assert criteria.spearman(d, 0.025 / d**2 * (1 / d - 5)) == pytest.approx(-1.0)


def _run(t, distance_flange, stored=None, q=None, flange=None, goal=None):
    n = t.size
    energy = np.zeros((n, len(ENERGY_LABELS)))
    energy[:, ENERGY_LABELS.index("E_max")] = 2.0
    energy[:, ENERGY_LABELS.index("lambda")] = 1.0
    if stored is not None:
        energy[:, ENERGY_LABELS.index("U_spring")] = stored
    q = np.zeros((n, 7)) if q is None else q
    flange = np.zeros((n, 3)) if flange is None else flange
    goal = np.zeros((n, 3)) if goal is None else goal
    labels = ("distance:flange", "sigma:flange") + tuple(f"{k}:{j}" for j in JOINTS for k in ("tau_jla", "tau_cc"))
    constraints = np.zeros((n, len(labels)))
    constraints[:, 0] = distance_flange
    return RunData(JOINTS, TimeSeries(t, q, JOINTS), TimeSeries(t, np.zeros((n, 7)), JOINTS),
                   TimeSeries(t, energy, ENERGY_LABELS), TimeSeries(t, flange, XYZ), TimeSeries(t, goal, XYZ),
                   TimeSeries(t, constraints, labels))


def _experiment(**criteria_values):
    return Experiment(key="synthetic", number=1, title="synthetic", duration_s=5.0, initial_positions_rad=(0.0,) * 7,
                      trajectory=None, controller_overrides={}, wrench_pushes=(), joint_pushes=(),
                      criteria=Criteria(**criteria_values), quick_time_scale=0.5)


def _by_name(results, text):
    return next(c for c in results if text in c.name)


def test_penetration_and_energy_excess_are_detected():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    distance = 0.05 - 0.06 * np.sin(np.pi * t / 5.0)   # down to -10 mm
    stored = np.where(t > 2.0, 2.5, 1.0)               # 2.5 J > E_max
    results = criteria.evaluate(_run(t, distance, stored), _experiment(points=("flange",), walls=("C1",)),
                                {"flange": 0.05}, {}, {}, 0.2)
    wall = _by_name(results, "min distance flange")
    assert not wall.passed and wall.measured == pytest.approx(-0.01, abs=1e-4)
    energy = _by_name(results, "stored energy")
    assert not energy.passed and energy.measured == pytest.approx(2.5)
    assert not criteria.passed(results)


def test_clean_run_passes():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    results = criteria.evaluate(_run(t, approach(t), np.full(t.size, 1.9)),
                                _experiment(points=("flange",), walls=("C1",)), {"flange": 0.05}, {}, {}, 0.2)
    assert criteria.passed(results), [c for c in results if not c.passed]


def test_joint_limit_distance_and_return_error():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    q = np.zeros((t.size, 7))
    q[:, 1] = 2.0944 - 0.3 + 0.22 * (1 - np.exp(-t))      # A2 approaches its upper limit
    flange = np.zeros((t.size, 3))
    flange[:, 0] = 0.003                                   # 3 mm from the goal at the end
    run = _run(t, np.full(t.size, 1.0), q=q, flange=flange)
    results = criteria.evaluate(run, _experiment(joints=("A2",), return_error_m=0.01), {},
                                {"A2": -2.0944}, {"A2": 2.0944}, 0.2)
    limit = _by_name(results, "min distance A2")
    assert limit.passed and limit.measured == pytest.approx(0.3 - 0.22 * (1 - np.exp(-t[-1])), abs=1e-6)
    assert _by_name(results, "return-to-goal").measured == pytest.approx(0.003)
    assert _by_name(results, "velocity reversals A2").measured == 0


def test_push_profile_ramps_and_quick_scales_every_time():
    profile = PushProfile(1.0, 1.0, 2.0, 0.5)
    assert [profile.amplitude(t) for t in (0.5, 1.5, 3.0, 4.25, 5.0)] == pytest.approx([0, 0.5, 1, 0.5, 0])
    for experiment in packaged_experiments():
        quick = experiment.quick()
        assert quick.duration_s == pytest.approx(experiment.duration_s * experiment.quick_time_scale)
        assert quick.pushes_end_s == pytest.approx(experiment.pushes_end_s * experiment.quick_time_scale)
        assert experiment.pushes_end_s < experiment.duration_s


def test_bad_experiment_file_is_refused_with_its_name(tmp_path):
    from energy_aware_controller.errors import ConfigError
    bad = tmp_path / "bad.yaml"
    bad.write_text("number: 1\ntitle: x\nduration_s: -1\ninitial_positions_rad: [0, 0, 0, 0, 0, 0, 0]\n")
    with pytest.raises(ConfigError, match="bad.yaml.*duration_s"):
        load_experiment(bad)


def _write_small_mcap(path: Path, stamped_commands: bool = False) -> None:
    """Joint states, energy, poses and constraints of 1 s of a fake experiment 1."""
    from mcap_ros2.writer import Writer

    from energy_aware_controller.ros_wire.cdr import message_definition
    schemas = {}
    with open(path, "wb") as stream:
        writer = Writer(stream)
        def schema(name):
            if name not in schemas:
                schemas[name] = writer.register_msgdef(name, message_definition(name))
            return schemas[name]
        labels = "distance:flange,sigma:flange," + ",".join(f"{k}:{j}" for j in JOINTS for k in ("tau_jla", "tau_cc"))
        for i in range(200):
            t = i * 0.005
            sec, nsec = int(t), int(round((t - int(t)) * 1e9))
            stamp = {"sec": sec, "nanosec": nsec}
            log = int(t * 1e9)
            writer.write_message("/joint_states", schema("sensor_msgs/msg/JointState"), {
                "header": {"stamp": stamp, "frame_id": ""}, "name": list(JOINTS),
                "position": [0.0, 0.1 + t, 0, -1.5, 0, 1.7, 0], "velocity": [0.0] * 7, "effort": [0.0] * 7},
                log_time=log, publish_time=log)
            if stamped_commands:   # the stamp of the state answered; logged late and bunched
                layout = {"dim": [{"label": f"stamp:{sec:010d}.{nsec:09d}", "size": 7, "stride": 7}],
                          "data_offset": 0}
                command_log = int((t // 0.1) * 0.1 * 1e9) + 50_000_000
            else:
                layout, command_log = {"dim": [], "data_offset": 0}, log
            writer.write_message("/effort_commands", schema("std_msgs/msg/Float64MultiArray"), {
                "layout": layout, "data": [0.0, 10.0 + t, 0, 0, 0, 0, 0]},
                log_time=command_log, publish_time=command_log)
            energy = [1.0, 0.1, 0.9, 2.0, 1.0, 0.0, 0.5, 1.0, 0.1, 0.0]
            writer.write_message("/controller/energy", schema("std_msgs/msg/Float64MultiArray"), {
                "layout": {"dim": [{"label": ",".join(ENERGY_LABELS), "size": 10, "stride": 10}], "data_offset": 0},
                "data": energy}, log_time=log, publish_time=log)
            writer.write_message("/controller/constraints", schema("std_msgs/msg/Float64MultiArray"), {
                "layout": {"dim": [{"label": labels, "size": 16, "stride": 16}], "data_offset": 0},
                "data": [0.1 - 0.05 * t, 0.0] + [0.0] * 14}, log_time=log, publish_time=log)
            for topic in ("/controller/current_pose", "/goal_pose"):
                writer.write_message(topic, schema("geometry_msgs/msg/PoseStamped"), {
                    "header": {"stamp": stamp, "frame_id": "link_0"},
                    "pose": {"position": {"x": 0.3, "y": t, "z": 0.6},
                             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}, log_time=log, publish_time=log)
        writer.finish()


def test_plot_command_writes_pngs_and_summary_from_a_small_mcap(tmp_path):
    from energy_aware_controller.tools.experiments.plot import main
    recording = tmp_path / "small.mcap"
    _write_small_mcap(recording)
    out = tmp_path / "figures"
    assert main([str(recording), "--experiment", "1", "--output", str(out)]) == 0
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["exp1_fig3_flange.png", "exp1_fig4_energy.png"]
    for name in pngs:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = (out / "summary.md").read_text()
    assert "min distance flange" in summary and (out / "summary.json").is_file()


@pytest.mark.parametrize("stamped", [False, True], ids=["by-count", "by-stamp-label"])
def test_effort_commands_are_read_from_a_recording_with_the_joint_state_stamps(tmp_path, stamped):
    from energy_aware_controller.tools.experiments.mcap_input import read_run
    recording = tmp_path / "small.mcap"
    _write_small_mcap(recording, stamped_commands=stamped)
    run = read_run(recording)
    assert run.effort_commands is not None and run.effort_commands.labels == JOINTS
    assert len(run.effort_commands) == len(run.joint_positions) == 200
    np.testing.assert_allclose(run.effort_commands.time_s, run.joint_positions.time_s)
    np.testing.assert_allclose(run.effort_commands.column("A2"), 10.0 + run.joint_positions.time_s)


def test_plot_command_refuses_a_file_without_experiment_record(tmp_path, capsys):
    from energy_aware_controller.tools.experiments.plot import main
    recording = tmp_path / "small.mcap"
    _write_small_mcap(recording)
    assert main([str(recording), "--output", str(tmp_path)]) == 1
    assert "--experiment" in capsys.readouterr().err


# -- every joint and every constrained point (tools/experiments/oscillation.py) ---------------------------
LIMIT_RAD = 2.0944


def _all_joints_run(t, command=None, dq=None, q=None):
    """A run at rest (every joint mid-range) with the given commands and velocities."""
    run = _run(t, np.full(t.size, 1.0), q=q)
    if dq is not None:
        run.joint_velocities = TimeSeries(t, dq, JOINTS)
    run.effort_commands = TimeSeries(t, np.zeros((t.size, 7)) if command is None else command, JOINTS)
    return run


def _evaluate_all_joints(run, **criteria_values):
    return criteria.evaluate(run, _experiment(**criteria_values), {}, dict.fromkeys(JOINTS, -LIMIT_RAD),
                             dict.fromkeys(JOINTS, LIMIT_RAD), 0.2)


def _failed(results):
    return [c.name for c in results if c.judged and not c.passed]


def _limit_cycle(t, start_s=0.0):
    """A7 in a ~60 Hz limit cycle of 1.1 rad/s, its command slewing at 1 N m per tick
    between ±4 N m (a triangle wave), from ``start_s`` on."""
    on = t >= start_s
    dq = np.zeros((t.size, 7))
    dq[:, 6] = 1.1 * np.sin(2 * np.pi * 60.0 * t) * on
    phase = (t * 60.0) % 1.0
    command = np.zeros((t.size, 7))
    command[:, 6] = 4.0 * (4.0 * np.abs(phase - 0.5) - 1.0) * on
    return dq, command


def test_a_limit_cycle_on_a_joint_the_paper_did_not_plot_fails_the_run():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    dq, command = _limit_cycle(t)
    results = _evaluate_all_joints(_all_joints_run(t, command, dq), joints=("A2", "A4", "A6"))
    failed = [name for name in _failed(results) if "5 Hz" in name or "reversals" in name]
    assert failed == ["joint velocity above 5 Hz over the run (RMS) A7",
                      "commanded torque above 5 Hz over the run (RMS) A7"], failed
    velocity = _by_name(results, "joint velocity above 5 Hz over the run (RMS) A7").measured
    torque = _by_name(results, "commanded torque above 5 Hz over the run (RMS) A7").measured
    assert velocity == pytest.approx(1.1 / np.sqrt(2), rel=0.05)     # a sine's RMS
    assert torque == pytest.approx(4.0 / np.sqrt(3), rel=0.05)       # a triangle's RMS
    # every joint is judged, not only those the paper plotted
    for joint in JOINTS:
        assert _by_name(results, f"commanded torque above 5 Hz over the run (RMS) {joint}").judged


def test_a_smooth_run_of_every_joint_passes():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    dq = np.tile(0.3 * np.sin(2 * np.pi * 0.5 * t)[:, None], (1, 7))          # 0.5 Hz swings
    q = np.cumsum(dq, axis=0) / RATE_HZ
    command = np.tile((20.0 + 5.0 * np.sin(2 * np.pi * 1.0 * t))[:, None], (1, 7))
    results = _evaluate_all_joints(_all_joints_run(t, command, dq, q))
    assert not _failed(results), _failed(results)
    # a running median follows a slow sine all but its curvature: 1.6 % of a 1 Hz one
    assert max(c.measured for c in results if "commanded torque above 5 Hz" in c.name) < 0.1
    assert max(c.measured for c in results if "joint velocity above 5 Hz" in c.name) < 0.002


def test_a_step_at_a_push_start_is_not_high_frequency():
    """A push that starts with a torque step (and the arm's velocity ramping after it)
    is a low-frequency event: a running median keeps steps and ramps in the low band.
    A linear high-pass would turn the 15 N m step into ~0.9 N m RMS over these 5 s."""
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    command = np.zeros((t.size, 7))
    command[:, 1] = np.where(t >= 1.0, 15.0, 0.0) + 0.5 * np.clip(t - 1.0, 0.0, None)
    dq = np.zeros((t.size, 7))
    dq[:, 1] = np.clip(t - 1.0, 0.0, 0.5)              # accelerates, then a constant speed
    results = _evaluate_all_joints(_all_joints_run(t, command, dq))
    assert not _failed(results), _failed(results)
    assert _by_name(results, "commanded torque above 5 Hz over the run (RMS) A2").measured < 0.05


def test_a_limit_cycle_that_starts_with_a_push_step_still_fails():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    dq, command = _limit_cycle(t, start_s=2.0)
    command[:, 6] += np.where(t >= 2.0, 10.0, 0.0)
    failed = _failed(_evaluate_all_joints(_all_joints_run(t, command, dq)))
    assert "commanded torque above 5 Hz over the run (RMS) A7" in failed


def test_missing_effort_commands_fail_the_torque_criterion_by_name():
    t = np.arange(0.0, 2.0, 1.0 / RATE_HZ)
    run = _all_joints_run(t)
    run.effort_commands = None
    failed = _failed(_evaluate_all_joints(run))
    assert "commanded torque above 5 Hz over the run (RMS) A1 (no effort_commands recorded)" in failed


def test_a_wobble_of_a_constrained_point_the_paper_did_not_plot_fails():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    wobble = approach(t) + 0.004 * np.sin(2 * np.pi * 12.0 * t) * (t > 1.0)
    run = _all_joints_run(t)
    labels = run.constraints.labels + ("distance:link_5", "sigma:link_5")
    run.constraints = TimeSeries(t, np.column_stack([run.constraints.values, wobble, np.zeros(t.size)]), labels)
    run.constraints.values[:, 0] = approach(t)
    results = criteria.evaluate(run, _experiment(points=("flange",), walls=("C1",)),
                                {"flange": 0.05, "link_5": 0.05}, dict.fromkeys(JOINTS, -LIMIT_RAD),
                                dict.fromkeys(JOINTS, LIMIT_RAD), 0.2)
    failed = _failed(results)
    assert "wall-normal velocity reversals link_5" in failed
    assert "wall-normal velocity above 5 Hz (RMS) link_5" in failed
    assert not [name for name in failed if "flange" in name]


def test_a_joint_ringing_in_its_limit_field_fails_on_its_reversals():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    q = np.zeros((t.size, 7))
    q[:, 4] = LIMIT_RAD - 0.1 + 0.01 * np.sin(2 * np.pi * 1.0 * t)     # A5 swings at 1 Hz in its field
    dq = np.zeros((t.size, 7))
    dq[:, 4] = 0.01 * 2 * np.pi * 1.0 * np.cos(2 * np.pi * 1.0 * t)
    failed = _failed(_evaluate_all_joints(_all_joints_run(t, dq=dq, q=q)))
    assert failed == ["velocity reversals A5 in its joint-limit field"], failed


def test_high_pass_of_a_sine_above_the_cutoff_keeps_it_and_removes_a_slow_one():
    from energy_aware_controller.tools.experiments.oscillation import high_frequency_rms
    t = np.arange(0.0, 4.0, 1.0 / RATE_HZ)
    assert high_frequency_rms(np.sin(2 * np.pi * 20.0 * t), RATE_HZ) == pytest.approx(1 / np.sqrt(2), rel=0.03)
    assert high_frequency_rms(np.sin(2 * np.pi * 0.5 * t), RATE_HZ) < 0.01


def _kicked_rest_run(delay_ticks: int, seconds: float = 2.0, overrides=None):
    """The core ControlLoop on the MuJoCo arm at rest, a 20 ms, 0.2 N m kick on A7 at
    0.5 s, the command applied ``delay_ticks`` late; recorded like a run. Default: the
    paper's gains (no stability caps)."""
    from energy_aware_controller.control.control_loop import ControlLoop
    from energy_aware_controller.control.controller import EnergyAwareController
    from energy_aware_controller.description import config_path, iiwa7_urdf_path
    from energy_aware_controller.sim.command_delay import CommandDelay
    from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD
    from energy_aware_controller.sim.simulation import Simulation
    if overrides is None:
        overrides = {"stability_caps": False} if _config_knows("stability_caps") else {}
    controller = EnergyAwareController.from_yaml(config_path("iiwa7.yaml"), overrides=overrides, urdf_path=IIWA_URDF)
    sim = Simulation.from_urdf(iiwa7_urdf_path(), joint_names=controller.joint_names)
    sim.reset(IIWA7_START_POSE_RAD)
    loop, delay = ControlLoop(controller), CommandDelay(7, delay_ticks)
    rows = {"t": [], "q": [], "dq": [], "c": []}
    for k in range(int(seconds * 1000)):
        t = k * 1e-3
        q, dq = sim.q_rad.copy(), sim.qd_rad_per_s.copy()
        command = loop.step(q, dq, t).torque_nm
        sim.set_external_joint_torques([0, 0, 0, 0, 0, 0, 0.2 if 0.5 <= t < 0.52 else 0.0])
        for key, value in zip("t q dq c".split(), (t, q, dq, command.copy())):
            rows[key].append(value)
        sim.step(delay.push(command))
    t = np.array(rows["t"])
    run = _all_joints_run(t, np.array(rows["c"]), np.array(rows["dq"]), np.array(rows["q"]))
    return run, controller


def _config_knows(name):
    from energy_aware_controller.config.controller_config import parameter_specs
    return any(spec.name == name for spec in parameter_specs())


def test_real_in_process_run_a_kicked_wrist_three_ticks_late_rings_and_fails_on_time():
    """The issue's reproduction with the paper's gains: with d = 0 the kick decays and
    every joint passes; with the command 3 ticks late A7 falls into a limit cycle and
    fails. With the stability caps for d = 3 the late run passes."""
    on_time, controller = _kicked_rest_run(0)
    lower, upper = controller.joint_limit_field.lower_rad, controller.joint_limit_field.upper_rad
    def judge(run):
        return criteria.evaluate(run, _experiment(), {}, dict(zip(JOINTS, lower)), dict(zip(JOINTS, upper)), 0.2)
    assert not _failed(judge(on_time)), _failed(judge(on_time))
    late, _ = _kicked_rest_run(3)
    failed = _failed(judge(late))
    assert "joint velocity above 5 Hz over the run (RMS) A7" in failed, failed
    assert "commanded torque above 5 Hz over the run (RMS) A7" in failed, failed
    # the caps for d = 3 damp the wrist less, so the kick itself throws it faster (a
    # 0.25 rad/s pulse, content above 5 Hz of its own): judged from the kick's end on
    from energy_aware_controller.tools.experiments.oscillation import OscillationLimits, joint_oscillations
    capped, _ = _kicked_rest_run(3, overrides={"loop_delay_ticks": 3})
    commands = capped.effort_commands
    measures = joint_oscillations(JOINTS, capped.joint_positions.time_s, capped.joint_positions.values,
                                  capped.joint_velocities.values, lower, upper, 0.2, commands.time_s,
                                  commands.values, exclude_s=((0.5, 0.7),))
    failures = [f for m in measures for f in m.failures(OscillationLimits())]
    assert not failures, failures
    late_measures = joint_oscillations(JOINTS, late.joint_positions.time_s, late.joint_positions.values,
                                       late.joint_velocities.values, lower, upper, 0.2,
                                       late.effort_commands.time_s, late.effort_commands.values,
                                       exclude_s=((0.5, 0.7),))
    assert late_measures[6].velocity_high_frequency_rms_rad_per_s > 0.3    # the limit cycle goes on


def test_criteria_thresholds_in_an_experiment_file_are_checked(tmp_path):
    from energy_aware_controller.errors import ConfigError
    head = "number: 1\ntitle: x\nduration_s: 1\ninitial_positions_rad: [0, 0, 0, 0, 0, 0, 0]\ncriteria:\n"
    for body, message in (("  max_command_high_frequency_rms_nm: -1\n", "max_command_high_frequency_rms_nm"),
                          ("  max_reversals: 2.5\n", "max_reversals"),
                          ("  joints: A2\n", "joints"),
                          ("  max_joint_velocity_high_frequency_rms_rad_per_s: .nan\n", "finite")):
        bad = tmp_path / "bad.yaml"
        bad.write_text(head + body)
        with pytest.raises(ConfigError, match=f"bad.yaml.*{message}"):
            load_experiment(bad)
    for experiment in packaged_experiments():
        assert experiment.criteria.max_command_high_frequency_rms_nm == 0.5
        assert experiment.criteria.max_joint_velocity_high_frequency_rms_rad_per_s == 0.02


def _give_way_run(t, give_way_s=2.0, ring_from_s=None):
    """λ falls from 1 to 0 over 0.1 s at ``give_way_s`` and stays low; A2 snaps through at
    1.7 rad/s and is stopped by its field within 0.1 s (one stop, like experiment 3 with one
    tick of delay); with ``ring_from_s`` A7 rings in a limit cycle from then on."""
    dq = np.zeros((t.size, 7))
    command = np.zeros((t.size, 7))
    snap = (t >= give_way_s + 0.05) & (t < give_way_s + 0.15)
    dq[:, 1] = np.where(snap, 1.7 * np.sin(np.pi * (t - give_way_s - 0.05) / 0.1), 0.0)
    command[:, 1] = np.where(snap, -100.0 * np.sin(np.pi * (t - give_way_s - 0.05) / 0.1), 0.0)
    if ring_from_s is not None:
        ring_dq, ring_command = _limit_cycle(t, ring_from_s)
        dq += ring_dq
        command += ring_command
    run = _all_joints_run(t, command, dq)
    lam = np.clip(1.0 - (t - give_way_s) / 0.1, 0.05, 1.0)
    run.energy.values[:, ENERGY_LABELS.index("lambda")] = lam
    return run


def test_the_give_way_window_runs_from_the_energy_bound_binding_to_after_lambda_is_low():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    window = criteria.give_way_window(_give_way_run(t).energy, 0.5)
    assert window[0] == pytest.approx(2.001, abs=1e-9)        # the first sample with λ < 1
    assert window[1] == pytest.approx(2.051 + 0.5, abs=1e-9)  # λ < 0.5 first at 2.051 s
    assert criteria.give_way_window(_give_way_run(t).energy, 0.0) is None
    assert criteria.give_way_window(_run(t, np.ones(t.size)).energy, 0.5) is None  # λ = 1 throughout


def test_the_give_way_stop_is_left_out_of_the_5_hz_measures_but_ringing_after_it_fails():
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    stop = _give_way_run(t)
    assert _failed(_evaluate_all_joints(stop)) == ["joint velocity above 5 Hz over the run (RMS) A2",
                                                   "commanded torque above 5 Hz over the run (RMS) A2"]
    results = _evaluate_all_joints(stop, give_way_excluded_s=0.5)
    assert not _failed(results), _failed(results)
    assert _by_name(results, "spring gives way").measured == pytest.approx(2.001)
    ringing = _failed(_evaluate_all_joints(_give_way_run(t, ring_from_s=3.0), give_way_excluded_s=0.5))
    assert ringing == ["joint velocity above 5 Hz over the run outside the give-way (RMS) A7",
                       "commanded torque above 5 Hz over the run outside the give-way (RMS) A7"], ringing

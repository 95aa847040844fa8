"""Experiment analysis on synthetic data with known answers, and the plot command on a
small MCAP file written here with mcap_ros2's writer (no DDS)."""
from pathlib import Path

import numpy as np
import pytest

from energy_aware_controller.core.controller import ENERGY_LABELS
from energy_aware_controller.experiments import criteria
from energy_aware_controller.experiments.run_data import XYZ, RunData, TimeSeries
from energy_aware_controller.experiments.scenario import (Criteria, Experiment, PushProfile, load_experiment,
                                                         packaged_experiments)

pytestmark = pytest.mark.integration

RATE_HZ = 1000.0
JOINTS = ("A1", "A2", "A3", "A4", "A5", "A6", "A7")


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
    assert criteria.count_reversals(np.array([1.0, 0.0001, -0.0001, 1.0]), 0.01) == 0
    assert criteria.count_reversals(np.array([1.0, -1.0, 1.0]), 0.01) == 2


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
    from energy_aware_controller.core.errors import ConfigError
    bad = tmp_path / "bad.yaml"
    bad.write_text("number: 1\ntitle: x\nduration_s: -1\ninitial_positions_rad: [0, 0, 0, 0, 0, 0, 0]\n")
    with pytest.raises(ConfigError, match="bad.yaml.*duration_s"):
        load_experiment(bad)


def _write_small_mcap(path: Path) -> None:
    """Joint states, energy, poses and constraints of 1 s of a fake experiment 1."""
    from mcap_ros2.writer import Writer

    from energy_aware_controller.recording.message_definitions import message_definition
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
    from energy_aware_controller.experiments.plot import main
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


def test_plot_command_refuses_a_file_without_experiment_record(tmp_path, capsys):
    from energy_aware_controller.experiments.plot import main
    recording = tmp_path / "small.mcap"
    _write_small_mcap(recording)
    assert main([str(recording), "--output", str(tmp_path)]) == 1
    assert "--experiment" in capsys.readouterr().err

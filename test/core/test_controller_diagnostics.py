"""What the controller node reports on /diagnostics (control/node_policies/controller_diagnostics.py), without ROS."""
import numpy as np
import pytest

from energy_aware_controller.control import EnergyAwareController
from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.control.controller import ENERGY_LABELS
from energy_aware_controller.control.node_policies.controller_diagnostics import controller_report
from energy_aware_controller.control.node_policies.controller_health import ERROR, MIN_PERIOD_SAMPLES, OK, WARN
from energy_aware_controller.control.node_policies.controller_session import COUNTS, ControllerSession
from energy_aware_controller.config.node_parameters.controller import NODE_PARAMETERS
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

Q_CLEAR = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])
SETTINGS = {spec.name: spec.default for spec in NODE_PARAMETERS}


@pytest.fixture(scope="module")
def controller():
    # at rest, no ramp and no gravity to hold: no limit acts, the report is OK
    return EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={"stiffness_ramp_s": 0.0}, urdf_path=IIWA_URDF)


@pytest.fixture
def session(controller):
    return ControllerSession(ControlLoop(controller), dict(SETTINGS))


def run(session, n, period_s, start_s=10.0, arrival_s=0.0, tick_s=2e-4):
    for i in range(n):
        stamp_s = start_s + period_s * i
        step = session.loop.step(Q_CLEAR, np.zeros(7), stamp_s)
        session.answered(b"state", b"command")
        session.ticked(step, stamp_s, Q_CLEAR, arrival_s + period_s * i, arrival_s + period_s * i + tick_s)
        session.tick_done(tick_s)
    return start_s + period_s * n


def test_before_any_state_the_report_is_an_error_with_the_counts():
    session = ControllerSession(ControlLoop(EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF)),
                                SETTINGS)
    report = controller_report(session, 0, 0)
    assert (report.level, report.message) == (ERROR, "not commanding: no joint_states received yet")
    assert list(report.values) == [*COUNTS, "max_state_gap_ms", "current_pose_subscribers",
                                   "constraints_subscribers", "assumed_loop_period_ms"]
    assert report.values["ticks"] == "0" and report.values["assumed_loop_period_ms"] == "1"


def test_while_commanding_every_value_is_reported_in_its_format(session):
    run(session, MIN_PERIOD_SAMPLES + 1, 0.001)
    session.counts["refused_goals"] = 2
    report = controller_report(session, 1, 3)
    assert (report.level, report.message) == (OK, "commanding")
    values = report.values
    assert list(values) == [*COUNTS, "max_state_gap_ms", "current_pose_subscribers", "constraints_subscribers",
                            "tick_time_median_us", "tick_time_max_us", "state_period_median_ms",
                            "assumed_loop_period_ms", *ENERGY_LABELS, "stored_energy_j", "goal", "pending_goals",
                            "spring_stability_scale"]
    assert values["ticks"] == str(MIN_PERIOD_SAMPLES + 1) and values["refused_goals"] == "2"
    assert values["current_pose_subscribers"] == "1" and values["constraints_subscribers"] == "3"
    assert values["max_state_gap_ms"] == "0.8"  # 1 ms apart, 0.2 ms of it in the tick before
    assert values["tick_time_median_us"] == "200" and values["tick_time_max_us"] == "200"
    assert values["state_period_median_ms"] == "1" and values["assumed_loop_period_ms"] == "1"
    assert values["goal"] == "holding pose" and values["pending_goals"] == "0"
    tick = session.last_step.tick
    assert values["E_total"] == f"{tick.energy[0]:.6g}" and values["stored_energy_j"] == f"{tick.stored_energy_j:.6g}"
    assert (report.period_warning, report.period_info) == ("", "")
    again = controller_report(session, 1, 3).values  # a new period: no ticks in it
    assert "tick_time_median_us" not in again and again["max_state_gap_ms"] == "0.0"


def test_a_state_period_off_loop_period_warns_once_when_it_starts_and_logs_when_it_ends(session):
    end_s = run(session, MIN_PERIOD_SAMPLES + 1, 0.004)
    report = controller_report(session, 0, 0)
    assert report.level == WARN
    assert report.period_warning.startswith("joint_states arrive every 4 ms (median) but loop_period_s is 1 ms")
    assert report.period_warning in report.message
    assert controller_report(session, 0, 0).period_warning == ""  # once
    run(session, 200, 0.001, start_s=end_s, arrival_s=1.0)
    report = controller_report(session, 0, 0)
    assert report.period_info == "joint_states period 1 ms matches loop_period_s again"


def test_late_states_and_a_stop_are_reported(session):
    run(session, 2, 0.001)
    run(session, 1, 0.001, start_s=10.002, arrival_s=0.03)  # a 28.8 ms gap: over half the 50 ms watchdog
    report = controller_report(session, 0, 0)
    assert report.level == WARN and "joint_states late: 29 ms gap (watchdog 50 ms)" in report.message
    session.watchdog(1.0)
    session.last_problem = "joint_states stopped"
    report = controller_report(session, 0, 0)
    assert (report.level, report.message) == (ERROR, "not commanding: joint_states stopped")

"""The controller node's OK / WARN / ERROR decision (control/node_policies/controller_health.py), without ROS."""
from types import SimpleNamespace

import numpy as np
import pytest

from energy_aware_controller.control.node_policies.controller_health import (
    ERROR, MIN_PERIOD_SAMPLES, OK, WARN, StatePeriodMonitor, health, late_states_warning, tick_warnings)

pytestmark = pytest.mark.core


def step(lam=1.0, beta=1.0, beta_capped=False, contacts=(), jla_nm=0.0, rate_limited=False, saturated=False):
    tick = SimpleNamespace(lam=lam, beta=beta, beta_capped=beta_capped,
                           wall_contacts=[SimpleNamespace(point=p) for p in contacts], max_jla_torque_nm=jla_nm)
    return SimpleNamespace(tick=tick, rate_limited_joints=np.array([False, rate_limited]),
                           saturated_joints=np.array([saturated, False]))


def test_a_free_tick_warns_of_nothing_and_the_node_is_ok():
    assert tick_warnings(step()) == []
    assert health(False, "", []) == (OK, "commanding")


@pytest.mark.parametrize("kwargs, warning", [
    (dict(lam=0.5), "energy limit active (lambda 0.500)"),
    (dict(beta=2.5), "power limit active (beta 2.50)"),
    (dict(beta=2.5, beta_capped=True), "power limit active (beta 2.50, capped for digital stability)"),
    (dict(contacts=("tip", "elbow", "tip")), "wall field active on elbow, tip"),
    (dict(jla_nm=1.234), "joint limit field active (1.23 N m)"),
    (dict(rate_limited=True), "torque rate limited"),
    (dict(saturated=True), "torque saturated"),
])
def test_each_active_limit_is_a_warning_naming_it(kwargs, warning):
    warnings = tick_warnings(step(**kwargs))
    assert warnings == [warning]
    assert health(False, "", warnings) == (WARN, warning)


def test_warnings_are_joined_in_order():
    warnings = tick_warnings(step(lam=0.5, saturated=True))
    assert health(False, "", warnings) == (WARN, "energy limit active (lambda 0.500); torque saturated")


def test_stale_states_are_an_error_naming_the_last_problem_whatever_warns():
    assert health(True, "no joint_states received yet", ["torque saturated"]) == \
        (ERROR, "not commanding: no joint_states received yet")


def test_a_state_gap_over_half_the_watchdog_time_warns():
    assert late_states_warning(0.025, 0.05) == ""
    assert late_states_warning(0.026, 0.05) == "joint_states late: 26 ms gap (watchdog 50 ms)"


def test_the_state_period_is_judged_once_enough_periods_were_seen_and_changes_are_flagged_once():
    monitor = StatePeriodMonitor()
    for _ in range(MIN_PERIOD_SAMPLES - 1):
        monitor.add(0.002)
    assert monitor.verdict(0.001, 0.002).median_s is None
    monitor.add(0.002)
    first = monitor.verdict(0.001, 0.002)
    assert first.median_s == pytest.approx(0.002) and first.started and not first.ended
    assert first.warning == ("joint_states arrive every 2 ms (median) but loop_period_s is 1 ms: the stability "
                             "caps assume 2 ms meanwhile; set loop_period_s to the state period (FRI: the send "
                             "period)")
    again = monitor.verdict(0.001, 0.002)
    assert again.warning and not again.started and not again.ended
    for _ in range(400):
        monitor.add(0.001)
    back = monitor.verdict(0.001, 0.001)
    assert back.warning == "" and back.ended and not back.started


def test_a_period_within_a_quarter_of_loop_period_s_matches():
    monitor = StatePeriodMonitor()
    for _ in range(MIN_PERIOD_SAMPLES):
        monitor.add(0.00124)
    assert monitor.verdict(0.001, 0.001).warning == ""

"""The period the stability caps assume (control/loop_period.py): the configured one, or
the median of the recent state steps when the states come further apart."""
import numpy as np
import pytest

from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD
from energy_aware_controller.control.loop_period import WINDOW, AssumedLoopPeriod
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

Q0 = np.array(IIWA7_START_POSE_RAD)


def test_the_assumed_period_is_never_shorter_than_configured():
    period = AssumedLoopPeriod(0.002, window=5, every=1)
    for _ in range(5):
        period.add(0.001)
    assert period.assumed_s == 0.002
    for _ in range(3):
        period.add(0.004)
    assert period.assumed_s == 0.004  # the median of 0.001 ×2, 0.004 ×3
    assert period.reset() and period.assumed_s == 0.002


def test_single_late_states_do_not_move_it_and_bad_steps_are_ignored():
    period = AssumedLoopPeriod(0.002, window=50, every=10)
    for k in range(200):
        period.add(0.05 if k % 10 == 3 else 0.002)  # one state in ten 50 ms late
    assert period.assumed_s == 0.002
    for bad in (0.0, -0.002, float("nan"), float("inf")):
        assert not period.add(bad)
    with pytest.raises(ValueError, match="configured loop period"):
        AssumedLoopPeriod(0.0)


def wrist_damping_nm(loop, time_s, dq):
    return loop.step(Q0, dq, time_s).tick.damping_torque_nm[6]


def test_the_control_loop_caps_follow_states_that_come_twice_as_far_apart():
    """Configured 2 ms, states every 4 ms: after the window the caps assume 4 ms, which
    halves the wrist's capped B_init (its velocity-feedback budget α m / Δt), and back at
    2 ms they are the configured ones again."""
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={"loop_period_s": 0.002,
                                                                         "loop_delay_ticks": 2}, urdf_path=IIWA_URDF)
    loop = ControlLoop(controller)
    dq = np.zeros(7)
    dq[6] = 0.1
    t = 0.0
    loop.step(Q0, dq, t)
    for _ in range(2 * WINDOW):
        t += 0.002
        at_configured = wrist_damping_nm(loop, t, dq)
    assert controller.assumed_loop_period_s == 0.002
    for _ in range(2 * WINDOW):
        t += 0.004
        slow = wrist_damping_nm(loop, t, dq)
    assert controller.assumed_loop_period_s == pytest.approx(0.004)
    assert slow == pytest.approx(0.5 * at_configured, rel=1e-6)
    for _ in range(2 * WINDOW):
        t += 0.002
        again = wrist_damping_nm(loop, t, dq)
    assert controller.assumed_loop_period_s == 0.002
    assert again == pytest.approx(at_configured, rel=1e-9)


def test_a_restarted_source_starts_from_the_configured_period():
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={"loop_period_s": 0.001}, urdf_path=IIWA_URDF)
    loop = ControlLoop(controller)
    t = 0.0
    for _ in range(2 * WINDOW):
        t += 0.003
        loop.step(Q0, np.zeros(7), t)
    assert controller.assumed_loop_period_s == pytest.approx(0.003)
    loop.deactivate()
    assert controller.assumed_loop_period_s == 0.001


def test_window_and_every_of_one_are_valid_and_below_one_refused():
    assert AssumedLoopPeriod(0.001, window=1, every=1).assumed_s == 0.001  # nothing added yet
    for window, every in ((0, 1), (1, 0)):
        with pytest.raises(ValueError, match=f"window and every must be >= 1, got {window}, {every}"):
            AssumedLoopPeriod(0.001, window=window, every=every)


def test_the_median_is_taken_every_nth_step_and_add_says_when_it_changed():
    period = AssumedLoopPeriod(0.001, window=3, every=3)
    assert [period.add(0.004) for _ in range(3)] == [False, False, True]
    assert period.assumed_s == 0.004
    assert [period.add(0.004) for _ in range(3)] == [False, False, False]  # recomputed, unchanged
    latest = AssumedLoopPeriod(0.001, window=1, every=3)  # the median of one: the latest step
    assert [latest.add(step) for step in (0.004, 0.004, 0.004, 0.004, 0.008, 0.008)] == \
        [False, False, True, False, False, True]  # the 0.008 of the fifth is seen at the sixth
    assert period.reset() and period.assumed_s == 0.001
    assert not period.reset()
    assert [period.add(0.005) for _ in range(3)] == [False, False, True]  # counting starts over


def test_a_step_at_the_slack_is_the_configured_period_and_zero_or_infinite_steps_are_ignored():
    from energy_aware_controller.control.loop_period import SLACK
    period = AssumedLoopPeriod(0.001, window=2, every=1)
    assert not period.add(0.001 * (1.0 + SLACK))
    assert period.assumed_s == 0.001
    period = AssumedLoopPeriod(0.002, window=2, every=1)
    period.add(0.004)
    period.add(0.004)
    for ignored in (0.0, float("inf")):
        assert not period.add(ignored)
        assert period.assumed_s == 0.004

"""FRI faults: heavy loss, a silence, reordered messages, the robot leaving
COMMANDING_ACTIVE mid-motion — client core ⇄ UDP ⇄ MuJoCo emulator, no ROS.

Every case: nothing crashes, every torque the robot applies stays finite and within
the limits, what happened is counted and reported, and the session recovers.
"""
import socket
import time

import numpy as np
import pytest

from energy_aware_controller.fri.wire import MONITORING_MESSAGE_ID, encode_monitoring
from fri_pair import ROBOT, both_active, short_switch_interval  # noqa: F401  (short_switch_interval: autouse)
from helpers import wait_until

pytestmark = pytest.mark.integration

LIMITS = ROBOT.limits.effort_nm


def run_and_watch(pair, seconds):
    """Play the controller for ``seconds`` while checking the applied torque every cycle."""
    worst = 0.0
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        pair.controller(0.02)
        applied = pair.emulator.commanded_torque_nm()
        assert np.isfinite(applied).all()
        worst = max(worst, float(np.max(np.abs(applied) / LIMITS)))
    assert worst <= 1.0
    return worst


def test_twenty_percent_loss_is_survived_and_reported(pair_factory):
    pair = pair_factory(send_period_ms=2)
    assert pair.controller(10.0, until=lambda: both_active(pair))
    pair.emulator.set_impairments(loss_probability=0.2)
    run_and_watch(pair, 2.0)
    counters = pair.emulator.status.counters
    assert counters.monitoring_dropped + counters.missed_replies > 50
    pair.emulator.set_impairments(loss_probability=0.0)
    assert pair.controller(10.0, until=lambda: both_active(pair)), pair.emulator.status
    assert pair.client.status.counters.internal_errors == 0


def test_a_50_ms_silence_is_survived_and_the_session_recovers(pair_factory):
    pair = pair_factory(send_period_ms=2)
    assert pair.controller(10.0, until=lambda: both_active(pair))
    missed = pair.emulator.status.counters.missed_replies
    dropped = pair.emulator.status.counters.monitoring_dropped
    pair.emulator.set_impairments(loss_probability=1.0)   # nothing gets through for 25 messages (50 ms)
    # polled every 1 ms: the silence ends within about a message of the 25th drop
    wait_until(lambda: pair.emulator.status.counters.monitoring_dropped >= dropped + 25, 5.0,
               "25 dropped monitoring messages", period_s=0.001)
    pair.emulator.set_impairments(loss_probability=0.0)
    run_and_watch(pair, 1.0)
    assert pair.emulator.status.counters.missed_replies - missed >= 25
    assert pair.controller(10.0, until=lambda: both_active(pair)), pair.emulator.status


def test_reordered_old_message_is_not_answered(pair_factory):
    pair = pair_factory(send_period_ms=5)
    assert pair.controller(10.0, until=lambda: both_active(pair))
    emulator = pair.emulator
    old = emulator.schema.monitoring_message()
    old.header.messageIdentifier = MONITORING_MESSAGE_ID
    old.header.sequenceCounter = max(emulator.status.sequence_counter - 5, 1)
    old.header.reflectedSequenceCounter = 0
    old.monitorData.measuredJointPosition.value.extend([0.0] * 7)
    old.connectionInfo.sessionState = emulator.schema.enum_value("FRISessionState", "COMMANDING_ACTIVE")
    old.connectionInfo.quality = emulator.schema.enum_value("FRIConnectionQuality", "EXCELLENT")
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sender.settimeout(0.2)
    try:
        sender.sendto(encode_monitoring(old), ("127.0.0.1", emulator.config.client_port))
        with pytest.raises(socket.timeout):
            sender.recvfrom(2048)  # an answer would carry stale positions
    finally:
        sender.close()
    assert pair.client.status.counters.reordered >= 1
    run_and_watch(pair, 0.5)
    assert both_active(pair)


def test_robot_leaving_commanding_active_mid_motion(pair_factory):
    pair = pair_factory(send_period_ms=2)
    assert pair.controller(10.0, until=lambda: both_active(pair))
    pair.extra_nm = np.array([0, 0, 0, 0, 0, 0, 0.5])  # the arm is moving (A7)
    run_and_watch(pair, 0.3)
    pair.emulator.set_commanding(False)  # the Sunrise application ends the overlay
    assert pair.controller(5.0, until=lambda: pair.client.status.session_state != "COMMANDING_ACTIVE")
    run_and_watch(pair, 0.3)
    np.testing.assert_allclose(pair.emulator.commanded_torque_nm(), 0.0, atol=1e-12)
    assert any("COMMANDING_ACTIVE ->" in text for _, text in pair.events), pair.events
    pair.emulator.set_commanding(True)
    assert pair.controller(10.0, until=lambda: both_active(pair)), pair.emulator.status

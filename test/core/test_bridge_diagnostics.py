"""The fri_bridge node's /diagnostics verdict and values, and its client configuration
from the node's parameters (ROS-free)."""
from dataclasses import fields, replace

import pytest

from energy_aware_controller.config.node_parameters.fri_bridge import FRI_BRIDGE_PARAMETERS
from energy_aware_controller.errors import ConfigError
from energy_aware_controller.fri.client.bridge_diagnostics import (ERROR, OK, WARN, bridge_diagnostics,
                                                                   connection_health)
from energy_aware_controller.fri.client.channel import ProcessCounters
from energy_aware_controller.fri.client.client_config import FriClientConfig
from energy_aware_controller.fri.client.client_status import FriClientCounters, FriClientReport, FriClientStatus
from energy_aware_controller.fri.client.torque_guard import TorqueGuardCounters
from energy_aware_controller.fri.histogram import MicrosecondSummary

pytestmark = pytest.mark.core

TORQUE_LIMITS_NM = (176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0)
COMMANDING = FriClientStatus(session_state="COMMANDING_ACTIVE", quality="EXCELLENT", safety_state="NORMAL_OPERATION",
                             connected=True, command_fresh=True, torque_enabled=True, torque_disabled_reason="")


def defaults() -> dict:
    return {spec.name: spec.default for spec in FRI_BRIDGE_PARAMETERS}


def test_a_commanding_connection_is_ok():
    assert connection_health(COMMANDING) == (OK, "commanding")


# each fault alone, and the level and message it gives
FAULTS = [
    (dict(connected=False), ERROR, "no monitoring messages from the robot"),
    (dict(safety_state="SAFETY_STOP_LEVEL_1"), ERROR, "robot safety state SAFETY_STOP_LEVEL_1"),
    (dict(torque_enabled=False, torque_disabled_reason="gravity check: no controller"), ERROR,
     "zero torque: gravity check: no controller"),
    (dict(session_state="MONITORING_READY"), WARN, "session MONITORING_READY"),
    (dict(command_fresh=False), WARN, "no fresh effort command: zero overlay torque"),
    (dict(quality="FAIR"), WARN, "connection quality FAIR"),
]


@pytest.mark.parametrize("fault, level, message", FAULTS, ids=[m for _, _, m in FAULTS])
def test_each_fault_alone_gives_its_level_and_says_what_it_is(fault, level, message):
    assert connection_health(replace(COMMANDING, **fault)) == (level, message)


def test_the_first_fault_in_the_documented_order_is_the_one_reported():
    """With every later fault present too, the earlier one wins: a disconnected robot is
    reported as such, not as a stale command or a poor connection."""
    for first in range(len(FAULTS)):
        status = COMMANDING
        for fault, _, _ in FAULTS[first:]:
            status = replace(status, **fault)
        _, level, message = FAULTS[first]
        assert connection_health(status) == (level, message), FAULTS[first][2]


def test_an_empty_safety_state_is_normal_operation():
    """FRI versions whose monitoring message carries no safety state leave it empty."""
    assert connection_health(replace(COMMANDING, safety_state="")) == (OK, "commanding")


def test_the_values_hold_every_counter_and_the_report_as_strings():
    counters = FriClientCounters(**{f.name: i + 1 for i, f in enumerate(fields(FriClientCounters))})
    process = ProcessCounters(**{f.name: 100 + i for i, f in enumerate(fields(ProcessCounters))})
    report = FriClientReport(replace(COMMANDING, counters=counters, last_error="bad datagram"),
                             MicrosecondSummary(52.0, 140.0, 310.0, 9000), MicrosecondSummary(11.0, 30.0, 45.0, 9000),
                             MicrosecondSummary(20.0, 80.0, 900.0, 9000),
                             TorqueGuardCounters(clipped=4, rate_limited=2))
    config = FriClientConfig(TORQUE_LIMITS_NM, fri_version="2.7", remove_gravity=False)
    diagnostics = bridge_diagnostics(config, report, "ok: /controller compensate_gravity=True", process, 4242)
    values = diagnostics.values
    assert (diagnostics.level, diagnostics.message) == (OK, "commanding")
    assert all(isinstance(v, str) for v in values.values())
    for f in fields(FriClientCounters):
        assert values[f.name] == str(getattr(counters, f.name)), f.name
    for f in fields(ProcessCounters):
        assert values[f.name] == str(getattr(process, f.name)), f.name
    assert values["fri_version"] == "2.7" and values["remove_gravity"] == "False"
    assert values["gravity_check"].startswith("ok: /controller")
    assert (values["turnaround_p50_us"], values["turnaround_p99_us"], values["turnaround_max_us"],
            values["turnaround_count"]) == ("52.0", "140.0", "310.0", "9000")
    assert (values["turnaround_cpu_p50_us"], values["delivery_p99_us"], values["delivery_max_us"]) == (
        "11.0", "80.0", "900.0")
    assert (values["guard_clipped"], values["guard_rate_limited"]) == ("4", "2")
    assert values["last_error"] == "bad datagram" and values["client_process_pid"] == "4242"
    assert values["session_state"] == "COMMANDING_ACTIVE" and values["connected"] == "True"


def test_the_client_configuration_takes_every_parameter_under_its_own_name():
    values = defaults() | dict(fri_version=2.7, bind_host="127.0.0.1", port=30201, remote_host="172.31.1.147",
                               remote_port=30202, remove_gravity=False, position_source="ipo", command_timeout_s=0.02,
                               max_torque_rate_nm_per_s=3000.0, velocity_filter_cutoff_hz=80.0,
                               connection_timeout_s=0.3, busy_poll=True, realtime_priority=0)
    config = FriClientConfig.from_parameters(values, TORQUE_LIMITS_NM)
    assert config == FriClientConfig(TORQUE_LIMITS_NM, fri_version="2.7", bind_host="127.0.0.1", bind_port=30201,
                                     remote_host="172.31.1.147", remote_port=30202, remove_gravity=False,
                                     position_source="ipo", command_timeout_s=0.02, max_torque_rate_nm_per_s=3000.0,
                                     velocity_cutoff_hz=80.0, connection_timeout_s=0.3, busy_poll=True)


def test_the_defaults_give_a_valid_configuration():
    config = FriClientConfig.from_parameters(defaults(), TORQUE_LIMITS_NM)
    assert config.fri_version == "1.15" and config.bind_port == 30200 and not config.busy_poll


def test_busy_poll_at_real_time_priority_is_refused_naming_both():
    with pytest.raises(ConfigError, match=r"busy_poll:=true .* real-time priority 80.*realtime_priority:=0"):
        FriClientConfig.from_parameters(defaults() | dict(busy_poll=True, realtime_priority=80), TORQUE_LIMITS_NM)


def test_an_unsupported_fri_version_is_refused_naming_the_parameter():
    with pytest.raises(ConfigError, match=r"parameter fri_version: .*1\.9"):
        FriClientConfig.from_parameters(defaults() | dict(fri_version="1.9"), TORQUE_LIMITS_NM)

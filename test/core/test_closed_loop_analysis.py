"""The closed-loop benchmark's matching of commands to states (synthetic logs)."""
import numpy as np
import pytest

from energy_aware_controller.tools.bench.closed_loop import analyse

pytestmark = pytest.mark.core


def test_in_time_and_the_two_kinds_of_miss():
    states = np.arange(1000) * 1e-3  # a state every 1 ms
    commands = list(states[:-1] + 0.4e-3)  # answered after 0.4 ms ...
    commands[10] = states[10] + 1.3e-3  # ... but state 10's answer takes 1.3 ms (a slow round trip)
    states = states.copy()
    states[21] = states[20] + 0.3e-3  # state 21 goes out early: state 20's answer (0.4 ms) comes after it
    commands[21] = states[21] + 0.4e-3
    log = {"states": states.tolist(), "commands": sorted(commands)}
    result = analyse(log, 1e-3)
    assert result["answered_in_time_pct"] == pytest.approx(100.0 * (999 - 2) / 999)
    assert result["missed_round_trip_over_one_period"] == 1
    assert result["missed_within_one_period"] == 1
    assert result["round_trip"]["median_us"] == pytest.approx(400.0, abs=1e-6)
    assert result["publish_interval_p1_us"] <= 1000.0


def test_no_commands_is_zero_not_a_crash():
    assert analyse({"states": [0.0, 0.001, 0.002], "commands": []}, 1e-3)["answered_in_time_pct"] == 0.0


def test_the_median_run_is_reported():
    from energy_aware_controller.tools.bench.closed_loop import _median_run

    runs = [{"real_time_factor": 1.05}, {"real_time_factor": 2.58}, {"real_time_factor": 2.18}]
    assert _median_run(runs, "real_time_factor")["real_time_factor"] == 2.18
    assert _median_run(runs[:2], "real_time_factor")["real_time_factor"] == 1.05  # even: the lower middle

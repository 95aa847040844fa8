"""The sim's command delay and encoder model (no ROS, no MuJoCo)."""
import numpy as np
import pytest

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.sim.command_delay import CommandDelay
from energy_aware_controller.sim.encoder_model import EncoderModel

pytestmark = pytest.mark.core


@pytest.mark.parametrize("delay", [0, 1, 2, 3])
def test_a_command_is_applied_delay_ticks_later(delay):
    fifo = CommandDelay(3, delay)
    commands = [np.full(3, float(k + 1)) for k in range(10)]
    applied = [fifo.push(c) for c in commands]
    for k in range(10):
        expected = commands[max(k - delay, 0)]
        np.testing.assert_array_equal(applied[k], expected)


def test_the_delay_holds_a_copy_not_the_callers_array():
    fifo = CommandDelay(2, 1)
    command = np.array([1.0, 2.0])
    fifo.push(command)
    command[:] = 99.0
    np.testing.assert_array_equal(fifo.push(np.zeros(2)), [1.0, 2.0])


@pytest.mark.parametrize("bad", [-1, 1.5, 11, True])
def test_a_bad_delay_is_refused_by_name(bad):
    with pytest.raises(ConfigError, match="command delay"):
        CommandDelay(7, bad)


def test_the_encoder_quantises_to_its_resolution_and_differences_the_positions():
    encoder = EncoderModel(1e-4, 1e-3)
    q0, v0 = encoder.measure([0.12345678, -0.5])
    np.testing.assert_allclose(q0, [0.1235, -0.5], atol=1e-12)
    np.testing.assert_array_equal(v0, [0.0, 0.0])
    q1, v1 = encoder.measure([0.12372, -0.50004])  # rounds to 0.1237 and -0.5
    np.testing.assert_allclose(q1, [0.1237, -0.5], atol=1e-12)
    np.testing.assert_allclose(v1, [(0.1237 - 0.1235) / 1e-3, 0.0], atol=1e-9)


def test_a_slow_motion_reads_as_counts_per_sample():
    # 0.25 counts per sample: the differenced velocity is 0 three samples in four and
    # one count per period in the fourth; its mean is the true velocity
    encoder = EncoderModel(1e-5, 1e-3)
    true_velocity = 0.25e-5 / 1e-3
    velocities = [encoder.measure([true_velocity * k * 1e-3 + 0.3e-5])[1][0] for k in range(401)]
    assert set(np.round(np.array(velocities[1:]) * 1e-3 / 1e-5, 9)) == {0.0, 1.0}
    assert np.mean(velocities[1:]) == pytest.approx(true_velocity, rel=0.02)


def test_a_resolution_of_zero_keeps_exact_positions():
    encoder = EncoderModel(0.0, 1e-3)
    encoder.measure([0.1])
    q, v = encoder.measure([0.1 + 1e-9])
    assert q[0] == 0.1 + 1e-9
    assert v[0] == pytest.approx(1e-6)


@pytest.mark.parametrize("resolution, period", [(-1e-5, 1e-3), (float("nan"), 1e-3), (1e-5, 0.0)])
def test_bad_encoder_settings_are_refused(resolution, period):
    with pytest.raises(ConfigError, match="encoder"):
        EncoderModel(resolution, period)

"""The sim node's policies without ROS or MuJoCo: the command timeout and its brakes,
the real-time pacer's deadlines and steps, and the diagnostics levels."""
import pytest

from energy_aware_controller.sim.command_timeout import ENGAGE, RELEASE, WAITING_FOR_FIRST_COMMAND, CommandTimeout
from energy_aware_controller.sim.realtime_pacer import MAX_LAG_S, RealtimePacer
from energy_aware_controller.sim.sim_diagnostics import ERROR, OK, WARN, SimDiagnostics, SimSnapshot

pytestmark = pytest.mark.core


# ------------------------------------------------------------------ command timeout
class Plant:
    """Steps and publishes like the node: one state per step (publish_every_n_steps 1)."""

    def __init__(self, timeout_s=0.05, dt=0.001, n=1):
        self.policy = CommandTimeout(timeout_s, dt, n)
        self.n = n
        self.step_count = self.published_step = 0
        self.braked = True
        self.actions = []

    def step(self, count=1):
        for _ in range(count):
            action = self.policy.before_step(self.braked, self.step_count, self.published_step)
            if action == ENGAGE:
                self.braked = True
            elif action == RELEASE:
                self.braked = False
                self.policy.released()
            if action:
                self.actions.append((self.step_count, action))
            self.step_count += 1

    def publish(self):
        self.policy.state_published(self.step_count, self.published_step)
        self.published_step = self.step_count


def test_braked_until_the_first_command_then_released():
    plant = Plant()
    assert plant.policy.reason == WAITING_FOR_FIRST_COMMAND and not plant.policy.timed_out
    plant.step(3)
    assert plant.braked and plant.actions == []
    plant.policy.command_received(plant.step_count)
    plant.step()
    assert not plant.braked and plant.actions == [(3, RELEASE)] and plant.policy.reason == ""
    assert plant.policy.command_age_s(plant.step_count, 1_000_000) == pytest.approx(0.001)


def test_unanswered_states_for_the_timeout_engage_the_brakes_and_a_command_releases_them():
    plant = Plant()
    plant.policy.command_received(0)
    plant.step()
    plant.publish()  # the first state since the command: its time starts now
    for _ in range(50):  # 50 unanswered states of one step each show 0.05 s
        plant.step()
        assert not plant.braked
        plant.publish()
    plant.step()
    assert plant.braked and plant.actions[-1] == (51, ENGAGE)
    assert plant.policy.timed_out and plant.policy.reason == "no effort command for 0.05 s (command timeout)"
    plant.publish()
    plant.policy.command_received(plant.step_count)
    plant.step()
    assert not plant.braked and plant.actions[-1] == (52, RELEASE)


def test_steps_taken_at_once_count_as_one_period_of_an_unanswered_state():
    """A sim held up takes many steps at once: they count as one period, no brakes."""
    plant = Plant()
    plant.policy.command_received(0)
    plant.step()
    plant.publish()
    plant.step(80)
    plant.publish()
    assert not plant.braked and plant.policy.unanswered_steps == 1
    plant.step(80)
    assert not plant.braked


def test_a_command_after_the_last_state_keeps_the_brakes_off_however_long_the_steps():
    plant = Plant(n=2)
    plant.policy.command_received(0)
    plant.step(200)  # no state published since the command: nothing unanswered
    assert not plant.braked and plant.policy.unanswered_steps is None


# ------------------------------------------------------------------ real-time pacer
class FakeClock:
    """A steady clock the test sets; ``advance_s`` per reading (so a busy-wait ends)."""

    def __init__(self, now=100.0, advance_s=0.0):
        self.now = now
        self.advance_s = advance_s

    def __call__(self):
        self.now += self.advance_s
        return self.now


def test_a_late_state_does_not_make_the_next_one_early():
    """The next state is due on the grid of periods, but never sooner than 0.9 periods
    after the last publish; the lag is made up a tenth of a period per state."""
    clock = FakeClock()
    pacer = RealtimePacer(0.001, 1, clock)
    period = pacer.steps_per_publish * pacer.timestep_s
    pacer.wall_start, pacer.steps_at_wall_start = 100.0, 0
    pacer.published(10, 100.0 + 10 * period)            # on time: the grid
    assert pacer.next_deadline() == pytest.approx(100.0 + 11 * period)
    pacer.published(10, 100.0 + 10.3 * period)          # 0.3 periods late
    assert pacer.next_deadline() == pytest.approx(100.0 + 11.2 * period)
    pacer.published(10, 100.0 + 9.95 * period)          # a little early: the grid
    assert pacer.next_deadline() == pytest.approx(100.0 + 11 * period)


def test_a_deadline_takes_one_period_on_time_and_catches_up_with_one_state():
    clock = FakeClock()
    pacer = RealtimePacer(0.001, 1, clock)
    clock.now = pacer.wall_start + 0.0012           # on time (a little late): one step
    plan = pacer.plan(0)
    assert (plan.target_step, plan.dropped_states, plan.lag_s) == (1, 0, None)
    pacer.published(1, clock.now)
    clock.now = pacer.wall_start + 0.0019           # 0.3 step early: still one step
    assert pacer.plan(1).target_step == 2
    pacer.published(2, clock.now)
    clock.now = pacer.wall_start + 0.0429           # 40 steps late: all at once, one state
    plan = pacer.plan(2)
    assert plan.target_step == 42 and plan.dropped_states == 39
    pacer.published(42, clock.now)
    # a step taken ahead (on a command) counts: the deadline only publishes it
    assert pacer.plan(43).target_step == 43


def test_states_go_out_every_n_steps():
    clock = FakeClock()
    pacer = RealtimePacer(0.001, 4, clock)
    clock.now = pacer.wall_start + 0.0061           # 6 steps overdue: the next multiple of 4 is 8
    plan = pacer.plan(0)
    assert plan.target_step == 8 and plan.dropped_states == 1


def test_too_far_behind_the_pacer_gives_up_and_starts_its_grid_again():
    clock = FakeClock()
    pacer = RealtimePacer(0.001, 1, clock)
    clock.now = pacer.wall_start + MAX_LAG_S + 0.0205
    plan = pacer.plan(0)
    assert plan.lag_s == pytest.approx(0.120) and plan.target_step == 1 and plan.dropped_states == 0
    assert pacer.wall_start == clock.now and pacer.steps_at_wall_start == 0


def test_the_wait_ends_early_by_what_it_learnt_and_the_rest_is_waited_out():
    clock = FakeClock(0.0, advance_s=1e-7)
    pacer = RealtimePacer(0.001, 1, clock)
    pacer.published(0, 0.0)
    waits, deadlines = [], []

    def wait(timeout):  # every wait returns 200 us late
        waits.append(timeout)
        clock.now += timeout + 200e-6

    def on_deadline():
        deadlines.append(clock.now)
        pacer.published(pacer.published_step + 1, clock.now)
        clock.now += 1e-6

    pacer.run(wait, 0.05, on_deadline, lambda: len(deadlines) >= 20)
    assert len(deadlines) == 20
    assert 150e-6 < pacer.wake_early_s <= 200e-6       # learnt the lateness
    assert waits[0] == pytest.approx(0.001 - 100e-6, abs=1e-6)


def test_the_pacer_stops_when_asked_and_at_the_end_of_its_slice():
    clock = FakeClock(0.0)
    pacer = RealtimePacer(0.001, 1, clock)

    def wait(timeout):
        clock.now += timeout

    pacer.run(wait, 0.0005, lambda: None, lambda: False)   # returns at its end, no deadline reached
    assert clock.now == pytest.approx(0.0005)
    pacer.run(wait, 10.0, lambda: None, lambda: True)      # stopping: returns at once
    assert clock.now == pytest.approx(0.0005)


# ------------------------------------------------------------------ diagnostics
def snapshot(**changes):
    values = dict(clock_mode="lockstep", sim_time_s=1.5, braked=False, brake_reason="", brake_timed_out=False,
                  command_age_s=0.001, paused=False, pending_inputs=0, late_inputs=0, max_input_lateness_s=0.0,
                  external_wrench_bodies=(), external_joint_torques_nm=[0.0] * 7)
    values.update(changes)
    return SimSnapshot(**values)


def test_running_is_ok_and_reports_the_values():
    clock = FakeClock(10.0)
    diagnostics = SimDiagnostics(clock)
    clock.now = 11.0
    level, message, values = diagnostics.report(snapshot(sim_time_s=0.5))
    assert (level, message) == (OK, "running")
    assert values["real_time_factor"] == "0.500" and values["sim_time_s"] == "0.500000"
    assert values["command_age_s"] == "0.0010" and values["braked"] == "False"
    clock.now = 12.0   # the next period counts from the last report
    assert diagnostics.report(snapshot(sim_time_s=2.5))[2]["real_time_factor"] == "2.000"


def test_waiting_for_the_first_command_is_a_warning_a_timeout_an_error():
    diagnostics = SimDiagnostics(FakeClock())
    level, message, values = diagnostics.report(snapshot(braked=True, brake_reason="waiting for the first command",
                                                         command_age_s=None))
    assert level == WARN and message == "braked: waiting for the first command" and values["command_age_s"] == "never"
    level, message, _ = diagnostics.report(snapshot(braked=True, brake_reason="no effort command",
                                                    brake_timed_out=True))
    assert level == ERROR and message == "braked: no effort command"


@pytest.mark.parametrize("field, count, text", [
    ("clamped_steps", 3, "clamped 3 steps on ['A1']"), ("refused", 2, "refused 2 commands (non-finite value)"),
    ("lockstep_timeouts", 1, "1 lockstep timeouts"), ("realtime_overruns", 1, "fell behind real time"),
    ("dropped_states", 5, "dropped 5 states catching up with real time")])
def test_each_problem_is_a_warning_with_its_count(field, count, text):
    diagnostics = SimDiagnostics(FakeClock())
    setattr(diagnostics.stats, field, count)
    diagnostics.stats.clamped_joints.add("A1")
    diagnostics.stats.last_refusal = "non-finite value"
    level, message, _ = diagnostics.report(snapshot())
    assert level == WARN and message == text
    assert diagnostics.report(snapshot())[:2] == (OK, "running")   # counts are per period


def test_a_command_timeout_in_the_period_is_an_error_even_once_released():
    diagnostics = SimDiagnostics(FakeClock())
    diagnostics.stats.command_timeouts = 1
    level, _, values = diagnostics.report(snapshot())
    assert level == ERROR and values["command_timeouts"] == "1"

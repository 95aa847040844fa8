"""The sim node's session without ROS, on the MuJoCo plant of the repo URDF: which
commands it takes (length, finite, lockstep's stale and extra answers), the brakes'
command timeout, the lockstep wait (timeout, republish, paused and resume), real-time
deadlines, what a state carries; and the external inputs it checks and queues."""
import numpy as np
import pytest

from energy_aware_controller.errors import InputError
from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD
from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.sim.external_inputs import ExternalInputs
from energy_aware_controller.sim.plant_session import (EXTRA_ANSWER, PUBLISH, PUBLISH_AGAIN, STALE_ANSWER,
                                                       PlantSession, Refusal, SessionEvents)
from energy_aware_controller.sim.simulation import Simulation

pytestmark = pytest.mark.integration

DT_S = 0.001
DT_NS = 1_000_000
ZERO = np.zeros(7)


class Recorder(SessionEvents):
    """The events as (name, arguments) in order."""

    def __init__(self):
        self.events = []

    def brakes_engaged(self, reason):
        self.events.append(("brakes_engaged", (reason,)))

    def brakes_released(self, reason):
        self.events.append(("brakes_released", (reason,)))

    def clamped(self, joints, commanded_nm, applied_nm):
        self.events.append(("clamped", (joints, commanded_nm.copy(), applied_nm.copy())))

    def lockstep_timeout(self, sim_time_s):
        self.events.append(("lockstep_timeout", (sim_time_s,)))

    def realtime_lag(self, lag_s):
        self.events.append(("realtime_lag", (lag_s,)))

    def states_dropped(self, count):
        self.events.append(("states_dropped", (count,)))

    def names(self):
        return [name for name, _ in self.events]


class FakeClock:
    def __init__(self):
        self.now_s = 100.0

    def __call__(self):
        return self.now_s


@pytest.fixture(scope="module")
def urdf():
    return iiwa7_urdf_path()


def make_session(urdf, lockstep=True, steps_per_publish=1, command_timeout_s=0.05, encoder_resolution_rad=0.0,
                 paused=False, clock_period_s=0.01):
    sim = Simulation.from_urdf(urdf)
    sim.reset(IIWA7_START_POSE_RAD)
    sim.engage_brake()
    events, clock = Recorder(), FakeClock()
    session = PlantSession(sim, lockstep=lockstep, timestep_s=DT_S, steps_per_publish=steps_per_publish,
                           command_delay_steps=0, command_timeout_s=command_timeout_s, lockstep_timeout_s=1.5,
                           clock_period_s=clock_period_s, encoder_resolution_rad=encoder_resolution_rad,
                           paused=paused, events=events, clock=clock)
    session.pacer.clock = clock
    session.state_out(False)  # the first state, as the node publishes it when it starts
    session.state_sent()
    return session, events, clock


def answer(session, command=ZERO, stamped=True):
    """A lockstep answer to the state last published; the state it makes is published."""
    outcome = session.take_command(np.array(command, dtype=float),
                                   session.published_step * DT_NS if stamped else None)
    if outcome is None and session.step_on_command() is PUBLISH:
        session.state_out(False)
        session.state_sent()
    return outcome


# ------------------------------------------------------------------ commands
def test_a_command_of_the_wrong_length_or_not_finite_is_refused_with_its_reason(urdf):
    session, _, _ = make_session(urdf)
    refusal = session.take_command(np.zeros(3), None)
    assert refusal == Refusal("command-length", "wrong length 3",
                              "3 values, expected 7 (joints ['A1', 'A2', 'A3', 'A4', 'A5', 'A6', 'A7'])")
    bad = np.zeros(7)
    bad[2] = np.nan
    refusal = session.take_command(bad, None)
    assert refusal == Refusal("command-finite", "non-finite value",
                              "non-finite value in [0.0, 0.0, nan, 0.0, 0.0, 0.0, 0.0]")
    assert not session.answered and session.brakes.command_step is None and not session.command_nm.any()
    assert session.step_count == 0 and session.sim.braked


def test_lockstep_takes_the_first_answer_to_the_state_last_published_only(urdf):
    session, events, _ = make_session(urdf)
    assert answer(session, [1.0] * 7) is None
    assert session.step_count == 1 and session.published_step == 1 and not session.answered
    assert events.names() == ["brakes_released"] and not session.sim.braked
    # an answer to the state before (late, or repeated) is stale: not taken, no step
    assert session.take_command(np.full(7, 2.0), 0) is STALE_ANSWER
    assert session.step_count == 1 and session.command_nm[0] == 1.0 and not session.answered
    # the first answer to the state counts, a second one (stamped or not) is extra
    session.set_paused(True)  # holds the step: the answer is kept, not stepped
    assert session.take_command(np.full(7, 3.0), DT_NS) is None
    assert session.step_on_command() is None and session.answered
    assert session.take_command(np.full(7, 4.0), DT_NS) is EXTRA_ANSWER
    assert session.take_command(np.full(7, 5.0), None) is EXTRA_ANSWER
    assert session.command_nm[0] == 3.0 and session.step_count == 1


def test_lockstep_steps_publish_every_n_steps_per_answer(urdf):
    session, _, _ = make_session(urdf, steps_per_publish=4)
    answer(session)
    answer(session)
    assert session.step_count == 8 and session.published_step == 8


def test_realtime_a_command_steps_ahead_once_and_the_deadline_publishes(urdf):
    session, events, clock = make_session(urdf, lockstep=False)
    assert session.take_command(np.zeros(7), 12345) is None  # stamps are not checked in real time
    assert session.step_on_command() is None and session.step_count == 1 and session.published_step == 0
    assert session.take_command(np.zeros(7), None) is None
    assert session.step_on_command() is None and session.step_count == 1  # ahead already
    session.pacer.wall_start = clock.now_s - 1.2 * DT_S
    assert session.realtime_deadline() is PUBLISH and session.step_count == 1
    session.state_out(False)
    # 40 steps late: all at once, one state, the others counted as dropped
    session.pacer.wall_start = clock.now_s - 41.5 * DT_S
    assert session.realtime_deadline() is PUBLISH and session.step_count == 41
    assert events.events[-1] == ("states_dropped", (39,))
    session.state_out(False)
    # more than MAX_LAG_S behind: the pacer starts again from now
    session.pacer.wall_start = clock.now_s - 1.0
    assert session.realtime_deadline() is PUBLISH and session.step_count == 42
    assert events.events[-1][0] == "realtime_lag" and events.events[-1][1][0] == pytest.approx(0.959, abs=0.0015)


# ------------------------------------------------------------------ brakes
def test_the_brakes_engage_after_the_command_timeout_and_a_command_releases_them(urdf):
    session, events, clock = make_session(urdf, lockstep=False)
    assert session.sim.braked and session.brakes.reason == "waiting for the first command"

    def deadline():
        session.pacer.wall_start = clock.now_s - (session.step_count + 1.5) * DT_S
        if session.realtime_deadline() is PUBLISH:
            session.state_out(False)
    deadline()
    assert session.sim.braked and events.events == []  # no command yet: still waiting for the first
    session.take_command(np.zeros(7), None)
    session.step_on_command()
    assert not session.sim.braked and events.events == [("brakes_released", ("waiting for the first command",))]
    for _ in range(51):  # the first state since the command, then 50 unanswered ones of 1 step each
        deadline()
    assert not session.sim.braked
    deadline()
    assert session.sim.braked
    assert events.events[-1] == ("brakes_engaged", ("no effort command for 0.05 s (command timeout)",))
    session.take_command(np.zeros(7), None)
    session.step_on_command()
    assert not session.sim.braked
    assert events.events[-1] == ("brakes_released", ("no effort command for 0.05 s (command timeout)",))
    assert session.brakes.reason == ""


def test_a_command_beyond_the_torque_limits_is_reported_clamped_unless_braked(urdf):
    session, events, _ = make_session(urdf)
    command = np.zeros(7)
    command[0] = 500.0
    session.command_nm = command  # no command taken yet: the brakes hold, nothing is reported
    session.step()
    assert session.sim.braked and events.events == []
    answer(session, command)
    assert events.names() == ["brakes_released", "clamped"]
    joints, commanded, applied = events.events[-1][1]
    assert joints == ["A1"] and commanded[0] == 500.0 and 0.0 < applied[0] < 500.0


# ------------------------------------------------------------------ the lockstep wait
def test_no_answer_within_the_lockstep_timeout_republishes_the_state(urdf):
    session, events, clock = make_session(urdf)
    answer(session)
    clock.now_s += 1.0
    assert session.lockstep_check() is None
    clock.now_s += 0.6
    assert session.lockstep_check() is PUBLISH_AGAIN
    assert events.events[-1] == ("lockstep_timeout", (pytest.approx(0.001),))
    session.state_sent()  # the same state again: the wait starts over
    assert session.lockstep_check() is None and session.step_count == 1 and session.published_step == 1
    assert answer(session) is None and session.step_count == 2  # its answer still counts


def test_paused_holds_sim_time_and_the_resume_steps_the_answer_that_came(urdf):
    session, events, clock = make_session(urdf)
    answer(session)
    assert session.set_paused(True) is None and session.paused
    assert answer(session) is None  # taken, but held
    assert session.answered and session.step_count == 1
    clock.now_s += 2.0
    assert session.lockstep_check() is PUBLISH_AGAIN  # republished for late joiners ...
    assert "lockstep_timeout" not in events.names()  # ... without counting a timeout
    assert session.set_paused(False) is None and session.resume_due
    assert session.lockstep_check() is PUBLISH and session.step_count == 2 and not session.resume_due
    session.state_out(False)
    # unpaused without an answer waiting: nothing to resume
    assert session.set_paused(True) is None and session.set_paused(False) is None and not session.resume_due


def test_paused_must_be_a_bool_and_works_in_lockstep_only(urdf):
    session, _, _ = make_session(urdf)
    assert session.set_paused(1) == "paused must be true or false, got 1"
    assert not session.paused
    realtime, _, _ = make_session(urdf, lockstep=False)
    assert realtime.set_paused(True) == "paused works in clock_mode lockstep only"
    assert realtime.set_paused(False) is None and not realtime.paused


# ------------------------------------------------------------------ states
def test_a_state_carries_the_encoders_measurement_and_clock_goes_once_per_period(urdf):
    session, _, _ = make_session(urdf, encoder_resolution_rad=0.01, clock_period_s=0.003)
    withs = []
    for _ in range(7):
        session.take_command(np.zeros(7), session.published_step * DT_NS)
        session.step_ahead()
        position, velocity, with_clock = session.state_out(True)
        session.state_sent()
        withs.append(with_clock)
        np.testing.assert_allclose(position / 0.01, np.round(position / 0.01), atol=1e-9)
        assert velocity.shape == (7,)
    assert withs == [True, False, True, False, False, True, False]  # from steps 1, 3, 6
    assert session.state_out(False)[2] is False


def test_the_snapshot_shows_the_session(urdf):
    session, _, _ = make_session(urdf, paused=True)
    snapshot = session.snapshot()
    assert snapshot.clock_mode == "lockstep" and snapshot.paused and snapshot.braked
    assert snapshot.command_age_s is None and snapshot.pending_inputs == 0


# ------------------------------------------------------------------ external inputs
def test_wrenches_are_checked_and_queued_for_their_stamps(urdf):
    session, _, _ = make_session(urdf)
    inputs = ExternalInputs(session.plant)
    with pytest.raises(InputError, match="header.frame_id is empty"):
        inputs.push_wrench("", (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0)
    with pytest.raises(InputError, match="body 'world' is the world and cannot be pushed"):
        inputs.push_wrench("world", (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0)
    with pytest.raises(InputError, match="unknown body 'no_such_link'"):
        inputs.push_wrench("no_such_link", (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0)
    with pytest.raises(InputError, match=r"force \(nan, 0.0, 0.0\) and torque .* on 'link_7' must be finite"):
        inputs.push_wrench("link_7", (float("nan"), 0.0, 0.0), (0.0, 0.0, 0.0), 0)
    assert len(session.plant.inputs) == 0
    inputs.push_wrench("link_7", (5.0, 0.0, 0.0), (0.0, 0.0, 0.0), 3 * DT_NS)
    for _ in range(3):
        answer(session)
    assert session.sim.external_wrench_bodies == ()
    answer(session)  # the step that starts at 3 ms applies it
    assert session.sim.external_wrench_bodies == ("link_7",)


def test_joint_torques_are_checked_and_queued(urdf):
    session, _, _ = make_session(urdf)
    inputs = ExternalInputs(session.plant)
    with pytest.raises(InputError, match=r"must have 7 values, got 2: \[1.0, 2.0\]"):
        inputs.checked_joint_torques([1.0, 2.0])
    with pytest.raises(InputError, match="must be finite"):
        inputs.checked_joint_torques([1.0] * 6 + [float("inf")])
    inputs.push_joint_torques(inputs.checked_joint_torques([0.5] * 7), 0)
    answer(session)
    np.testing.assert_allclose(session.sim.external_joint_torques_nm, 0.5)


def test_a_full_input_queue_refuses_the_input(urdf):
    session, _, _ = make_session(urdf)
    inputs = ExternalInputs(session.plant)
    session.plant.inputs.max_pending = 2
    inputs.push_joint_torques(np.zeros(7), 10 * DT_NS)
    inputs.push_wrench("link_7", (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 10 * DT_NS)
    with pytest.raises(InputError, match=r"2 inputs already wait for their stamps \(stamped far ahead\?\)"):
        inputs.push_wrench("link_7", (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 10 * DT_NS)
    assert len(session.plant.inputs) == 2

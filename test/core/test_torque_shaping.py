"""Torque shaping order: task part → rate limit → + constraint fields (never delayed) → saturation."""
import numpy as np
import pytest

from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.model.pose import Pose
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

Q_CLEAR = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])   # every point far from every wall
Q_IN_C1 = np.array([0.2, 0.6, -0.1, -1.5, 0.2, 0.9, 0.1])   # links 6, 7, flange behind C1


def loop(**overrides):
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={"stiffness_ramp_s": 0.0,
                                                                             "motion_torque_rise_nm_per_s": 0.0,
                                                                             **overrides}, urdf_path=IIWA_URDF)
    return ControlLoop(controller), controller


def fields_of(step):
    tick = step.tick
    return tick.joint_limit_torque_nm + tick.field_damping_torque_nm - tick.wall_torque_nm


def test_task_torque_changes_at_most_rate_times_dt():
    control, controller = loop()
    control.step(Q_CLEAR, np.zeros(7), 0.0)
    ee = controller.ee_pose(Q_CLEAR)
    control.set_goal(Pose(ee.position_m + [0.0, 0.3, 0.0], ee.rotation))
    before = control.step(Q_CLEAR, np.zeros(7), 0.001)
    after = control.step(Q_CLEAR, np.zeros(7), 0.002)
    assert before.rate_limited_joints.any()
    assert np.abs(after.torque_nm - before.torque_nm).max() <= 1000.0 * 0.001 + 1e-9
    assert not before.tick.wall_contacts


def test_wall_and_joint_limit_fields_are_never_delayed():
    control, controller = loop(torque_limits_nm=[1e4] * 7)  # no saturation: see the shaping alone
    first = control.step(Q_CLEAR, np.zeros(7), 0.0)
    # the state jumps into C1's field: the field torque arrives in full on this very tick
    second = control.step(Q_IN_C1, np.zeros(7), 0.001)
    assert second.tick.wall_contacts and not first.tick.wall_contacts
    fields = fields_of(second)
    assert np.abs(fields).max() > 10.0
    first_task = first.torque_nm - fields_of(first)
    wanted_task = second.tick.torque_unsaturated_nm - fields  # this tick's task part, unlimited
    assert np.abs(wanted_task - first_task).max() > 1000.0 * 0.001  # the rate limit binds on some joint
    # the command: the task part moved towards the wanted one by at most rate · dt, plus the full fields
    expected = first_task + np.clip(wanted_task - first_task, -1000.0 * 0.001, 1000.0 * 0.001) + fields
    np.testing.assert_allclose(second.torque_nm, expected, rtol=1e-12, atol=1e-9)


def test_saturation_comes_last():
    control, controller = loop()
    control.step(Q_CLEAR, np.zeros(7), 0.0)
    step = control.step(Q_IN_C1, np.zeros(7), 0.001)
    assert np.all(np.abs(step.torque_nm) <= controller.torque_limits_nm + 1e-12)


def test_field_damping_reaches_the_command_in_full():
    """Moving inside C1's zone: the loop's command with the field damping (ζ = 0.7) minus
    the one without (ζ = 0) is that tick's field damping, undelayed and with its sign. The
    stability caps off: they share one damping budget, so with them ζ also changes β's cap."""
    overrides = {"torque_limits_nm": [1e4] * 7, "stability_caps": False}
    damped, _ = loop(**overrides)
    paper, _ = loop(**overrides, **{f"walls.{w}.damping_ratio": 0.0 for w in ("C1", "C2", "C3")},
                    **{"joint_limits.damping_ratio": 0.0, "wall_approach.deceleration_m_per_s2": 0.0})
    dq = np.array([0.3, -0.2, 0.1, 0.2, -0.3, 0.4, 0.1])
    steps = []
    for control in (damped, paper):
        control.step(Q_IN_C1, np.zeros(7), 0.0)
        steps.append(control.step(Q_IN_C1, dq, 0.001))
    field_damping = steps[0].tick.field_damping_torque_nm
    assert np.abs(field_damping).max() > 1.0 and not steps[1].tick.field_damping_torque_nm.any()
    np.testing.assert_allclose(steps[0].torque_nm - steps[1].torque_nm, field_damping, rtol=1e-9, atol=1e-9)


def test_a_task_change_of_exactly_the_allowed_step_is_not_rate_limited():
    """shape_torque_into: a joint whose task torque changes by exactly the allowed step
    passes unchanged and is not reported as rate-limited; one beyond it is held to the step."""
    from energy_aware_controller.control.saturation import shape_torque_into

    last_task_nm = np.array([0.25, -0.5])
    unsaturated_nm = np.array([0.75, 0.25])   # changes of 0.5 (the step) and 0.75 N m
    zeros = np.zeros(2)
    command, task, limited, saturated = (np.full(2, np.nan) for _ in range(4))
    shape_torque_into(unsaturated_nm, zeros, zeros, zeros, last_task_nm, 0.5, np.full(2, 10.0),
                      command, task, limited, saturated)
    np.testing.assert_array_equal(task, [0.75, 0.0])
    np.testing.assert_array_equal(command, [0.75, 0.0])
    np.testing.assert_array_equal(limited, [0.0, 1.0])
    np.testing.assert_array_equal(saturated, [0.0, 0.0])

"""The tick's named inputs (control/tick_inputs.py): what a pack_* function writes, its
*_from_packed kernel reads back under the same names."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.model.chain_dynamics import ChainDynamics
from energy_aware_controller.config.controller_config import load_controller_config
from energy_aware_controller.model.forward_kinematics import FramePlacements
from energy_aware_controller.control.loop_stability import stiffness_bound_table
from energy_aware_controller.control.tick_inputs import (
    JointTables, PointTables, TickSettings, chain_tables_from_packed, joint_tables_from_packed, pack_chain,
    pack_joint_rows, pack_point_rows, pack_settings, point_tables_from_packed, settings_from_packed, tick_settings)
from helpers import IIWA_CONFIG, REPO

pytestmark = pytest.mark.core


def test_settings_read_back_by_name_with_the_bound_table_and_gravity():
    config = load_controller_config(IIWA_CONFIG, overrides={"loop_delay_ticks": 2, "energy_limit_j": 1.25})
    settings = tick_settings(config, joint_limit_gain=0.025, joint_limit_saturation_rad=0.02,
                             velocity_limits_enabled=False, base_is_world=True, has_coupling=False)
    distinct = TickSettings(*(float(i) + 0.5 for i in range(len(TickSettings._fields))))
    for given in (settings, distinct):
        unpacked, table, gravity = settings_from_packed(pack_settings(given, 2, [0.0, 0.0, -9.81]))
        assert unpacked._fields == TickSettings._fields
        assert tuple(unpacked) == tuple(float(v) for v in given)
        np.testing.assert_array_equal(table, stiffness_bound_table(2))
        np.testing.assert_array_equal(gravity, [0.0, 0.0, -9.81])
    unpacked, _, _ = settings_from_packed(pack_settings(settings, 2, np.zeros(3)))
    assert unpacked.energy_limit_j == 1.25
    assert unpacked.stability_caps == 1.0 and unpacked.base_is_world == 1.0 and unpacked.has_coupling == 0.0


def test_joint_and_point_tables_read_back_by_name():
    rng = np.random.default_rng(3)
    n, n_used, n_walls = 7, 4, 3
    joints = JointTables(rng.normal(size=(n, n)), rng.normal(size=n), rng.normal(size=(3, n)), rng.normal(size=n),
                         rng.normal(size=n), rng.normal(size=n), rng.normal(size=(n_used, n)))
    for name, given, unpacked in zip(JointTables._fields, joints, joint_tables_from_packed(n, pack_joint_rows(joints))):
        np.testing.assert_array_equal(unpacked, given, err_msg=name)
    points = PointTables(rng.normal(size=(n_used, 3)), rng.uniform(size=n_used),
                         (rng.uniform(size=(n_used, n_walls)) > 0.5).astype(float), np.array([0, 2, 3, 5]), 6)
    unpacked = point_tables_from_packed(pack_point_rows(points), n_walls, 6)
    for name, given, value in zip(PointTables._fields, points, unpacked):
        np.testing.assert_array_equal(value, given, err_msg=name)
    assert unpacked.indices.dtype == np.int64


def test_chain_tables_read_back_by_name():
    model = pin.buildModelFromUrdf(str(REPO / "urdf" / "iiwa7.urdf"))
    model.armature[:] = np.linspace(0.001, 0.007, model.nv)
    frames = [model.getFrameId("link_ee"), model.getFrameId("link_0"), model.getFrameId("link_4")]
    placements = FramePlacements(model, frames)
    chain = ChainDynamics(model, placements)
    unpacked = chain_tables_from_packed(model.nv, *pack_chain(placements, chain), chain.gravity_world)
    for name, given in (("parents", placements.parents), ("kinds", placements.kinds), ("q_index", placements.q_index),
                        ("axes", placements.axes), ("joint_placements", placements.joint_placements),
                        ("bodies", chain.bodies), ("armature", chain.armature),
                        ("gravity_world_m_per_s2", chain.gravity_world), ("frame_joints", placements.frame_joints),
                        ("frame_placements_in_joint", placements.frame_placements_in_joint)):
        np.testing.assert_array_equal(getattr(unpacked, name), given, err_msg=name)

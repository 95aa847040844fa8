"""A parameter set on the running controller node (config/parameter_set.py), without ROS."""
import pytest

from energy_aware_controller.config.parameter_set import out_of_range, values_after
from energy_aware_controller.config.node_parameters.controller import NODE_PARAMETERS

pytestmark = pytest.mark.core

DEFAULTS = {spec.name: spec.default for spec in NODE_PARAMETERS}


def test_a_set_changes_core_and_node_values_in_copies_arrays_as_lists():
    core = {"energy_limit_j": 1.0, "walls.names": ["a"]}
    local = dict(DEFAULTS)
    new_core, new_local = values_after(core, local, [("energy_limit_j", 2.0), ("walls.names", ("a", "b")),
                                                     ("watchdog_timeout_s", 0.1), ("unknown", 3)])
    assert new_core == {"energy_limit_j": 2.0, "walls.names": ["a", "b"]}
    assert new_local == {**DEFAULTS, "watchdog_timeout_s": 0.1}
    assert core == {"energy_limit_j": 1.0, "walls.names": ["a"]} and local == DEFAULTS


def test_the_node_defaults_are_in_range():
    assert out_of_range(DEFAULTS, NODE_PARAMETERS) == ""


@pytest.mark.parametrize("name, value", [("watchdog_timeout_s", 20.0), ("watchdog_timeout_s", 0.0005),
                                         ("goal_hold_tolerance_rad", 1.5), ("diagnostics_period_s", 0.001)])
def test_a_node_value_outside_its_range_is_refused_naming_it_and_the_range(name, value):
    spec = next(s for s in NODE_PARAMETERS if s.name == name)
    assert out_of_range({**DEFAULTS, name: value}, NODE_PARAMETERS) == (
        f"{name} = {value} outside [{spec.minimum}, {spec.maximum}]")


@pytest.mark.parametrize("name, value", [("watchdog_timeout_s", 0.001), ("watchdog_timeout_s", 10.0),
                                         ("publish_constraints", False)])
def test_the_range_bounds_are_inside_and_flags_have_none(name, value):
    assert out_of_range({**DEFAULTS, name: value}, NODE_PARAMETERS) == ""

"""Every node's parameters as the ROS 2 tools see them: through the parameter services.

``ros2 param dump`` lists a node's parameters and gets all their values in one request;
when one of them has no value the service answers nothing at all. ``ros2 param set``
sends the narrowest type that parses (``2`` is an integer, ``[]`` an empty bool array);
``-p name:=[]`` at start arrives without a value.
"""
from __future__ import annotations

import pytest
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters

from helpers import IIWA_CONFIG
from energy_aware_controller.processes import running_node
from ros_probe import ros_init

pytestmark = pytest.mark.ros

CALL_TIMEOUT_S = 20.0


@pytest.fixture(scope="module")
def client_node():
    ros_init()
    node = rclpy.create_node("parameter_test_client")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def call(node, service_type, name: str, request):
    client = node.create_client(service_type, name)
    try:
        assert client.wait_for_service(timeout_sec=CALL_TIMEOUT_S), f"{name} not available"
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=CALL_TIMEOUT_S)
        assert future.done(), f"{name}: no reply"
        return future.result()
    finally:
        node.destroy_client(client)


def dump(node, target: str) -> dict[str, ParameterValue]:
    """What ``ros2 param dump`` does: list every name, then get every value at once."""
    names = list(call(node, ListParameters, f"{target}/list_parameters", ListParameters.Request()).result.names)
    values = call(node, GetParameters, f"{target}/get_parameters", GetParameters.Request(names=names)).values
    return dict(zip(names, values)) if len(values) == len(names) else {}


def set_value(node, target: str, name: str, value: ParameterValue):
    request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])
    return call(node, SetParameters, f"{target}/set_parameters", request).results[0]


def get_value(node, target: str, name: str) -> ParameterValue:
    return call(node, GetParameters, f"{target}/get_parameters", GetParameters.Request(names=[name])).values[0]


def empty_bool_array() -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_BOOL_ARRAY, bool_array_value=[])


EMPTY_DEFAULTS = ["torque_limits_nm", "joint_limits.lower_rad", "joint_limits.upper_rad",
                  "locked_joints.names", "locked_joints.positions"]


def test_controller_dump_has_every_value_and_cli_forms_are_taken(client_node):
    args = ["--ros-args", "--params-file", str(IIWA_CONFIG), "-p", "energy_limit_j:=3",
            "-p", "joint_limits.lower_rad:=[]"]
    with running_node("controller", args) as controller:
        assert controller.wait_for_output("waiting for joint_states", 60.0), controller.output()
        values = dump(client_node, "/controller")
        assert values, "get_parameters answered nothing for the listed names"
        unset = [name for name, value in values.items() if value.type == ParameterType.PARAMETER_NOT_SET]
        assert not unset, unset
        for name in EMPTY_DEFAULTS:
            assert values[name].type in (ParameterType.PARAMETER_DOUBLE_ARRAY,
                                         ParameterType.PARAMETER_STRING_ARRAY), name
        assert "walls.C1.corners_m" in values and len(values["walls.C1.corners_m"].double_array_value) == 12
        # -p energy_limit_j:=3 (an integer) is the double 3.0
        assert values["energy_limit_j"].type == ParameterType.PARAMETER_DOUBLE
        assert values["energy_limit_j"].double_value == 3.0
        described = call(client_node, DescribeParameters, "/controller/describe_parameters",
                         DescribeParameters.Request(names=["torque_limits_nm", "energy_limit_j"])).descriptors
        assert [d.type for d in described] == [ParameterType.PARAMETER_DOUBLE_ARRAY, ParameterType.PARAMETER_DOUBLE]

        # ros2 param set /controller energy_limit_j 2
        result = set_value(client_node, "/controller", "energy_limit_j",
                           ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=2))
        assert result.successful, result.reason
        value = get_value(client_node, "/controller", "energy_limit_j")
        assert (value.type, value.double_value) == (ParameterType.PARAMETER_DOUBLE, 2.0)
        # ros2 param set /controller torque_limits_nm "[100, ...]" (integers), then back to "[]"
        limits = [100, 100, 100, 100, 100, 30, 30]
        result = set_value(client_node, "/controller", "torque_limits_nm",
                           ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY, integer_array_value=limits))
        assert result.successful, result.reason
        assert list(get_value(client_node, "/controller", "torque_limits_nm").double_array_value) == limits
        result = set_value(client_node, "/controller", "torque_limits_nm", empty_bool_array())
        assert result.successful, result.reason
        value = get_value(client_node, "/controller", "torque_limits_nm")
        assert (value.type, list(value.double_array_value)) == (ParameterType.PARAMETER_DOUBLE_ARRAY, [])
        # what still means something else is refused naming the expected type
        result = set_value(client_node, "/controller", "energy_limit_j",
                           ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="abc"))
        assert not result.successful and "DOUBLE" in result.reason, result.reason
        assert controller.alive()
        log = controller.output()
    assert "parameters changed: energy_limit_j = 2.0" in log, log
    assert "array(" not in log, log


@pytest.mark.parametrize("override, message", [
    ("energy_limit_j:=abc", "parameter energy_limit_j must be of type double, got 'abc'"),
    ("torque_limits_nm:=[a, b]", "parameter torque_limits_nm must be of type double[]"),
    ("energy_limit_j:=5000", "energy_limit_j out of range"),
])
def test_controller_refuses_a_wrong_start_value_naming_it(override, message):
    with running_node("controller", ["--ros-args", "-p", override]) as controller:
        code = controller.popen.wait(timeout=60)
        log = controller.output()
    assert code == 1, log
    assert message in log and "[FATAL]" in log and "Traceback" not in log, log


@pytest.mark.parametrize("node, fqn, override, name, expected", [
    ("sim", "/sim", "lockstep_timeout_s:=1", "lockstep_timeout_s", 1.0),
    ("recorder", "/recorder", "chunk_interval_s:=1", "chunk_interval_s", 1.0),
])
def test_other_nodes_take_an_integer_for_a_float_and_dump_every_value(client_node, tmp_path, node, fqn, override,
                                                                      name, expected):
    args = ["--ros-args", "-p", override]
    if node == "recorder":
        args += ["-p", f"output_path:={tmp_path / 'r.mcap'}"]
    with running_node(node, args) as process:
        values = {}
        deadline_s = 60.0
        assert process.wait_for_output("]: ", deadline_s) and process.alive(), process.output()
        values = dump(client_node, fqn)
        assert values and all(v.type != ParameterType.PARAMETER_NOT_SET for v in values.values()), values
        assert (values[name].type, values[name].double_value) == (ParameterType.PARAMETER_DOUBLE, expected)

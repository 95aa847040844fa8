"""The installed launch files (``share/energy_aware_controller/launch``).

``launch`` is not installable here, so the checks are what can be done without it:
every argument used is declared with a default and a description, every node of this
package is an installed executable and gets only parameters it declares, with values
of their types; the parameter files, the URDF and the RViz config exist and parse;
every other package a file starts is an exec_depend. Then the same file is read by the
package's own launch-file reader and its nodes started end to end.
"""
from __future__ import annotations

import re
import signal
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest
import yaml

from energy_aware_controller.launch_file import launch_arguments, read_launch_file
from energy_aware_controller.processes import executable
from helpers import IIWA_CONFIG, REPO
from energy_aware_controller.processes import Children

LAUNCH_FILES = ("sim.launch.xml", "hardware.launch.xml")


def installed(name: str) -> Path:
    from ament_index_python.packages import get_package_share_directory

    path = Path(get_package_share_directory("energy_aware_controller")) / "launch" / name
    assert path.is_file(), f"{name} not installed under share/energy_aware_controller/launch"
    return path


def declared_parameters(executable_name: str) -> dict[str, object]:
    """Every parameter a node of this package declares: name → default."""
    if executable_name == "controller":
        from energy_aware_controller.config.node_parameters.controller import controller_specs

        defaults = yaml.safe_load(IIWA_CONFIG.read_text())["/**/controller"][
            "ros__parameters"]
        flat = {}

        def walk(prefix, value):
            if isinstance(value, dict):
                for k, v in value.items():
                    walk(f"{prefix}{k}.", v)
            else:
                flat[prefix[:-1]] = value
        walk("", defaults)
        table = {s.name: s.default for s in controller_specs(flat)}
    else:
        from energy_aware_controller.config.node_parameters.readme import node_specs

        table = {s.name: s.default for s in node_specs(executable_name)}
    table["use_sim_time"] = False
    return table


def value_fits(default, text: str, declared_type: str | None) -> bool:
    if declared_type == "str":
        return isinstance(default, str)
    value = yaml.safe_load(text) if text else ""
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, str):
        return isinstance(value, str)
    return isinstance(value, list)


@pytest.mark.integration
@pytest.mark.parametrize("name", LAUNCH_FILES)
def test_arguments_are_declared_with_defaults_and_descriptions(name):
    path = installed(name)
    text = path.read_text()
    arguments = launch_arguments(path)
    used = set(re.findall(r"\$\(var ([A-Za-z0-9_]+)\)", text))
    assert used <= set(arguments), sorted(used - set(arguments))
    for argument in arguments.values():
        assert argument.default is not None and argument.description, argument
    assert {"namespace", "params_file"} <= set(arguments)
    assert path.read_text() == (REPO / "launch" / name).read_text()


@pytest.mark.integration
@pytest.mark.parametrize("name", LAUNCH_FILES)
def test_every_node_parameter_and_file_exists_and_is_valid(name):
    path = installed(name)
    everything_on = {a: "true" for a, arg in launch_arguments(path).items() if arg.default in ("true", "false")}
    nodes = read_launch_file(path, everything_on)
    packages = {n.package for n in nodes}
    manifest = ElementTree.parse(REPO / "package.xml").getroot()
    exec_depends = {e.text for e in manifest.iter("exec_depend")}
    assert packages - {"energy_aware_controller"} <= exec_depends, packages - exec_depends
    for node in nodes:
        if node.package != "energy_aware_controller":
            continue
        assert executable(node.executable).is_file()
        table = declared_parameters(node.executable)
        for parameter, value in node.parameters.items():
            assert parameter in table, f"{name}: {node.executable} declares no parameter {parameter!r}"
            assert value_fits(table[parameter], value, node.parameter_types.get(parameter)), (
                f"{name}: {node.executable}.{parameter} = {value!r} does not fit its default {table[parameter]!r}")
        for parameter_file in node.parameter_files:
            document = yaml.safe_load(Path(parameter_file).read_text())
            assert any(key in (f"/**/{node.name}", node.name, "/**") for key in document), (parameter_file, document)
    others = {n.package: n for n in nodes if n.package != "energy_aware_controller"}
    urdf = others["robot_state_publisher"].parameters["robot_description"]
    assert urdf.lstrip().startswith("<?xml") and "<robot" in urdf and "link_ee" in urdf
    if "rviz2" in others:
        config = Path(others["rviz2"].arguments[others["rviz2"].arguments.index("-d") + 1])
        view = yaml.safe_load(config.read_text())["Visualization Manager"]
        assert view["Global Options"]["Fixed Frame"] == "link_0"
        topics = {d.get("Topic", d.get("Description Topic", {})).get("Value") for d in view["Displays"]}
        assert {"robot_description", "controller/walls", "controller/current_pose", "goal_pose"} <= topics, topics


@pytest.mark.integration
def test_unknown_arguments_and_elements_are_refused_naming_them(tmp_path):
    from energy_aware_controller.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown launch arguments \\['rvis'\\]"):
        read_launch_file(installed("sim.launch.xml"), {"rvis": "false"})
    with pytest.raises(ConfigError, match="if='\\$\\(var rviz\\)' is 'maybe', not true or false"):
        read_launch_file(installed("sim.launch.xml"), {"rviz": "maybe"})
    odd = tmp_path / "odd.launch.xml"
    odd.write_text('<launch><include file="x.launch.xml"/></launch>')
    with pytest.raises(ConfigError, match="<include> is not understood"):
        read_launch_file(odd)


@pytest.mark.ros
def test_sim_launch_file_runs_end_to_end_in_a_namespace(tmp_path):
    """sim.launch.xml with the recorder and trajectory, in a namespace: the nodes start
    with what the file gives them, the trajectory's goals reach the controller, the
    recorder writes the namespaced topics; every node stops cleanly."""
    nodes = read_launch_file(installed("sim.launch.xml"), {
        "namespace": "arm1", "rviz": "false", "robot_state_publisher": "false", "recorder": "true",
        "trajectory": "true", "output_path": str(tmp_path / "run.mcap"),
        # lockstep on sim time: what is checked here is the wiring, not this machine's real time
        "clock_mode": "lockstep", "use_sim_time": "true"})
    assert [n.executable for n in nodes] == ["sim", "controller", "recorder", "trajectory"]
    assert {n.namespace for n in nodes} == {"/arm1"}
    with Children(tmp_path / "logs") as children:
        started = {n.executable: children.start(n.executable, n.ros_arguments()) for n in nodes}
        controller, recorder = started["controller"], started["recorder"]
        assert controller.wait_for_output("goal received", 90.0), controller.output()
        assert recorder.wait_for_output("recording /arm1/controller/energy (", 60.0), recorder.output()
        assert started["sim"].wait_for_output("brakes released", 30.0), started["sim"].output()
        before_stop = {}
        for name in ("trajectory", "recorder", "controller", "sim"):
            before_stop[name] = len(started[name].output())
            started[name].signal_group(signal.SIGINT)
            assert started[name].popen.wait(timeout=30) == 0, started[name].output()
    for name, process in started.items():
        log = process.output()
        # stopping prints no error; while running, the one error a loaded machine may cause
        # is a watchdog stop on a stalled lockstep step, which must be followed by resuming
        stopping = log[before_stop[name]:]
        assert "[ERROR]" not in stopping and "[FATAL]" not in stopping, f"{name} stopping:\n{log}"
        assert "[FATAL]" not in log, f"{name}:\n{log}"
        for line in (text for text in log[:before_stop[name]].splitlines() if "[ERROR]" in text):
            assert name == "controller" and "joint_states stopped" in line, f"{name}:\n{log}"
        if "[ERROR]" in log[:before_stop[name]]:
            assert "resuming: the state clock continued across the gap" in log, f"{name}:\n{log}"
    assert "[arm1.controller]" in controller.output()
    assert (tmp_path / "run.mcap").stat().st_size > 1000

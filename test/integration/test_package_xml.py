"""package.xml declares every run dependency the code imports, by its rosdep key, so
that ``rosdep install --from-paths .`` on a ROS 2 Jazzy install brings them all."""
from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ElementTree

import pytest

from helpers import REPO

pytestmark = pytest.mark.integration

# import name → rosdep key (checked against rosdistro: rosdep/base.yaml, rosdep/python.yaml
# and the packages of jazzy/distribution.yaml)
ROSDEP_KEYS = {
    "numpy": "python3-numpy", "numba": "python3-numba", "yaml": "python3-yaml",
    "google": "python3-protobuf", "matplotlib": "python3-matplotlib", "psutil": "python3-psutil",
    "PIL": "python3-pil", "mujoco": "python3-mujoco-pip", "glfw": "python3-mujoco-pip",  # glfw comes with mujoco
    "mcap": "mcap-ros2-support", "mcap_ros2": "mcap-ros2-support",  # mcap-ros2-support requires mcap
    "pinocchio": "pinocchio",
}
# imports rosdistro has no key for: installed from requirements/base.txt (pip) only
PIP_ONLY = {"dask", "distributed"}  # the safety Monte Carlo's campaigns
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "std_srvs", "sensor_msgs",
                "geometry_msgs", "diagnostic_msgs", "visualization_msgs", "rosgraph_msgs", "ament_index_python"}


def imported_top_level_modules() -> set[str]:
    names = set()
    for path in (REPO / "energy_aware_controller").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"energy_aware_controller", "__future__"}


def test_every_import_has_its_exec_depend():
    manifest = ElementTree.parse(REPO / "package.xml").getroot()
    exec_depends = {e.text for e in manifest.iter("exec_depend")}
    unknown = sorted(imported_top_level_modules() - set(ROSDEP_KEYS) - ROS_PACKAGES - PIP_ONLY)
    assert not unknown, f"imports without a known rosdep key: {unknown} (add them here and to package.xml)"
    needed = {ROSDEP_KEYS.get(name, name) for name in imported_top_level_modules() - PIP_ONLY}
    assert needed <= exec_depends, f"package.xml lacks exec_depend {sorted(needed - exec_depends)}"
    assert "python3-rosbags-pip" in {e.text for e in manifest.iter("test_depend")}

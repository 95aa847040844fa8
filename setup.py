"""ament_python build of energy_aware_controller (colcon build / pip install)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "energy_aware_controller"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.rviz") + glob("config/*.xml")),
        (f"share/{PACKAGE}/config/experiments", glob("config/experiments/*.yaml")),
        (f"share/{PACKAGE}/config/trajectories", glob("config/trajectories/*.yaml")),
        (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.xml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="energy_aware_controller developers",
    maintainer_email="dev@energy-aware-controller.invalid",
    description="Energy-aware impedance control with virtual walls and joint limit avoidance",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"demo = {PACKAGE}.tools.demo:main",
            f"controller = {PACKAGE}.nodes.controller_node:main",
            f"sim = {PACKAGE}.nodes.sim_node:main",
            f"recorder = {PACKAGE}.nodes.recorder_node:main",
            f"trajectory = {PACKAGE}.nodes.trajectory_node:main",
            f"fri_bridge = {PACKAGE}.nodes.fri_bridge_node:main",
            f"fri_robot = {PACKAGE}.nodes.fri_robot_node:main",
            f"experiments = {PACKAGE}.tools.experiments.runner:main",
            f"plot = {PACKAGE}.tools.experiments.plot:main",
        ],
    },
)

"""ROS-free core of the energy-aware controller (numpy + pinocchio only).

Public entry point::

    from energy_aware_controller.control import EnergyAwareController
    controller = EnergyAwareController.from_yaml("config/iiwa7.yaml", urdf_path="urdf/iiwa7.urdf")
    tick = controller.compute(q_rad, dq_rad_per_s, goal_position_m, goal_quaternion_xyzw)
    tick.torque_nm, tick.energy  # command and DESIGN §2.1 quantities
"""
from ..errors import ConfigError, InputError

__all__ = ["ConfigError", "InputError", "EnergyAwareController", "load_controller_config"]


def __getattr__(name):  # lazy: importing the errors must not load pinocchio
    if name == "EnergyAwareController":
        from .controller import EnergyAwareController
        return EnergyAwareController
    if name == "load_controller_config":
        from ..config.controller_config import load_controller_config
        return load_controller_config
    raise AttributeError(name)

"""Every node's parameters as ROS-free schemas (:class:`~energy_aware_controller.config.parameter_spec.ParameterSpec`).

One module per node: ``controller`` (the core's settings of ``config/controller_config.py`` plus the
node's own), ``sim``, ``fri_bridge``, ``fri_robot``, ``recorder``, ``trajectory``. The
nodes declare them through ``nodes/parameters.py``; ``readme`` prints the README's
tables from them. Nothing here imports rclpy.
"""

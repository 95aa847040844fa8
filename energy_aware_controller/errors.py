"""The project's own exceptions; messages always name the offending value."""


class ConfigError(ValueError):
    """A configuration value (YAML file, ROS parameter, model) is invalid."""


class InputError(ValueError):
    """A runtime input (joint state, goal pose, command) is invalid."""

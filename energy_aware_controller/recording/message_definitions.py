"""Complete ``ros2msg`` message definitions, as ros2 bag and Foxglove store them in MCAP schemas.

The text is the type's own ``.msg`` file, then for every type it depends on (recursively,
each once) a line of 80 ``=``, a line ``MSG: pkg/Name`` and that type's ``.msg`` text
(rosbag2 ``docs/message_definition_encoding.md``). The ``.msg`` files are the installed
ones, found through the ament index (``share/<pkg>/msg/<Name>.msg``).
"""
from __future__ import annotations

import re
from pathlib import Path

from energy_aware_controller.core.errors import ConfigError

DELIMITER = "=" * 80

PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})

# first token of a field line, without array ("[]", "[3]", "[<=3]") or bound ("<=10") suffix
_FIELD_TYPE = re.compile(r"^\s*([A-Za-z][A-Za-z0-9_/]*)")


def split_type_name(type_name: str) -> tuple[str, str]:
    """``"sensor_msgs/msg/JointState"`` or ``"sensor_msgs/JointState"`` → ``("sensor_msgs", "JointState")``.

    Raises:
        ConfigError: the name is neither form, or is not a message (``/srv/``, ``/action/``).
    """
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ConfigError(f"not a ROS 2 message type name: {type_name!r} (expected pkg/msg/Name)")


def msg_file(package: str, name: str) -> Path:
    """The installed ``.msg`` file of ``package/name``.

    Raises:
        ConfigError: the package is not in the ament index or has no such message.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        share = Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise ConfigError(f"message package {package!r} is not installed (ament index)") from None
    path = share / "msg" / f"{name}.msg"
    if not path.is_file():
        raise ConfigError(f"no message definition for {package}/{name}: {path} does not exist")
    return path


def field_types(msg_text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text as ``pkg/Name``, in order of first use."""
    found: list[str] = []
    for line in msg_text.splitlines():
        line = line.split("#", 1)[0]
        match = _FIELD_TYPE.match(line)
        if not match or len(line.split()) < 2:
            continue
        base = match.group(1)
        if base in PRIMITIVE_TYPES:
            continue
        full = base if "/" in base else f"{package}/{base}"
        if full not in found:
            found.append(full)
    return found


def message_definition(type_name: str) -> str:
    """The complete ``ros2msg`` definition text of ``type_name`` (e.g. ``sensor_msgs/msg/JointState``).

    Raises:
        ConfigError: the type or one of its dependencies has no installed ``.msg`` file.
    """
    package, name = split_type_name(type_name)
    root_text = msg_file(package, name).read_text()
    sections = [root_text]
    seen = {f"{package}/{name}"}

    def append_dependencies(text: str, context_package: str) -> None:
        for dependency in field_types(text, context_package):
            if dependency in seen:
                continue
            seen.add(dependency)
            dep_package, dep_name = split_type_name(dependency)
            dep_text = msg_file(dep_package, dep_name).read_text()
            sections.append(f"{DELIMITER}\nMSG: {dependency}\n{dep_text}")
            append_dependencies(dep_text, dep_package)

    append_dependencies(root_text, package)
    return "\n".join(sections)

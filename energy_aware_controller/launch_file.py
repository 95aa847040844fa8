"""The package's XML launch files (``launch/*.launch.xml``) read without ``ros2 launch``.

``ros2 launch`` is the way to start them on a ROS 2 install. This reader understands
the subset of the XML launch format the shipped files use, so the tests (and a machine
without ``launch``) can check and start the very same files: ``<arg>`` (name, default),
``<group>`` with ``<push-ros-namespace>``, ``<node>`` (pkg, exec, name, namespace, args,
``if``/``unless``) with ``<param name= value= [type=]>``, ``<param from=>`` and
``<remap from= to=>``, and the substitutions ``$(var)``, ``$(find-pkg-share)`` and
``$(file-content)``. Anything else is refused naming the element, so a file that uses
more than this is noticed, not half-read.

    nodes = read_launch_file(path, {"rviz": "false"})
    for node in nodes: node.ros_arguments()   # what to pass after the executable
"""
from __future__ import annotations

import re
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, field
from pathlib import Path

from .errors import ConfigError

_SUBSTITUTION = re.compile(r"\$\(([a-z-]+)((?:\s+[^()]*)?)\)")
_TRUE, _FALSE = ("true", "1"), ("false", "0")


@dataclass
class LaunchArgument:
    name: str
    default: str | None
    description: str


@dataclass
class LaunchNode:
    """One ``<node>``: where it runs and what it is given."""

    package: str
    executable: str
    name: str
    namespace: str = ""
    parameters: dict[str, str] = field(default_factory=dict)   # name: value as written (YAML text)
    parameter_types: dict[str, str] = field(default_factory=dict)  # name: type= attribute, if any
    parameter_files: list[str] = field(default_factory=list)
    remappings: list[tuple[str, str]] = field(default_factory=list)
    arguments: list[str] = field(default_factory=list)

    def ros_arguments(self) -> list[str]:
        """The node's command line after the executable (what ``ros2 launch`` passes)."""
        result = list(self.arguments) + ["--ros-args", "-r", f"__node:={self.name}"]
        if self.namespace:
            result += ["-r", f"__ns:={self.namespace}"]
        for path in self.parameter_files:
            result += ["--params-file", path]
        for name, value in self.parameters.items():
            if self.parameter_types.get(name) == "str":  # YAML-quoted: '1.15' stays a string
                value = "'" + value.replace("'", "''") + "'"
            result += ["-p", f"{name}:={value}"]
        for source, target in self.remappings:
            result += ["-r", f"{source}:={target}"]
        return result


def launch_arguments(path: str | Path) -> dict[str, LaunchArgument]:
    """The ``<arg>`` declarations of a launch file."""
    root = _parse(path)
    return {a.get("name"): LaunchArgument(a.get("name"), a.get("default"), a.get("description", ""))
            for a in root.iter("arg")}


def read_launch_file(path: str | Path, arguments: dict[str, str] | None = None) -> list[LaunchNode]:
    """The nodes ``path`` starts with ``arguments`` (``name: value`` as on the command line).

    Raises:
        ConfigError: an unknown argument, an argument without default and value, an
            element or substitution this reader does not know, or a bad condition value.
    """
    path = Path(path)
    root = _parse(path)
    if root.tag != "launch":
        raise ConfigError(f"{path}: the root element is <{root.tag}>, not <launch>")
    declared = launch_arguments(path)
    arguments = dict(arguments or {})
    unknown = sorted(set(arguments) - set(declared))
    if unknown:
        raise ConfigError(f"{path}: unknown launch arguments {unknown}; it declares {sorted(declared)}")
    values: dict[str, str] = {}
    nodes: list[LaunchNode] = []
    _read_children(path, root, values, arguments, declared, "", nodes)
    return nodes


def _parse(path: str | Path) -> ElementTree.Element:
    try:
        return ElementTree.parse(path).getroot()
    except (OSError, ElementTree.ParseError) as exc:
        raise ConfigError(f"cannot read launch file {str(path)!r}: {exc}") from None


def _read_children(path: Path, element, values, arguments, declared, namespace: str, nodes) -> None:
    for child in element:
        if not isinstance(child.tag, str):  # a comment
            continue
        if child.tag == "arg":
            name = child.get("name")
            if name in arguments:
                values[name] = arguments[name]
            elif child.get("default") is not None:
                values[name] = _substitute(path, child.get("default"), values)
            else:
                raise ConfigError(f"{path}: launch argument {name!r} has no default: give {name}:=...")
        elif not _enabled(path, child, values):
            continue
        elif child.tag == "group":
            _read_children(path, child, values, arguments, declared, namespace, nodes)
        elif child.tag == "push-ros-namespace":
            pushed = _substitute(path, child.get("namespace", ""), values).strip("/")
            namespace = f"{namespace}/{pushed}" if pushed else namespace
        elif child.tag == "node":
            nodes.append(_read_node(path, child, values, namespace))
        else:
            raise ConfigError(f"{path}: element <{child.tag}> is not understood by this reader")


def _enabled(path: Path, element, values) -> bool:
    for attribute, wanted in (("if", True), ("unless", False)):
        text = element.get(attribute)
        if text is None:
            continue
        value = _substitute(path, text, values).strip().lower()
        if value not in _TRUE + _FALSE:
            raise ConfigError(f"{path}: <{element.tag}> {attribute}={text!r} is {value!r}, not true or false")
        if (value in _TRUE) != wanted:
            return False
    return True


def _read_node(path: Path, element, values, namespace: str) -> LaunchNode:
    sub = lambda text: _substitute(path, text, values)  # noqa: E731
    own = sub(element.get("namespace", "")).strip("/")
    full_namespace = "/".join(part for part in (namespace, own) if part)
    node = LaunchNode(package=sub(element.get("pkg")), executable=sub(element.get("exec")),
                      name=sub(element.get("name", element.get("exec"))),
                      namespace=("/" + full_namespace.strip("/")) if full_namespace else "",
                      arguments=sub(element.get("args", "")).split())
    for child in element:
        if not isinstance(child.tag, str):
            continue
        if child.tag == "param" and child.get("from") is not None:
            node.parameter_files.append(sub(child.get("from")))
        elif child.tag == "param":
            node.parameters[child.get("name")] = sub(child.get("value", ""))
            if child.get("type"):
                node.parameter_types[child.get("name")] = child.get("type")
        elif child.tag == "remap":
            node.remappings.append((sub(child.get("from")), sub(child.get("to"))))
        else:
            raise ConfigError(f"{path}: <node> child <{child.tag}> is not understood by this reader")
    return node


def _substitute(path: Path, text: str, values: dict[str, str]) -> str:
    """Expand ``$(...)`` innermost first (``$(file-content $(find-pkg-share p)/f)``)."""
    while True:
        match = _SUBSTITUTION.search(text)
        if match is None:
            return text
        kind, argument = match.group(1), match.group(2).strip()
        if kind == "var":
            if argument not in values:
                raise ConfigError(f"{path}: $(var {argument}) names no launch argument declared before it")
            result = values[argument]
        elif kind == "find-pkg-share":
            from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

            try:
                result = get_package_share_directory(argument)
            except PackageNotFoundError:
                raise ConfigError(f"{path}: $(find-pkg-share {argument}): package not installed") from None
        elif kind == "file-content":
            try:
                result = Path(argument).read_text()
            except OSError as exc:
                raise ConfigError(f"{path}: $(file-content {argument}): {exc.strerror or exc}") from None
        else:
            raise ConfigError(f"{path}: substitution $({kind} ...) is not understood by this reader")
        text = text[:match.start()] + result + text[match.end():]

"""The controller's joints out of a ``sensor_msgs/JointState`` (ROS-free).

A state names its joints in any order and may carry others; the positions and
velocities of the controller's joints are picked by name. A state is refused (a
:class:`~.refused_input.RefusedInput`) when a name appears twice, when one of the
controller's joints is missing, or when the position or velocity list is not as long as
the name list (velocities are required).

The index of the controller's joints in a name list is found once per name order and
reused while states keep that order (a source sends the same names every time).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .refused_input import RefusedInput


class JointStateInput:
    """Picks ``joint_names``' entries out of a state's name, position and velocity lists."""

    def __init__(self, joint_names: Sequence[str]):
        self.joint_names = tuple(joint_names)
        self._index_cache: tuple[tuple[str, ...], np.ndarray] | None = None  # (names, index) last found

    def index(self, names: tuple[str, ...]) -> np.ndarray:
        """Indices of the controller's joints in ``names`` (cached per name order).

        Raises:
            RefusedInput: a duplicate name, or a joint of the controller missing.
        """
        cache = self._index_cache
        if cache is not None and (cache[0] is names or cache[0] == names):
            return cache[1]
        if len(set(names)) != len(names):
            duplicates = sorted({n for n in names if names.count(n) > 1})
            raise RefusedInput("state-duplicates", f"joint_states refused: duplicate joint names {duplicates}")
        missing = [n for n in self.joint_names if n not in names]
        if missing:
            raise RefusedInput("state-missing", f"joint_states refused: missing joints {missing} (got {list(names)})")
        index = np.array([names.index(n) for n in self.joint_names])
        self._index_cache = (names, index)
        return index

    def select(self, names: tuple[str, ...], position: np.ndarray,
               velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q in rad, q̇ in rad/s) of the controller's joints, in its joint order.

        Raises:
            RefusedInput: see :meth:`index`; or position / velocity lists of another
                length than ``names``.
        """
        index = self.index(names)
        n_names = len(names)
        if len(position) != n_names or len(velocity) != n_names:
            raise RefusedInput("state-lengths", f"joint_states refused: {n_names} names but {len(position)} "
                               f"positions and {len(velocity)} velocities (velocities are required)")
        return position[index], velocity[index]

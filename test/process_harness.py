"""Start package executables as child processes and always stop them by process group.

Every test that runs a node uses :func:`running_node` (a context manager) or
:func:`start_node` + ``stop()`` in a ``finally``, so that the node is terminated
(SIGINT, then SIGTERM, then SIGKILL) with its whole process group, even when the test
fails. The implementation is the package's own (the experiment runner uses it too).
"""
from energy_aware_controller.processes import NodeProcess, executable, running_node, start_node

__all__ = ["NodeProcess", "executable", "running_node", "start_node"]

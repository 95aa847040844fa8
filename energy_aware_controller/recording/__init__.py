"""Recording ROS 2 topics to MCAP: a crash-tolerant file writer and its output path.

ROS-free: the node (``nodes/recorder_node.py``) hands in serialized CDR bytes and the
message definitions (both from ``ros_wire/cdr.py``).
"""
from energy_aware_controller.recording.mcap_file import McapRecording, RecordingError
from energy_aware_controller.recording.output_path import resolve_output_path

__all__ = ["McapRecording", "RecordingError", "resolve_output_path"]

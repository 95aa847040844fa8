"""Recording ROS 2 topics to MCAP: message definitions and a crash-tolerant file writer.

ROS-free: the node (``nodes/recorder_node.py``) hands in serialized CDR bytes.
"""
from energy_aware_controller.recording.mcap_file import McapRecording, RecordingError
from energy_aware_controller.recording.message_definitions import message_definition
from energy_aware_controller.recording.output_path import resolve_output_path

__all__ = ["McapRecording", "RecordingError", "message_definition", "resolve_output_path"]

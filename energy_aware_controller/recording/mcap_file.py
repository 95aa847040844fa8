"""An MCAP file for ROS 2 messages that stays readable if the process is killed.

Layout (what ``ros2 bag`` and Foxglove expect): profile ``ros2``; one ``ros2msg`` schema
per message type with the complete definition text; ``cdr`` channels named by the fully
qualified topic; messages in compressed chunks (zstd or lz4) with message indexes; on
:meth:`McapRecording.close` the summary (schemas, channels, the statistics record with
per-channel counts and start/end times, chunk indexes, summary offsets) and the footer.
The records themselves are produced by ``mcap``'s ``Writer``. Each channel's metadata
holds ``offered_qos_profiles`` (the publishers' QoS, in rosbag2's YAML form). Messages the
middleware reports lost before they reached the recorder (:meth:`McapRecording.count_lost`)
are counted per topic; on close a metadata record :data:`COUNTS_METADATA` holds per topic
the messages received and lost (``received:<topic>``, ``lost:<topic>``).

Crash tolerance: a chunk is closed when it exceeds ``chunk_size_bytes`` or when it is
``chunk_interval_s`` old, whichever comes first. Every closed chunk is written with one
``pwrite`` together with a provisional end of file (DataEnd, a footer without summary,
the closing magic) that the next chunk overwrites. So after SIGKILL (or a power cut
after the page cache was written back) the file is a valid MCAP file without summary
that holds every chunk closed before the kill; readers then scan it.

A failed write (disk full, I/O error) truncates the file back to its last complete
chunk, restores the provisional end and raises :class:`RecordingError`; what was
written before stays readable.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer

from energy_aware_controller.errors import ConfigError

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}


COUNTS_METADATA = "energy_aware_controller.recording.counts"


class RecordingError(OSError):
    """The recording file cannot be created or written; the message names the path."""


def _provisional_end() -> bytes:
    builder = RecordBuilder()
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    return builder.end() + MCAP0_MAGIC


_PROVISIONAL_END = _provisional_end()


class _CommittingFile:
    """The byte stream given to ``mcap.Writer``: bytes are buffered until :meth:`commit`.

    ``commit`` writes the buffer followed by the provisional end of file in one
    ``pwrite`` at the end of the committed data, so the file on disk always ends with a
    valid MCAP end (except during that one system call).
    """

    def __init__(self, path: Path):
        self.path = path
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._buffer = bytearray()
        self._committed = 0

    # -- the file-like interface mcap.Writer uses
    def write(self, data: bytes) -> int:
        self._buffer += data
        return len(data)

    def tell(self) -> int:
        return self._committed + len(self._buffer)

    def flush(self) -> None:
        """Does nothing: data reaches the file only through :meth:`commit`."""

    # -- ours
    @property
    def pending(self) -> int:
        return len(self._buffer)

    def commit(self, final: bool = False) -> None:
        """Write the buffer (plus the provisional end unless ``final``).

        Raises:
            OSError: the write failed; the file is cut back to the last commit.
        """
        payload = bytes(self._buffer) if final else bytes(self._buffer) + _PROVISIONAL_END
        try:
            self._pwrite_all(payload, self._committed)
        except OSError:
            self._restore_last_commit()
            raise
        self._committed += len(self._buffer)
        self._buffer.clear()
        if final:
            os.ftruncate(self._fd, self._committed)

    def close(self, sync: bool = True) -> None:
        if self._fd < 0:
            return
        try:
            if sync:
                os.fsync(self._fd)
        finally:
            os.close(self._fd)
            self._fd = -1

    def _pwrite_all(self, payload: bytes, offset: int) -> None:
        view = memoryview(payload)
        while view:
            written = os.pwrite(self._fd, view, offset)
            view = view[written:]
            offset += written

    def _restore_last_commit(self) -> None:
        try:
            os.ftruncate(self._fd, self._committed)
            self._pwrite_all(_PROVISIONAL_END, self._committed)
        except OSError:
            pass  # the original error is the one to report


@dataclass
class TopicCounts:
    """Messages of one topic: handed to :meth:`McapRecording.write`, safely on disk, and
    lost on the way (reported by the middleware, never handed in)."""

    received: int = 0
    written: int = 0
    lost: int = 0
    pending: int = field(default=0, repr=False)


class McapRecording:
    """One ``.mcap`` file being recorded.

    Args:
        path: the file to create (its directory must exist).
        chunk_size_bytes: close a chunk once its uncompressed size exceeds this.
        chunk_interval_s: close a chunk once it is this old (checked on every write and
            by :meth:`flush_if_due`).
        compression: ``"zstd"``, ``"lz4"`` or ``"none"``.

    Raises:
        ConfigError: bad sizes or compression name.
        RecordingError: the file cannot be created.
    """

    def __init__(self, path: str | Path, chunk_size_bytes: int = 256 * 1024,
                 chunk_interval_s: float = 0.5, compression: str = "zstd"):
        if compression not in COMPRESSIONS:
            raise ConfigError(f"compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}")
        if chunk_size_bytes < 1024:
            raise ConfigError(f"chunk_size_bytes must be >= 1024, got {chunk_size_bytes}")
        if not chunk_interval_s > 0.0:
            raise ConfigError(f"chunk_interval_s must be > 0, got {chunk_interval_s}")
        self.path = Path(path)
        self.chunk_interval_s = float(chunk_interval_s)
        try:
            self._file = _CommittingFile(self.path)
        except OSError as exc:
            raise RecordingError(f"cannot create recording file {str(self.path)!r}: "
                                 f"{exc.strerror or exc}") from None
        self._writer = Writer(self._file, chunk_size=chunk_size_bytes,
                              compression=COMPRESSIONS[compression])
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._topic_of_channel: dict[int, str] = {}
        self.counts: dict[str, TopicCounts] = {}
        self._chunk_opened_at: float | None = None
        self._failed: RecordingError | None = None
        self._closed = False
        self._writer.start(profile="ros2", library="energy_aware_controller recorder")
        try:
            self._commit()
        except RecordingError:
            self._file.close(sync=False)
            raise

    @property
    def closed(self) -> bool:
        return self._closed or self._failed is not None

    def add_topic(self, topic: str, type_name: str, definition: str, offered_qos_profiles: str = "") -> int:
        """Register a topic (fully qualified name) of ``type_name`` (``pkg/msg/Name``);
        ``offered_qos_profiles`` is the channel metadata rosbag2 reads (YAML)."""
        if topic in self._channel_ids:
            return self._channel_ids[topic]
        schema_id = self._schema_ids.get(type_name)
        if schema_id is None:
            schema_id = self._writer.register_schema(type_name, "ros2msg", definition.encode())
            self._schema_ids[type_name] = schema_id
        channel_id = self._writer.register_channel(topic, "cdr", schema_id,
                                                   {"offered_qos_profiles": offered_qos_profiles})
        self._channel_ids[topic] = channel_id
        self._topic_of_channel[channel_id] = topic
        self.counts[topic] = TopicCounts()
        return channel_id

    def write(self, channel_id: int, log_time_ns: int, cdr_data: bytes,
              publish_time_ns: int | None = None) -> None:
        """Add one serialized message; closes and commits the chunk when due.

        Raises:
            RecordingError: the file could not be written (raised once; later calls only
                count the message as received).
        """
        counts = self.counts[self._topic_of_channel[channel_id]]
        counts.received += 1
        if self.closed:
            return
        self._writer.add_message(channel_id, log_time_ns, cdr_data,
                                 log_time_ns if publish_time_ns is None else publish_time_ns)
        counts.pending += 1
        now = time.monotonic()
        if self._chunk_opened_at is None:
            self._chunk_opened_at = now
        if self._file.pending:
            self._commit()  # mcap closed the chunk on size
        elif now - self._chunk_opened_at >= self.chunk_interval_s:
            self._close_chunk()

    def count_lost(self, topic: str, count: int) -> None:
        """Add ``count`` messages of ``topic`` that were lost before they reached us."""
        self.counts[topic].lost += int(count)

    def flush_if_due(self) -> None:
        """Close the open chunk if it is ``chunk_interval_s`` old (call from a timer)."""
        if (not self.closed and self._chunk_opened_at is not None
                and time.monotonic() - self._chunk_opened_at >= self.chunk_interval_s):
            self._close_chunk()

    def close(self) -> None:
        """Write the last chunk, the summary and the footer; close the file.

        After a write failure only the file descriptor is closed (the file already ends
        validly after its last complete chunk).

        Raises:
            RecordingError: the end of the file could not be written.
        """
        if self._closed:
            return
        self._closed = True
        if self._failed is not None:
            self._file.close(sync=False)
            return
        try:
            self._writer.add_metadata(COUNTS_METADATA, self.counts_metadata())
            self._writer.finish()
            self._file.commit(final=True)
            self._mark_written()
            self._file.close(sync=True)
        except OSError as exc:
            self._file.close(sync=False)
            raise self._error(exc) from None

    def counts_metadata(self) -> dict[str, str]:
        """The :data:`COUNTS_METADATA` record: ``received:<topic>``, ``lost:<topic>`` and the totals."""
        data = {"received": str(sum(c.received for c in self.counts.values())),
                "lost": str(sum(c.lost for c in self.counts.values()))}
        for topic, c in sorted(self.counts.items()):
            data[f"received:{topic}"] = str(c.received)
            data[f"lost:{topic}"] = str(c.lost)
        return data

    @property
    def lost(self) -> int:
        return sum(c.lost for c in self.counts.values())

    def summary_line(self) -> str:
        """``received N, written M, lost L`` overall and per topic, for the log."""
        received = sum(c.received for c in self.counts.values())
        written = sum(c.written for c in self.counts.values())
        per_topic = ", ".join(f"{topic} {c.written}/{c.received}" + (f" ({c.lost} lost)" if c.lost else "")
                              for topic, c in sorted(self.counts.items()))
        return (f"{received} messages received, {written} written to {str(self.path)!r}, "
                f"{self.lost} lost before reaching the recorder"
                + (f" (topic written/received: {per_topic})" if per_topic else ""))

    def _close_chunk(self) -> None:
        self._writer.flush()
        self._commit()

    def _commit(self) -> None:
        try:
            self._file.commit()
        except OSError as exc:
            self._failed = self._error(exc)
            for counts in self.counts.values():
                counts.pending = 0
            raise self._failed from None
        self._mark_written()

    def _mark_written(self) -> None:
        for counts in self.counts.values():
            counts.written += counts.pending
            counts.pending = 0
        self._chunk_opened_at = None

    def _error(self, exc: OSError) -> RecordingError:
        return RecordingError(f"cannot write recording file {str(self.path)!r}: "
                              f"{exc.strerror or exc}; the file holds everything up to its "
                              "last complete chunk")

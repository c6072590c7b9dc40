"""The run log: MCAP with JSON messages and JSON Schema channels, readable by Foxglove.

:class:`LogWriter` writes it (the simulation runner is its caller), :class:`LogReader` reads a
finalized file through its summary and recovers a truncated one by scanning it, and
:data:`TOPICS` lists the topics with their schemas (``vkctask.<Name>``, and Foxglove's
``foxglove.FrameTransforms`` on ``/tf``). See ``docs/log.md``.
"""

from typing import TYPE_CHECKING, Any

from vkctask.log.schemas import TOPICS, TopicSpec
from vkctask.log.transforms import quaternion_from_matrix, quaternion_from_rotation
from vkctask.log.writer import (
    DEFAULT_CHUNK_SIZE,
    METADATA_NAME,
    SESSION_METADATA_NAME,
    LogWriter,
    encode_json,
)

if TYPE_CHECKING:
    from vkctask.log.reader import LogReader


def __getattr__(name: str) -> Any:
    """:class:`LogReader` on first use: a run writes its log long before anything reads one,
    and the reader brings mcap's reader, lz4 and zstandard's decompression with it.
    """
    if name == "LogReader":
        from vkctask.log.reader import LogReader

        return LogReader
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "METADATA_NAME",
    "SESSION_METADATA_NAME",
    "TOPICS",
    "LogReader",
    "LogWriter",
    "TopicSpec",
    "encode_json",
    "quaternion_from_matrix",
    "quaternion_from_rotation",
]

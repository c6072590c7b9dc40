"""The DDS side: one participant, ROS 2 topic names and QoS, and this machine's loopback by
default.

QoS follows what ROS 2 nodes expect: inputs are read best-effort with a depth of one (matches
both best-effort sensor publishers and reliable ones, and only the newest sample matters);
outputs are written reliable, depth one, volatile (ros2_control's command subscriptions use the
system default QoS, which is reliable).

The serve loop's hot path skips the binding's per-sample Python work in both directions
(it is what a tick pays besides the controller): :func:`take_newest_bytes` takes a reader's
samples as their CDR bytes (CycloneDDS's C layer, the call ``DataReader.take`` makes before
deserializing), and :class:`CdrWriter` writes bytes encoded by :mod:`vkctask.ros2.cdr`
(the call ``DataWriter.write`` makes after serializing), once it has checked that they equal
what the binding's serializer writes on that writer.

CycloneDDS reads its configuration from ``CYCLONEDDS_URI`` when the first participant of the
process is created. :func:`use_loopback_unless_configured` points it at the shipped
loopback-only configuration (:data:`LOOPBACK_CONFIG`) unless the user has set one.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Generic, TypeVar

import numpy as np
from cyclonedds.core import (
    DDSException,
    InstanceState,
    Policy,
    Qos,
    ReadCondition,
    SampleState,
    ViewState,
    WaitSet,
)
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

try:  # the binding's C layer: what DataReader.take and DataWriter.write call
    from cyclonedds._clayer import ddspy_take, ddspy_write
except ImportError:  # pragma: no cover - a binding without it: the Python paths only
    ddspy_take = ddspy_write = None

from vkctask.ros2 import cdr
from vkctask.ros2.layout import dds_topic
from vkctask.ros2.messages import Float64MultiArray, Twist, array_message, twist_message

#: The shipped CycloneDDS configuration: loopback interface only, no multicast, peer 127.0.0.1.
LOOPBACK_CONFIG = Path(__file__).with_name("cyclonedds-loopback.xml")

T = TypeVar("T", bound=IdlStruct)

_INPUT_QOS = Qos(
    Policy.Reliability.BestEffort,
    Policy.History.KeepLast(1),
    Policy.Durability.Volatile,
)
_ANY_SAMPLE = SampleState.Any | ViewState.Any | InstanceState.Any
_OUTPUT_QOS = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=100)),
    Policy.History.KeepLast(1),
    Policy.Durability.Volatile,
)


def use_loopback_unless_configured() -> str:
    """Set ``CYCLONEDDS_URI`` to the loopback configuration if it is unset; return the one in
    force (call before the process's first participant).
    """
    return os.environ.setdefault("CYCLONEDDS_URI", LOOPBACK_CONFIG.as_uri())


class Bus:
    """One DDS participant on ``domain`` with readers and writers of ROS 2 topics.

    Topic names are fully qualified ROS 2 names (:func:`vkctask.ros2.layout.resolve_topic`);
    the DDS topic adds rmw's ``rt`` prefix. All readers are attached to one wait set, so a loop
    sleeps until any input arrives (:meth:`wait`).
    """

    def __init__(self, domain: int) -> None:
        self.config = use_loopback_unless_configured()
        self.domain = domain
        self.participant = DomainParticipant(domain)
        self._topics: dict[str, Topic[Any]] = {}
        self._waitset = WaitSet(self.participant)
        self._conditions: list[ReadCondition] = []
        self._condition_of: dict[int, ReadCondition] = {}
        self._writers: list[DataWriter[Any]] = []

    def _topic(self, name: str, data_type: type[T]) -> Topic[T]:
        topic = self._topics.get(name)
        if topic is None:
            topic = self._topics[name] = Topic(self.participant, dds_topic(name), data_type)
        return topic

    def reader(self, name: str, data_type: type[T], depth: int = 1) -> DataReader[T]:
        """A best-effort reader of ``name`` keeping the newest ``depth`` samples (the loops
        want only the newest), woken by :meth:`wait`.
        """
        qos = (
            _INPUT_QOS
            if depth == 1
            else Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(depth))
        )
        reader: DataReader[T] = DataReader(self.participant, self._topic(name, data_type), qos=qos)
        cond = ReadCondition(reader, SampleState.NotRead | ViewState.Any | InstanceState.Any)
        self._waitset.attach(cond)
        self._conditions.append(cond)
        self._condition_of[id(reader)] = cond
        return reader

    def writer(self, name: str, data_type: type[T]) -> DataWriter[T]:
        """A reliable, depth-one writer of ``name``."""
        writer: DataWriter[T] = DataWriter(
            self.participant, self._topic(name, data_type), qos=_OUTPUT_QOS
        )
        self._writers.append(writer)
        return writer

    def array_writer(self, name: str, n: int) -> CdrWriter[Float64MultiArray]:
        """A writer of ``n``-element ``Float64MultiArray`` commands from numpy arrays
        (:meth:`CdrWriter.write` takes the array).
        """
        probes = [(np.zeros(n),), (np.linspace(-2.5, 1.5, n) * np.pi,)]
        w = self.writer(name, Float64MultiArray)
        return CdrWriter(w, cdr.float64_multi_array, array_message, probes)

    def twist_writer(self, name: str) -> CdrWriter[Twist]:
        """A writer of base-frame ``Twist`` commands (:meth:`CdrWriter.write` takes
        ``vx, vy, wz``).
        """
        probes = [(0.0, 0.0, 0.0), (0.25, -1.0 / 3.0, np.pi)]
        return CdrWriter(self.writer(name, Twist), cdr.twist, twist_message, probes)

    def wait(self, timeout: float) -> bool:
        """Sleep until a reader has data (True) or ``timeout`` seconds have passed (False)."""
        return self._waitset.wait(duration(seconds=max(timeout, 0.0))) > 0

    def ready(self) -> bool:
        """Whether a reader has data, without sleeping (a poll: a few µs)."""
        return self._waitset.wait(0) > 0

    def has_data(self, reader: DataReader[Any]) -> Callable[[], bool]:
        """A check whether ``reader`` (one of ours) has a sample not taken yet, without
        sleeping (a few µs a call).
        """
        return self._condition_of[id(reader)].is_triggered

    def flush(self, timeout: float = 0.2) -> None:
        """Wait (at most ``timeout`` s) until every reader matched by our writers has
        acknowledged what was written: the last zero command reaches the robot before exit.
        """
        for w in self._writers:
            with contextlib.suppress(DDSException):  # best effort: no reader is no error
                w.wait_for_acks(duration(seconds=timeout))

    def close(self) -> None:
        """Delete the participant and everything in it."""
        for cond in self._conditions:
            self._waitset.detach(cond)
        self._conditions.clear()
        self._condition_of.clear()
        self._writers.clear()
        self._topics.clear()
        del self.participant


def take_latest(reader: DataReader[T]) -> T | None:
    """The newest valid sample waiting on ``reader`` (older ones and disposals are dropped)."""
    latest: T | None = None
    for sample in reader.take(N=16):
        if getattr(getattr(sample, "sample_info", None), "valid_data", False):
            latest = sample
    return latest


def take_newest_bytes(reader: DataReader[Any]) -> bytes | None:
    """The CDR bytes of the newest valid sample waiting on ``reader`` (older ones and
    disposals are dropped), not deserialized: the caller decodes them
    (:mod:`vkctask.ros2.cdr`, falling back to the message type's ``deserialize``).
    """
    if ddspy_take is None:  # pragma: no cover - see the import
        sample = take_latest(reader)
        return None if sample is None else bytes(sample.serialize())
    got = ddspy_take(reader._ref, _ANY_SAMPLE, 16)
    if isinstance(got, int):
        raise DDSException(got, f"Occurred while taking data in {reader!r}")
    latest: bytes | None = None
    for data, info in got:
        if info.valid_data:
            latest = data
    return latest


M = TypeVar("M")


class CdrWriter(Generic[M]):
    """A writer of one message type fed by an encoder of plain values to CDR bytes
    (:mod:`vkctask.ros2.cdr`): ``write(*values)`` sends ``encode(*values)`` as
    ``DataWriter.write(build(*values))`` would send the message, without building it.

    At construction ``encode`` is checked against the binding's serializer on this writer
    (its data representation) for each of ``probes``; on any difference (another binding
    version, a writer with XCDR2) every write goes through ``build`` and the serializer.
    """

    def __init__(
        self,
        writer: DataWriter[Any],
        encode: Callable[..., bytes],
        build: Callable[..., Any],
        probes: Sequence[tuple[Any, ...]],
    ) -> None:
        self.writer = writer
        self._encode = encode
        self._build = build
        self._ref = writer._ref
        v2 = getattr(writer, "_use_version_2", None)

        def library(args: tuple[Any, ...]) -> bytes:
            data = bytes(build(*args).serialize(use_version_2=v2))
            return data + b"\x00" * (-len(data) % 4)  # as DataWriter.write pads

        self.direct = ddspy_write is not None and all(encode(*p) == library(p) for p in probes)

    def write(self, *values: Any) -> None:
        """Write the message of ``values`` (raises ``DDSException`` as ``DataWriter.write``)."""
        if self.direct:
            ret = ddspy_write(self._ref, self._encode(*values))
            if ret < 0:
                raise DDSException(ret, f"Occurred while writing sample in {self.writer!r}")
        else:
            self.writer.write(self._build(*values))

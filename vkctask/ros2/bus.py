"""The DDS side: one participant, ROS 2 topic names and QoS, and this machine's loopback by
default.

QoS follows what ROS 2 nodes expect: inputs are read best-effort with a depth of one (matches
both best-effort sensor publishers and reliable ones, and only the newest sample matters);
outputs are written reliable, depth one, volatile (ros2_control's command subscriptions use the
system default QoS, which is reliable).

CycloneDDS reads its configuration from ``CYCLONEDDS_URI`` when the first participant of the
process is created. :func:`use_loopback_unless_configured` points it at the shipped
loopback-only configuration (:data:`LOOPBACK_CONFIG`) unless the user has set one.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any, TypeVar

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

from vkctask.ros2.layout import dds_topic

#: The shipped CycloneDDS configuration: loopback interface only, no multicast, peer 127.0.0.1.
LOOPBACK_CONFIG = Path(__file__).with_name("cyclonedds-loopback.xml")

T = TypeVar("T", bound=IdlStruct)

_INPUT_QOS = Qos(
    Policy.Reliability.BestEffort,
    Policy.History.KeepLast(1),
    Policy.Durability.Volatile,
)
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
        return reader

    def writer(self, name: str, data_type: type[T]) -> DataWriter[T]:
        """A reliable, depth-one writer of ``name``."""
        writer: DataWriter[T] = DataWriter(
            self.participant, self._topic(name, data_type), qos=_OUTPUT_QOS
        )
        self._writers.append(writer)
        return writer

    def wait(self, timeout: float) -> None:
        """Sleep until a reader has data or ``timeout`` seconds have passed."""
        self._waitset.wait(duration(seconds=max(timeout, 0.0)))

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

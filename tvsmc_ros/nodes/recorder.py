"""``recorder`` node: record topics' wire bytes into a rosbag2 MCAP bag (like ``ros2 bag record``).

Log lines a user (or a test) can wait for: ``subscribed to <topic> [<type>] <qos>`` when a
topic is discovered and subscribed, ``first message on <topic>`` when its first message is
written (the subscription is matched and data flows).

Parameters
----------
output : str
    Bag directory (must not exist unless ``overwrite``); default ``rosbag2_<date>-<time>``.
topics : string[]
    Topics to record; empty records every discovered topic.
exclude : string[]
    Topics never recorded (default ``/rosout``, ``/parameter_events``).
discovery_period : float
    Graph polling period [s].
flush_period : float
    Period [s] at which the open chunk is closed and pushed to the OS (bounds the loss on a
    SIGKILL).
depth : int
    Subscription history depth (keep_last).
chunk_size : int
    Uncompressed chunk size [bytes].
overwrite : bool
    Replace an existing bag directory at close.
drain_timeout : float
    After a stop signal, at most this long [s] is spent taking the messages the subscriptions
    already hold (received and acknowledged by DDS, not yet taken) before the bag is closed;
    the drain ends as soon as nothing new arrived for ``DRAIN_IDLE_S``. With publishers that keep
    publishing, the bag holds up to this long past the signal. 0 disables the drain; at most
    half of :data:`..process.STOP_DEADLINE_S`.
executor : str
    ``events`` (default: EventsExecutor, about 5x less CPU per message; its callbacks get no
    MessageInfo, so publish_time = log_time) or ``single`` (SingleThreadedExecutor; publish_time
    = the publisher's source timestamp and the sequence number from MessageInfo, as rosbag2).
use_sim_time : bool
    Standard ROS parameter; with it log times follow ``/clock``.
"""

from __future__ import annotations

import importlib
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.topic_endpoint_info import TopicEndpointInfo

from tvsmc_ros.bag.metadata import OfferedQos
from tvsmc_ros.bag.schemas import SchemaError
from tvsmc_ros.bag.writer import BagWriteError, BagWriter
from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.nodes.common import make_executor
from tvsmc_ros.nodes.params import declare_realtime_priority
from tvsmc_ros.nodes.process import STOP_DEADLINE_S, owned_executor, run_node, spin_loop
from tvsmc_ros.nodes.realtime import request_realtime_priority

#: ``executor`` parameter: rclpy.experimental.EventsExecutor (default) or SingleThreadedExecutor
#: (which also hands the recorder each message's source timestamp and sequence number).
EXECUTORS = ("events", "single")

DEFAULT_EXCLUDE = ["/rosout", "/parameter_events"]

#: The drain after a stop signal ends once no message was written for this long [s]: 50 control
#: periods at 1 kHz, far above the recorder's per-message time (tens of µs) so a backlog that is
#: still being taken never looks idle.
DRAIN_IDLE_S = 0.05


def offered_qos(profile: QoSProfile) -> OfferedQos:
    """The rosbag2 record of one publisher's offered rclpy QoS profile."""
    return OfferedQos(
        history=HistoryPolicy(profile.history).name.lower(),
        depth=int(profile.depth),
        reliability=ReliabilityPolicy(profile.reliability).name.lower(),
        durability=DurabilityPolicy(profile.durability).name.lower(),
        deadline_ns=int(profile.deadline.nanoseconds),
        lifespan_ns=int(profile.lifespan.nanoseconds),
        liveliness=LivelinessPolicy(profile.liveliness).name.lower(),
        liveliness_lease_duration_ns=int(profile.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def request_qos(publishers: Sequence[TopicEndpointInfo], depth: int) -> QoSProfile:
    """A subscription QoS compatible with every offer (rosbag2's adapt_request_to_offers).

    Reliable only when every publisher is reliable, transient_local only when every publisher
    is; keep_last with a deep history either way.
    """
    profiles = [p.qos_profile for p in publishers]
    reliable = bool(profiles) and all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = bool(profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def message_class(type_name: str) -> type:
    """The Python message class of ``pkg/msg/Name``."""
    pkg, _, name = type_name.split("/")
    cls: type = getattr(importlib.import_module(f"{pkg}.msg"), name)
    return cls


def selected(topic: str, include: Sequence[str], exclude: Sequence[str]) -> bool:
    """Whether ``topic`` passes the include list (empty: all) and the exclude list."""
    return topic not in exclude and (not include or topic in include)


class Recorder(Node):
    """Discovers topics, subscribes raw and writes every message into a :class:`BagWriter`."""

    def __init__(self) -> None:
        super().__init__("recorder")
        stamp = time.strftime("%Y_%m_%d-%H_%M_%S")
        output = str(self.declare_parameter("output", f"rosbag2_{stamp}").value)
        self._include = self._string_list("topics", [])
        self._exclude = self._string_list("exclude", list(DEFAULT_EXCLUDE))
        discovery = float(self.declare_parameter("discovery_period", 0.1).value)
        flush = float(self.declare_parameter("flush_period", 1.0).value)
        self._depth = int(self.declare_parameter("depth", 1000).value)
        chunk_size = int(self.declare_parameter("chunk_size", 1024 * 1024).value)
        overwrite = bool(self.declare_parameter("overwrite", False).value)
        self.drain_timeout = float(self.declare_parameter("drain_timeout", 1.0).value)
        self.executor_kind = str(self.declare_parameter("executor", "events").value)
        priority = declare_realtime_priority(self, default=0, when="any mode")
        for name, value in (("discovery_period", discovery), ("flush_period", flush)):
            if not value > 0.0:
                raise ConfigError(name, value, "must be > 0")
        # half the stop deadline at most: the other half is the close's (math.nan fails both)
        if not 0.0 <= self.drain_timeout <= STOP_DEADLINE_S / 2:
            raise ConfigError(
                "drain_timeout",
                self.drain_timeout,
                f"must be in [0, {STOP_DEADLINE_S / 2:g}] s (half the {STOP_DEADLINE_S:g} s stop "
                "deadline)",
            )
        if self._depth < 1:
            raise ConfigError("depth", self._depth, "must be >= 1")
        if self.executor_kind not in EXECUTORS:
            raise ConfigError("executor", self.executor_kind, f"must be one of {EXECUTORS}")
        if not output:
            raise ConfigError("output", output, "must be a directory path")
        try:
            self._writer = BagWriter(output, overwrite=overwrite, chunk_size=chunk_size)
        except BagWriteError as exc:
            raise ConfigError("output", output, str(exc)) from exc
        self._subs: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._log_clock = self.get_clock()  # log times: the node clock (sim time with use_sim_time)
        self._closed = False
        # Wall-clock (steady) timers: with use_sim_time the node clock stands still until the
        # first /clock, and discovery must run before the plant publishes anything.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery_timer = self.create_timer(discovery, self._discover, clock=steady)
        self.create_timer(flush, self._writer.flush, clock=steady)
        # After the node exists, so the middleware's threads are there to be set too.
        request_realtime_priority(priority, self.get_logger())
        which = ", ".join(self._include) if self._include else "all topics"
        print(
            f"recorder: recording {which} (excluding {', '.join(self._exclude) or 'none'}) "
            f"to {self._writer.path}",
            flush=True,
        )
        self._discover()

    def _string_list(self, name: str, default: list[str]) -> list[str]:
        if default:
            value = self.declare_parameter(name, default).value
        else:
            value = self.declare_parameter(name, Parameter.Type.STRING_ARRAY).value
        items = [str(v) for v in (value or [])]
        return [v for v in items if v]

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self._skipped:
                continue
            if not selected(topic, self._include, self._exclude):
                continue
            if len(types) != 1:
                self.get_logger().warning(f"skipping {topic}: several types {types}")
                self._skipped.add(topic)
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            self._subscribe(topic, types[0], publishers)

    def _subscribe(self, topic: str, type_name: str, pubs: list[TopicEndpointInfo]) -> None:
        try:
            cls = message_class(type_name)
            thash = str(pubs[0].topic_type_hash) if pubs[0].topic_type_hash else None
            self._writer.add_topic(
                topic,
                type_name,
                [offered_qos(p.qos_profile) for p in pubs],
                type_description_hash=thash,
            )
        except (SchemaError, ImportError, AttributeError, ValueError, BagWriteError) as exc:
            self.get_logger().error(f"cannot record {topic} ({type_name}): {exc}")
            self._skipped.add(topic)
            return
        qos = request_qos(pubs, self._depth)
        self._subs[topic] = self.create_subscription(
            cls, topic, self._callback(topic), qos, raw=True
        )
        self.get_logger().info(
            f"subscribed to {topic} [{type_name}] {qos.reliability.name.lower()}/"
            f"{qos.durability.name.lower()}"
        )

    def _callback(self, topic: str) -> Callable[..., None]:
        """The raw-message callback of ``topic``; the first message is announced in the log
        ("first message on <topic>": the subscription is matched and data flows)."""
        write = self._writer.write
        now = self._log_clock.now
        waiting = [True]

        def announce() -> None:
            waiting[0] = False
            self.get_logger().info(f"first message on {topic}")

        if self.executor_kind == "events":

            def on_raw(data: bytes) -> None:
                write(topic, data, now().nanoseconds)
                if waiting[0]:
                    announce()

            return on_raw

        def on_raw_info(data: bytes, info: dict[str, Any]) -> None:
            write(
                topic,
                data,
                now().nanoseconds,
                info.get("source_timestamp"),
                info.get("publication_sequence_number") or 0,
            )
            if waiting[0]:
                announce()

        return on_raw_info

    def written(self) -> int:
        """Messages written so far, all topics."""
        return sum(self._writer.counts().values())

    def drain(self, executor: Executor) -> int:
        """Take what the subscriptions already hold, after a stop signal; returns the count.

        A stop signal ends the spin loop at once, but DDS may already have received (and
        acknowledged to the publisher) messages the executor has not yet taken: closing then
        would lose them (D18). This spins (:func:`..process.spin_loop`, so a further SIGINT or
        SIGTERM ends it) until nothing new was written for :data:`DRAIN_IDLE_S` or
        ``drain_timeout`` [s] have passed; no new topic is subscribed.
        """
        if self.drain_timeout <= 0.0 or not self._subs or not rclpy.ok():
            return 0
        self._discovery_timer.cancel()
        start = self.written()
        last = [start, time.monotonic()]  # messages written, when that count last changed
        t0 = last[1]

        def done() -> bool:
            now, n = time.monotonic(), self.written()
            if n != last[0]:
                last[:] = [n, now]
            return now - last[1] >= DRAIN_IDLE_S or now - t0 >= self.drain_timeout

        spin_loop(self, executor, done=done, timeout=DRAIN_IDLE_S / 5)
        return self.written() - start

    @property
    def subscribed_topics(self) -> tuple[str, ...]:
        """Topics being recorded."""
        return tuple(self._subs)

    def close(self) -> None:
        """Finish the bag (summary, metadata.yaml) and print the per-topic counts."""
        if self._closed:
            return
        self._closed = True
        for sub in self._subs.values():
            self.destroy_subscription(sub)
        info = self._writer.close()
        counts = ", ".join(f"{t.name}={t.message_count}" for t in info.topics) or "no topics"
        print(
            f"recorder: wrote {info.message_count} messages to {self._writer.path} ({counts})",
            flush=True,
        )


def _spin(recorder: Recorder) -> None:
    executor = (
        make_executor()
        if recorder.executor_kind == "events"
        else rclpy.executors.SingleThreadedExecutor()
    )
    with owned_executor(executor):
        spin_loop(recorder, executor, timeout=0.1)
        drained = recorder.drain(executor)
    if drained:
        print(f"recorder: took {drained} messages already received after the stop", flush=True)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``recorder`` executable (exit codes: :mod:`..process`)."""
    return run_node("recorder", Recorder, args, spin=_spin)


if __name__ == "__main__":
    sys.exit(main())

"""``tvsmc play BAG``: republish a recorded bag's raw bytes with their original timing.

Messages go out in log-time order, spaced by their log times divided by ``--rate``. The whole
bag is read (and so checked) before anything is published. ``--clock`` publishes a
rosgraph_msgs/Clock holding each message's log time just before it (the bag's own ``/clock``,
if any, is then not republished).
"""

from __future__ import annotations

import argparse
import importlib
import math
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any, NoReturn

from mcap.exceptions import McapError
from mcap.reader import make_reader

from tvsmc_ros.bag.metadata import MetadataError, OfferedQos, load_qos_list
from tvsmc_ros.bag.recover import RecoverError, find_mcap

CLOCK_TOPIC = "/clock"
PLAY_DEPTH = 1000
FLUSH_TIMEOUT_S = 5.0  # [s] wait for reliable subscribers to acknowledge the last messages


class PlayError(RuntimeError):
    """The bag cannot be played."""


@dataclass(frozen=True)
class Track:
    """One topic to republish: name, ``pkg/msg/Name`` and the recorded offers."""

    topic: str
    type: str
    offers: tuple[OfferedQos, ...]


@dataclass(frozen=True)
class Recording:
    """Everything play needs, loaded up front: tracks and (log_time, topic, bytes) in order."""

    tracks: dict[str, Track]
    messages: list[tuple[int, str, bytes]]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of ``tvsmc play``."""
    p = _Parser(prog="tvsmc play", description=__doc__.splitlines()[0])
    p.add_argument("bag", help="bag directory (or its .mcap file)")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1.0)")
    p.add_argument("--loop", action="store_true", help="start over at the end, until Ctrl-C")
    p.add_argument("--topics", nargs="+", default=None, metavar="T", help="only these topics")
    p.add_argument("--clock", action="store_true", help="publish /clock from the log times")
    p.add_argument(
        "--delay",
        type=float,
        default=0.0,
        help="wait [s] before playing (after --wait-subscribers: lets the subscribers' side of "
        "the match complete, else a first sample may arrive late)",
    )
    p.add_argument(
        "--wait-subscribers",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds until every topic has a subscriber",
    )
    return p


def load_recording(bag: Path, topics: Sequence[str] | None) -> Recording:
    """Read the bag's channels and messages (in log-time order), keeping ``topics`` only.

    Raises
    ------
    PlayError
        When the file is unreadable, has no summary, or a topic is not in the bag.
    """
    try:
        path = find_mcap(bag)
    except RecoverError as exc:
        raise PlayError(str(exc)) from exc
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise PlayError(f"{path} has no summary (recorder killed?): run tvsmc recover")
            tracks = _tracks(summary.channels.values(), summary.schemas)
            wanted = set(tracks) if topics is None else set(topics)
            missing = sorted(wanted - set(tracks))
            if missing:
                known = ", ".join(sorted(tracks)) or "none"
                raise PlayError(f"topic(s) {', '.join(missing)} not in the bag (has: {known})")
            messages = [
                (msg.log_time, channel.topic, bytes(msg.data))
                for _, channel, msg in reader.iter_messages(
                    topics=sorted(wanted), log_time_order=True
                )
            ]
    except PlayError:
        raise
    except (McapError, OSError, ValueError, EOFError, KeyError, IndexError) as exc:
        raise PlayError(f"cannot read {path}: {type(exc).__name__}: {exc}") from exc
    except Exception as exc:  # noqa: BLE001 - zstd/struct errors from a corrupted file
        raise PlayError(f"cannot read {path}: {type(exc).__name__}: {exc}") from exc
    _check_decodable(messages, tracks)
    return Recording({t: tracks[t] for t in sorted(wanted)}, messages)


def _check_decodable(messages: Sequence[tuple[int, str, bytes]], tracks: dict[str, Track]) -> None:
    """Refuse a bag whose messages do not decode as their schema says (for the types this
    package decodes: JointState, Float64MultiArray, JointTrajectory, Clock), before any of it
    is published: a player must not put corrupt bytes on the wire."""
    from tvsmc_ros.bag.columns import decode_message
    from tvsmc_ros.bag.reader import BagError

    supported = {
        "sensor_msgs/msg/JointState",
        "std_msgs/msg/Float64MultiArray",
        "trajectory_msgs/msg/JointTrajectory",
        "rosgraph_msgs/msg/Clock",
    }
    for i, (_, topic, data) in enumerate(messages):
        msg_type = tracks[topic].type
        if msg_type in supported:
            try:
                decode_message(msg_type, data, f"{topic} message {i}")
            except BagError as exc:
                raise PlayError(f"corrupt message: {exc}") from None


def _tracks(channels: Any, schemas: dict[int, Any]) -> dict[str, Track]:
    tracks: dict[str, Track] = {}
    for ch in channels:
        schema = schemas.get(ch.schema_id)
        if schema is None:
            raise PlayError(f"channel {ch.topic} has no schema")
        try:
            offers = tuple(load_qos_list(ch.metadata.get("offered_qos_profiles", "")))
        except MetadataError:
            offers = ()
        tracks[ch.topic] = Track(ch.topic, schema.name, offers)
    return tracks


def schedule(log_times: Sequence[int], rate: float) -> list[float]:
    """Wall offsets [s] from the start of a pass at which each message goes out."""
    if not log_times:
        return []
    t0 = log_times[0]
    return [(t - t0) / 1e9 / rate for t in log_times]


def _stop(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


class Player:
    """Publishers for a recording, and the timed publishing loop."""

    def __init__(self, rec: Recording, clock: bool) -> None:
        import rclpy
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        self._rclpy = rclpy
        rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node("player")
        self.rec = rec
        self.pubs: dict[str, Any] = {}
        for track in rec.tracks.values():
            if clock and track.topic == CLOCK_TOPIC:
                continue
            offers = track.offers
            reliable = not offers or all(o.reliability == "reliable" for o in offers)
            latched = bool(offers) and all(o.durability == "transient_local" for o in offers)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=PLAY_DEPTH,
                reliability=ReliabilityPolicy.RELIABLE
                if reliable
                else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL
                if latched
                else DurabilityPolicy.VOLATILE,
            )
            pkg, _, name = track.type.split("/")
            cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
            self.pubs[track.topic] = self.node.create_publisher(cls, track.topic, qos)
        self.clock_pub = None
        if clock:
            from rosgraph_msgs.msg import Clock

            self._clock_msg = Clock()
            self.clock_pub = self.node.create_publisher(Clock, CLOCK_TOPIC, PLAY_DEPTH)

    def _publishers(self) -> list[Any]:
        """Every publisher of the player, /clock's included."""
        return list(self.pubs.values()) + ([self.clock_pub] if self.clock_pub else [])

    def wait_subscribers(self, timeout_s: float) -> bool:
        """Wait until every publisher has a subscriber (or the timeout) ; True when they do."""
        deadline = time.monotonic() + timeout_s
        while any(p.get_subscription_count() == 0 for p in self._publishers()):
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)
        return True

    def play_once(self, rate: float) -> int:
        """One pass over the recording; returns the number of messages published."""
        msgs = [m for m in self.rec.messages if m[1] in self.pubs or self.clock_pub]
        offsets = schedule([m[0] for m in msgs], rate)
        start = time.monotonic()
        sent = 0
        last_clock = -1
        for (log_time, topic, data), offset in zip(msgs, offsets, strict=True):
            wait = start + offset - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            if self.clock_pub is not None and log_time != last_clock:
                self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(log_time, 10**9)
                self.clock_pub.publish(self._clock_msg)
                last_clock = log_time
            pub = self.pubs.get(topic)
            if pub is not None:
                pub.publish(data)
                sent += 1
        return sent

    def flush(self, timeout_s: float = FLUSH_TIMEOUT_S) -> bool:
        """Wait until every reliable subscriber acknowledged what was published (or the
        timeout); True when all did. Without it the last messages published just before
        the node is destroyed can be lost (DDS delivers asynchronously)."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout_s
        acked = True
        for pub in self._publishers():
            left = max(0.0, deadline - time.monotonic())
            acked = pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and acked
        return acked

    def close(self) -> None:
        """Destroy the node and shut rclpy down."""
        self.node.destroy_node()
        self._rclpy.try_shutdown()


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tvsmc play``; 0 after playing (or Ctrl-C), 1 on a bad bag, 2 on bad options."""
    args = build_parser().parse_args(argv)
    for name in ("rate", "delay", "wait_subscribers"):
        value = getattr(args, name)
        if not math.isfinite(value) or value < 0 or (name == "rate" and value == 0):
            rule = "> 0" if name == "rate" else ">= 0"
            print(
                f"tvsmc play: error: --{name.replace('_', '-')}={value} must be {rule}",
                file=sys.stderr,
            )
            return 2
    try:
        rec = load_recording(Path(args.bag), args.topics)
    except PlayError as exc:
        print(f"tvsmc play: error: {exc}", file=sys.stderr)
        return 1
    signal.signal(signal.SIGTERM, _stop)
    player: Player | None = None
    played = 0
    try:
        player = Player(rec, args.clock)
        if args.wait_subscribers > 0 and not player.wait_subscribers(args.wait_subscribers):
            print("tvsmc play: warning: not every topic has a subscriber", file=sys.stderr)
        time.sleep(args.delay)
        span = (rec.messages[-1][0] - rec.messages[0][0]) / 1e9 if rec.messages else 0.0
        print(
            f"playing {len(rec.messages)} messages on {len(player.pubs)} topics "
            f"({span:.3f} s of log time at rate {args.rate:g}{', looping' if args.loop else ''})",
            flush=True,
        )
        played += player.play_once(args.rate)
        while args.loop and rec.messages:
            played += player.play_once(args.rate)
        if not player.flush():
            print(
                "tvsmc play: warning: not every subscriber acknowledged the last messages",
                file=sys.stderr,
            )
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if player is not None:
            player.close()
    print(f"played {played} messages", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

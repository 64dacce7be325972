"""Realtime mode at 1 kHz: achieved control rate and period error vs a bare rclpy timer.

The bare timer: a child process with a bare ``create_timer(0.001)`` publishing a
Float64MultiArray, spun by the executor the nodes use (EventsExecutor, spin_once loop). The
graph: plant, trajectory and controller in realtime. Each is measured in its own phase of a
round, by a reader in this process, in two ways:

* publish instants: each message's DDS source timestamp (set by the writer when it publishes),
  so the period error is the publishing loop's own, not that of this reader's wake-ups (which
  on 2 cores shared with 3 node processes add about 0.5 ms at p99 to every arrival);
* arrival times in this process (what earlier versions of this script reported), for
  comparison.

What is compared with the bare timer (the targets of issue 3):

* period error: the plant loop's states (the loop that samples the arm and applies the
  torque: the sampled-data loop's period is its period), publish instants; p99 no worse than
  the bare timer's;
* achieved control rate: the control periods per second integrated with the command that
  answers their own sample (on time, :mod:`tvsmc_ros.core.loop_health`), counted by the plant
  and read from its ``/diagnostics``; within 0.5 % of nominal. A command that comes late, or
  never, leaves its period under the previous command: it does not count.

The controller's commands are shown too (publish instants and arrivals): their period error
is the plant's plus the controller's varying latency, which the plant's loop absorbs as long
as the answer comes before the next period (then the period is on time).

Usage: python bench/bench_realtime.py [--seconds 5] [--repeat N] [--priority P (default: the
       nodes' realtime_priority, 50; 0: normal scheduling)]
(DDS on localhost, ROS_DOMAIN_ID 218 unless set)
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", "218")
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p
)
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from baseline import spin_bare  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from tvsmc_ros.graph import Graph, realtime_overrides, write_params  # noqa: E402
from tvsmc_ros.nodes.common import STREAM_QOS  # noqa: E402
from tvsmc_ros.nodes.loop_diagnostics import STATUS_NAME, decode_diagnostic_array  # noqa: E402
from tvsmc_ros.nodes.params import REALTIME_PRIORITY_DEFAULT  # noqa: E402

TIMER_TOPIC = "/bench/timer"
PERIOD = 1e-3


def timer_child() -> int:
    """Child: a bare 1 kHz rclpy timer publishing a small Float64MultiArray."""
    rclpy.init()
    node = rclpy.create_node("bench_timer")
    pub = node.create_publisher(Float64MultiArray, TIMER_TOPIC, STREAM_QOS)
    node.create_timer(PERIOD, lambda: pub.publish(Float64MultiArray(data=[0.0, 0.0])))
    return spin_bare(node)


#: The reader's subscriptions: best effort (no acknowledgements to load the writers), deep
#: enough that a late wake-up of this process loses nothing.
READER_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
DIAGNOSTICS_TOPIC = "/diagnostics"


@dataclass
class Received:
    """What the reader took of one topic: arrival times [s, monotonic], publish instants
    [s, system clock: DDS source timestamps] and the serialized messages."""

    arrival: list[float]
    source: list[float]
    data: list[bytes]


def receive(
    node: rclpy.node.Node, topics: dict[str, type], seconds: float, warmup: float = 1.0
) -> dict[str, Received]:
    """What arrived on each topic over ``seconds``, from ``warmup`` after the first message.

    Spun by a SingleThreadedExecutor: rclpy's EventsExecutor refuses callbacks that take the
    message info (a SystemError), and the source timestamps do not depend on how fast this
    reader is woken."""
    got = {t: Received([], [], []) for t in topics}

    def callback(rec: Received) -> Callable[[bytes, dict[str, Any]], None]:
        def on_message(data: bytes, info: dict[str, Any]) -> None:
            rec.arrival.append(time.monotonic())
            rec.source.append(info["source_timestamp"] / 1e9)
            rec.data.append(data)

        return on_message

    # (rclpy's annotation of the callback omits the (message, message info) form it accepts)
    subs = [
        node.create_subscription(cls, topic, callback(got[topic]), READER_QOS, raw=True)  # type: ignore[arg-type]
        for topic, cls in topics.items()
    ]
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    end = time.monotonic() + 60.0
    while not all(r.arrival for r in got.values()) and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    start = time.monotonic() + warmup
    stop = start + seconds
    while time.monotonic() < stop:
        executor.spin_once(timeout_sec=0.01)
    executor.remove_node(node)
    for sub in subs:
        node.destroy_subscription(sub)
    out = {}
    for topic, rec in got.items():
        keep = [i for i, t in enumerate(rec.arrival) if start <= t < stop]
        out[topic] = Received(
            [rec.arrival[i] for i in keep],
            [rec.source[i] for i in keep],
            [rec.data[i] for i in keep],
        )
    return out


LOOP_COUNTS = ("periods", "on_time_periods", "late_commands", "missed_periods")
"""The plant's run totals read from its ``/diagnostics`` (core/loop_health.py)."""


def loop_counts(reports: list[bytes]) -> dict[str, int]:
    """:data:`LOOP_COUNTS` between the first and the last of the plant's ``/diagnostics``
    reports in the window (run totals, one report a second)."""
    totals = []
    for data in reports:
        for status in decode_diagnostic_array(data)[1]:
            if status.name == STATUS_NAME:
                totals.append([int(status.value(key) or 0) for key in LOOP_COUNTS])
    if len(totals) < 2:
        raise SystemExit("fewer than 2 /diagnostics reports of the plant loop in the window")
    return {key: b - a for key, a, b in zip(LOOP_COUNTS, totals[0], totals[-1], strict=True)}


def stats(t: np.ndarray) -> dict[str, float]:
    """Rate [Hz] and period error [ms] percentiles of message times ``t`` [s] (arrivals or
    publish instants)."""
    d = np.diff(t)
    err = np.abs(d - PERIOD) * 1e3
    return {
        "rate": (len(t) - 1) / (t[-1] - t[0]),
        "p50": float(np.percentile(err, 50)),
        "p99": float(np.percentile(err, 99)),
        "max": float(err.max()),
    }


def show(name: str, s: dict[str, float]) -> None:
    print(
        f"  {name:<34} rate {s['rate']:7.1f} Hz ({s['rate'] / 1000.0 - 1.0:+.2%}) | "
        f"|period error| p50 {s['p50']:.3f}  p99 {s['p99']:.3f}  max {s['max']:.3f} ms"
    )


def one_round(node: rclpy.node.Node, seconds: float, priority: int | None) -> dict[str, object]:
    """The bare timer, then the graph, measured the same way: their figures by name
    (``priority``: the nodes' realtime_priority; None: their default)."""
    priority_override = {} if priority is None else {"realtime_priority": priority}
    child = subprocess.Popen([sys.executable, __file__, "--timer-child"], env=dict(os.environ))
    try:
        bare = receive(node, {TIMER_TOPIC: Float64MultiArray}, seconds)[TIMER_TOPIC]
    finally:
        child.send_signal(2)
        child.wait(10)
    with tempfile.TemporaryDirectory() as tmp:
        params = write_params(
            Path(tmp) / "params.yaml",
            realtime_overrides(
                plant={"duration": seconds + 30.0, **priority_override},
                controller=priority_override,
            ),
        )
        graph = Graph(params, log_dir=tmp).start()
        try:
            got = receive(
                node,
                {
                    "/effort_controller/commands": Float64MultiArray,
                    "/joint_states": JointState,
                    DIAGNOSTICS_TOPIC: DiagnosticArray,
                },
                seconds,
            )
        finally:
            graph.stop()
    states, commands = got["/joint_states"], got["/effort_controller/commands"]
    counts = loop_counts(got[DIAGNOSTICS_TOPIC].data)
    return {
        "bare": stats(np.array(bare.source)),
        "bare_arrival": stats(np.array(bare.arrival)),
        "states": stats(np.array(states.source)),
        "states_arrival": stats(np.array(states.arrival)),
        "commands": stats(np.array(commands.source)),
        "commands_arrival": stats(np.array(commands.arrival)),
        "counts": counts,
    }


def report(r: dict[str, Any]) -> tuple[float, float]:
    """Print one round; (control rate error, p99 ratio) against the targets."""
    print(" publish instants (DDS source timestamps):")
    show("bare create_timer", r["bare"])
    show("graph: plant loop (states)", r["states"])
    show("graph: controller (commands)", r["commands"])
    print(" arrivals in this process:")
    show("bare create_timer", r["bare_arrival"])
    show("graph: plant loop (states)", r["states_arrival"])
    show("graph: controller (commands)", r["commands_arrival"])
    c = r["counts"]
    on_time = c["on_time_periods"] / c["periods"]
    rate = 1000.0 * on_time
    err = abs(on_time - 1.0)
    ratio = r["states"]["p99"] / r["bare"]["p99"]
    print(
        f" achieved control rate (periods on time, plant's /diagnostics, {c['periods']} "
        f"periods): {rate:.1f} Hz, error {err:.2%} (target <= 0.5 %); not on time: "
        f"{c['periods'] - c['on_time_periods']}, {c['late_commands']} of them under an older "
        f"command; periods the loop missed (woke one or more periods late): "
        f"{c['missed_periods']}; commands published {r['commands']['rate']:.1f} Hz; bare "
        f"timer ticks {r['bare']['rate']:.1f} Hz"
    )
    print(
        f" p99 period error, plant loop / bare timer: {ratio:.2f} (target <= 1.0); commands / "
        f"bare timer {r['commands']['p99'] / r['bare']['p99']:.2f}; arrivals: states "
        f"{r['states_arrival']['p99'] / r['bare_arrival']['p99']:.2f}, commands "
        f"{r['commands_arrival']['p99'] / r['bare_arrival']['p99']:.2f}"
    )
    return err, ratio


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=1, help="rounds (bare timer, then graph)")
    ap.add_argument(
        "--priority",
        type=int,
        default=None,
        help="realtime_priority of plant and controller (SCHED_FIFO for every thread of "
        f"their processes; 0: off; default: the nodes' own, {REALTIME_PRIORITY_DEFAULT})",
    )
    ap.add_argument("--timer-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.timer_child:
        return timer_child()
    rclpy.init()
    node = rclpy.create_node("bench_realtime")
    results = []
    for i in range(args.repeat):
        shown = REALTIME_PRIORITY_DEFAULT if args.priority is None else args.priority
        print(f"round {i + 1} (realtime_priority {shown}):", flush=True)
        results.append(report(one_round(node, args.seconds, args.priority)))
    node.destroy_node()
    rclpy.try_shutdown()
    if args.repeat > 1:
        err = [e for e, _ in results]
        ratio = [q for _, q in results]
        both = sum(e <= 0.005 and q <= 1.0 for e, q in results)
        print(
            f"over {len(results)} rounds: control rate error median {statistics.median(err):.2%} "
            f"(<= 0.5 % in {sum(e <= 0.005 for e in err)}), p99 ratio median "
            f"{statistics.median(ratio):.2f} (<= 1.0 in {sum(q <= 1.0 for q in ratio)}), "
            f"both targets in {both}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Realtime mode at 1 kHz: achieved control rate and period error vs a bare rclpy timer.

Both are measured the same way in this process, by the arrival times of their messages:
  - the graph (plant, trajectory, controller in realtime): /effort_controller/commands (the
    control rate) and /joint_states (the plant loop);
  - baseline: a child process with a bare ``create_timer(0.001)`` publishing a
    Float64MultiArray, spun by the same executor the nodes use (EventsExecutor, spin_once loop).
Prints rate (vs 1000 Hz nominal) and |period - 1 ms| p50/p99/max for both, and the ratios
(targets: rate within 0.5 % of nominal; p99 no worse than the bare timer's).

Usage: python bench/bench_realtime.py [--seconds 5] [--repeat N]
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
from pathlib import Path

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
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from tvsmc_ros.graph import Graph, realtime_overrides, write_params  # noqa: E402
from tvsmc_ros.nodes.common import STREAM_QOS, make_executor  # noqa: E402

TIMER_TOPIC = "/bench/timer"
PERIOD = 1e-3


def timer_child() -> int:
    """Child: a bare 1 kHz rclpy timer publishing a small Float64MultiArray."""
    rclpy.init()
    node = rclpy.create_node("bench_timer")
    pub = node.create_publisher(Float64MultiArray, TIMER_TOPIC, STREAM_QOS)
    node.create_timer(PERIOD, lambda: pub.publish(Float64MultiArray(data=[0.0, 0.0])))
    return spin_bare(node)


def arrivals(
    node: rclpy.node.Node, topics: dict[str, type], seconds: float, warmup: float = 1.0
) -> dict[str, np.ndarray]:
    """Arrival times [s] per topic over ``seconds``, from ``warmup`` after the first message."""
    times: dict[str, list[float]] = {t: [] for t in topics}
    subs = [
        node.create_subscription(
            cls, topic, lambda m, tt=times[topic]: tt.append(time.monotonic()), STREAM_QOS, raw=True
        )
        for topic, cls in topics.items()
    ]
    executor = make_executor()
    executor.add_node(node)
    end = time.monotonic() + 60.0
    while not all(times.values()) and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    start = time.monotonic() + warmup
    stop = start + seconds
    while time.monotonic() < stop:
        executor.spin_once(timeout_sec=0.01)
    executor.remove_node(node)
    for sub in subs:
        node.destroy_subscription(sub)
    out = {}
    for topic, tt in times.items():
        t = np.array(tt)
        out[topic] = t[(t >= start) & (t < stop)]
    return out


def stats(t: np.ndarray) -> dict[str, float]:
    """Rate [Hz] and period error [ms] percentiles of arrival times ``t`` [s]."""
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
        f"{name:<22} rate {s['rate']:8.1f} Hz ({s['rate'] / 1000.0 - 1.0:+.2%} of nominal) | "
        f"|period error| p50 {s['p50']:.3f} ms  p99 {s['p99']:.3f} ms  max {s['max']:.3f} ms"
    )


def one_round(node: rclpy.node.Node, seconds: float, priority: int) -> dict[str, dict[str, float]]:
    """The bare timer, then the graph, measured the same way: their stats by name."""
    child = subprocess.Popen([sys.executable, __file__, "--timer-child"], env=dict(os.environ))
    try:
        bare = stats(arrivals(node, {TIMER_TOPIC: Float64MultiArray}, seconds)[TIMER_TOPIC])
    finally:
        child.send_signal(2)
        child.wait(10)
    with tempfile.TemporaryDirectory() as tmp:
        params = write_params(
            Path(tmp) / "params.yaml",
            realtime_overrides(
                plant={"duration": seconds + 30.0, "realtime_priority": priority},
                controller={"realtime_priority": priority},
            ),
        )
        graph = Graph(params, log_dir=tmp).start()
        try:
            got = arrivals(
                node,
                {"/effort_controller/commands": Float64MultiArray, "/joint_states": JointState},
                seconds,
            )
        finally:
            graph.stop()
    return {
        "bare create_timer": bare,
        "graph plant states": stats(got["/joint_states"]),
        "graph commands": stats(got["/effort_controller/commands"]),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=1, help="rounds (bare timer, then graph)")
    ap.add_argument(
        "--priority",
        type=int,
        default=0,
        help="realtime_priority of the plant loop and the controller (SCHED_FIFO; 0: off)",
    )
    ap.add_argument("--timer-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.timer_child:
        return timer_child()
    rclpy.init()
    node = rclpy.create_node("bench_realtime")
    rounds = []
    for i in range(args.repeat):
        r = one_round(node, args.seconds, args.priority)
        rounds.append(r)
        if args.repeat > 1:
            print(f"round {i + 1}:", flush=True)
        for name, st in r.items():
            show(name, st)
        ctl, bare = r["graph commands"], r["bare create_timer"]
        print(
            f"rate error: graph {abs(ctl['rate'] / 1000.0 - 1.0):.2%} (target <= 0.5 %), "
            f"bare timer {abs(bare['rate'] / 1000.0 - 1.0):.2%}"
        )
        print(f"p99 ratio graph / bare timer: {ctl['p99'] / bare['p99']:.2f} (target <= 1.0)")
    node.destroy_node()
    rclpy.try_shutdown()
    if args.repeat > 1:
        err = [abs(r["graph commands"]["rate"] / 1000.0 - 1.0) for r in rounds]
        ratio = [r["graph commands"]["p99"] / r["bare create_timer"]["p99"] for r in rounds]
        both = sum(e <= 0.005 and q <= 1.0 for e, q in zip(err, ratio, strict=True))
        print(
            f"over {len(rounds)} rounds: graph rate error median {statistics.median(err):.2%} "
            f"(<= 0.5 % in {sum(e <= 0.005 for e in err)}), p99 ratio median "
            f"{statistics.median(ratio):.2f} (<= 1.0 in {sum(q <= 1.0 for q in ratio)}), "
            f"both targets in {both}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Lockstep closed-loop steps/s across processes vs a raw rclpy ping-pong (same run).

Baseline: two processes, JointState out / Float64MultiArray back, both on the same executor
the nodes use (EventsExecutor driven by spin_once loops). Then the real graph (plant,
trajectory, controller) runs the paper scenario in lockstep; its rate comes from the plant's
"done after N steps in X wall s" line. Prints both figures, the ratio and the real-time factor
at the 1 kHz control rate (targets: >= 70 % of the ping-pong, >= 2x real time).

Usage: python bench/bench_lockstep.py [--round-trips 3000] [--duration 3.0] [--repeat 2]
DDS stays on localhost (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); ROS_DOMAIN_ID defaults to 218.
"""

from __future__ import annotations

import argparse
import os
import re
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

from tvsmc_ros.graph import Graph, write_params  # noqa: E402

PING, PONG = "/bench/ping", "/bench/pong"


def pong() -> int:
    """Child: answer every JointState with a Float64MultiArray (the controller's shape)."""
    import rclpy
    from baseline import spin_bare
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from tvsmc_ros.nodes.common import STREAM_QOS

    rclpy.init()
    node = rclpy.create_node("bench_pong")
    pub = node.create_publisher(Float64MultiArray, PONG, STREAM_QOS)

    def answer(msg: JointState) -> None:
        pub.publish(Float64MultiArray(data=list(msg.position)))

    node.create_subscription(JointState, PING, answer, STREAM_QOS)
    return spin_bare(node)


def ping_pong(round_trips: int) -> float:
    """Round trips/s of the raw ping-pong (child process answers)."""
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from tvsmc_ros.nodes.common import STREAM_QOS, make_executor

    child = subprocess.Popen([sys.executable, __file__, "--pong"], env=dict(os.environ))
    rclpy.init()
    node = rclpy.create_node("bench_ping")
    pub = node.create_publisher(JointState, PING, STREAM_QOS)
    got = [0]
    node.create_subscription(
        Float64MultiArray, PONG, lambda m: got.__setitem__(0, got[0] + 1), STREAM_QOS
    )
    executor = make_executor()
    executor.add_node(node)

    def send(k: int) -> None:
        msg = JointState(
            name=["joint1", "joint2"],
            position=[1.0, float(k)],
            velocity=[0.0, 0.0],
            effort=[0.0, 0.0],
        )
        msg.header.stamp.nanosec = k
        pub.publish(msg)

    deadline = time.monotonic() + 30.0
    while (pub.get_subscription_count() < 1) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    while got[0] == 0 and time.monotonic() < deadline:  # the answer path is matched too
        send(0)
        end = time.monotonic() + 0.2
        while got[0] == 0 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
    got[0] = 0
    t0 = time.monotonic()
    for k in range(round_trips):
        send(k)
        while got[0] <= k:
            executor.spin_once(timeout_sec=0.5)
    rate = round_trips / (time.monotonic() - t0)
    end = time.monotonic() + 0.3  # let the last answer settle before stopping the child
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    child.send_signal(2)
    child.wait(10)
    node.destroy_node()
    rclpy.try_shutdown()
    return rate


def graph_rate(duration: float, clock_period: float | None = None) -> float:
    """Lockstep steps/s of the three-node graph over ``duration`` simulated seconds."""
    plant: dict[str, float] = {"duration": duration}
    if clock_period is not None:
        plant["clock_period"] = clock_period
    with tempfile.TemporaryDirectory() as tmp:
        params = write_params(Path(tmp) / "params.yaml", {"plant": plant})
        graph = Graph(params, log_dir=tmp).start()
        try:
            code = graph.wait("plant", timeout=120.0)
        finally:
            graph.stop()
        log = graph.log("plant")
    m = re.search(r"done after (\d+) steps .* in ([\d.]+) wall s", log)
    if code != 0 or m is None:
        raise RuntimeError(f"plant failed (exit {code}):\n{log}")
    return int(m.group(1)) / float(m.group(2))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--round-trips", type=int, default=3000)
    ap.add_argument("--duration", type=float, default=3.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument(
        "--clock-period",
        type=float,
        default=None,
        help="plant clock_period [s] (default: params.yaml's, /clock every step)",
    )
    ap.add_argument("--pong", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.pong:
        return pong()
    raw, closed = [], []
    for i in range(args.repeat):
        raw.append(ping_pong(args.round_trips))
        closed.append(graph_rate(args.duration, args.clock_period))
        print(
            f"run {i + 1}: raw ping-pong {raw[-1]:8.0f} round trips/s | "
            f"lockstep graph {closed[-1]:8.0f} steps/s",
            flush=True,
        )
    best_raw, best_graph = max(raw), max(closed)
    print(f"raw ping-pong (best of {args.repeat}): {best_raw:.0f} round trips/s")
    print(
        f"lockstep graph (best of {args.repeat}): {best_graph:.0f} steps/s "
        f"= {best_graph / 1000.0:.2f}x real time at 1 kHz (target >= 2x)"
    )
    print(f"ratio graph / raw ping-pong: {best_graph / best_raw:.1%} (target >= 70 %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

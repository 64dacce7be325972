"""Lockstep closed-loop steps/s across processes vs a raw rclpy ping-pong (same run).

Baseline: two processes, JointState out / Float64MultiArray back, both on the same executor
the nodes use (EventsExecutor driven by spin_once loops). Then the real graph (plant,
trajectory, controller) runs the paper scenario in lockstep; its rate comes from the plant's
"done after N steps in X wall s" line. Prints both figures, the ratio and the real-time factor
at the 1 kHz control rate (targets: >= 70 % of the ping-pong, >= 2x real time).

Floor (measured in every round; ``--no-floor`` skips it): the graph's message pattern with
nothing else, in bare rclpy (no node code in the loop, no computation): a parent publishes a
JointState and a /clock per step and waits for the answer; a child with ``use_sim_time`` (so
its clock subscribes /clock, as the controller's does) answers each state with a command and a
diagnostics Float64MultiArray; a third process with ``use_sim_time`` does nothing but take
/clock (the trajectory node's share). The messages are made once by the nodes' own encoders and
published as bytes, with the nodes' QoS profiles. The graph cannot beat this figure; the ratio
floor / ping-pong is the best that any node code could reach on this machine with the topics
the issue asks for.

Each round also prints the CPU time the VM's host stole during it (/proc/stat): rounds with
seconds of steal measure the host, not this code.

Usage: python bench/bench_lockstep.py [--round-trips 3000] [--duration 3.0] [--repeat 2]
                                      [--no-floor] [--clock-period 0.01]
DDS stays on localhost (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); ROS_DOMAIN_ID defaults to 218.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", "218")
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p
)
sys.path.insert(0, str(REPO))

from tvsmc_ros.graph import Graph, write_params  # noqa: E402

PING, PONG = "/bench/ping", "/bench/pong"


def steal_s() -> float:
    """CPU time stolen from this VM by its host so far, all CPUs [s] (/proc/stat; 0 if none).
    Printed per round: on a shared host a round with seconds of steal measures the host."""
    try:
        with open("/proc/stat", encoding="ascii") as fh:
            fields = fh.readline().split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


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


def _lockstep(
    executor: Any, send: Callable[[int], None], got: list[int], matched: Callable[[], bool], n: int
) -> float:
    """Once ``matched()`` and one answer came back, ``n`` lockstep round trips (``send(k)``,
    then spin until ``got[0]`` counts answer k); their rate [1/s]."""
    deadline = time.monotonic() + 30.0
    while not matched() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    while got[0] == 0 and time.monotonic() < deadline:  # the answer path is matched too
        send(0)
        end = time.monotonic() + 0.2
        while got[0] == 0 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
    got[0] = 0
    t0 = time.monotonic()
    for k in range(n):
        send(k)
        while got[0] <= k:
            executor.spin_once(timeout_sec=0.5)
    return n / (time.monotonic() - t0)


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

    rate = _lockstep(executor, send, got, lambda: pub.get_subscription_count() >= 1, round_trips)
    end = time.monotonic() + 0.3  # let the last answer settle before stopping the child
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    child.send_signal(2)
    child.wait(10)
    node.destroy_node()
    rclpy.try_shutdown()
    return rate


FLOOR_STATE, FLOOR_CMD, FLOOR_DIAG = "/bench/state", "/bench/cmd", "/bench/diag"


def _floor_bytes() -> dict[str, bytes]:
    """The floor's messages, made once by the nodes' own encoders, so that they are the bytes
    the graph sends (2 joints; the controller's 16 diagnostics rows and layout labels)."""
    import numpy as np

    from tvsmc_ros.analysis.series import KNOWN_FIELDS as fields  # RTVSMC's diagnostics rows
    from tvsmc_ros.nodes.messages import CommandCodec, StateCodec, clock_bytes, diagnostics_bytes

    t_ns, joints, two = 12_345_000_000, ["joint1", "joint2"], np.array([0.1, 0.2])
    return {
        "state": StateCodec(joints).encode(t_ns, two, two, two),
        "clock": clock_bytes(t_ns),
        "cmd": CommandCodec(len(joints)).encode(t_ns, two),
        "diag": diagnostics_bytes(
            t_ns, "rtvsmc", joints, dict.fromkeys(fields, two), ["gravity=printed"]
        ),
    }


def floor_child(role: str) -> int:
    """Child of the floor: ``controller`` answers each state with a command and diagnostics;
    ``trajectory`` only has a sim-time clock (it takes /clock)."""
    import rclpy
    from baseline import spin_bare
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from tvsmc_ros.nodes.common import STREAM_PUB_QOS, STREAM_QOS

    rclpy.init()
    node = rclpy.create_node(
        f"floor_{role}", parameter_overrides=[Parameter("use_sim_time", value=True)]
    )
    if role == "controller":
        raw = _floor_bytes()
        cmd = node.create_publisher(Float64MultiArray, FLOOR_CMD, STREAM_PUB_QOS)
        diag = node.create_publisher(Float64MultiArray, FLOOR_DIAG, STREAM_PUB_QOS)

        def answer(_data: bytes) -> None:
            cmd.publish(raw["cmd"])
            diag.publish(raw["diag"])

        node.create_subscription(JointState, FLOOR_STATE, answer, STREAM_QOS, raw=True)
    return spin_bare(node)


def floor_rate(steps: int) -> float:
    """Steps/s of the message-pattern floor (see the module docstring)."""
    import rclpy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from tvsmc_ros.nodes.common import CLOCK_PUB_QOS, STREAM_PUB_QOS, STREAM_QOS, make_executor

    children = [
        subprocess.Popen([sys.executable, __file__, "--floor-child", role], env=dict(os.environ))
        for role in ("controller", "trajectory")
    ]
    raw = _floor_bytes()
    rclpy.init()
    node = rclpy.create_node("floor_plant")
    state = node.create_publisher(JointState, FLOOR_STATE, STREAM_PUB_QOS)
    clock = node.create_publisher(Clock, "/clock", CLOCK_PUB_QOS)
    got = [0]
    node.create_subscription(
        Float64MultiArray,
        FLOOR_CMD,
        lambda _d: got.__setitem__(0, got[0] + 1),
        STREAM_QOS,
        raw=True,
    )
    executor = make_executor()
    executor.add_node(node)

    def send(_k: int) -> None:
        state.publish(raw["state"])  # the state first, as the plant does
        clock.publish(raw["clock"])

    rate = _lockstep(executor, send, got, lambda: clock.get_subscription_count() >= 2, steps)
    for child in children:
        child.send_signal(2)
    for child in children:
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
    ap.add_argument(
        "--no-floor", action="store_true", help="skip the message-pattern floor measurement"
    )
    ap.add_argument("--pong", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--floor-child", choices=("controller", "trajectory"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.pong:
        return pong()
    if args.floor_child:
        return floor_child(args.floor_child)
    raw, floor, closed = [], [], []
    for i in range(args.repeat):
        stolen = steal_s()
        raw.append(ping_pong(args.round_trips))
        if not args.no_floor:
            floor.append(floor_rate(args.round_trips))
        closed.append(graph_rate(args.duration, args.clock_period))
        floor_txt = "" if args.no_floor else f" | message-pattern floor {floor[-1]:8.0f} steps/s"
        print(
            f"run {i + 1}: raw ping-pong {raw[-1]:8.0f} round trips/s{floor_txt} | "
            f"lockstep graph {closed[-1]:8.0f} steps/s = {closed[-1] / raw[-1]:6.1%} of this "
            f"round's ping-pong | CPU steal {steal_s() - stolen:.2f} s",
            flush=True,
        )
    best_raw, best_graph = max(raw), max(closed)
    print(f"raw ping-pong (best of {args.repeat}): {best_raw:.0f} round trips/s")
    if floor:
        best_floor = max(floor)
        print(
            f"message-pattern floor (best of {args.repeat}): {best_floor:.0f} steps/s "
            f"= {best_floor / best_raw:.1%} of the ping-pong (the most any node code could reach)"
        )
    print(
        f"lockstep graph (best of {args.repeat}): {best_graph:.0f} steps/s "
        f"= {best_graph / 1000.0:.2f}x real time at 1 kHz (target >= 2x)"
    )
    print(f"ratio graph / raw ping-pong: {best_graph / best_raw:.1%} (target >= 70 %)")
    per_round = sorted(g / r for g, r in zip(closed, raw, strict=True))
    met = sum(x >= 0.70 for x in per_round)
    print(
        f"per round (graph / the same round's ping-pong): median {statistics.median(per_round):.1%}"
        f", range {per_round[0]:.1%}-{per_round[-1]:.1%}, >= 70 % in {met} of {len(per_round)}"
        " (the machine's speed drifts between rounds: both figures matter)"
    )
    if floor:
        print(f"ratio graph / floor: {best_graph / best_floor:.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

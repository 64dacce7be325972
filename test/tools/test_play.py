"""``tvsmc play`` republishes a bag's exact bytes, in order and on time, to a subscriber process."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from tvsmc_ros.bag.metadata import OfferedQos
from tvsmc_ros.bag.writer import BagWriter
from tvsmc_ros.hang_report import native_stacks

STORE = get_typestore(Stores.ROS2_JAZZY)
JS, FA = "sensor_msgs/msg/JointState", "std_msgs/msg/Float64MultiArray"
T0 = 5 * 10**9
PERIOD_NS = 20_000_000

# Subscriber process: raw subscriptions to argv topics (name=pkg/msg/Type ...), records
# (topic, hex bytes, monotonic ns) until `expected` messages came (or 30 s), lingers 0.3 s for
# strays, writes JSON to argv[1].
SUBSCRIBER = textwrap.dedent(
    """
    import faulthandler, importlib, json, os, sys, time
    # a hang (D11: seen once here, in CI of session 7) ends with every thread's stack on stderr,
    # before the test's 60 s wait runs out; the normal run ends within ~32 s
    faulthandler.dump_traceback_later(50, exit=True)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    out, expected, specs = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    rclpy.init()
    node = rclpy.create_node("test_subscriber")
    got = []
    for spec in specs:
        topic, type_name = spec.split("=")
        pkg, _, name = type_name.split("/")
        cls = getattr(importlib.import_module(pkg + ".msg"), name)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(
            cls, topic, lambda d, t=topic: got.append((t, d.hex(), time.monotonic_ns())), qos,
            raw=True)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    print("ready", flush=True)
    deadline = time.monotonic() + 30
    while len(got) < expected and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    with open(out, "w") as fh:
        json.dump(got, fh)
    # Done: leave without the interpreter's finalization, where the garbage collector
    # destroyed the node after rclpy.shutdown() and Fast DDS's participant teardown
    # busy-waited for good (D11, native stack in session 13's CI).
    sys.stdout.flush()
    os._exit(0)
    """
)


def make_bag(path: Path, n: int) -> list[tuple[str, bytes, int]]:
    t = STORE.types
    msgs = []
    with BagWriter(path) as w:
        w.add_topic("/joint_states", JS, [OfferedQos()])
        w.add_topic("/cmd", FA, [OfferedQos(depth=1)])
        for k in range(n):
            js = t[JS](
                header=t["std_msgs/msg/Header"](
                    stamp=t["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id=""
                ),
                name=["j"],
                position=np.array([float(k)]),
                velocity=np.array([]),
                effort=np.array([]),
            )
            layout = t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
            cmd = t[FA](layout=layout, data=np.array([-float(k)]))
            log = T0 + k * PERIOD_NS
            for topic, data, lt in (
                ("/joint_states", bytes(STORE.serialize_cdr(js, JS)), log),
                ("/cmd", bytes(STORE.serialize_cdr(cmd, FA)), log + PERIOD_NS // 2),
            ):
                w.write(topic, data, lt)
                msgs.append((topic, data, lt))
    return msgs


def start_subscriber(env, out: Path, expected: int, *specs: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, "-c", SUBSCRIBER, str(out), str(expected), *specs],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    return proc


def play(env, *args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tvsmc_ros.tools.cli", "play", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def received(sub: subprocess.Popen[str], out: Path) -> list[tuple[str, bytes, int]]:
    try:
        _, err = sub.communicate(timeout=40)
    except subprocess.TimeoutExpired:
        # D11: still running 8 s after its loop's end: its native stacks (a busy loop below
        # Python was seen) before its own 50 s dump of the Python stacks ends it
        stacks = native_stacks(sub.pid)
        _, err = sub.communicate(timeout=30)
        err = stacks + err
    assert sub.returncode == 0, err
    return [(t, bytes.fromhex(h), ns) for t, h, ns in json.loads(out.read_text())]


def test_play_same_bytes_in_order_with_timing_and_clock(ros_env, tmp_path: Path) -> None:
    n, rate = 40, 2.0
    sent = make_bag(tmp_path / "bag", n)
    out = tmp_path / "got.json"
    specs = ("/joint_states=" + JS, "/cmd=" + FA, "/clock=rosgraph_msgs/msg/Clock")
    sub = start_subscriber(ros_env, out, 2 * n + 2 * n, *specs)
    # --wait-subscribers sees the player's writers match; the subscriber's readers may match them
    # a little later, and what a reader gets before that comes late through a repair: --delay
    # (what a user of ros2 bag play does too) lets both sides match before the first sample.
    res = play(
        ros_env,
        str(tmp_path / "bag"),
        "--rate",
        str(rate),
        "--clock",
        "--wait-subscribers",
        "20",
        "--delay",
        "0.5",
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[-1] == f"played {2 * n} messages"
    got = received(sub, out)
    # Per topic, the exact bytes in the recorded order, none lost (DDS orders the samples of
    # one writer; across topics the receiver's executor may take two ready samples in either
    # order, so the order across topics is checked through the timing below).
    for topic in ("/joint_states", "/cmd"):
        assert [d for t, d, _ in got if t == topic] == [d for t, d, _ in sent if t == topic]
    # timing: receive offsets follow log-time offsets / rate, message by message
    pairs = [
        (ns, lt)
        for topic in ("/joint_states", "/cmd")
        for (_, _, ns), (_, _, lt) in zip(
            [g for g in got if g[0] == topic], [m for m in sent if m[0] == topic], strict=True
        )
    ]
    # Each message's receive time minus its log time / rate is the same constant for a player
    # that follows the timing; the constant is their median, not the first message's value: a
    # first sample may reach a freshly matched reader late (CI 2026-12-15: 144 ms, which put
    # every other message 144 ms "off" when measured from it).
    lag = [ns / 1e9 - lt / 1e9 / rate for ns, lt in pairs]
    lag0 = float(np.median(lag))
    errors = [abs(d - lag0) for d in lag]
    # Timing is followed: the median error is small and 90 % of the messages are within 50 ms
    # (a player ignoring the timing spreads them over the 0.4 s span: median error ~0.1 s). A
    # single scheduling stall of the 2-core machine may delay a message or two by more.
    errors.sort()
    assert errors[len(errors) // 2] < 0.02, errors
    assert errors[int(0.9 * len(errors))] < 0.05, errors
    clocks = [
        STORE.deserialize_cdr(d, "rosgraph_msgs/msg/Clock").clock
        for t, d, _ in got
        if t == "/clock"
    ]
    assert [c.sec * 10**9 + c.nanosec for c in clocks] == [lt for _, _, lt in sent]


def test_play_topic_filter_and_loop(ros_env, tmp_path: Path) -> None:
    n = 10
    sent = make_bag(tmp_path / "bag", n)
    out = tmp_path / "got.json"
    sub = start_subscriber(ros_env, out, 3 * n, "/joint_states=" + JS, "/cmd=" + FA)
    player = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tvsmc_ros.tools.cli",
            "play",
            str(tmp_path / "bag"),
            "--topics",
            "/cmd",
            "--loop",
            "--rate",
            "10",
            "--wait-subscribers",
            "20",
        ],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        got = received(sub, out)
    finally:
        player.send_signal(signal.SIGINT)
        pout, perr = player.communicate(timeout=30)
    assert player.returncode == 0, perr
    assert pout.splitlines()[-1].startswith("played ")
    cmd_bytes = [d for t, d, _ in sent if t == "/cmd"]
    assert {t for t, _, _ in got} == {"/cmd"}
    assert [d for _, d, _ in got][: 3 * n] == (cmd_bytes * 3)


@pytest.mark.parametrize("case", ["missing", "not_mcap", "killed", "unknown_topic"])
def test_bad_bag_one_line_error(ros_env, tmp_path: Path, case: str) -> None:
    bag = tmp_path / "bag"
    extra: list[str] = []
    if case == "not_mcap":
        bag.mkdir()
        (bag / "bag_0.mcap").write_bytes(b"\x89MCAP0\r\n" + b"garbage" * 50)
    elif case == "killed":
        w = BagWriter(tmp_path / "live")
        w.add_topic("/cmd", FA)
        w.write("/cmd", bytes(4 + 4 + 4 + 4 + 4), 1)
        w.flush()
        bag.mkdir()
        (bag / "bag_0.mcap").write_bytes((tmp_path / "live" / "live_0.mcap").read_bytes())
        w.abort()
    elif case == "unknown_topic":
        make_bag(bag, 2)
        extra = ["--topics", "/nope"]
    res = play(ros_env, str(bag), *extra)
    assert res.returncode == 1
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert res.stderr.startswith("tvsmc play: error: ")
    assert "Traceback" not in res.stderr

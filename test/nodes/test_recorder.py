"""The recorder node in its own process records a publisher process over real DDS."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from tvsmc_ros.bag.schemas import type_hash

STORE = get_typestore(Stores.ROS2_JAZZY)
JS_TOPIC, CMD_TOPIC = "/joint_states", "/effort_controller/commands"
CLOCK0_NS = 1_000 * 10**9

# A publisher process: waits for the recorder, publishes N JointState + N Float64MultiArray at a
# given rate (optionally /clock before each pair), waits for acknowledgements and exits.
PUBLISHER = textwrap.dedent(
    """
    import os, sys, time
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    n_msgs, rate, with_clock = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3] == "1"
    rclpy.init()
    node = rclpy.create_node("test_publisher")
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pj = node.create_publisher(JointState, "/joint_states", qos)
    pc = node.create_publisher(Float64MultiArray, "/effort_controller/commands", qos)
    pk = node.create_publisher(Clock, "/clock", qos) if with_clock else None
    pubs = [pj, pc] + ([pk] if pk else [])
    deadline = time.monotonic() + 30
    while min(p.get_subscription_count() for p in pubs) < 1:
        if time.monotonic() > deadline:
            sys.exit("no subscriber")
        time.sleep(0.01)

    def clock(k):
        msg = Clock()
        t = 1000 * 10**9 + k * 10**6
        msg.clock.sec, msg.clock.nanosec = t // 10**9, t % 10**9
        pk.publish(msg)

    if pk:
        clock(0)
    time.sleep(1.0)  # discovered by the writer is not yet matched by the reader
    t0 = time.monotonic()
    for k in range(n_msgs):
        if pk:
            clock(k)
        js = JointState(name=["joint1", "joint2"], position=[0.001 * k, -0.002 * k],
                        velocity=[float(k), 1.0], effort=[0.5, -0.5])
        js.header.stamp.sec, js.header.stamp.nanosec = k // 1000, (k % 1000) * 1_000_000
        pj.publish(js)
        cmd = Float64MultiArray(data=[float(k), -float(k)])
        cmd.layout.dim = [MultiArrayDimension(label="joint", size=2, stride=2)]
        pc.publish(cmd)
        wait = t0 + (k + 1) / rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
    ok = all(p.wait_for_all_acked(Duration(seconds=5)) for p in pubs)
    print(f"published {n_msgs} acked={ok}", flush=True)
    os._exit(0)  # no teardown by the interpreter's finalization (D11: it can hang in Fast DDS)
    """
)


def start_recorder(env: dict[str, str], *params: str) -> subprocess.Popen[str]:
    args = [sys.executable, "-m", "tvsmc_ros.nodes.recorder", "--ros-args"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(
        args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def publish(env: dict[str, str], n: int, rate: float, clock: bool = False) -> None:
    out = subprocess.run(
        [sys.executable, "-c", PUBLISHER, str(n), str(rate), "1" if clock else "0"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert f"published {n} acked=True" in out.stdout


def stop(proc: subprocess.Popen[str], sig: int) -> tuple[str, str]:
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    return out, err


def check_bag(bag: Path, n: int) -> tuple[list[int], list[int]]:
    """Asserts on a recorded bag; returns the /joint_states log and publish times."""
    with Reader(bag) as r:
        topics = {c.topic: c for c in r.connections}
        assert set(topics) >= {JS_TOPIC, CMD_TOPIC}
        assert topics[JS_TOPIC].msgcount == n and topics[CMD_TOPIC].msgcount == n
        assert topics[CMD_TOPIC].ext.offered_qos_profiles[0].reliability.name == "RELIABLE"
        js, cmd = [], []
        for con, t, raw in r.messages(connections=[topics[JS_TOPIC], topics[CMD_TOPIC]]):
            msg = STORE.deserialize_cdr(raw, con.msgtype)
            (js if con.topic == JS_TOPIC else cmd).append((t, msg))
    assert [m.data.tolist() for _, m in cmd] == [[float(k), -float(k)] for k in range(n)]
    assert [m.layout.dim[0].label for _, m in cmd] == ["joint"] * n
    assert [m.position.tolist() for _, m in js] == [[0.001 * k, -0.002 * k] for k in range(n)]
    assert [(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in js] == [
        (k // 1000, (k % 1000) * 1_000_000) for k in range(n)
    ]
    with open(next(bag.glob("*_0.mcap")), "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        decoded = [
            (ch.topic, msg.log_time, msg.publish_time, ros)
            for _, ch, msg, ros in reader.iter_decoded_messages(topics=[JS_TOPIC, CMD_TOPIC])
        ]
        stats = reader.get_summary().statistics  # type: ignore[union-attr]
    assert len(decoded) == 2 * n
    assert [list(r.data) for tp, _, _, r in decoded if tp == CMD_TOPIC] == [
        [float(k), -float(k)] for k in range(n)
    ]
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert doc["version"] == 9 and doc["storage_identifier"] == "mcap"
    assert doc["ros_distro"] == "jazzy"
    assert doc["message_count"] == stats.message_count
    assert doc["starting_time"]["nanoseconds_since_epoch"] == stats.message_start_time
    assert doc["duration"]["nanoseconds"] == stats.message_end_time - stats.message_start_time
    meta = {t["topic_metadata"]["name"]: t for t in doc["topics_with_message_count"]}
    assert meta[JS_TOPIC]["message_count"] == n and meta[CMD_TOPIC]["message_count"] == n
    assert meta[JS_TOPIC]["topic_metadata"]["type"] == "sensor_msgs/msg/JointState"
    assert meta[JS_TOPIC]["topic_metadata"]["type_description_hash"] == type_hash(
        "sensor_msgs/msg/JointState"
    )
    assert doc["relative_file_paths"] == [f"{bag.name}_0.mcap"]
    js_times = [(lt, pt) for tp, lt, pt, _ in decoded if tp == JS_TOPIC]
    return [lt for lt, _ in js_times], [pt for _, pt in js_times]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_records_every_message_and_closes_on_signal(ros_env, tmp_path: Path, sig: int) -> None:
    n, rate = 300, 300.0
    bag = tmp_path / "run"
    params = [f"output:={bag}"]
    if sig == signal.SIGTERM:  # the default (events) executor, an include list
        params.append(f"topics:=[{JS_TOPIC},{CMD_TOPIC}]")
    else:  # the single-threaded executor: publish times and sequence from MessageInfo
        params.append("executor:=single")
    rec = start_recorder(ros_env, *params)
    try:
        publish(ros_env, n, rate)
    finally:
        out, err = stop(rec, sig)
    assert out.splitlines()[0].startswith("recorder: recording")
    assert f"{JS_TOPIC}={n}" in out.splitlines()[-1]
    assert f"{CMD_TOPIC}={n}" in out.splitlines()[-1]
    log_times, pub_times = check_bag(bag, n)
    if sig == signal.SIGTERM:
        assert pub_times == log_times
    else:
        assert all(0 < lt - pt < 10**9 for lt, pt in zip(log_times, pub_times, strict=True))
    spread_s = (log_times[-1] - log_times[0]) / 1e9
    assert 0.5 * (n - 1) / rate < spread_s < 5.0 * (n - 1) / rate
    if sig == signal.SIGTERM:
        with Reader(bag) as r:
            assert {c.topic for c in r.connections} == {JS_TOPIC, CMD_TOPIC}


def test_use_sim_time_log_times_follow_clock(ros_env, tmp_path: Path) -> None:
    n = 100
    bag = tmp_path / "sim"
    rec = start_recorder(ros_env, f"output:={bag}", "use_sim_time:=true")
    try:
        publish(ros_env, n, 200.0, clock=True)
    finally:
        stop(rec, signal.SIGINT)
    log_times, _ = check_bag(bag, n)
    assert all(CLOCK0_NS <= t <= CLOCK0_NS + n * 10**6 for t in log_times)
    with Reader(bag) as r:
        assert "/clock" in {c.topic for c in r.connections}


def test_refuses_existing_output_and_bad_parameters(ros_env, tmp_path: Path) -> None:
    bag = tmp_path / "exists"
    bag.mkdir()
    (bag / "keep").write_text("x")
    bad = (
        [f"output:={bag}"],
        [f"output:={tmp_path / 'n'}", "flush_period:=0.0"],
        [f"output:={tmp_path / 'n'}", "drain_timeout:=-1.0"],
        [f"output:={tmp_path / 'n'}", "drain_timeout:=5.0"],  # past half the stop deadline
    )
    for params in bad:
        rec = start_recorder(ros_env, *params)
        out, err = rec.communicate(timeout=30)
        assert rec.returncode == 2  # cannot start (tvsmc_ros.nodes.process)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and "refused" in lines[0], err
        assert "Traceback" not in err
    assert [p.name for p in bag.iterdir()] == ["keep"]
    assert not (tmp_path / "n").exists()


# A publisher with the nodes' stream profile (transient local): publishes N JointStates before
# anyone subscribes, then waits until a subscriber has acknowledged them.
EARLY_PUBLISHER = textwrap.dedent(
    """
    import os, sys, time
    import rclpy
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState
    from tvsmc_ros.nodes.common import STREAM_PUB_QOS

    n_msgs = int(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node("early_publisher")
    pub = node.create_publisher(JointState, "/joint_states", STREAM_PUB_QOS)
    for k in range(n_msgs):
        js = JointState(name=["joint1", "joint2"], position=[0.001 * k, 0.0],
                        velocity=[0.0, 0.0], effort=[])
        js.header.stamp.sec, js.header.stamp.nanosec = k // 1000, (k % 1000) * 1_000_000
        pub.publish(js)
    print("published", flush=True)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    ok = pub.wait_for_all_acked(Duration(seconds=10))
    print(f"acked={ok}", flush=True)
    time.sleep(0.5)
    os._exit(0)  # no teardown by the interpreter's finalization (D11: it can hang in Fast DDS)
    """
)


def test_a_late_recorder_gets_what_the_stream_publishers_sent_before_it_matched(
    ros_env, tmp_path: Path
) -> None:
    """D17: the nodes' stream publishers are transient local and the recorder asks for it when
    every publisher offers it, so samples published before the match are in the bag.

    D18: n fills the history (1000) so that the recorder is still taking the burst when the
    publisher's writer reports every sample acknowledged and the test stops it at once; without
    the drain after the stop signal the tail was lost in 5 of 6 runs (59-88 samples)."""
    n = 999
    pub = subprocess.Popen(
        [sys.executable, "-c", EARLY_PUBLISHER, str(n)],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert pub.stdout is not None
        assert pub.stdout.readline().strip() == "published"
        bag = tmp_path / "late"
        rec = start_recorder(ros_env, f"output:={bag}", f"topics:=[{JS_TOPIC}]")
        try:
            assert pub.stdout.readline().strip() == "acked=True"
        finally:
            stop(rec, signal.SIGINT)
    finally:
        out, err = pub.communicate(timeout=30)
    assert pub.returncode == 0, err
    with Reader(bag) as r:
        (con,) = [c for c in r.connections if c.topic == JS_TOPIC]
        assert con.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        stamps = [
            STORE.deserialize_cdr(raw, con.msgtype).header.stamp.nanosec
            for _, _, raw in r.messages(connections=[con])
        ]
    assert stamps == [k * 1_000_000 for k in range(n)]

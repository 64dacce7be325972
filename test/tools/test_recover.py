"""``tvsmc recover`` on the bag of a recorder process SIGKILLed mid-run, and on hostile input."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.records import Message
from mcap.stream_reader import StreamReader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

STORE = get_typestore(Stores.ROS2_JAZZY)
CMD = "/effort_controller/commands"

PUBLISHER = textwrap.dedent(
    """
    import os, signal, sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    n_msgs, rate = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    # The test ends this script with SIGTERM: leave at once, between two publishes, with no
    # teardown by the interpreter's finalization (D11: it can hang in Fast DDS).
    signal.signal(signal.SIGTERM, lambda *_: os._exit(0))
    node = rclpy.create_node("test_publisher")
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pj = node.create_publisher(JointState, "/joint_states", qos)
    pc = node.create_publisher(Float64MultiArray, "/effort_controller/commands", qos)
    while min(pj.get_subscription_count(), pc.get_subscription_count()) < 1:
        time.sleep(0.01)
    time.sleep(1.0)  # the reader must match the writer too (loaded machines)
    print("publishing", flush=True)
    t0 = time.monotonic()
    for k in range(n_msgs):
        pj.publish(JointState(name=["joint1"], position=[0.001 * k]))
        pc.publish(Float64MultiArray(data=[float(k), -float(k)]))
        wait = t0 + (k + 1) / rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
    os._exit(0)
    """
)


def tvsmc(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tvsmc_ros.tools.cli", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def flushed_messages(mcap: Path) -> int:
    """Messages in the complete records of a killed MCAP file, by the mcap library alone."""
    n = 0
    with open(mcap, "rb") as fh:
        try:
            for record in StreamReader(fh, validate_crcs=True).records:
                n += isinstance(record, Message)
        except Exception:  # noqa: BLE001 - the killed file ends in a broken record
            pass
    return n


def test_recover_after_sigkill(ros_env, tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    rec = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tvsmc_ros.nodes.recorder",
            "--ros-args",
            "-p",
            f"output:={bag}",
            "-p",
            "flush_period:=0.2",
        ],
        env=ros_env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    pub = subprocess.Popen(
        [sys.executable, "-c", PUBLISHER, "5000", "500"],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert pub.stdout is not None and pub.stdout.readline().strip() == "publishing"
        time.sleep(2.0)
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=10)
    finally:
        pub.send_signal(signal.SIGTERM)
        pub.wait(timeout=20)
        if rec.poll() is None:
            rec.kill()
    mcap = bag / "killed_0.mcap"
    assert not (bag / "metadata.yaml").exists()
    flushed = flushed_messages(mcap)
    assert flushed > 200
    with pytest.raises(Exception):  # noqa: B017 - rosbags refuses the killed bag as it is
        Reader(bag).open()
    out = tvsmc("recover", str(bag), "--out", str(tmp_path / "fixed"))
    assert out.returncode == 0, out.stderr
    assert "recovered" in out.stdout
    with Reader(tmp_path / "fixed") as r:
        assert r.message_count >= flushed
        values = {CMD: [], "/joint_states": []}
        for con, _, raw in r.messages():
            msg = STORE.deserialize_cdr(raw, con.msgtype)
            values[con.topic].append(msg.data.tolist() if con.topic == CMD else msg.position[0])
    m = len(values[CMD])
    assert values[CMD] == [[float(k), -float(k)] for k in range(m)]
    assert values["/joint_states"] == pytest.approx(
        [0.001 * k for k in range(len(values["/joint_states"]))]
    )
    assert abs(m - len(values["/joint_states"])) <= 5
    before = mcap.read_bytes()
    in_place = tvsmc("recover", str(bag))
    assert in_place.returncode == 0, in_place.stderr
    with Reader(bag) as r:
        assert r.message_count == m + len(values["/joint_states"])
    assert len(mcap.read_bytes()) > len(before)


@pytest.mark.parametrize("case", ["missing", "empty", "not_mcap", "truncated", "header_bit_flip"])
def test_hostile_input_one_line_error(tmp_path: Path, case: str) -> None:
    bag = tmp_path / "bag"
    if case != "missing":
        bag.mkdir()
        good = tvsmc_bag(tmp_path)
        data = good.read_bytes()
        content = {
            "empty": b"",
            "not_mcap": b"PK\x03\x04 definitely a zip file" * 20,
            "truncated": data[:30],
            "header_bit_flip": data[:70] + bytes([data[70] ^ 0xFF]) + data[71:],
        }[case]
        (bag / "bag_0.mcap").write_bytes(content)
    before = sorted((p.name, p.read_bytes()) for p in tmp_path.rglob("*") if p.is_file())
    for extra in ([], ["--out", str(tmp_path / "out")]):
        out = tvsmc("recover", str(bag), *extra)
        assert out.returncode == 1
        assert out.stdout == ""
        assert len(out.stderr.strip().splitlines()) == 1, out.stderr
        assert out.stderr.startswith("tvsmc recover: error: ")
    after = sorted((p.name, p.read_bytes()) for p in tmp_path.rglob("*") if p.is_file())
    assert after == before
    assert not (tmp_path / "out").exists()


def tvsmc_bag(tmp_path: Path) -> Path:
    """A one-chunk MCAP file written by BagWriter (then moved aside), its path."""
    from tvsmc_ros.bag.writer import BagWriter

    src = tmp_path / "src"
    with BagWriter(src) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for k in range(20):
            w.write("/clock", bytes(8 + 4), k)
    return src / "src_0.mcap"

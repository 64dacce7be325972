"""Byte-level codecs (tvsmc_ros/nodes/cdr.py, messages.py) against rclpy's own serializer."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory

from tvsmc_ros.nodes import cdr
from tvsmc_ros.nodes.common import ns_to_time
from tvsmc_ros.nodes.messages import (
    CommandCodec,
    DiagnosticsCodec,
    MessageError,
    ReferenceWindow,
    StateCodec,
    clock_bytes,
    command,
    diagnostics,
    diagnostics_bytes,
    joint_state,
    read_command,
    read_diagnostics,
    reference_bytes,
    reference_window,
)

NAMES = ["joint1", "joint2"]
RNG = np.random.default_rng(7)


@pytest.mark.parametrize("names", [NAMES, ["a", "b"], ["shoulder_joint", "j"], ["x"]])
def test_state_codec_matches_rclpy(names):
    n = len(names)
    codec = StateCodec(names)
    for t_ns in (0, 999_999_999, 12_345_678_901):
        q, dq, e = RNG.normal(size=n), RNG.normal(size=n), RNG.normal(size=n)
        ours = codec.encode(t_ns, q, dq, e)
        msg = deserialize_message(ours, JointState)
        assert msg == joint_state(t_ns, names, q, dq, e)
        back = codec.decode(serialize_message(msg))
        assert back.t_ns == t_ns and np.array_equal(back.q, q) and np.array_equal(back.dq, dq)
        assert np.array_equal(back.effort, e)


def test_state_codec_refuses_malformed_states():
    codec = StateCodec(NAMES)
    q = np.array([1.0, 2.0])
    cases = {
        "NaN": joint_state(0, NAMES, np.array([math.nan, 1.0]), q, q),
        "inf": joint_state(0, NAMES, q, np.array([1.0, math.inf]), q),
        "length": joint_state(0, NAMES, np.array([1.0, 2.0, 3.0]), q, q),
        "names": joint_state(0, ["joint2", "joint3"], q, q, q),
        "twice": joint_state(0, ["joint1", "joint1"], q, q, q),
    }
    for why, msg in cases.items():
        with pytest.raises(MessageError):
            codec.decode(serialize_message(msg))
            pytest.fail(why)
    with pytest.raises(MessageError):
        codec.decode(codec.encode(0, q, q, q)[:-9])
    frame = joint_state(5, NAMES, q, q, q)
    frame.header.frame_id = "base"  # another valid layout: the generic path reads it
    assert codec.decode(serialize_message(frame)).t_ns == 5


def test_command_codec_matches_rclpy_and_refuses_malformed():
    codec = CommandCodec(2)
    for t_ns in (0, 1_000_000, 9_999_000_000, 10_000_000_000, 123_456_789_012_345):
        tau = RNG.normal(size=2) * 30
        ours = codec.encode(t_ns, tau)
        msg = deserialize_message(ours, Float64MultiArray)
        assert msg == command(t_ns, tau)
        assert read_command(msg, 2)[0] == t_ns
        t_back, tau_back = codec.decode(serialize_message(msg))
        assert t_back == t_ns and np.array_equal(tau_back, tau)
    no_label = Float64MultiArray(data=[1.0, 2.0])
    no_label.layout.dim = [MultiArrayDimension(label="joint", size=2, stride=2)]
    for bad in (
        command(0, np.array([math.nan, 0.0])),
        command(0, np.array([math.inf, 0.0])),
        command(0, np.array([1.0, 2.0, 3.0])),
        no_label,
        Float64MultiArray(),
    ):
        with pytest.raises(MessageError):
            codec.decode(serialize_message(bad))
    other = Float64MultiArray(data=[1.0, 2.0])  # labels in another order still carry the stamp
    other.layout.dim = [
        MultiArrayDimension(label="joints", size=2, stride=2),
        MultiArrayDimension(label="stamp=3.000000001", size=1, stride=1),
    ]
    assert codec.decode(serialize_message(other))[0] == 3_000_000_001
    with pytest.raises(MessageError):
        codec.decode(b"\x00\x01\x00\x00\x02")


def test_clock_and_diagnostics_bytes_match_rclpy():
    assert deserialize_message(clock_bytes(7_000_000_005), Clock) == Clock(
        clock=ns_to_time(7_000_000_005)
    )
    rows = {"e1": np.array([0.1, -0.2]), "saturated": np.array([1.0, 0.0]), "tf": 1.0}
    ours = deserialize_message(diagnostics_bytes(42, "atvsmc", NAMES, rows), Float64MultiArray)
    assert ours == diagnostics(42, "atvsmc", NAMES, rows)
    t_ns, back = read_diagnostics(ours)
    assert t_ns == 42 and back["tf"].tolist() == [1.0, 1.0]
    assert ours.layout.dim[0].stride == 6 and ours.layout.dim[3].label == "controller=atvsmc"


@pytest.mark.parametrize("labels", [(), ("gravity=printed",), ("gravity=physical", "x=1")])
def test_diagnostics_codec_gives_the_bytes_of_diagnostics_bytes(labels):
    """The controller's cached-template encoder, across stamp label lengths (lockstep 0 s to
    realtime epochs), modes and field sets: byte-identical to the reference encoder."""
    codec = DiagnosticsCodec(NAMES)
    field_sets = [("e1", "e2", "tf"), ("e1", "d_hat", "saturated", "t_manoeuvre")]
    for stamp in (0, 42, 999_999_999, 1_000_000_000, 12_345_678_901, 1_797_280_545_179_897_252):
        for mode in ("rtvsmc", "atvsmc"):
            for fields in field_sets:
                rows = {f: RNG.normal(size=2) if f != "tf" else 1.5 for f in fields}
                want = diagnostics_bytes(stamp, mode, NAMES, rows, labels)
                assert codec.encode(stamp, mode, rows, labels) == want


@pytest.mark.parametrize("points", [1, 2, 3, 200])
@pytest.mark.parametrize("names", [NAMES, ["a", "b"], ["elbow", "wrist_joint"]])
def test_reference_bytes_match_rclpy(points, names):
    q, dq, ddq = (RNG.normal(size=(points, 2)) for _ in range(3))
    ours = reference_bytes(5_000_000_000, 1_000_000, names, q, dq, ddq)
    assert deserialize_message(ours, JointTrajectory) == reference_window(
        5_000_000_000, 1_000_000, names, q, dq, ddq
    )
    w = ReferenceWindow.from_bytes(
        serialize_message(reference_window(5_000_000_000, 1_000_000, names, q, dq, ddq)), names
    )
    assert w.t0_ns == 5_000_000_000 and np.array_equal(w.q, q) and np.array_equal(w.ddq, ddq)
    assert w.offsets_ns.tolist() == [i * 1_000_000 for i in range(points)]


def test_reference_window_refuses_malformed():
    q = np.ones((3, 2))
    bad = q.copy()
    bad[1, 0] = math.nan
    with pytest.raises(MessageError):
        ReferenceWindow.from_bytes(reference_bytes(0, 1_000_000, NAMES, bad, q, q), NAMES)
    with pytest.raises(MessageError):
        ReferenceWindow.from_bytes(reference_bytes(0, 1_000_000, ["a", "b"], q, q, q), NAMES)
    with pytest.raises(MessageError):
        ReferenceWindow.from_bytes(reference_bytes(0, 0, NAMES, q, q, q), NAMES)
    with pytest.raises(MessageError):
        ReferenceWindow.from_bytes(
            reference_bytes(
                0, 1_000_000, ["x", "y", "z"], np.ones((3, 3)), np.ones((3, 3)), np.ones((3, 3))
            ),
            NAMES,
        )
    with pytest.raises(cdr.CdrError):
        cdr.Reader(b"\x00\x00\x00\x00")  # big-endian / not CDR_LE


def test_other_joint_orders_are_reordered_by_name():
    codec = StateCodec(NAMES)
    msg = joint_state(
        9, ["joint2", "joint1"], np.array([2.0, 1.0]), np.array([20.0, 10.0]), np.array([0.2, 0.1])
    )
    got = codec.decode(serialize_message(msg))
    assert got.q.tolist() == [1.0, 2.0] and got.dq.tolist() == [10.0, 20.0]
    assert got.effort.tolist() == [0.1, 0.2]
    q = np.array([[2.0, 1.0], [4.0, 3.0]])
    w = ReferenceWindow.from_bytes(
        reference_bytes(0, 1_000_000, ["joint2", "joint1"], q, q, q), NAMES
    )
    assert w.q.tolist() == [[1.0, 2.0], [3.0, 4.0]]

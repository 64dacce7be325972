"""Schema text built from the share dirs parses in rosbags and decodes messages in mcap_ros2."""

from __future__ import annotations

import io

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from tvsmc_ros.bag.schemas import (
    SEPARATOR,
    SchemaError,
    dependencies,
    field_base_type,
    resolve_field_type,
    schema_text,
    type_hash,
)

TYPES = {
    "sensor_msgs/msg/JointState": {
        "sensor_msgs/msg/JointState",
        "std_msgs/msg/Header",
        "builtin_interfaces/msg/Time",
    },
    "std_msgs/msg/Float64MultiArray": {
        "std_msgs/msg/Float64MultiArray",
        "std_msgs/msg/MultiArrayLayout",
        "std_msgs/msg/MultiArrayDimension",
    },
    "trajectory_msgs/msg/JointTrajectory": {
        "trajectory_msgs/msg/JointTrajectory",
        "std_msgs/msg/Header",
        "builtin_interfaces/msg/Time",
        "trajectory_msgs/msg/JointTrajectoryPoint",
        "builtin_interfaces/msg/Duration",
    },
    "rosgraph_msgs/msg/Clock": {"rosgraph_msgs/msg/Clock", "builtin_interfaces/msg/Time"},
}

SAMPLES = {
    "sensor_msgs/msg/JointState": lambda m: m.sensor_msgs__msg__JointState(
        header=m.std_msgs__msg__Header(
            stamp=m.builtin_interfaces__msg__Time(sec=3, nanosec=7), frame_id="base"
        ),
        name=["joint1", "joint2"],
        position=_arr([0.5, -1.25]),
        velocity=_arr([2.0, 3.0]),
        effort=_arr([]),
    ),
    "std_msgs/msg/Float64MultiArray": lambda m: m.std_msgs__msg__Float64MultiArray(
        layout=m.std_msgs__msg__MultiArrayLayout(
            dim=[m.std_msgs__msg__MultiArrayDimension(label="joint", size=2, stride=2)],
            data_offset=0,
        ),
        data=_arr([1.5, -2.5]),
    ),
    "trajectory_msgs/msg/JointTrajectory": lambda m: m.trajectory_msgs__msg__JointTrajectory(
        header=m.std_msgs__msg__Header(
            stamp=m.builtin_interfaces__msg__Time(sec=1, nanosec=2), frame_id=""
        ),
        joint_names=["joint1"],
        points=[
            m.trajectory_msgs__msg__JointTrajectoryPoint(
                positions=_arr([0.25]),
                velocities=_arr([0.0]),
                accelerations=_arr([1.0]),
                effort=_arr([]),
                time_from_start=m.builtin_interfaces__msg__Duration(sec=0, nanosec=1000),
            )
        ],
    ),
    "rosgraph_msgs/msg/Clock": lambda m: m.rosgraph_msgs__msg__Clock(
        clock=m.builtin_interfaces__msg__Time(sec=12, nanosec=345)
    ),
}


def _arr(values: list[float]):  # noqa: ANN202 - numpy array for rosbags
    import numpy as np

    return np.array(values, dtype=np.float64)


@pytest.mark.parametrize("type_name", sorted(TYPES))
def test_schema_parses_in_rosbags(type_name: str) -> None:
    text = schema_text(type_name)
    types = get_types_from_msg(text, type_name)
    assert set(types) == TYPES[type_name]
    assert text.count(SEPARATOR) == len(TYPES[type_name]) - 1


@pytest.mark.parametrize("type_name", sorted(TYPES))
def test_schema_decodes_in_mcap_ros2(type_name: str) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    msg = SAMPLES[type_name](_Types(store))
    raw = bytes(store.serialize_cdr(msg, type_name))
    buf = io.BytesIO()
    w = Writer(buf)
    w.start("ros2", "test")
    sid = w.register_schema(type_name, "ros2msg", schema_text(type_name).encode())
    cid = w.register_channel("/t", "cdr", sid)
    w.add_message(cid, 1, raw, 1)
    w.finish()
    buf.seek(0)
    reader = make_reader(buf, decoder_factories=[DecoderFactory()])
    ((_, _, _, decoded),) = list(reader.iter_decoded_messages())
    assert _plain(decoded) == _plain(msg)
    assert _plain(decoded) == _plain(store.deserialize_cdr(raw, type_name))


class _Types:
    """Attribute access ``m.pkg__msg__Name`` to the rosbags classes of a store."""

    def __init__(self, store: object) -> None:
        self._store = store

    def __getattr__(self, name: str) -> object:
        return self._store.types[name.replace("__", "/")]  # type: ignore[attr-defined]


def _plain(obj: object) -> object:
    """Nested plain values of a decoded message (mcap_ros2 and rosbags classes differ)."""
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    if hasattr(obj, "tolist"):
        return [float(v) for v in obj.tolist()]  # type: ignore[attr-defined]
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    slots = getattr(obj, "__slots__", None) or [k for k in vars(obj) if not k.startswith("_")]
    return {k: _plain(getattr(obj, k)) for k in slots if k != "__msgtype__"}


def test_field_type_resolution() -> None:
    assert field_base_type("float64[]") == "float64"
    assert field_base_type("int32[<=3]") == "int32"
    assert field_base_type("string<=8[2]") == "string"
    assert resolve_field_type("float64", "x") is None
    assert resolve_field_type("Header", "sensor_msgs") == "std_msgs/msg/Header"
    assert resolve_field_type("JointTrajectoryPoint", "trajectory_msgs") == (
        "trajectory_msgs/msg/JointTrajectoryPoint"
    )
    assert resolve_field_type("builtin_interfaces/Time", "x") == "builtin_interfaces/msg/Time"
    text = "# c\nHeader h  # x\nint32 A=3\nstring<=5 s\nFoo[<=2] f\nuint8[4] b\n"
    assert dependencies(text, "pkg") == ["pkg/msg/Foo", "std_msgs/msg/Header"]


def test_type_hash_and_errors() -> None:
    assert type_hash("sensor_msgs/msg/JointState").startswith("RIHS01_")
    assert len(type_hash("sensor_msgs/msg/JointState")) == len("RIHS01_") + 64
    with pytest.raises(SchemaError, match="not installed"):
        schema_text("no_such_pkg_xyz/msg/Foo")
    with pytest.raises(SchemaError, match="no definition"):
        schema_text("std_msgs/msg/NoSuchType")
    with pytest.raises(SchemaError, match="not a message type name"):
        schema_text("bad name")

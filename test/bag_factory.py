"""Synthetic experiments written to bags by independent writers (rosbags, mcap_ros2).

Test helper shared by test/bag, test/analysis and test/tools: the bag reader is proven against
producers that are not ours. The experiment follows docs/ARCHITECTURE.md: /joint_states,
/effort_controller/commands, /tvsmc/diagnostics ([field x joint] with fields/joints/stamp/
controller labels) and /reference preview windows.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_JAZZY)
JS, F64MA, JT, CLK = (
    "sensor_msgs/msg/JointState",
    "std_msgs/msg/Float64MultiArray",
    "trajectory_msgs/msg/JointTrajectory",
    "rosgraph_msgs/msg/Clock",
)
FIELDS = (
    "e1 e2 s z tau_unsat tau_cmd saturated t_manoeuvre tf tau_max delta d0 d1 d2 "
    "rejected_inputs safe_hold"
).split()
NS = 1_000_000_000


@dataclass
class Experiment:
    """Ground truth of a synthetic run (all arrays (N,) or (N, n); time from integer ns)."""

    names: tuple[str, ...]
    t_ns: np.ndarray
    h_ns: int
    q: np.ndarray
    qdot: np.ndarray
    q_d: np.ndarray
    qdot_d: np.ndarray
    qddot_d: np.ndarray
    diag: dict[str, np.ndarray]
    effort: np.ndarray
    controller: str = "atvsmc"
    tf: float = 1.0
    tau_max: float = 50.0

    @property
    def t(self) -> np.ndarray:
        return self.t_ns / 1e9


def reference(t: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smooth analytic reference q_d, q̇_d, q̈_d of n joints."""
    w = 1.0 + 0.5 * np.arange(n)
    arg = np.outer(t, w)
    return np.sin(arg), w * np.cos(arg), -(w**2) * np.sin(arg)


def make_experiment(n: int = 2, steps: int = 300, h_ns: int = 1_000_000, t0_ns: int = 0):
    """A run of ``steps`` samples of period ``h_ns`` starting at ``t0_ns``."""
    t_ns = t0_ns + np.arange(steps, dtype=np.int64) * h_ns
    t = t_ns / 1e9
    tm = (t_ns - t0_ns) / 1e9
    q_d, qdot_d, qddot_d = reference(t, n)
    sign = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    e1 = 0.5 * np.exp(-8.0 * tm)[:, None] * sign
    e2 = -4.0 * np.exp(-8.0 * tm)[:, None] * sign
    q, qdot = q_d + e1, qdot_d + e2
    tau_unsat = 90.0 * np.exp(-3.0 * tm)[:, None] * np.cos(np.outer(tm, 1.0 + np.arange(n)))
    tau_cmd = np.clip(tau_unsat, -50.0, 50.0)
    saturated = (np.abs(tau_unsat) > 50.0).astype(float)
    ones = np.ones((steps, n))
    diag = {
        "e1": e1,
        "e2": e2,
        "s": e2 + 5.0 * e1,
        "z": 0.1 * ones * (1 - tm[:, None]),
        "tau_unsat": tau_unsat,
        "tau_cmd": tau_cmd,
        "saturated": saturated,
        "t_manoeuvre": ones * tm[:, None],
        "tf": ones * 1.0,
        "tau_max": ones * 50.0,
        "delta": ones * (1 + tm[:, None]),
        "d0": ones * (0.1 * tm[:, None]),
        "d1": ones * (0.2 * tm[:, None]),
        "d2": ones * (0.3 * tm[:, None]),
        "rejected_inputs": ones * 0.0,
        "safe_hold": ones * 0.0,
    }
    effort = np.vstack((np.zeros((1, n)), tau_cmd[:-1]))
    names = tuple(f"joint{i + 1}" for i in range(n))
    return Experiment(names, t_ns, h_ns, q, qdot, q_d, qdot_d, qddot_d, diag, effort)


def stamp_label(t_ns: int) -> str:
    return f"stamp={t_ns // NS}.{t_ns % NS:09d}"


# -- rosbags message objects ------------------------------------------------------------------


def _time(t_ns: int):
    return TS.types["builtin_interfaces/msg/Time"](sec=int(t_ns // NS), nanosec=int(t_ns % NS))


def _header(t_ns: int, frame: str = ""):
    return TS.types["std_msgs/msg/Header"](stamp=_time(t_ns), frame_id=frame)


def joint_state(t_ns, names, pos, vel, eff, frame: str = ""):
    return TS.types[JS](
        header=_header(t_ns, frame),
        name=list(names),
        position=np.asarray(pos, dtype=np.float64),
        velocity=np.asarray(vel, dtype=np.float64),
        effort=np.asarray(eff, dtype=np.float64),
    )


def multi_array(dims: list[tuple[str, int, int]], data):
    dim_t = TS.types["std_msgs/msg/MultiArrayDimension"]
    layout = TS.types["std_msgs/msg/MultiArrayLayout"](
        dim=[dim_t(label=a, size=b, stride=c) for a, b, c in dims], data_offset=0
    )
    return TS.types[F64MA](layout=layout, data=np.asarray(data, dtype=np.float64))


def trajectory(t_ns, names, points: list[tuple[int, list, list, list]]):
    pt = TS.types["trajectory_msgs/msg/JointTrajectoryPoint"]
    dur = TS.types["builtin_interfaces/msg/Duration"]
    return TS.types[JT](
        header=_header(t_ns),
        joint_names=list(names),
        points=[
            pt(
                positions=np.asarray(p, dtype=np.float64),
                velocities=np.asarray(v, dtype=np.float64),
                accelerations=np.asarray(a, dtype=np.float64),
                effort=np.empty(0, dtype=np.float64),
                time_from_start=dur(sec=int(d // NS), nanosec=int(d % NS)),
            )
            for d, p, v, a in points
        ],
    )


def clock(t_ns):
    return TS.types[CLK](clock=_time(t_ns))


def experiment_messages(
    exp: Experiment,
    *,
    diagnostics: bool = True,
    commands: bool = True,
    reference_every: int = 10,
    window: int = 15,
    with_clock: bool = False,
) -> list[tuple[str, str, int, object]]:
    """(topic, type, log_time_ns, rosbags message) of the experiment, in log-time order."""
    out: list[tuple[str, str, int, object]] = []
    n = len(exp.names)
    h = exp.h_ns
    fields_label = "fields=" + ",".join(FIELDS)
    joints_label = "joints=" + ",".join(exp.names)
    for k, t_ns in enumerate(exp.t_ns.tolist()):
        log = t_ns + 1000  # log times slightly after stamps
        if with_clock:
            out.append(("/clock", CLK, log, clock(t_ns)))
        if k % reference_every == 0:
            tt = (t_ns + np.arange(window) * h) / 1e9
            p, v, a = reference(tt, n)
            pts = [(i * h, p[i], v[i], a[i]) for i in range(window)]
            out.append(("/reference", JT, log, trajectory(t_ns, exp.names, pts)))
        out.append(
            (
                "/joint_states",
                JS,
                log + 1,
                joint_state(t_ns, exp.names, exp.q[k], exp.qdot[k], exp.effort[k]),
            )
        )
        label = stamp_label(t_ns)
        if commands:
            dims = [("joint", n, n), (label, 1, 1)]
            cmd = multi_array(dims, exp.diag["tau_cmd"][k])
            out.append(("/effort_controller/commands", F64MA, log + 2, cmd))
        if diagnostics:
            data = np.stack([exp.diag[f][k] for f in FIELDS])
            dims = [
                (fields_label, len(FIELDS), len(FIELDS) * n),
                (joints_label, n, n),
                (label, 1, 1),
                (f"controller={exp.controller}", 1, 1),
            ]
            out.append(("/tvsmc/diagnostics", F64MA, log + 3, multi_array(dims, data.ravel())))
    return out


def write_rosbags_bag(path: Path, msgs, *, compressed: bool = True) -> Path:
    """Write ``msgs`` with rosbags' rosbag2 writer (MCAP storage); returns the bag directory."""
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compressed:
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    w.open()
    conns = {}
    for topic, typ, log, msg in msgs:
        if topic not in conns:
            conns[topic] = w.add_connection(topic, typ, typestore=TS)
        data = msg if isinstance(msg, bytes) else TS.serialize_cdr(msg, typ)  # bytes: as given
        w.write(conns[topic], log, data)
    w.close()
    return path


def _to_dict(obj):
    if hasattr(obj, "__dataclass_fields__"):
        return {
            k: _to_dict(getattr(obj, k)) for k in obj.__dataclass_fields__ if k != "__msgtype__"
        }
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, list):
        return [_to_dict(x) for x in obj]
    return obj


def ros2_msgdef(typ: str) -> str:
    """ros2msg schema text of ``typ`` (rosbags' text, with ROS 1 time/duration made ROS 2)."""
    import re

    text = TS.generate_msgdef(typ)[0]
    text = re.sub(r"^time ", "builtin_interfaces/Time ", text, flags=re.M)
    text = re.sub(r"^duration ", "builtin_interfaces/Duration ", text, flags=re.M)
    sep = "=" * 80
    for name in ("Time", "Duration"):
        if f"builtin_interfaces/{name} " in text:
            text += f"\n{sep}\nMSG: builtin_interfaces/{name}\nint32 sec\nuint32 nanosec\n"
    return text


def write_mcap_ros2_file(path: Path, msgs, *, chunk_size: int = 64 * 1024) -> Path:
    """Write ``msgs`` with the mcap_ros2 writer into one ``.mcap`` file."""
    from mcap_ros2.writer import Writer as McapRos2Writer

    with path.open("wb") as fh:
        w = McapRos2Writer(fh, chunk_size=chunk_size)
        schemas = {}
        for topic, typ, log, msg in msgs:
            if typ not in schemas:
                schemas[typ] = w.register_msgdef(typ, ros2_msgdef(typ))
            w.write_message(topic, schemas[typ], _to_dict(msg), log_time=log, publish_time=log)
        w.finish()
    return path

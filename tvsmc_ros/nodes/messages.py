"""Message <-> numpy conversions and layouts of every topic of the graph (ARCHITECTURE.md).

- ``/joint_states``: :func:`joint_state` / :func:`read_joint_state`;
- ``/effort_controller/commands``: :func:`command` / :func:`read_command` (``stamp=`` label);
- ``/tvsmc/diagnostics``: :func:`diagnostics` (2-D [field x joint] with labelled dims);
- ``/reference``: :func:`reference_window` / :class:`ReferenceWindow`.

Readers validate: a wrong length, a non-finite value or a missing stamp label raises
:class:`MessageError` with the reason, so a malformed message never reaches an actuator.

The hot path (1 kHz) uses :class:`StateCodec`, :class:`CommandCodec`, :func:`clock_bytes` and
:func:`diagnostics_bytes`: the same messages as serialized bytes (:mod:`tvsmc_ros.nodes.cdr`),
for ``raw=True`` subscriptions and byte publishing; they apply the same validation.
"""

from __future__ import annotations

from array import array
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from rclpy.duration import Duration
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from tvsmc_ros.core.timebase import format_stamp_label, join_ns, parse_stamp_label, split_ns
from tvsmc_ros.nodes import cdr
from tvsmc_ros.nodes.common import ns_to_time, time_to_ns

FloatArray = NDArray[np.float64]


class MessageError(ValueError):
    """A received message is malformed (the reason is the message text)."""


def _permutation(got: Sequence[str], want: Sequence[str]) -> list[int]:
    """Indices that reorder ``got`` into ``want``; MessageError unless a permutation."""
    if len(got) != len(want) or len(set(got)) != len(got) or set(got) != set(want):
        raise MessageError(f"joint names {list(got)} differ from {list(want)}")
    return [list(got).index(name) for name in want]


def _doubles(values: FloatArray | Sequence[float]) -> array[float]:
    """An ``array('d')``: the fastest value rclpy accepts for a float64 sequence field."""
    return array("d", np.asarray(values, dtype=np.float64).tobytes())


def _finite(name: str, values: Sequence[float], n: int) -> FloatArray:
    if isinstance(values, array) and values.typecode == "d":
        out = np.frombuffer(values, dtype=np.float64).copy()  # rclpy's float64[]: no loop
    else:
        out = np.array(values, dtype=np.float64)
    if out.shape != (n,):
        raise MessageError(f"{name} has {out.size} values, expected {n}")
    if not np.isfinite(out).all():
        raise MessageError(f"{name} contains NaN or inf")
    return out


# --- /joint_states ----------------------------------------------------------------------------


def joint_state(
    t_ns: int, names: Sequence[str], q: FloatArray, dq: FloatArray, effort: FloatArray
) -> JointState:
    """JointState at plant time ``t_ns`` [ns]: q [rad], q̇ [rad/s], applied effort [N m]."""
    msg = JointState()
    msg.header.stamp = ns_to_time(t_ns)
    msg.name = list(names)
    msg.position = _doubles(q)
    msg.velocity = _doubles(dq)
    msg.effort = _doubles(effort)
    return msg


@dataclass(frozen=True)
class StateSample:
    """A validated joint state: stamp [ns], q [rad], q̇ [rad/s], effort [N m]."""

    t_ns: int
    q: FloatArray
    dq: FloatArray
    effort: FloatArray


def read_joint_state(msg: JointState, names: Sequence[str]) -> StateSample:
    """Validate a JointState against the expected joint ``names`` (order included)."""
    n = len(names)
    if msg.name != names and list(msg.name) != list(names):
        raise MessageError(f"joint names {list(msg.name)} differ from {list(names)}")
    q = _finite("position", msg.position, n)
    dq = _finite("velocity", msg.velocity, n)
    effort = _finite("effort", msg.effort, n) if len(msg.effort) else np.zeros(n)
    return StateSample(time_to_ns(msg.header.stamp), q, dq, effort)


# --- /effort_controller/commands ----------------------------------------------------------------


def _dim(label: str, size: int, stride: int) -> MultiArrayDimension:
    return MultiArrayDimension(label=label, size=size, stride=stride)


def command(t_ns: int, tau: FloatArray) -> Float64MultiArray:
    """Torque command [N m] answering the sample stamped ``t_ns`` [ns]."""
    n = len(tau)
    msg = Float64MultiArray()
    msg.layout = MultiArrayLayout(
        dim=[_dim("joint", n, n), _dim(format_stamp_label(t_ns), 1, 1)], data_offset=0
    )
    msg.data = _doubles(tau)
    return msg


def command_stamp(msg: Float64MultiArray) -> int | None:
    """The ``stamp=`` label of a command [ns], or None when it carries none."""
    for dim in msg.layout.dim[1:]:
        t_ns = parse_stamp_label(dim.label)
        if t_ns is not None:
            return t_ns
    return None


def read_command(msg: Float64MultiArray, n_joints: int) -> tuple[int, FloatArray]:
    """(stamp [ns], torque [N m]) of a command; raises MessageError when malformed."""
    t_ns = command_stamp(msg)
    if t_ns is None:
        raise MessageError("command carries no 'stamp=<sec>.<nanosec>' layout label")
    return t_ns, _finite("command data", msg.data, n_joints)


# --- /tvsmc/diagnostics -------------------------------------------------------------------------


def diagnostics(
    t_ns: int,
    mode: str,
    joints: Sequence[str],
    rows: dict[str, FloatArray | float],
) -> Float64MultiArray:
    """2-D [field x joint] diagnostics; scalar rows are broadcast over the joints."""
    layout = _diagnostics_layout(list(rows), joints, format_stamp_label(t_ns), mode)
    msg = Float64MultiArray()
    msg.layout = MultiArrayLayout(dim=[_dim(*d) for d in layout], data_offset=0)
    msg.data = _doubles(_diagnostics_data(rows, len(joints)).ravel())
    return msg


def _diagnostics_layout(
    names: Sequence[str],
    joints: Sequence[str],
    stamp_label: str,
    mode: str,
    labels: Sequence[str] = (),
) -> list[tuple[str, int, int]]:
    """(label, size, stride) of the diagnostics dims: fields, joints, stamp, controller, then
    the extra ``key=value`` labels."""
    f, n = len(names), len(joints)
    return [
        ("fields=" + ",".join(names), f, f * n),
        ("joints=" + ",".join(joints), n, n),
        (stamp_label, 1, 1),
        (f"controller={mode}", 1, 1),
        *((label, 1, 1) for label in labels),
    ]


def _diagnostics_data(rows: dict[str, FloatArray | float], n: int) -> FloatArray:
    """The (fields, n) values of ``rows``, scalars broadcast over the joints."""
    data = np.empty((len(rows), n))
    for i, values in enumerate(rows.values()):
        data[i] = values
    return data


def read_diagnostics(msg: Float64MultiArray) -> tuple[int, dict[str, FloatArray]]:
    """(stamp [ns], field -> (n,) values) of a diagnostics message (by labels)."""
    dims = msg.layout.dim
    if len(dims) < 3 or not dims[0].label.startswith("fields="):
        raise MessageError("not a diagnostics layout")
    names = dims[0].label[len("fields=") :].split(",")
    n = int(dims[1].size)
    t_ns = parse_stamp_label(dims[2].label)
    if t_ns is None:
        raise MessageError("diagnostics carry no stamp label")
    data = np.array(msg.data, dtype=np.float64).reshape(len(names), n)
    return t_ns, {name: data[i] for i, name in enumerate(names)}


# --- /reference ---------------------------------------------------------------------------------


def reference_window(
    t0_ns: int,
    period_ns: int,
    names: Sequence[str],
    q: FloatArray,
    dq: FloatArray,
    ddq: FloatArray,
) -> JointTrajectory:
    """Preview window starting at ``t0_ns`` [ns]: rows of q_d, q̇_d, q̈_d, one per period."""
    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(t0_ns)
    msg.joint_names = list(names)
    points = []
    for i in range(q.shape[0]):
        pt = JointTrajectoryPoint()
        pt.positions = _doubles(q[i])
        pt.velocities = _doubles(dq[i])
        pt.accelerations = _doubles(ddq[i])
        pt.time_from_start = Duration(nanoseconds=i * period_ns).to_msg()
        points.append(pt)
    msg.points = points
    return msg


@dataclass(frozen=True)
class ReferenceWindow:
    """A received preview window: point i at ``t0_ns + offsets_ns[i]``; arrays (P, n)."""

    t0_ns: int
    offsets_ns: NDArray[np.int64]
    q: FloatArray
    dq: FloatArray
    ddq: FloatArray

    @property
    def last_ns(self) -> int:
        """Time of the last point [ns]."""
        return self.t0_ns + int(self.offsets_ns[-1])

    @classmethod
    def from_msg(cls, msg: JointTrajectory, names: Sequence[str]) -> ReferenceWindow:
        """Validate a JointTrajectory window (names, sizes, finite values, increasing times)."""
        if list(msg.joint_names) != list(names):
            raise MessageError(f"reference joints {list(msg.joint_names)} differ from {names}")
        if not msg.points:
            raise MessageError("reference window has no points")
        n = len(names)
        p = len(msg.points)
        q = np.empty((p, n))
        dq = np.empty((p, n))
        ddq = np.empty((p, n))
        offsets = np.empty(p, dtype=np.int64)
        for i, pt in enumerate(msg.points):
            q[i] = _finite(f"points[{i}].positions", pt.positions, n)
            dq[i] = _finite(f"points[{i}].velocities", pt.velocities, n)
            ddq[i] = _finite(f"points[{i}].accelerations", pt.accelerations, n)
            offsets[i] = time_to_ns(pt.time_from_start)
        if p > 1 and not (np.diff(offsets) > 0).all():
            raise MessageError("reference points are not strictly increasing in time")
        return cls(time_to_ns(msg.header.stamp), offsets, q, dq, ddq)

    @classmethod
    def from_bytes(cls, data: bytes, names: Sequence[str]) -> ReferenceWindow:
        """Validate serialized JointTrajectory bytes (same rules as :meth:`from_msg`)."""
        try:
            (sec, nsec), got, q, dq, ddq, offsets = cdr.decode_trajectory_arrays(data, len(names))
        except (cdr.CdrError, UnicodeDecodeError) as exc:
            raise MessageError(f"malformed reference: {exc}") from None
        if got != list(names):  # another joint order: reorder the columns by name
            idx = _permutation(got, names)
            q, dq, ddq = q[:, idx], dq[:, idx], ddq[:, idx]
        if q.shape[0] == 0:
            raise MessageError("reference window has no points")
        if not (np.isfinite(q).all() and np.isfinite(dq).all() and np.isfinite(ddq).all()):
            raise MessageError("reference window contains NaN or inf")
        if q.shape[0] > 1 and not (np.diff(offsets) > 0).all():
            raise MessageError("reference points are not strictly increasing in time")
        return cls(join_ns(sec, nsec), offsets, q, dq, ddq)

    def index_at(self, t_ns: int) -> int | None:
        """Index of the point exactly at ``t_ns``, else None."""
        i = int(np.searchsorted(self.offsets_ns, t_ns - self.t0_ns))
        if i < len(self.offsets_ns) and self.t0_ns + int(self.offsets_ns[i]) == t_ns:
            return i
        return None

    def latest_before(self, t_ns: int) -> int | None:
        """Index of the latest point strictly before ``t_ns``, else None."""
        i = int(np.searchsorted(self.offsets_ns, t_ns - self.t0_ns)) - 1
        return i if i >= 0 else None


# --- serialized hot path ------------------------------------------------------------------------


def _check(name: str, values: FloatArray, n: int) -> FloatArray:
    if values.shape != (n,):
        raise MessageError(f"{name} has {values.size} values, expected {n}")
    if not np.isfinite(values).all():
        raise MessageError(f"{name} contains NaN or inf")
    return values


class StateCodec:
    """JointState bytes <-> :class:`StateSample` for fixed joint ``names``."""

    def __init__(self, names: Sequence[str]) -> None:
        self.names = list(names)
        self.n = len(self.names)
        self._fixed = cdr.FixedJointState(self.names)

    def encode(self, t_ns: int, q: FloatArray, dq: FloatArray, effort: FloatArray) -> bytes:
        """Bytes of the JointState at ``t_ns`` [ns]."""
        sec, nsec = split_ns(t_ns)
        return self._fixed.encode(sec, nsec, q, dq, effort)

    def decode(self, data: bytes) -> StateSample:
        """Validated sample of JointState bytes (any valid layout); MessageError otherwise."""
        fast = self._fixed.decode(data)
        n = self.n
        try:
            if fast is not None:
                sec, nsec, q, dq, effort = fast
            else:
                (sec, nsec), names, q, dq, effort = cdr.decode_joint_state(data)
                if effort.size == 0:
                    effort = np.zeros(len(names))
                if names != self.names:  # another joint order: reorder by name
                    idx = _permutation(names, self.names)
                    m = len(names)
                    if not (q.size == dq.size == effort.size == m):
                        raise MessageError(f"JointState arrays do not match its {m} names")
                    q, dq, effort = q[idx], dq[idx], effort[idx]
        except (cdr.CdrError, UnicodeDecodeError) as exc:
            raise MessageError(f"malformed JointState: {exc}") from None
        return StateSample(
            join_ns(sec, nsec),
            _check("position", q, n),
            _check("velocity", dq, n),
            _check("effort", effort, n),
        )


class CommandCodec:
    """Command bytes (Float64MultiArray with the ``stamp=`` label) <-> (t_ns, τ)."""

    def __init__(self, n_joints: int) -> None:
        self.n = n_joints
        self._fixed = cdr.FixedCommand(n_joints)

    def encode(self, t_ns: int, tau: FloatArray) -> bytes:
        """Bytes of the command ``tau`` [N m] answering the sample ``t_ns`` [ns]."""
        return self._fixed.encode(format_stamp_label(t_ns), tau)

    def decode(self, data: bytes) -> tuple[int, FloatArray]:
        """(stamp [ns], τ [N m]); MessageError when malformed (no label, length, NaN/inf)."""
        fast = self._fixed.decode(data)
        try:
            if fast is not None:
                labels, tau = [fast[0]], fast[1]
            else:
                dims, tau = cdr.decode_multiarray(data)
                labels = [d[0] for d in dims[1:]]
        except (cdr.CdrError, UnicodeDecodeError) as exc:
            raise MessageError(f"malformed command: {exc}") from None
        for label in labels:
            t_ns = parse_stamp_label(label)
            if t_ns is not None:
                return t_ns, _check("command data", tau, self.n)
        raise MessageError("command carries no 'stamp=<sec>.<nanosec>' layout label")


def clock_bytes(t_ns: int) -> bytes:
    """rosgraph_msgs/Clock bytes of ``t_ns`` [ns]."""
    return cdr.encode_clock(*split_ns(t_ns))


def diagnostics_bytes(
    t_ns: int,
    mode: str,
    joints: Sequence[str],
    rows: dict[str, FloatArray | float],
    labels: Sequence[str] = (),
) -> bytes:
    """Bytes of :func:`diagnostics` (same layout); ``labels``: extra ``key=value`` size-1 dims
    (e.g. ``gravity=printed``) after the ``controller=`` one."""
    dims = _diagnostics_layout(list(rows), joints, format_stamp_label(t_ns), mode, labels)
    return cdr.encode_multiarray(dims, _diagnostics_data(rows, len(joints)).ravel())


class DiagnosticsCodec:
    """:func:`diagnostics_bytes` for the controller's hot path: one
    :class:`~tvsmc_ros.nodes.cdr.MultiArrayTemplate` per (mode, fields, labels), so each
    message is a template copy with the stamp label and the values written in (the same
    bytes; about 10x cheaper than building the layout every step)."""

    def __init__(self, joints: Sequence[str]) -> None:
        self.joints = list(joints)
        self._templates: dict[tuple[object, ...], cdr.MultiArrayTemplate] = {}

    def encode(
        self,
        t_ns: int,
        mode: str,
        rows: dict[str, FloatArray | float],
        labels: Sequence[str] = (),
    ) -> bytes:
        """Bytes of the diagnostics sample at ``t_ns`` [ns] (see :func:`diagnostics_bytes`)."""
        names = tuple(rows)
        key = (mode, names, tuple(labels))
        tpl = self._templates.get(key)
        n = len(self.joints)
        if tpl is None:
            # dim 2 (the stamp label) is the template's slot, written per message
            dims = _diagnostics_layout(names, self.joints, "stamp=", mode, labels)
            tpl = cdr.MultiArrayTemplate(dims, vary=2, n_data=len(names) * n)
            self._templates[key] = tpl
        return tpl.encode(format_stamp_label(t_ns), _diagnostics_data(rows, n))


def reference_bytes(
    t0_ns: int,
    period_ns: int,
    names: Sequence[str],
    q: FloatArray,
    dq: FloatArray,
    ddq: FloatArray,
) -> bytes:
    """Bytes of :func:`reference_window` (same message)."""
    sec, nsec = split_ns(t0_ns)
    offsets = [i * period_ns for i in range(q.shape[0])]
    return cdr.encode_trajectory(sec, nsec, names, q, dq, ddq, offsets)

"""The time series of one recorded experiment, aligned on the controller's sample stamps.

Sample instants are the stamps of ``/tvsmc/diagnostics`` (the JointState stamp each controller
step answered); without diagnostics, the ``/joint_states`` stamps. On those instants:

* ``q``, ``qdot`` from the JointState with that exact stamp (NaN if none);
* ``q_d``, ``qdot_d``, ``qddot_d`` from the ``/reference`` preview windows: the point of the
  latest started window with that exact stamp, else a second-order Taylor step from the
  latest earlier point (``q_d + q̇_d dt + q̈_d dt²/2``, ``q̇_d + q̈_d dt``, ``q̈_d``);
* every diagnostics row by its label (scalars broadcast over joints by the controller);
* ``e1`` from diagnostics, else ``q - q_d``;
* ``tau`` (held over ``[t_k, t_{k+1})``) from diagnostics ``tau_cmd``, else the command with
  that stamp, else the JointState effort of the *next* sample (the plant reports the torque it
  applied over the interval that ends at its stamp); the last sample then repeats the previous.

No ROS needed: the bag is read with :mod:`tvsmc_ros.bag.columns`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.bag.columns import (
    JOINT_STATE,
    MULTI_ARRAY,
    TRAJECTORY,
    JointStateColumns,
    MultiArrayColumns,
    TrajectoryColumns,
    read_columns,
)
from tvsmc_ros.bag.reader import Bag, BagError, open_bag

__all__ = ["ADAPTIVE_FIELDS", "KNOWN_FIELDS", "Series", "TopicNames", "load_series"]

KNOWN_FIELDS = (
    "e1 e2 s z tau_unsat tau_cmd saturated t_manoeuvre tf tau_max delta d0 d1 d2 "
    "rejected_inputs safe_hold"
).split()
"""Diagnostics rows of docs/ARCHITECTURE.md; any other row is an estimate of its controller."""
ADAPTIVE_FIELDS = ("delta", "d0", "d1", "d2")
"""Rows reported as final adaptive estimates, with every row not in ``KNOWN_FIELDS``."""


@dataclass(frozen=True)
class TopicNames:
    """Topic names (docs/ARCHITECTURE.md defaults)."""

    joint_states: str = "/joint_states"
    reference: str = "/reference"
    commands: str = "/effort_controller/commands"
    diagnostics: str = "/tvsmc/diagnostics"


@dataclass(frozen=True)
class Series:
    """Aligned time series of one bag (arrays (N,) or (N, n), NaN where a source is missing).

    Attributes
    ----------
    source : str
        Bag path.
    joints : tuple of str
        Joint names.
    t_ns : ndarray of int64
        Sample stamps [ns]; ``t`` = ``t_ns / 1e9`` [s].
    q, qdot : ndarray
        Measured positions [rad] and velocities [rad/s].
    q_d, qdot_d, qddot_d : ndarray
        Reference [rad], [rad/s], [rad/s²].
    e1 : ndarray
        Tracking error ``q - q_d`` [rad].
    tau : ndarray
        Commanded torque held over ``[t_k, t_{k+1})`` [N m].
    tau_source : str
        Where ``tau`` came from.
    fields : dict of str to ndarray
        Every diagnostics row by label, (N, n).
    controller : str or None
        Controller mode from the diagnostics ``controller=`` label.
    labels : dict of str to str
        Other ``key=value`` layout labels of the diagnostics (e.g. ``gravity``); ``gravity``
        also from the ``gravity_form`` entry of the bag's metadata.yaml ``custom_data``.
    """

    source: str
    joints: tuple[str, ...]
    t_ns: NDArray[np.int64]
    e1: NDArray[np.float64]
    tau: NDArray[np.float64]
    tau_source: str
    fields: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    controller: str | None = None
    labels: dict[str, str] = field(default_factory=dict)
    _js: JointStateColumns | None = field(default=None, repr=False, compare=False)
    _js_idx: NDArray[np.int64] | None = field(default=None, repr=False, compare=False)
    _ref: TrajectoryColumns | None = field(default=None, repr=False, compare=False)

    # q, qdot and the reference are aligned on first use (cached): the metrics need neither
    # when the diagnostics carry e1, and on a 1-hour bag they cost about 0.85 s.

    @cached_property
    def q(self) -> NDArray[np.float64]:
        """Measured positions [rad]."""
        return self._measured("position")

    @cached_property
    def qdot(self) -> NDArray[np.float64]:
        """Measured velocities [rad/s]."""
        return self._measured("velocity")

    @property
    def q_d(self) -> NDArray[np.float64]:
        """Reference positions [rad]."""
        return self._reference[0]

    @property
    def qdot_d(self) -> NDArray[np.float64]:
        """Reference velocities [rad/s]."""
        return self._reference[1]

    @property
    def qddot_d(self) -> NDArray[np.float64]:
        """Reference accelerations [rad/s²]."""
        return self._reference[2]

    def _measured(self, name: str) -> NDArray[np.float64]:
        n = len(self.joints)
        if self._js is None or self._js_idx is None:
            return np.full((self.t_ns.size, n), np.nan)
        return _pick(getattr(self._js, name), self._js_idx, n)

    @cached_property
    def _reference(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        return _reference_at(self._ref, self.t_ns, len(self.joints))

    @property
    def t(self) -> NDArray[np.float64]:
        """Sample times [s]."""
        return self.t_ns / 1e9

    @property
    def has_diagnostics(self) -> bool:
        """True when the bag had the diagnostics topic."""
        return bool(self.fields)

    def scalar(self, name: str) -> float | None:
        """First value of a broadcast scalar diagnostics row (tf, tau_max, ...) or None."""
        row = self.fields.get(name)
        if row is None or row.size == 0 or not np.isfinite(row[0, 0]):
            return None
        return float(row[0, 0])

    @property
    def t0(self) -> float:
        """Manoeuvre start [s]: ``t - t_manoeuvre`` of the first sample, else ``t[0]``."""
        tm = self.scalar("t_manoeuvre")
        return float(self.t[0] - tm) if tm is not None else float(self.t[0])

    def estimates(self) -> dict[str, tuple[float, ...]]:
        """Final value of every adaptive row (``delta``, ``d0``..``d2`` and unknown rows)."""
        names = [k for k in self.fields if k in ADAPTIVE_FIELDS or k not in KNOWN_FIELDS]
        return {k: tuple(float(x) for x in self.fields[k][-1]) for k in names}


def _label_value(labels: Sequence[str], key: str) -> str | None:
    for lab in labels:
        if lab.startswith(key + "="):
            return lab[len(key) + 1 :]
    return None


def _every_value(_labels: tuple[str, ...]) -> slice:
    """Every diagnostics value, as a selection: the reader then stores them column-major, so
    each field of each joint is contiguous. A 1-hour bag's block is (3.6 M, 2F) values; a row
    of it read across the C-ordered block costs a cache miss per sample (about 40 ms per
    joint and field, against 3 ms contiguous), and the plots and metrics read each one."""
    return slice(None)


def _diagnostics_rows(
    cols: MultiArrayColumns, source: str
) -> tuple[dict[str, NDArray[np.float64]], str | None, dict[str, str]]:
    fields_v = _label_value(cols.labels, "fields")
    joints_v = _label_value(cols.labels, "joints")
    if fields_v is None or joints_v is None:
        raise BagError(f"{source}: diagnostics layout has no fields=/joints= labels")
    names = fields_v.split(",")
    n = len(joints_v.split(","))
    if cols.data.shape[1] != len(names) * n:
        raise BagError(
            f"{source}: diagnostics carry {cols.data.shape[1]} values for "
            f"{len(names)} fields x {n} joints"
        )
    # data[:, i*n + j] is field i of joint j (dim 0 "fields" has stride F*n, dim 1 "joints"
    # stride n): each field is a block of n columns.
    rows = {name: cols.data[:, i * n : (i + 1) * n] for i, name in enumerate(names)}
    extra = {
        lab.split("=", 1)[0]: lab.split("=", 1)[1]
        for lab in cols.labels
        if "=" in lab and lab.split("=", 1)[0] not in ("fields", "joints", "controller")
    }
    return rows, _label_value(cols.labels, "controller"), extra


def _exact(stamps: NDArray[np.int64], at: NDArray[np.int64]) -> NDArray[np.int64]:
    """Index in ``stamps`` (sorted) of each ``at`` value, -1 where absent."""
    if stamps.size == 0:
        return np.full(at.size, -1, dtype=np.int64)
    if stamps.size == at.size and np.array_equal(stamps, at):
        return np.arange(at.size, dtype=np.int64)  # the usual case: one stamp grid
    idx = np.clip(np.searchsorted(stamps, at), 0, stamps.size - 1)
    return np.where(stamps[idx] == at, idx, -1)


def _pick(values: NDArray[np.float64], idx: NDArray[np.int64], n: int) -> NDArray[np.float64]:
    """Rows ``idx`` of ``values`` (N, n) -> C-ordered (len(idx), n); NaN rows where idx < 0."""
    ok = idx >= 0
    if not values.size or not ok.all():
        out = np.full((idx.size, n), np.nan)
        if values.size:
            out[ok] = values[idx[ok]]
        return out
    # Every row present: one 1-D take per joint (the JointState columns are joint-major, so
    # each is a contiguous gather; 3x faster than the row-wise fancy index on 3.6 M rows).
    out = np.empty((idx.size, n))
    for j in range(n):
        out[:, j] = values[:, j].take(idx)
    return out


def _reference_at(
    ref: TrajectoryColumns | None, t_ns: NDArray[np.int64], n: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """q_d, q̇_d, q̈_d at ``t_ns`` from the latest reference point at or before each instant,
    extrapolated over the gap dt > 0 with that point's velocity and acceleration (a missing
    acceleration counts as 0); NaN before the first point."""
    if ref is None or ref.stamp_ns.size == 0:
        nan = np.full((t_ns.size, n), np.nan)
        return nan, nan.copy(), nan.copy()
    idx = np.searchsorted(ref.stamp_ns, t_ns, side="right") - 1
    before = idx < 0
    k = np.maximum(idx, 0) if before.any() else idx
    dt = (t_ns - ref.stamp_ns[k]) / 1e9
    q_d, qdot_d, a = (
        np.take(x, k, axis=0) for x in (ref.positions, ref.velocities, ref.accelerations)
    )
    # Extrapolate only the samples after their point (none when the points lie on the
    # samples' grid): q_d = p + v dt + a dt²/2, q̇_d = v + a dt, evaluated as before.
    ahead = dt > 0
    sel: slice | NDArray[np.intp] | None = (
        slice(None) if ahead.all() else np.flatnonzero(ahead) if ahead.any() else None
    )
    if sel is not None:
        d = dt[sel][:, None]
        a0 = a[sel]
        a0 = np.where(np.isnan(a0), 0.0, a0)
        v = qdot_d[sel]
        q_d[sel] = q_d[sel] + (v * d + 0.5 * a0 * d * d)
        qdot_d[sel] = v + a0 * d
    if before.any():
        for arr in (q_d, qdot_d, a):
            arr[before] = np.nan
    return q_d, qdot_d, a


def load_series(path: str | Path | Bag, topics: TopicNames | None = None) -> Series:
    """Read a bag into a :class:`Series`.

    Parameters
    ----------
    path : str, Path or Bag
        Bag directory or ``.mcap`` file, or a bag already open (left open: its owner closes
        it).
    topics : TopicNames, optional
        Topic names; the ARCHITECTURE.md defaults when None.

    Returns
    -------
    Series

    Raises
    ------
    BagError
        On an unreadable bag, a wrong topic type, no ``/joint_states`` nor diagnostics, or
        inconsistent diagnostics.
    """
    tn = topics or TopicNames()
    if isinstance(path, Bag):
        return _series(path, tn, str(path.path))
    with open_bag(path) as bag:
        return _series(bag, tn, str(path))


def _series(bag: Bag, tn: TopicNames, source: str) -> Series:
    custom = bag.custom_data()
    cols = read_columns(
        bag,
        {
            tn.joint_states: JOINT_STATE,
            tn.reference: TRAJECTORY,
            tn.commands: MULTI_ARRAY,
            tn.diagnostics: MULTI_ARRAY,
        },
        keep={tn.diagnostics: _every_value},
    )
    js = cols.get(tn.joint_states)
    diag = cols.get(tn.diagnostics)
    ref = cols.get(tn.reference)
    cmd = cols.get(tn.commands)
    assert js is None or isinstance(js, JointStateColumns)
    assert diag is None or isinstance(diag, MultiArrayColumns)
    assert ref is None or isinstance(ref, TrajectoryColumns)
    assert cmd is None or isinstance(cmd, MultiArrayColumns)

    rows: dict[str, NDArray[np.float64]] = {}
    controller: str | None = None
    extra: dict[str, str] = {}
    if diag is not None and diag.stamp_ns.size:
        rows, controller, extra = _diagnostics_rows(diag, source)
        t_ns = diag.stamp_ns
        joints_label = _label_value(diag.labels, "joints") or ""
        joints = tuple(joints_label.split(","))
    elif js is not None and js.stamp_ns.size:
        t_ns = js.stamp_ns
        joints = js.names
    else:
        raise BagError(f"{source}: no {tn.diagnostics} and no {tn.joint_states} messages")
    if "gravity" not in extra and custom.get("gravity_form"):
        extra["gravity"] = custom["gravity_form"]
    n = len(joints)
    if js is not None and js.names and len(js.names) != n:
        raise BagError(f"{source}: {len(js.names)} joints in {tn.joint_states}, {n} in diagnostics")

    js_idx = _exact(js.stamp_ns, t_ns) if js is not None else np.full(t_ns.size, -1)

    if "tau_cmd" in rows:
        tau, tau_source = rows["tau_cmd"], f"{tn.diagnostics} tau_cmd"
    elif cmd is not None and cmd.stamp_ns.size and cmd.data.shape[1] == n:
        tau = _pick(cmd.data, _exact(cmd.stamp_ns, t_ns), n)
        tau_source = f"{tn.commands} data"
    elif js is not None and js.stamp_ns.size:
        nxt = np.where(js_idx >= 0, js_idx + 1, -1)
        nxt[nxt >= js.stamp_ns.size] = -1
        tau = _pick(js.effort, nxt, n)
        if tau.shape[0] > 1:
            tau[-1] = tau[-2]
        tau_source = f"{tn.joint_states} effort of the next sample"
    else:
        tau, tau_source = np.full((t_ns.size, n), np.nan), "none"
    series = Series(
        source=source,
        joints=joints,
        t_ns=t_ns,
        e1=rows.get("e1", np.empty((0, n))),
        tau=tau,
        tau_source=tau_source,
        fields=rows,
        controller=controller,
        labels=extra,
        _js=js,
        _js_idx=js_idx,
        _ref=ref,
    )
    if "e1" not in rows:  # without diagnostics e1: from the measurement and the reference
        # set once on the instance just built (frozen), keeping its cached q and q_d
        object.__setattr__(series, "e1", series.q - series.q_d)
    return series

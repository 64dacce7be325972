"""Benchmark: column-wise bag decoding + metrics vs per-message decoding (rosbags, mcap_ros2).

Generates (vectorised CDR encoding, zstd chunks with CRCs, message indexes and a summary) a
recording of ``--minutes`` minutes at 1 kHz: /joint_states, /effort_controller/commands and
/tvsmc/diagnostics every sample, a /reference preview window of ``--window`` points every
``--reference-every`` samples (default 20 every 10, the layout of every figure since session 5;
``--window 200 --reference-every 100`` is what ``tvsmc run`` records with config/params.yaml:
the same points per second in a tenth of the messages). Then, in a fresh subprocess (so peak
RSS is that of the reading alone):

* ours: ``read_columns`` over the whole bag (diagnostics rows e1, tau_cmd, saturated kept) and
  ``compute_metrics`` -> messages/s;
* baselines, same run, on a sample of the same bag's messages (the first ``--sample`` in log
  order, all four topics): ``rosbags`` typestore ``deserialize_cdr`` and the ``mcap_ros2``
  decoder, per message on the raw bytes (I/O not counted: favours the baselines).

Ours is measured twice: serial (``workers=0``) and automatic (forked worker processes on a
large bag; peak RSS of this process and of the largest worker reported apart). And a third
time as the user gets it: ``analyze_bag``, what ``tvsmc analyze`` computes (all four topics,
the series aligned, the reference interpolated, the metrics), printing aside. All four
measurements run ``--repeat`` rounds, interleaved, and the best of each is compared (on a
shared machine the load varies within a run); CPU seconds are reported too (workers included).

A ceiling is measured too: the chunks decompressed and CRC-checked on all CPUs with no decoding
(what any reader of this bag must do first). Prints figures, the ratio against the faster
baseline (target >= 50x) and the fraction of the ceiling reached.

Usage: ``python bench/bench_analysis.py [--minutes 60] [--keep DIR] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path
from typing import BinaryIO

import numpy as np
import zstandard

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tvsmc_ros.analysis.series import KNOWN_FIELDS  # noqa: E402

NS = 1_000_000_000
H_NS = 1_000_000
N_JOINTS = 2
FIELDS = list(KNOWN_FIELDS)
"""The diagnostics rows the controller publishes (docs/ARCHITECTURE.md), in its order."""
CHUNK_SAMPLES = 2000  # divides 10 s: stamp-label lengths never change inside a chunk
MAGIC = b"\x89MCAP0\r\n"
TOPICS = {
    1: ("/joint_states", "sensor_msgs/msg/JointState"),
    2: ("/effort_controller/commands", "std_msgs/msg/Float64MultiArray"),
    3: ("/tvsmc/diagnostics", "std_msgs/msg/Float64MultiArray"),
    4: ("/reference", "trajectory_msgs/msg/JointTrajectory"),
}


# -- a tiny CDR template encoder (values patched in afterwards with numpy) ----------------------


class _Enc:
    def __init__(self) -> None:
        self.b = bytearray(b"\x00\x01\x00\x00")
        self.at: dict[str, int] = {}

    def align(self, n: int) -> None:
        self.b += bytes((-(len(self.b) - 4)) % n)

    def u32(self, v: int, name: str | None = None) -> None:
        self.align(4)
        if name:
            self.at[name] = len(self.b)
        self.b += struct.pack("<I", v)

    def i32(self, v: int, name: str | None = None) -> None:
        self.align(4)
        if name:
            self.at[name] = len(self.b)
        self.b += struct.pack("<i", v)

    def string(self, s: str, name: str | None = None) -> None:
        raw = s.encode() + b"\x00"
        self.u32(len(raw))
        if name:
            self.at[name] = len(self.b)
        self.b += raw

    def f64s(self, n: int, name: str) -> None:
        self.u32(n)
        if n:
            self.align(8)
        self.at[name] = len(self.b)
        self.b += bytes(8 * n)


def _label(sec_digits: int) -> str:
    return "stamp=" + "0" * sec_digits + ".000000000"


def _tpl_joint_state() -> _Enc:
    e = _Enc()
    e.i32(0, "sec")
    e.u32(0, "nsec")
    e.string("")
    e.u32(N_JOINTS)
    for j in range(N_JOINTS):
        e.string(f"joint{j + 1}")
    for f in ("position", "velocity", "effort"):
        e.f64s(N_JOINTS, f)
    return e


def _tpl_multi(dims: list[tuple[str, int, int]], n_data: int) -> _Enc:
    e = _Enc()
    e.u32(len(dims))
    for i, (lab, size, stride) in enumerate(dims):
        e.string(lab, f"label{i}")
        e.u32(size)
        e.u32(stride)
    e.u32(0)
    e.f64s(n_data, "data")
    return e


def _tpl_reference(points: int) -> _Enc:
    e = _Enc()
    e.i32(0, "sec")
    e.u32(0, "nsec")
    e.string("")
    e.u32(N_JOINTS)
    for j in range(N_JOINTS):
        e.string(f"joint{j + 1}")
    e.u32(points)
    for i in range(points):
        for f in ("positions", "velocities", "accelerations"):
            e.f64s(N_JOINTS, f"{i}.{f}")
        e.f64s(0, f"{i}.effort")
        e.i32(0, f"{i}.tsec")
        e.u32(i * H_NS, f"{i}.tnsec")
    return e


def _put(rows: np.ndarray, off: int, values: np.ndarray, dtype: str) -> None:
    """Write ``values`` (K,) or (K, m) of ``dtype`` into byte columns ``off..`` of ``rows``."""
    v = np.ascontiguousarray(values, dtype=dtype)
    k = rows.shape[0]
    width = v.dtype.itemsize * (v.size // k)
    rows[:, off : off + width] = v.reshape(k, -1).view(np.uint8).reshape(k, width)


def _put_digits(rows: np.ndarray, off: int, values: np.ndarray, width: int) -> None:
    powers = 10 ** np.arange(width - 1, -1, -1, dtype=np.int64)
    rows[:, off : off + width] = (48 + (values[:, None] // powers) % 10).astype(np.uint8)


def _records(channel: int, payload: np.ndarray, log_ns: np.ndarray) -> np.ndarray:
    """MCAP message records (K, 31 + L) around payload rows (K, L)."""
    k, length = payload.shape
    rec = np.zeros((k, 31 + length), dtype=np.uint8)
    rec[:, 0] = 0x05
    _put(rec, 1, np.full(k, 22 + length), "<u8")
    _put(rec, 9, np.full(k, channel), "<u2")
    _put(rec, 11, np.arange(k), "<u4")
    _put(rec, 15, log_ns, "<u8")
    _put(rec, 23, log_ns, "<u8")
    rec[:, 31:] = payload
    return rec


def _signals(t: np.ndarray) -> dict[str, np.ndarray]:
    tm = t[:, None] * np.ones(N_JOINTS)
    e1 = 0.5 * np.exp(-5.0 * (tm % 60.0)) * np.array([1.0, -1.0])
    tau_unsat = 80.0 * np.exp(-3.0 * (tm % 60.0)) * np.cos(tm * [1.0, 2.0]) + np.sin(900 * tm)
    return {
        "q": np.sin(tm * [1.0, 1.5]) + e1,
        "qdot": np.cos(tm * [1.0, 1.5]),
        "e1": e1,
        "tau_unsat": tau_unsat,
        "tau_cmd": np.clip(tau_unsat, -50.0, 50.0),
    }


def generate(
    path: Path, minutes: float, reference_every: int, window: int, compression: str = "zstd"
) -> dict[int, int]:
    """Write the synthetic recording; returns message counts per channel id (``TOPICS``)."""
    n_samples = int(round(minutes * 60_000))
    counts = dict.fromkeys(TOPICS, 0)
    comp = zstandard.ZstdCompressor(level=1, threads=-1) if compression == "zstd" else None
    chunk_index: list[bytes] = []
    js_t = _tpl_joint_state()
    ref_t = _tpl_reference(window)
    with path.open("wb") as fh:
        fh.write(MAGIC)
        _write_record(fh, 0x01, _str("ros2") + _str("bench_analysis"))
        for start in range(0, n_samples, CHUNK_SAMPLES):
            k = np.arange(start, min(start + CHUNK_SAMPLES, n_samples), dtype=np.int64)
            t_ns = k * H_NS
            digits = len(str(int(t_ns[-1] // NS)))
            cmd_t = _tpl_multi([("joint", N_JOINTS, N_JOINTS), (_label(digits), 1, 1)], N_JOINTS)
            diag_t = _tpl_multi(
                [
                    ("fields=" + ",".join(FIELDS), len(FIELDS), len(FIELDS) * N_JOINTS),
                    ("joints=joint1,joint2", N_JOINTS, N_JOINTS),
                    (_label(digits), 1, 1),
                    ("controller=atvsmc", 1, 1),
                ],
                len(FIELDS) * N_JOINTS,
            )
            sig = _signals(t_ns / 1e9)
            sec, nsec = t_ns // NS, t_ns % NS
            js = np.tile(np.frombuffer(bytes(js_t.b), np.uint8), (k.size, 1))
            _put(js, js_t.at["sec"], sec, "<i4")
            _put(js, js_t.at["nsec"], nsec, "<u4")
            _put(js, js_t.at["position"], sig["q"], "<f8")
            _put(js, js_t.at["velocity"], sig["qdot"], "<f8")
            _put(
                js,
                js_t.at["effort"],
                np.vstack((sig["tau_cmd"][:1] * 0, sig["tau_cmd"][:-1])),
                "<f8",
            )
            rows = []
            for tpl, data, ch in (
                (cmd_t, sig["tau_cmd"], 2),
                (diag_t, _diag_block(sig, t_ns / 1e9), 3),
            ):
                m = np.tile(np.frombuffer(bytes(tpl.b), np.uint8), (k.size, 1))
                lab = tpl.at["label1"] if ch == 2 else tpl.at["label2"]
                _put_digits(m, lab + 6, sec, digits)
                _put_digits(m, lab + 7 + digits, nsec, 9)
                _put(m, tpl.at["data"], data, "<f8")
                rows.append((ch, m))
            sample_recs = [
                _records(1, js, t_ns + 1000),
                _records(2, rows[0][1], t_ns + 2000),
                _records(3, rows[1][1], t_ns + 3000),
            ]
            kr = k[k % reference_every == 0]
            ref = np.tile(np.frombuffer(bytes(ref_t.b), np.uint8), (kr.size, 1))
            tr = kr * H_NS
            _put(ref, ref_t.at["sec"], tr // NS, "<i4")
            _put(ref, ref_t.at["nsec"], tr % NS, "<u4")
            for i in range(window):
                ti = (tr + i * H_NS) / 1e9
                w = np.array([1.0, 1.5])
                _put(ref, ref_t.at[f"{i}.positions"], np.sin(np.outer(ti, w)), "<f8")
                _put(ref, ref_t.at[f"{i}.velocities"], w * np.cos(np.outer(ti, w)), "<f8")
                _put(ref, ref_t.at[f"{i}.accelerations"], -w * w * np.sin(np.outer(ti, w)), "<f8")
            ref_recs = _records(4, ref, tr + 500)
            body = _chunk_body(ref_recs, sample_recs)
            counts[1] += k.size
            counts[2] += k.size
            counts[3] += k.size
            counts[4] += kr.size
            chunk_index.append(_write_chunk(fh, comp, body, ref_recs, tr + 500, sample_recs, t_ns))
        _write_summary(fh, chunk_index, counts, n_samples)
    return counts


def _diag_block(sig: dict[str, np.ndarray], t: np.ndarray) -> np.ndarray:
    n = t.size
    ones = np.ones((n, N_JOINTS))
    rows = {
        "e1": sig["e1"],
        "e2": -5.0 * sig["e1"],
        "s": 0.01 * np.sin(50 * t)[:, None] * ones,
        "z": 0.0 * ones,
        "tau_unsat": sig["tau_unsat"],
        "tau_cmd": sig["tau_cmd"],
        "saturated": (np.abs(sig["tau_unsat"]) > 50.0).astype(float),
        "t_manoeuvre": t[:, None] * ones,
        "tf": ones,
        "tau_max": 50.0 * ones,
        "delta": (1.0 + 1e-4 * t)[:, None] * ones,
        "d0": (1e-4 * t)[:, None] * ones,
        "d1": (2e-4 * t)[:, None] * ones,
        "d2": (3e-4 * t)[:, None] * ones,
        "rejected_inputs": 0.0 * ones,
        "safe_hold": 0.0 * ones,
    }
    return np.stack([rows[f] for f in FIELDS], axis=1).reshape(n, -1)


def _str(s: str) -> bytes:
    raw = s.encode()
    return struct.pack("<I", len(raw)) + raw


def _write_record(fh: BinaryIO, op: int, body: bytes) -> int:
    pos = fh.tell()
    fh.write(struct.pack("<BQ", op, len(body)) + body)
    return pos


def _chunk_body(ref_recs: np.ndarray, sample_recs: list[np.ndarray]) -> bytes:
    interleaved = np.concatenate(sample_recs, axis=1)  # js, cmd, diag of one sample per row
    return ref_recs.tobytes() + interleaved.tobytes()


def _write_chunk(
    fh: BinaryIO,
    comp: zstandard.ZstdCompressor | None,
    body: bytes,
    ref_recs: np.ndarray,
    ref_log: np.ndarray,
    sample_recs: list[np.ndarray],
    t_ns: np.ndarray,
) -> bytes:
    compressed = comp.compress(body) if comp is not None else body
    name = "zstd" if comp is not None else ""
    start_t, end_t = int(t_ns[0]), int(t_ns[-1] + 3000)
    # The chunk's CRC, as the recorder's mcap writer and rosbag2's write it (0 would mean "no
    # CRC": the reader would skip its check, about 0.5 CPU s on this bag, unlike on real bags).
    head = struct.pack("<QQQI", start_t, end_t, len(body), zlib.crc32(body)) + _str(name)
    chunk_pos = _write_record(fh, 0x06, head + struct.pack("<Q", len(compressed)) + compressed)
    chunk_len = fh.tell() - chunk_pos
    # message indexes: (log time, offset) of each channel's records in the uncompressed chunk
    index: dict[int, tuple[np.ndarray, np.ndarray]] = {
        4: (ref_log, np.arange(ref_recs.shape[0], dtype=np.int64) * ref_recs.shape[1])
    }
    row = sum(r.shape[1] for r in sample_recs)
    base = ref_recs.size + np.arange(t_ns.size, dtype=np.int64) * row
    col = 0
    for ch, recs in zip((1, 2, 3), sample_recs, strict=True):
        index[ch] = (t_ns + 1000 * ch, base + col)
        col += recs.shape[1]
    index_start = fh.tell()
    index_offsets = b""
    for ch, (times, off) in index.items():
        pairs = np.empty((off.size, 2), dtype="<u8")
        pairs[:, 0], pairs[:, 1] = times, off
        pos = _write_record(fh, 0x07, struct.pack("<HI", ch, pairs.nbytes) + pairs.tobytes())
        index_offsets += struct.pack("<HQ", ch, pos)
    index_len = fh.tell() - index_start
    return (
        struct.pack("<QQQQ", start_t, end_t, chunk_pos, chunk_len)
        + struct.pack("<I", len(index_offsets))
        + index_offsets
        + struct.pack("<Q", index_len)
        + _str(name)
        + struct.pack("<QQ", len(compressed), len(body))
    )


def _write_summary(
    fh: BinaryIO, chunk_index: list[bytes], counts: dict[int, int], n_samples: int
) -> None:
    _write_record(fh, 0x0F, struct.pack("<I", 0))
    summary_start = fh.tell()
    types = sorted({t for _topic, t in TOPICS.values()})
    for sid, t in enumerate(types, start=1):
        text = _ROS2MSG[t].encode()
        _write_record(fh, 0x03, struct.pack("<H", sid) + _str(t) + _str("ros2msg") + _u32b(text))
    for cid, (topic, t) in TOPICS.items():
        sid = types.index(t) + 1
        body = struct.pack("<HH", cid, sid) + _str(topic) + _str("cdr") + struct.pack("<I", 0)
        _write_record(fh, 0x04, body)
    stats = struct.pack(
        "<QHIIII", sum(counts.values()), len(types), len(TOPICS), 0, 0, len(chunk_index)
    )
    stats += struct.pack("<QQ", 0, n_samples * H_NS)
    per = b"".join(struct.pack("<HQ", c, n) for c, n in counts.items())
    _write_record(fh, 0x0B, stats + struct.pack("<I", len(per)) + per)
    for rec in chunk_index:
        _write_record(fh, 0x08, rec)
    summary_offset_start = fh.tell()
    _write_record(fh, 0x02, struct.pack("<QQI", summary_start, summary_offset_start, 0))
    fh.write(MAGIC)


def _u32b(raw: bytes) -> bytes:
    return struct.pack("<I", len(raw)) + raw


_SEP = "\n" + "=" * 80 + "\n"
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id"
_ROS2MSG = {
    "sensor_msgs/msg/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort" + _SEP + _HEADER + _SEP + _TIME
    ),
    "std_msgs/msg/Float64MultiArray": (
        "std_msgs/MultiArrayLayout layout\nfloat64[] data"
        + _SEP
        + "MSG: std_msgs/MultiArrayLayout\nstd_msgs/MultiArrayDimension[] dim\n"
        "uint32 data_offset"
        + _SEP
        + "MSG: std_msgs/MultiArrayDimension\nstring label\nuint32 size\nuint32 stride"
    ),
    "trajectory_msgs/msg/JointTrajectory": (
        "std_msgs/Header header\nstring[] joint_names\n"
        "trajectory_msgs/JointTrajectoryPoint[] points"
        + _SEP
        + _HEADER
        + _SEP
        + _TIME
        + _SEP
        + "MSG: trajectory_msgs/JointTrajectoryPoint\nfloat64[] positions\n"
        "float64[] velocities\nfloat64[] accelerations\nfloat64[] effort\n"
        "builtin_interfaces/Duration time_from_start"
        + _SEP
        + "MSG: builtin_interfaces/Duration\nint32 sec\nuint32 nanosec"
    ),
}


# -- measurements (run in a fresh process) ------------------------------------------------------


def _cpu_since(cpu_start: float) -> float:
    """CPU seconds of this process since ``cpu_start`` (``time.process_time()``) plus all of
    its reaped child processes' (the reader's workers; each measurement runs in a fresh
    process, so the children are its own)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() - cpu_start + children.ru_utime + children.ru_stime


def _peak_rss_mb(who: int) -> float:
    """Peak RSS [MB] of this process (``RUSAGE_SELF``) or of its largest reaped child."""
    return resource.getrusage(who).ru_maxrss / 1024.0


def measure_ours(path: Path, workers: int | None = None) -> dict[str, float]:
    """Column decoding of the whole bag + metrics; returns figures.

    ``workers``: as :func:`read_columns` (None: automatic, parallel on a large bag; 0: serial).
    Peak RSS is reported for this process and, separately, for the largest worker process.
    """
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tvsmc_ros.bag.columns import MultiArrayColumns, read_columns
    from tvsmc_ros.bag.memory import no_hugepage_advice
    from tvsmc_ros.bag.reader import open_bag
    from tvsmc_ros.core.metrics import compute_metrics

    def keep_rows(labels: tuple[str, ...]) -> np.ndarray:
        names = next(lab for lab in labels if lab.startswith("fields="))[7:].split(",")
        rows = [names.index(f) for f in ("e1", "tau_cmd", "saturated")]
        return np.array([r * N_JOINTS + j for r in rows for j in range(N_JOINTS)])

    t_start = time.perf_counter()
    cpu_start = time.process_time()
    with no_hugepage_advice(), open_bag(path) as bag:  # as analyze_bag runs the reader
        total = sum(t.count for t in bag.topics().values())
        cols = read_columns(
            bag,
            dict(TOPICS.values()),  # every topic of the bag: topic -> type
            keep={"/tvsmc/diagnostics": keep_rows},
            workers=workers,
        )
        t_read = time.perf_counter() - t_start
        diag = cols["/tvsmc/diagnostics"]
        assert isinstance(diag, MultiArrayColumns)
        # The kept rows' columns as views (e1, tau_cmd, saturated: N_JOINTS columns each), as
        # the analysis takes them; a reshape to (N, 3, n) would copy the Fortran-ordered block.
        e1, tau, sat = (diag.data[:, k * N_JOINTS : (k + 1) * N_JOINTS] for k in range(3))
        t = diag.stamp_ns / 1e9
        m = compute_metrics(t, e1, tau, tf=1.0, tau_max=50.0, t0=0.0, saturated=sat)
    elapsed = time.perf_counter() - t_start
    return {
        "messages": float(total),
        "seconds_read": t_read,
        "seconds_total": elapsed,
        "msgs_per_s": total / elapsed,
        "cpu_s": _cpu_since(cpu_start),
        "peak_rss_mb": _peak_rss_mb(resource.RUSAGE_SELF),
        "peak_rss_workers_mb": _peak_rss_mb(resource.RUSAGE_CHILDREN),
        "iae_joint1": m.iae[0],
        "isv_joint1": m.isv[0],
        "output_mb": sum(
            getattr(c, f).nbytes
            for c in cols.values()
            for f in ("stamp_ns", "data", "position", "velocity", "effort", "positions")
            if hasattr(c, f)
        )
        / 1e6,
    }


def measure_analyze(path: Path) -> dict[str, float]:
    """What ``tvsmc analyze BAG`` computes, timed: ``analyze_bag`` (the four topics read, the
    series aligned on the diagnostics' stamps, the reference interpolated, the metrics, the
    grid's missing samples), without printing. Messages: all of the bag's."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tvsmc_ros.analysis.report import analyze_bag
    from tvsmc_ros.bag.reader import open_bag

    with open_bag(path) as bag:
        total = sum(t.count for t in bag.topics().values())
    t_start, cpu_start = time.perf_counter(), time.process_time()
    r = analyze_bag(path)
    elapsed = time.perf_counter() - t_start
    return {
        "messages": float(total),
        "seconds_total": elapsed,
        "msgs_per_s": total / elapsed,
        "cpu_s": _cpu_since(cpu_start),
        "peak_rss_mb": _peak_rss_mb(resource.RUSAGE_SELF),
        "iae_joint1": float(r.metrics.iae[0]),
        "isv_joint1": float(r.metrics.isv[0]),
    }


def measure_ceiling(path: Path) -> dict[str, float]:
    """Decompression + CRC check of every chunk, no decoding, on all CPUs: what the reader must
    do before it decodes anything, so the most any decoder of these chunks can reach on this
    machine [messages/s]. Each thread opens the bag itself (a file handle and a zstd context are
    not shared across threads) and runs the reader's own chunk decompression (size and CRC
    checks) on its share of the chunks; zstd and zlib.crc32 release the GIL."""
    from concurrent.futures import ThreadPoolExecutor

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tvsmc_ros.bag.reader import open_bag

    threads = os.cpu_count() or 1

    def share(i: int) -> int:
        with open_bag(path) as bag:
            (mf,) = bag._files  # the bench bag is one file; its chunk index (summary)
            return sum(len(mf.decompress(ref)) for ref in mf.chunks[i::threads])

    t0, c0 = time.perf_counter(), time.process_time()
    with open_bag(path) as bag:
        total = sum(t.count for t in bag.topics().values())
    with ThreadPoolExecutor(threads) as pool:
        nbytes = sum(pool.map(share, range(threads)))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "messages": float(total),
        "msgs_per_s": total / wall,
        "msgs_per_cpu_s": total / cpu,
        "mb": nbytes / 1e6,
        "seconds": wall,
    }


def _sample_raw(path: Path, n: int) -> list[tuple[str, str, bytes]]:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tvsmc_ros.bag.reader import open_bag

    types = {topic: t for topic, t in TOPICS.values()}
    out = []
    with open_bag(path) as bag:
        for msg in bag.messages():
            out.append((msg.topic, types[msg.topic], msg.data))
            if len(out) >= n:
                break
    return out


def measure_rosbags(path: Path, n: int) -> dict[str, float]:
    """Per-message rosbags deserialize_cdr on raw bytes (I/O excluded): messages/s, CPU s."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    sample = _sample_raw(path, n)
    t0, c0 = time.perf_counter(), time.process_time()
    for _topic, typ, data in sample:
        ts.deserialize_cdr(data, typ)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"msgs_per_s": len(sample) / wall, "msgs_per_cpu_s": len(sample) / cpu}


def measure_mcap_ros2(path: Path, n: int) -> dict[str, float]:
    """Per-message mcap_ros2 decoder on the same raw sample (I/O excluded); messages/s.

    (The ``mcap`` SeekingReader's own iteration was tried first: on the 1-hour bag it grew past
    7 GB of RSS, so the decoder is fed the raw bytes like the rosbags baseline.)
    """
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    decoders = {}
    for sid, (_topic, t) in enumerate(sorted(set(TOPICS.values())), start=1):
        schema = Schema(id=sid, name=t, encoding="ros2msg", data=_ROS2MSG[t].encode())
        decoder = factory.decoder_for("cdr", schema)
        if decoder is None:
            raise SystemExit(f"mcap_ros2 has no decoder for {t}")
        decoders[t] = decoder
    sample = _sample_raw(path, n)
    t0, c0 = time.perf_counter(), time.process_time()
    for _topic, typ, data in sample:
        decoders[typ](data)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"msgs_per_s": len(sample) / wall, "msgs_per_cpu_s": len(sample) / cpu}


def _child(mode: str, path: Path, n: int) -> dict[str, float]:
    res = subprocess.run(
        [sys.executable, __file__, "--child", mode, "--bag", str(path), "--sample", str(n)],
        capture_output=True,
        text=True,
        check=False,
    )
    if res.returncode != 0:
        raise SystemExit(f"bench child {mode} failed: {res.stderr.strip().splitlines()[-1:]}")
    out: dict[str, float] = json.loads(res.stdout)
    return out


_MODES = ("ours_serial", "ours", "analyze", "rosbags", "mcap_ros2", "ceiling")


def _describe(mode: str, f: dict[str, float]) -> str:
    if mode == "ceiling":
        return (
            f"ceiling: decompression + CRC only, no decoding, {os.cpu_count()} threads: "
            f"{f['mb']:,.0f} MB in {f['seconds']:.2f} s = {f['msgs_per_s']:,.0f} msgs/s; "
            f"load {f['load']:.1f}"
        )
    if mode == "analyze":
        return (
            f"tvsmc analyze's analyze_bag (read, align, metrics): {f['messages']:,.0f} messages "
            f"in {f['seconds_total']:.2f} s (CPU {f['cpu_s']:.2f} s) = {f['msgs_per_s']:,.0f} "
            f"msgs/s, peak RSS {f['peak_rss_mb']:.0f} MB; IAE1 {f['iae_joint1']:.6g} rad s, "
            f"ISV1 {f['isv_joint1']:.6g}; load {f['load']:.1f}"
        )
    if mode == "rosbags":
        what = "rosbags deserialize_cdr per message (I/O excluded)"
    elif mode == "mcap_ros2":
        what = "mcap_ros2 decoder per message (same sample, I/O excluded)"
    else:
        kind = "serial" if mode == "ours_serial" else "automatic: parallel if large"
        return (
            f"ours ({kind}; column reader + metrics): {f['messages']:,.0f} messages in "
            f"{f['seconds_total']:.2f} s (read {f['seconds_read']:.2f} s, CPU {f['cpu_s']:.2f} s) "
            f"= {f['msgs_per_s']:,.0f} msgs/s, peak RSS {f['peak_rss_mb']:.0f} MB (largest "
            f"worker {f['peak_rss_workers_mb']:.0f} MB; columns kept {f['output_mb']:.0f} MB); "
            f"IAE1 {f['iae_joint1']:.6g} rad s, ISV1 {f['isv_joint1']:.6g}; load {f['load']:.1f}"
        )
    return (
        f"{what}: {f['msgs_per_s']:,.0f} msgs/s ({f['msgs_per_cpu_s']:,.0f} per CPU s); "
        f"load {f['load']:.1f}"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=60.0, help="recording length [min]")
    p.add_argument("--sample", type=int, default=60_000, help="baseline sample [messages]")
    p.add_argument("--reference-every", type=int, default=10, help="samples per window")
    p.add_argument("--window", type=int, default=20, help="points per reference window")
    p.add_argument("--keep", type=Path, help="write the bag here and keep it")
    p.add_argument(
        "--repeat",
        type=int,
        default=3,
        help="rounds of all measurements, interleaved; the best of each is compared "
        "(a shared machine's load varies during a run)",
    )
    p.add_argument(
        "--compression", choices=("zstd", "none"), default="zstd", help="chunk compression"
    )
    p.add_argument("--child", choices=_MODES, help=argparse.SUPPRESS)
    p.add_argument("--bag", type=Path, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        fn = {
            "ours": lambda: measure_ours(args.bag),
            "ours_serial": lambda: measure_ours(args.bag, workers=0),
            "rosbags": lambda: measure_rosbags(args.bag, args.sample),
            "mcap_ros2": lambda: measure_mcap_ros2(args.bag, args.sample),
            "analyze": lambda: measure_analyze(args.bag),
            "ceiling": lambda: measure_ceiling(args.bag),
        }[args.child]
        print(json.dumps(fn()))
        return 0
    with tempfile.TemporaryDirectory(prefix="bench_analysis_") as tmp:
        path = (args.keep or Path(tmp)) / "bench.mcap"
        path.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        counts = generate(path, args.minutes, args.reference_every, args.window, args.compression)
        gen_s = time.perf_counter() - t0
        size_mb = path.stat().st_size / 1e6
        print(
            f"generated {args.minutes:g} min at 1 kHz: {sum(counts.values()):,} messages "
            f"({', '.join(f'{TOPICS[c][0]} {n:,}' for c, n in counts.items())}), "
            f"{size_mb:.0f} MB ({args.compression} chunks), in {gen_s:.1f} s",
            flush=True,
        )
        runs: dict[str, list[dict[str, float]]] = {m: [] for m in _MODES}
        for rnd in range(max(args.repeat, 1)):
            for mode in _MODES:
                figures = _child(mode, path, args.sample)
                figures["load"] = os.getloadavg()[0]
                runs[mode].append(figures)
                print(f"round {rnd + 1} {_describe(mode, figures)}", flush=True)
    best = {m: max(r, key=lambda f: f["msgs_per_s"]) for m, r in runs.items()}
    print("best of each:")
    for mode in _MODES:
        print(f"  {_describe(mode, best[mode])}")
    base = max(best["rosbags"]["msgs_per_s"], best["mcap_ros2"]["msgs_per_s"])
    base_cpu = max(best["rosbags"]["msgs_per_cpu_s"], best["mcap_ros2"]["msgs_per_cpu_s"])
    for mode in ("ours_serial", "ours", "analyze"):
        f = best[mode]
        print(
            f"ratio {mode} / faster baseline = {f['msgs_per_s'] / base:.1f}x wall-clock, "
            f"{f['messages'] / f['cpu_s'] / base_cpu:.1f}x per CPU second"
        )
    ceiling = best["ceiling"]["msgs_per_s"]
    print(
        f"ceiling / faster baseline = {ceiling / base:.1f}x: no decoder of these chunks can "
        f"beat it here; ours = {best['ours']['msgs_per_s'] / ceiling:.0%} of the ceiling"
    )
    for mode, what in (("ours", "column reader + metrics"), ("analyze", "tvsmc analyze")):
        ratio = best[mode]["msgs_per_s"] / base
        print(
            f"ratio {what} / faster baseline = {ratio:.1f}x (target >= 50x): "
            f"{'MET' if ratio >= 50 else 'NOT MET'}"
        )
    print(f"load average now {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    return 0


if __name__ == "__main__":
    sys.exit(main())

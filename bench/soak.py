"""Soak test (not part of CI): the realtime graph at 1 kHz with the recorder for N minutes.

Reports
- lost messages: /joint_states samples in the bag vs an independent witness subscriber in this
  process and vs the plant's own step count (its "done after K steps" log line; in realtime the
  plant publishes only the newest sample after a late wake-up, so grid gaps are counted
  separately as "skipped by the plant");
- RSS [MB] of every node process sampled every 10 s, and its growth from the first sample
  (after warm-up) to the last, against ``--rss-growth-mb`` (default 20 MB);
- control period p50/p99/max from the bag: differences of consecutive /joint_states header
  stamps (the plant's grid: 1 ms unless samples were skipped) and of the recorder's receive
  times of /effort_controller/commands (the command rate as seen on the wire), plus the
  command latency (receive time of a command - the stamp of the state it answers).

Usage::

    PYTHONPATH=. AMENT_PREFIX_PATH=<venv> python bench/soak.py --minutes 1 [--out DIR] [--json]

DDS stays on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a claimed ROS_DOMAIN_ID
unless one is set). Exit code 0 when every bound holds, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import struct
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tvsmc_ros.domain import localhost_env  # noqa: E402
from tvsmc_ros.graph import Graph, realtime_overrides, write_params  # noqa: E402
from tvsmc_ros.nodes.params import RECORDER_REALTIME_PRIORITY  # noqa: E402

TOPICS = ["/joint_states", "/reference", "/effort_controller/commands", "/tvsmc/diagnostics"]
NODES = ("recorder", "trajectory", "controller", "plant")
H_NS = 1_000_000


def rss_mb(pid: int) -> float | None:
    """VmRSS of ``pid`` [MB], None when it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def header_stamp(cdr: bytes) -> int:
    """Header stamp [ns] of a CDR message starting with std_msgs/Header (after the 4-byte
    encapsulation header: int32 sec, uint32 nanosec)."""
    sec, nsec = struct.unpack_from("<iI", cdr, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


def percentiles(values: np.ndarray) -> dict[str, float]:
    if values.size == 0:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan"), "n": 0}
    return {
        "p50": float(np.percentile(values, 50)),
        "p99": float(np.percentile(values, 99)),
        "max": float(values.max()),
        "n": int(values.size),
    }


class Witness:
    """Counts /joint_states in this process (raw bytes: cheap at 1 kHz), calls /plant/start."""

    def __init__(self) -> None:
        import rclpy
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        from tvsmc_ros.nodes.common import STREAM_QOS

        self.rclpy = rclpy
        rclpy.init(args=["--ros-args", "--disable-rosout-logs"])
        self.node = rclpy.create_node("soak_witness", enable_rosout=False)
        self.executor = rclpy.executors.SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.stamps: list[int] = []
        self.node.create_subscription(
            JointState,
            "/joint_states",
            self._on_state,
            STREAM_QOS,
            raw=True,
        )
        self.trigger = Trigger
        self.start_client = self.node.create_client(Trigger, "/plant/start")

    def _on_state(self, data: bytes) -> None:
        self.stamps.append(header_stamp(data))

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def start_plant(self) -> None:
        end = time.monotonic() + 30.0
        while not self.start_client.service_is_ready():
            if time.monotonic() > end:
                raise RuntimeError("/plant/start did not appear")
            self.spin(0.1)
        fut = self.start_client.call_async(self.trigger.Request())
        while not fut.done():
            self.spin(0.05)
        if not fut.result().success:
            raise RuntimeError(f"plant refused to start: {fut.result().message}")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def read_bag(bag: Path) -> dict[str, Any]:
    """Per-topic counts, /joint_states stamps, command (receive time, answered stamp)."""
    from mcap.reader import make_reader

    from tvsmc_ros.nodes.messages import CommandCodec

    codec = CommandCodec(2)
    counts: dict[str, int] = {}
    js: list[int] = []
    cmd_log: list[int] = []
    cmd_stamp: list[int] = []
    with open(next(bag.glob("*.mcap")), "rb") as fh:
        reader = make_reader(fh)
        for _, channel, msg in reader.iter_messages(log_time_order=True):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/joint_states":
                js.append(header_stamp(msg.data))
            elif channel.topic == "/effort_controller/commands":
                t_ns, _ = codec.decode(bytes(msg.data))
                cmd_log.append(msg.log_time)
                cmd_stamp.append(t_ns)
    return {"counts": counts, "js": js, "cmd_log": cmd_log, "cmd_stamp": cmd_stamp}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=10.0, help="run length [min] (default 10)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: a temp dir)")
    p.add_argument("--rss-growth-mb", type=float, default=20.0, help="allowed RSS growth [MB]")
    p.add_argument("--max-lost", type=int, default=0, help="allowed lost /joint_states")
    p.add_argument("--sample-period", type=float, default=10.0, help="RSS sampling period [s]")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    args = p.parse_args(argv)
    if not args.minutes > 0:
        p.error("--minutes must be > 0")
    out = args.out or Path(tempfile.mkdtemp(prefix="tvsmc_soak_"))
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "bag"
    if bag.exists():
        p.error(f"{bag} exists")
    env = dict(os.environ)
    domain = localhost_env(env)
    env["PYTHONPATH"] = os.pathsep.join(x for x in (str(REPO), env.get("PYTHONPATH", "")) if x)
    env.setdefault("PYTHONUNBUFFERED", "1")
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    duration = args.minutes * 60.0
    ov = realtime_overrides(plant={"duration": duration, "wait_for_start": True})
    ov["recorder"] = {
        "output": str(bag),
        "topics": TOPICS,
        "use_sim_time": False,
        "realtime_priority": RECORDER_REALTIME_PRIORITY,  # as in tvsmc run --realtime
    }
    params = write_params(out / "params.yaml", ov)
    print(
        f"soak: {args.minutes:g} min realtime 1 kHz, ROS_DOMAIN_ID={domain}, output {out}",
        flush=True,
    )
    graph = Graph(params, env=env, nodes=NODES, log_dir=out / "logs")
    witness = Witness()
    rss: dict[str, list[tuple[float, float]]] = {n: [] for n in NODES}
    t_start = 0.0
    codes: dict[str, int] = {}
    try:
        graph.start()
        end = time.monotonic() + 60.0
        while not all(f"subscribed to {t} " in graph.log("recorder") for t in TOPICS):
            if time.monotonic() > end or not all(graph.alive().values()):
                raise RuntimeError(
                    "recorder not subscribed to every topic:\n" + graph.log("recorder")[-2000:]
                )
            witness.spin(0.2)
        witness.start_plant()
        t_start = time.monotonic()
        next_sample = t_start + 5.0  # first sample after warm-up
        while graph.procs["plant"].poll() is None:
            if time.monotonic() > t_start + duration + 60.0:
                raise RuntimeError("the plant did not finish")
            witness.spin(0.2)
            if time.monotonic() >= next_sample:
                for name, proc in graph.procs.items():
                    mb = rss_mb(proc.pid)
                    if mb is not None:
                        rss[name].append((time.monotonic() - t_start, mb))
                next_sample += args.sample_period
        witness.spin(1.0)  # in-flight messages
    finally:
        codes = graph.stop(grace=20.0)
        witness.close()
    wall = time.monotonic() - t_start
    plant_log = graph.log("plant")
    m = re.search(r"done after (\d+) steps", plant_log)
    plant_steps = int(m.group(1)) if m else -1
    data = read_bag(bag)
    js = np.array(data["js"], dtype=np.int64)
    seen = np.array(sorted(set(witness.stamps)), dtype=np.int64)
    in_bag = set(data["js"])
    lost_vs_witness = int(sum(1 for t in seen if t not in in_bag))
    grid = (js[-1] - js[0]) // H_NS + 1 if js.size else 0
    skipped = int(grid - np.unique(js).size)
    period_ms = np.diff(js) / 1e6
    cmd_period_ms = np.diff(np.array(data["cmd_log"], dtype=np.int64)) / 1e6
    latency_ms = (np.array(data["cmd_log"]) - np.array(data["cmd_stamp"])) / 1e6
    growth = {n: (s[-1][1] - s[0][1]) if len(s) >= 2 else float("nan") for n, s in rss.items()}
    result = {
        "minutes": args.minutes,
        "wall_s": wall,
        "exit_codes": codes,
        "plant_steps": plant_steps,
        "bag_counts": data["counts"],
        "witness_joint_states": int(seen.size),
        "bag_joint_states": int(js.size),
        "lost_vs_witness": lost_vs_witness,
        "grid_samples_between_first_and_last": int(grid),
        "skipped_by_plant": skipped,
        "state_period_ms": percentiles(period_ms),
        "command_receive_period_ms": percentiles(cmd_period_ms),
        "command_latency_ms": percentiles(latency_ms),
        "rss_mb": {n: [round(v, 1) for _, v in s] for n, s in rss.items()},
        "rss_growth_mb": growth,
        "rss_growth_bound_mb": args.rss_growth_mb,
    }
    ok = (
        all(c == 0 for c in codes.values())
        and lost_vs_witness <= args.max_lost
        and all(not (g > args.rss_growth_mb) for g in growth.values())
    )
    result["ok"] = ok
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"exit codes: {codes}")
        print(
            f"plant steps {plant_steps}; witness saw {seen.size} /joint_states; bag holds "
            f"{js.size} (lost vs witness: {lost_vs_witness}); grid samples skipped by the "
            f"plant: {skipped} of {grid}"
        )
        print(f"bag counts: {data['counts']}")
        for name, key in (
            ("state stamp period", "state_period_ms"),
            ("command receive period", "command_receive_period_ms"),
            ("command latency", "command_latency_ms"),
        ):
            r = result[key]
            print(
                f"{name:24s} p50 {r['p50']:.3f} ms  p99 {r['p99']:.3f} ms  max {r['max']:.3f} "
                f"ms  (n={r['n']})"
            )
        for n in NODES:
            print(
                f"RSS {n:10s} {result['rss_mb'][n]} MB, growth {growth[n]:+.1f} MB "
                f"(bound {args.rss_growth_mb:g})"
            )
        print("soak: OK" if ok else "soak: FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, lambda s, f: (_ for _ in ()).throw(KeyboardInterrupt()))
    sys.exit(main())

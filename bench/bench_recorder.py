"""Recorder throughput: messages recorded without loss vs a bare rclpy raw subscriber.

One publisher process sends, per tick, a JointState (2 joints), a Float64MultiArray command
(2 values) and a diagnostics-size Float64MultiArray (15 fields x 2 joints, 4 labelled dims),
reliable, depth 1000. In the same run a bare raw-subscriber process (SingleThreadedExecutor,
counting only) and the recorder node process receive the same stream. Printed per tick rate:
achieved publish rate, messages counted by the baseline, messages in the bag, the ratio
recorded/baseline, and CPU seconds of both receivers. Rates step up until the recorder loses
messages (the max rate before loss).

Run: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=216 AMENT_PREFIX_PATH=<venv>
PYTHONPATH=. python bench/bench_recorder.py [--rates 1000 2000 ...] [--duration 3]
[--executor single|events]``
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from mcap.reader import make_reader

TOPICS = ("/joint_states", "/effort_controller/commands", "/tvsmc/diagnostics")

PUBLISHER = textwrap.dedent(
    """
    import sys, time
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    rate, duration, n_subs = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pj = node.create_publisher(JointState, "/joint_states", qos)
    pc = node.create_publisher(Float64MultiArray, "/effort_controller/commands", qos)
    pd = node.create_publisher(Float64MultiArray, "/tvsmc/diagnostics", qos)
    pubs = (pj, pc, pd)
    while min(p.get_subscription_count() for p in pubs) < n_subs:
        time.sleep(0.01)
    time.sleep(0.5)
    js = JointState(name=["joint1", "joint2"], position=[0.1, 0.2], velocity=[0.0, 0.0],
                    effort=[1.0, 2.0])
    cmd = Float64MultiArray(data=[1.0, 2.0])
    cmd.layout.dim = [MultiArrayDimension(label="joint", size=2, stride=2),
                      MultiArrayDimension(label="stamp=1.000000000", size=1, stride=1)]
    diag = Float64MultiArray(data=[0.5] * 30)
    diag.layout.dim = [
        MultiArrayDimension(label="fields=e1,e2,s,z,tau_unsat,tau_cmd,saturated,t_manoeuvre,"
                                  "tf,tau_max,delta,d0,d1,d2,rejected_inputs", size=15,
                            stride=30),
        MultiArrayDimension(label="joints=joint1,joint2", size=2, stride=2),
        MultiArrayDimension(label="stamp=1.000000000", size=1, stride=1),
        MultiArrayDimension(label="controller=rtvsmc", size=1, stride=1)]
    n = int(rate * duration)
    t0 = time.monotonic()
    for k in range(n):
        js.header.stamp.sec = k
        pj.publish(js)
        pc.publish(cmd)
        pd.publish(diag)
        wait = t0 + (k + 1) / rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
    elapsed = time.monotonic() - t0
    for p in pubs:
        p.wait_for_all_acked(Duration(seconds=10))
    print(f"{3 * n} {elapsed:.6f}", flush=True)
    rclpy.shutdown()
    """
)

COUNTER = textwrap.dedent(
    """
    import sys, time
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    rclpy.init()
    node = rclpy.create_node("bench_counter")
    count = [0]
    def cb(data):
        count[0] += 1
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(JointState, "/joint_states", cb, qos, raw=True)
    node.create_subscription(Float64MultiArray, "/effort_controller/commands", cb, qos, raw=True)
    node.create_subscription(Float64MultiArray, "/tvsmc/diagnostics", cb, qos, raw=True)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    print(f"{count[0]} {time.process_time():.3f}", flush=True)
    rclpy.try_shutdown()
    """
)


def cpu_seconds(pid: int) -> float:
    """User + system CPU time [s] of a live process, from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bag_count(bag: Path) -> int:
    """Messages in a closed bag, from its MCAP statistics."""
    with open(next(bag.glob("*.mcap")), "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics is not None
    return summary.statistics.message_count


def run_once(rate: float, duration: float, executor: str, workdir: Path) -> dict[str, float]:
    """One measurement at ``rate`` ticks/s; returns the figures."""
    env = dict(os.environ)
    bag = workdir / f"bench_{executor}_{int(rate)}"
    recorder = subprocess.Popen(
        [sys.executable, "-m", "tvsmc_ros.nodes.recorder", "--ros-args",
         "-p", f"output:={bag}", "-p", f"topics:=[{','.join(TOPICS)}]",
         "-p", f"executor:={executor}"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    counter = subprocess.Popen(
        [sys.executable, "-c", COUNTER], env=env, stdout=subprocess.PIPE, text=True
    )
    pub = subprocess.run(
        [sys.executable, "-c", PUBLISHER, str(rate), str(duration), "2"],
        env=env, capture_output=True, text=True, check=True, timeout=duration * 10 + 60,
    )  # fmt: skip
    sent, elapsed = pub.stdout.split()
    time.sleep(0.5)
    rec_cpu, base_cpu = cpu_seconds(recorder.pid), cpu_seconds(counter.pid)
    for proc in (recorder, counter):
        proc.send_signal(signal.SIGINT)
    recorder.wait(timeout=60)
    counted, _ = counter.communicate(timeout=60)[0].split()
    return {
        "rate": rate,
        "sent": int(sent),
        "pub_rate": int(sent) / float(elapsed),
        "baseline": int(counted),
        "recorded": bag_count(bag),
        "rec_cpu": rec_cpu,
        "base_cpu": base_cpu,
    }


def main() -> int:
    """Run the rate ladder and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", type=float, nargs="+", default=[1000, 2000, 3000, 4000])
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--executor", choices=("single", "events"), default="single")
    args = parser.parse_args()
    print(
        f"{'ticks/s':>8} {'sent':>7} {'pub msg/s':>9} {'baseline':>8} {'recorded':>8} "
        f"{'rec/base':>8} {'lost':>5} {'rec cpu s':>9} {'base cpu s':>10}"
    )
    max_ok = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for rate in args.rates:
            r = run_once(rate, args.duration, args.executor, Path(tmp))
            lost = r["sent"] - r["recorded"]
            ratio = r["recorded"] / r["baseline"] if r["baseline"] else float("nan")
            print(
                f"{r['rate']:8.0f} {r['sent']:7d} {r['pub_rate']:9.0f} {r['baseline']:8d} "
                f"{r['recorded']:8d} {ratio:8.3f} {lost:5d} {r['rec_cpu']:9.2f} "
                f"{r['base_cpu']:10.2f}",
                flush=True,
            )
            if lost:
                break
            max_ok = r["pub_rate"]
    print(f"max sustained without loss ({args.executor} executor): {max_ok:.0f} msgs/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

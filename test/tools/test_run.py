"""End-to-end tests of ``tvsmc run``: real node processes over real DDS, a real MCAP bag read
back with an independent reader (rosbags), the analysis report and the plots."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader

CLI = [sys.executable, "-m", "tvsmc_ros.tools.cli", "run"]


def _run(
    args: list[str], env: dict[str, str], timeout: float = 240.0
) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], env=env, capture_output=True, text=True, timeout=timeout)


def _counts(bag: Path) -> dict[str, int]:
    with AnyReader([bag]) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def _distinct_stamps(bag: Path) -> dict[str, int]:
    """Distinct sample stamps per topic (a lockstep resend repeats a stamp on the wire)."""
    stamps: dict[str, set[object]] = {}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/joint_states":
                key: object = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            elif conn.topic == "/clock":
                key = (msg.clock.sec, msg.clock.nanosec)
            elif conn.topic in ("/effort_controller/commands", "/tvsmc/diagnostics"):
                key = next(d.label for d in msg.layout.dim if d.label.startswith("stamp="))
            else:
                continue
            stamps.setdefault(conn.topic, set()).add(key)
    return {t: len(v) for t, v in stamps.items()}


def _leftovers(marker: Path) -> str:
    res = subprocess.run(["pgrep", "-af", str(marker)], capture_output=True, text=True)
    return "\n".join(ln for ln in res.stdout.splitlines() if "pgrep" not in ln)


@pytest.fixture(scope="module")
def lockstep_run(
    tmp_path_factory: pytest.TempPathFactory, ros_env: dict[str, str]
) -> tuple[Path, subprocess.CompletedProcess[str]]:
    out = tmp_path_factory.mktemp("run") / "paper"
    res = _run(["--duration", "2.0", "--out", str(out)], ros_env)
    return out, res


Run = tuple[Path, subprocess.CompletedProcess[str]]


def test_run_succeeds_and_writes_everything(lockstep_run: Run) -> None:
    out, res = lockstep_run
    assert res.returncode == 0, res.stdout + res.stderr
    assert (out / "bag" / "metadata.yaml").is_file()
    assert (out / "params.yaml").is_file()
    assert sorted(p.name for p in (out / "logs").iterdir()) == [
        "controller.log",
        "plant.log",
        "recorder.log",
        "trajectory.log",
    ]
    pngs = list((out / "plots").glob("*.png"))
    assert len(pngs) >= 4, pngs
    assert "IAE" in res.stdout


def test_lockstep_bag_loses_nothing(lockstep_run: Run) -> None:
    out, res = lockstep_run
    assert res.returncode == 0, res.stderr
    counts = _counts(out / "bag")
    distinct = _distinct_stamps(out / "bag")
    # 2 s at 1 kHz: the plant publishes samples t_0 .. t_N (N = 2000) and the controller
    # answers every one of them (the answer to t_N is recorded, never applied). Under load the
    # plant may re-send an unanswered sample (same stamp): every stamp must be there, and
    # nothing but re-sends may add to the count.
    n = 2000
    for topic in ("/joint_states", "/clock", "/effort_controller/commands", "/tvsmc/diagnostics"):
        assert distinct[topic] == n + 1, (topic, distinct, counts)
        assert counts[topic] >= n + 1
    assert counts["/reference"] >= 1
    # /clock complete because the plant offers it reliable (D14); the recorder adapts to it
    meta = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())
    offers = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
        for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]
    }
    assert [o["reliability"] for o in offers["/clock"]] == ["reliable"]


def test_report_meets_prescribed_time(lockstep_run: Run) -> None:
    out, res = lockstep_run
    assert res.returncode == 0, res.stderr
    report = json.loads((out / "report.json").read_text())
    m = report["bags"][0]["metrics"]
    assert report["bags"][0]["controller"] == "rtvsmc"
    assert max(m["max_e1_after_tf"]) < 1e-2
    assert max(m["peak_tau"]) <= 50.0


_SCHED = re.compile(r"process: SCHED_FIFO priority (\d+) (for its \d+ threads|refused)")


def test_realtime_run_records_the_loop_health_and_schedules_the_nodes(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    """``tvsmc run --realtime``: exit 0, a bag with the plant's /diagnostics and no /clock, the
    loop's health in the report; plant and controller ask for SCHED_FIFO 50 and the recorder
    for 10 (below the control loop), each logging whether it was granted."""
    out = tmp_path / "rt"
    res = _run(["--realtime", "--duration", "3.0", "--no-plots", "--out", str(out)], ros_env)
    assert res.returncode == 0, res.stdout + res.stderr
    counts = _counts(out / "bag")
    assert "/clock" not in counts and counts["/diagnostics"] >= 2, counts
    assert counts["/joint_states"] >= 1000, counts
    loop = json.loads((out / "report.json").read_text())["bags"][0]["plant_loop"]
    assert loop["totals"]["periods"] >= 2000, loop  # the last report, one a second
    assert 0.5 < loop["on_time_fraction"] <= 1.0, loop
    asked = {}
    for name in ("plant", "controller", "recorder"):
        said = _SCHED.search((out / "logs" / f"{name}.log").read_text())
        assert said, f"{name} did not log its scheduling"
        asked[name] = int(said.group(1))
    assert asked == {"plant": 50, "controller": 50, "recorder": 10}, asked


def test_bad_options_exit_2_without_starting(tmp_path: Path, ros_env: dict[str, str]) -> None:
    for args, needle in (
        (["--controller", "nope"], "--controller"),
        (["--tf", "-1"], "tf"),
        (["--duration", "nan"], "--duration"),
        (["--set", "controller"], "--set"),
    ):
        res = _run([*args, "--out", str(tmp_path / "x")], ros_env, timeout=60)
        assert res.returncode == 2, (args, res.stderr)
        assert needle in res.stderr
        assert "Traceback" not in res.stderr
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr
        assert not (tmp_path / "x" / "bag").exists()


def test_failing_node_gives_clear_error(tmp_path: Path, ros_env: dict[str, str]) -> None:
    out = tmp_path / "fail"
    res = _run(
        ["--duration", "1", "--out", str(out), "--set", "controller.rho=2.0"], ros_env, timeout=120
    )
    assert res.returncode == 1
    assert "controller" in res.stderr and "rho" in res.stderr, res.stderr
    assert _leftovers(out) == ""


def test_ctrl_c_stops_every_child_and_finishes_the_bag(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    out = tmp_path / "interrupted"
    proc = subprocess.Popen(
        [*CLI, "--duration", "600", "--out", str(out), "--no-plots"],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 90
    mcap = out / "bag"
    while time.monotonic() < deadline:
        plant_log = out / "logs" / "plant.log"
        if (
            list(mcap.glob("*.mcap"))
            and plant_log.exists()
            and "step 0" in plant_log.read_text(errors="replace")
        ):
            break
        time.sleep(0.5)
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stdout + stderr
    assert "interrupted" in stdout
    assert _leftovers(out) == ""
    counts = _counts(out / "bag")
    assert counts["/joint_states"] > 100


def test_a_slow_teardown_gives_a_warning_that_names_the_log(ros_env, tmp_path) -> None:
    """A node that exits 0 after its teardown bound dumped its stacks (a real rclpy node whose
    destroy_node() hangs in native code, D22) is named in a warning with its log's path."""
    from nodes.test_process import HUNG_TEARDOWN

    from tvsmc_ros.graph import Graph
    from tvsmc_ros.tools.run import _teardown_warnings

    graph = Graph(tmp_path / "params.yaml", log_dir=tmp_path)
    with (tmp_path / "controller.log").open("w") as log:
        proc = subprocess.Popen(
            [sys.executable, "-c", HUNG_TEARDOWN.format(deadline=2.0)],
            stdout=subprocess.PIPE, stderr=log, text=True, env=ros_env,
        )  # fmt: skip
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30.0) == 0
    (tmp_path / "plant.log").write_text("plant: done after 2.0 s\n")
    warnings = _teardown_warnings(graph, {"plant": 0, "controller": 0, "trajectory": None})
    assert len(warnings) == 1, warnings
    assert "controller:" in warnings[0] and str(tmp_path / "controller.log") in warnings[0]
    assert _teardown_warnings(graph, {"controller": 3}) == []  # a failure: _stop_failure's


SLOW_FIRST_START = r"""
import time

import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from std_srvs.srv import Trigger

rclpy.init()
node = rclpy.create_node("plant")
count = [0]


def on_start(request, response):
    count[0] += 1
    k = count[0]
    print(f"request {k}", flush=True)
    if k == 1:
        time.sleep(3.0)  # the first answer comes after the caller's resend: as if lost
    response.success, response.message = True, f"answer {k}"
    return response


node.create_service(Trigger, "/plant/start", on_start, callback_group=ReentrantCallbackGroup())
executor = MultiThreadedExecutor(num_threads=2)
executor.add_node(node)
print("ready", flush=True)
try:
    executor.spin()
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def test_plant_start_is_sent_again_until_one_is_answered(ros_env: dict[str, str]) -> None:
    """D25: a real /plant/start server (its own process) that answers the first request only
    after 3 s; tvsmc run's monitor sends the request again after ``resend`` and goes on at
    the first answer, the second request's."""
    from tvsmc_ros.tools.run import _Monitor

    server = subprocess.Popen(
        [sys.executable, "-c", SLOW_FIRST_START], env=ros_env, stdout=subprocess.PIPE, text=True
    )
    try:
        assert server.stdout is not None and server.stdout.readline().strip() == "ready"
        monitor = _Monitor(realtime=False)
        try:
            t0 = time.monotonic()
            monitor.start_plant(timeout=20.0, resend=0.5)
            took = time.monotonic() - t0
        finally:
            monitor.close()
    finally:
        server.send_signal(signal.SIGINT)
        out, _ = server.communicate(timeout=15)
    assert "request 2" in out, out
    assert took < 2.5, f"start took {took:.2f} s: it waited for the first request's answer"

"""The trajectory node alone in its process: windows, grid, values, /clock-driven refresh."""

from __future__ import annotations

import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from tvsmc_ros.core.trajectories import make_reference
from tvsmc_ros.nodes.common import CLOCK_QOS, REFERENCE_QOS, ns_to_time, time_to_ns

from .ros_probe import Probe, logs, per_thread, start_graph

H_NS = 1_000_000


def _windows(probe: Probe) -> list[JointTrajectory]:
    got: list[JointTrajectory] = []
    probe.node.create_subscription(JointTrajectory, "/reference", got.append, REFERENCE_QOS)
    return got


def _check_window(msg: JointTrajectory, reference, points: int) -> None:
    t0 = time_to_ns(msg.header.stamp)
    assert t0 % H_NS == 0
    assert list(msg.joint_names) == ["joint1", "joint2"] and len(msg.points) == points
    for i, pt in enumerate(msg.points):
        assert time_to_ns(pt.time_from_start) == i * H_NS
        q, dq, ddq = reference.sample((t0 + i * H_NS) / 1e9)
        assert list(pt.positions) == q.tolist()
        assert list(pt.velocities) == dq.tolist()
        assert list(pt.accelerations) == ddq.tolist()


def test_paper_windows_follow_the_clock(rclpy_context, ros_env, tmp_path):
    g = start_graph(tmp_path, ros_env, {}, nodes=("trajectory",))
    probe = Probe("test_probe_traj")
    try:
        got = _windows(probe)  # joins late: transient_local delivers the first window
        assert probe.spin_until(lambda: len(got) >= 1, timeout=20.0), logs(g)
        _check_window(got[0], make_reference("paper"), 200)
        assert time_to_ns(got[0].header.stamp) == 0
        clock = probe.node.create_publisher(Clock, "/clock", CLOCK_QOS)

        def tick(t_ns: int, want: int) -> None:
            def done() -> bool:
                clock.publish(Clock(clock=ns_to_time(t_ns)))
                probe.spin_until(lambda: False, 0.02)
                return len(got) >= want

            assert probe.spin_until(done, timeout=10.0), f"no window after clock {t_ns}"

        tick(50 * H_NS, 1)
        probe.spin_until(lambda: False, 0.3)
        assert len(got) == 1, "a window before the middle of the current one"
        tick(100 * H_NS, 2)
        assert time_to_ns(got[1].header.stamp) == 100 * H_NS
        _check_window(got[1], make_reference("paper"), 200)
        tick(3 * H_NS, 3)  # clock went back (plant restarted): a window from there
        assert time_to_ns(got[2].header.stamp) == 3 * H_NS
    finally:
        codes = g.stop()
        probe.close()
    assert codes == {"trajectory": 0}, logs(g)


def test_sinusoid_profile_options(rclpy_context, ros_env, tmp_path):
    opts = {
        "offset": [0.5, 1.0],
        "amplitude": [0.2, 0.1],
        "frequency": [1.0, 2.0],
        "phase": [0.0, 0.5],
    }
    g = start_graph(
        tmp_path,
        ros_env,
        {"trajectory": {"profile": "sinusoid", "sinusoid": opts, "preview_points": 50}},
        nodes=("trajectory",),
    )
    probe = Probe("test_probe_traj2")
    try:
        got = _windows(probe)
        assert probe.spin_until(lambda: len(got) >= 1, timeout=20.0), logs(g)
        _check_window(got[0], make_reference("sinusoid", **opts), 50)
        assert not np.allclose([p.positions[0] for p in got[0].points], 0.5)
    finally:
        g.stop()
        probe.close()


def test_unknown_profile_is_refused(rclpy_context, ros_env, tmp_path):
    g = start_graph(tmp_path, ros_env, {"trajectory": {"profile": "spiral"}}, nodes=("trajectory",))
    code = g.wait("trajectory", timeout=20.0)
    g.stop()
    assert code == 2 and "profile='spiral' refused" in g.log("trajectory"), g.log("trajectory")


def _thread_niceness(pid: int) -> list[int]:
    """Niceness of every thread of process ``pid`` (Linux: niceness is per thread)."""
    import os

    return per_thread(pid, lambda tid: os.getpriority(os.PRIO_PROCESS, tid))


@pytest.mark.parametrize("nice", [10, 0])
def test_lockstep_process_runs_niced(rclpy_context, ros_env, tmp_path, nice: int) -> None:
    """``lockstep_nice``: every thread of the lockstep trajectory process (the middleware's
    included) that much nicer than this test's; 0 leaves them alone. Windows still go out."""
    import os

    base = os.getpriority(os.PRIO_PROCESS, 0)
    g = start_graph(tmp_path, ros_env, {"trajectory": {"lockstep_nice": nice}}, ("trajectory",))
    probe = Probe("test_probe_traj_nice")
    try:
        got = _windows(probe)
        assert probe.spin_until(lambda: len(got) >= 1, timeout=20.0), logs(g)
        levels = _thread_niceness(g.procs["trajectory"].pid)
        assert len(levels) > 3 and set(levels) == {min(base + nice, 19)}, (levels, logs(g))
    finally:
        g.stop()
        probe.close()


@pytest.mark.parametrize("bad", [-1, 20, 2.5, "high"])
def test_a_bad_lockstep_nice_is_refused_at_start(ros_env, tmp_path, bad) -> None:
    g = start_graph(tmp_path, ros_env, {"trajectory": {"lockstep_nice": bad}}, ("trajectory",))
    try:
        assert g.wait("trajectory", timeout=20.0) != 0
        assert "lockstep_nice" in g.log("trajectory"), logs(g)
    finally:
        g.stop()

"""The short-lease Fast DDS profile of the fault tests is in force (probes.short_lease_env).

A node started with it and then SIGKILLed leaves the graph of a peer within its 5 s lease,
where Fast DDS's default keeps a dead participant for 20 s: the peer (this test's probe) sees
the node's /reference publisher go within 10 s.
"""

from __future__ import annotations

import signal
import time

from .probes import Injector, short_lease_env, start_node, stop_proc


def test_a_sigkilled_node_on_the_short_lease_leaves_within_it(rclpy_ctx, ros_env, tmp_path):
    from tvsmc_ros.graph import write_params

    env = short_lease_env(ros_env, tmp_path)
    params = write_params(tmp_path / "params.yaml", {})
    inj = Injector("lease_probe", states=False, diags=False)
    proc = start_node("trajectory", params, env, tmp_path / "logs")
    try:
        # the probe's own /reference publisher counts too: the node's makes it 2
        assert inj.spin_until(lambda: inj.node.count_publishers("/reference") >= 2, 60.0), (
            tmp_path / "logs" / "trajectory.log"
        ).read_text(errors="replace")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        killed = time.monotonic()
        gone = inj.spin_until(lambda: inj.node.count_publishers("/reference") < 2, 15.0)
        took = time.monotonic() - killed
        assert gone and took < 10.0, f"the killed node stayed in the graph for {took:.1f} s"
    finally:
        stop_proc(proc)
        inj.close()

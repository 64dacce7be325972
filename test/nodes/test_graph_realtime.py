"""The three nodes in realtime mode at 1 kHz (wall clock), separate processes, real DDS."""

from __future__ import annotations

import signal

import numpy as np

from tvsmc_ros.graph import realtime_overrides

from .ros_probe import Probe, logs, start_graph

AFTER_TF = 600  # tracking samples past tf to receive before the reference is taken away


def test_realtime_tracks_and_holds_safely_without_reference(rclpy_context, ros_env, tmp_path):
    overrides = realtime_overrides(plant={"duration": 0.0}, controller={"reference_timeout": 0.3})
    g = start_graph(tmp_path, ros_env, overrides)
    probe = Probe("test_probe_rt", states=False)

    def held_after_tf() -> int:
        return sum(
            1
            for d in list(probe.data.diags.values())
            if d["safe_hold"][0] == 1.0 and d["t_manoeuvre"][0] > d["tf"][0]
        )

    def tracked_after_tf() -> int:
        return sum(
            1
            for d in list(probe.data.diags.values())
            if d["safe_hold"][0] == 0.0 and d["t_manoeuvre"][0] > d["tf"][0]
        )

    try:
        assert probe.spin_until(lambda: len(probe.data.diags) > 0, timeout=30.0), logs(g)
        # Let it track well past tf (a sample count, not a wall time: a loaded machine delivers
        # fewer samples per second to the probe), then take the reference away.
        assert probe.spin_until(lambda: tracked_after_tf() >= AFTER_TF, timeout=30.0), (
            f"only {tracked_after_tf()} tracking samples past tf\n" + logs(g)
        )
        g.procs["trajectory"].send_signal(signal.SIGINT)
        # The hold is a new manoeuvre (t_manoeuvre restarts; a state gap under load re-arms it
        # again): wait for samples of the hold past its own tf.
        assert probe.spin_until(lambda: held_after_tf() >= 150, timeout=30.0), (
            f"{held_after_tf()} safe-hold samples past tf after the reference stopped\n"
            + logs(g)
        )
    finally:
        codes = g.stop()
        probe.close()
    assert codes == {"plant": 0, "trajectory": 0, "controller": 0}, logs(g)
    stamps = sorted(probe.data.diags)
    rows = [probe.data.diags[t] for t in stamps]
    tracking = [r for r in rows if r["safe_hold"][0] == 0.0]
    held = [r for r in rows if r["safe_hold"][0] == 1.0]
    after_tf = [np.max(np.abs(r["e1"])) for r in tracking if r["t_manoeuvre"][0] > r["tf"][0]]
    assert len(after_tf) >= AFTER_TF
    # (The realtime graph runs from its start: samples before the probe matched are not seen,
    # so nothing is asserted about the convergence phase before tf here.)
    assert max(after_tf) < 1e-2, f"|e1| after tf reaches {max(after_tf)}"
    # Realtime stamps are on the control grid (the plant aligns its start to a multiple of h).
    assert all(t % 1_000_000 == 0 for t in stamps)
    # Without /reference the controller holds the measured position instead (safe_hold = 1).
    assert all(np.isfinite(r["tau_cmd"]).all() for r in rows)
    assert held[-1]["rejected_inputs"][0] >= 1.0
    # The hold is a new manoeuvre from the position measured then: met after its tf too.
    settled = [np.max(np.abs(r["e1"])) for r in held if r["t_manoeuvre"][0] > r["tf"][0]]
    assert len(settled) > 100 and max(settled) < 1e-2

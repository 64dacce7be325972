"""The three nodes in realtime mode at 1 kHz (wall clock), separate processes, real DDS."""

from __future__ import annotations

import signal
import time

import numpy as np

from tvsmc_ros.graph import load_params, realtime_overrides

from .ros_probe import Probe, logs, start_graph

AFTER_TF = 600  # tracking samples past tf to receive before the reference is taken away


def _before_a_fall(diags: dict[int, dict], command_timeout_ns: int) -> tuple[list[dict], bool]:
    """The diagnostics rows in stamp order up to the first manoeuvre the controller re-armed
    after a gap of more than the plant's ``command_timeout_ns`` in the samples (a longer stall
    leaves the simulated arm under zero torque), and whether there was one.

    Such a gap is a stall of the plant's process (its host did not run it): the plant then
    catches the time up under zero torque, the simulated arm falls, and the manoeuvre re-armed
    from there may not be able to meet tf under saturated torques (RELIABILITY.md D21). Shorter
    gaps re-arm too, from a state the arm barely left: those manoeuvres are kept.
    """
    rows: list[dict] = []
    prev: tuple[int, int] | None = None
    for t in sorted(diags):
        r = diags[t]
        t0 = t - round(r["t_manoeuvre"][0] * 1e9)
        if prev is not None and abs(t0 - prev[1]) > 1000 and t - prev[0] > command_timeout_ns:
            return rows, True
        rows.append(r)
        prev = (t, t0)
    return rows, False


def test_realtime_tracks_and_holds_safely_without_reference(rclpy_context, ros_env, tmp_path):
    overrides = realtime_overrides(plant={"duration": 0.0}, controller={"reference_timeout": 0.3})
    g = start_graph(tmp_path, ros_env, overrides)
    plant = load_params(g.params_file)["plant"]["ros__parameters"]
    command_timeout_ns = round(plant["command_timeout"] * 1e9)
    probe = Probe("test_probe_rt", states=False)

    def held_after_tf() -> int:
        return sum(
            1
            for d in list(probe.data.diags.values())
            if d["safe_hold"][0] == 1.0 and d["t_manoeuvre"][0] > d["tf"][0]
        )

    seen = {"at": -1.0, "n": 0}

    def tracked_after_tf() -> int:
        # re-counted every 50 ms, not after every message: the sort would keep a core busy
        now = time.monotonic()
        if now - seen["at"] >= 0.05:
            rows, _fell = _before_a_fall(probe.data.diags, command_timeout_ns)
            seen["n"] = sum(
                1 for d in rows if d["safe_hold"][0] == 0.0 and d["t_manoeuvre"][0] > d["tf"][0]
            )
            seen["at"] = now
        return int(seen["n"])

    try:
        assert probe.spin_until(lambda: len(probe.data.diags) > 0, timeout=30.0), logs(g)
        # Let it track well past tf (a sample count, not a wall time: a loaded machine delivers
        # fewer samples per second to the probe), then take the reference away.
        assert probe.spin_until(lambda: tracked_after_tf() >= AFTER_TF, timeout=30.0), (
            f"only {tracked_after_tf()} tracking samples past tf before a stall\n" + logs(g)
        )
        g.procs["trajectory"].send_signal(signal.SIGINT)
        # The hold is a new manoeuvre (t_manoeuvre restarts; a state gap under load re-arms it
        # again): wait for samples of the hold past its own tf.
        assert probe.spin_until(lambda: held_after_tf() >= 150, timeout=30.0), (
            f"{held_after_tf()} safe-hold samples past tf after the reference stopped\n" + logs(g)
        )
    finally:
        codes = g.stop()
        probe.close()
    assert codes == {"plant": 0, "trajectory": 0, "controller": 0}, logs(g)
    stamps = sorted(probe.data.diags)
    rows = [probe.data.diags[t] for t in stamps]
    clean, fell = _before_a_fall(probe.data.diags, command_timeout_ns)
    tracking = [r for r in clean if r["safe_hold"][0] == 0.0]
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
    # The hold is a new manoeuvre from the position measured then: met after its tf too,
    # unless a stall of the plant let the arm fall before or during it (D21).
    settled = [np.max(np.abs(r["e1"])) for r in held if r["t_manoeuvre"][0] > r["tf"][0]]
    assert len(settled) > 100
    if not fell:
        assert max(settled) < 1e-2, f"|e1| of the hold after its tf reaches {max(settled)}"

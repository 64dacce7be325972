"""The three nodes in realtime mode at 1 kHz (wall clock), separate processes, real DDS."""

from __future__ import annotations

import os
import re
import signal
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray

from tvsmc_ros.graph import Graph, realtime_overrides
from tvsmc_ros.nodes.loop_diagnostics import STATUS_NAME, Status, decode_diagnostic_array
from tvsmc_ros.nodes.params import REALTIME_PRIORITY_DEFAULT

from .ros_probe import Probe, logs, per_thread, start_graph

AFTER_TF = 600  # tracking samples past tf to receive before the reference is taken away
HELD_AFTER_TF = 150  # safe-hold samples past the hold's own tf to receive
TRIALS = 3  # graphs started at most: a trial the plant's watchdog tripped in is void
_TRIP = re.compile(r"watchdog: no command fresher than command_timeout .* at t=(\d+) ns")


def _trip(g: Graph) -> str | None:
    """The plant's first watchdog-trip line so far (the simulated arm ran under zero torque
    for lack of a fresh command, and fell: RELIABILITY.md D21), or None."""
    m = _TRIP.search(g.log("plant"))
    return None if m is None else m.group(0)


def _policies(pid: int) -> set[int]:
    """The scheduling policies of the threads of process ``pid`` (skipping ending ones)."""
    return set(per_thread(pid, os.sched_getscheduler))


_PRIORITY = re.compile(
    rf"process: SCHED_FIFO priority {REALTIME_PRIORITY_DEFAULT} (for its \d+ threads|refused)"
)


def _every(period_s: float, count: Callable[[], int]) -> Callable[[], int]:
    """``count``, re-evaluated at most once every ``period_s`` [s] (the predicates below sort
    or read files: evaluated on every message, they would keep a core busy)."""
    seen = {"at": -1.0, "n": 0}

    def throttled() -> int:
        now = time.monotonic()
        if now - seen["at"] >= period_s:
            seen["n"], seen["at"] = count(), now
        return int(seen["n"])

    return throttled


def _trial(tmp: Path, ros_env: dict[str, str]) -> tuple[list[dict], list[Status], str | None]:
    """One graph: track past tf, take the reference away, hold. Returns the diagnostics rows
    in stamp order, the plant's /diagnostics statuses, and the plant's watchdog trip, if it
    reported one before the last sample judged (the trial is then void: its tracking is not
    the controller's)."""
    overrides = realtime_overrides(plant={"duration": 0.0}, controller={"reference_timeout": 0.3})
    g = start_graph(tmp, ros_env, overrides)
    probe = Probe("test_probe_rt", states=False)
    loop: list[Status] = []
    probe.node.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda data: loop.extend(decode_diagnostic_array(data)[1]),
        10,
        raw=True,
    )

    def past_tf(hold: float) -> int:
        return sum(
            1
            for d in list(probe.data.diags.values())
            if d["safe_hold"][0] == hold and d["t_manoeuvre"][0] > d["tf"][0]
        )

    tracked = _every(0.05, lambda: past_tf(0.0))
    held = _every(0.05, lambda: past_tf(1.0))
    tripped = _every(0.05, lambda: _trip(g) is not None)
    trip = None
    judged = 0
    try:
        assert probe.spin_until(lambda: len(probe.data.diags) > 0, timeout=30.0), logs(g)
        # Let it track well past tf (a sample count, not a wall time: a loaded machine delivers
        # fewer samples per second to the probe), then take the reference away.
        ok = probe.spin_until(lambda: tripped() or tracked() >= AFTER_TF, timeout=30.0)
        trip = _trip(g)
        assert ok or trip, f"only {tracked()} tracking samples past tf\n" + logs(g)
        # realtime_priority (default 50): every thread of plant and controller under
        # SCHED_FIFO, the middleware's too, where granted; else the log says it was refused.
        for name in ("plant", "controller"):
            said = _PRIORITY.search(g.log(name))
            assert said, f"{name} did not log its scheduling\n" + g.log(name)
            if said.group(1) != "refused":
                assert _policies(g.procs[name].pid) == {os.SCHED_FIFO}, name

        # The plant's loop thread takes the commands itself, through a hidden helper node
        # (its own executor); it is in the graph beside the plant. The graph's node list
        # comes from discovery and can lag the data (a CI run saw none of the plant's nodes
        # yet while its states arrived): wait for it, at most 10 s.
        def nodes() -> set[str]:
            return {name for name, _ns in probe.node.get_node_names_and_namespaces()}

        probe.spin_until(lambda: {"plant", "_plant_commands"} <= nodes(), timeout=10.0)
        assert {"plant", "_plant_commands"} <= nodes(), nodes()
        if trip is None:
            g.procs["trajectory"].send_signal(signal.SIGINT)
            # The hold is a new manoeuvre (t_manoeuvre restarts; a state gap under load re-arms
            # it again): wait for samples of the hold past its own tf.
            ok = probe.spin_until(lambda: tripped() or held() >= HELD_AFTER_TF, timeout=30.0)
            # /diagnostics is volatile (as the ROS standard): the reports published before this
            # probe matched the plant are lost to it, and a run can end ~3 s after the start
            # with the match 1-2 s in. Wait for one report since (one a second), at most 5 s.
            probe.spin_until(lambda: tripped() or len(loop) > 0, timeout=5.0)
            judged = len(loop)  # statuses out before the log was read: none after a trip below
            trip = _trip(g)
            assert ok or trip, (
                f"{held()} safe-hold samples past tf after the reference stopped\n" + logs(g)
            )
    finally:
        codes = g.stop()
        probe.close()
    assert codes == {"plant": 0, "trajectory": 0, "controller": 0}, logs(g)
    rows = [probe.data.diags[t] for t in sorted(probe.data.diags)]
    # Whatever happened, the controller's commands stayed finite and on the control grid
    # (realtime stamps: the plant aligns its start to a multiple of h).
    assert all(np.isfinite(r["tau_cmd"]).all() for r in rows)
    assert all(t % 1_000_000 == 0 for t in probe.data.diags)
    return rows, loop[:judged], trip


def test_realtime_tracks_and_holds_safely_without_reference(rclpy_context, ros_env, tmp_path):
    voided: list[str] = []
    for n in range(TRIALS):
        (tmp_path / f"trial{n}").mkdir()
        rows, loop, trip = _trial(tmp_path / f"trial{n}", ros_env)
        if trip is None:
            break
        voided.append(trip)
    else:
        raise AssertionError(f"the plant's watchdog tripped in all {TRIALS} trials: {voided}")
    tracking = [r for r in rows if r["safe_hold"][0] == 0.0]
    held = [r for r in rows if r["safe_hold"][0] == 1.0]
    after_tf = [np.max(np.abs(r["e1"])) for r in tracking if r["t_manoeuvre"][0] > r["tf"][0]]
    assert len(after_tf) >= AFTER_TF
    # (The realtime graph runs from its start: samples before the probe matched are not seen,
    # so nothing is asserted about the convergence phase before tf here.)
    assert max(after_tf) < 1e-2, f"|e1| after tf reaches {max(after_tf)} (void trials: {voided})"
    # Without /reference the controller holds the measured position instead (safe_hold = 1).
    assert held[-1]["rejected_inputs"][0] >= 1.0
    # The hold is a new manoeuvre from the position measured then: met after its tf too.
    settled = [np.max(np.abs(r["e1"])) for r in held if r["t_manoeuvre"][0] > r["tf"][0]]
    assert len(settled) >= HELD_AFTER_TF
    assert max(settled) < 1e-2, f"|e1| of the hold after its tf reaches {max(settled)}"
    # The plant's /diagnostics (one status a second): its loop, and no watchdog trip, as its log
    assert loop, "no /diagnostics from the realtime plant"
    assert all(st.name == STATUS_NAME for st in loop)
    assert int(loop[-1].value("periods") or 0) > 1000
    # Most periods ran the discrete-time loop: integrated with the answer to their own sample
    # (a loose bound: a loaded machine answers some late, and the start has none on time).
    periods, on_time, late = (
        int(loop[-1].value(key) or -1) for key in ("periods", "on_time_periods", "late_commands")
    )
    assert 0.5 * periods <= on_time and on_time + late <= periods, loop[-1]
    assert [st.value("watchdog_trips") for st in loop] == ["0"] * len(loop), loop

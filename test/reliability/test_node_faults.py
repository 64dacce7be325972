"""Node faults and stale inputs on the real graph: processes stopped (SIGSTOP), killed
(SIGKILL), restarted; the recorder interrupted by SIGINT, SIGTERM and SIGKILL.

Realtime (one graph, tests in order): a plant gap, a stale /reference, a killed and restarted
controller, a killed trajectory node. Lockstep (one graph): a killed and restarted controller,
then a recorder per signal, the bag read back by rosbags (SIGKILL: after ``tvsmc recover``,
compared with an independent count of the complete chunks), then a recorder stopped
(SIGSTOP) and resumed while /reference windows go out (D20).
"""

from __future__ import annotations

import re
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from tvsmc_ros.graph import realtime_overrides

from .probes import (
    H_NS,
    Run,
    assert_safe_commands,
    short_lease_env,
    start_graph,
    start_node,
    stop_graph,
    stop_proc,
    tvsmc,
)

COMMAND_TIMEOUT = 0.05
STATE_TIMEOUT = 0.02
REFERENCE_TIMEOUT = 0.3
STALL_S = 10.0
"""[wall s] longest wait for what the nodes publish after a SIGKILL (RELIABILITY.md D13: on a
loaded machine the probe was seen to receive nothing for 0.5-1.5 s after a SIGKILL)."""


# --- realtime ---------------------------------------------------------------------------------


@pytest.fixture(scope="class")
def rt(rclpy_ctx, ros_env, tmp_path_factory) -> Iterator[Run]:
    ov = realtime_overrides(
        plant={"duration": 0.0, "command_timeout": COMMAND_TIMEOUT},
        controller={"state_timeout": STATE_TIMEOUT, "reference_timeout": REFERENCE_TIMEOUT},
    )
    run = start_graph(
        tmp_path_factory.mktemp("rt"),
        ros_env,
        ov,
        ("trajectory", "controller", "plant"),
        "rt_fault_probe",
    )
    try:
        ok = run.inj.spin_until(lambda: len(run.inj.seen.diags) > 500, 60.0)
        assert ok, run.all_logs()
        yield run
    finally:
        codes = stop_graph(run)
    assert all(c == 0 for c in codes.values()), (codes, run.all_logs())
    assert_safe_commands(run)
    efforts = np.array([e for _, _, _, e in run.inj.seen.states])
    assert np.isfinite(efforts).all() and np.max(np.abs(efforts)) <= 50.0


class TestRealtime:
    """One realtime graph for these tests, in order; stopped before the lockstep tests start
    (two graphs in one domain would cross-talk)."""

    def test_rt_state_gap_is_reported_and_the_controller_rearms(self, rt: Run) -> None:
        """No /joint_states for 0.6 s (plant stopped): the controller says so *during* the
        outage (an outage may never end), and re-arms from the current state when fresh
        samples return (t_manoeuvre restarts at 0)."""
        pattern = r"(no|stale|missing) (fresh )?(joint state|/joint_states)"
        log_before = len(rt.log("controller"))
        plant_before = len(rt.log("plant"))
        # /diagnostics is volatile (as the ROS standard has it): a report published before
        # this probe's reader matched the plant's writer is not delivered, so wait for one
        ok = rt.inj.spin_until(lambda: len(rt.inj.seen.loop) > 0, 10.0)
        assert ok, "no /diagnostics from the realtime plant\n" + rt.log("plant")[-2000:]
        loop_before = len(rt.inj.seen.loop)
        t_gap = rt.latest_state()
        rt.procs["plant"].send_signal(signal.SIGSTOP)
        try:
            rt.inj.spin_for(0.6)
            during = rt.log("controller")[log_before:]
        finally:
            rt.procs["plant"].send_signal(signal.SIGCONT)
        assert rt.inj.spin_until(lambda: len(rt.diags_after(t_gap + 650 * H_NS)) > 200, 10.0)
        after = rt.diags_after(t_gap + 550 * H_NS)
        first = after[0][1]
        assert first["t_manoeuvre"][0] == 0.0, (
            f"not re-armed after the state gap: t_manoeuvre {first['t_manoeuvre'][0]}"
        )
        assert re.search(pattern, rt.log("controller")[log_before:], re.I), "never reported"
        assert re.search(pattern, during, re.I), (
            "the controller said nothing while no state arrived (it reports the gap only "
            "when a state returns)\n" + during[-1500:]
        )
        # The plant says what its host did to it: an overrun of about the stop (unthrottled:
        # longer than command_timeout), caught up under the held command, then zero torque.
        plant_log = rt.log("plant")[plant_before:]
        late = [
            float(ms) for ms in re.findall(r"overrun: the loop woke ([0-9.]+) ms late", plant_log)
        ]
        assert late and max(late) >= 550.0, f"no overrun of the 0.6 s stop reported\n{plant_log}"
        assert "watchdog: no command fresher than command_timeout" in plant_log, plant_log
        # ... and /diagnostics (diagnostic_msgs) says so: a window with the overrun, and one
        # of level ERROR with the trip (the same or the next: the report may be taken while
        # the loop is still catching up, after the overrun and before the trip)
        from tvsmc_ros.nodes.loop_diagnostics import ERROR

        def afterstop_graph() -> list:
            return rt.inj.seen.loop[loop_before:]

        def first(window: Callable[[Any], bool]) -> int | None:
            """Index of the first report after the stop whose window ``window`` accepts."""
            return next((i for i, st in enumerate(afterstop_graph()) if window(st)), None)

        def overrun_at() -> int | None:
            return first(
                lambda st: (
                    float(st.value("window_worst_late_ms") or 0) >= 550.0
                    and int(st.value("window_missed_periods") or 0) >= 500
                )
            )

        def tripped_at() -> int | None:
            return first(
                lambda st: st.level == ERROR and int(st.value("window_watchdog_trips") or 0) >= 1
            )

        ok = rt.inj.spin_until(lambda: None not in (overrun_at(), tripped_at()), 5.0)
        keys = (
            "window_s",
            "window_missed_periods",
            "window_worst_late_ms",
            "window_watchdog_trips",
        )
        windows = [(st.level, *(st.value(k) for k in keys)) for st in afterstop_graph()]
        assert ok, (windows, rt.log("plant")[plant_before:][-3000:])
        assert tripped_at() in (overrun_at(), overrun_at() + 1), windows  # type: ignore[operator]

    def test_rt_stale_reference_holds_then_rearms(self, rt: Run) -> None:
        """/reference silent longer than reference_timeout: safe hold (safe_hold = 1, counted,
        logged); a fresh window releases it and re-arms the manoeuvre."""

        def stop_trajectory() -> tuple[int, float]:
            """Stop the trajectory node 1 s; (t0, longest gap in the plant's states [s])."""
            t0 = rt.latest_state()
            rt.procs["trajectory"].send_signal(signal.SIGSTOP)
            rt.inj.spin_for(1.0)
            rt.procs["trajectory"].send_signal(signal.SIGCONT)
            assert rt.inj.spin_until(lambda: len(rt.diags_after(t0 + 1300 * H_NS)) > 100, 10.0)
            return t0, rt.longest_state_gap(t0) / 1e9

        t0, gap = stop_trajectory()
        if gap > 0.5:
            # RELIABILITY.md D13: the plant itself was seen (2 of ~8 full runs in session 4)
            # to publish nothing while the *trajectory* process was stopped; no hold can be
            # seen without states. Once more; the second stop must show the hold.
            print(f"the plant published nothing for {gap:.2f} s during the stop: once more")
            t0, gap = stop_trajectory()
            assert gap <= 0.5, f"the plant stopped publishing again ({gap:.2f} s) (D13)"
        rows = rt.diags_after(t0)
        held = [(t, r) for t, r in rows if r["safe_hold"][0] == 1.0]
        assert len(held) > 300, f"only {len(held)} samples in safe hold"
        assert held[0][0] - t0 <= (REFERENCE_TIMEOUT + 0.15) * 1e9, "hold came late"
        assert held[-1][1]["rejected_inputs"][0] > rows[0][1]["rejected_inputs"][0]
        released = [(t, r) for t, r in rows if t > held[-1][0]]
        assert released and released[0][1]["safe_hold"][0] == 0.0
        assert released[0][1]["t_manoeuvre"][0] == 0.0, "not re-armed when the reference returned"
        assert "safe hold" in rt.log("controller")
        for _, r in held:  # holding the measured position: small error, bounded torque
            assert np.max(np.abs(r["tau_cmd"])) <= 50.0

    def test_rt_controller_sigkill_plant_zero_torque_then_restart_rearms(self, rt: Run) -> None:
        plant_before = len(rt.log("plant"))
        rt.procs["controller"].send_signal(signal.SIGKILL)
        # Realtime stamps are system time: no command can answer a sample stamped after this
        # instant. (The newest state the probe has received may lag it by whatever waited in
        # its queue since it last spun, which made the bound below too early: seen once.)
        t_kill = time.time_ns()
        rt.procs["controller"].wait(timeout=10)
        limit = t_kill + int((COMMAND_TIMEOUT + 0.02) * 1e9)

        def late() -> list[np.ndarray]:
            return [e for t, _, _, e in rt.inj.seen.states if t > limit]

        # Wait for the samples instead of a fixed wall time (D13: after a SIGKILL the probe
        # was seen to receive nothing for > 0.5 s on a loaded machine); what is checked is
        # what the plant published, by its stamps.
        waited = rt.inj.spin_until(lambda: len(late()) > 200, STALL_S)
        assert waited, f"the plant stopped publishing without its controller ({len(late())})"
        late_efforts = late()
        assert all(np.array_equal(e, [0.0, 0.0]) for e in late_efforts), (
            "torque held after command_timeout"
        )
        t_restart = rt.latest_state()
        restarted_at = time.monotonic()
        rt.restart("controller", "_restarted")
        ok = rt.inj.spin_until(lambda: len(rt.diags_after(t_restart)) > 1300, 60.0)
        if not ok:  # D24: say whether the trajectory node still published, and where it was
            from tvsmc_ros.hang_report import native_stacks

            stacks = native_stacks(rt.procs["trajectory"].pid)
            report = rt.inj.reference_report(restarted_at)
            pytest.fail(f"{report}\n{rt.all_logs()}\n--- trajectory's stacks\n{stacks}")
        rows = rt.diags_after(t_restart)
        # armed afresh (the probe may match the new diagnostics publisher a few samples late)
        # (under load the probe was seen to match the new publisher ~1 s late: 2 s of slack; a
        # manoeuvre not armed afresh would be as old as the whole run)
        assert rows[0][1]["t_manoeuvre"][0] <= 2.0, "the restarted controller did not arm afresh"
        assert rows[0][1]["rejected_inputs"][0] <= 20.0  # a few stale states while starting
        # armed from the state it found (the arm fell freely meanwhile: zero torque), and
        # commanding again; prescribed-time convergence is not expected from a large error
        # under τmax, so only safety is checked here
        states = {t: (q, dq) for t, q, dq, _ in rt.inj.seen.states}
        # the first rows may be a safe hold (e1 = 0 exactly) until a fresh reference window
        # reaches the new process; the first tracking row must start from the fallen arm
        tracking = [(t, r) for t, r in rows if r["safe_hold"][0] == 0.0]
        assert tracking, "the restarted controller never left the safe hold"
        t_arm, arm = tracking[0]
        q_arm = states[t_arm][0] if t_arm in states else rt.inj.seen.states[-1][1]
        assert np.isfinite(arm["e1"]).all() and np.abs(arm["e1"]).max() > 0.0
        assert np.allclose(arm["z"], arm["z"])  # finite forcing term at the arm
        assert np.isfinite(q_arm).all()
        assert sum(1 for _, r in rows if r["safe_hold"][0] == 0.0) > 1000
        # the plant reported the trip and, once the new controller answered, its end
        plant_log = rt.log("plant")[plant_before:]
        trip = plant_log.find("watchdog: no command fresher than command_timeout")
        assert trip >= 0, f"the plant did not report zero torque\n{plant_log}"
        assert "watchdog: fresh command at" in plant_log[trip:], plant_log

    def test_rt_trajectory_sigkill_controller_holds(self, rt: Run) -> None:
        t_kill = rt.latest_state()
        rt.procs["trajectory"].send_signal(signal.SIGKILL)
        rt.procs["trajectory"].wait(timeout=10)
        rt.procs.pop("trajectory")  # killed on purpose: no exit code to check
        # 1.5 s of diagnostics by their stamps (waited for: D13, as in the test above)
        ok = rt.inj.spin_until(lambda: len(rt.diags_after(t_kill + 1500 * H_NS)) > 0, STALL_S)
        rows = rt.diags_after(t_kill)
        # Kept answering: answers 1.5 s after the kill (a controller that stopped answering
        # gives none). Not a rate test: with both cores kept busy by two spin loops it answered
        # 466 of the 1500 samples (LATEST_QOS skips the states it could not take in time), and
        # after a SIGKILL the plant itself was seen to pause (D13), so no gap is judged either.
        assert ok and len(rows) > 150, (
            f"the controller stopped answering without a reference ({len(rows)} rows)"
        )
        held = [t for t, r in rows if r["safe_hold"][0] == 1.0]
        assert held, "never held"
        # under load the hold was seen to start up to ~0.6 s after the kill (stamps vs the
        # controller's wall-clock staleness test); it must start within 1 s and then persist.
        # Not counted: time in which the plant published no state at all (no controller can
        # answer then): after a SIGKILL its loop was seen to stall for 1000 ms (D13),
        # which the probe sees as a gap in the stamps of the states it received (reliable).
        silent = max(rt.longest_state_gap(t_kill) - H_NS, 0)
        late = held[0] - t_kill - silent
        assert late <= int((REFERENCE_TIMEOUT + 1.0) * 1e9), (
            f"hold came {late / 1e6:.0f} ms after the kill, not counting the plant's longest "
            f"silence of {silent / 1e6:.0f} ms\n" + rt.log("plant")[-1500:]
        )
        released = [(t - t_kill) / 1e6 for t, r in rows if t > held[0] and r["safe_hold"][0] != 1]
        assert released == [], f"hold released at {released[:5]} ms after the kill"
        assert rows[-1][1]["rejected_inputs"][0] >= 1.0  # counted as a stale input
        for _, r in rows:  # holding: bounded commands (the arm may still be moving)
            assert np.max(np.abs(r["tau_cmd"])) <= 50.0 and np.isfinite(r["e1"]).all()


# --- recorder -----------------------------------------------------------------------------------

TOPICS = [
    "/clock",
    "/joint_states",
    "/reference",
    "/effort_controller/commands",
    "/tvsmc/diagnostics",
]


def _complete_chunk_messages(mcap: Path) -> int:
    """Messages in the CRC-valid chunks of a killed MCAP file (mcap library only)."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader, breakup_chunk

    n = 0
    with open(mcap, "rb") as fh:
        try:
            for rec in StreamReader(fh, emit_chunks=True, validate_crcs=True).records:
                if isinstance(rec, Chunk):
                    n += sum(
                        1
                        for r in breakup_chunk(rec, validate_crc=True)
                        if type(r).__name__ == "Message"
                    )
        except Exception:  # noqa: BLE001 - the killed file ends in a broken record
            pass
    return n


def _stamps(bag: Path) -> tuple[dict[str, int], list[int], list[int], list[int]]:
    """Per-topic counts, /joint_states header stamps, the stamps the commands answer and the
    /reference windows' header stamps."""
    from tvsmc_ros.core.timebase import parse_stamp_label

    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        conns = [
            c
            for c in reader.connections
            if c.topic in ("/joint_states", "/effort_controller/commands", "/reference")
        ]
        stamps: list[int] = []
        answered: list[int] = []
        windows: list[int] = []
        for con, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, con.msgtype)
            if con.topic == "/joint_states":
                stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
            elif con.topic == "/reference":
                windows.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
            else:
                t = parse_stamp_label(msg.layout.dim[1].label)
                assert t is not None
                answered.append(t)
    return counts, stamps, answered, windows


def _recording_live(run: Run, tag: str) -> int:
    """Wait until the recorder ``recorder<tag>`` takes the live stream; the newest stamp then.

    First every subscription is matched and receiving (under load, the recorder was once seen
    to get no /reference at all in 1.5 s of recording: discovery still under way). Before the
    live stream, the bag holds what the transient-local writers still had (up to 1000
    samples, 0.4-0.7 s of this graph), and that history may have a hole: the graph runs on
    while the writer repairs the late joiner and evicts its oldest samples (D19); "first
    message" is the history's first. Losses are judged from 1 s later, when that repair is
    long over.
    """
    ready = run.inj.spin_until(
        lambda: all(f"first message on {t}\n" in run.log(f"recorder{tag}") for t in TOPICS),
        60.0,
    )
    assert ready, run.log(f"recorder{tag}")
    run.inj.spin_for(1.0)
    return run.latest_state()


@pytest.fixture(scope="class")
def lockstep_forever(rclpy_ctx, ros_env, tmp_path_factory) -> Iterator[Run]:
    """A lockstep graph that runs until stopped; recorders come and go on it."""
    tmp = tmp_path_factory.mktemp("rec")
    ov = {
        "plant": {"duration": 0.0, "resend_timeout": 0.2},
        "recorder": {"topics": TOPICS, "flush_period": 0.2, "chunk_size": 64 * 1024},
    }
    env = short_lease_env(ros_env, tmp)  # SIGKILLs of the controller and of a recorder follow
    run = start_graph(tmp, env, ov, ("trajectory", "controller", "plant"), "rec_probe")
    try:
        assert run.inj.spin_until(lambda: len(run.inj.seen.states) > 300, 60.0), run.all_logs()
        yield run
    finally:
        codes = stop_graph(run)
    assert all(c == 0 for c in codes.values()), (codes, run.all_logs())
    assert_safe_commands(run)


def sigkill_quiescent(run: Run, proc: subprocess.Popen[Any]) -> int:
    """SIGKILL ``proc`` while the lockstep graph is still: every other node of the graph is
    stopped (SIGSTOP) for 0.2 s first and resumed after the kill.

    A process killed in the middle of a Fast DDS shared-memory push can leave the receiving
    port's lock held, and every other writer to that port then fails to deliver to it
    (RELIABILITY.md D26: the probe received nothing from the plant for 10 s after the
    controller's SIGKILL). The plant is the only source of new samples in lockstep, but the
    victim's readers also answer the other nodes' writers (acknowledgements of their
    heartbeats), the trajectory node's among them: session 15 saw a recorder started after the
    killed one get every topic but /reference (D24 again). With every node stopped, what is
    left in flight is the middleware's own periodic traffic, so the kill tests what it is
    meant to test, the nodes' answer to a peer that vanishes.
    """
    others = [p for p in run.procs.values() if p is not proc and p.poll() is None]
    for p in others:
        p.send_signal(signal.SIGSTOP)
    try:
        run.inj.spin_for(0.2)  # the last answers and the probe's own traffic drain
        proc.send_signal(signal.SIGKILL)
        return proc.wait(timeout=10)
    finally:
        for p in others:
            p.send_signal(signal.SIGCONT)


class TestLockstep:
    """One lockstep graph: the controller is killed and restarted, then a recorder per signal
    joins, records and is interrupted."""

    def test_controller_sigkill_plant_waits_then_continues(self, lockstep_forever: Run) -> None:
        run = lockstep_forever
        assert sigkill_quiescent(run, run.procs["controller"]) == -signal.SIGKILL
        run.inj.spin_for(0.3)
        t_kill = max(t for t, *_ in run.inj.seen.states)

        def resent() -> int:
            return sum(1 for t, *_ in run.inj.seen.states if t == t_kill) - 1

        # resend_timeout 0.2 s: >= 3 re-sends within about 1 s of plant wall time; waited for
        # rather than timed (RELIABILITY.md D13: after a SIGKILL the probe was seen to receive
        # nothing for > 0.5 s on a loaded machine)
        try:
            ok = run.inj.spin_until(lambda: resent() >= 3, STALL_S)
            assert ok, f"sample t={t_kill} re-sent {resent()} times in {STALL_S} s"
            waiting = [t for t, *_ in run.inj.seen.states if t > t_kill]
            assert waiting == [], "the plant advanced without a controller"
            assert "re-sending" in run.log("plant")
        finally:  # the class's later tests need a controller even when this one fails
            run.restart("controller", "_restarted")
        ok = run.inj.spin_until(lambda: len(run.diags_after(t_kill + 500 * H_NS)) > 0, 60.0)
        assert ok, run.all_logs()
        stamps = sorted({t for t, *_ in run.inj.seen.states})
        assert stamps == list(range(stamps[0], stamps[-1] + H_NS, H_NS)), "lost samples"
        # re-armed at the first sample it answered (t_kill): t_manoeuvre = t - t_kill from
        # there (the probe may match the new diagnostics publisher a few samples late)
        t_first, first = run.diags_after(t_kill - 1)[0]
        assert first["t_manoeuvre"][0] == pytest.approx((t_first - t_kill) / 1e9, abs=1e-9)

    # (This test runs before the recorder's SIGKILL, the class's last: a kill can still
    # leave a port deaf, D26, and nothing after it in the class needs the graph.)
    def test_a_stalled_recorder_keeps_every_reference_window(
        self, lockstep_forever: Run, tmp_path: Path
    ) -> None:
        """D20: the recorder is stopped (SIGSTOP) while the trajectory node publishes at least
        two /reference windows, then resumed. Every window a witness subscription in this
        process saw in the recorded interval is in the bag (with a depth-1 /reference writer,
        the windows published during the stall were lost: the writer replaces a sample its
        stalled reader has not acknowledged)."""
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from trajectory_msgs.msg import JointTrajectory

        from tvsmc_ros.nodes.common import time_to_ns

        run = lockstep_forever
        witnessed: list[int] = []
        witness_qos = QoSProfile(
            depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE
        )
        sub = run.inj.node.create_subscription(
            JointTrajectory,
            "/reference",
            lambda m: witnessed.append(time_to_ns(m.header.stamp)),
            witness_qos,
        )
        tag = "_SIGSTOP"
        bag = tmp_path / "bag"
        rec = start_node(
            "recorder", run.params, run.env, run.logs, extra=["-p", f"output:={bag}"], tag=tag
        )
        try:
            t_live = _recording_live(run, tag)
            rec.send_signal(signal.SIGSTOP)
            t_stop = max(t for t, *_ in run.inj.seen.states)
            # windows go out every 100 steps (preview_points / 2): 350 steps are 3 windows,
            # and well under the 1000 samples the stream writers keep for a stalled reader
            ok = run.inj.spin_until(lambda: run.inj.seen.states[-1][0] >= t_stop + 350 * H_NS, 60.0)
            t_cont = max(t for t, *_ in run.inj.seen.states)
            rec.send_signal(signal.SIGCONT)
            assert ok, run.all_logs()
            n0 = len(run.inj.seen.states)
            assert run.inj.spin_until(lambda: len(run.inj.seen.states) > n0 + 1500, 60.0)
            t_sig = run.latest_state()
            code = stop_proc(rec, signal.SIGINT, timeout=20)
        finally:
            if rec.poll() is None:
                rec.send_signal(signal.SIGCONT)
                rec.kill()
            run.inj.node.destroy_subscription(sub)
        assert code == 0, run.log(f"recorder{tag}")
        during = [t for t in witnessed if t_stop < t <= t_cont]
        assert len(during) >= 2, ("the stall did not span two windows", during, t_stop, t_cont)
        _counts, stamps, _answered, windows = _stamps(bag)
        recorded = set(windows)
        expected = sorted(t for t in set(witnessed) if t_live <= t <= t_sig - 500 * H_NS)
        missing = [t for t in expected if t not in recorded]
        assert len(expected) >= 10 and not missing, (
            f"{len(missing)} of {len(expected)} windows missing from the bag: {missing}; "
            f"stalled from {t_stop} to {t_cont} ns"
        )
        # The recorder took the live stream again after the stall. (The states of the stall
        # itself may have a hole: a sample the shared-memory transport could not hand to the
        # stopped reader is repaired from the writer's 1000-sample history only if the repair
        # comes before its eviction, as for a late joiner, D19. Seen once in CI: 92 states.)
        assert max(stamps) >= t_sig - 100 * H_NS, "the live states after the stall are lost"

    @pytest.mark.parametrize(
        "sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=["SIGINT", "SIGTERM", "SIGKILL"]
    )
    def test_recorder_interrupted_mid_run(
        self, lockstep_forever: Run, tmp_path: Path, sig: int
    ) -> None:
        import yaml

        run = lockstep_forever
        tag = f"_{signal.Signals(sig).name}"
        bag = tmp_path / "bag"
        rec = start_node(
            "recorder", run.params, run.env, run.logs, extra=["-p", f"output:={bag}"], tag=tag
        )
        try:
            t_live = _recording_live(run, tag)
            n0 = len(run.inj.seen.states)
            assert run.inj.spin_until(lambda: len(run.inj.seen.states) > n0 + 1500, 60.0)
            t_sig = run.latest_state()
            if sig == signal.SIGKILL:
                code = sigkill_quiescent(run, rec)
            else:
                code = stop_proc(rec, sig, timeout=20)
        finally:
            if rec.poll() is None:
                rec.kill()
        if sig == signal.SIGKILL:
            assert code == -signal.SIGKILL
            assert not (bag / "metadata.yaml").exists()
            expected = _complete_chunk_messages(next(bag.glob("*.mcap")))
            res = tvsmc(["recover", str(bag), "--out", str(tmp_path / "fixed")], run.env, 60)
            assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr
            counts, stamps, answered, _windows = _stamps(tmp_path / "fixed")
            assert sum(counts.values()) == expected, (counts, expected)
        else:
            assert code == 0, run.log(f"recorder{tag}")
            counts, stamps, answered, _windows = _stamps(bag)
            doc = yaml.safe_load((bag / "metadata.yaml").read_text())
            assert doc["rosbag2_bagfile_information"]["message_count"] == sum(counts.values())
            assert stamps[-1] >= t_sig - 100 * H_NS, "the last samples before the signal are lost"
        # lockstep re-sends may repeat a stamp; gaps are losses
        unique = sorted({t for t in stamps if t >= t_live})
        assert len(unique) > 500
        assert unique == list(range(unique[0], unique[-1] + H_NS, H_NS)), "a gap in the states"
        assert unique[0] <= t_live + 100 * H_NS, "live states missing after the match"
        # every live state recorded while both subscriptions were matched has its command
        cmds = {t for t in answered if t >= t_live}
        window = [t for t in unique if min(cmds) <= t <= max(cmds)]
        assert len(window) > 300 and all(t in cmds for t in window), "lost commands"
        assert counts["/reference"] >= 1

"""Malformed messages to the real controller and plant processes (a test-side publisher).

Controller (lockstep, alone): the test publishes the /reference window and the JointStates
itself, and mirrors every accepted step with an offline controller of the same configuration
(the lockstep node is bit-identical to the core), so each published command is checked
against the command of correct data. Every malformed input must be rejected (diagnostics
``rejected_inputs`` grows by one, a throttled ``input refused`` log line), never answered,
and never produce a NaN/inf/over-limit command. The documented safe output of the lockstep
controller for a rejected input is *no command* (the plant waits and re-sends).

Plant (realtime, alone): malformed torque commands are refused, never applied; the applied
effort in /joint_states stays finite, within the clip, and falls to zero after
``command_timeout`` when no valid command is fresh.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tvsmc_ros.core.controllers import build_controller
from tvsmc_ros.core.models import TwoLinkArm
from tvsmc_ros.graph import realtime_overrides, write_params

from .probes import (
    H_NS,
    Injector,
    command_msg,
    joint_state_msg,
    paper_window,
    reference_msg,
    start_node,
    stop_proc,
)

NAMES = ["joint1", "joint2"]
TAU_MAX = 50.0
WINDOW = 4000  # points of the reference window: stamps 0 .. 4 s
NAN, INF = math.nan, math.inf


@dataclass
class Loop:
    """The controller process, the injector and the offline mirror of the accepted steps."""

    proc: Any
    log: Path
    inj: Injector
    mirror: Any
    ref: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)
    k: int = 0
    rejected: float = 0.0

    # -- references ---------------------------------------------------------------------------
    def window(self, k0: int, points: int, offset: float = 0.0, reverse: bool = False) -> None:
        """Publish a correct window from grid sample k0 (q_d + offset); remember it."""
        q, dq, ddq = paper_window(k0 * H_NS, points)
        q = q + offset
        names = NAMES[::-1] if reverse else NAMES
        cols = slice(None, None, -1) if reverse else slice(None)
        self.inj.ref_pub.publish(
            reference_msg(k0 * H_NS, names, q[:, cols], dq[:, cols], ddq[:, cols])
        )
        self.inj.spin_for(0.3)  # the reference is latched; give it time to arrive
        for i in range(points):
            self.ref[(k0 + i) * H_NS] = (q[i], dq[i], ddq[i])

    # -- states -------------------------------------------------------------------------------
    def state(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        qd, dqd, _ = self.ref[k * H_NS]
        return qd + np.array([0.2, -0.1]) * math.exp(-k / 300), dqd + np.array([0.5, 0.3])

    def expected(self, t_ns: int, q: np.ndarray, dq: np.ndarray, mirror: Any = None) -> np.ndarray:
        qd, dqd, ddqd = self.ref[t_ns]
        return (mirror or self.mirror).step(t_ns / 1e9, q, dq, qd, dqd, ddqd).tau_cmd

    def count(self, t_ns: int) -> int:
        return sum(1 for t, _ in self.inj.seen.commands if t == t_ns)

    def good(self) -> dict[str, np.ndarray]:
        """Publish the next correct state; its command must equal the mirror's."""
        self.k += 1
        t_ns = self.k * H_NS
        q, dq = self.state(self.k)
        before = self.count(t_ns)
        self.inj.js_pub.publish(joint_state_msg(t_ns, NAMES, q, dq, [0.0, 0.0]))
        ok = self.inj.spin_until(
            lambda: self.count(t_ns) > before and self.inj.seen.diag_at(t_ns) is not None, 10.0
        )
        assert ok, f"no answer to a correct state at t={t_ns}\n{self.tail()}"
        want = self.expected(t_ns, q, dq)
        got = self.inj.seen.command_at(t_ns)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
        diag = self.inj.seen.diag_at(t_ns)
        assert diag is not None
        return diag

    def bad(self, msg: Any, t_ns: int, settle: float = 0.25) -> None:
        """Publish a malformed state: no (new) command for its stamp, one more rejection."""
        before = self.count(t_ns)
        self.inj.js_pub.publish(msg)
        self.inj.spin_for(settle)
        assert self.count(t_ns) == before, f"answered a malformed state at t={t_ns}"
        self.rejected += 1
        self.assert_rejected()

    def assert_rejected(self) -> None:
        diag = self.good()
        assert diag["rejected_inputs"][0] == self.rejected, (
            f"rejected_inputs {diag['rejected_inputs'][0]}, expected {self.rejected}\n"
            + self.tail()
        )
        self.rejected = float(diag["rejected_inputs"][0])

    def tail(self) -> str:
        return self.log.read_text(errors="replace")[-2500:]


@pytest.fixture(scope="module")
def loop(rclpy_ctx, ros_env, tmp_path_factory) -> Iterator[Loop]:
    tmp = tmp_path_factory.mktemp("malformed")
    params = write_params(tmp / "params.yaml", {"controller": {"mode": "rtvsmc"}})
    inj = Injector("malformed_probe", states=False)
    proc = start_node("controller", params, ros_env, tmp / "logs")
    mirror = build_controller("rtvsmc", TwoLinkArm.nominal("printed"), {})
    lp = Loop(proc, tmp / "logs" / "controller.log", inj, mirror)
    try:
        matched = inj.spin_until(lambda: inj.controller_ready(lp.log), 60.0)
        assert matched, lp.tail()
        inj.spin_for(0.5)  # discovered is not yet matched both ways
        lp.window(0, WINDOW)
        lp.k = -1
        diag = lp.good()  # k = 0 arms the manoeuvre
        assert diag["rejected_inputs"][0] == 0.0
        yield lp
    finally:
        code = stop_proc(proc)
        inj.close()
    assert code == 0, lp.tail()
    # nothing unsafe ever reached the wire, whatever the tests did
    for _, tau in inj.seen.commands:
        assert tau.shape == (2,) and np.isfinite(tau).all() and np.max(np.abs(tau)) <= TAU_MAX


def _next(lp: Loop) -> tuple[int, np.ndarray, np.ndarray]:
    t_ns = (lp.k + 1) * H_NS
    q, dq = lp.state(lp.k + 1)
    return t_ns, q, dq


# (id, function of (t_ns, q, dq) -> JointState)
BAD_STATES = [
    ("position_too_long", lambda t, q, dq: joint_state_msg(t, NAMES, [*q, 0.0], dq)),
    ("velocity_too_short", lambda t, q, dq: joint_state_msg(t, NAMES, q, dq[:1])),
    ("no_velocity", lambda t, q, dq: joint_state_msg(t, NAMES, q, [])),
    ("names_missing", lambda t, q, dq: joint_state_msg(t, [], q, dq)),
    ("one_name_only", lambda t, q, dq: joint_state_msg(t, NAMES[:1], q, dq)),
    ("unknown_names", lambda t, q, dq: joint_state_msg(t, ["a", "b"], q, dq)),
    ("duplicate_names", lambda t, q, dq: joint_state_msg(t, ["joint1", "joint1"], q, dq)),
    ("nan_position", lambda t, q, dq: joint_state_msg(t, NAMES, [q[0], NAN], dq)),
    ("inf_position", lambda t, q, dq: joint_state_msg(t, NAMES, [INF, q[1]], dq)),
    ("minus_inf_velocity", lambda t, q, dq: joint_state_msg(t, NAMES, q, [dq[0], -INF])),
    ("nan_velocity", lambda t, q, dq: joint_state_msg(t, NAMES, q, [NAN, NAN])),
    ("nan_effort", lambda t, q, dq: joint_state_msg(t, NAMES, q, dq, [NAN, 0.0])),
    ("effort_wrong_length", lambda t, q, dq: joint_state_msg(t, NAMES, q, dq, [0.0])),
    ("empty_message", lambda t, q, dq: joint_state_msg(0, [], [], [])),
]


@pytest.mark.parametrize("make", [m for _, m in BAD_STATES], ids=[i for i, _ in BAD_STATES])
def test_malformed_state_is_rejected_and_never_answered(loop: Loop, make) -> None:
    t_ns, q, dq = _next(loop)
    msg = make(t_ns, q, dq)
    from tvsmc_ros.nodes.common import time_to_ns

    loop.bad(msg, time_to_ns(msg.header.stamp))


def test_reordered_joint_names_are_honoured(loop: Loop) -> None:
    """The same state with the joints listed in the other order must give the same command."""
    t_ns, q, dq = _next(loop)
    loop.inj.js_pub.publish(joint_state_msg(t_ns, NAMES[::-1], q[::-1], dq[::-1], [0.0, 0.0]))
    answered = loop.inj.spin_until(lambda: loop.count(t_ns) > 0, 3.0)
    if answered:  # keep the mirror in step whatever the verdict
        want = loop.expected(t_ns, q, dq)
        loop.k += 1
        np.testing.assert_allclose(loop.inj.seen.command_at(t_ns), want, rtol=1e-9, atol=1e-12)
    else:
        loop.rejected = float(loop.good()["rejected_inputs"][0])
    assert answered, "a JointState with reordered names was refused instead of reordered"


def test_stamp_going_backwards_is_rejected(loop: Loop) -> None:
    loop.good()
    loop.good()
    t_old = (loop.k - 1) * H_NS  # answered a moment ago; not the cached duplicate stamp
    q, dq = loop.state(loop.k - 1)
    before = loop.count(t_old)
    loop.inj.js_pub.publish(joint_state_msg(t_old, NAMES, q, dq, [0.0, 0.0]))
    loop.inj.spin_for(0.3)
    recomputed = loop.count(t_old) - before
    loop.rejected += 1
    diag = loop.good()
    loop.rejected = float(diag["rejected_inputs"][0])
    assert recomputed == 0, "a state older than the last answered one was answered again"
    assert diag["rejected_inputs"][0] >= 1.0


def test_duplicate_stamp_gets_the_cached_command(loop: Loop) -> None:
    """Lockstep re-send: same stamp, same bytes answered, nothing recomputed or rejected."""
    loop.good()
    t_ns = loop.k * H_NS
    q, dq = loop.state(loop.k)
    first = loop.inj.seen.command_at(t_ns)
    loop.inj.js_pub.publish(joint_state_msg(t_ns, NAMES, q + 1.0, dq, [0.0, 0.0]))
    assert loop.inj.spin_until(lambda: loop.count(t_ns) == 2, 3.0)
    assert np.array_equal([c for t, c in loop.inj.seen.commands if t == t_ns][1], first)
    loop.assert_rejected()


def test_extreme_finite_state_never_gives_an_unsafe_command(loop: Loop) -> None:
    """|q| = 1e300 is finite but absurd: refused, or answered within τmax (never NaN/inf)."""
    t_ns, q, dq = _next(loop)
    n_before = len(loop.inj.seen.commands)
    loop.inj.js_pub.publish(joint_state_msg(t_ns, NAMES, [1e300, -1e300], [1e300, 1e300]))
    loop.inj.spin_for(0.3)
    new = loop.inj.seen.commands[n_before:]
    for _, tau in new:
        assert np.isfinite(tau).all() and np.max(np.abs(tau)) <= TAU_MAX
    if new:
        loop.k += 1  # the mirror (stateless RTVSMC) needs no step: the next stamps differ
    else:
        loop.rejected += 1
    loop.rejected = float(loop.good()["rejected_inputs"][0])


def test_burst_of_bad_states_is_counted_and_the_log_throttled(loop: Loop) -> None:
    t_ns, q, dq = _next(loop)
    lines_before = loop.tail().count("input refused")
    full_before = loop.log.read_text().count("input refused")
    for _ in range(30):
        loop.inj.js_pub.publish(joint_state_msg(t_ns, NAMES, [NAN, NAN], dq))
    loop.inj.spin_for(0.5)
    assert loop.count(t_ns) == 0
    loop.rejected += 30
    loop.assert_rejected()
    full_after = loop.log.read_text().count("input refused")
    assert lines_before >= 0 and 1 <= full_after - full_before <= 3, full_after - full_before


# --- references ---------------------------------------------------------------------------------


def _bad_window(lp: Loop, **kw: Any) -> Any:
    k0 = lp.k + 1
    q, dq, ddq = paper_window(k0 * H_NS, 50)
    q = q + 1.0  # would visibly change the command if it were used
    args = {"t0_ns": k0 * H_NS, "names": NAMES, "q": q, "dq": dq, "ddq": ddq, **kw}
    return reference_msg(**args)


BAD_REFERENCES = [
    ("unknown_names", {"names": ["a", "b"]}),
    ("names_missing", {"names": []}),
    ("nan_position", {"q": np.full((50, 2), NAN)}),
    ("inf_acceleration", {"ddq": np.full((50, 2), INF)}),
    ("no_points", {"q": np.zeros((0, 2)), "dq": np.zeros((0, 2)), "ddq": np.zeros((0, 2))}),
    ("short_rows", {"q": np.zeros((50, 1))}),
    ("times_not_increasing", {"offsets_ns": [0] * 50}),
    ("times_decreasing", {"offsets_ns": [(50 - i) * H_NS for i in range(50)]}),
]


@pytest.mark.parametrize("kw", [k for _, k in BAD_REFERENCES], ids=[i for i, _ in BAD_REFERENCES])
def test_malformed_reference_is_rejected_and_the_good_one_kept(loop: Loop, kw) -> None:
    loop.inj.ref_pub.publish(_bad_window(loop, **kw))
    loop.inj.spin_for(0.3)
    loop.rejected += 1
    loop.assert_rejected()  # the next command equals the one of the previous, good window
    loop.good()


def test_reordered_reference_names_are_honoured(loop: Loop) -> None:
    k0 = loop.k + 1
    loop.window(k0, WINDOW - k0, offset=0.05, reverse=True)  # mirror uses the offset values
    try:
        loop.good()
    finally:
        loop.window(loop.k + 1, WINDOW - loop.k - 1)  # back to the plain reference


def test_reference_restart_backwards_is_taken_as_a_restart(loop: Loop) -> None:
    """A window starting before the current one replaces it (a restarted trajectory node):
    documented, and the command must come from the new window's values."""
    k0 = loop.k + 1
    loop.window(k0, 200, offset=0.02)
    loop.good()
    loop.window(k0 - 5, WINDOW - k0, offset=-0.02)  # starts 5 samples back
    loop.good()
    loop.window(loop.k + 1, WINDOW - loop.k - 1)


def test_state_beyond_the_reference_is_answered_when_its_window_arrives(loop: Loop) -> None:
    """Lockstep: a state past every window gets no command (the reference is not guessed);
    the window that covers it, arriving later, gets it answered at once. Nothing else re-sends
    the state here: without that answer a lockstep plant would wait for its re-send timeout."""
    k = WINDOW + 10  # the current window ends at WINDOW - 1
    t_ns = k * H_NS
    q, dq = np.array([1.1, 1.4]), np.array([0.2, -0.3])
    loop.inj.js_pub.publish(joint_state_msg(t_ns, NAMES, q, dq, [0.0, 0.0]))
    loop.inj.spin_for(0.5)
    assert loop.count(t_ns) == 0, "answered a state no reference covers"
    # the wait says what the controller knows of /reference: here, this probe's writer
    waiting = rf"waiting for a reference at t={t_ns} ns \(1 /reference publisher matched, last "
    assert re.search(waiting + r"window \d+\.\d s ago\)", loop.tail()), loop.tail()
    loop.window(WINDOW, 200)  # covers WINDOW .. WINDOW + 199
    assert loop.inj.spin_until(lambda: loop.count(t_ns) == 1, 5.0), loop.tail()
    want = loop.expected(t_ns, q, dq)
    np.testing.assert_allclose(loop.inj.seen.command_at(t_ns), want, rtol=1e-9, atol=1e-12)
    loop.k = k
    loop.good()  # and the loop goes on from there


# --- the plant ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rt_plant(rclpy_ctx, ros_env, tmp_path_factory) -> Iterator[tuple[Any, Injector, Path]]:
    tmp = tmp_path_factory.mktemp("plant")
    # command_timeout 0.3 s: the test's stamps come from the newest state it has processed,
    # which under load lags the plant by tens of ms (0.05 s would make valid commands stale)
    ov = realtime_overrides(plant={"duration": 0.0, "command_timeout": 0.3})
    params = write_params(tmp / "params.yaml", {"plant": ov["plant"]})
    inj = Injector("plant_probe", diags=False)
    proc = start_node("plant", params, ros_env, tmp / "logs")
    try:
        # the plant starts once a command publisher and a state subscriber are matched
        assert inj.spin_until(lambda: len(inj.seen.states) > 50, 60.0), (
            tmp / "logs" / "plant.log"
        ).read_text()
        yield proc, inj, tmp / "logs" / "plant.log"
    finally:
        code = stop_proc(proc)
        inj.close()
    assert code == 0
    efforts = np.array([e for _, _, _, e in inj.seen.states])
    assert np.isfinite(efforts).all() and np.max(np.abs(efforts)) <= 50.0


def _latest(inj: Injector) -> int:
    return inj.seen.states[-1][0]


def _efforts_after(inj: Injector, t_ns: int) -> list[np.ndarray]:
    return [e for t, _, _, e in inj.seen.states if t > t_ns]


def _wait_for_state_at(inj: Injector, t_ns: int, timeout: float = 10.0) -> None:
    """Spin until the probe has a state stamped at or after ``t_ns`` [plant ns]. Waits by the
    plant's stamps, not by wall time: the machine was seen to stall the plant's loop for
    335 ms (D13)."""
    assert inj.spin_until(lambda: _latest(inj) >= t_ns, timeout), (
        f"no state stamped >= {t_ns} ns in {timeout} s (latest {_latest(inj)})"
    )


BAD_COMMANDS = [
    ("too_long", lambda t: command_msg(t, [1.0, 2.0, 3.0])),
    ("too_short", lambda t: command_msg(t, [1.0])),
    ("empty", lambda t: command_msg(t, [])),
    ("nan", lambda t: command_msg(t, [NAN, 1.0])),
    ("inf", lambda t: command_msg(t, [1.0, INF])),
    ("minus_inf", lambda t: command_msg(t, [-INF, -INF])),
    ("no_stamp_label", lambda t: command_msg(None, [3.0, 3.0])),
]


@pytest.mark.parametrize("make", [m for _, m in BAD_COMMANDS], ids=[i for i, _ in BAD_COMMANDS])
def test_plant_refuses_malformed_command(rt_plant, make) -> None:
    proc, inj, log = rt_plant
    refused_before = log.read_text().count("command refused")
    t = _latest(inj)
    inj.cmd_pub.publish(make(t))
    _wait_for_state_at(inj, t + 150 * H_NS)
    after = _efforts_after(inj, t)
    assert after, "the plant stopped publishing"
    assert all(np.array_equal(e, [0.0, 0.0]) for e in after), "a malformed command was applied"
    assert proc.poll() is None
    text = log.read_text()
    assert text.count("command refused") >= refused_before  # throttled: may not add a line
    assert "command refused" in text


def test_plant_clips_an_over_limit_command(rt_plant) -> None:
    proc, inj, _ = rt_plant
    t = _latest(inj)
    inj.cmd_pub.publish(command_msg(t, [1e9, -1e300]))
    assert inj.spin_until(
        lambda: any(np.array_equal(e, [50.0, -50.0]) for e in _efforts_after(inj, t)), 3.0
    ), "the over-limit command was not applied clipped to ±50 N m"
    _wait_for_state_at(inj, t + 600 * H_NS)  # and dropped to zero once stale
    assert np.array_equal(inj.seen.states[-1][3], [0.0, 0.0])


def test_plant_stale_command_is_not_applied(rt_plant) -> None:
    """A command answering a sample 1 s old (> command_timeout) is never applied."""
    proc, inj, _ = rt_plant
    t = _latest(inj)
    inj.cmd_pub.publish(command_msg(t - 1000 * H_NS, [9.0, 9.0]))
    _wait_for_state_at(inj, t + 200 * H_NS)
    after = _efforts_after(inj, t)
    assert after and all(np.array_equal(e, [0.0, 0.0]) for e in after)


def test_plant_future_stamped_command_does_not_hold_forever(rt_plant) -> None:
    """A command stamped 1000 s ahead must not be held past command_timeout of wall time,
    nor block the valid commands that follow it."""
    proc, inj, _ = rt_plant
    t = _latest(inj)
    inj.cmd_pub.publish(command_msg(t + 1000 * 10**9, [7.0, 7.0]))
    _wait_for_state_at(inj, t + 600 * H_NS)
    late = _efforts_after(inj, t + 400 * H_NS)
    assert late and all(np.array_equal(e, [0.0, 0.0]) for e in late), (
        "the future-stamped command was still applied 400 ms later (command_timeout 0.3 s)"
    )
    t2 = _latest(inj)
    inj.cmd_pub.publish(command_msg(t2, [2.0, -2.0]))
    assert inj.spin_until(
        lambda: any(np.array_equal(e, [2.0, -2.0]) for e in _efforts_after(inj, t2)), 2.0
    ), "a valid command after the future-stamped one was ignored"

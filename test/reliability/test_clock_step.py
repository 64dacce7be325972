"""A real step of the system clock under the realtime graph (docs/RELIABILITY.md, D16).

The three nodes run under libfaketime (``LD_PRELOAD``), all reading one offset file, so their
``CLOCK_REALTIME`` jumps when the test rewrites it, as an NTP step, ``date -s`` or a resumed
VM would move it for every process at once; ``CLOCK_MONOTONIC`` is left alone
(``FAKETIME_DONT_FAKE_MONOTONIC``), as those events leave it. This test process is not under
libfaketime: it judges the graph by the stamps it receives.

One graph, in order: the clock jumps 300 ms ahead, then 340 ms back. After each step the plant
says by how much its clock moved and moves its stamps with it; the controller re-arms (a
forward step is a gap in the state stamps, a backward one a state older than the last
answered), and the arm tracks the reference again within tf. Before the fixes of D16 every
state stayed stale to the controller, for good.
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import libfaketime
import numpy as np
import pytest

from tvsmc_ros.graph import realtime_overrides
from tvsmc_ros.tools.run import request_start

from .probes import Run, assert_safe_commands, start_graph, stop_graph

FAKETIME_SO = Path(libfaketime.__file__).parent / "vendor/libfaketime/src/libfaketime.so.1"
"""The library the libfaketime package ships (prebuilt for x86-64 glibc)."""
TF = 1.0
"""[s] manoeuvre time of the run (config/params.yaml's)."""
PICKUP_S = 6.0
"""[wall s] longest wait for the nodes to act on a new offset: libfaketime rereads the file at
most every FAKETIME_CACHE_DURATION (1 s) per process, seen to take up to 2 s here."""
HOLD_S = 2.5
"""[s] the plant's ``command_timeout`` here: longer than the nodes were seen to disagree on the
time after a step (up to 2 s), which a real step, seen by every process at once, does not
cause."""


def _offset(path: Path, seconds: float) -> None:
    path.write_text(f"{seconds:+.3f}\n", encoding="ascii")


def _check_preload(env: dict[str, str], tmp: Path) -> None:
    """libfaketime moves a child's system clock and leaves its monotonic clock alone here."""
    probe_file = tmp / "preflight.rc"
    _offset(probe_file, 1000.0)
    code = "import time; print(time.time() - time.monotonic())"
    plain = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    faked = subprocess.run(
        [sys.executable, "-c", code],
        env={**env, "FAKETIME_TIMESTAMP_FILE": str(probe_file)},
        capture_output=True,
        text=True,
    )
    assert plain.returncode == 0 and faked.returncode == 0, (plain.stderr, faked.stderr)
    moved = float(faked.stdout) - float(plain.stdout)
    assert abs(moved - 1000.0) < 1.0, (
        f"LD_PRELOAD={FAKETIME_SO} did not move a child's system clock by 1000 s "
        f"(moved {moved:.3f} s; stderr: {faked.stderr.strip()[-500:]})"
    )


def faketime_env(ros_env: dict[str, str], offset_file: Path) -> dict[str, str]:
    """The nodes' environment under libfaketime, reading ``offset_file`` (written: +0 s),
    checked on a child process first (:func:`_check_preload`, in the file's folder)."""
    assert FAKETIME_SO.is_file(), f"libfaketime ships no {FAKETIME_SO}"
    _offset(offset_file, 0.0)
    env = dict(ros_env)
    env.update(
        LD_PRELOAD=str(FAKETIME_SO),
        FAKETIME_TIMESTAMP_FILE=str(offset_file),
        FAKETIME_CACHE_DURATION="1",
        FAKETIME_DONT_FAKE_MONOTONIC="1",
        # Without this libfaketime also rewrites the timeouts of waits on monotonic condition
        # variables: in a 5 s `tvsmc run --realtime` the plant then caught up 1702 periods
        # late (66 without libfaketime, 188 with this set)
        FAKETIME_FORCE_MONOTONIC_FIX="0",
    )
    _check_preload(env, offset_file.parent)
    return env


@pytest.fixture(scope="module")
def stepped(rclpy_ctx, ros_env, tmp_path_factory) -> Iterator[tuple[Run, Path]]:
    tmp = tmp_path_factory.mktemp("clock_step")
    offset_file = tmp / "faketime.rc"
    env = faketime_env(ros_env, offset_file)
    # While the nodes disagree on the time the controller refuses every state (stale or
    # future) and sends nothing: the plant holds its last command for that long instead of
    # the default 50 ms, after which the arm would fall (949 ms under zero torque in a failed
    # session-13 run: hanging, it cannot swing back up under tau_max, and never tracked again)
    ov = realtime_overrides(
        plant={"duration": 0.0, "command_timeout": HOLD_S, "wait_for_start": True},
        controller={"tf": TF},
    )
    run = start_graph(tmp, env, ov, ("trajectory", "controller", "plant"), "clock_step_probe")
    try:
        _start_when_referenced(run)
        ok = run.inj.spin_until(lambda: _tracking(run.inj.seen.diags) is not None, 60.0)
        assert ok, "the realtime graph never tracked before any step\n" + run.all_logs()
        yield run, offset_file
    finally:
        codes = stop_graph(run)
    assert all(c == 0 for c in codes.values()), (codes, run.all_logs())
    assert_safe_commands(run)


def _start_when_referenced(run: Run) -> None:
    """Start the plant (``~/start``) once the controller subscribes /reference and a window
    is out. A realtime plant started earlier integrates under zero torque until the
    controller has a reference: in a failed session-13 run discovery took 2 s, the arm hung
    by then and never tracked (as ``tvsmc run`` does, via the recorder's first window)."""
    from std_srvs.srv import Trigger

    node = run.inj.node

    def referenced() -> bool:
        subs = node.get_subscriptions_info_by_topic("/reference")
        return bool(run.inj.seen.references) and any(i.node_name == "controller" for i in subs)

    assert run.inj.spin_until(referenced, 60.0), "no /reference for the controller\n" + (
        run.all_logs()
    )
    client = node.create_client(Trigger, "/plant/start")
    try:  # as tvsmc run starts it: re-sent every second until answered (D25)
        request_start(client, Trigger.Request, run.inj.spin_for, 30.0)
    finally:
        node.destroy_client(client)


def _tracking(rows: list[tuple[int, dict[str, np.ndarray]]]) -> int | None:
    """Stamp of the first of 500 diagnostics rows in a row (0.5 s) past tf with |e1| < 1e-2
    on both joints; None if there is no such run yet."""
    streak = 0
    for i, (_t, r) in enumerate(rows):
        ok = r["t_manoeuvre"][0] > TF and float(np.max(np.abs(r["e1"]))) < 1e-2
        streak = streak + 1 if ok else 0
        if streak == 500:
            return rows[i - 499][0]
    return None


def _after_jump(seq: list, start: int, min_ms: float) -> int | None:
    """Index in ``seq`` (rows stamped first, in arrival order) of the first row from ``start``
    on whose stamp differs from the previous row's by ``min_ms`` or more in the direction of
    ``min_ms``'s sign; None if none has yet."""
    stamps = np.array([row[0] for row in seq[start:]], dtype=np.int64)
    if stamps.size < 2:
        return None
    steps = np.diff(stamps) / 1e6
    hit = np.flatnonzero(steps >= min_ms if min_ms > 0 else steps <= min_ms)
    return start + int(hit[0]) + 1 if hit.size else None


def _step(run: Run, offset_file: Path, seconds: float, expect_ms: float) -> int:
    """Move the nodes' system clock to ``seconds`` from the real one and wait until the plant
    reports the move (``expect_ms`` ± 5 ms) and the probe has states (which jumped by it) and
    diagnostics from after it. Returns the index of the first diagnostics row after the jump
    (arrival order)."""
    plant_before = len(run.log("plant"))
    n_states, n_diags = len(run.inj.seen.states), len(run.inj.seen.diags)
    _offset(offset_file, seconds)
    pattern = re.compile(r"the system clock moved ([+-][0-9.]+) ms against the monotonic")
    found: list[str] = []

    def reported() -> bool:
        found[:] = pattern.findall(run.log("plant")[plant_before:])
        return bool(found)

    assert run.inj.spin_until(reported, PICKUP_S), (
        f"the plant did not report a {expect_ms:+.0f} ms step\n" + run.all_logs()
    )
    moved = [float(x) for x in found]
    assert len(moved) == 1 and abs(moved[0] - expect_ms) <= 5.0, (moved, expect_ms)
    jumped = 0.8 * expect_ms  # a step between stamps this large is the clock's
    seen = run.inj.seen
    assert run.inj.spin_until(lambda: _after_jump(seen.states, n_states, jumped) is not None, 10.0)
    i_state = _after_jump(seen.states, n_states, jumped)
    assert i_state is not None
    jump = (seen.states[i_state][0] - seen.states[i_state - 1][0]) / 1e6
    assert abs(jump - expect_ms) <= 10.0, f"state stamps jumped {jump:+.1f} ms, not {expect_ms:+}"
    ok = run.inj.spin_until(lambda: _after_jump(seen.diags, n_diags, jumped) is not None, 15.0)
    assert ok, f"no diagnostics after the {expect_ms:+.0f} ms step\n" + run.all_logs()
    i_diag = _after_jump(seen.diags, n_diags, jumped)
    assert i_diag is not None
    return i_diag


def _tracks_again(run: Run, i_diag: int, what: str) -> int:
    """Wait for tracking in the diagnostics rows from ``i_diag`` on; their first stamp and the
    stamp tracking was back from, minus each other [ns]."""
    got: list[int] = []

    def tracking() -> bool:
        t = _tracking(run.inj.seen.diags[i_diag:])
        got[:] = [] if t is None else [t]
        return bool(got)

    assert run.inj.spin_until(tracking, 20.0), (
        f"no tracking within tf after {what}\n" + run.all_logs()
    )
    rows = run.inj.seen.diags[i_diag:]
    rejected = [r["rejected_inputs"][0] for t, r in rows if t >= got[0]]
    assert rejected[-1] == rejected[0], f"states still refused after {what}: {rejected}"
    return got[0] - rows[0][0]


def test_forward_step_moves_the_stamps_and_the_graph_tracks_again(stepped) -> None:
    run, offset_file = stepped
    i_diag = _step(run, offset_file, 0.3, 300.0)
    back_in = _tracks_again(run, i_diag, "a 300 ms forward step") / 1e9
    # each node takes up the new offset on its own within 2 s (libfaketime's cache); a real
    # step moves them all at once. After that, one re-arm and tf.
    assert back_in <= TF + 3.0, f"tracking back {back_in:.2f} s after the first row past the step"


def test_backward_step_is_followed_and_the_controller_rearms(stepped) -> None:
    run, offset_file = stepped
    controller_before = len(run.log("controller"))
    i_diag = _step(run, offset_file, -0.04, -340.0)
    back_in = _tracks_again(run, i_diag, "a 340 ms backward step") / 1e9
    assert back_in <= TF + 3.0, f"tracking back {back_in:.2f} s after the first row past the step"
    log = run.log("controller")[controller_before:]
    back = [float(x) for x in re.findall(r"the clock went back ([0-9.]+) ms", log)]
    assert back, "the controller did not say that the clock went back\n" + log[-2000:]

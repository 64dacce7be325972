"""The realtime plant's held command across a step of its system clock (RELIABILITY.md D16).

A step is no passage of time: the command the plant holds keeps its age, so it goes on being
applied (until ``command_timeout`` in monotonic time) while no answer to the new stamps has
come. The plant alone runs under libfaketime; this process answers its states with a fixed
torque, stops answering, and then steps the plant's clock: every state after the jump must
carry that torque as its effort (the torque applied over the interval that ended at it).
Until session 13 the plant dropped the held command at the step: zero torque at once.
"""

from __future__ import annotations

import numpy as np

from tvsmc_ros.graph import realtime_overrides

from .probes import command_msg, start_graph, stop_graph
from .test_clock_step import PICKUP_S, _offset, faketime_env

TAU = (1.5, -2.5)
"""[N m] the torque this probe answers with (small: the arm sags slowly under it)."""
HOLD_S = 6.0
"""[s] the plant's ``command_timeout``: longer than libfaketime's pickup (PICKUP_S) of the step."""


def test_the_held_command_is_applied_across_a_forward_step(rclpy_ctx, ros_env, tmp_path) -> None:
    offset_file = tmp_path / "faketime.rc"
    env = faketime_env(ros_env, offset_file)
    ov = realtime_overrides(plant={"duration": 0.0, "command_timeout": HOLD_S})
    run = start_graph(tmp_path, env, ov, ("plant",), "clock_hold_probe")
    try:
        inj, seen = run.inj, run.inj.seen
        answered: set[int] = set()

        def answer() -> None:
            for t_ns, *_ in seen.states[-5:]:
                if t_ns not in answered:
                    answered.add(t_ns)
                    inj.cmd_pub.publish(command_msg(t_ns, TAU))

        def applied() -> bool:
            answer()
            return len(seen.states) > 50 and np.allclose(seen.states[-1][3], TAU)

        assert inj.spin_until(applied, 30.0), "the plant never applied the answers\n" + (
            run.all_logs()
        )
        inj.spin_for(0.5)  # answering all along
        answer()
        n_before = len(seen.states)
        _offset(offset_file, 0.3)  # and no answer from now on

        def reported() -> bool:
            return "the system clock moved" in run.log("plant")

        assert inj.spin_until(reported, PICKUP_S), "no step reported\n" + run.all_logs()
        inj.spin_for(0.3)
        stamps = np.array([s[0] for s in seen.states[n_before:]], dtype=np.int64)
        jumps = np.flatnonzero(np.diff(stamps) >= 240_000_000)
        assert jumps.size == 1, f"state stamps jumped {jumps.size} times\n" + run.all_logs()
        after = seen.states[n_before + int(jumps[0]) + 1 :]
        assert len(after) >= 100, len(after)
        efforts = np.array([s[3] for s in after])
        assert np.allclose(efforts, TAU), (
            "the held command was not applied after the step: efforts "
            f"{np.unique(efforts, axis=0)}\n" + run.all_logs()
        )
    finally:
        codes = stop_graph(run)
    assert codes == {"plant": 0}, (codes, run.all_logs())

"""``controller`` node: RTVSMC/ATVSMC (any mode of the core registry) on ROS 2.

Subscribes ``/joint_states`` and ``/reference``; publishes the saturated command on
``/effort_controller/commands`` (layout label ``stamp=`` of the JointState it answers) and
``/tvsmc/diagnostics``. Services: ``~/rearm`` (std_srvs/Trigger) and the standard parameter
services.

Per state sample
    1. validate the JointState (names, lengths, finite values); a malformed, (realtime)
       stale or future-stamped (more than ``state_timeout`` behind or ahead of the node
       clock), or older-than-answered one is counted in ``rejected_inputs`` and never answered
       (a stamp back to 0 is a restarted plant: the law is reset and re-arms; in realtime, a
       last answered stamp ahead of the node clock means the clock was stepped back: the
       state is answered and the manoeuvre re-armed; :func:`..core.timebase.state_stamp_verdict`);
    2. a stamp equal to the last answered one gets the cached command (no recompute: the
       adaptive state must not advance twice);
    3. look the reference up at the stamp (:mod:`tvsmc_ros.nodes.reference_lookup`): exact grid
       point, else (realtime only) 2nd-order Taylor within two periods; none: wait, no command.
       Lockstep never extrapolates, so a lockstep run is bit-identical to the offline simulator;
       a lockstep state that waits for a reference is answered as soon as a window covering
       it arrives (the plant is blocked on it);
    4. apply a pending parameter change / mode switch / re-arm, step the law, publish.

Parameters
    ``mode`` (a key of :data:`tvsmc_ros.nodes.params.MODES`), every config field (same name,
    descriptor from the field metadata), ``gravity_form``, ``joint_names``, ``time_mode``,
    ``state_timeout`` and ``reference_timeout`` [s] (realtime staleness: state stamp older
    than ``state_timeout`` vs the node clock, or no ``/reference`` for ``reference_timeout``
    wall seconds). Runtime sets are validated by building the whole new config (atomic sets are
    refused as a whole, with the ConfigError text); valid values take effect at the next step.
    A change of ``tf``, ``n`` or ``p`` re-arms the manoeuvre from the current state.

Mode switches between the two TVSMC laws keep the manoeuvre (t0 and A, so the surface and s
are continuous) instead of re-arming to s = 0: re-arming drops the robust term -K s - (Δ+η)
sw(s), which is what rejects the disturbance and the +20 % model error, and the offline paper
scenario shows a 1.3-2.5 N m torque step at the switch against a normal step-to-step change of
0.2-0.4 N m. With the surface kept, the laws differ only by Δ vs Δ̂: the first switch to
``atvsmc`` starts d̂ at the known bounds d (:data:`INITIAL_TRANSFER`), so the torque at the
switch is the one RTVSMC would give (0.1-0.2 N m change). The estimates d̂ are kept when
leaving ``atvsmc`` and restored when switching back (:data:`CARRY_OVER`). Switching from
``atvsmc`` to ``rtvsmc`` changes the switching gain from Δ̂ to Δ and is not bumpless in
general. A switch to another family (ctpd, anftsmc, aitsmc) starts that law afresh.

Realtime: the controller computes on each new state (event-driven) rather than on its own
timer. The plant's loop already paces the samples at h on absolute deadlines; an own timer
would add up to one period of latency, a second clock drifting against the plant's, and rcl
timers drop late ticks. bench/bench_realtime.py measures the resulting command rate and period
error against a bare 1 kHz rclpy timer (the timer-driven alternative itself was not built or
measured). The state subscription keeps only the newest sample, so after a stall the backlog
is skipped instead of answered late. When ``/reference`` goes stale the law tracks a hold of
the position measured at that moment (``safe_hold`` = 1) until a fresh window re-arms it.
After a gap longer than ``state_timeout`` between answered states (a stall: the plant held a
stale command or zero torque meanwhile) the manoeuvre is re-armed from the current state.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from tvsmc_ros.core.config import ConfigError, one_of, positive, ros_names
from tvsmc_ros.core.controllers import Controller, build_controller
from tvsmc_ros.core.models import GRAVITY_FORMS, TwoLinkArm
from tvsmc_ros.core.timebase import state_stamp_verdict
from tvsmc_ros.nodes.common import (
    LATEST_QOS,
    REFERENCE_QOS,
    STREAM_PUB_QOS,
    STREAM_QOS,
    own_sim_clock,
    set_sim_time,
)
from tvsmc_ros.nodes.messages import (
    CommandCodec,
    DiagnosticsCodec,
    MessageError,
    ReferenceWindow,
    StateCodec,
)
from tvsmc_ros.nodes.params import (
    MODES,
    build_config,
    declare,
    declare_config,
    declare_realtime_priority,
    declare_time_mode,
    values_of,
)
from tvsmc_ros.nodes.process import run_node
from tvsmc_ros.nodes.realtime import request_realtime_priority
from tvsmc_ros.nodes.reference_lookup import ReferenceBuffer, ReferenceSample

#: Parameters whose change re-arms the manoeuvre from the current state (a ``mode`` change
#: re-arms unless the new law shares the surface: see :meth:`ControllerNode._switch`).
REARM_ON = frozenset({"tf", "n", "p"})
_WARN_PERIOD = 1.0  # throttle period of repeated warnings [s]


def _save_estimates(ctrl: Controller) -> dict[str, Any]:
    return {"d_hat_init": tuple(float(v) for v in ctrl.d_hat)}  # type: ignore[attr-defined]


#: mode -> function giving the config overrides that carry a law's internal state to the
#: next activation of the same mode (ATVSMC: the estimates d̂ become d_hat_init).
CARRY_OVER: dict[str, Callable[[Controller], dict[str, Any]]] = {"atvsmc": _save_estimates}

#: mode -> config overrides for its first activation by a switch from a law of the same family
#: (ATVSMC from RTVSMC: d̂ starts at the known bounds d, so Δ̂ = Δ and the torque is continuous).
INITIAL_TRANSFER: dict[str, Callable[[Any], dict[str, Any]]] = {
    "atvsmc": lambda cfg: {"d_hat_init": tuple(cfg.d_bounds)},
}


class ControllerNode(Node):
    """The controller process: parameters, law, state/reference handling, publishing."""

    def __init__(self) -> None:
        super().__init__("controller")
        self.mode = str(
            declare(self, "mode", "rtvsmc", f"control law: {', '.join(MODES)}", read_only=False)
        )
        self.values = declare_config(self)
        gravity_form = str(declare(self, "gravity_form", "printed", "eq 74 gravity form"))
        one_of("gravity_form", gravity_form, GRAVITY_FORMS)
        self.joint_names = [
            str(v)
            for v in declare(self, "joint_names", ["joint1", "joint2"], "joint names, in order")
        ]
        self.time_mode = declare_time_mode(self)
        self.realtime_priority = declare_realtime_priority(self)
        self.state_timeout = positive(
            "state_timeout",
            declare(
                self,
                "state_timeout",
                0.02,
                "realtime: refuse states older than this [s]",
                read_only=False,
            ),
        )
        self.reference_timeout = positive(
            "reference_timeout",
            declare(
                self,
                "reference_timeout",
                1.0,
                "realtime: no command when /reference is silent this long [s]",
                read_only=False,
            ),
        )
        self.period_ns = 0
        self.model = TwoLinkArm.nominal(gravity_form)
        self._diag_labels = (f"gravity={gravity_form}",)
        if len(self.joint_names) != self.model.n_joints:
            raise ConfigError(
                "joint_names", self.joint_names, f"must name {self.model.n_joints} joints"
            )
        ros_names("joint_names", self.joint_names)
        self.config = build_config(self.mode, self.values)
        self.ctrl = build_controller(self.mode, self.model, self.config)
        self._carried: dict[str, dict[str, Any]] = {}
        self._pending: tuple[str, Any, bool] | None = None
        self._rearm = False
        self.rejected = 0
        self.answered = 0
        self._last: tuple[int, bytes] | None = None
        self._unanswered: bytes | None = None  # lockstep: the state waiting for a reference
        self._ref_at = -1.0
        self.refs = ReferenceBuffer(0)
        self._epoch_ns: int | None = None
        self._hold: np.ndarray | None = None
        self._warm_up()
        self._cmd_pub = self.create_publisher(
            Float64MultiArray, "/effort_controller/commands", STREAM_PUB_QOS
        )
        self._diag_pub = self.create_publisher(
            Float64MultiArray, "/tvsmc/diagnostics", STREAM_PUB_QOS
        )
        self._ref_sub = self.create_subscription(
            JointTrajectory, "/reference", self._on_reference, REFERENCE_QOS, raw=True
        )
        self._states = StateCodec(self.joint_names)
        self._commands = CommandCodec(self.model.n_joints)
        self._diagnostics = DiagnosticsCodec(self.joint_names)
        state_qos = LATEST_QOS if self.time_mode == "realtime" else STREAM_QOS
        self.create_subscription(JointState, "/joint_states", self._on_state, state_qos, raw=True)
        self.create_service(Trigger, "~/rearm", self._on_rearm)
        self._state_at = -1.0  # monotonic time of the last well-formed state [s]
        self._starved = False
        if self.time_mode == "realtime":
            # Steady-clock watchdog: says so when states stop, and commands zero torque itself
            # (a ros2_control forward controller would otherwise hold the last command forever).
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(0.05, self._watchdog, clock=steady)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._accept)
        if self.time_mode == "realtime":
            # Every thread: the executor (this one) and the middleware's, which deliver states.
            request_realtime_priority(self.realtime_priority, self.get_logger())
        # Lockstep with sim time: the node clock is set from each state's stamp, the time the
        # plant's /clock then says, instead of from /clock (one delivery and one callback a
        # step less; bench_lockstep, 5 interleaved pairs: faster in 4, +1 to +6 %).
        self._own_clock = self.time_mode != "realtime" and own_sim_clock(self)
        self.get_logger().info(f"ready: mode {self.mode}, {self.time_mode}")

    def _warm_up(self) -> None:
        """Compile (or load from cache) the law kernels on a throwaway controller."""
        probe = build_controller(self.mode, self.model, self.config)
        z = np.zeros(self.model.n_joints)
        probe.step(0.0, z + 1.0, z, z, z, z)
        probe.step(1e-3, z + 1.0, z, z, z, z)

    # --- parameters --------------------------------------------------------------------------

    def _proposal(self, params: Sequence[Parameter]) -> tuple[str, Any, dict[str, Any]]:
        """(mode, config, values) after ``params``; raises ConfigError."""
        new = values_of(params)
        values = {**self.values, **{k: v for k, v in new.items() if k in self.values}}
        mode = str(new.get("mode", self.mode))
        for name in ("state_timeout", "reference_timeout"):
            if name in new:
                positive(name, new[name])
        for other in MODES:  # every law's options stay valid, not only the active one's
            if other != mode:
                build_config(other, values)
        return mode, build_config(mode, values), values

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        try:
            self._proposal(params)
        except ConfigError as exc:
            self.get_logger().warning(f"parameter change refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _accept(self, params: list[Parameter]) -> None:
        mode, cfg, values = self._proposal(params)
        names = {p.name for p in params}
        self.state_timeout = float(self.get_parameter("state_timeout").value)
        self.reference_timeout = float(self.get_parameter("reference_timeout").value)
        rearm = bool(names & REARM_ON)
        if self._pending is not None:
            rearm = rearm or self._pending[2]
        self.values = values
        self._pending = (mode, cfg, rearm)
        self.get_logger().info(
            f"parameters {sorted(names)} accepted (next step{', re-arm' if rearm else ''})"
        )

    def _apply_pending(self) -> None:
        assert self._pending is not None
        mode, cfg, rearm = self._pending
        self._pending = None
        if mode != self.mode:
            self._switch(mode, cfg, rearm)
        elif hasattr(self.ctrl, "reconfigure"):
            self.ctrl.reconfigure(cfg, rearm=rearm)
        else:
            self.ctrl = build_controller(mode, self.model, cfg)
            self.ctrl.request_rearm()
        self.config = cfg

    def _switch(self, mode: str, cfg: Any, rearm: bool) -> None:
        """Bumpless switch to ``mode`` (see the module docstring)."""
        old = self.ctrl
        if self.mode in CARRY_OVER:
            self._carried[self.mode] = CARRY_OVER[self.mode](old)
        same_family = MODES[mode] is MODES[self.mode]
        carried = self._carried.get(mode)
        if carried is None and same_family and mode in INITIAL_TRANSFER:
            carried = INITIAL_TRANSFER[mode](cfg)
        start_cfg = dataclasses.replace(cfg, **carried) if carried else cfg
        new = build_controller(mode, self.model, start_cfg)
        if same_family and not rearm and old.t0 is not None and hasattr(old, "A"):
            new.t0 = old.t0  # keep the manoeuvre: same surface, s continuous
            new.A = old.A.copy()  # type: ignore[attr-defined]
        else:
            new.request_rearm()
        self.get_logger().info(
            f"mode {self.mode} -> {mode}{' (re-armed)' if new.t0 is None or rearm else ''}"
        )
        self.ctrl = new
        self.mode = mode

    def _on_rearm(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._rearm = True
        response.success = True
        response.message = "manoeuvre re-armed from the state of the next step"
        self.get_logger().info("re-arm requested")
        return response

    # --- inputs ------------------------------------------------------------------------------

    def _reject(self, reason: str, event: bool = False) -> None:
        """Count and log a refused input. Repeated refusals are throttled (one call site, so
        one throttle for all of them); an ``event`` (the start of an outage or of a safe hold,
        logged once per occurrence by its caller) is never swallowed by that throttle."""
        self.rejected += 1
        message = f"input refused ({self.rejected} so far): {reason}"
        if event:
            self.get_logger().warning(message)
        else:
            self.get_logger().warning(message, throttle_duration_sec=_WARN_PERIOD)

    def _on_reference(self, data: bytes) -> None:
        try:
            window = ReferenceWindow.from_bytes(data, self.joint_names)
        except MessageError as exc:
            self._reject(f"reference: {exc}")
            return
        if len(window.offsets_ns) > 1:
            self.period_ns = int(window.offsets_ns[1] - window.offsets_ns[0])
            self.refs.max_extrapolation_ns = 2 * self.period_ns
        self.refs.add(window)
        self._ref_at = time.monotonic()
        if self._unanswered is not None:
            # Lockstep: the plant waits for the answer to this state; answer it now instead of
            # after the plant's re-send (resend_timeout, 0.5 s by default).
            data, self._unanswered = self._unanswered, None
            self._on_state(data)

    def _watchdog(self) -> None:
        """Realtime: no well-formed state for ``state_timeout`` s -> safe output (zero torque)."""
        if self._state_at < 0 or time.monotonic() - self._state_at <= self.state_timeout:
            return
        if not self._starved:
            self._starved = True
            self._rearm = True
            self._reject(
                f"no joint state for more than {self.state_timeout * 1e3:.0f} ms: commanding "
                "zero torque until states return (then re-arming)",
                event=True,
            )
        zero = np.zeros(self.model.n_joints)
        self._cmd_pub.publish(self._commands.encode(self.get_clock().now().nanoseconds, zero))

    def _on_state(self, data: bytes) -> None:
        try:
            state = self._states.decode(data)
        except MessageError as exc:
            self._reject(f"joint state: {exc}")
            return
        self._state_at = time.monotonic()
        if self._own_clock:
            set_sim_time(self, state.t_ns)
        if self._starved:
            self._starved = False
            self.get_logger().info("joint states are back: re-arming from the current state")
        realtime = self.time_mode == "realtime"
        now = self.get_clock().now().nanoseconds if realtime else None
        last = self._last[0] if self._last is not None else None
        verdict = state_stamp_verdict(state.t_ns, last, now, int(self.state_timeout * 1e9))
        if verdict == "duplicate" and self._last is not None:
            self._cmd_pub.publish(self._last[1])  # cached answer, no recompute
            return
        if verdict in ("stale", "future"):
            off = abs((now or 0) - state.t_ns) / 1e6
            self._reject(
                f"stale joint state ({off:.2f} ms old)"
                if verdict == "stale"
                else f"joint state stamped {off:.2f} ms in the future"
            )
            return
        if verdict == "older":
            self._reject(f"state stamp {state.t_ns} ns is older than the last answered")
            return
        if verdict == "restart":
            self.get_logger().info("state stamp back to 0: plant restarted, re-arming")
            self.ctrl.reset()
            self._last = None
            self._epoch_ns = None
        if verdict == "clock_back" and last is not None and self._epoch_ns is not None:
            back = last - state.t_ns
            self.get_logger().warning(
                f"the clock went back {back / 1e6:.1f} ms: re-arming from the current state"
            )
            # the law's time goes on from the last answered state (one period later)
            self._epoch_ns -= back + (self.period_ns or 1_000_000)
            self._last = None
            self._rearm = True
        if realtime:
            if self._epoch_ns is None:
                self._epoch_ns = state.t_ns
            if self._last is not None and state.t_ns - self._last[0] > self.state_timeout * 1e9:
                gap = (state.t_ns - self._last[0]) / 1e6
                self.get_logger().warning(
                    f"no fresh joint state for {gap:.1f} ms: re-arming",
                    throttle_duration_sec=_WARN_PERIOD,
                )
                self._rearm = True  # the prescribed-time manoeuvre restarts from here
        ref = self._reference(state.q, state.t_ns, realtime)
        self._unanswered = data if ref is None and not realtime else None
        if ref is None:
            return
        if self._pending is not None:
            self._apply_pending()
        if self._rearm:
            self._rearm = False
            self.ctrl.request_rearm()
        try:
            t = (state.t_ns - (self._epoch_ns or 0)) / 1e9
            out = self.ctrl.step(t, state.q, state.dq, ref.qd, ref.dqd, ref.ddqd)
        except (ValueError, FloatingPointError) as exc:
            self._reject(f"law refused the step: {exc}")
            return
        cmd = self._commands.encode(state.t_ns, out.tau_cmd)
        self._cmd_pub.publish(cmd)
        self._last = (state.t_ns, cmd)
        self.answered += 1
        saturated = out.saturated  # |tau_unsat| >= tau_max: the demand exceeds the limit
        rows: dict[str, Any] = {
            "e1": out.e1,
            "e2": out.e2,
            "s": out.s,
            "z": out.z,
            "tau_unsat": out.tau_unsat,
            "tau_cmd": out.tau_cmd,
            "saturated": saturated.astype(np.float64),
            "t_manoeuvre": out.t_manoeuvre,
            **out.scalars,
            "rejected_inputs": float(self.rejected),
            "safe_hold": float(self._hold is not None),
        }
        self._diag_pub.publish(
            self._diagnostics.encode(state.t_ns, self.mode, rows, self._diag_labels)
        )

    def _reference_source(self) -> str:
        """What a waiting controller knows of /reference: matched writers, last window."""
        writers = self._ref_sub.get_publisher_count()
        last = (
            "no window received yet"
            if self._ref_at < 0
            else f"last window {time.monotonic() - self._ref_at:.1f} s ago"
        )
        return f"{writers} /reference publisher{'' if writers == 1 else 's'} matched, {last}"

    def _reference(self, q: np.ndarray, t_ns: int, realtime: bool) -> ReferenceSample | None:
        """The reference at ``t_ns``; realtime: a safe hold of ``q`` when /reference is stale.

        Lockstep (and realtime before the first window) waits: None, no command. In realtime,
        when no window arrived for ``reference_timeout`` s or the stamp is past every window
        (beyond the extrapolation limit), the law tracks a hold of the position measured when
        the reference went stale (``safe_hold`` = 1 in the diagnostics) instead of stale data.
        """
        fresh = self._ref_at >= 0 and time.monotonic() - self._ref_at <= self.reference_timeout
        ref = (
            self.refs.lookup(t_ns, allow_extrapolation=realtime) if fresh or not realtime else None
        )
        if ref is not None:
            if self._hold is not None:
                self._hold = None
                self._rearm = True
                self.get_logger().info("fresh reference: safe hold released, re-armed")
            return ref
        if not realtime or self._ref_at < 0:
            self.get_logger().info(
                f"waiting for a reference at t={t_ns} ns ({self._reference_source()})",
                throttle_duration_sec=_WARN_PERIOD,
            )
            return None
        if self._hold is None:
            self._hold = q.copy()
            self._rearm = True
            self._reject("no fresh /reference: safe hold of the current position", event=True)
        z = np.zeros_like(self._hold)
        return ReferenceSample(self._hold, z, z, False)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``controller`` executable (exit codes: :mod:`..process`)."""
    return run_node("controller", ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())

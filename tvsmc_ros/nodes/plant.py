"""``plant`` node: the simulated 2-link arm (:class:`tvsmc_ros.core.plant.Plant`) on ROS 2.

Publishes ``/joint_states`` (q [rad], q̇ [rad/s], effort = torque applied over the interval that
ended at the sample [N m]) and, in lockstep, ``/clock``; subscribes
``/effort_controller/commands`` (Float64MultiArray with a ``stamp=`` layout label).

Time modes (parameter ``time_mode``)
------------------------------------
lockstep
    The plant owns time. It waits until the controller's endpoints are matched (nothing is
    published before, so no late joiner misses a sample), then for k = 0, 1, ...: publishes
    the JointState (t_k) and ``/clock`` (t_k; only every ``clock_period`` simulated seconds,
    default every step, and always with the final sample), waits for the command whose stamp
    label equals t_k (others are ignored, never matched by arrival order), applies it over
    [t_k, t_k + h) and repeats. The same sample is re-sent every ``resend_timeout`` wall
    seconds while no answer arrives. With ``duration`` > 0 it stops after N = duration/h
    steps, publishes the final state at t_N and, when ``exit_on_done``, exits 0. This is
    exactly the loop of :func:`tvsmc_ros.core.simulation.simulate`, so both give
    bit-identical trajectories.
realtime
    A dedicated loop thread integrates on the wall clock: sample k is due at
    start + k h (absolute-deadline sleeping on CLOCK_MONOTONIC, timer slack lowered to 1 µs);
    when the loop wakes up late by one or more periods it catches up by integrating the missed
    intervals with the held command and publishes only the newest sample. An interval is
    integrated as soon as the command answering its first sample is held (*on time*), else
    at its deadline under the command held then (*late*), so each sample goes out at its
    deadline with no integration between the wake-up and the publish. The loop thread takes
    the commands itself: they are subscribed by a hidden helper node (``_<name>_commands``)
    whose own executor the loop spins while it waits for the answer. Stamps are
    ROS (system) time on the grid k h (start aligned to a multiple of h), so they fall on the
    trajectory's grid; when the system clock is stepped (NTP, a resumed virtual machine)
    the stamps follow it by whole periods, the integration does not (its time is monotonic).
    The latest command is held; when its stamp is older than ``command_timeout`` the torque
    is zero. Both faults are reported (:class:`tvsmc_ros.core.loop_health.LoopHealth`): an
    *overrun* (a wake-up one or more whole periods late; warning with how late) and a *watchdog
    trip* (the arm integrated under zero torque after a first command; warning when it trips,
    info when a fresh command is applied again); a summary of both is logged when the node
    closes. A trip longer than a few tens of ms lets the simulated arm fall (RELIABILITY.md
    D21). Every ``diagnostics_period`` wall seconds the same figures go out on
    ``/diagnostics`` as a ``diagnostic_msgs/DiagnosticArray`` (level OK / WARN / ERROR of the
    window: :mod:`tvsmc_ros.nodes.loop_diagnostics`), so a realtime bag records them.

With ``wait_for_start`` the plant also waits for a call of its ``~/start`` service
(std_srvs/Trigger) before step 0 (``tvsmc run`` starts it once the recorder is subscribed).
A malformed command (wrong length, NaN/inf, no stamp label) is refused with a throttled warning
and never applied. Parameters are read-only at runtime (structural).
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Sequence

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import Executor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from tvsmc_ros.core.config import ConfigError, finite, one_of, positive, ros_names
from tvsmc_ros.core.disturbance import Disturbance
from tvsmc_ros.core.loop_health import LoopHealth, WatchdogEvent
from tvsmc_ros.core.models import GRAVITY_FORMS, TwoLinkArm
from tvsmc_ros.core.plant import Plant
from tvsmc_ros.core.timebase import follow_clock_step, to_ns
from tvsmc_ros.nodes.common import (
    CLOCK_PUB_QOS,
    LATEST_QOS,
    STREAM_PUB_QOS,
    STREAM_QOS,
    make_executor,
    own_sim_clock,
    set_sim_time,
)
from tvsmc_ros.nodes.loop_diagnostics import encode_diagnostic_array, loop_status
from tvsmc_ros.nodes.messages import CommandCodec, MessageError, StateCodec, clock_bytes
from tvsmc_ros.nodes.params import declare, declare_realtime_priority, declare_time_mode
from tvsmc_ros.nodes.process import EXECUTOR_SHUTDOWN_S, owned_executor, run_node, spin_loop
from tvsmc_ros.nodes.realtime import (
    lower_timer_slack,
    request_realtime_priority,
    shorten_gil_switch_interval,
)

_WARN_PERIOD = 1.0  # throttle period of repeated warnings [s]
_OVERRUN_WARN_PERIOD = 5.0  # throttle period of warnings of overruns shorter than command_timeout


class PlantNode(Node):
    """The plant process: parameters, publishers, lockstep state machine, realtime loop."""

    def __init__(self) -> None:
        super().__init__("plant")
        self._read_parameters()
        self._clock_pub = (
            self.create_publisher(Clock, "/clock", CLOCK_PUB_QOS) if self.lockstep else None
        )
        # The plant is the time source: with use_sim_time its node clock is set from the
        # time it publishes, when it publishes it, instead of from its own /clock through
        # DDS (rclpy's TimeSource subscription). That loopback reader cost every /clock
        # publish a delivery and the plant a callback per step: a median -11 % steps/s on
        # the bare message pattern (bench/bench_lockstep.py floor, 6 interleaved rounds;
        # ARCHITECTURE.md "Time modes").
        self._own_clock = self.lockstep and own_sim_clock(self)
        self._js_pub = self.create_publisher(JointState, "/joint_states", STREAM_PUB_QOS)
        # Realtime: the commands are taken by the loop thread itself, through a hidden helper
        # node whose own executor the loop spins while it waits for the answer
        # (_await_answer). On the node's executor thread they reached the loop one thread
        # wake-up and one GIL hand-off later: 18 interleaved pairs (bench_realtime), periods
        # not on time median 0.51 % against 0.77 % (better in 14), p99 period error about
        # the same (ARCHITECTURE.md "Performance", session 12).
        self._cmd_node: Node | None = None
        self._cmd_executor: Executor | None = None
        if not self.lockstep:
            self._cmd_node = rclpy.create_node(
                f"_{self.get_name()}_commands",
                namespace=self.get_namespace(),
                context=self.context,
            )
            self._cmd_executor = make_executor()
            self._cmd_executor.add_node(self._cmd_node)
        self._cmd_sub = (self._cmd_node or self).create_subscription(
            Float64MultiArray,
            "/effort_controller/commands",
            self._on_command,
            STREAM_QOS if self.lockstep else LATEST_QOS,
            raw=True,
        )
        self._states = StateCodec(self.joint_names)
        self._commands = CommandCodec(self.n_joints)
        self.k = 0
        self.effort = np.zeros(self.n_joints)
        self.started = False
        self.done = False
        self.refused = 0
        self._sent_at = 0.0
        self._started_at = 0.0
        self._lock = threading.Lock()
        self._held: tuple[int, np.ndarray] | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._start_requested = False
        self._published_ns = -1  # realtime: stamp of the newest published sample [ns]
        self.health = LoopHealth(self.period_ns)  # realtime: overruns and watchdog trips
        self._diag_pub = None
        self._diag_at = 0.0
        if not self.lockstep:
            self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            self.create_timer(self.diagnostics_period, self._publish_diagnostics)
        self.create_service(Trigger, "~/start", self._on_start)
        self._warm_up()
        self.get_logger().info(
            f"ready: {self.time_mode}, h={self.period_ns} ns, RK4 {self.plant.step_ns} ns, "
            f"steps={self.n_steps or 'forever'}; waiting for the controller"
        )

    # --- setup -------------------------------------------------------------------------------

    def _read_parameters(self) -> None:
        gravity_form = str(declare(self, "gravity_form", "printed", "eq 74 gravity form"))
        one_of("gravity_form", gravity_form, GRAVITY_FORMS)
        factor = positive(
            "plant_factor",
            declare(self, "plant_factor", 1.2, "true-plant mass/inertia factor (eq 76) [-]"),
        )
        enabled = bool(declare(self, "disturbance.enabled", True, "eq 77 disturbance on/off"))
        scale = float(declare(self, "disturbance.scale", 1.0, "eq 77 disturbance factor [-]"))
        step = positive("integration_step", declare(self, "integration_step", 1e-4, "RK4 step [s]"))
        period = positive(
            "control_period", declare(self, "control_period", 1e-3, "control period h [s]")
        )
        limit = float(declare(self, "effort_limit", 50.0, "actuator clip [N m] (inf: none)"))
        self.joint_names = [
            str(v)
            for v in declare(self, "joint_names", ["joint1", "joint2"], "joint names, in order")
        ]
        q0 = declare(self, "initial_q", [1.0, 1.5], "initial joint positions [rad]")
        dq0 = declare(self, "initial_dq", [0.0, -2.0], "initial joint velocities [rad/s]")
        self.time_mode = declare_time_mode(self)
        duration = finite("duration", declare(self, "duration", 0.0, "run length [s] (0: forever)"))
        if duration < 0:
            raise ConfigError("duration", duration, "must be >= 0 (0: forever)")
        self.exit_on_done = bool(
            declare(self, "exit_on_done", True, "exit 0 when duration has elapsed")
        )
        self.command_timeout = positive(
            "command_timeout",
            declare(
                self, "command_timeout", 0.05, "realtime: zero torque after this command age [s]"
            ),
        )
        self.wait_for_start = bool(
            declare(
                self, "wait_for_start", False, "start only after a ~/start (std_srvs/Trigger) call"
            )
        )
        self.realtime_priority = declare_realtime_priority(self)
        self.diagnostics_period = positive(
            "diagnostics_period",
            declare(
                self,
                "diagnostics_period",
                1.0,
                "realtime: loop health on /diagnostics every this many wall seconds [s]",
            ),
        )
        self.resend_timeout = positive(
            "resend_timeout",
            declare(
                self, "resend_timeout", 0.5, "lockstep: re-send an unanswered sample after [wall s]"
            ),
        )
        clock_period = positive(
            "clock_period",
            declare(
                self,
                "clock_period",
                period,
                "lockstep: /clock every this many simulated seconds (a multiple of h) [s]",
            ),
        )
        self.period_ns = to_ns(period)
        clock_ns = to_ns(clock_period)
        self.clock_every = clock_ns // self.period_ns
        if self.clock_every < 1 or self.clock_every * self.period_ns != clock_ns:
            raise ConfigError("clock_period", clock_period, "must be a multiple of control_period")
        step_ns = to_ns(step)
        if self.period_ns % step_ns != 0:
            raise ConfigError("integration_step", step, "must divide control_period")
        self.plant = Plant(
            TwoLinkArm.true_plant(gravity_form, factor),
            Disturbance(enabled=enabled, scale=scale),
            step_ns=step_ns,
            effort_limit=limit,
            q0=q0,
            dq0=dq0,
        )
        self.n_joints = self.plant.model.n_joints
        if len(self.joint_names) != self.n_joints:
            raise ConfigError("joint_names", self.joint_names, f"must name {self.n_joints} joints")
        ros_names("joint_names", self.joint_names)
        self.n_steps = int(round(duration / period)) if duration > 0 else 0

    def _warm_up(self) -> None:
        """Compile (or load from cache) the RK4 kernel before declaring readiness."""
        probe = Plant(
            self.plant.model,
            self.plant.disturbance,
            step_ns=self.plant.step_ns,
            effort_limit=self.plant.effort_limit,
            q0=self.plant.q.tolist(),
            dq0=self.plant.dq.tolist(),
        )
        probe.advance(0, self.period_ns, np.zeros(self.n_joints))

    @property
    def lockstep(self) -> bool:
        """True in lockstep time mode."""
        return self.time_mode == "lockstep"

    def controller_matched(self) -> bool:
        """The controller subscribes our states and publishes commands to us."""
        return self._js_pub.get_subscription_count() > 0 and self._cmd_sub.get_publisher_count() > 0

    # --- publishing --------------------------------------------------------------------------

    def _publish_sample(self, t_ns: int, final: bool = False) -> None:
        # The state first: it is what the controller waits for; /clock (every
        # ``clock_every`` steps) goes out while the controller computes.
        self._js_pub.publish(self._states.encode(t_ns, self.plant.q, self.plant.dq, self.effort))
        self._sent_at = time.monotonic()
        if self._clock_pub is not None and (
            final or (t_ns // self.period_ns) % self.clock_every == 0
        ):
            self._clock_pub.publish(clock_bytes(t_ns))
            if self._own_clock:
                set_sim_time(self, t_ns)  # what /clock has just said

    # --- lockstep ----------------------------------------------------------------------------

    def poll(self) -> None:
        """Wall-clock work after each spin: start when matched, re-send unanswered samples."""
        if self.done:
            return
        if not self.started:
            if self.controller_matched() and (self._start_requested or not self.wait_for_start):
                self.started = True
                self._started_at = time.monotonic()
                if self.lockstep:
                    self.get_logger().info("controller matched: step 0")
                    self._publish_sample(0)
                else:
                    self._start_realtime()
            return
        if self.lockstep and time.monotonic() - self._sent_at > self.resend_timeout:
            self.get_logger().warning(
                f"no command for t={self.k * self.period_ns} ns after "
                f"{self.resend_timeout} s: re-sending",
                throttle_duration_sec=_WARN_PERIOD,
            )
            self._publish_sample(self.k * self.period_ns)

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """``~/start``: begin step 0 as soon as the controller is matched (``wait_for_start``)."""
        if self.done:
            response.success, response.message = False, "the run has already finished"
        else:
            self._start_requested = True
            response.success = True
            response.message = (
                "already running" if self.started else "starting once the controller is matched"
            )
        return response

    def _refuse(self, reason: str) -> None:
        self.refused += 1
        self.get_logger().warning(
            f"command refused ({self.refused} so far): {reason}", throttle_duration_sec=_WARN_PERIOD
        )

    def _on_command(self, data: bytes) -> None:
        try:
            t_ns, tau = self._commands.decode(data)
        except MessageError as exc:
            self._refuse(str(exc))
            return
        if not self.lockstep:
            if t_ns > self._published_ns:
                self._refuse(
                    f"stamp {t_ns} ns answers no published sample (latest {self._published_ns} ns)"
                )
                return
            with self._lock:
                if self._held is None or t_ns >= self._held[0]:
                    self._held = (t_ns, tau)
            return
        t_k = self.k * self.period_ns
        if not self.started or self.done or t_ns != t_k:
            return  # an answer to another sample (e.g. a duplicate): never applied
        self.effort = self.plant.advance(t_k, self.period_ns, tau)
        self.k += 1
        if self.n_steps and self.k >= self.n_steps:
            self._publish_sample(self.k * self.period_ns, final=True)
            self._finish()
            return
        self._publish_sample(self.k * self.period_ns)

    def _finish(self) -> None:
        self.done = True
        wall = time.monotonic() - self._started_at
        self.get_logger().info(
            f"done after {self.k} steps (t={self.k * self.period_ns / 1e9:g} s) in {wall:.3f} "
            f"wall s ({self.k / wall:.1f} steps/s), q={self.plant.q.tolist()}, "
            f"{self.refused} commands refused"
            + ("" if self.lockstep else f"; realtime: {self.health.summary()}")
        )

    # --- realtime ----------------------------------------------------------------------------

    def _start_realtime(self) -> None:
        self._diag_at = time.monotonic()  # the first /diagnostics window starts here
        shorten_gil_switch_interval()  # the loop thread gets the GIL from the executor fast
        # Every thread (executor, middleware) before the loop thread starts: it inherits it.
        request_realtime_priority(self.realtime_priority, self.get_logger())
        self._thread = threading.Thread(target=self._realtime_loop, name="plant_rt", daemon=True)
        self._thread.start()

    def _torque_for(self, t_ns: int) -> np.ndarray:
        """The held command for the interval from ``t_ns`` [ns], or zeros when none is fresher
        than ``command_timeout``; the watchdog's changes are logged."""
        with self._lock:
            held = self._held
        fresh = held is not None and (t_ns - held[0]) <= self.command_timeout * 1e9
        event = self.health.on_interval(t_ns, fresh, None if held is None else held[0])
        if event is WatchdogEvent.TRIPPED:
            age = "none held" if held is None else f"newest {(t_ns - held[0]) / 1e6:.1f} ms old"
            self.get_logger().warning(
                f"watchdog: no command fresher than command_timeout "
                f"({self.command_timeout * 1e3:g} ms) at t={t_ns} ns ({age}): zero torque "
                f"(trip {self.health.trips})",
                throttle_duration_sec=_WARN_PERIOD,
            )
        elif event is WatchdogEvent.RESTORED:
            self.get_logger().info(
                f"watchdog: fresh command at t={t_ns} ns: torque applied again",
                throttle_duration_sec=_WARN_PERIOD,
            )
        if held is None or not fresh:
            return np.zeros(self.n_joints)
        return held[1]

    def _await_answer(self, t_ns: int, due_ns: int) -> bool:
        """Wait until the held command answers the sample stamped ``t_ns`` [ns] (True) or the
        monotonic deadline ``due_ns`` [ns] passes (False). The commands are taken here, in the
        loop thread (the helper node's executor); the held stamp, not the arrival, decides (a
        command may answer an older sample)."""
        executor = self._cmd_executor
        assert executor is not None  # realtime only
        while True:
            with self._lock:
                if self._held is not None and self._held[0] == t_ns:
                    return True
            timeout = (due_ns - time.monotonic_ns()) / 1e9
            if timeout <= 0:
                return False
            executor.spin_once(timeout_sec=timeout)

    def _integrate(self, t_ns: int, k: int) -> None:
        """Integrate interval k (from the sample stamped ``t_ns`` [ns]) under the held
        command, or zero torque when it is not fresh (:meth:`_torque_for`)."""
        h = self.period_ns
        self.effort = self.plant.advance(k * h, h, self._torque_for(t_ns))

    def _realtime_loop(self) -> None:
        """Integrate on absolute deadlines start + k h; catch up when late (see module doc).

        The interval [t_k, t_k + h] is integrated as soon as the answer to sample k is held,
        while the loop waits for t_k + h, so that sample k + 1 goes out at its deadline with
        no integration between the wake-up and the publish: the controller gets it one RK4
        step sooner, and has that much more of the period to answer on time. With no answer
        by the deadline, the interval is integrated at the deadline under the command held
        then (late, or zero torque), as before."""
        lower_timer_slack()
        h = self.period_ns
        # The node clock is the system clock here (declare_time_mode refuses sim time in
        # realtime): read it directly, 3 µs cheaper per read than rclpy's Clock.now().
        sys_now = time.time_ns()
        epoch = -(-sys_now // h) * h + h  # next grid point after one period
        mono0 = time.monotonic_ns() + (epoch - sys_now)
        k = 0
        try:
            delay = mono0 - time.monotonic_ns()
            if delay > 0:
                time.sleep(delay / 1e9)  # sample 0 is published at its own time
            while not self._stop.is_set() and rclpy.ok():
                self._publish_realtime(epoch + k * h)
                due = mono0 + (k + 1) * h
                integrated = k  # intervals [0, integrated) are integrated
                if self._await_answer(epoch + k * h, due):
                    self._integrate(epoch + k * h, k)  # on time: ahead of the deadline
                    integrated = k + 1
                delay = due - time.monotonic_ns()
                if delay > 0:
                    time.sleep(delay / 1e9)
                epoch = self._follow_clock_step(epoch, mono0)
                late = time.monotonic_ns() - due
                k_now = k + 1 + max(0, late) // h
                if self.health.on_wake(late):
                    self._report_overrun(late, k_now - k - 1)
                if self.n_steps:
                    k_now = min(k_now, self.n_steps)
                for j in range(integrated, k_now):
                    self._integrate(epoch + j * h, j)
                k = k_now
                self.k = k
                if self.n_steps and k >= self.n_steps:
                    self._publish_realtime(epoch + k * h)
                    self._finish()
                    return
        except Exception as exc:  # noqa: BLE001 - a dead loop must be reported, not silent
            self.get_logger().error(f"realtime loop stopped: {exc}")
            self.done = True

    def _publish_diagnostics(self) -> None:
        """One /diagnostics report of the loop's health since the previous one (realtime)."""
        if self._diag_pub is None or not self.started:
            return
        now = time.monotonic()
        window = now - self._diag_at
        self._diag_at = now
        status = loop_status(self.health, window)
        self._diag_pub.publish(encode_diagnostic_array(time.time_ns(), [status]))

    def _report_overrun(self, late_ns: int, missed: int) -> None:
        """Warn of an overrun: always when it outlasted ``command_timeout`` (the arm ran under
        zero torque for part of it: rare, and what a reader of the log must find), else at most
        once every 5 s (a loaded host overruns by a period or two often: the line's counts say
        how often)."""
        message = (
            f"overrun: the loop woke {late_ns / 1e6:.1f} ms late; {missed} periods integrated "
            f"unpublished ({self.health.summary()})"
        )
        if late_ns > self.command_timeout * 1e9:
            self.get_logger().warning(message)
        else:
            self.get_logger().warning(message, throttle_duration_sec=_OVERRUN_WARN_PERIOD)

    def _follow_clock_step(self, epoch: int, mono0: int) -> int:
        """The stamp epoch, moved by whole periods when the system clock was stepped.

        Deadlines are monotonic; stamps are system time. A step of the system clock (NTP, a
        resumed virtual machine) would otherwise leave every stamp that far behind or ahead
        of the other nodes' clocks: all states stale to the controller, for good
        (:func:`tvsmc_ros.core.timebase.follow_clock_step`). A step is no passage of time,
        so the held command's stamp and the newest published stamp move with the epoch: the
        command keeps its age (``command_timeout`` judges it as before the step) and a new
        answer replaces it. Answers to old-epoch stamps still in flight lose against them:
        older than the held command after a forward step, answering no published sample
        after a backward one. (Until session 13 the held command was dropped: zero torque
        until the controller answered a new stamp, which under a step seen by the nodes at
        different times lasted as long as they disagreed; RELIABILITY.md D16.)
        """
        before = time.monotonic_ns()
        ros_now = time.time_ns()  # the node clock (see _realtime_loop), between the two reads
        after = time.monotonic_ns()
        moved = follow_clock_step(epoch, mono0, self.period_ns, before, ros_now, after)
        if moved != epoch:
            delta = moved - epoch
            with self._lock:
                if self._held is not None:
                    self._held = (self._held[0] + delta, self._held[1])
            self._published_ns += delta  # read by _on_command, in this same loop thread
            self.get_logger().warning(
                f"the system clock moved {(moved - epoch) / 1e6:+.1f} ms against the monotonic "
                "clock: state stamps follow it",
                throttle_duration_sec=_WARN_PERIOD,
            )
        return moved

    def _publish_realtime(self, t_ns: int) -> None:
        self._published_ns = t_ns
        self._js_pub.publish(self._states.encode(t_ns, self.plant.q, self.plant.dq, self.effort))

    def close(self) -> None:
        """Stop the realtime loop thread (if any), then the commands' helper node (its
        executor first, RELIABILITY.md D22); called by ``run_node`` before destroy."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            if not self.done:
                self.get_logger().info(f"realtime: {self.health.summary()}")
        if self._thread is not None and self._thread.is_alive():
            return  # still spinning the helper's executor: both are left to the process exit
        if self._cmd_executor is not None:
            self._cmd_executor.shutdown(timeout_sec=EXECUTOR_SHUTDOWN_S)
            self._cmd_executor = None
        if self._cmd_node is not None:
            self._cmd_node.destroy_node()
            self._cmd_node = None


def _spin(plant: PlantNode) -> None:
    """Run until the last step (``exit_on_done``) or a stop signal; after the last step, spin
    0.5 s more so that the reliable writers deliver the final samples."""
    with owned_executor(make_executor()) as executor:
        spin_loop(
            plant,
            executor,
            poll=plant.poll,
            done=lambda: plant.done and plant.exit_on_done,
            timeout=0.005,
        )
        if plant.done:
            linger = time.monotonic() + 0.5
            spin_loop(plant, executor, done=lambda: time.monotonic() > linger)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``plant`` executable (exit codes: :mod:`..process`)."""
    return run_node("plant", PlantNode, args, spin=_spin)


if __name__ == "__main__":
    sys.exit(main())

"""``tvsmc run``: the whole experiment in one command.

Starts recorder, trajectory, controller and plant as separate processes (lockstep by default),
waits until the recorder has subscribed to every topic of the experiment, releases the plant,
shows progress, stops everything cleanly when the plant is done, then analyses the bag, prints
the summary table and writes the plots. Output folder layout::

    <out>/params.yaml      the parameters every node was started with
    <out>/bag/             the rosbag2 MCAP bag (metadata.yaml + bag_0.mcap)
    <out>/logs/<node>.log  each node's output
    <out>/report.json      the metrics (``tvsmc analyze --json`` of the bag)
    <out>/plots/*.png      the figures

Exit codes: 0 success (also after Ctrl-C when every child stopped cleanly), 1 a node failed or
the run did not finish, 2 bad options.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers import CONTROLLERS
from tvsmc_ros.domain import localhost_env

#: Topics of the experiment (what the recorder must be subscribed to before the plant starts);
#: /clock exists in lockstep only.
EXPERIMENT_TOPICS = (
    "/clock",
    "/joint_states",
    "/reference",
    "/effort_controller/commands",
    "/tvsmc/diagnostics",
    "/diagnostics",  # realtime: the plant's loop health (diagnostic_msgs/DiagnosticArray)
)


def experiment_topics(realtime: bool) -> tuple[str, ...]:
    """The topics recorded in this time mode."""
    absent = "/clock" if realtime else "/diagnostics"  # lockstep: no overruns to report
    return tuple(t for t in EXPERIMENT_TOPICS if t != absent)


START_ORDER = ("recorder", "trajectory", "controller", "plant")


START_RESEND_S = 1.0
"""[wall s] ``tvsmc run`` sends ``/plant/start`` again after this long without an answer."""


class RunError(RuntimeError):
    """The experiment failed (a node died, timed out, or its output is unusable)."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tvsmc run",
        description="Run plant, trajectory, controller and recorder, then analyse the bag.",
    )
    p.add_argument("--controller", default="rtvsmc", help=f"mode: {', '.join(CONTROLLERS)}")
    p.add_argument("--tf", type=float, default=None, help="prescribed convergence time [s]")
    p.add_argument("--duration", type=float, default=10.0, help="simulated run length [s]")
    p.add_argument("--realtime", action="store_true", help="realtime mode (wall clock)")
    p.add_argument("--gravity-form", choices=("printed", "physical"), default=None)
    p.add_argument("--out", type=Path, default=None, help="output folder (default runs/<time>)")
    p.add_argument("--params", type=Path, default=None, help="base parameters file")
    p.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="NODE.PARAM=VALUE",
        help="override one parameter (YAML value), e.g. controller.K=[150.0]; repeatable",
    )
    p.add_argument("--timeout", type=float, default=None, help="wall-clock limit [s]")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    return p


def _parse_sets(items: Sequence[str]) -> dict[str, dict[str, Any]]:
    import yaml

    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        node, dot, param = key.partition(".")
        if not sep or not dot or node not in START_ORDER or not param:
            raise ConfigError(
                "--set",
                item,
                "must look like NODE.PARAM=VALUE with NODE one of " + ", ".join(START_ORDER),
            )
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            raise ConfigError("--set", item, f"value is not YAML: {exc}") from None
        section = out.setdefault(node, {})
        parts = param.split(".")
        for part in parts[:-1]:
            section = section.setdefault(part, {})
        section[parts[-1]] = value
    return out


def _overrides(args: argparse.Namespace, bag_dir: Path) -> dict[str, dict[str, Any]]:
    """Per-node parameter overrides for this run (validated where the core can validate)."""
    from tvsmc_ros.core.controllers.tvsmc import TVSMCConfig
    from tvsmc_ros.nodes.params import RECORDER_REALTIME_PRIORITY

    if args.controller not in CONTROLLERS:
        raise ConfigError(
            "--controller", args.controller, f"must be one of {', '.join(CONTROLLERS)}"
        )
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise ConfigError("--duration", args.duration, "must be a finite value > 0")
    if args.tf is not None:
        TVSMCConfig(tf=args.tf)  # raises ConfigError with the rule
    mode = "realtime" if args.realtime else "lockstep"
    sim = not args.realtime
    common = {"time_mode": mode, "use_sim_time": sim}
    ov: dict[str, dict[str, Any]] = {
        "plant": {
            **common,
            "duration": float(args.duration),
            "exit_on_done": True,
            "wait_for_start": True,
        },
        "trajectory": dict(common),
        "controller": {**common, "mode": args.controller},
        "recorder": {
            "use_sim_time": sim,
            "output": str(bag_dir),
            "topics": list(EXPERIMENT_TOPICS),
            # realtime: below the control loop, above the rest (its log times stay close)
            "realtime_priority": RECORDER_REALTIME_PRIORITY if args.realtime else 0,
        },
    }
    if args.tf is not None:
        ov["controller"]["tf"] = float(args.tf)
    if args.gravity_form is not None:
        ov["plant"]["gravity_form"] = args.gravity_form
        ov["controller"]["gravity_form"] = args.gravity_form
    for node, params in _parse_sets(args.sets).items():
        ov.setdefault(node, {}).update(params)
    return ov


def request_start(
    client: Any,
    request: Callable[[], Any],
    spin: Callable[[float], None],
    timeout: float,
    resend: float = START_RESEND_S,
) -> None:
    """Call the plant's ``/plant/start`` (std_srvs/Trigger ``client``) [timeouts in wall s].

    The request (a new one from ``request()``) is sent again every ``resend`` s until one is
    answered (D25: a new client's first answer can be lost; the call is idempotent), while
    ``spin(seconds)`` runs the client's executor. A later request answered "already finished"
    means an earlier one, whose answer was lost, started the run. Raises :class:`RunError`
    when the service does not appear, refuses, or nothing answers within ``timeout``.
    """
    if not client.wait_for_service(timeout_sec=timeout):
        raise RunError("the plant's /plant/start service did not appear")
    deadline = time.monotonic() + timeout
    futures: list[Any] = []
    next_send = time.monotonic()
    while time.monotonic() < deadline:
        if time.monotonic() >= next_send:
            futures.append(client.call_async(request()))
            next_send = time.monotonic() + resend
        spin(0.05)
        for k, future in enumerate(futures):
            result = future.result() if future.done() else None
            if result is None:
                continue
            if result.success or (k > 0 and "already finished" in result.message):
                return
            raise RunError(f"the plant refused to start: {result.message}")
    raise RunError(
        f"the plant did not answer /plant/start in {timeout:g} s ({len(futures)} requests)"
    )


class _Monitor:
    """A small rclpy node in this process: graph checks, the plant's start service, progress."""

    def __init__(self, realtime: bool) -> None:
        import rclpy
        from rclpy.qos import qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        self._rclpy = rclpy
        self.topics = experiment_topics(realtime)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=["--ros-args", "--disable-rosout-logs"])
        self.node = rclpy.create_node(
            "tvsmc_run_monitor",
            context=self.context,
            enable_rosout=False,
            start_parameter_services=False,
        )
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time = 0.0
        self._first_stamp: float | None = None
        if realtime:
            self.node.create_subscription(
                JointState, "/joint_states", self._on_state, qos_profile_sensor_data
            )
        else:
            self.node.create_subscription(Clock, "/clock", self._on_clock, qos_profile_sensor_data)
        self._start = self.node.create_client(Trigger, "/plant/start")
        self._trigger = Trigger

    def _on_clock(self, msg: Any) -> None:
        self.sim_time = msg.clock.sec + msg.clock.nanosec * 1e-9

    def _on_state(self, msg: Any) -> None:
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if self._first_stamp is None:
            self._first_stamp = t
        self.sim_time = t - self._first_stamp

    def spin(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def recorder_ready(self) -> bool:
        """True when node 'recorder' subscribes every experiment topic."""
        for topic in self.topics:
            infos = self.node.get_subscriptions_info_by_topic(topic)
            if not any(i.node_name == "recorder" for i in infos):
                return False
        return True

    def start_plant(self, timeout: float, resend: float = START_RESEND_S) -> None:
        """Call ``/plant/start`` (:func:`request_start`) [timeouts in wall s]."""
        request_start(self._start, self._trigger.Request, self.spin, timeout, resend)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def _tail(graph: Any, name: str, lines: int = 15) -> str:
    text = graph.log(name).strip().splitlines()
    return "\n".join("    " + ln for ln in text[-lines:])


def _run_graph(
    args: argparse.Namespace,
    out: Path,
    params_file: Path,
    env: dict[str, str],
    interrupted: list[bool],
) -> None:
    """Start, release, watch and stop the node processes; raises RunError on failure."""
    from tvsmc_ros.graph import Graph

    progress = None
    if not args.quiet:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.completed:.2f}/{task.total:.2f} s"),
            TimeElapsedColumn(),
            transient=False,
        )
    graph = Graph(params_file, env=env, nodes=START_ORDER, log_dir=out / "logs", isolate=True)
    monitor = _Monitor(args.realtime)
    timeout = args.timeout or (60.0 + args.duration * (3.0 if args.realtime else 10.0))
    failure: str | None = None
    try:
        graph.start()
        if not _wait_for_recorder(graph, monitor, interrupted):
            return
        monitor.spin(0.3)  # let the endpoints match both ways before the first sample
        monitor.start_plant(timeout=30.0)
        t_end = time.monotonic() + timeout
        task = None
        if progress is not None:
            progress.start()
            mode = "realtime" if args.realtime else "lockstep"
            task = progress.add_task(f"{args.controller} ({mode})", total=args.duration)
        while True:
            monitor.spin(0.1)
            if progress is not None and task is not None:
                progress.update(task, completed=min(monitor.sim_time, args.duration))
            if interrupted[0]:
                break
            plant_code = graph.procs["plant"].poll()
            if plant_code is not None:
                if plant_code != 0:
                    raise RunError(
                        f"plant exited with code {plant_code}:\n" + _tail(graph, "plant")
                    )
                break
            _check_alive(graph, expect_running=("recorder", "trajectory", "controller"))
            if time.monotonic() > t_end:
                raise RunError(f"the run did not finish within {timeout:.0f} s (wall)")
        if progress is not None and task is not None and not interrupted[0]:
            progress.update(task, completed=args.duration)
        monitor.spin(0.5)  # in-flight messages reach the recorder
    except RunError as exc:
        failure = str(exc)
    finally:
        if progress is not None:
            progress.stop()
        monitor.close()
        codes = graph.stop(grace=15.0)
    bad = {n: c for n, c in codes.items() if c not in (0, None)}
    for warning in _teardown_warnings(graph, codes):
        print(warning, file=sys.stderr)
    if failure is not None:
        raise RunError(failure)
    if bad:
        details = "\n".join(_stop_failure(graph, n, c) for n, c in bad.items())
        raise RunError(f"nodes did not stop cleanly:\n{details}")


def _teardown_warnings(graph: Any, codes: Mapping[str, int | None]) -> list[str]:
    """A warning per node that exited 0 but whose log holds the stack dump of a slow middleware
    teardown (:func:`tvsmc_ros.nodes.process.bound_middleware_teardown`)."""
    from tvsmc_ros.nodes.process import TEARDOWN_DUMP_S

    return [
        f"tvsmc run: warning: {name}: the middleware's teardown took more than "
        f"{TEARDOWN_DUMP_S:g} s after the node's work was done (a hang is ended at the "
        "stop deadline with the run's exit code: RELIABILITY.md D22); its stacks are "
        f"in {graph.log_dir / f'{name}.log'}"
        for name, code in codes.items()
        if code == 0 and _dumped_stacks(graph.log(name))
    ]


def _dumped_stacks(log: str) -> bool:
    """Whether a node's log holds faulthandler's timed stack dump ("Timeout (0:00:03)!"), which
    :mod:`tvsmc_ros.nodes.process` arms at a stop signal (deadline) and after close()."""
    return "Timeout (" in log


def _wait_for_recorder(graph: Any, monitor: _Monitor, interrupted: list[bool]) -> bool:
    """Wait (60 s in all) until the recorder has subscribed to every topic, then until it has
    received the latched /reference (transient_local: its first window arrives as soon as that
    subscription is matched; a recorder still discovering would miss the first windows,
    RELIABILITY.md D13). False when interrupted; RunError when a node died or time ran out."""
    deadline = time.monotonic() + 60.0
    steps = (
        (monitor.recorder_ready, "did not subscribe to every topic"),
        (
            lambda: (
                "/reference" not in monitor.topics
                or "first message on /reference\n" in graph.log("recorder")
            ),
            "received no /reference",
        ),
    )
    for ready, failure in steps:
        while not ready():
            _check_alive(graph, expect_running=START_ORDER)
            if interrupted[0]:
                return False
            if time.monotonic() > deadline:
                raise RunError(f"the recorder {failure} within 60 s:\n" + _tail(graph, "recorder"))
            monitor.spin(0.05)
    return True


def _stop_failure(graph: Any, name: str, code: int) -> str:
    """One node's line of the "did not stop cleanly" message, naming a missed stop deadline."""
    from tvsmc_ros.nodes.process import STOP_DEADLINE_S

    log = graph.log(name)
    if code == 1 and _dumped_stacks(log):
        path = graph.log_dir / f"{name}.log"
        return (
            f"  {name}: did not finish its teardown within {STOP_DEADLINE_S:g} s of the stop "
            f"signal; the stack of every thread is in {path}\n{_tail(graph, name, 40)}"
        )
    return f"  {name}: exit {code}\n{_tail(graph, name)}"


def _check_alive(graph: Any, expect_running: Sequence[str]) -> None:
    for name in expect_running:
        code = graph.procs[name].poll()
        if code is not None:
            raise RunError(f"{name} exited early with code {code}:\n" + _tail(graph, name))


def _analyse(args: argparse.Namespace, out: Path) -> int:
    from tvsmc_ros.analysis.report import analyze_bag, render_table, reports_to_json

    report = analyze_bag(out / "bag", label=args.controller)
    render_table([report])
    (out / "report.json").write_text(json.dumps(reports_to_json([report]), indent=2) + "\n")
    if not args.no_plots:
        from tvsmc_ros.analysis.plots import write_plots

        files = write_plots([report], out / "plots")
        print(f"plots: {len(files)} files in {out / 'plots'}")
    print(f"bag: {out / 'bag'}\nreport: {out / 'report.json'}")
    return 0


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        if all(isinstance(v, str) for v in value) and value:
            return "string list"
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return "number list"
        return "list"
    if isinstance(value, dict):
        return "mapping"
    return type(value).__name__


def _check_types(params_file: Path, reference: Path) -> None:
    """Refuse (ConfigError) a parameter whose YAML type differs from the shipped default's.

    The nodes would refuse it too, but only after starting; this says it in one line first.
    """
    from tvsmc_ros.graph import load_params

    ref, got = load_params(reference), load_params(params_file)

    def walk(r: Any, g: Any, where: str) -> None:
        if isinstance(r, dict):
            if not isinstance(g, dict):
                raise ConfigError(where, g, "must be a mapping of parameters")
            for key, value in g.items():
                if key in r:
                    walk(r[key], value, f"{where}.{key}" if where else str(key))
            return
        kr, kg = _kind(r), _kind(g)
        if kr != kg and not (kr == "number list" and kg == "list" and not g):
            raise ConfigError(where, g, f"must be a {kr} (like the default {r!r})")

    walk(ref, got, "")


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    out: Path = args.out or Path("runs") / time.strftime(f"%Y%m%d-%H%M%S_{args.controller}")
    if out.exists() and any(out.iterdir()):
        print(f"tvsmc run: {out} exists and is not empty; choose another --out", file=sys.stderr)
        return 2
    from tvsmc_ros.graph import DEFAULT_PARAMS, write_params

    try:
        overrides = _overrides(args, out / "bag")
    except ConfigError as exc:
        print(f"tvsmc run: {_one_line(exc)}", file=sys.stderr)
        return 2
    base = args.params or DEFAULT_PARAMS
    try:
        out.mkdir(parents=True, exist_ok=True)
        params = write_params(out / "params.yaml.tmp", overrides, base=base)
        _check_types(params, DEFAULT_PARAMS)
        params_file = params.rename(out / "params.yaml")
    except Exception as exc:  # noqa: BLE001 - YAML, type or I/O errors: one line, exit 2
        (out / "params.yaml.tmp").unlink(missing_ok=True)
        print(f"tvsmc run: bad params file {base}: {_one_line(exc)}", file=sys.stderr)
        return 2
    env = dict(os.environ)
    domain = localhost_env(env)
    # this process's own monitor node must join the same domain as the children
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        os.environ[key] = env[key]
    print(
        f"tvsmc run: {args.controller}, {args.duration:g} s "
        f"{'realtime' if args.realtime else 'lockstep'}, ROS_DOMAIN_ID={domain}, "
        f"discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}, output {out}"
    )
    interrupted = [False]

    def on_signal(signum: int, frame: FrameType | None) -> None:
        interrupted[0] = True

    old_int = signal.signal(signal.SIGINT, on_signal)
    old_term = signal.signal(signal.SIGTERM, on_signal)
    try:
        _run_graph(args, out, params_file, env, interrupted)
    except RunError as exc:
        print(f"tvsmc run: FAILED: {exc}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)
    if interrupted[0]:
        print("tvsmc run: interrupted; every node stopped cleanly, the bag is complete")
    try:
        return _analyse(args, out)
    except Exception as exc:  # noqa: BLE001 - one line for the user, whatever the analysis raised
        print(f"tvsmc run: analysis failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 0 if interrupted[0] else 1

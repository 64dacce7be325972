"""``tvsmc sim``: offline closed-loop simulation of a named scenario (no ROS).

Runs the core's :func:`~tvsmc_ros.core.simulation.simulate` (the same discrete-time loop the
ROS graph runs in lockstep) and prints the metrics of
:func:`~tvsmc_ros.core.metrics.compute_metrics` as a table (``--json``: machine-readable;
``--csv FILE``: the time series). Every core option is settable; a refused value prints the
one-line :class:`~tvsmc_ros.core.config.ConfigError` message and exits with status 2.

Scenarios
---------
``paper`` (default): section 3 of the paper: +20 % plant, eq 77 disturbance, eq 75 reference,
printed gravity form, q(0) = [1, 1.5], q̇(0) = [0, -2], plant actuator clip 50 N m.
``ideal``: the Theorem 1 check: plant = model, no disturbance, no actuator clip, and the
controller defaults ``saturation=none``, ``d_bounds=0 0 0`` (each can still be overridden).

Exit status: 0 success; 2 a bad option value (argparse or ConfigError/MetricsError, one line on
stderr, no traceback); 1 a run that diverged (non-finite state or torque) or a file that cannot
be written.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Sequence
from typing import Any, NoReturn

import numpy as np

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers import build_controller
from tvsmc_ros.core.controllers.tvsmc import INVERSE_NORMS, TVSMCConfig
from tvsmc_ros.core.json_numbers import json_safe
from tvsmc_ros.core.metrics import Metrics, MetricsError, compute_metrics
from tvsmc_ros.core.models import GRAVITY_FORMS
from tvsmc_ros.core.saturation import SATURATION_FORMS
from tvsmc_ros.core.simulation import (
    ROW_FIELDS,
    Scenario,
    SimResult,
    ideal_scenario,
    paper_scenario,
    simulate,
)
from tvsmc_ros.core.switching import SWITCHING_FUNCTIONS

PROG = "tvsmc sim"
SCENARIOS = ("paper", "ideal")
#: The paper's laws (the comparison controllers have other options and are not exposed here).
MODES = ("rtvsmc", "atvsmc")

#: CLI option -> TVSMCConfig field (controller options).
CONTROLLER_OPTIONS = {
    "tf": "tf",
    "n": "n",
    "p": "p",
    "delta": "delta",
    "K": "K",
    "eta": "eta",
    "d_bounds": "d_bounds",
    "lambda_gains": "lambda_gains",
    "d_hat_init": "d_hat_init",
    "d_hat_max": "d_hat_max",
    "adapt_dt_max": "adapt_dt_max",
    "switching": "switching",
    "epsilon": "epsilon",
    "rho": "rho",
    "saturation": "saturation",
    "tau_max": "tau_max",
    "inverse_norm": "inverse_norm",
}
#: CLI option -> Scenario field.
SCENARIO_OPTIONS = {
    "gravity_form": "gravity_form",
    "plant_factor": "plant_factor",
    "disturbance_scale": "disturbance_scale",
    "duration": "duration",
    "control_period": "control_period",
    "plant_step": "plant_step",
    "q0": "q0",
    "dq0": "dq0",
    "effort_limit": "effort_limit",
}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (status 2) instead of usage + message."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{PROG}: error: {message} (see {PROG} --help)\n")


def _number(text: str) -> float:
    """A float option value; 'nan'/'inf' pass through so the ConfigError names the field."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    """The ``tvsmc sim`` argument parser (defaults None = the scenario's/controller's own)."""
    d = TVSMCConfig()
    p = _Parser(
        prog=PROG,
        description="Offline closed-loop simulation of the TVSMC controllers (no ROS). "
        "Unset options keep the paper's values (or the ideal scenario's).",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        choices=SCENARIOS,
        help="named scenario (default: paper); also --scenario NAME",
    )
    p.add_argument(
        "--scenario",
        dest="scenario_flag",
        choices=SCENARIOS,
        metavar="NAME",
        help=f"named scenario: {', '.join(SCENARIOS)}",
    )
    p.add_argument(
        "--controller",
        default="rtvsmc",
        choices=MODES,
        help="control law (default: rtvsmc); the options below are TVSMCConfig's",
    )
    g = p.add_argument_group("controller options (TVSMCConfig)")
    g.add_argument("--tf", type=_number, help=f"prescribed convergence time [s] ({d.tf:g})")
    g.add_argument("--n", type=_number, help=f"surface exponent n > 1 ({d.n:g})")
    g.add_argument("--p", type=_number, help=f"forcing exponent p > n - 1, >= 1 ({d.p:g})")
    g.add_argument(
        "--delta", type=_number, help=f"regularisation δ of T = max(tf - t, δ) [s] ({d.delta:g})"
    )
    g.add_argument(
        "--K",
        type=_number,
        nargs="+",
        metavar="K",
        help="diagonal gain, one value or one per joint [1/s] (120)",
    )
    g.add_argument("--eta", type=_number, help=f"switching margin η [rad/s^2] ({d.eta:g})")
    g.add_argument(
        "--d-bounds",
        type=_number,
        nargs="+",
        metavar="D",
        help="RTVSMC bounds d0 d1 d2 (9.5 2.2 2.8)",
    )
    g.add_argument(
        "--lambda-gains",
        type=_number,
        nargs="+",
        metavar="L",
        help="ATVSMC adaptation gains λ0 λ1 λ2 (0.01 0.01 0.01)",
    )
    g.add_argument(
        "--d-hat-init",
        type=_number,
        nargs="+",
        metavar="D",
        help="ATVSMC initial estimates (0 0 0)",
    )
    g.add_argument("--d-hat-max", type=_number, help="cap on each estimate (inf: none)")
    g.add_argument(
        "--adapt-dt-max",
        type=_number,
        help=f"longest interval one adaptation step integrates [s] ({d.adapt_dt_max:g})",
    )
    g.add_argument("--switching", help=f"{' or '.join(SWITCHING_FUNCTIONS)} ({d.switching})")
    g.add_argument("--epsilon", type=_number, help=f"fsat boundary ε [rad/s] ({d.epsilon:g})")
    g.add_argument("--rho", type=_number, help=f"fsat exponent ρ in (0, 1) ({d.rho:g})")
    g.add_argument(
        "--saturation", help=f"{', '.join(SATURATION_FORMS)} ({d.saturation}; ideal: none)"
    )
    g.add_argument("--tau-max", type=_number, help=f"torque limit τmax [N m] ({d.tau_max:g})")
    g.add_argument("--inverse-norm", help=f"{' or '.join(INVERSE_NORMS)} ({d.inverse_norm})")
    s = p.add_argument_group("scenario options")
    s.add_argument("--gravity-form", help=f"{' or '.join(GRAVITY_FORMS)} (printed)")
    s.add_argument(
        "--plant-factor", type=_number, help="true plant mass/inertia factor (paper 1.2, ideal 1)"
    )
    s.add_argument(
        "--disturbance-scale", type=_number, help="eq 77 disturbance times this (paper 1, ideal 0)"
    )
    s.add_argument("--duration", type=_number, help="simulated time [s] (10)")
    s.add_argument("--control-period", type=_number, help="control period h [s] (0.001)")
    s.add_argument("--plant-step", type=_number, help="RK4 step [s], divides h (0.0001)")
    s.add_argument("--q0", type=_number, nargs="+", metavar="Q", help="q(0) [rad] (1 1.5)")
    s.add_argument("--dq0", type=_number, nargs="+", metavar="DQ", help="q̇(0) [rad/s] (0 -2)")
    s.add_argument(
        "--effort-limit", type=_number, help="plant actuator clip [N m] (paper 50, ideal inf)"
    )
    o = p.add_argument_group("output")
    o.add_argument(
        "--window",
        type=_number,
        nargs=2,
        metavar=("START", "END"),
        help="metrics window [s] (default: the whole run)",
    )
    o.add_argument("--json", action="store_true", help="print the results as JSON")
    o.add_argument("--csv", metavar="FILE", help="write the time series to FILE (CSV)")
    return p


def _collect(args: argparse.Namespace, names: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for opt, field in names.items():
        value = getattr(args, opt)
        if value is not None:
            out[field] = tuple(value) if isinstance(value, list) else value
    return out


def make_run(args: argparse.Namespace) -> tuple[Scenario, dict[str, Any]]:
    """(scenario, controller options) from parsed arguments; raises ConfigError."""
    sc_opts = _collect(args, SCENARIO_OPTIONS)
    ctrl = _collect(args, CONTROLLER_OPTIONS)
    if args.scenario == "ideal":
        scenario = ideal_scenario(**sc_opts)
        ctrl = {"saturation": "none", "d_bounds": (0.0, 0.0, 0.0), **ctrl}
    else:
        scenario = paper_scenario(**sc_opts)
    TVSMCConfig.from_mapping(ctrl)  # validate before running
    return scenario, ctrl


def write_csv(path: str, res: SimResult) -> None:
    """One row per control sample: t, then every per-joint series and the scalars."""
    n = res.e1.shape[1]
    cols: list[tuple[str, np.ndarray]] = [("t", res.t)]
    for name in (*ROW_FIELDS, "saturated"):
        arr = getattr(res, name)
        for j in range(n):
            cols.append((f"{name}_{j + 1}", arr[:, j]))
    for name, arr in res.scalars.items():
        if name not in ("tf", "tau_max"):
            cols.append((name, arr))
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([c for c, _ in cols])
        data = np.column_stack([a.astype(np.float64) for _, a in cols])
        for row in data:
            w.writerow([repr(float(x)) for x in row])


def _fmt(x: float | None, spec: str = ".4g") -> str:
    return "—" if x is None or not math.isfinite(x) else format(x, spec)


def print_table(
    scenario: Scenario, mode: str, ctrl: dict[str, Any], m: Metrics, wall_s: float
) -> None:
    """Readable table of the metrics (rich)."""
    from rich.console import Console
    from rich.table import Table

    console = Console()
    w0, w1 = m.window
    opts = ", ".join(f"{k}={v}" for k, v in sorted(ctrl.items())) or "paper defaults"
    title = (
        f"{mode.upper()} on the '{scenario.name}' scenario "
        f"(gravity {scenario.gravity_form}, plant ×{scenario.plant_factor:g}, "
        f"disturbance ×{scenario.disturbance_scale:g})"
    )
    table = Table(title=title, caption=f"controller options: {opts}")
    table.add_column("metric")
    table.add_column("unit")
    for j in range(m.n_joints):
        table.add_column(f"joint {j + 1}", justify="right")
    win = f"[{w0:g}, {w1:g}] s"
    rows: list[tuple[str, str, Sequence[float]]] = [
        (f"IAE ∫|e1|dt over {win}", "rad s", m.iae),
        (f"ISV ∫τ²dt over {win}", "N² m² s", m.isv),
    ]
    for thr, times in m.settle_time.items():
        rows.append((f"|e1| < {thr:g} rad from", "s", times))
    rows += [
        ("|e1| at tf", "rad", m.e1_at_tf),
        ("max |e1| after tf", "rad", m.max_e1_after_tf),
        ("peak |τ_cmd|", "N m", m.peak_tau),
        ("fraction saturated (|τ_unsat| ≥ τmax)", "1", m.saturated_fraction),
        ("chattering (total variation of τ / s)", "N m/s", m.chattering_index),
    ]
    for label, unit, values in rows:
        table.add_row(label, unit, *(_fmt(v) for v in values))
    console.print(table)
    console.print(
        f"tf = {m.tf:g} s, τmax = {m.tau_max:g} N m, {m.n_samples} samples, "
        f"simulated {scenario.duration:g} s in {wall_s:.3f} s wall. ISV is ∫τ²dt in SI "
        "units (eq 88 as defined; see NOTES.md)."
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``tvsmc sim``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    if args.scenario and args.scenario_flag and args.scenario != args.scenario_flag:
        parser.error(f"two scenarios given: {args.scenario} and {args.scenario_flag}")
    args.scenario = args.scenario or args.scenario_flag or "paper"
    try:
        scenario, ctrl = make_run(args)
        controller = build_controller(args.controller, scenario.nominal_model(), ctrl)
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    cfg = controller.config  # type: ignore[attr-defined]
    t_start = time.perf_counter()
    try:
        res = simulate(scenario, controller)
    except (ValueError, FloatingPointError) as exc:
        print(f"{PROG}: the run diverged: {exc}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t_start
    try:
        window = tuple(args.window) if args.window is not None else None
        metrics = compute_metrics(
            res.t,
            res.e1,
            res.tau_cmd,
            tf=cfg.tf,
            tau_max=cfg.tau_max,
            t0=0.0,
            window=window,
            saturated=res.saturated,
        )
    except MetricsError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    if args.csv:
        try:
            write_csv(args.csv, res)
        except OSError as exc:
            print(f"{PROG}: cannot write {args.csv!r}: {exc.strerror or exc}", file=sys.stderr)
            return 1
    if args.json:
        doc = {
            "scenario": {
                "name": scenario.name,
                **{
                    f: getattr(scenario, f)
                    for f in (
                        "gravity_form",
                        "plant_factor",
                        "disturbance_scale",
                        "q0",
                        "dq0",
                        "duration",
                        "control_period",
                        "plant_step",
                        "effort_limit",
                    )
                },
            },
            "controller": {"mode": args.controller, "config": cfg.to_mapping()},
            "metrics": metrics.to_dict(),
            "wall_time_s": wall,
            "csv": args.csv,
        }
        print(json.dumps(json_safe(doc), indent=2, allow_nan=False))
    else:
        print_table(scenario, args.controller, ctrl, metrics, wall)
    return 0


if __name__ == "__main__":
    sys.exit(main())

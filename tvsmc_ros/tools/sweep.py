"""``tvsmc sweep``: Monte Carlo robustness sweep of the controllers on the offline simulator.

Samples R runs (true masses and inertias within ±X % of nominal, eq 77 disturbance scale in
[LO, HI], perturbed q(0) and q̇(0)), runs every controller on all of them, vectorised across runs,
in blocks on a local Dask cluster (127.0.0.1 only), on ``--scheduler`` or in-process
(``--no-dask``), and reports per controller the fraction of runs that met tf within ``--tol`` and
the IAE distribution. ``--out DIR`` writes summary.json and PNG figures. Bad options print one
line ``tvsmc sweep: error: ...`` on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from tvsmc_ros.core.batch_laws import BATCH_MODES
from tvsmc_ros.core.config import ConfigError, positive
from tvsmc_ros.sweep.sampling import SweepSpec, sample_runs

PROG = "tvsmc sweep"


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message and exit code 2."""

    def error(self, message: str) -> NoReturn:
        print(f"{PROG}: error: {' '.join(message.split())}", file=sys.stderr)
        raise SystemExit(2)


def _parser() -> _Parser:
    p = _Parser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=100, help="number of sampled runs R")
    p.add_argument(
        "--controllers",
        nargs="+",
        default=["rtvsmc", "atvsmc"],
        help=f"modes, space or comma separated, among {', '.join(BATCH_MODES)}",
    )
    p.add_argument(
        "--mass-uncertainty",
        type=float,
        default=20.0,
        metavar="PERCENT",
        help="m1, m2, J1, J2 each drawn within ±PERCENT %% of nominal",
    )
    p.add_argument(
        "--disturbance-range",
        type=float,
        nargs=2,
        default=[0.0, 2.0],
        metavar=("LO", "HI"),
        help="range of the eq 77 disturbance scale",
    )
    p.add_argument(
        "--q0-spread",
        type=float,
        default=0.1,
        metavar="RAD",
        help="q(0) = paper q(0) + U(-RAD, RAD) per joint [rad]",
    )
    p.add_argument(
        "--dq0-spread",
        type=float,
        default=0.1,
        metavar="RAD_S",
        help="q̇(0) = paper q̇(0) + U(-RAD_S, RAD_S) per joint [rad/s]",
    )
    p.add_argument("--duration", type=float, default=10.0, help="simulated time per run [s]")
    p.add_argument(
        "--tf",
        type=float,
        default=1.0,
        help="prescribed time of the TVSMC laws and evaluation horizon [s]",
    )
    p.add_argument("--tol", type=float, default=1e-2, help="tolerance on |e1| after tf [rad]")
    p.add_argument("--seed", type=int, default=0, help="random seed (>= 0)")
    p.add_argument(
        "--gravity-form",
        choices=("printed", "physical"),
        default="printed",
        help="gravity term of eq 74 (printed: the paper's)",
    )
    p.add_argument(
        "--blocks",
        type=int,
        default=None,
        help="blocks per controller, one task each (default: 2 per worker with "
        "Dask, 1 with --no-dask)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="existing Dask scheduler tcp://host:port (default: a local cluster)",
    )
    p.add_argument("--workers", type=int, default=2, help="local cluster worker processes")
    p.add_argument("--no-dask", action="store_true", help="run in this process, no Dask")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="write summary.json and PNG figures into DIR",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    return p


def _controllers(p: _Parser, values: Sequence[str]) -> list[str]:
    modes = [m for v in values for m in v.split(",") if m]
    if not modes:
        p.error("--controllers: name at least one controller")
    for m in modes:
        if m not in BATCH_MODES:
            p.error(f"--controllers: unknown mode {m!r} (known: {', '.join(BATCH_MODES)})")
    if len(set(modes)) != len(modes):
        p.error("--controllers: a mode is listed twice")
    return modes


def _table(summary: dict[str, Any]) -> str:
    tf, tol = summary["tf"], summary["tol"]
    lines = [
        f"runs met tf = {tf:g} s within tol = {tol:g} rad; IAE = Σ_j ∫|e1_j| dt [rad s]",
        f"{'controller':<10} {'met tf':>14} {'95% CI':>15} {'diverged':>9} "
        f"{'IAE q5':>10} {'IAE median':>11} {'IAE q95':>10}",
    ]

    def f(x: float | None) -> str:
        return "inf" if x is None else f"{x:.4g}"

    for mode, s in summary["controllers"].items():
        lo, hi = s["fraction_met_tf_ci95"]
        q = s["iae_total"]
        lines.append(
            f"{mode:<10} {s['n_met_tf']:>6}/{s['n_runs']:<4} {100 * s['fraction_met_tf']:5.1f}%"
            f"[{100 * lo:5.1f},{100 * hi:5.1f}]% {s['n_diverged']:>9} {f(q['q5']):>10} "
            f"{f(q['q50']):>11} {f(q['q95']):>10}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tvsmc sweep``; returns the exit code (0 ok, 2 bad options, 1 run failure)."""
    p = _parser()
    args = p.parse_args(argv)
    modes = _controllers(p, args.controllers)
    if args.no_dask and args.scheduler is not None:
        p.error("--no-dask and --scheduler exclude each other")
    if args.workers < 1:
        p.error(f"--workers must be >= 1, got {args.workers}")
    use_dask = not args.no_dask
    blocks = args.blocks if args.blocks is not None else (2 * args.workers if use_dask else 1)
    if blocks < 1:
        p.error(f"--blocks must be >= 1, got {blocks}")
    if args.scheduler is not None and "://" not in args.scheduler:
        p.error(f"--scheduler must be an address tcp://host:port, got {args.scheduler!r}")
    try:
        spec = SweepSpec(
            n_runs=args.runs,
            mass_uncertainty=args.mass_uncertainty,
            disturbance_range=tuple(args.disturbance_range),
            q0_spread=args.q0_spread,
            dq0_spread=args.dq0_spread,
            seed=args.seed,
            duration=args.duration,
            gravity_form=args.gravity_form,
        )
        positive("tf", args.tf)
        positive("tol", args.tol)
    except ConfigError as exc:
        p.error(" ".join(str(exc).split()))
    from tvsmc_ros.sweep.runner import run_sweep
    from tvsmc_ros.sweep.summary import summarise

    batch = sample_runs(spec)
    t_start = time.perf_counter()
    try:
        if use_dask:
            from tvsmc_ros.sweep.cluster import dask_client

            with dask_client(args.scheduler, args.workers) as client:
                results = run_sweep(
                    batch, modes, tf=args.tf, tol=args.tol, blocks=blocks, client=client
                )
        else:
            results = run_sweep(batch, modes, tf=args.tf, tol=args.tol, blocks=blocks)
    except ConfigError as exc:
        p.error(" ".join(str(exc).split()))
    except OSError as exc:  # scheduler unreachable, cluster failed to start
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t_start
    execution = {
        "dask": use_dask,
        "scheduler": args.scheduler or ("local" if use_dask else None),
        "workers": args.workers if use_dask and args.scheduler is None else None,
        "blocks": blocks,
        "wall_s": wall,
    }
    summary = summarise(results, spec.to_mapping(), {"execution": execution})
    if args.out is not None:
        from tvsmc_ros.sweep.plots import write_plots

        args.out.mkdir(parents=True, exist_ok=True)
        title = (
            f"{spec.n_runs} runs: ±{spec.mass_uncertainty:g} % m, J; disturbance × "
            f"[{spec.disturbance_range[0]:g}, {spec.disturbance_range[1]:g}]; "
            f"{spec.gravity_form} gravity"
        )
        paths = write_plots(results, args.out, title)
        summary["figures"] = [x.name for x in paths]
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(_table(summary))
        print(
            f"wall time {wall:.1f} s ({'Dask' if use_dask else 'in-process'}, {blocks} "
            f"block(s) per controller)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

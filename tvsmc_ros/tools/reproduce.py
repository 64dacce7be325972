"""``tvsmc reproduce``: every experiment of section 3 through the ROS graph, and a report.

Each experiment is one ``tvsmc run`` (its own processes and its own ROS_DOMAIN_ID, so runs can
go in parallel), one bag under ``<out>/runs/<name>/bag``. The report folder gets
``REPORT.md`` (claims with verdicts, Table 1 beside the paper's, every run's metrics),
``report.json`` and the figures under ``plots/``. ``--short`` is the CI configuration.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from tvsmc_ros.reproduce.suite import Experiment, suite


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tvsmc reproduce", description="Reproduce section 3 of the paper through ROS."
    )
    p.add_argument("--out", type=Path, default=Path("reproduce"), help="report folder")
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated seconds per run (default 10, 3 with --short)",
    )
    p.add_argument("--short", action="store_true", help="the shortened CI configuration")
    p.add_argument("--only", nargs="+", default=None, help="run only these experiments")
    p.add_argument(
        "--jobs",
        type=int,
        default=max(1, (os.cpu_count() or 2) // 2),
        help="runs in parallel (each is 4 processes)",
    )
    p.add_argument(
        "--retries",
        type=int,
        default=1,
        help="restart a failed run this many times (each attempt's folder and log are kept "
        "as runs/<name>.attempt<k>; the report lists every retry and why)",
    )
    p.add_argument("--no-plots", action="store_true")
    return p


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.pop("ROS_DOMAIN_ID", None)  # every run claims its own
    return env


def _launch(e: Experiment, out: Path, duration: float) -> subprocess.Popen[bytes]:
    run_dir = out / "runs" / e.name
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    log = open(out / "runs" / f"{e.name}.log", "wb")  # noqa: SIM115 - child owns it
    cmd = [
        sys.executable,
        "-m",
        "tvsmc_ros.tools.cli",
        "run",
        *e.run_args(duration),
        "--out",
        str(run_dir),
    ]
    return subprocess.Popen(
        cmd, env=_child_env(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )


def _keep_attempt(out: Path, name: str, attempt: int) -> None:
    """Move a failed attempt's folder and log aside (runs/<name>.attempt<k>[.log])."""
    runs = out / "runs"
    for src, dst in (
        (runs / name, runs / f"{name}.attempt{attempt}"),
        (runs / f"{name}.log", runs / f"{name}.attempt{attempt}.log"),
    ):
        if src.exists():
            src.rename(dst)


def _run_all(
    exps: Sequence[Experiment], out: Path, duration: float, jobs: int, retries: int = 0
) -> tuple[dict[str, str], dict[str, list[str]]]:
    """Run every experiment, restarting a failed one up to ``retries`` times.

    Returns (name -> failure message of the last attempt, for those that never succeeded;
    name -> failure messages of the attempts that were retried)."""
    from rich.progress import Progress

    pending = list(exps)
    by_name = {e.name: e for e in exps}
    running: dict[str, subprocess.Popen[bytes]] = {}
    failures: dict[str, str] = {}
    retried: dict[str, list[str]] = {}
    stop = [False]

    def on_signal(signum: int, frame: object) -> None:
        stop[0] = True

    old = signal.signal(signal.SIGINT, on_signal)
    try:
        with Progress() as progress:
            task = progress.add_task("experiments", total=len(exps))
            while (pending or running) and not stop[0]:
                while pending and len(running) < jobs:
                    e = pending.pop(0)
                    running[e.name] = _launch(e, out, duration)
                    progress.console.print(f"started {e.name}")
                for name, proc in list(running.items()):
                    code = proc.poll()
                    if code is None:
                        continue
                    del running[name]
                    if code != 0:
                        tail = (out / "runs" / f"{name}.log").read_text(errors="replace")
                        why = f"exit {code}: " + " ".join(tail.strip().splitlines()[-3:])
                        if len(retried.get(name, [])) < retries and not stop[0]:
                            retried.setdefault(name, []).append(why)
                            _keep_attempt(out, name, len(retried[name]))
                            pending.insert(0, by_name[name])
                            progress.console.print(
                                f"[yellow]{name} failed, retrying[/yellow] ({why})"
                            )
                            continue
                        progress.advance(task)
                        failures[name] = why
                        progress.console.print(f"[red]{name} FAILED[/red] ({why})")
                    else:
                        progress.advance(task)
                        progress.console.print(f"finished {name}")
                time.sleep(0.2)
    finally:
        for proc in running.values():
            proc.send_signal(signal.SIGINT)
        for name, proc in running.items():
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
            failures.setdefault(name, "interrupted")
        signal.signal(signal.SIGINT, old)
    for e in pending:
        failures[e.name] = "not started (interrupted)"
    return failures, retried


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    exps = suite(short=args.short)
    if args.only:
        known = {e.name for e in suite(short=False)} | {e.name for e in exps}
        unknown = sorted(set(args.only) - known)
        if unknown:
            print(
                f"tvsmc reproduce: unknown experiments {unknown}; known: {sorted(known)}",
                file=sys.stderr,
            )
            return 2
        full = {e.name: e for e in suite(short=False)} | {e.name: e for e in exps}
        exps = [full[n] for n in args.only]
    duration = args.duration if args.duration is not None else (3.0 if args.short else 10.0)
    if not duration > 0 or args.jobs < 1 or args.retries < 0:
        print(
            "tvsmc reproduce: --duration must be > 0, --jobs >= 1 and --retries >= 0",
            file=sys.stderr,
        )
        return 2
    out: Path = args.out
    if (out / "runs").exists() and any((out / "runs").iterdir()):
        print(
            f"tvsmc reproduce: {out}/runs exists and is not empty; choose another --out",
            file=sys.stderr,
        )
        return 2
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()
    failures, retried = _run_all(exps, out, duration, args.jobs, args.retries)
    return _report(args, exps, out, duration, failures, time.monotonic() - t_start, retried)


def _report(
    args: argparse.Namespace,
    exps: Sequence[Experiment],
    out: Path,
    duration: float,
    failures: dict[str, str],
    wall: float,
    retried: dict[str, list[str]],
) -> int:
    from tvsmc_ros import __version__
    from tvsmc_ros.analysis.report import analyze_bag
    from tvsmc_ros.reproduce.claims import evaluate
    from tvsmc_ros.reproduce.markdown import render

    reports, tf_window = {}, {}
    for e in exps:
        if e.name in failures:
            continue
        bag = out / "runs" / e.name / "bag"
        try:
            reports[e.name] = analyze_bag(bag, label=e.name)
            tf_window[e.name] = analyze_bag(bag, label=e.name, window=(0.0, min(e.tf, duration)))
        except Exception as exc:  # noqa: BLE001 - recorded as a failure of that run
            failures[e.name] = f"analysis: {type(exc).__name__}: {exc}"
    claims = evaluate(reports, tf_window)
    figures: dict[str, list[Path]] = {}
    if not args.no_plots and reports:
        from tvsmc_ros.analysis.plots import write_plots

        groups = {
            "RTVSMC (figs 2-6)": ["rtvsmc"],
            "ATVSMC (figs 11-16)": ["atvsmc"],
            "tf = 1, 2, 3 (figs 7-8)": ["rtvsmc", "rtvsmc_tf2", "rtvsmc_tf3"],
            "n = 2, 3, 4, 5 (figs 9-10)": ["rtvsmc_n2", "rtvsmc_n3", "rtvsmc_n4", "rtvsmc"],
            "ATVSMC vs ANFTSMC vs AITSMC (figs 17-19)": ["atvsmc", "anftsmc", "aitsmc"],
            "gravity form printed vs physical": ["rtvsmc", "rtvsmc_physical", "atvsmc_physical"],
        }
        for i, (title, names) in enumerate(groups.items()):
            rs = [reports[n] for n in names if n in reports]
            if not rs or (len(names) > 1 and len(rs) < 2):
                continue
            figures[title] = write_plots(rs, out / "plots" / f"{i}")
    header = {
        "command": "tvsmc " + " ".join(["reproduce", *(argv_repr(args))]),
        "generated": time.strftime("%Y-%m-%d %H:%M:%S"),
        "package": f"tvsmc_ros {__version__}",
        "runs": f"{len(reports)} of {len(exps)} succeeded, {duration:g} s simulated each, "
        f"{wall:.0f} s wall, {args.jobs} in parallel",
    }
    if retried:
        header["retried"] = "; ".join(
            f"{n} ({len(w)}x; attempt {i + 1}: {m})"
            for n, w in sorted(retried.items())
            for i, m in enumerate(w)
        )
    text = render(out, exps, reports, tf_window, claims, failures, figures, header)
    (out / "REPORT.md").write_text(text, encoding="utf-8")
    (out / "report.json").write_text(
        json.dumps(
            {
                "claims": [c.__dict__ for c in claims],
                "failures": failures,
                "retried": retried,
                "runs": {n: r.to_dict() for n, r in reports.items()},
                "table1_window": {n: r.to_dict() for n, r in tf_window.items()},
            },
            indent=2,
        )
        + "\n",
        encoding="utf-8",
    )
    print(f"report: {out / 'REPORT.md'}")
    for c in claims:
        print(f"  {c.verdict:>20}  {c.key}")
    if failures:
        print(
            f"tvsmc reproduce: {len(failures)} run(s) failed: {sorted(failures)}", file=sys.stderr
        )
        return 1
    return 0


def argv_repr(args: argparse.Namespace) -> list[str]:
    out = []
    if args.short:
        out.append("--short")
    if args.only:
        out += ["--only", *args.only]
    return out

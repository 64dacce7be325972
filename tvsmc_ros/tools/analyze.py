"""``tvsmc analyze BAG [BAG ...]``: metrics tables (and plots) of recorded bags, no ROS needed.

Errors on bad input (unreadable, truncated, corrupt, wrong-schema bags, bad windows) print one
line ``tvsmc analyze: error: ...`` on stderr and exit 1. Every bag is analysed before anything is
written, and plots replace their files atomically, so a failure never leaves a partial output.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from tvsmc_ros.analysis.report import (
    PAPER_TAU_MAX,
    PAPER_TF,
    BagReport,
    analyze_bag,
    render_table,
    reports_to_json,
)
from tvsmc_ros.analysis.series import TopicNames
from tvsmc_ros.bag.reader import BagError
from tvsmc_ros.core.metrics import MetricsError

PROG = "tvsmc analyze"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("bags", nargs="+", type=Path, help="bag directories or .mcap files")
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    p.add_argument(
        "--window",
        nargs=2,
        type=float,
        metavar=("T0", "T1"),
        help="metrics window in manoeuvre time t - t0 [s] (default: the whole record)",
    )
    p.add_argument("--plots", type=Path, metavar="DIR", help="write PNG figures into DIR")
    p.add_argument("--labels", nargs="+", help="column labels, one per bag")
    p.add_argument("--tf", type=float, default=PAPER_TF, help="tf [s] if not recorded")
    p.add_argument(
        "--tau-max", type=float, default=PAPER_TAU_MAX, help="τmax [N m] if not recorded"
    )
    d = TopicNames()
    p.add_argument("--joint-states-topic", default=d.joint_states)
    p.add_argument("--reference-topic", default=d.reference)
    p.add_argument("--commands-topic", default=d.commands)
    p.add_argument("--diagnostics-topic", default=d.diagnostics)
    return p


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tvsmc analyze``; returns the exit code (0 ok, 1 bad input, 2 usage)."""
    p = _parser()
    args = p.parse_args(argv)
    if args.labels is not None and len(args.labels) != len(args.bags):
        p.error(f"--labels needs {len(args.bags)} labels, got {len(args.labels)}")
    topics = TopicNames(
        args.joint_states_topic, args.reference_topic, args.commands_topic, args.diagnostics_topic
    )
    window = tuple(args.window) if args.window else None
    reports: list[BagReport] = []
    try:
        for i, bag in enumerate(args.bags):
            label = args.labels[i] if args.labels else None
            reports.append(
                analyze_bag(
                    bag, label=label, window=window, topics=topics, tf=args.tf, tau_max=args.tau_max
                )
            )
        _dedupe_labels(reports)
        if args.plots is not None:
            from tvsmc_ros.analysis.plots import write_plots

            written = write_plots(reports, args.plots)
        else:
            written = []
    except (BagError, MetricsError, OSError) as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    if args.json:
        doc = reports_to_json(reports)
        doc["plots"] = [str(w) for w in written]
        print(json.dumps(doc, indent=2, allow_nan=False))
    else:
        render_table(reports)
        for w in written:
            print(f"wrote {w}")
    return 0


def _dedupe_labels(reports: list[BagReport]) -> None:
    """Make column labels unique (``atvsmc``, ``atvsmc (2)``, ...), in place."""
    seen: dict[str, int] = {}
    for i, r in enumerate(reports):
        seen[r.label] = seen.get(r.label, 0) + 1
        if seen[r.label] > 1:
            reports[i] = replace(r, label=f"{r.label} ({seen[r.label]})")


if __name__ == "__main__":
    sys.exit(main())

"""The Markdown report of ``tvsmc reproduce``."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from tvsmc_ros.analysis.report import ISV_NOTE, BagReport
from tvsmc_ros.reproduce.claims import Claim
from tvsmc_ros.reproduce.suite import PAPER_TABLE1, Experiment


def _f(x: float, digits: int = 3) -> str:
    return "–" if not math.isfinite(x) else f"{x:.{digits}g}"


def _pair(values: tuple[float, ...]) -> str:
    return " / ".join(_f(v) for v in values)


def _cell(text: str) -> str:
    """``text`` as one Markdown table cell: its pipes escaped (the claims' evidence reads
    ``|e1(tf)|``, which would otherwise split the cell), line breaks as spaces."""
    return " ".join(text.replace("|", "\\|").split())


def _rel(path: Path, root: Path) -> str:
    return os.path.relpath(path, root)


def render(
    out: Path,
    experiments: Sequence[Experiment],
    reports: Mapping[str, BagReport],
    tf_window: Mapping[str, BagReport],
    claims: Sequence[Claim],
    failures: Mapping[str, str],
    figures: Mapping[str, Sequence[Path]],
    header: Mapping[str, str],
) -> str:
    """The report text (written by the caller to ``out/REPORT.md``)."""
    lines = [
        "# Boukattaya, Gassara & Damak (2019), section 3 — reproduced through the ROS graph",
        "",
    ]
    lines += [f"- **{k}**: {v}" for k, v in header.items()]
    lines += [
        "",
        "Every run below is the real graph (plant, trajectory, controller and recorder "
        "as separate processes over DDS, lockstep), recorded to an MCAP bag and analysed "
        "from the bag. Gravity form *printed* (eq 74 as printed) unless the run says "
        "*physical*. Controller choices: docs/CONTROLLER.md and docs/COMPARISON.md.",
        "",
    ]
    lines += ["## Claims", "", "| claim | verdict | measured | why |", "|---|---|---|---|"]
    for c in claims:
        lines.append(
            f"| {_cell(c.claim)} | **{c.verdict}** | {_cell(c.evidence or '–')} | "
            f"{_cell(c.reason or '–')} |"
        )
    lines += [
        "",
        "## Table 1: IAE and ISV over [t0, t0 + tf] (tf = 1 s)",
        "",
        "| controller | IAE j1 / j2 [rad s] measured | paper | ISV j1 / j2 [N² m² s] "
        "measured | paper |",
        "|---|---|---|---|---|",
    ]
    for name in ("atvsmc", "anftsmc", "aitsmc"):
        if name in tf_window:
            m = tf_window[name].metrics
            p = PAPER_TABLE1[name]
            lines.append(
                f"| {name} | {_pair(m.iae)} | {p[0]:g} / {p[1]:g} | {_pair(m.isv)} | "
                f"{p[2]:g} / {p[3]:g} |"
            )
    lines += [
        "",
        f"{ISV_NOTE} The paper does not say over which window Table 1 integrates; "
        "the window here is [t0, t0 + tf]; the full-run values are in the next table.",
        "",
    ]
    lines += [
        "## Runs (whole run)",
        "",
        "| run | figures | controller | tf [s] | IAE [rad s] | ISV [N² m² s] | "
        "t(\\|e1\\|<1e-2) [s] | t(\\|e1\\|<1e-3) [s] | \\|e1(tf)\\| [rad] | max \\|e1\\| after tf "
        "[rad] | peak \\|τ\\| [N m] | saturated | chattering [N m/s] |",
        "|" + "---|" * 13,
    ]
    for e in experiments:
        if e.name not in reports:
            lines.append(
                f"| {e.name} | {e.figures} | {e.controller} | – | FAILED: "
                f"{_cell(failures.get(e.name, 'not run'))} |" + " – |" * 8
            )
            continue
        m = reports[e.name].metrics
        st = m.settle_time
        lines.append(
            f"| {e.name} | {e.figures} | {e.controller} ({e.gravity_form}) | {m.tf:g} | "
            f"{_pair(m.iae)} | {_pair(m.isv)} | {_pair(st.get(1e-2, ()))} | "
            f"{_pair(st.get(1e-3, ()))} | {_pair(m.e1_at_tf)} | {_pair(m.max_e1_after_tf)} | "
            f"{_pair(m.peak_tau)} | {_pair(m.saturated_fraction)} | "
            f"{_pair(m.chattering_index)} |"
        )
    lines += ["", "## Figures", ""]
    for group, files in figures.items():
        lines += [f"### {group}", ""]
        lines += [f"![{p.stem}]({_rel(p, out)})" for p in files]
        lines.append("")
    return "\n".join(lines) + "\n"

"""The Markdown report of ``tvsmc reproduce`` (tvsmc_ros/reproduce/markdown.py): every table
row has as many cells as its header, whatever the claims' text holds."""

from __future__ import annotations

import math
import re
from pathlib import Path

from reproduce.reports import report

from tvsmc_ros.reproduce import claims
from tvsmc_ros.reproduce.markdown import render
from tvsmc_ros.reproduce.suite import suite


def _cells(line: str) -> list[str]:
    """The cells of a Markdown table row (escaped pipes stay inside their cell)."""
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]


def _tables(text: str) -> list[list[list[str]]]:
    """Every table of ``text`` as rows of cells (header first, the --- row left out)."""
    tables: list[list[list[str]]] = []
    current: list[list[str]] = []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            if not set(line) <= set("|-"):
                current.append(_cells(line))
        elif current:
            tables.append(current)
            current = []
    return tables


def _render(tmp_path: Path, failures: dict[str, str] | None = None) -> str:
    exps = suite(short=True)
    reports = {e.name: report() for e in exps if e.name not in (failures or {})}
    reports["rtvsmc"] = report(e1_at_tf=(math.nan, 1e-5))
    tf_window = {n: report() for n in ("atvsmc", "anftsmc", "aitsmc")}
    return render(
        tmp_path,
        exps,
        reports,
        tf_window,
        claims.evaluate(reports, tf_window),
        failures or {},
        {"rtvsmc": [tmp_path / "plots" / "rtvsmc_errors.png"]},
        {"commit": "abc123", "duration": "2.5 s"},
    )


def test_every_row_has_the_cells_of_its_header(tmp_path: Path) -> None:
    text = _render(tmp_path, failures={"aitsmc": "plant exited 1 | see logs/plant.log"})
    tables = _tables(text)
    assert len(tables) == 3  # claims, Table 1, runs
    for table in tables:
        width = len(table[0])
        for row in table[1:]:
            assert len(row) == width, (table[0], row)


def test_claims_evidence_keeps_its_pipes_inside_the_cell(tmp_path: Path) -> None:
    claims_table = _tables(_render(tmp_path))[0]
    assert claims_table[0] == ["claim", "verdict", "measured", "why"]
    prescribed = next(r for r in claims_table if r[0].startswith("tracking errors"))
    assert prescribed[1] == "**not reproduced**"  # |e1(tf)| is NaN on joint 1
    assert "\\|e1(tf)\\| = [nan, 1e-05] rad" in prescribed[2]


def test_a_failed_run_is_listed_with_its_reason(tmp_path: Path) -> None:
    text = _render(tmp_path, failures={"aitsmc": "plant exited 1 | see logs/plant.log"})
    runs = _tables(text)[2]
    row = next(r for r in runs if r[0] == "aitsmc")
    assert row[4] == "FAILED: plant exited 1 \\| see logs/plant.log"
    assert row[5:] == ["–"] * 8


def test_table1_stands_beside_the_papers_values_and_figures_are_linked(tmp_path: Path) -> None:
    text = _render(tmp_path)
    table1 = _tables(text)[1]
    assert [r[0] for r in table1[1:]] == ["atvsmc", "anftsmc", "aitsmc"]
    assert table1[1][2] == "0.338 / 0.396"  # PAPER_TABLE1
    assert "- **commit**: abc123" in text
    assert "![rtvsmc_errors](plots/rtvsmc_errors.png)" in text


def test_the_short_suite_is_a_subset_of_the_full_one() -> None:
    full = {e.name: e for e in suite()}
    short = suite(short=True)
    assert len({e.name for e in short}) == len(short)  # names are folders: unique
    assert len(full) == len(suite())
    for e in short:
        assert e == full[e.name]
    args = full["rtvsmc_n2"].run_args(3.0)
    assert args[:2] == ["--controller", "rtvsmc"] and "--tf" in args
    assert args[-2:] == ["--set", "controller.n=2.0"]
    assert "--tf" not in full["anftsmc"].run_args(3.0)  # tf belongs to the TVSMC laws

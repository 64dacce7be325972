"""Sweep figures: ECDF values, PNG files with labelled axes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tvsmc_ros.core.batch import simulate_batch
from tvsmc_ros.sweep.plots import ecdf, error_after_tf_figure, iae_ecdf_figure, write_plots
from tvsmc_ros.sweep.sampling import SweepSpec, sample_runs


def test_ecdf_counts_non_finite_runs_in_the_denominator() -> None:
    x, f = ecdf(np.array([3.0, 1.0, math.inf, 2.0]))
    np.testing.assert_array_equal(x, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(f, [0.25, 0.5, 0.75])


def test_figures_are_written_with_labelled_axes(tmp_path: Path) -> None:
    batch = sample_runs(SweepSpec(n_runs=5, duration=0.3, seed=1))
    results = {m: simulate_batch(batch, m, tf=0.2) for m in ("rtvsmc", "ctpd")}
    paths = write_plots(results, tmp_path / "fig", "test")
    assert [p.name for p in paths] == ["iae_ecdf.png", "iae_hist.png", "error_after_tf_ecdf.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    fig = iae_ecdf_figure(results, "t")
    for ax in fig.axes:
        assert "[rad s]" in ax.get_xlabel()
    assert "[-]" in fig.axes[0].get_ylabel()
    fig = error_after_tf_figure(results, "t")
    ax = fig.axes[0]
    assert "[rad]" in ax.get_xlabel()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("% met tf" in s for s in labels) and any("tol" in s for s in labels)

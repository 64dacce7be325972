"""Bag metrics and the Table-1 style report (tvsmc_ros.analysis.report)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from bag_factory import experiment_messages, make_experiment, write_rosbags_bag
from hypothesis import given, settings
from hypothesis import strategies as st
from rich.console import Console

from tvsmc_ros.analysis.report import (
    _finite_rows,
    analyze_bag,
    missing_samples,
    render_table,
    reports_to_json,
)
from tvsmc_ros.core.metrics import MetricsError, compute_metrics


@pytest.fixture(scope="module")
def exp():
    return make_experiment(n=2, steps=400, t0_ns=3_000_000_000)


@pytest.fixture(scope="module")
def bag(exp, tmp_path_factory):
    return write_rosbags_bag(tmp_path_factory.mktemp("r") / "b", experiment_messages(exp))


def test_metrics_of_bag_equal_metrics_of_ground_truth(exp, bag) -> None:
    r = analyze_bag(bag, window=(0.1, 0.3))
    expect = compute_metrics(
        exp.t,
        exp.diag["e1"],
        exp.diag["tau_cmd"],
        tf=1.0,
        tau_max=50.0,
        t0=3.0,
        window=(3.1, 3.3),
        saturated=exp.diag["saturated"],
    )
    assert r.metrics == expect
    assert r.window_manoeuvre == pytest.approx((0.1, 0.3))
    assert r.label == "atvsmc" and r.dropped == 0
    assert r.estimates["d1"] == pytest.approx((0.2 * 0.399,) * 2)


def test_json_is_machine_readable(bag) -> None:
    doc = reports_to_json([analyze_bag(bag, label="mine")])
    back = json.loads(json.dumps(doc, allow_nan=False))
    b = back["bags"][0]
    assert b["label"] == "mine" and b["controller"] == "atvsmc"
    assert b["metrics"]["window"] == pytest.approx([3.0, 3.399])
    assert "cannot be" in back["note"]


def test_table_has_bags_as_columns_and_states_window(bag) -> None:
    con = Console(record=True, width=220)
    render_table([analyze_bag(bag, label="A"), analyze_bag(bag, label="B")], con)
    text = con.export_text()
    header = next(line for line in text.splitlines() if "metric" in line)
    assert header.index(" A ") < header.index(" B ")
    assert "window t-t0 ∈ [0, 0.399] s" in text
    assert "IAE" in text and "ISV" in text and "final d2" in text


def test_samples_before_first_reference_are_dropped(exp, tmp_path) -> None:
    msgs = [
        m
        for m in experiment_messages(exp, diagnostics=False)
        if m[0] != "/reference" or m[2] >= exp.t_ns[10]
    ]
    r = analyze_bag(write_rosbags_bag(tmp_path / "late", msgs))
    assert r.dropped == 10
    assert r.metrics.n_samples == 390
    assert r.metrics.tau_max == 50.0 and r.metrics.tf == 1.0  # paper defaults


def test_window_outside_data_is_refused(bag) -> None:
    with pytest.raises(MetricsError, match="outside"):
        analyze_bag(bag, window=(0.0, 10.0))
    assert np.isfinite(analyze_bag(bag, window=(0.0, 0.399)).metrics.iae[0])


def test_missing_samples_counts_holes_of_the_grid() -> None:
    h = 1_000_000
    t = np.arange(100, dtype=np.int64) * h
    assert missing_samples(t) == (0, 1e-3)
    holed = np.delete(t, [10, 11, 12, 50])  # a hole of 3 samples and one of 1
    assert missing_samples(holed) == (4, 4e-3)
    assert missing_samples(np.repeat(holed, 2)) == (4, 4e-3)  # re-sent stamps are not steps
    assert missing_samples(t[:1]) == (0, 0.0)


def test_a_gap_in_the_record_is_reported(exp, bag, tmp_path) -> None:
    gap = set(exp.t_ns[100:110].tolist())
    # log time = stamp + 1000 + a per-topic offset (bag_factory); every /reference window kept
    offset = {"/joint_states": 1, "/effort_controller/commands": 2, "/tvsmc/diagnostics": 3}
    msgs = [
        m
        for m in experiment_messages(exp)
        if m[0] == "/reference" or m[2] - 1000 - offset[m[0]] not in gap
    ]
    r = analyze_bag(write_rosbags_bag(tmp_path / "holed", msgs))
    assert (r.missing, r.largest_gap_s) == (10, pytest.approx(11e-3))
    assert r.metrics.n_samples == 390
    assert reports_to_json([r])["bags"][0]["missing_samples"] == 10
    con = Console(record=True, width=220)
    render_table([r], con)
    text = " ".join(con.export_text().split())  # the line may wrap
    assert "10 samples missing in gaps (longest step 11 ms)" in text
    whole = analyze_bag(bag)
    assert (whole.missing, whole.largest_gap_s) == (0, pytest.approx(1e-3))
    con = Console(record=True, width=220)
    render_table([whole], con)
    assert "missing" not in con.export_text()


def _missing_by_unique(t_ns: np.ndarray) -> tuple[int, float]:
    """The definition, spelled out: steps between the distinct stamps, in order."""
    steps = np.diff(np.unique(t_ns))
    if steps.size == 0:
        return 0, 0.0
    h = float(np.median(steps))
    long = steps[steps > 1.5 * h]
    return int(np.sum(np.rint(long / h).astype(np.int64) - 1)), float(steps.max()) / 1e9


@given(
    st.lists(st.integers(min_value=0, max_value=400), min_size=0, max_size=300),
    st.integers(min_value=0, max_value=2**32),
)
@settings(max_examples=200, deadline=None)
def test_missing_samples_of_unsorted_and_repeated_stamps(ticks: list[int], seed: int) -> None:
    h = 1_000_000
    t = np.asarray(ticks, dtype=np.int64) * h
    rng = np.random.default_rng(seed)
    assert missing_samples(t) == _missing_by_unique(t)  # in the order given
    assert missing_samples(np.sort(t)) == _missing_by_unique(t)
    assert missing_samples(rng.permutation(t)) == _missing_by_unique(t)


def test_finite_rows_is_every_value_of_the_row_finite() -> None:
    rng = np.random.default_rng(3)
    a = rng.standard_normal((500, 3))
    b = rng.standard_normal((500, 2))
    a[rng.integers(0, 500, 40), rng.integers(0, 3, 40)] = np.nan
    b[rng.integers(0, 500, 20), rng.integers(0, 2, 20)] = np.inf
    b[7, 1] = -np.inf
    expected = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    assert np.array_equal(_finite_rows(a, b), expected)
    assert np.array_equal(_finite_rows(a[:, :1], b[:, 1:]), np.isfinite(a[:, 0] + b[:, 1]))

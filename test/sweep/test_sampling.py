"""Sweep sampling: ranges respected, independent draws, deterministic in the seed."""

from __future__ import annotations

import numpy as np
import pytest

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.models import TwoLinkParams
from tvsmc_ros.sweep.sampling import PAPER_DQ0, PAPER_Q0, SweepSpec, draw, sample_runs

NOMINAL = TwoLinkParams().as_array()


def test_samples_stay_in_their_ranges_and_fill_them() -> None:
    spec = SweepSpec(
        n_runs=4000,
        mass_uncertainty=30.0,
        disturbance_range=(0.5, 1.5),
        q0_spread=0.2,
        dq0_spread=0.4,
        seed=3,
    )
    b = sample_runs(spec)
    ratio = b.params[:, [0, 1, 4, 5]] / NOMINAL[[0, 1, 4, 5]]
    assert ratio.min() >= 0.7 and ratio.max() <= 1.3
    assert ratio.min() < 0.71 and ratio.max() > 1.29  # the whole ±30 % band is used
    np.testing.assert_array_equal(
        b.params[:, [2, 3, 6, 7]], np.tile(NOMINAL[[2, 3, 6, 7]], (4000, 1))
    )
    assert 0.5 <= b.dist_scale.min() < 0.51 and 1.49 < b.dist_scale.max() <= 1.5
    dq = b.q0 - np.array(PAPER_Q0)
    assert np.abs(dq).max() <= 0.2 and np.abs(dq).max() > 0.199
    dw = b.dq0 - np.array(PAPER_DQ0)
    assert np.abs(dw).max() <= 0.4 and np.abs(dw).max() > 0.399


def test_the_nine_draws_are_independent() -> None:
    u = draw(SweepSpec(n_runs=5000, seed=11))
    corr = np.corrcoef(u.T)
    off = corr[~np.eye(9, dtype=bool)]
    assert np.abs(off).max() < 0.06  # 5000 samples: |r| ~ 0.014 for independent columns
    assert np.allclose(u.mean(axis=0), 0.5, atol=0.02)


def test_same_seed_same_runs_other_seed_other_runs() -> None:
    a = sample_runs(SweepSpec(n_runs=50, seed=5))
    b = sample_runs(SweepSpec(n_runs=50, seed=5))
    c = sample_runs(SweepSpec(n_runs=50, seed=6))
    for name in ("params", "dist_scale", "q0", "dq0"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert not np.array_equal(getattr(a, name), getattr(c, name))
    # rows are drawn in run order: a longer sweep extends a shorter one
    d = sample_runs(SweepSpec(n_runs=80, seed=5))
    np.testing.assert_array_equal(d.params[:50], a.params)


def test_zero_uncertainty_is_the_nominal_plant_and_start() -> None:
    b = sample_runs(
        SweepSpec(
            n_runs=3,
            mass_uncertainty=0.0,
            disturbance_range=(1.0, 1.0),
            q0_spread=0.0,
            dq0_spread=0.0,
        )
    )
    np.testing.assert_array_equal(b.params, np.tile(NOMINAL, (3, 1)))
    np.testing.assert_array_equal(b.dist_scale, [1.0, 1.0, 1.0])
    np.testing.assert_array_equal(b.q0, np.tile(PAPER_Q0, (3, 1)))


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"n_runs": 0}, "n_runs"),
        ({"mass_uncertainty": 100.0}, "mass_uncertainty"),
        ({"mass_uncertainty": -1.0}, "mass_uncertainty"),
        ({"disturbance_range": (2.0, 1.0)}, "lo <= hi"),
        ({"disturbance_range": (-1.0, 1.0)}, "disturbance_range"),
        ({"q0_spread": -0.1}, "q0_spread"),
        ({"seed": -1}, "seed"),
        ({"duration": 0.0}, "duration"),
        ({"gravity_form": "upside"}, "gravity_form"),
    ],
)
def test_bad_specs_are_refused(kw: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        SweepSpec(**kw)


def test_to_mapping_is_json_ready() -> None:
    m = SweepSpec(effort_limit=float("inf")).to_mapping()
    assert m["effort_limit"] is None and m["disturbance_range"] == [0.0, 2.0]

"""Every verdict branch of :mod:`tvsmc_ros.reproduce.claims`, on hand-made reports.

The claims read a few attributes of each analysed bag (``metrics`` and ``series``); the reports
here carry just those, with values chosen on either side of each stated threshold, so that each
test pins the verdict a given measurement must get (test/tools/test_reproduce.py runs the real
suite end to end, where the measured values decide which branch is taken).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from reproduce.reports import H, report

from tvsmc_ros.reproduce import claims
from tvsmc_ros.reproduce.suite import PAPER_TABLE1

# -- prescribed time ------------------------------------------------------------------------------


def test_prescribed_time_verdicts() -> None:
    assert claims.prescribed_time({}).verdict == "not run"
    good = claims.prescribed_time({"rtvsmc": report(), "atvsmc": report()})
    assert good.verdict == "reproduced" and good.reason == ""
    assert "rtvsmc (tf=1 s)" in good.evidence and "atvsmc" in good.evidence
    later = claims.prescribed_time({"rtvsmc": report(max_e1_after_tf=(1e-4, 0.02))})
    assert later.verdict == "reproduced in part" and "later" in later.reason
    late = claims.prescribed_time({"rtvsmc": report(e1_at_tf=(0.02, 0.0))})
    assert late.verdict == "not reproduced" and "at tf" in late.reason


def test_prescribed_time_threshold_is_strict() -> None:
    at = claims.prescribed_time({"rtvsmc": report(max_e1_after_tf=(claims.TOL, 0.0))})
    assert at.verdict == "reproduced in part"  # |e1| = TOL is not below TOL


def test_prescribed_time_judges_every_run_it_knows() -> None:
    # one bad run among good ones spoils the claim; unknown names are ignored
    runs = {"rtvsmc": report(), "rtvsmc_tf2": report(e1_at_tf=(0.5, 0.5)), "other": report()}
    c = claims.prescribed_time(runs)
    assert c.verdict == "not reproduced"
    assert "other" not in c.evidence


# -- no reaching phase ----------------------------------------------------------------------------


def _surface(s0: float, peak_in_tf: float, peak_after: float = 0.0) -> dict[str, np.ndarray]:
    t = np.arange(0.0, 3.0 + H / 2, H)
    s = np.zeros((t.size, 2))
    s[0, 0] = s0
    s[500, 1] = peak_in_tf  # t = 0.5 s, inside [t0, t0 + tf]
    s[2000, 0] = peak_after  # t = 2 s, after tf: not judged
    return {"s": s, "saturated": np.zeros_like(s)}


def test_no_reaching_phase_verdicts() -> None:
    assert claims.no_reaching_phase({}).verdict == "not run"
    missing = claims.no_reaching_phase({"rtvsmc": report()})
    assert missing.verdict == "not run" and "no s recorded" in missing.evidence
    exact = claims.no_reaching_phase({"rtvsmc": report(fields=_surface(0.0, 1e-3, peak_after=5))})
    assert exact.verdict == "reproduced"  # what happens after tf is not this claim's
    leaves = claims.no_reaching_phase({"atvsmc": report(fields=_surface(0.0, 0.5))})
    assert leaves.verdict == "reproduced in part" and "saturation" in leaves.reason
    start = claims.no_reaching_phase({"rtvsmc": report(fields=_surface(1e-9, 0.0))})
    assert start.verdict == "not reproduced"  # s(t0) must be exactly 0 (A from eq 14)


def test_no_reaching_phase_counts_saturated_samples_in_the_window() -> None:
    f = _surface(0.0, 0.0)
    f["saturated"][10:20, 0] = 1.0  # 10 samples inside [0, tf]
    f["saturated"][2500:2600, 1] = 1.0  # after tf: not counted
    c = claims.no_reaching_phase({"rtvsmc": report(fields=f)})
    assert "10 saturated samples" in c.evidence


# -- torque limit ---------------------------------------------------------------------------------


def test_torque_limit_verdicts() -> None:
    assert claims.torque_limit({}).verdict == "not run"
    assert claims.torque_limit({"rtvsmc": report(peak_tau=(50.0, 3.0))}).verdict == "reproduced"
    over = claims.torque_limit({"rtvsmc": report(), "atvsmc": report(peak_tau=(50.01, 3.0))})
    assert over.verdict == "not reproduced" and over.reason


# -- smooth input ---------------------------------------------------------------------------------


def test_smooth_input_verdicts() -> None:
    ci = "chattering_index"
    assert claims.smooth_input({"anftsmc": report(), "aitsmc": report()}).verdict == "not run"
    assert claims.smooth_input({"atvsmc": report()}).verdict == "not run"
    runs = {
        "atvsmc": report(**{ci: (10.0, 20.0)}),
        "anftsmc": report(**{ci: (30.0, 20.0)}),  # a tie on joint 2 counts as smoother
        "aitsmc": report(**{ci: (40.0, 50.0)}),
    }
    assert claims.smooth_input(runs).verdict == "reproduced"
    runs["anftsmc"] = report(**{ci: (30.0, 19.0)})
    part = claims.smooth_input(runs)
    assert part.verdict == "reproduced in part"
    assert "smoother than aitsmc but not than anftsmc" in part.reason
    runs["aitsmc"] = report(**{ci: (5.0, 50.0)})
    assert claims.smooth_input(runs).verdict == "not reproduced"


# -- Table 1 rankings -----------------------------------------------------------------------------


def _table(what: str, order: tuple[str, str, str]) -> dict[str, Any]:
    """Reports whose ``what`` ranks the controllers in ``order`` on both joints."""
    return {n: report(**{what: (1.0 + k, 2.0 + k)}) for k, n in enumerate(order)}


def test_paper_table_order_is_atvsmc_anftsmc_aitsmc() -> None:
    for col in range(4):
        assert sorted(PAPER_TABLE1, key=lambda n: PAPER_TABLE1[n][col]) == [  # noqa: B023
            "atvsmc",
            "anftsmc",
            "aitsmc",
        ]


def test_iae_ranking_verdicts() -> None:
    paper = ("atvsmc", "anftsmc", "aitsmc")
    assert claims.ranking(_table("iae", paper), "iae").verdict == "reproduced"
    swapped = claims.ranking(_table("iae", ("anftsmc", "atvsmc", "aitsmc")), "iae")
    assert swapped.verdict == "not reproduced"
    assert "measured anftsmc < atvsmc < aitsmc" in swapped.evidence
    two = {k: v for k, v in _table("iae", paper).items() if k != "aitsmc"}
    assert claims.ranking(two, "iae").verdict == "not run"


def test_one_joint_out_of_order_is_not_a_reproduction() -> None:
    runs = _table("iae", ("atvsmc", "anftsmc", "aitsmc"))
    runs["aitsmc"] = report(iae=(3.0, 0.5))  # joint 2: aitsmc lowest
    assert claims.ranking(runs, "iae").verdict == "not reproduced"


def test_isv_ranking_is_at_most_in_part() -> None:
    # the ISV values cannot be compared with the paper's (units, NOTES.md): the order only
    same = claims.ranking(_table("isv", ("atvsmc", "anftsmc", "aitsmc")), "isv")
    assert same.verdict == "reproduced in part" and "NOTES.md" in same.reason
    other = claims.ranking(_table("isv", ("aitsmc", "anftsmc", "atvsmc")), "isv")
    assert other.verdict == "not reproduced" and "order differs" in other.reason


# -- n effect -------------------------------------------------------------------------------------


def _converging(t_cross: float) -> Any:
    """A report whose |e1| is 1 rad until ``t_cross`` [s], then 0."""
    t = np.arange(0.0, 2.0 + H / 2, H)
    e1 = np.where((t < t_cross)[:, None], 1.0, 0.0) * np.ones((1, 2))
    return report(t=t, e1=e1)


def test_n_effect_verdicts() -> None:
    assert claims.n_effect({"rtvsmc": _converging(0.5)}).verdict == "not run"
    faster = {
        "rtvsmc_n2": _converging(0.9),
        "rtvsmc_n3": _converging(0.7),
        "rtvsmc": _converging(0.4),  # n = 5 (config/params.yaml)
    }
    c = claims.n_effect(faster)
    assert c.verdict == "reproduced"
    assert "rtvsmc_n2: |e1| < 0.1 rad from 0.900 s" in c.evidence
    faster["rtvsmc_n3"] = _converging(0.95)
    assert claims.n_effect(faster).verdict == "not reproduced"


# -- gravity form ---------------------------------------------------------------------------------


def test_gravity_form_verdicts() -> None:
    assert claims.gravity_form({"rtvsmc": report()}).verdict == "not run"
    # the claim is that the physical form fails: a failure reproduces it
    fails = claims.gravity_form({"rtvsmc_physical": report(max_e1_after_tf=(0.3, 0.01))})
    assert fails.verdict == "reproduced"
    meets = claims.gravity_form({"rtvsmc_physical": report(), "atvsmc_physical": report()})
    assert meets.verdict == "not reproduced" and "did not bite" in meets.reason


# -- adaptive estimates ---------------------------------------------------------------------------


def _estimates(growth_last_second: float, final: float = 10.0) -> Any:
    t = np.arange(0.0, 5.0 + H / 2, H)
    d = np.full((t.size, 2), final)
    last = t >= t[-1] - 1.0
    d[last] = final - growth_last_second * final * (t[-1] - t[last])[:, None]
    return report(t=t, fields={"d0": d, "d1": d.copy(), "d2": d.copy()})


def test_adaptive_settles_verdicts() -> None:
    assert claims.adaptive_settles({"rtvsmc": report()}).verdict == "not run"
    assert claims.adaptive_settles({"atvsmc": report()}).verdict == "not run"  # no d0 row
    assert claims.adaptive_settles({"atvsmc": _estimates(0.001)}).verdict == "reproduced"
    grows = claims.adaptive_settles({"atvsmc": _estimates(0.05)})
    assert grows.verdict == "not reproduced" and "eqs 61-63" in grows.reason
    assert "relative change over the last 1 s = [0.05, 0.05, 0.05]" in grows.evidence


def test_an_estimate_that_falls_has_not_settled_either() -> None:
    # a 5 % drop over the last second is as far from a constant as a 5 % rise
    falls = claims.adaptive_settles({"atvsmc": _estimates(-0.05)})
    assert falls.verdict == "not reproduced" and falls.reason == "the estimates still change"


# -- the whole list -------------------------------------------------------------------------------


def test_evaluate_lists_every_claim_once_in_the_report_order() -> None:
    keys = [c.key for c in claims.evaluate({}, {})]
    assert keys == [
        "prescribed_time",
        "no_reaching_phase",
        "torque_limit",
        "smooth_input",
        "iae_ranking",
        "isv_ranking",
        "n_effect",
        "adaptive_settles",
        "gravity_form",
    ]
    assert {c.verdict for c in claims.evaluate({}, {})} == {"not run"}


@pytest.mark.parametrize("values", [(math.nan, 0.0), (0.0, math.nan), (0.0, math.inf)])
def test_a_non_finite_error_is_never_converged(values: tuple[float, float]) -> None:
    # (the builtin max(0.0, nan) is 0.0: the verdicts must not depend on the joint order)
    c = claims.prescribed_time({"rtvsmc": report(e1_at_tf=values)})
    assert c.verdict == "not reproduced"
    assert ("nan" if math.isnan(sum(values)) else "inf") in c.evidence
    late = claims.prescribed_time({"rtvsmc": report(max_e1_after_tf=values)})
    assert late.verdict == "reproduced in part"
    assert claims.torque_limit({"rtvsmc": report(peak_tau=values)}).verdict == "not reproduced"
    gravity = claims.gravity_form({"rtvsmc_physical": report(max_e1_after_tf=values)})
    assert gravity.verdict == "reproduced"  # not converged: the physical form failed


def test_a_non_finite_table_value_is_no_ranking() -> None:
    runs = _table("iae", ("atvsmc", "anftsmc", "aitsmc"))
    runs["anftsmc"] = report(iae=(math.nan, 2.5))
    c = claims.ranking(runs, "iae")
    assert c.verdict == "not reproduced" and "not finite" in c.reason

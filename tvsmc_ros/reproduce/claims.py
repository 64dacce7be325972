"""A verdict with numbers for every claim of the paper, computed from the analysed bags.

Verdicts: ``reproduced``, ``reproduced in part``, ``not reproduced``, ``not run`` (the
experiments a claim needs were not part of this suite). Thresholds are stated in each claim.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from tvsmc_ros.analysis.report import BagReport
from tvsmc_ros.reproduce.suite import PAPER_TABLE1

TOL = 1e-2  # rad: "converged" for the prescribed-time claims
S_TOL = 1e-2  # rad/s: "s stays at zero"


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and what the software measured."""

    key: str
    claim: str
    verdict: str
    evidence: str
    reason: str = ""


def _fmt(values: tuple[float, ...] | list[float], unit: str = "", digits: int = 3) -> str:
    parts = [f"{v:.{digits}g}" for v in values]  # nan and inf print as such
    return "[" + ", ".join(parts) + "]" + (f" {unit}" if unit else "")


def _worst(values: tuple[float, ...] | list[float]) -> float:
    """The largest of ``values``, NaN if any is NaN (the builtin ``max`` skips a NaN that is
    not first: ``max(0.0, nan)`` is 0.0, which would pass a NaN measurement as converged)."""
    return float(np.max(np.asarray(values, dtype=np.float64)))


def _window(r: BagReport, t_lo: float, t_hi: float) -> np.ndarray:
    tm = r.series.t - r.series.t0
    return (tm >= t_lo) & (tm <= t_hi)


def prescribed_time(reports: Mapping[str, BagReport]) -> Claim:
    names = [n for n in ("rtvsmc", "rtvsmc_tf2", "rtvsmc_tf3", "atvsmc") if n in reports]
    if not names:
        return Claim("prescribed_time", "errors converge at the prescribed tf", "not run", "")
    lines, ok_all, ok_at_tf = [], True, True
    for n in names:
        m = reports[n].metrics
        at_tf = _worst(m.e1_at_tf)
        after = _worst(m.max_e1_after_tf)
        ok_at_tf &= at_tf < TOL
        ok_all &= at_tf < TOL and after < TOL  # reached at tf, and stays
        lines.append(
            f"{n} (tf={m.tf:g} s): |e1(tf)| = {_fmt(m.e1_at_tf, 'rad')}, "
            f"max |e1| after tf = {_fmt(m.max_e1_after_tf, 'rad')}"
        )
    verdict = "reproduced" if ok_all else ("reproduced in part" if ok_at_tf else "not reproduced")
    reason = (
        ""
        if ok_all
        else (
            "the error is small at tf but exceeds the tolerance later"
            if ok_at_tf
            else "the error is not below the tolerance at tf"
        )
    )
    return Claim(
        "prescribed_time",
        f"tracking errors reach zero at the prescribed time tf (tolerance {TOL:g} rad) "
        "and stay there",
        verdict,
        "; ".join(lines),
        reason,
    )


def no_reaching_phase(reports: Mapping[str, BagReport]) -> Claim:
    names = [n for n in ("rtvsmc", "atvsmc") if n in reports]
    if not names:
        return Claim("no_reaching_phase", "s = 0 from t0 on (no reaching phase)", "not run", "")
    lines, exact0, stays = [], True, True
    for n in names:
        r = reports[n]
        s = r.series.fields.get("s")
        if s is None:
            return Claim("no_reaching_phase", "s = 0 from t0 on", "not run", f"{n}: no s recorded")
        tf = r.metrics.tf
        win = _window(r, 0.0, tf)
        s0 = float(np.max(np.abs(s[0])))
        smax = float(np.max(np.abs(s[win]))) if win.any() else math.nan
        sat = r.series.fields.get("saturated")
        sat_ms = float(np.any(sat[win] > 0.5, axis=1).sum()) if sat is not None else math.nan
        exact0 &= s0 == 0.0
        stays &= smax < S_TOL
        lines.append(
            f"{n}: |s(t0)| = {s0:.3g} rad/s, max |s| on [t0, t0+tf] = {smax:.3g} rad/s, "
            f"{sat_ms:.0f} saturated samples"
        )
    if exact0 and stays:
        verdict, reason = "reproduced", ""
    elif exact0:
        verdict = "reproduced in part"
        reason = (
            "s(t0) = 0 exactly (A from eq 14), but s leaves zero while the torque demand "
            "exceeds tau_max at the start (saturation, NOTES.md) and returns afterwards"
        )
    else:
        verdict, reason = "not reproduced", "s(t0) is not zero"
    return Claim(
        "no_reaching_phase",
        f"global sliding mode: s = 0 on [t0, t0+tf] (tolerance {S_TOL:g} rad/s)",
        verdict,
        "; ".join(lines),
        reason,
    )


def torque_limit(reports: Mapping[str, BagReport]) -> Claim:
    names = [n for n in ("rtvsmc", "atvsmc") if n in reports]
    if not names:
        return Claim("torque_limit", "torque within 50 N m", "not run", "")
    lines, ok = [], True
    for n in names:
        m = reports[n].metrics
        ok &= _worst(m.peak_tau) <= m.tau_max
        lines.append(f"{n}: peak |tau| = {_fmt(m.peak_tau, 'N m')} (tau_max {m.tau_max:g})")
    return Claim(
        "torque_limit",
        "the control torque never exceeds 50 N m",
        "reproduced" if ok else "not reproduced",
        "; ".join(lines),
        "" if ok else "a commanded torque exceeded tau_max",
    )


def smooth_input(reports: Mapping[str, BagReport]) -> Claim:
    names = [n for n in ("atvsmc", "anftsmc", "aitsmc") if n in reports]
    if "atvsmc" not in names or len(names) < 2:
        return Claim("smooth_input", "ATVSMC torque smoother than ANFTSMC/AITSMC", "not run", "")
    ci = {n: reports[n].metrics.chattering_index for n in names}
    lines = [f"{n}: chattering index {_fmt(ci[n], 'N m/s')}" for n in names]
    joints = range(len(ci["atvsmc"]))
    others = [n for n in names if n != "atvsmc"]
    beaten = [n for n in others if all(ci["atvsmc"][j] <= ci[n][j] for j in joints)]
    if len(beaten) == len(others):
        verdict, reason = "reproduced", ""
    elif beaten:
        verdict = "reproduced in part"
        reason = (
            f"ATVSMC is smoother than {', '.join(beaten)} but not than "
            f"{', '.join(n for n in others if n not in beaten)} on every joint"
        )
    else:
        verdict, reason = "not reproduced", "every other controller has a lower index on a joint"
    return Claim(
        "smooth_input",
        "the proposed ATVSMC gives a smooth torque, with less switching than ANFTSMC and "
        "AITSMC (chattering index = total variation of tau per second)",
        verdict,
        "; ".join(lines),
        reason,
    )


def ranking(window_reports: Mapping[str, BagReport], what: str) -> Claim:
    names = [n for n in ("atvsmc", "anftsmc", "aitsmc") if n in window_reports]
    key = f"{what}_ranking"
    if len(names) < 3:
        return Claim(key, f"{what.upper()} ranking ATVSMC < ANFTSMC < AITSMC", "not run", "")
    measured = {n: getattr(window_reports[n].metrics, what) for n in names}
    finite = all(math.isfinite(v) for n in names for v in measured[n][:2])
    lines, same = [], finite
    base = 0 if what == "iae" else 2  # column of joint 1 in PAPER_TABLE1
    for j in range(2):
        ours = sorted(names, key=lambda n: measured[n][j])  # noqa: B023 - sorted now
        paper = sorted(names, key=lambda n: PAPER_TABLE1[n][base + j])  # noqa: B023
        same &= ours == paper
        lines.append(
            f"joint {j + 1}: measured {' < '.join(ours)} "
            f"({', '.join(f'{n} {measured[n][j]:.3g}' for n in ours)}); "
            f"paper {' < '.join(paper)}"
        )
    if not finite:
        verdict, reason = "not reproduced", f"a measured {what.upper()} is not finite"
    elif what == "iae":
        verdict = "reproduced" if same else "not reproduced"
        reason = "" if same else "the measured order differs from Table 1"
    else:
        verdict = "reproduced in part" if same else "not reproduced"
        reason = (
            "ISV is reported as ∫tau² dt in SI units [N² m² s]; the paper's 0.1-0.5 values "
            "cannot be that quantity (NOTES.md), so only the order can be compared"
            + ("" if same else "; and the order differs")
        )
    return Claim(
        key,
        f"{what.upper()} over [0, tf]: ATVSMC lowest (Table 1)",
        verdict,
        "; ".join(lines),
        reason,
    )


def n_effect(reports: Mapping[str, BagReport]) -> Claim:
    names = [n for n in ("rtvsmc_n2", "rtvsmc_n3", "rtvsmc_n4", "rtvsmc") if n in reports]
    if len(names) < 2:
        return Claim("n_effect", "a bigger n converges faster", "not run", "")

    # time to |e1| < 0.1 rad (convergence rate, before tf), per joint
    def t_below(r: BagReport, thr: float = 0.1) -> float:
        tm = r.series.t - r.series.t0
        bad = np.any(np.abs(r.series.e1) >= thr, axis=1)
        idx = np.nonzero(bad)[0]
        return float(tm[idx[-1] + 1]) if idx.size and idx[-1] + 1 < tm.size else float(tm[0])

    times = [(reports[n], t_below(reports[n])) for n in names]
    lines = [f"{n}: |e1| < 0.1 rad from {t:.3f} s" for n, (_, t) in zip(names, times, strict=True)]
    ts = [t for _, t in times]
    mono = all(a >= b for a, b in zip(ts, ts[1:], strict=False))
    return Claim(
        "n_effect",
        "a bigger n gives a quicker convergence (figs 9-10; n = 2, 3, 4, 5)",
        "reproduced" if mono else "not reproduced",
        "; ".join(lines),
        "" if mono else "the time to reach 0.1 rad does not decrease with n",
    )


def gravity_form(reports: Mapping[str, BagReport]) -> Claim:
    names = [n for n in ("rtvsmc_physical", "atvsmc_physical") if n in reports]
    if not names:
        return Claim("gravity_form", "which gravity form the claims need", "not run", "")
    lines, fails = [], False
    for n in names:
        m = reports[n].metrics
        fails |= not _worst(m.max_e1_after_tf) < TOL
        lines.append(
            f"{n}: max |e1| after tf = {_fmt(m.max_e1_after_tf, 'rad')}, "
            f"saturated fraction {_fmt(m.saturated_fraction)}"
        )
    verdict = "reproduced" if fails else "not reproduced"
    return Claim(
        "gravity_form",
        "the paper's results need the gravity term as printed (cos q2): with the physical form "
        "(cos q1) and the +20 % plant, gravity alone needs more than tau_max on joint 1 (NOTES.md)",
        verdict,
        "; ".join(lines),
        "" if fails else "the physical form also met tf: the infeasibility argument did not bite",
    )


def adaptive_settles(reports: Mapping[str, BagReport]) -> Claim:
    r = reports.get("atvsmc")
    if r is None or "d0" not in r.series.fields:
        return Claim(
            "adaptive_settles", "the estimates settle to constants (fig 16)", "not run", ""
        )
    tm = r.series.t - r.series.t0
    last = tm >= tm[-1] - 1.0
    rel, rising = [], False
    for k in ("d0", "d1", "d2"):
        v = r.series.fields[k][:, 0]
        change = float(v[last][-1] - v[last][0])
        rising |= change > 0.0
        rel.append(abs(change) / max(abs(float(v[-1])), 1e-12))  # a rise or a fall
    finals = [float(r.series.fields[k][-1, 0]) for k in ("d0", "d1", "d2")]
    ok = all(x < 0.01 for x in rel)
    return Claim(
        "adaptive_settles",
        "the adaptive estimates d̂ converge to constants (fig 16; change < 1 % over the "
        "last second)",
        "reproduced" if ok else "not reproduced",
        f"final d̂ = {_fmt(finals)}, relative change over the last 1 s = {_fmt(rel)}",
        ""
        if ok
        else (
            "the estimates still grow: |s| never reaches exactly zero when sampled, so eqs "
            "61-63 keep integrating"
            if rising
            else "the estimates still change"
        ),
    )


def evaluate(reports: Mapping[str, BagReport], tf_window: Mapping[str, BagReport]) -> list[Claim]:
    """Every claim, in the order the report lists them."""
    return [
        prescribed_time(reports),
        no_reaching_phase(reports),
        torque_limit(reports),
        smooth_input(reports),
        ranking(tf_window, "iae"),
        ranking(tf_window, "isv"),
        n_effect(reports),
        adaptive_settles(reports),
        gravity_form(reports),
    ]

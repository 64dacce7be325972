"""Benchmark of the pure core: controller step and a 10 s paper-scenario run.

Every figure is printed beside a *baseline measured in the same run*: a plain, straightforward
numpy implementation of the same RTVSMC law and the same RK4 plant, written below (arrays,
``np.linalg``, no numba, no fusing), so the ratios do not depend on how busy the machine is.
The core is measured twice, in child processes: with numba (default) and with ``TVSMC_JIT=0``
(plain Python). Targets: controller step <= 20 µs, 10 s run (RK4 1e-4 s, 1 kHz) <= 0.3 s.

Run: ``PYTHONPATH=. python bench/bench_core.py`` (``--quick``: 2 s runs scaled to 10 s).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TARGET_STEP_US = 20.0
TARGET_RUN_S = 0.3


# --------------------------------------------------------------------------- the baseline
class BaselineArm:
    """The 2-link arm of eq 74, straightforward numpy (M, C q̇, G as arrays)."""

    def __init__(self, factor: float, gravity_form: str = "printed") -> None:
        self.m1, self.m2 = 4.0 * factor, 2.0 * factor
        self.J1, self.J2 = 0.2 * factor, 0.2 * factor
        self.L1, self.L2, self.g = 1.0, 0.5, 9.81
        self.physical = gravity_form == "physical"

    def M(self, q: np.ndarray) -> np.ndarray:
        m2, L1, L2 = self.m2, self.L1, self.L2
        c2 = np.cos(q[1])
        m11 = (self.m1 + m2) * L1**2 + m2 * L2**2 + 2 * m2 * L1 * L2 * c2 + self.J1
        m12 = m2 * L2**2 + m2 * L1 * L2 * c2
        return np.array([[m11, m12], [m12, m2 * L2**2 + self.J2]])

    def h(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        m2, L1, L2, g = self.m2, self.L1, self.L2, self.g
        hh = m2 * L1 * L2 * np.sin(q[1])
        cq = np.array([-hh * (2 * dq[0] * dq[1] + dq[1] ** 2), hh * dq[0] ** 2])
        qx = q[0] if self.physical else q[1]
        G = g * np.array(
            [
                (self.m1 + m2) * L1 * np.cos(qx) + m2 * L2 * np.cos(q[0] + q[1]),
                m2 * L2 * np.cos(q[0] + q[1]),
            ]
        )
        return cq + G

    def accel(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return np.linalg.solve(self.M(q), tau - self.h(q, dq))


def baseline_disturbance(t: float) -> np.ndarray:
    hf = 0.5 * np.sin(200 * np.pi * t)
    return np.array([2 * np.sin(t) + hf, np.cos(2 * t) + hf])


class BaselineRTVSMC:
    """RTVSMC (eqs 51-55) with the regularised horizon, fsat and smooth saturation, in numpy."""

    def __init__(self) -> None:
        self.model = BaselineArm(1.0)
        self.tf, self.n, self.p, self.delta = 1.0, 5.0, 5.0, 0.01
        self.K, self.eta, self.d = 120.0, 0.5, np.array([9.5, 2.2, 2.8])
        self.eps, self.rho, self.tau_max = 0.1, 0.7, 50.0
        self.A: np.ndarray | None = None

    def step(
        self,
        t: float,
        q: np.ndarray,
        dq: np.ndarray,
        qd: np.ndarray,
        dqd: np.ndarray,
        ddqd: np.ndarray,
    ) -> np.ndarray:
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise ValueError("non-finite input")
        e1, e2 = q - qd, dq - dqd
        T = max(self.tf - t, self.delta)
        chi = 1.0 if self.tf - t > self.delta else 0.0
        if self.A is None:
            self.A = e2 + self.n * e1 / T
        x = max((self.tf - t) / self.tf, 0.0)
        z = self.A * x**self.p if t < self.tf else np.zeros(2)
        dz = -(self.p / self.tf) * self.A * x ** (self.p - 1) if t < self.tf else np.zeros(2)
        s = e2 + self.n * e1 / T - z
        M0 = self.model.M(q)
        minv = np.linalg.norm(np.linalg.inv(M0), 2)
        gain = minv * (self.d[0] + self.d[1] * np.linalg.norm(q) + self.d[2] * dq @ dq)
        a = np.abs(s)
        sw = np.where(a > self.eps, np.sign(s), np.sign(s) * (a / self.eps) ** self.rho)
        v = (
            ddqd
            - self.n * e2 / T
            - chi * self.n * e1 / T**2
            + dz
            - self.K * s
            - (gain + self.eta) * sw
        )
        tau = M0 @ v + self.model.h(q, dq)
        out: np.ndarray = self.tau_max * tau / (np.abs(tau) + self.tau_max)
        return out


def baseline_reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a, b = np.exp(-t), np.exp(-4 * t)
    return (
        np.array([1.25 - 1.4 * a + 0.35 * b, 1.25 + a + 0.25 * b]),
        np.array([1.4 * a - 1.4 * b, -a - b]),
        np.array([-1.4 * a + 5.6 * b, a + 4 * b]),
    )


def baseline_run(duration: float) -> tuple[float, np.ndarray]:
    """The paper scenario with the baseline law and an RK4 numpy plant: (wall s, e1)."""
    plant, ctrl = BaselineArm(1.2), BaselineRTVSMC()
    q, dq = np.array([1.0, 1.5]), np.array([0.0, -2.0])
    h, n_sub = 1e-3, 10
    dt = h / n_sub
    N = int(round(duration / h))
    e1 = np.empty((N, 2))
    t0 = time.perf_counter()
    for k in range(N):
        t = k * 1_000_000 / 1e9
        qd, dqd, ddqd = baseline_reference(t)
        tau = np.clip(ctrl.step(t, q, dq, qd, dqd, ddqd), -50.0, 50.0)
        e1[k] = q - qd
        for j in range(n_sub):
            ts = (k * 1_000_000 + j * 100_000) / 1e9
            d0, dm, d1 = (
                baseline_disturbance(ts),
                baseline_disturbance(ts + dt / 2),
                baseline_disturbance(ts + dt),
            )
            k1q, k1w = dq, plant.accel(q, dq, tau + d0)
            k2q = dq + dt / 2 * k1w
            k2w = plant.accel(q + dt / 2 * k1q, k2q, tau + dm)
            k3q = dq + dt / 2 * k2w
            k3w = plant.accel(q + dt / 2 * k2q, k3q, tau + dm)
            k4q = dq + dt * k3w
            k4w = plant.accel(q + dt * k3q, k4q, tau + d1)
            q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            dq = dq + dt / 6 * (k1w + 2 * k2w + 2 * k3w + k4w)
    return time.perf_counter() - t0, e1


# ----------------------------------------------------------------------------- measuring
def _per_call_us(fn: Callable[[], object], n: int, repeat: int = 5) -> float:
    """Best-of-``repeat`` mean time of ``n`` calls [µs] (the least disturbed sample)."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def _best_wall(fn: Callable[[], object], repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def child(duration: float) -> dict[str, Any]:
    """All measurements of one process (JIT setting taken from the environment)."""
    from tvsmc_ros.core.controllers import RTVSMC, build_controller
    from tvsmc_ros.core.controllers.tvsmc import tvsmc_two_link_step
    from tvsmc_ros.core.integrators import rk4_two_link
    from tvsmc_ros.core.jit import JIT_ENABLED
    from tvsmc_ros.core.models import TwoLinkArm
    from tvsmc_ros.core.simulation import paper_scenario, run
    from tvsmc_ros.core.trajectories import PaperReference

    out: dict[str, Any] = {"jit": JIT_ENABLED}
    sc = paper_scenario(duration=duration)
    run("rtvsmc", paper_scenario(duration=0.01))  # compile / load the cache
    run("atvsmc", paper_scenario(duration=0.01))
    run("rtvsmc", paper_scenario(duration=0.01), fast=False)
    ref = PaperReference()
    q, dq = np.array([1.02, 1.48]), np.array([0.1, -1.9])
    qd, dqd, ddqd = ref.sample(0.3)
    n_calls = 20_000 if JIT_ENABLED else 5_000
    for mode in ("rtvsmc", "atvsmc"):
        c = build_controller(mode, TwoLinkArm.nominal())
        c.step(0.0, q, dq, qd, dqd, ddqd)
        k = [0]

        def step(c: Any = c, k: list[int] = k) -> None:
            k[0] += 1
            c.step(k[0] * 1e-3, q, dq, qd, dqd, ddqd)

        out[f"step_us_{mode}"] = _per_call_us(step, n_calls)
        if isinstance(c, RTVSMC):
            assert c._prm is not None  # the nominal 2-link arm
            args = (
                c._prm,
                q,
                dq,
                qd,
                dqd,
                ddqd,
                c.A,
                c._K,
                c._bounds(),
                c._rate,
                c._lam,
                c._cfgvec,
                0.3,
                0.0,
            )
            out["kernel_call_us"] = _per_call_us(
                functools.partial(tvsmc_two_link_step, *args), n_calls
            )
    base = BaselineRTVSMC()
    base.step(0.0, q, dq, qd, dqd, ddqd)
    out["step_us_baseline"] = _per_call_us(
        lambda: base.step(0.3, q, dq, qd, dqd, ddqd), n_calls // 2
    )
    repeat = 5 if JIT_ENABLED else 1
    out["run_s_default"] = _best_wall(lambda: run("rtvsmc", sc), repeat)
    out["run_s_generic"] = _best_wall(lambda: run("rtvsmc", sc, fast=False), repeat)
    out["run_s_atvsmc"] = _best_wall(lambda: run("atvsmc", sc), repeat)
    wall, e1_base = baseline_run(duration)
    out["run_s_baseline"] = wall
    e1_core = run("rtvsmc", sc).e1
    out["baseline_max_e1_difference"] = float(np.abs(e1_core - e1_base).max())
    # what the fast loop spends its time on
    N = sc.n_steps
    buf = np.empty((3, N, 2))

    def sample_all() -> None:  # what _simulate_fast does before the compiled loop
        for k in range(N):
            buf[0, k], buf[1, k], buf[2, k] = ref.sample((k * 1_000_000) / 1e9)

    out["ref_sampling_s"] = _best_wall(sample_all, repeat)
    prm, x = TwoLinkArm.true_plant().packed, np.array([1.0, 1.5, 0.0, -2.0])
    rk4_two_link(prm, 1.0, x, 0, 100_000, 10, 1.0, 1.0)
    out["plant_rk4_only_s"] = _best_wall(
        lambda: rk4_two_link(prm, 1.0, x, 0, 100_000, 10 * N, 1.0, 1.0), repeat
    )
    out["n_steps"] = N
    return out


def _spawn(jit: bool, duration: float) -> dict[str, Any]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH", "")) if p)
    env["TVSMC_JIT"] = "1" if jit else "0"
    res = subprocess.run(
        [sys.executable, __file__, "--child", str(duration)],
        env=env,
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
    )
    if res.returncode != 0:
        raise SystemExit(f"bench child failed:\n{res.stderr}")
    result: dict[str, Any] = json.loads(res.stdout.splitlines()[-1])
    return result


def report(r: dict[str, Any], scale: float, label: str) -> None:
    """Print one process's figures with ratios against its own baseline."""
    b_step, b_run = r["step_us_baseline"], r["run_s_baseline"] * scale
    print(f"\n== core {label} (numba {'on' if r['jit'] else 'off'}) ==")
    print(f"{'':38s}{'core':>12s}{'baseline':>12s}{'speed-up':>10s}  target")
    for mode in ("rtvsmc", "atvsmc"):
        us = r[f"step_us_{mode}"]
        ok = "ok" if us <= TARGET_STEP_US else "MISSED"
        print(
            f"controller step {mode} [µs]{'':13s}{us:12.2f}{b_step:12.2f}"
            f"{b_step / us:9.1f}x  <= {TARGET_STEP_US:g} {ok}"
        )
    for key, name in (
        ("run_s_default", "10 s run, simulate() default [s]"),
        ("run_s_generic", "10 s run, generic step/advance [s]"),
        ("run_s_atvsmc", "10 s run, ATVSMC default [s]"),
    ):
        s = r[key] * scale
        ok = "ok" if s <= TARGET_RUN_S else "MISSED"
        print(f"{name:38s}{s:12.3f}{b_run:12.3f}{b_run / s:9.1f}x  <= {TARGET_RUN_S:g} {ok}")
    print(
        f"baseline vs core, max |Δe1| over the run: {r['baseline_max_e1_difference']:.2e} rad "
        "(same law and plant; not bit-identical: different operation order)"
    )
    if r["jit"]:
        total = r["run_s_default"]
        ref_s, rk4_s = r["ref_sampling_s"], r["plant_rk4_only_s"]
        rest = max(total - ref_s - rk4_s, 0.0)
        print(
            f"where the default 10 s run goes (parts timed separately, best of 5): RK4 "
            f"plant alone {rk4_s * scale:.3f} s ({100 * rk4_s / total:.0f} %: 40 "
            f"accelerations + 30 sin/cos per ms), reference sampling in Python "
            f"{ref_s * scale:.3f} s ({100 * ref_s / total:.0f} %), compiled controller + "
            f"recording (by difference) {rest * scale:.3f} s ({100 * rest / total:.0f} %)"
        )
        k = r["kernel_call_us"]
        print(
            f"where a controller step goes: the compiled kernel call {k:.2f} µs "
            f"({100 * k / r['step_us_rtvsmc']:.0f} %, mostly numba's argument unboxing of 14 "
            "arguments), the rest is Python: argument checks, the ControllerOutput, dict"
        )
    else:
        print(
            "without numba every kernel runs as plain Python on scalars: the RK4 plant "
            "(10 substeps x 4 stages per ms) bounds the run; use numba for the targets"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 s runs, scaled to 10 s")
    ap.add_argument("--child", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        print(json.dumps(child(args.child)))
        return
    duration = 2.0 if args.quick else 10.0
    scale = 10.0 / duration
    print(
        f"bench_core: paper scenario, RTVSMC, RK4 1e-4 s, 1 kHz control; "
        f"{'2 s runs x5' if args.quick else '10 s runs'}; best of repeats; "
        f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}"
    )
    with_jit = _spawn(True, duration)
    report(with_jit, scale, "with numba")
    no_jit = _spawn(False, min(duration, 2.0))
    report(no_jit, 10.0 / min(duration, 2.0), "without numba (2 s runs x5)")


if __name__ == "__main__":
    main()

"""Offline closed loop of R independent runs at once: the discrete-time loop of ``simulate``,
vectorised across runs.

Loop for k = 0 .. N-1 (t_k = k h, integer ns, as in :mod:`tvsmc_ros.core.simulation`):
  1. measure (q_k, q̇_k) of every run, shape (R, 2) each; reference at t_k (common to all runs);
  2. τ_cmd,k = one batched law step for all runs (:mod:`tvsmc_ros.core.batch_laws`);
  3. every run's plant applies clip(τ_cmd,k) over [t_k, t_k + h) with RK4 substeps
     (:func:`~tvsmc_ros.core.batch_plant.batch_rk4`: per-run masses, inertias and lengths,
     per-run scale of the eq 77 disturbance).
Each step is one array operation per term for all runs. Run r is the run ``simulate`` produces
for :meth:`BatchScenario.run_scenario` ``(r)`` (``test_batch.py`` checks it to 1e-9 rad).

Instead of storing the (N, R, 2) time series, the loop accumulates per-run metrics online with
the integration rules of :mod:`tvsmc_ros.core.metrics` over the window [t_0, t_{N-1}]:
IAE = ∫|e1| dt of the linear interpolant [rad s] (also over [t0 + tf, t_{N-1}] alone),
ISV = ∫τ_cmd² dt under the zero-order hold
[N² m² s], the largest |e1| over samples with t >= t0 + tf [rad], the settling time into
|e1| < tol on both joints [s], and the peak |τ_cmd| [N m]. ``record=True`` also keeps the
series (tests, small batches).

A run whose command or state becomes non-finite is marked diverged (``simulate`` would raise
at that sample); from then on its state is held at zero so it cannot poison the arithmetic, and
its metrics are reported as inf (IAE, ISV, errors) or NaN (settling time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.batch_laws import build_batch_law
from tvsmc_ros.core.batch_plant import arm_constants, batch_rk4
from tvsmc_ros.core.config import ConfigError, one_of, positive
from tvsmc_ros.core.disturbance import Disturbance
from tvsmc_ros.core.models import GRAVITY_FORMS, TwoLinkArm, TwoLinkParams
from tvsmc_ros.core.plant import Plant
from tvsmc_ros.core.simulation import Scenario
from tvsmc_ros.core.trajectories import PaperReference, Reference

FloatArray = NDArray[np.float64]

#: Names of the columns of :attr:`BatchScenario.params` (as ``TwoLinkParams.as_array``).
PARAM_COLUMNS = ("m1", "m2", "L1", "L2", "J1", "J2", "g", "gx")


@dataclass(frozen=True)
class PerturbedScenario(Scenario):
    """A :class:`Scenario` whose true plant has arbitrary parameters (one Monte Carlo run).

    ``plant_params`` replaces the single ``plant_factor`` of eq 76 (which is then unused):
    every mass, inertia and length of the true arm is given. Its gravity form must be the
    scenario's.
    """

    plant_params: TwoLinkParams = field(default_factory=lambda: TwoLinkParams().perturbed(1.2))

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.plant_params, TwoLinkParams):
            raise ConfigError("plant_params", self.plant_params, "must be a TwoLinkParams")
        if self.plant_params.gravity_form != self.gravity_form:
            raise ConfigError(
                "plant_params.gravity_form",
                self.plant_params.gravity_form,
                f"must equal the scenario's gravity_form {self.gravity_form!r}",
            )

    def make_plant(self) -> Plant:
        """The true plant with ``plant_params``, the scaled eq 77 disturbance and q0, q̇0."""
        return Plant(
            TwoLinkArm(self.plant_params),
            Disturbance(enabled=self.disturbance_scale > 0, scale=self.disturbance_scale),
            step_ns=self.step_ns,
            effort_limit=self.effort_limit,
            q0=self.q0,
            dq0=self.dq0,
        )


def _array(name: str, value: Any, shape: tuple[int, ...]) -> FloatArray:
    """A finite float64 copy of ``value`` with the given shape."""
    a = np.array(value, dtype=np.float64)
    if a.shape != shape:
        raise ConfigError(name, f"array of shape {a.shape}", f"must have shape {shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(name, "non-finite entries", "must be finite")
    return a


@dataclass(frozen=True, eq=False)
class BatchScenario:
    """R runs sharing reference, timing and actuator limit, each with its own plant and start.

    Attributes
    ----------
    params : ndarray, shape (R, 8)
        True-plant parameters per run, columns :data:`PARAM_COLUMNS` (kg, kg, m, m, kg m^2,
        kg m^2, m/s^2, gravity flag); masses, lengths and inertias > 0.
    dist_scale : ndarray, shape (R,)
        Scale of the eq 77 disturbance per run (>= 0; 1 = the paper).
    q0, dq0 : ndarray, shape (R, 2)
        Initial joint angles [rad] and velocities [rad/s] per run.
    gravity_form : str
        ``printed`` or ``physical``, for every plant and the controller's nominal model.
    duration, control_period, plant_step : float
        Simulated time, control period h and RK4 step [s] (rules of :class:`Scenario`).
    effort_limit : float
        Actuator clip [N m].
    reference : Reference
        2-joint reference, common to all runs.
    """

    params: FloatArray
    dist_scale: FloatArray
    q0: FloatArray
    dq0: FloatArray
    gravity_form: str = "printed"
    duration: float = 10.0
    control_period: float = 1e-3
    plant_step: float = 1e-4
    effort_limit: float = 50.0
    reference: Reference = field(default_factory=PaperReference)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        p = np.array(self.params, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 8 or p.shape[0] < 1:
            raise ConfigError("params", f"array of shape {p.shape}", "must have shape (R, 8)")
        R = p.shape[0]
        p = _array("params", p, (R, 8))
        one_of("gravity_form", self.gravity_form, GRAVITY_FORMS)
        if np.any(p[:, :6] <= 0.0):
            raise ConfigError("params", "a mass, length or inertia <= 0", "must be > 0")
        if np.any(p[:, 6] < 0.0):
            raise ConfigError("params", "g < 0", "must be >= 0")
        gx = 1.0 if self.gravity_form == "physical" else 0.0
        if np.any(p[:, 7] != gx):
            raise ConfigError(
                "params",
                "gravity flag column",
                f"must be {gx:g} for gravity_form {self.gravity_form!r}",
            )
        set_(self, "params", p)
        ds = _array("dist_scale", self.dist_scale, (R,))
        if np.any(ds < 0.0):
            raise ConfigError("dist_scale", "a negative scale", "must be >= 0")
        set_(self, "dist_scale", ds)
        set_(self, "q0", _array("q0", self.q0, (R, 2)))
        set_(self, "dq0", _array("dq0", self.dq0, (R, 2)))
        self.base()  # validates timing, limit and reference with Scenario's rules

    @property
    def n_runs(self) -> int:
        """R."""
        return int(self.params.shape[0])

    def base(self) -> Scenario:
        """The common part as a :class:`Scenario` (nominal plant and start of the paper)."""
        return Scenario(
            name="batch",
            gravity_form=self.gravity_form,
            duration=self.duration,
            control_period=self.control_period,
            plant_step=self.plant_step,
            effort_limit=self.effort_limit,
            reference=self.reference,
        )

    def run_scenario(self, r: int) -> PerturbedScenario:
        """Run ``r`` as a stand-alone scenario for :func:`~tvsmc_ros.core.simulation.simulate`."""
        if not 0 <= r < self.n_runs:
            raise IndexError(f"run {r} outside 0..{self.n_runs - 1}")
        m1, m2, L1, L2, J1, J2, g, _ = (float(x) for x in self.params[r])
        prm = TwoLinkParams(
            m1=m1, m2=m2, L1=L1, L2=L2, J1=J1, J2=J2, g=g, gravity_form=self.gravity_form
        )
        return PerturbedScenario(
            name=f"run{r}",
            gravity_form=self.gravity_form,
            plant_factor=1.0,
            disturbance_scale=float(self.dist_scale[r]),
            q0=tuple(self.q0[r]),
            dq0=tuple(self.dq0[r]),
            duration=self.duration,
            control_period=self.control_period,
            plant_step=self.plant_step,
            effort_limit=self.effort_limit,
            reference=self.reference,
            plant_params=prm,
        )

    def subset(self, index: slice | NDArray[np.intp]) -> BatchScenario:
        """The runs selected by ``index`` (a slice or an index array), same common part."""
        return replace(
            self,
            params=self.params[index],
            dist_scale=self.dist_scale[index],
            q0=self.q0[index],
            dq0=self.dq0[index],
        )


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Per-run metrics of one batched closed loop (window [t_0, t_{N-1}]).

    Attributes
    ----------
    mode : str
        Controller mode.
    tf, tol : float
        Evaluation horizon after t0 [s] and error tolerance [rad].
    iae : (R, 2) ∫|e1| dt [rad s]
    iae_after_tf : (R, 2) ∫|e1| dt over [t0 + tf, t_{N-1}] [rad s] (tf on the sample grid;
        0 when the run ends before t0 + tf)
    isv : (R, 2) ∫τ_cmd² dt, zero-order hold [N² m² s]
    max_e1_after_tf : (R, 2) largest |e1| over samples with t >= t0 + tf [rad]
    settle_time : (R,) time from t0 of the first sample of the final run of samples with
        |e1| < tol on both joints [s]; NaN when the last sample is not inside
    peak_tau : (R, 2) largest |τ_cmd| [N m]
    e1_final : (R, 2) e1 at the last sample t_{N-1} [rad]
    diverged : (R,) bool, the state or command became non-finite
    diverged_at : (R,) sample time of the divergence [s] (NaN when not diverged)
    series : dict or None
        With ``record=True``: ``t`` (N,), ``q``, ``dq``, ``e1``, ``tau_cmd`` (N, R, 2).
    """

    mode: str
    tf: float
    tol: float
    iae: FloatArray
    iae_after_tf: FloatArray
    isv: FloatArray
    max_e1_after_tf: FloatArray
    settle_time: FloatArray
    peak_tau: FloatArray
    e1_final: FloatArray
    diverged: NDArray[np.bool_]
    diverged_at: FloatArray
    series: dict[str, FloatArray] | None = None

    @property
    def n_runs(self) -> int:
        """R."""
        return int(self.iae.shape[0])

    @property
    def met_tf(self) -> NDArray[np.bool_]:
        """(R,) bool: not diverged and |e1| < tol on both joints at every sample t >= t0 + tf."""
        met: NDArray[np.bool_] = ~self.diverged & np.all(self.max_e1_after_tf < self.tol, axis=1)
        return met

    #: Per-run array fields (concatenated by :func:`concat_results`).
    ARRAYS = (
        "iae",
        "iae_after_tf",
        "isv",
        "max_e1_after_tf",
        "settle_time",
        "peak_tau",
        "e1_final",
        "diverged",
        "diverged_at",
    )


def concat_results(parts: list[BatchResult]) -> BatchResult:
    """The runs of several results of the same mode, tf and tol, in the given order."""
    if not parts:
        raise ValueError("no results to concatenate")
    head = parts[0]
    for p in parts[1:]:
        if (p.mode, p.tf, p.tol) != (head.mode, head.tf, head.tol):
            raise ValueError("results differ in mode, tf or tol")
    arrays = {
        name: np.concatenate([getattr(p, name) for p in parts]) for name in BatchResult.ARRAYS
    }
    return BatchResult(mode=head.mode, tf=head.tf, tol=head.tol, series=None, **arrays)


def _segment_iae(a: FloatArray, b: FloatArray, dt: float) -> FloatArray:
    """∫|y| over one segment of the linear interpolant from a to b, length dt [rad s]
    (the rule of ``metrics._abs_linear_integral``: split at a zero crossing)."""
    y0 = np.abs(a)
    y1 = np.abs(b)
    total = y0 + y1
    same = np.sign(a) * np.sign(b) >= 0.0
    crossing = np.where(total > 0.0, (y0 * y0 + y1 * y1) / np.where(total > 0.0, total, 1.0), 0.0)
    return np.where(same, 0.5 * total, 0.5 * crossing) * dt


def default_tf(config: Any) -> float:
    """The evaluation horizon when none is given: the law's own ``tf`` if it has one, else 1 s
    (the paper's tf)."""
    tf = getattr(config, "tf", None)
    return float(tf) if tf is not None else 1.0


def simulate_batch(
    batch: BatchScenario,
    mode: str,
    config: Any = None,
    *,
    tf: float | None = None,
    tol: float = 1e-2,
    record: bool = False,
) -> BatchResult:
    """Run the controller ``mode`` on every run of ``batch`` and return per-run metrics.

    Parameters
    ----------
    batch : BatchScenario
        The R runs.
    mode : str
        ``rtvsmc``, ``atvsmc``, ``ctpd``, ``anftsmc`` or ``aitsmc``.
    config : config object or mapping, optional
        Controller options, as for ``build_controller`` (default: the paper's).
    tf : float, optional
        Horizon after t0 from which |e1| < tol is required [s]; default :func:`default_tf`.
    tol : float
        Error tolerance [rad] (> 0).
    record : bool
        Also return the series (memory N·R·2·8 bytes per field: small batches only).

    Returns
    -------
    BatchResult
        Per-run metrics (and series when recorded).
    """
    base = batch.base()
    nominal = TwoLinkParams(gravity_form=batch.gravity_form)
    R = batch.n_runs
    law = build_batch_law(mode, nominal, R, config)
    tf_v = positive("tf", default_tf(law.config) if tf is None else tf)
    tol_v = positive("tol", tol)
    N = base.n_steps
    h_ns = base.period_ns
    step_ns = base.step_ns
    n_sub = h_ns // step_ns
    lim = float(batch.effort_limit)
    physical = batch.gravity_form == "physical"
    c_plant = arm_constants(batch.params)
    scale = batch.dist_scale.copy()
    sample = batch.reference.sample
    q1 = batch.q0[:, 0].copy()
    q2 = batch.q0[:, 1].copy()
    w1 = batch.dq0[:, 0].copy()
    w2 = batch.dq0[:, 1].copy()
    iae = np.zeros((2, R))
    iae_tf = np.zeros((2, R))
    isv = np.zeros((2, R))
    mx = np.zeros((2, R))
    peak = np.zeros((2, R))
    k_out = np.full(R, -1, dtype=np.int64)
    diverged = np.zeros(R, dtype=bool)
    div_at = np.full(R, math.nan)
    prev1 = prev2 = np.zeros(R)
    t_prev = 0.0
    cmd_prev: tuple[FloatArray, FloatArray] | None = None
    t_samples = np.empty(N)
    series: dict[str, FloatArray] | None = None
    if record:
        series = {name: np.empty((N, R, 2)) for name in ("q", "dq", "e1", "tau_cmd")}
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for k in range(N):
            t_ns = k * h_ns
            tk = t_ns / 1e9
            t_samples[k] = tk
            qd, dqd, ddqd = sample(tk)
            ref = (
                float(qd[0]),
                float(qd[1]),
                float(dqd[0]),
                float(dqd[1]),
                float(ddqd[0]),
                float(ddqd[1]),
            )
            cmd1, cmd2 = law.step(tk, q1, q2, w1, w2, ref)
            bad = ~np.isfinite(cmd1 + cmd2 + q1 + q2 + w1 + w2)
            if bad.any():
                new = bad & ~diverged
                diverged |= bad
                div_at[new] = tk
                for a in (cmd1, cmd2, q1, q2, w1, w2):
                    a[bad] = 0.0
            e11 = q1 - ref[0]
            e12 = q2 - ref[1]
            if series is not None:
                series["q"][k] = np.stack([q1, q2], axis=1)
                series["dq"][k] = np.stack([w1, w2], axis=1)
                series["e1"][k] = np.stack([e11, e12], axis=1)
                series["tau_cmd"][k] = np.stack([cmd1, cmd2], axis=1)
            if k > 0 and cmd_prev is not None:
                dt = tk - t_prev
                seg1 = _segment_iae(prev1, e11, dt)
                seg2 = _segment_iae(prev2, e12, dt)
                iae[0] += seg1
                iae[1] += seg2
                if t_prev >= law.t0 + tf_v:  # type: ignore[operator]
                    iae_tf[0] += seg1
                    iae_tf[1] += seg2
                isv[0] += cmd_prev[0] * cmd_prev[0] * dt
                isv[1] += cmd_prev[1] * cmd_prev[1] * dt
            if tk >= law.t0 + tf_v:  # type: ignore[operator]  # armed at k = 0
                np.maximum(mx[0], np.abs(e11), out=mx[0])
                np.maximum(mx[1], np.abs(e12), out=mx[1])
            np.maximum(peak[0], np.abs(cmd1), out=peak[0])
            np.maximum(peak[1], np.abs(cmd2), out=peak[1])
            out = ~(np.abs(e11) < tol_v) | ~(np.abs(e12) < tol_v)
            k_out[out] = k
            prev1, prev2, t_prev, cmd_prev = e11, e12, tk, (cmd1, cmd2)
            u1 = np.minimum(np.maximum(cmd1, -lim), lim)
            u2 = np.minimum(np.maximum(cmd2, -lim), lim)
            q1, q2, w1, w2 = batch_rk4(
                c_plant, physical, scale, q1, q2, w1, w2, t_ns, step_ns, n_sub, u1, u2
            )
    t0 = float(law.t0 if law.t0 is not None else 0.0)
    settle = np.where(k_out < 0, t_samples[0] - t0, math.nan)
    inside = (k_out >= 0) & (k_out < N - 1)
    settle[inside] = t_samples[k_out[inside] + 1] - t0
    if not np.any(t_samples >= t0 + tf_v):
        mx[:] = math.nan
    e_final = np.stack([prev1, prev2], axis=1)
    res = {
        "iae": iae.T.copy(),
        "iae_after_tf": iae_tf.T.copy(),
        "isv": isv.T.copy(),
        "max_e1_after_tf": mx.T.copy(),
        "peak_tau": peak.T.copy(),
        "e1_final": e_final,
    }
    for name in res:
        res[name][diverged] = math.inf
    settle[diverged] = math.nan
    if series is not None:
        series["t"] = t_samples
    return BatchResult(
        mode=law.mode,
        tf=tf_v,
        tol=tol_v,
        settle_time=settle,
        diverged=diverged,
        diverged_at=div_at,
        series=series,
        **res,
    )

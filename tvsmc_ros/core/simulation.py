"""Offline closed-loop simulation: the same discrete-time loop the ROS graph runs in lockstep.

Loop for k = 0 .. N-1 (t_k = k h, h = control period, integer ns):
  1. measure (q_k, q̇_k) at t_k; reference (q_d, q̇_d, q̈_d)(t_k);
  2. τ_cmd,k = controller.step(t_k, ...);
  3. the plant applies clip(τ_cmd,k) over [t_k, t_k + h) (zero-order hold) with RK4 substeps.
The plant node publishes sample k, waits for the command stamped t_k and then does step 3, so a
lockstep ROS run and this function produce the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.config import ConfigError, cap, non_negative, one_of, positive, vector
from tvsmc_ros.core.controllers import Controller, build_controller
from tvsmc_ros.core.controllers.tvsmc import (
    ATVSMC,
    RTVSMC,
    STEP_BAD_INPUT,
    STEP_BAD_TORQUE,
    STEP_OK,
    TVSMCConfig,
    tvsmc_two_link_step,
)
from tvsmc_ros.core.disturbance import Disturbance
from tvsmc_ros.core.integrators import rk4_two_link
from tvsmc_ros.core.jit import JIT_ENABLED, njit
from tvsmc_ros.core.models import GRAVITY_FORMS, TwoLinkArm
from tvsmc_ros.core.plant import Plant
from tvsmc_ros.core.sliding_surface import forcing_coefficient
from tvsmc_ros.core.timebase import to_ns
from tvsmc_ros.core.trajectories import PaperReference, Reference

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Scenario:
    """Everything but the controller: plant, disturbance, reference, initial state, timing.

    Attributes
    ----------
    gravity_form : "printed" (the paper's eq 74, default) or "physical"
    plant_factor : the true plant's mass/inertia factor (eq 76: 1.2)
    disturbance_scale : eq 77 times this (0 = off)
    q0, dq0 : initial state [rad], [rad/s] (paper: [1, 1.5], [0, -2])
    duration : simulated time [s]
    control_period : controller sample period h [s] (1 kHz default)
    plant_step : RK4 step [s] (1e-4 s default; must divide h)
    effort_limit : actuator clip in the plant [N m]
    """

    name: str = "paper"
    gravity_form: str = "printed"
    plant_factor: float = 1.2
    disturbance_scale: float = 1.0
    q0: tuple[float, ...] = (1.0, 1.5)
    dq0: tuple[float, ...] = (0.0, -2.0)
    duration: float = 10.0
    control_period: float = 1e-3
    plant_step: float = 1e-4
    effort_limit: float = 50.0
    reference: Reference = field(default_factory=PaperReference)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError("name", self.name, "must be a non-empty string")
        one_of("gravity_form", self.gravity_form, GRAVITY_FORMS)
        set_(self, "plant_factor", positive("plant_factor", self.plant_factor))
        set_(self, "disturbance_scale", non_negative("disturbance_scale", self.disturbance_scale))
        set_(self, "q0", vector("q0", self.q0, length=2))
        set_(self, "dq0", vector("dq0", self.dq0, length=2))
        set_(self, "duration", positive("duration", self.duration))
        set_(self, "control_period", positive("control_period", self.control_period))
        set_(self, "plant_step", positive("plant_step", self.plant_step))
        h_ns = to_ns(self.control_period)
        step_ns = to_ns(self.plant_step)
        if h_ns < 1 or abs(h_ns - self.control_period * 1e9) > 1e-3:
            raise ConfigError(
                "control_period", self.control_period, "must be a whole number of ns (>= 1 ns)"
            )
        if step_ns < 1 or abs(step_ns - self.plant_step * 1e9) > 1e-3:
            raise ConfigError(
                "plant_step", self.plant_step, "must be a whole number of ns (>= 1 ns)"
            )
        if h_ns % step_ns != 0:
            raise ConfigError("plant_step", self.plant_step, "must divide control_period")
        if self.duration < self.control_period:
            raise ConfigError("duration", self.duration, "must be >= control_period")
        set_(self, "effort_limit", cap("effort_limit", self.effort_limit))
        ref = self.reference
        if getattr(ref, "n_joints", None) != 2 or not callable(getattr(ref, "sample", None)):
            raise ConfigError("reference", ref, "must be a 2-joint reference with sample(t)")

    @property
    def period_ns(self) -> int:
        return to_ns(self.control_period)

    @property
    def step_ns(self) -> int:
        return to_ns(self.plant_step)

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.control_period))

    def nominal_model(self) -> TwoLinkArm:
        """M0, C0, G0 for the controller (same gravity form as the plant)."""
        return TwoLinkArm.nominal(self.gravity_form)

    def make_plant(self) -> Plant:
        return Plant(
            TwoLinkArm.true_plant(self.gravity_form, self.plant_factor),
            Disturbance(enabled=self.disturbance_scale > 0, scale=self.disturbance_scale),
            step_ns=self.step_ns,
            effort_limit=self.effort_limit,
            q0=self.q0,
            dq0=self.dq0,
        )

    def with_options(self, **changes: Any) -> Scenario:
        return replace(self, **changes)


def paper_scenario(**changes: Any) -> Scenario:
    """Section 3: +20 % plant, eq 77 disturbance, eq 75 reference, q(0)=[1,1.5], q̇(0)=[0,-2]."""
    return Scenario(**changes)


def ideal_scenario(**changes: Any) -> Scenario:
    """Theorem 1 check: true plant = model, no disturbance, no actuator limit."""
    base: dict[str, Any] = {
        "name": "ideal",
        "plant_factor": 1.0,
        "disturbance_scale": 0.0,
        "effort_limit": math.inf,
    }
    base.update(changes)
    return Scenario(**base)


@dataclass
class SimResult:
    """Time series of a closed-loop run, one row per control sample t_k (units as named).

    t [s]; q, qd [rad]; dq, dqd [rad/s]; ddqd [rad/s^2]; e1 [rad]; e2, s, z [rad/s];
    tau_unsat, tau_cmd, tau_applied [N m]; saturated (bool); scalars: name -> (N,) array
    (e.g. ``delta``, ``d0``, ``d1``, ``d2``, ``t_manoeuvre``). ``q_final``, ``dq_final``: the
    state at t_N = N h.
    """

    t: FloatArray
    q: FloatArray
    dq: FloatArray
    qd: FloatArray
    dqd: FloatArray
    ddqd: FloatArray
    e1: FloatArray
    e2: FloatArray
    s: FloatArray
    z: FloatArray
    tau_unsat: FloatArray
    tau_cmd: FloatArray
    tau_applied: FloatArray
    saturated: NDArray[np.bool_]
    scalars: dict[str, FloatArray]
    q_final: FloatArray
    dq_final: FloatArray
    mode: str = ""


#: The per-joint (N, n) series of a :class:`SimResult`, in the order the loops fill them.
ROW_FIELDS = (
    "q",
    "dq",
    "qd",
    "dqd",
    "ddqd",
    "e1",
    "e2",
    "s",
    "z",
    "tau_unsat",
    "tau_cmd",
    "tau_applied",
)


@njit
def _fast_loop(
    prm_ctrl: FloatArray,
    prm_plant: FloatArray,
    dist_scale: float,
    x0: FloatArray,
    h_ns: int,
    step_ns: int,
    effort_limit: float,
    ref: FloatArray,
    state: FloatArray,
    A: FloatArray,
    K: FloatArray,
    bounds: FloatArray,
    rate: FloatArray,
    lam: FloatArray,
    cfg: FloatArray,
    adapt_dt_max: float,
    rows: FloatArray,
    sat: NDArray[np.bool_],
    scal: FloatArray,
) -> tuple[int, int, FloatArray]:
    """The whole closed loop of :func:`simulate` for RTVSMC/ATVSMC on the 2-link plant, compiled.

    Runs exactly what the generic loop runs (``Controller.step`` = arming + the
    :func:`~tvsmc_ros.core.controllers.tvsmc.tvsmc_two_link_step` kernel, then
    ``Plant.advance`` = clip + :func:`~tvsmc_ros.core.integrators.rk4_two_link`), in the same
    floating-point order, writing into the preallocated ``rows`` (12, N, 2) in the order of
    ``ROW_FIELDS``, ``sat`` (N, 2) and ``scal`` (N, 5): Δ, d0, d1, d2, t - t0. ``ref`` (3, N, 2)
    holds q_d, q̇_d, q̈_d sampled by the reference's own ``sample``. ``state`` = [t0, armed,
    rearm pending, t_prev, has t_prev] is read and written back; so are ``A``, ``bounds``
    (d̂ for ATVSMC) and ``rate``. Returns (status, sample index, final state x); status 1 = a
    non-finite input, 2 = a non-finite torque (the caller raises what ``step`` would raise).
    """
    N = ref.shape[1]
    n_sub = h_ns // step_ns
    x = x0.copy()
    t0 = state[0]
    armed = state[1] > 0.5
    rearm = state[2] > 0.5
    t_prev = state[3]
    has_prev = state[4] > 0.5
    adaptive = cfg[12] > 0.5
    b = bounds.copy()
    r = rate.copy()
    status = STEP_OK
    k_end = N
    for k in range(N):
        t_ns = k * h_ns
        tk = t_ns / 1e9
        q = np.empty(2)
        dq = np.empty(2)
        q[0] = x[0]
        q[1] = x[1]
        dq[0] = x[2]
        dq[1] = x[3]
        qd = ref[0, k]
        dqd = ref[1, k]
        ddqd = ref[2, k]
        if not armed or rearm:
            for i in range(2):
                if not (
                    math.isfinite(q[i])
                    and math.isfinite(dq[i])
                    and math.isfinite(qd[i])
                    and math.isfinite(dqd[i])
                    and math.isfinite(ddqd[i])
                ):
                    status = STEP_BAD_INPUT
                    break
            if status != STEP_OK:
                k_end = k
                break
            t0 = tk
            armed = True
            rearm = False
            for i in range(2):
                A[i] = forcing_coefficient(q[i] - qd[i], dq[i] - dqd[i], cfg[1], cfg[0], cfg[3])
        adapt_step = 0.0
        if adaptive and has_prev:
            dt = tk - t_prev
            if dt > 0.0:
                adapt_step = min(dt, adapt_dt_max)
        t_rel = tk - t0
        st, res, sk, aux = tvsmc_two_link_step(
            prm_ctrl, q, dq, qd, dqd, ddqd, A, K, b, r, lam, cfg, t_rel, adapt_step
        )
        if st == STEP_BAD_INPUT:
            status = st
            k_end = k
            break
        if adaptive:
            for i in range(3):
                b[i] = aux[1 + i]
                r[i] = aux[4 + i]
        t_prev = tk
        has_prev = True
        if st == STEP_BAD_TORQUE:
            status = st
            k_end = k
            break
        for i in range(2):
            rows[0, k, i] = q[i]
            rows[1, k, i] = dq[i]
            rows[2, k, i] = qd[i]
            rows[3, k, i] = dqd[i]
            rows[4, k, i] = ddqd[i]
            for j in range(6):
                rows[5 + j, k, i] = res[2 + j if j < 4 else j - 4, i]
            sat[k, i] = sk[i]
        scal[k, 0] = aux[0]
        scal[k, 1] = aux[1]
        scal[k, 2] = aux[2]
        scal[k, 3] = aux[3]
        scal[k, 4] = t_rel
        u1 = min(max(res[1, 0], -effort_limit), effort_limit)
        u2 = min(max(res[1, 1], -effort_limit), effort_limit)
        rows[11, k, 0] = u1
        rows[11, k, 1] = u2
        x = rk4_two_link(prm_plant, dist_scale, x, t_ns, step_ns, n_sub, u1, u2)
    state[0] = t0
    state[1] = 1.0 if armed else 0.0
    state[2] = 1.0 if rearm else 0.0
    state[3] = t_prev
    state[4] = 1.0 if has_prev else 0.0
    for i in range(3):
        bounds[i] = b[i]
        rate[i] = r[i]
    return status, k_end, x


def fast_path_applies(scenario: Scenario, controller: Controller) -> bool:
    """True when :func:`simulate` can run the compiled loop: a built-in RTVSMC/ATVSMC (not a
    subclass) on the nominal :class:`TwoLinkArm` with a 2-joint reference."""
    return (
        type(controller) in (RTVSMC, ATVSMC)
        and type(controller.model) is TwoLinkArm
        and getattr(scenario.reference, "n_joints", None) == 2
    )


def simulate(scenario: Scenario, controller: Controller, *, fast: bool | None = None) -> SimResult:
    """Run ``controller`` on ``scenario`` and return the sampled time series.

    Parameters
    ----------
    scenario : Scenario
        Plant, disturbance, reference, initial state and timing.
    controller : Controller
        Stepped once per control period; its state (t0, A, d̂, ...) is advanced in place.
    fast : bool, optional
        ``None`` (default): use the compiled loop (:func:`_fast_loop`) when numba is active
        and :func:`fast_path_applies`; ``True``: use it whenever it applies (also without
        numba, as plain Python, for testing); ``False``: always the generic loop
        (``Controller.step`` + ``Plant.advance``, what the ROS nodes run). Both loops give
        bit-identical results (``test_simulation.py``).

    Returns
    -------
    SimResult
        One row per control sample.

    Raises
    ------
    ValueError, FloatingPointError
        As ``Controller.step`` raises them (non-finite input or torque: a diverged run).
    """
    use_fast = fast_path_applies(scenario, controller) and (JIT_ENABLED if fast is None else fast)
    if use_fast:
        assert isinstance(controller, (RTVSMC, ATVSMC))
        return _simulate_fast(scenario, controller)
    return _simulate_generic(scenario, controller)


def _simulate_generic(scenario: Scenario, controller: Controller) -> SimResult:
    """The reference loop: ``Controller.step`` and ``Plant.advance`` per sample."""
    plant = scenario.make_plant()
    ref = scenario.reference
    N = scenario.n_steps
    h_ns = scenario.period_ns
    nj = plant.model.n_joints
    rows: dict[str, FloatArray] = {k: np.empty((N, nj)) for k in ROW_FIELDS}
    r_q, r_dq, r_qd, r_dqd, r_ddqd, r_e1, r_e2, r_s, r_z, r_tu, r_tc, r_ta = (
        rows[k] for k in ROW_FIELDS
    )
    sat = np.empty((N, nj), dtype=bool)
    scalars: dict[str, FloatArray] = {}
    t_man = np.full(N, np.nan)
    t = np.empty(N)
    for k in range(N):
        t_ns = k * h_ns
        tk = t_ns / 1e9
        q, dq = plant.q, plant.dq
        qd, dqd, ddqd = ref.sample(tk)
        out = controller.step(tk, q, dq, qd, dqd, ddqd)
        t[k] = tk
        r_q[k] = q
        r_dq[k] = dq
        r_qd[k] = qd
        r_dqd[k] = dqd
        r_ddqd[k] = ddqd
        r_e1[k] = out.e1
        r_e2[k] = out.e2
        r_s[k] = out.s
        r_z[k] = out.z
        r_tu[k] = out.tau_unsat
        r_tc[k] = out.tau_cmd
        sat[k] = out.saturated
        for name, value in out.scalars.items():
            col = scalars.get(name)
            if col is None:
                col = scalars[name] = np.full(N, np.nan)
            col[k] = value
        t_man[k] = out.t_manoeuvre
        r_ta[k] = plant.advance(t_ns, h_ns, out.tau_cmd)
    scalars["t_manoeuvre"] = t_man
    return SimResult(
        t=t,
        saturated=sat,
        scalars=scalars,
        q_final=plant.q.copy(),
        dq_final=plant.dq.copy(),
        mode=controller.mode,
        **rows,
    )


def _simulate_fast(scenario: Scenario, controller: RTVSMC | ATVSMC) -> SimResult:
    """:func:`simulate` through the compiled :func:`_fast_loop` (same numbers, ~20x faster)."""
    plant = scenario.make_plant()
    arm = plant.model
    assert isinstance(arm, TwoLinkArm)  # fast_path_applies
    N = scenario.n_steps
    h_ns = scenario.period_ns
    ref = np.empty((3, N, 2))
    t = np.empty(N)
    sample = scenario.reference.sample
    for k in range(N):
        tk = (k * h_ns) / 1e9
        t[k] = tk
        ref[0, k], ref[1, k], ref[2, k] = sample(tk)
    c = controller
    cfg = c.config
    state = np.array(
        [
            np.nan if c.t0 is None else c.t0,
            0.0 if c.t0 is None else 1.0,
            1.0 if c._rearm_pending else 0.0,
            np.nan if c._t_prev is None else c._t_prev,
            0.0 if c._t_prev is None else 1.0,
        ]
    )
    A = c.A.astype(np.float64, copy=True)
    bounds = c._bounds().astype(np.float64, copy=True)
    rate = c._rate.astype(np.float64, copy=True)
    rows = np.full((len(ROW_FIELDS), N, 2), np.nan)
    sat = np.zeros((N, 2), dtype=bool)
    scal = np.full((N, 5), np.nan)
    x0 = np.concatenate([plant.q, plant.dq]).astype(np.float64)
    assert c._prm is not None
    status, k_end, x = _fast_loop(
        c._prm,
        arm.packed,
        plant.disturbance.effective_scale,
        x0,
        h_ns,
        plant.step_ns,
        plant.effort_limit,
        ref,
        state,
        A,
        c._K,
        bounds,
        rate,
        c._lam,
        c._cfgvec,
        cfg.adapt_dt_max,
        rows,
        sat,
        scal,
    )
    # write the controller state back, as N calls of step() would have left it
    if state[1] > 0.5:
        c.t0 = float(state[0])
    c._rearm_pending = bool(state[2] > 0.5)
    c.A = A
    if state[4] > 0.5:
        c._t_prev = float(state[3])
    if c.adaptive:
        c.d_hat = bounds
        c._rate = rate
    if status == STEP_BAD_INPUT:
        raise ValueError("non-finite controller input (NaN or inf)")
    if status == STEP_BAD_TORQUE:
        raise FloatingPointError(f"{c.mode}: non-finite torque computed")
    assert k_end == N
    scalars: dict[str, FloatArray] = {
        "tf": np.full(N, cfg.tf),
        "tau_max": np.full(N, cfg.tau_max),
        "delta": scal[:, 0].copy(),
    }
    if c.adaptive:
        for i in range(3):
            scalars[f"d{i}"] = scal[:, 1 + i].copy()
    else:
        for i in range(3):
            scalars[f"d{i}"] = np.full(N, cfg.d_bounds[i])
    scalars["t_manoeuvre"] = scal[:, 4].copy()
    return SimResult(
        t=t,
        saturated=sat,
        scalars=scalars,
        q_final=x[:2].copy(),
        dq_final=x[2:].copy(),
        mode=c.mode,
        **{name: rows[i] for i, name in enumerate(ROW_FIELDS)},
    )


def run(
    mode: str = "rtvsmc",
    scenario: Scenario | None = None,
    config: Mapping[str, Any] | TVSMCConfig | None = None,
    *,
    fast: bool | None = None,
) -> SimResult:
    """Build the controller ``mode`` for ``scenario``'s nominal model and :func:`simulate`.

    Parameters
    ----------
    mode : str
        Controller mode (``rtvsmc``, ``atvsmc``).
    scenario : Scenario, optional
        Default: :func:`paper_scenario`.
    config : mapping or TVSMCConfig, optional
        Controller options (default: the paper's).
    fast : bool, optional
        Passed to :func:`simulate`.
    """
    sc = scenario if scenario is not None else paper_scenario()
    cfg = config if config is not None else {}
    return simulate(sc, build_controller(mode, sc.nominal_model(), cfg), fast=fast)

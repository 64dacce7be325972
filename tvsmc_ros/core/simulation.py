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
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.config import ConfigError, positive, vector
from tvsmc_ros.core.controllers import Controller, build_controller
from tvsmc_ros.core.disturbance import Disturbance
from tvsmc_ros.core.models import GRAVITY_FORMS, TwoLinkArm
from tvsmc_ros.core.plant import Plant
from tvsmc_ros.core.trajectories import PaperReference, Reference
from tvsmc_ros.core.timebase import to_ns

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
        if self.gravity_form not in GRAVITY_FORMS:
            raise ConfigError("gravity_form", self.gravity_form, f"must be one of {GRAVITY_FORMS}")
        positive("plant_factor", self.plant_factor)
        if not math.isfinite(self.disturbance_scale) or self.disturbance_scale < 0:
            raise ConfigError("disturbance_scale", self.disturbance_scale, "must be finite, >= 0")
        vector("q0", self.q0, length=2)
        vector("dq0", self.dq0, length=2)
        positive("duration", self.duration)
        positive("control_period", self.control_period)
        positive("plant_step", self.plant_step)
        if to_ns(self.control_period) % to_ns(self.plant_step) != 0:
            raise ConfigError("plant_step", self.plant_step, "must divide control_period")
        if math.isnan(self.effort_limit) or self.effort_limit <= 0:
            raise ConfigError("effort_limit", self.effort_limit, "must be > 0 (inf for none)")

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
    base = {"name": "ideal", "plant_factor": 1.0, "disturbance_scale": 0.0,
            "effort_limit": math.inf}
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


def simulate(scenario: Scenario, controller: Controller) -> SimResult:
    """Run ``controller`` on ``scenario`` and return the sampled time series."""
    plant = scenario.make_plant()
    ref = scenario.reference
    N = scenario.n_steps
    h_ns = scenario.period_ns
    nj = plant.model.n_joints
    rows: dict[str, FloatArray] = {
        k: np.empty((N, nj))
        for k in ("q", "dq", "qd", "dqd", "ddqd", "e1", "e2", "s", "z", "tau_unsat", "tau_cmd",
                  "tau_applied")
    }
    sat = np.empty((N, nj), dtype=bool)
    scalars: dict[str, FloatArray] = {}
    t = np.empty(N)
    for k in range(N):
        t_ns = k * h_ns
        tk = t_ns / 1e9
        q, dq = plant.q, plant.dq
        qd, dqd, ddqd = ref.sample(tk)
        out = controller.step(tk, q, dq, qd, dqd, ddqd)
        t[k] = tk
        rows["q"][k] = q
        rows["dq"][k] = dq
        rows["qd"][k] = qd
        rows["dqd"][k] = dqd
        rows["ddqd"][k] = ddqd
        rows["e1"][k] = out.e1
        rows["e2"][k] = out.e2
        rows["s"][k] = out.s
        rows["z"][k] = out.z
        rows["tau_unsat"][k] = out.tau_unsat
        rows["tau_cmd"][k] = out.tau_cmd
        sat[k] = out.saturated
        for name, value in out.scalars.items():
            scalars.setdefault(name, np.full(N, np.nan))[k] = value
        scalars.setdefault("t_manoeuvre", np.full(N, np.nan))[k] = out.t_manoeuvre
        rows["tau_applied"][k] = plant.advance(t_ns, h_ns, out.tau_cmd)
    return SimResult(
        t=t, saturated=sat, scalars=scalars, q_final=plant.q.copy(), dq_final=plant.dq.copy(),
        mode=controller.mode, **rows,
    )


def run(mode: str = "rtvsmc", scenario: Scenario | None = None,
        config: dict[str, Any] | None = None) -> SimResult:
    """Convenience: build the controller for ``scenario``'s nominal model and simulate."""
    sc = scenario if scenario is not None else paper_scenario()
    return simulate(sc, build_controller(mode, sc.nominal_model(), config or {}))

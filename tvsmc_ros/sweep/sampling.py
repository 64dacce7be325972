"""What a robustness sweep draws: per-run plant parameters, disturbance scale, initial state.

For run r (0 <= r < R) one row of 9 independent uniform numbers u in [0, 1) is drawn from
``numpy.random.default_rng(seed)`` (rows in run order, so the sample set depends only on the
seed and R, never on how the runs are later split into blocks), and mapped to

- the true plant: m1, m2, J1, J2 each times ``1 + X (2u - 1)``, X = ``mass_uncertainty``/100
  (independently, within ±X of the nominal values of section 3; lengths and g unchanged);
- the eq 77 disturbance scale: ``lo + (hi - lo) u`` (``disturbance_range``; 1 = the paper);
- the initial state: q0 = (1, 1.5) rad + ``q0_spread`` (2u - 1) per joint and
  q̇0 = (0, -2) rad/s + ``dq0_spread`` (2u - 1) per joint (the paper's start, perturbed).

Column order of the draw: m1, m2, J1, J2, disturbance, q0_1, q0_2, q̇0_1, q̇0_2.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from tvsmc_ros.core.batch import BatchScenario
from tvsmc_ros.core.config import ConfigError, finite, non_negative, one_of, positive
from tvsmc_ros.core.models import GRAVITY_FORMS, TwoLinkParams
from tvsmc_ros.core.simulation import Scenario

#: Paper start (section 3): q(0) [rad], q̇(0) [rad/s].
PAPER_Q0 = (1.0, 1.5)
PAPER_DQ0 = (0.0, -2.0)
#: Columns of the uniform draw, in order.
DRAW_COLUMNS = ("m1", "m2", "J1", "J2", "disturbance", "q0_1", "q0_2", "dq0_1", "dq0_2")
#: Columns of TwoLinkParams.as_array scaled by the mass/inertia factors.
_SCALED = (0, 1, 4, 5)


@dataclass(frozen=True)
class SweepSpec:
    """The sampled ranges and the common scenario of a sweep.

    Attributes
    ----------
    n_runs : int
        R, number of sampled runs (each controller runs all of them).
    mass_uncertainty : float
        X [%]: m1, m2, J1, J2 each drawn uniformly within ±X % of nominal, 0 <= X < 100.
    disturbance_range : (float, float)
        Range (lo, hi) of the eq 77 scale, 0 <= lo <= hi.
    q0_spread : float
        Half-width of the uniform perturbation of q(0) per joint [rad], >= 0.
    dq0_spread : float
        Half-width of the uniform perturbation of q̇(0) per joint [rad/s], >= 0.
    seed : int
        Seed of ``numpy.random.default_rng`` (>= 0).
    duration, control_period, plant_step : float
        Simulated time, control period and RK4 step [s] (:class:`Scenario` rules).
    effort_limit : float
        Actuator clip [N m].
    gravity_form : str
        ``printed`` (the paper's eq 74, default) or ``physical``.
    """

    n_runs: int = 100
    mass_uncertainty: float = 20.0
    disturbance_range: tuple[float, float] = (0.0, 2.0)
    q0_spread: float = 0.1
    dq0_spread: float = 0.1
    seed: int = 0
    duration: float = 10.0
    control_period: float = 1e-3
    plant_step: float = 1e-4
    effort_limit: float = 50.0
    gravity_form: str = "printed"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        n = self.n_runs
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError("n_runs", n, "must be an integer >= 1")
        x = non_negative("mass_uncertainty", self.mass_uncertainty)
        if x >= 100.0:
            raise ConfigError("mass_uncertainty", x, "must be < 100 (%)")
        set_(self, "mass_uncertainty", x)
        rng = self.disturbance_range
        if isinstance(rng, (str, bytes)) or len(rng) != 2:
            raise ConfigError("disturbance_range", rng, "must be two numbers lo, hi")
        lo = non_negative("disturbance_range[0]", rng[0])
        hi = finite("disturbance_range[1]", rng[1])
        if hi < lo:
            raise ConfigError("disturbance_range", rng, "must have lo <= hi")
        set_(self, "disturbance_range", (lo, hi))
        set_(self, "q0_spread", non_negative("q0_spread", self.q0_spread))
        set_(self, "dq0_spread", non_negative("dq0_spread", self.dq0_spread))
        s = self.seed
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ConfigError("seed", s, "must be an integer >= 0")
        one_of("gravity_form", self.gravity_form, GRAVITY_FORMS)
        set_(self, "duration", positive("duration", self.duration))
        self.scenario()  # timing and limit checked by Scenario's rules

    def scenario(self) -> Scenario:
        """The common part (timing, limit, gravity form) as a :class:`Scenario`."""
        return Scenario(
            name="sweep",
            gravity_form=self.gravity_form,
            duration=self.duration,
            control_period=self.control_period,
            plant_step=self.plant_step,
            effort_limit=self.effort_limit,
        )

    def to_mapping(self) -> dict[str, Any]:
        """Plain, JSON-ready dict of the fields."""
        out = asdict(self)
        out["disturbance_range"] = list(self.disturbance_range)
        out["effort_limit"] = None if math.isinf(self.effort_limit) else self.effort_limit
        return out


def draw(spec: SweepSpec) -> np.ndarray:
    """The (R, 9) uniform numbers in [0, 1) of the sweep, columns :data:`DRAW_COLUMNS`."""
    return np.random.default_rng(spec.seed).random((spec.n_runs, len(DRAW_COLUMNS)))


def sample_runs(spec: SweepSpec) -> BatchScenario:
    """The R sampled runs of ``spec`` as one :class:`BatchScenario` (deterministic in the seed).

    Returns
    -------
    BatchScenario
        Per-run true plant, disturbance scale, q0 [rad], q̇0 [rad/s]; common timing.
    """
    u = draw(spec)
    R = spec.n_runs
    x = spec.mass_uncertainty / 100.0
    params = np.tile(TwoLinkParams(gravity_form=spec.gravity_form).as_array(), (R, 1))
    params[:, _SCALED] *= 1.0 + x * (2.0 * u[:, 0:4] - 1.0)
    lo, hi = spec.disturbance_range
    scale = lo + (hi - lo) * u[:, 4]
    q0 = np.array(PAPER_Q0) + spec.q0_spread * (2.0 * u[:, 5:7] - 1.0)
    dq0 = np.array(PAPER_DQ0) + spec.dq0_spread * (2.0 * u[:, 7:9] - 1.0)
    return BatchScenario(
        params=params,
        dist_scale=scale,
        q0=q0,
        dq0=dq0,
        gravity_form=spec.gravity_form,
        duration=spec.duration,
        control_period=spec.control_period,
        plant_step=spec.plant_step,
        effort_limit=spec.effort_limit,
    )

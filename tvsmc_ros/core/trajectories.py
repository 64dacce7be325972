"""Reference profiles q_d(t), q̇_d(t), q̈_d(t) [rad, rad/s, rad/s^2], t in s.

Profiles: the paper's eq 75 (default), a constant hold, a sinusoid and a smooth point-to-point
move (quintic, zero velocity and acceleration at both ends). ``make_reference(name, **opts)``
builds one by name (the trajectory node's ``profile`` parameter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.config import ConfigError, finite, non_negative, positive, vector

FloatArray = NDArray[np.float64]
PROFILES = ("paper", "hold", "sinusoid", "point_to_point")


class Reference(Protocol):
    """A twice-differentiable reference."""

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        ...

    def sample(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(q_d, q̇_d, q̈_d) at time ``t`` [s]."""
        ...


@dataclass(frozen=True)
class PaperReference:
    """Eq 75: q1d = 1.25 - 7/5 e^-t + 7/20 e^-4t, q2d = 1.25 + e^-t + 1/4 e^-4t.

    The sign of the last q2d term is '+' as printed (NOTES.md): with it e1(0) = [0.8, -1],
    e2(0) = 0 and A = [4, -5] for n = 5, tf = 1, as the paper states.
    """

    n_joints: int = 2

    def sample(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        a = math.exp(-t)
        b = math.exp(-4.0 * t)
        q = np.array([1.25 - 1.4 * a + 0.35 * b, 1.25 + a + 0.25 * b])
        dq = np.array([1.4 * a - 1.4 * b, -a - b])
        ddq = np.array([-1.4 * a + 5.6 * b, a + 4.0 * b])
        return q, dq, ddq


@dataclass(frozen=True)
class HoldReference:
    """Constant position ``q`` [rad]."""

    q: tuple[float, ...] = (0.0, 0.0)
    n_joints: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", vector("hold.q", self.q))
        object.__setattr__(self, "n_joints", len(self.q))

    def sample(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        z = np.zeros(self.n_joints)
        return np.array(self.q), z, z.copy()


@dataclass(frozen=True)
class SinusoidReference:
    """q_d = offset + amplitude sin(2π f t + phase), per joint."""

    offset: tuple[float, ...] = (1.0, 1.0)
    amplitude: tuple[float, ...] = (0.5, 0.5)
    frequency: tuple[float, ...] = (0.25, 0.25)
    phase: tuple[float, ...] = (0.0, 0.0)
    n_joints: int = field(init=False)

    def __post_init__(self) -> None:
        off = vector("sinusoid.offset", self.offset)
        n = len(off)
        amp = vector("sinusoid.amplitude", self.amplitude, length=n)
        freq = vector("sinusoid.frequency", self.frequency, length=n, minimum=0.0)
        ph = vector("sinusoid.phase", self.phase, length=n)
        for name, v in (("offset", off), ("amplitude", amp), ("frequency", freq), ("phase", ph)):
            object.__setattr__(self, name, v)
        object.__setattr__(self, "n_joints", n)

    def sample(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        w = 2.0 * math.pi * np.array(self.frequency)
        arg = w * t + np.array(self.phase)
        amp = np.array(self.amplitude)
        return (
            np.array(self.offset) + amp * np.sin(arg),
            amp * w * np.cos(arg),
            -amp * w * w * np.sin(arg),
        )


@dataclass(frozen=True)
class PointToPointReference:
    """Quintic move from ``start`` to ``goal`` [rad] over ``duration`` [s] from ``t_start`` [s]."""

    start: tuple[float, ...] = (1.0, 1.5)
    goal: tuple[float, ...] = (0.5, 2.0)
    t_start: float = 0.0
    duration: float = 2.0
    n_joints: int = field(init=False)

    def __post_init__(self) -> None:
        start = vector("point_to_point.start", self.start)
        goal = vector("point_to_point.goal", self.goal, length=len(start))
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goal", goal)
        non_negative("point_to_point.t_start", self.t_start)
        positive("point_to_point.duration", self.duration)
        object.__setattr__(self, "n_joints", len(start))

    def sample(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        T = self.duration
        x = min(max((t - self.t_start) / T, 0.0), 1.0)
        inside = 0.0 < (t - self.t_start) < T
        s = x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
        ds = (30.0 * x * x * (1.0 - x) ** 2) / T if inside else 0.0
        dds = (60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)) / (T * T) if inside else 0.0
        d = np.array(self.goal) - np.array(self.start)
        return np.array(self.start) + s * d, ds * d, dds * d


def make_reference(name: str, **options: object) -> Reference:
    """Build a reference profile by name (``paper``, ``hold``, ``sinusoid``, ``point_to_point``)."""
    if name == "paper":
        if options:
            raise ConfigError("profile", name, f"takes no options, got {sorted(options)}")
        return PaperReference()
    builders: dict[str, type] = {
        "hold": HoldReference,
        "sinusoid": SinusoidReference,
        "point_to_point": PointToPointReference,
    }
    if name not in builders:
        raise ConfigError("profile", name, f"must be one of {', '.join(PROFILES)}")
    try:
        return builders[name](**options)  # type: ignore[no-any-return]
    except TypeError as exc:
        raise ConfigError("profile", name, f"bad options {sorted(options)}: {exc}") from None


def check_finite_time(t: float) -> float:
    """A finite sample time [s]."""
    return finite("t", t)

"""Regenerate ``sim_reference.json``: SHA-256 digests of short closed-loop runs.

The digests were first computed with the lead's original (unoptimised) core, commit 19432fa,
before any performance work; ``test_simulation.py`` checks that every later version of the
core (generic loop and fast path, with and without numba) reproduces them bit for bit. Only
regenerate after an intentional change of the numbers, and say so in the commit message.

Run: ``PYTHONPATH=. python test/core/data/make_reference.py``
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from tvsmc_ros.core.simulation import SimResult, ideal_scenario, paper_scenario, run

#: name -> (mode, scenario options, paper scenario?, controller options)
CASES: dict[str, tuple[str, dict[str, Any], bool, dict[str, Any]]] = {
    "paper_rtvsmc": ("rtvsmc", {"duration": 1.2}, True, {}),
    "paper_atvsmc_sign_clip": (
        "atvsmc",
        {"duration": 1.2},
        True,
        {"switching": "sign", "saturation": "clip"},
    ),
    "physical_atvsmc_tanh_tf07": (
        "atvsmc",
        {"duration": 1.0, "gravity_form": "physical"},
        True,
        {"tf": 0.7, "saturation": "tanh", "d_hat_max": 5.0, "lambda_gains": [1.0, 0.5, 0.2]},
    ),
    "ideal_rtvsmc_none": ("rtvsmc", {"duration": 1.2}, False, {"saturation": "none"}),
}
FIELDS = (
    "q",
    "dq",
    "e1",
    "e2",
    "s",
    "z",
    "tau_unsat",
    "tau_cmd",
    "tau_applied",
    "saturated",
    "q_final",
    "dq_final",
)
PATH = Path(__file__).with_name("sim_reference.json")


def digest(res: SimResult) -> dict[str, str]:
    """SHA-256 of the raw bytes of every field and scalar series of ``res``."""
    out = {}
    for name in FIELDS:
        arr = np.ascontiguousarray(getattr(res, name))
        out[name] = hashlib.sha256(arr.tobytes()).hexdigest()
    for name in sorted(res.scalars):
        arr = np.ascontiguousarray(res.scalars[name])
        out[f"scalars.{name}"] = hashlib.sha256(arr.tobytes()).hexdigest()
    return out


def run_case(name: str, **kwargs: Any) -> SimResult:
    """Simulate one named case (``kwargs`` go to :func:`simulate`)."""
    mode, sc_opts, paper, cfg = CASES[name]
    sc = paper_scenario(**sc_opts) if paper else ideal_scenario(**sc_opts)
    return run(mode, sc, cfg, **kwargs)


def main() -> None:
    ref = {name: digest(run_case(name)) for name in CASES}
    PATH.write_text(json.dumps(ref, indent=1, sort_keys=True) + "\n")
    print(f"wrote {PATH}")


if __name__ == "__main__":
    main()

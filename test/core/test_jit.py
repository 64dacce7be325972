"""numba is optional: TVSMC_JIT=0 gives plain Python, and both give the same numbers.

The comparison runs a short scenario in child processes (the JIT switch is read at import),
once with the default setting and once with ``TVSMC_JIT=0``. The results are compared within
1e-12 and, in fact, bit for bit (every kernel runs the same IEEE operations in the same order;
numba is used without fastmath, and both call the same libm for sin/cos/exp/pow).
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tvsmc_ros.core import jit

REPO = Path(__file__).resolve().parents[2]

_CHILD = r"""
import json, sys
import numpy as np
from tvsmc_ros.core.jit import JIT_ENABLED
from tvsmc_ros.core.simulation import paper_scenario, run
out = {"jit": JIT_ENABLED}
for mode, cfg in (("rtvsmc", {}), ("atvsmc", {"switching": "sign", "saturation": "tanh"})):
    for fast in (False, True):
        r = run(mode, paper_scenario(duration=0.25), cfg, fast=fast)
        out[f"{mode}-{fast}"] = {k: getattr(r, k).tolist() for k in
                                 ("e1", "e2", "s", "tau_cmd", "tau_applied", "q_final")}
        out[f"{mode}-{fast}"]["d0"] = r.scalars["d0"].tolist()
json.dump(out, sys.stdout)
"""


def _child(env_jit: str | None) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH", "")) if p)
    env.pop("TVSMC_JIT", None)
    if env_jit is not None:
        env["TVSMC_JIT"] = env_jit
    res = subprocess.run(
        [sys.executable, "-c", _CHILD],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


@pytest.fixture(scope="module")
def both() -> tuple[dict, dict]:
    return _child(None), _child("0")


def test_switch_is_honoured(both: tuple[dict, dict]) -> None:
    with_jit, without = both
    assert without["jit"] is False
    assert with_jit["jit"] is (importlib.util.find_spec("numba") is not None)


def test_jit_and_plain_python_agree_bit_for_bit(both: tuple[dict, dict]) -> None:
    with_jit, without = both
    keys = [k for k in with_jit if k != "jit"]
    assert len(keys) == 4
    for key in keys:
        for name, values in with_jit[key].items():
            a, b = np.array(values), np.array(without[key][name])
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, err_msg=f"{key} {name}")
            assert np.array_equal(a, b), f"{key} {name}: not bit-identical"
    # and the fast loop equals the generic loop in each process
    for run_ in both:
        for mode in ("rtvsmc", "atvsmc"):
            assert run_[f"{mode}-True"] == run_[f"{mode}-False"]


def test_njit_returns_the_function_unchanged_without_numba(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(jit, "_NUMBA", None)

    def f(x: float) -> float:
        return 2.0 * x

    assert jit.njit(f) is f


@pytest.mark.parametrize("value", ["0", "false", "OFF", " no "])
def test_disable_values(monkeypatch: pytest.MonkeyPatch, value: str) -> None:
    monkeypatch.setenv("TVSMC_JIT", value)
    assert jit._load_numba() is None


def test_enabled_when_numba_is_importable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TVSMC_JIT", "1")
    loaded = jit._load_numba()
    assert (loaded is not None) == (importlib.util.find_spec("numba") is not None)

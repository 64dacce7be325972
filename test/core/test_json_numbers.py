"""Numbers for strict JSON (tvsmc_ros.core.json_numbers)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tvsmc_ros.core.json_numbers import finite_list, finite_or_none, json_safe


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, np.float64("nan")])
def test_undefined_numbers_become_none(value: float) -> None:
    assert finite_or_none(value) is None


@pytest.mark.parametrize("value", [0.0, -0.0, 1.5, -1e300, 5e-324, np.float64(2.5), 3])
def test_finite_numbers_stay_as_floats(value: float) -> None:
    out = finite_or_none(value)
    assert type(out) is float and out == value


def test_lists_and_nested_documents_dump_as_strict_json() -> None:
    assert finite_list(np.array([1.0, np.nan, -np.inf])) == [1.0, None, None]
    doc = {"a": [1.0, math.nan, ("x", math.inf)], "b": {"c": -math.inf, "d": 2}, "e": "nan"}
    safe = json_safe(doc)
    assert safe == {"a": [1.0, None, ["x", None]], "b": {"c": None, "d": 2}, "e": "nan"}
    assert json.loads(json.dumps(safe, allow_nan=False)) == safe

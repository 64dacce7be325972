"""ruff over the package, the tests and the benchmarks, with the repo's ruff.toml; mypy over the
package and the benchmarks, with the ``[mypy]`` section of setup.cfg (strict)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LINTED = ("tvsmc_ros", "test", "bench")


def _tool(
    module: str, *args: str, stdin: str | None = None, timeout: float = 120.0
) -> subprocess.CompletedProcess[str]:
    """``python -m <module> args`` in the repo (fails, never skips, when it is missing)."""
    if importlib.util.find_spec(module) is None:
        pytest.fail(f"{module} is not installed in this Python: pip install -e '.[test]'")
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=REPO,
        input=stdin,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def _ruff(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return _tool("ruff", *args, stdin=stdin)


def _mypy(*args: str) -> subprocess.CompletedProcess[str]:
    return _tool("mypy", *args, timeout=300.0)


def test_ruff_is_clean() -> None:
    paths = [p for p in LINTED if (REPO / p).is_dir()]
    assert {"tvsmc_ros", "test"} <= set(paths)
    result = _ruff("check", "--no-cache", "--output-format", "concise", *paths)
    assert result.returncode == 0, f"ruff check failed:\n{result.stdout}{result.stderr}"


def test_ruff_uses_the_repo_config() -> None:
    # A file under tvsmc_ros/ with an unused import, a 101-character line and an unannotated
    # function must be reported: proves ruff.toml is found and its rules are in force.
    source = "import os\n\n\ndef f(x):\n    return x\n\n\n" + "y = 1  # " + "x" * 92 + "\n"
    assert len(source.splitlines()[-1]) == 101
    result = _ruff(
        "check",
        "--no-cache",
        "--output-format",
        "concise",
        "--stdin-filename",
        "tvsmc_ros/lint_probe.py",
        "-",
        stdin=source,
    )
    assert result.returncode == 1, result.stdout + result.stderr
    for code in ("F401", "E501", "ANN001", "ANN201"):
        assert code in result.stdout, f"{code} not reported:\n{result.stdout}"


def test_ruff_format_is_clean() -> None:
    """The code is as ``ruff format`` writes it (ruff's minor version is pinned in setup.py:
    the formatter's style may change between minor releases)."""
    paths = [p for p in LINTED if (REPO / p).is_dir()]
    result = _ruff("format", "--check", "--no-cache", *paths)
    assert result.returncode == 0, (
        f"ruff format would change these files (run `ruff format {' '.join(paths)}`):\n"
        f"{result.stdout}{result.stderr}"
    )


def test_ruff_format_uses_the_repo_config() -> None:
    """A 98-character call stays on one line (line-length 100 from ruff.toml; ruff's default
    of 88 would wrap it) and a misformatted expression is reported."""

    def check(source: str) -> int:
        args = ("format", "--check", "--no-cache", "--stdin-filename", "tvsmc_ros/probe.py", "-")
        return _ruff(*args, stdin=source).returncode

    long_call = "value = compute(" + ", ".join(f"argument_{i}" for i in range(6)) + ", extra_one)\n"
    assert len(long_call.rstrip("\n")) == 98
    assert check(long_call) == 0
    assert check("value = ( 1 )\n") == 1


def test_mypy_is_clean() -> None:
    """The package and the benchmarks type-check (``files``, strictness and the untyped
    third-party modules are set in setup.cfg)."""
    result = _mypy()
    assert result.returncode == 0, f"mypy failed:\n{result.stdout}{result.stderr}"
    assert "no issues found" in result.stdout, result.stdout


def test_mypy_uses_the_repo_config(tmp_path: Path) -> None:
    """An unannotated function and a wrong return type are reported: proves setup.cfg's
    ``strict`` is in force (mypy's default skips unannotated functions)."""
    probe = tmp_path / "typing_probe.py"
    probe.write_text("def f(x):\n    return x\n\n\ndef g() -> int:\n    return 'a'\n")
    result = _mypy("--cache-dir", str(tmp_path / "cache"), str(probe))
    assert result.returncode == 1, result.stdout + result.stderr
    for code in ("[no-untyped-def]", "[return-value]"):
        assert code in result.stdout, f"{code} not reported:\n{result.stdout}"

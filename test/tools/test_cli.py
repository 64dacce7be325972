"""The `tvsmc` dispatcher, run as a real process: help text, unknown and missing commands."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
# The subcommands the project ships (docs/ARCHITECTURE.md, README).
EXPECTED = ("sim", "run", "analyze", "play", "recover", "reproduce", "sweep")


def _tvsmc(env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tvsmc_ros.tools.cli", *args],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def _listed_commands(usage: str) -> list[str]:
    lines = usage.splitlines()
    start = lines.index("commands:") + 1
    return [line.split()[0] for line in lines[start:] if line.startswith("  ") and line.strip()]


def test_help_lists_every_subcommand(ros_env: dict[str, str]) -> None:
    result = _tvsmc(ros_env, "--help")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: tvsmc")
    listed = _listed_commands(result.stdout)
    assert set(EXPECTED) <= set(listed), f"missing from help: {set(EXPECTED) - set(listed)}"
    for line in result.stdout.splitlines():
        if line.startswith("  ") and line.split()[0] in listed:
            assert len(line.split()) > 1, f"subcommand without a description: {line!r}"


def test_short_help_flag_matches_long(ros_env: dict[str, str]) -> None:
    assert _tvsmc(ros_env, "-h").stdout == _tvsmc(ros_env, "--help").stdout


def test_unknown_subcommand_exits_2_with_message(ros_env: dict[str, str]) -> None:
    result = _tvsmc(ros_env, "frobnicate", "--x")
    assert result.returncode == 2
    assert "unknown command 'frobnicate'" in result.stderr
    assert "usage: tvsmc" in result.stderr
    assert result.stdout == ""


def test_no_subcommand_is_a_usage_error(ros_env: dict[str, str]) -> None:
    result = _tvsmc(ros_env)
    assert result.returncode == 2
    assert "usage: tvsmc" in result.stdout + result.stderr

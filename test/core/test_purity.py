"""The core never imports rclpy (docs/ARCHITECTURE.md): checked statically and at run time."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
CORE = REPO / "tvsmc_ros" / "core"


def test_no_module_of_the_core_imports_ros() -> None:
    files = sorted(CORE.rglob("*.py"))
    assert len(files) >= 15
    for path in files:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                root = name.split(".")[0]
                assert root not in ("rclpy", "rosbag2_py", "std_msgs", "sensor_msgs"), (
                    f"{path.relative_to(REPO)} imports {name}"
                )
                assert not name.startswith("tvsmc_ros.nodes"), path


def test_importing_the_whole_core_loads_no_ros_module() -> None:
    mods = sorted(
        "tvsmc_ros.core." + ".".join(p.relative_to(CORE).with_suffix("").parts)
        for p in CORE.rglob("*.py")
        if p.name != "__init__.py"
    )
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in mods)
        + "roots = ('rclpy', 'rosidl_runtime_py')\n"
        + "bad = [m for m in sys.modules if m.split('.')[0] in roots]\n"
        + "print(repr(bad))\n"
    )
    env = dict(os.environ, PYTHONPATH=str(REPO))
    res = subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"

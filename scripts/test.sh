#!/usr/bin/env bash
# One command from a fresh machine to the test suite: bash scripts/test.sh [pytest args]
# Sets up .venv (see scripts/setup_env.sh), checks that rclpy and every message package import,
# then runs pytest over test/ (or over the paths/options given). ROS_DOMAIN_ID is left to
# test/conftest.py, which claims a free one per session under a lock (unless you set it).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup_env.sh"
cd "$TVSMC_REPO"

python - <<'PY'
"""Preflight: fail loudly when a runtime dependency is missing, before any test runs."""
import importlib
import sys

MODULES = [
    "rclpy", "rclpy.node", "sensor_msgs.msg", "std_msgs.msg", "trajectory_msgs.msg",
    "rosgraph_msgs.msg", "std_srvs.srv", "diagnostic_msgs.msg", "builtin_interfaces.msg", "rcl_interfaces.msg",
    "ament_index_python", "numpy", "scipy", "mcap", "zstandard", "yaml", "matplotlib", "rich",
    "pytest", "rosbags", "mcap_ros2", "hypothesis", "dask", "distributed", "colcon_core", "colcon_ros",
    "colcon_python_setup_py", "libfaketime", "mypy",
]
missing = []
for name in MODULES:
    try:
        importlib.import_module(name)
    except Exception as exc:  # noqa: BLE001 - report every failure, whatever its kind
        missing.append(f"  {name}: {type(exc).__name__}: {exc}")
if not missing:
    import rclpy
    from ament_index_python.packages import get_package_share_directory

    try:
        rmw = rclpy.get_rmw_implementation_identifier()
        for pkg in ("rclpy", "std_msgs", "sensor_msgs", "trajectory_msgs", "rosgraph_msgs",
                    "diagnostic_msgs"):
            get_package_share_directory(pkg)
    except Exception as exc:  # noqa: BLE001
        missing.append(f"  ROS runtime: {type(exc).__name__}: {exc}")
if missing:
    print("test.sh preflight FAILED: these imports do not work:", file=sys.stderr)
    print("\n".join(missing), file=sys.stderr)
    print("fix: bash scripts/setup_env.sh installs .[pypi,fast,sweep,test]; "
          "delete .venv to rebuild it from scratch", file=sys.stderr)
    sys.exit(1)
print(f"test.sh preflight ok: rclpy ({rmw}) and all message packages import", file=sys.stderr)
PY

exec python -m pytest "$@"

"""colcon builds the package the way a ROS 2 install does, and what it installs really runs.

colcon (colcon-core + colcon-ros + colcon-python-setup-py, setuptools < 80) comes from the test
extra. The build goes to a temporary folder; the installed executables are then run with
PYTHONPATH pointing at the install's site-packages only, never at the repo.
"""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "tvsmc_ros"
EXECUTABLES = ("tvsmc", "plant", "trajectory", "controller", "recorder")
NODES = ("plant", "trajectory", "controller", "recorder")
START_TIMEOUT_S = 10.0
STOP_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class Install:
    root: Path  # --install-base
    prefix: Path  # the package's prefix (== root for a merged install)
    site_packages: Path


def _require_colcon() -> None:
    missing = [
        m
        for m in ("colcon_core", "colcon_ros", "colcon_python_setup_py")
        if importlib.util.find_spec(m) is None
    ]
    if missing:
        pytest.fail(
            f"colcon is not installed in {sys.prefix} (missing {', '.join(missing)}): "
            "pip install -e '.[test]' (the test extra brings colcon-core, colcon-ros, "
            "colcon-python-setup-py and setuptools<80)"
        )


def _colcon_build(work: Path, *options: str) -> Path:
    """Build the repo with colcon into ``work``; returns the install base."""
    _require_colcon()
    cmd = [
        sys.executable,
        "-c",
        "import sys; from colcon_core.command import main; sys.exit(main())",
        "--log-base",
        str(work / "log"),
        "build",
        "--base-paths",
        str(REPO),
        "--build-base",
        str(work / "build"),
        "--install-base",
        str(work / "install"),
        "--event-handlers",
        "console_direct-",
        *options,
    ]
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    result = subprocess.run(
        cmd, cwd=work, env=env, capture_output=True, text=True, timeout=600, check=False
    )
    assert result.returncode == 0, f"colcon build failed:\n{result.stdout}\n{result.stderr}"
    assert f"Finished <<< {PACKAGE}" in result.stdout, result.stdout
    return work / "install"


@pytest.fixture(scope="module")
def install(tmp_path_factory: pytest.TempPathFactory) -> Install:
    return _install_of(_colcon_build(tmp_path_factory.mktemp("colcon")))


def _install_of(root: Path) -> Install:
    layout = (root / ".colcon_install_layout").read_text().strip()
    prefix = root / PACKAGE if layout == "isolated" else root
    py = f"python{sys.version_info.major}.{sys.version_info.minor}"
    return Install(root, prefix, prefix / "lib" / py / "site-packages")


def _installed_env(install: Install, ros_env: dict[str, str]) -> dict[str, str]:
    """The session's ROS env with the colcon install in place of the repo."""
    env = dict(ros_env)
    env["PYTHONPATH"] = str(install.site_packages)
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(install.prefix), *prefixes])
    return env


@pytest.mark.parametrize("exe", EXECUTABLES)
def test_executable_installed_where_ros2_run_looks(install: Install, exe: str) -> None:
    path = install.prefix / "lib" / PACKAGE / exe
    assert path.is_file(), f"{path} missing"
    assert os.access(path, os.X_OK), f"{path} is not executable"


def test_ament_index_and_share_files_installed(install: Install) -> None:
    share = install.prefix / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    assert (share / PACKAGE / "package.xml").read_bytes() == (REPO / "package.xml").read_bytes()


@pytest.mark.parametrize(("folder", "pattern"), [("config", "*.yaml"), ("launch", "*.launch.py")])
def test_config_and_launch_files_installed(install: Install, folder: str, pattern: str) -> None:
    sources = sorted((REPO / folder).glob(pattern))
    assert sources, f"the repo has no {folder}/{pattern}: nothing for ros2 to find"
    for src in sources:
        dst = install.prefix / "share" / PACKAGE / folder / src.name
        assert dst.is_file(), f"{dst} missing"
        assert dst.read_bytes() == src.read_bytes()


def test_installed_package_comes_from_the_install(
    install: Install, ros_env: dict[str, str], tmp_path: Path
) -> None:
    env = _installed_env(install, ros_env)
    out = subprocess.run(
        [sys.executable, "-c", "import tvsmc_ros; print(tvsmc_ros.__file__)"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout.strip()
    assert Path(out).is_relative_to(install.site_packages), out


def test_installed_tvsmc_prints_usage(
    install: Install, ros_env: dict[str, str], tmp_path: Path
) -> None:
    result = subprocess.run(
        [str(install.prefix / "lib" / PACKAGE / "tvsmc"), "--help"],
        cwd=tmp_path,
        env=_installed_env(install, ros_env),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: tvsmc"), result.stdout
    assert "run" in result.stdout.split()


class _Output:
    """Collects a child's merged stdout/stderr on a thread, so reading never blocks."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._pump, args=(proc,), daemon=True)
        self._thread.start()

    def _pump(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            self.lines.append(line)

    def text(self) -> str:
        self._thread.join(timeout=2.0)
        return "".join(self.lines)


def _wait_alive(proc: subprocess.Popen[str], out: _Output) -> str:
    """'log' once the node printed a ROS log line; 'running' if it is silent but still up at
    the deadline; else fail. The log line is waited for (not just a fixed 2 s) because on a
    busy machine importing numpy/numba alone can take longer, and a SIGINT during the imports
    is no test of the node's shutdown."""
    start = time.monotonic()
    while time.monotonic() - start < START_TIMEOUT_S:
        if proc.poll() is not None:
            pytest.fail(f"node exited with {proc.returncode} during startup:\n{out.text()}")
        if any("[INFO]" in line for line in out.lines):
            return "log"
        time.sleep(0.05)
    if proc.poll() is None:
        return "running"
    pytest.fail(f"node exited with {proc.returncode} during startup:\n{out.text()}")


@pytest.mark.parametrize("node", NODES)
def test_installed_node_starts_and_stops_cleanly_on_sigint(
    install: Install, ros_env: dict[str, str], tmp_path: Path, node: str
) -> None:
    cmd = [str(install.prefix / "lib" / PACKAGE / node), "--ros-args", "-p", "use_sim_time:=false"]
    proc = subprocess.Popen(
        cmd,
        cwd=tmp_path,
        env=_installed_env(install, ros_env),
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    out = _Output(proc)
    try:
        _wait_alive(proc, out)
        proc.send_signal(signal.SIGINT)
        try:
            rc = proc.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{node} still running {STOP_TIMEOUT_S} s after SIGINT:\n{out.text()}")
        assert rc == 0, f"{node} exited with {rc} after SIGINT:\n{out.text()}"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)


def test_symlink_install_builds_and_runs(tmp_path: Path, ros_env: dict[str, str]) -> None:
    # `colcon build --symlink-install` runs `setup.py develop`, which setuptools >= 80 dropped:
    # this is the build developers use, and the reason for the setuptools<80 pin.
    built = _install_of(_colcon_build(tmp_path, "--symlink-install"))
    env = {k: v for k, v in ros_env.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    # What a user does: source the workspace, then run the executable (as `ros2 run` would).
    script = f'. "{built.root}/local_setup.sh" && exec "$1" --help'
    exe = str(built.prefix / "lib" / PACKAGE / "tvsmc")
    result = subprocess.run(
        ["sh", "-c", script, "sh", exe],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.startswith("usage: tvsmc"), result.stdout

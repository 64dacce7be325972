"""Packaging contract: package.xml, setup.py/setup.cfg, console scripts, and a ROS-free core."""

from __future__ import annotations

import ast
import configparser
import importlib
import runpy
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import setuptools

REPO = Path(__file__).resolve().parents[1]
CORE = REPO / "tvsmc_ros" / "core"

EXEC_DEPENDS = {
    "rclpy",
    "sensor_msgs",
    "std_msgs",
    "trajectory_msgs",
    "rosgraph_msgs",
    "std_srvs",
    "diagnostic_msgs",
    "builtin_interfaces",
    "rcl_interfaces",
    "ament_index_python",
    "python3-numpy",
    "python3-yaml",
    "python3-matplotlib",
    "python3-zstandard",
}
CONSOLE_SCRIPTS = {
    "tvsmc": "tvsmc_ros.tools.cli:main",
    "plant": "tvsmc_ros.nodes.plant:main",
    "trajectory": "tvsmc_ros.nodes.trajectory:main",
    "controller": "tvsmc_ros.nodes.controller:main",
    "recorder": "tvsmc_ros.nodes.recorder:main",
}
EXTRAS = {
    "pypi": {
        "ros-jazzy-rclpy",
        "ros-jazzy-sensor-msgs",
        "ros-jazzy-std-msgs",
        "ros-jazzy-trajectory-msgs",
        "ros-jazzy-rosgraph-msgs",
        "ros-jazzy-std-srvs",
        "ros-jazzy-diagnostic-msgs",
        "ros-jazzy-builtin-interfaces",
        "ros-jazzy-rcl-interfaces",
        "ros-jazzy-ament-index-python",
        "numpy",
        "mcap",
        "zstandard",
        "pyyaml",
        "matplotlib",
        "rich",
    },
    "fast": {"numba"},
    "sweep": {"dask"},
    "test": {
        "pytest",
        "scipy",
        "rosbags",
        "mcap-ros2-support",
        "hypothesis",
        "py-spy",
        "ruff",
        "colcon-core",
        "colcon-ros",
        "colcon-python-setup-py",
    },
}
# Top-level modules that mean "this file needs a ROS install": rclpy and the ROS interfaces.
ROS_MODULES = {
    "rclpy",
    "rcl_interfaces",
    "builtin_interfaces",
    "sensor_msgs",
    "std_msgs",
    "trajectory_msgs",
    "rosgraph_msgs",
    "std_srvs",
    "diagnostic_msgs",
    "ament_index_python",
    "rosidl_runtime_py",
    "rosidl_parser",
    "rosbag2_py",
    "launch",
    "launch_ros",
    "message_filters",
}


@pytest.fixture(scope="module")
def setup_kwargs(monkeypatch_module: pytest.MonkeyPatch) -> dict[str, Any]:
    """The keyword arguments setup.py hands to setuptools.setup (without building anything)."""
    captured: dict[str, Any] = {}
    monkeypatch_module.setattr(setuptools, "setup", lambda **kw: captured.update(kw))
    monkeypatch_module.chdir(REPO)
    runpy.run_path(str(REPO / "setup.py"), run_name="__main__")
    assert captured, "setup.py did not call setuptools.setup"
    return captured


@pytest.fixture(scope="module")
def monkeypatch_module() -> Iterator[pytest.MonkeyPatch]:
    with pytest.MonkeyPatch.context() as mp:
        yield mp


@pytest.fixture(scope="module")
def package_xml() -> ET.Element:
    return ET.parse(REPO / "package.xml").getroot()


def _texts(root: ET.Element, tag: str) -> set[str]:
    return {(el.text or "").strip() for el in root.findall(tag)}


def _requirement_name(req: str) -> str:
    name = req
    for sep in "[<>=!~; ":
        name = name.split(sep, 1)[0]
    return name.strip().lower()


def test_package_xml_is_format_3_named_tvsmc_ros(package_xml: ET.Element) -> None:
    assert package_xml.tag == "package"
    assert package_xml.get("format") == "3"
    assert _texts(package_xml, "name") == {"tvsmc_ros"}
    for tag in ("version", "description", "maintainer", "license"):
        assert package_xml.find(tag) is not None, f"package.xml lacks <{tag}>"


def test_package_xml_exports_ament_python(package_xml: ET.Element) -> None:
    assert _texts(package_xml, "export/build_type") == {"ament_python"}


def test_package_xml_exec_and_test_depends(package_xml: ET.Element) -> None:
    exec_depends = _texts(package_xml, "exec_depend")
    assert exec_depends >= EXEC_DEPENDS, f"missing exec_depend: {EXEC_DEPENDS - exec_depends}"
    assert any("mcap" in dep for dep in exec_depends), "no exec_depend for the mcap library"
    assert "python3-pytest" in _texts(package_xml, "test_depend")


def test_setup_version_matches_package_xml(
    setup_kwargs: dict[str, Any], package_xml: ET.Element
) -> None:
    assert setup_kwargs["name"] == "tvsmc_ros"
    assert {setup_kwargs["version"]} == _texts(package_xml, "version")


def test_console_scripts_are_exactly_the_five_executables(setup_kwargs: dict[str, Any]) -> None:
    lines = setup_kwargs["entry_points"]["console_scripts"]
    parsed = dict(tuple(part.strip() for part in line.split("=", 1)) for line in lines)
    assert len(lines) == len(parsed), "duplicate console script names"
    assert parsed == CONSOLE_SCRIPTS


@pytest.mark.parametrize("name", sorted(CONSOLE_SCRIPTS))
def test_console_script_target_is_callable(name: str) -> None:
    module_name, attr = CONSOLE_SCRIPTS[name].split(":")
    module = importlib.import_module(module_name)
    assert callable(getattr(module, attr, None)), f"{module_name}.{attr} is not callable"


def test_install_requires_only_setuptools(setup_kwargs: dict[str, Any]) -> None:
    assert setup_kwargs["install_requires"] == ["setuptools"]


@pytest.mark.parametrize("extra", sorted(EXTRAS))
def test_extras_carry_the_pypi_dependencies(setup_kwargs: dict[str, Any], extra: str) -> None:
    names = {_requirement_name(r) for r in setup_kwargs["extras_require"][extra]}
    assert EXTRAS[extra] <= names, f"extra {extra!r} lacks {EXTRAS[extra] - names}"


def test_colcon_needs_old_setuptools_in_test_extra(setup_kwargs: dict[str, Any]) -> None:
    pins = [r.replace(" ", "") for r in setup_kwargs["extras_require"]["test"]]
    assert "setuptools<80" in pins


def test_rclpy_brings_an_rmw(setup_kwargs: dict[str, Any]) -> None:
    pypi = setup_kwargs["extras_require"]["pypi"]
    assert any(r.startswith("ros-jazzy-rclpy[fastrtps]") for r in pypi)


def test_packages_exclude_tests(setup_kwargs: dict[str, Any]) -> None:
    packages = set(setup_kwargs["packages"])
    assert {"tvsmc_ros", "tvsmc_ros.core", "tvsmc_ros.nodes", "tvsmc_ros.tools"} <= packages
    assert not any(p == "test" or p.startswith("test.") for p in packages)


def test_data_files_cover_resource_manifest_config_and_launch(
    setup_kwargs: dict[str, Any],
) -> None:
    data = {dest: set(files) for dest, files in setup_kwargs["data_files"]}
    assert data["share/ament_index/resource_index/packages"] == {"resource/tvsmc_ros"}
    assert (REPO / "resource" / "tvsmc_ros").is_file()
    assert data["share/tvsmc_ros"] == {"package.xml"}
    configs = {p.relative_to(REPO).as_posix() for p in (REPO / "config").glob("*.yaml")}
    launches = {p.relative_to(REPO).as_posix() for p in (REPO / "launch").glob("*.launch.py")}
    assert data["share/tvsmc_ros/config"] == configs
    assert data["share/tvsmc_ros/launch"] == launches


def test_setup_cfg_puts_executables_where_ros2_run_looks() -> None:
    cfg = configparser.ConfigParser()
    cfg.read(REPO / "setup.cfg")
    assert cfg.get("develop", "script_dir") == "$base/lib/tvsmc_ros"
    assert cfg.get("install", "install_scripts") == "$base/lib/tvsmc_ros"


def ros_imports(source: str, filename: str = "<string>") -> list[str]:
    """Every import of a ROS module in ``source``, as 'line N: module' strings."""
    found: list[str] = []
    for node in ast.walk(ast.parse(source, filename)):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute | ast.Name)
            and getattr(node.func, "attr", getattr(node.func, "id", ""))
            in {"import_module", "__import__"}
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            names = [node.args[0].value]
        found += [f"line {node.lineno}: {n}" for n in names if n.split(".")[0] in ROS_MODULES]
    return found


def test_ros_import_checker_catches_every_form() -> None:
    source = (
        "import numpy\nimport rclpy.node\nfrom sensor_msgs.msg import JointState\n"
        "import importlib\nimportlib.import_module('std_msgs.msg')\n"
        "def f() -> None:\n    from rosgraph_msgs.msg import Clock\n"
        "from .models import rclpy_like\n"
    )
    assert ros_imports(source) == [
        "line 2: rclpy.node",
        "line 3: sensor_msgs.msg",
        "line 5: std_msgs.msg",
        "line 7: rosgraph_msgs.msg",
    ]


def test_core_never_imports_ros() -> None:
    files = sorted(CORE.rglob("*.py"))
    assert len(files) > 1, f"no core modules found under {CORE}"
    offenders = [
        f"{path.relative_to(REPO)} {hit}"
        for path in files
        for hit in ros_imports(path.read_text(encoding="utf-8"), str(path))
    ]
    assert not offenders, "tvsmc_ros/core must stay ROS-free:\n" + "\n".join(offenders)


def test_every_source_folder_is_an_installed_package(setup_kwargs: dict[str, Any]) -> None:
    # find_packages silently skips a folder without __init__.py: its modules would be missing
    # from every install, and only a run of the installed nodes would notice.
    packages = set(setup_kwargs["packages"])
    folders = {
        p.parent.relative_to(REPO).as_posix().replace("/", ".")
        for p in (REPO / "tvsmc_ros").rglob("*.py")
    }
    assert folders <= packages, f"not packaged (no __init__.py?): {sorted(folders - packages)}"


def test_no_runtime_data_files_inside_the_package() -> None:
    # setup.py installs no package_data: runtime data belongs in config/ (share/tvsmc_ros).
    stray = [
        p.relative_to(REPO).as_posix()
        for p in (REPO / "tvsmc_ros").rglob("*")
        if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts
    ]
    assert not stray, f"files setup.py would not install: {stray}"

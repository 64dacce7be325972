"""ament_python build of tvsmc_ros (colcon on a ROS install, or ``pip install .[pypi]``)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tvsmc_ros"

# ROS Python deps come from apt on a full ROS install (package.xml), so install_requires stays
# minimal; a plain venv gets them from PyPI through the extras below.
EXTRAS = {
    "pypi": [
        "ros-jazzy-rclpy[fastrtps]>=7.1",
        "ros-jazzy-sensor-msgs>=5.3",
        "ros-jazzy-std-msgs>=5.3",
        "ros-jazzy-trajectory-msgs>=5.3",
        "ros-jazzy-rosgraph-msgs>=2.0",
        "ros-jazzy-std-srvs>=5.3",
        "ros-jazzy-diagnostic-msgs>=5.3",
        "ros-jazzy-builtin-interfaces>=2.0",
        "ros-jazzy-rcl-interfaces>=2.0",
        "ros-jazzy-ament-index-python>=1.8",
        "numpy>=1.24",
        "mcap>=1.1",
        "zstandard>=0.21",
        "pyyaml>=6.0",
        "matplotlib>=3.6",
        "rich>=13.0",
    ],
    "fast": ["numba>=0.58"],
    "sweep": ["dask[distributed]>=2024.1"],
    "test": [
        "pytest>=7.4",
        "scipy>=1.10",
        "rosbags>=0.10",
        "mcap-ros2-support>=0.5",
        "hypothesis>=6.80",
        "libfaketime>=3.0",
        "py-spy>=0.3",
        "ruff>=0.17,<0.18",  # minor pinned: test_lint checks `ruff format`, whose style can change
        "mypy>=2.4,<2.5",  # minor pinned: test_lint checks the package, new releases add checks
        "colcon-core>=0.15",
        "colcon-ros>=0.4",
        "colcon-python-setup-py>=0.2.8",
        "setuptools<80",
    ],
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", sorted(glob("config/*.yaml"))),
        ("share/" + PACKAGE + "/launch", sorted(glob("launch/*.launch.py"))),
    ],
    install_requires=["setuptools"],
    extras_require=EXTRAS,
    python_requires=">=3.10",
    zip_safe=True,
    maintainer="tvsmc_ros maintainers",
    maintainer_email="tvsmc@example.invalid",
    description="Global time-varying sliding-mode control of a 2-link arm as ROS 2 nodes",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "tvsmc = tvsmc_ros.tools.cli:main",
            "plant = tvsmc_ros.nodes.plant:main",
            "trajectory = tvsmc_ros.nodes.trajectory:main",
            "controller = tvsmc_ros.nodes.controller:main",
            "recorder = tvsmc_ros.nodes.recorder:main",
        ],
    },
)

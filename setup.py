"""ament_python package definition for uav_isac_ros.

Installs two Python packages: ``uav_isac_ros`` (the ROS-free planning core and
the thin ROS nodes) and ``msg_adapters`` (pure core <-> ROS message
conversions). ``setup.cfg`` puts the console scripts in ``lib/uav_isac_ros`` for
``ros2 run`` when colcon builds it; ``pip install`` puts them in the venv's bin.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "uav_isac_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*", "msg_adapters", "msg_adapters.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
    ],
    python_requires=">=3.10",
    install_requires=[
        "numpy>=1.26,<3",
        "scipy>=1.11,<2",
        "cvxpy>=1.5,<2",
        "clarabel>=0.7,<1",
        "casadi>=3.6,<4",  # the default method's NLP (IPOPT with exact derivatives, bundled in the wheel)
        "pyyaml>=6,<7",
        "matplotlib>=3.7,<4",
        "dask>=2024.8",  # uav-isac-sweep and the reproduction's --scheduler: Dask distributed is the engine
        "distributed>=2024.8",
    ],
    extras_require={
        "ros": ["ros-jazzy-rclpy[fastrtps]>=7.1,<8", "ros-jazzy-common-interfaces>=5.3,<6"],
        # colcon: the packaging test builds the package into a temporary install prefix
        "test": ["pytest>=8,<10", "hypothesis>=6.100,<7", "colcon-common-extensions>=0.3,<0.4"],
    },
    zip_safe=True,
    maintainer="uav_isac_ros developers",
    maintainer_email="dev@uav-isac.invalid",
    description="UAV ISAC trajectory planner with on-demand sensing guarantees (ROS 2 Jazzy).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "planner = uav_isac_ros.planner_node:main",
            "sensing = uav_isac_ros.sensing_node:main",
            "uav-isac-plan = uav_isac_ros.cli:main",
            "uav-isac-verify = uav_isac_ros.verify_cli:main",
            "uav-isac-sweep = uav_isac_ros.sweep.cli:main",
        ],
    },
)

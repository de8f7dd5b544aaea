"""ament_python package definition for uav_isac_ros.

Installs two Python packages: ``uav_isac_ros`` (the ROS-free planning core and
the thin ROS nodes) and ``msg_adapters`` (pure core <-> ROS message
conversions). ``setup.cfg`` puts the console scripts in ``lib/uav_isac_ros`` for
``ros2 run`` when colcon builds it; ``pip install`` puts them in the venv's bin.
"""
import xml.etree.ElementTree as ET
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "uav_isac_ros"
HERE = Path(__file__).resolve().parent


def package_xml_version() -> str:
    """The package's one version: package.xml's ``<version>`` (REP 149); CHANGELOG.rst carries it too."""
    return ET.parse(HERE / "package.xml").getroot().findtext("version").strip()


setup(
    name=PACKAGE,
    version=package_xml_version(),
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*", "msg_adapters", "msg_adapters.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml", "LICENSE", "CHANGELOG.rst"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
    ],
    python_requires=">=3.11",
    install_requires=[
        "numpy>=1.26,<3",
        "scipy>=1.11,<2",
        "cvxpy>=1.5,<2",
        "clarabel>=0.7,<1",
        "casadi>=3.6,<4",  # the default method's NLP (IPOPT with exact derivatives, bundled in the wheel)
        "pyyaml>=6,<7",
        "matplotlib>=3.7,<4",
        "pymap3d>=3.1,<4",  # geodesy of geo-referenced plans: WGS84 <-> ENU at the origin (CONTRACT section 5)
        "dask>=2024.8",  # uav-isac-sweep and the reproduction's --scheduler: Dask distributed is the engine
        "distributed>=2024.8",
        # rotorpy==3.0.0 (constraints.txt): the follower's vehicle_model rotorpy and bench/bench_flight.py, imported
        # lazily. Not listed here on purpose: RotorPy 3.0.0 declares cvxopt, pandas, gymnasium, timed_count, tqdm,
        # matplotlib, pyyaml, but the parts used (rotorpy.vehicles.multirotor, rotorpy.controllers.quadrotor_control,
        # rotorpy.wind.default_winds) import only numpy and scipy (required above). `make venv` installs it with
        # `pip install --no-deps -c constraints.txt rotorpy==3.0.0`.
    ],
    extras_require={
        "ros": ["ros-jazzy-rclpy[fastrtps]>=7.1,<8", "ros-jazzy-common-interfaces>=5.3,<6"],
        # colcon: the packaging test builds the package into a temporary install prefix
        "test": ["pytest>=8,<10", "hypothesis>=6.100,<7", "colcon-common-extensions>=0.3,<0.4",
                 # third-party readers of the exports (uav-isac-export): WPL, .plan schema, GeoJSON, ring orientation
                 "pymavlink>=2.4.40,<3", "jsonschema>=4.20,<5", "geojson>=3.1,<4", "shapely>=2.0,<3", "ruff>=0.15,<0.18"],
    },
    zip_safe=True,
    maintainer="uav_isac_ros maintainers",
    maintainer_email="uav-isac-ros@users.noreply.github.com",
    description="UAV ISAC trajectory planner with on-demand sensing guarantees (ROS 2 Jazzy).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "planner = uav_isac_ros.nodes.launch:planner",
            "sensing = uav_isac_ros.nodes.launch:sensing",
            "follower = uav_isac_ros.nodes.launch:follower",
            "trajectory_server = uav_isac_ros.nodes.launch:trajectory_server",
            "uav-isac-plan = uav_isac_ros.cli.plan:main",
            "uav-isac-verify = uav_isac_ros.cli.verify:main",
            "uav-isac-export = uav_isac_ros.cli.export:main",
            "uav-isac-sweep = uav_isac_ros.cli.sweep:main",
        ],
    },
)

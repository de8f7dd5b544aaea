"""uav_isac_ros: UAV ISAC trajectory planning with on-demand sensing guarantees.

Entry point: ``uav_isac_ros.planner.plan(scenario)``. The layout (docs/architecture.md):
``scenario`` (the input schema), ``model/`` (what every method and the judge share: the system
model, regions, CRB, Omega, shares, loops), ``check/`` and ``certificate/`` (the judge and its
proof), ``planner/`` (the pipeline, the method registry, records, statuses, results),
``methods/`` (the plug-ins: ``nlp/`` is ``default``, ``scp/`` the SCP family), ``operations/``
(what the nodes decide, without ROS), ``cli/`` (the command-line tools), ``nodes/`` (the ROS 2
glue: the only part that imports rclpy), ``reproduce/`` (the paper's Section V).
"""


def __getattr__(name: str):
    """``__version__``: the installed distribution's, which setup.py reads from package.xml (the one version);
    looked up on first use, so importing the package imports no ``importlib.metadata``."""
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version
        try:
            return version("uav_isac_ros")
        except PackageNotFoundError:
            raise AttributeError("__version__: uav_isac_ros is not installed (package.xml holds the version)") from None
    raise AttributeError(f"module 'uav_isac_ros' has no attribute {name!r}")

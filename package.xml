<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<!--
  REP 149 (format 3). The one version of the package is <version> below: setup.py reads it from here,
  and CHANGELOG.rst's newest section carries it (test/test_packaging.py checks both).

  Dependencies: a rosdep key where rosdistro (rosdep/base.yaml, rosdep/python.yaml) has one; where it has
  none, a comment "pypi: NAME" names the PyPI package (install it with pip, as setup.py and constraints.txt
  do). test/test_packaging.py compares every third-party import of uav_isac_ros/ and msg_adapters/
  with this file and fails on an undeclared one.
-->
<package format="3">
  <name>uav_isac_ros</name>
  <version>0.1.0</version>
  <description>
    Trajectory and user-scheduling planner for a UAV doing integrated sensing and
    communication: maximizes the minimum user throughput while guaranteeing
    on-demand detection and localization (CRB) over a whole sensing region.
  </description>
  <maintainer email="uav-isac-ros@users.noreply.github.com">uav_isac_ros maintainers</maintainer>
  <license file="LICENSE">Apache-2.0</license>

  <!-- ROS 2: the nodes (nodes/) and the message adapters (msg_adapters/) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- rclpy.lifecycle: the managed nodes' ~/get_state, ~/change_state services -->
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <!-- the planning core -->
  <exec_depend>python3-numpy</exec_depend>
  <!-- the schedule's LP: SciPy's bundled HiGHS (the build scipy.optimize.linprog runs, loaded without
       scipy.optimize; linprog itself where SciPy lacks it); scipy.sparse for the NLP; scipy.spatial for Omega -->
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosdistro's pip key; the PyPI wheel bundles IPOPT (the default method's NLP solver) -->
  <exec_depend>casadi-pip</exec_depend>
  <!-- the scp, paper and taylor-* methods' cone programs (rosdistro's pip key) -->
  <exec_depend>python3-cvxpy-pip</exec_depend>
  <!-- pypi: clarabel (no rosdep key): the cone solver those programs name (solver="CLARABEL"); cvxpy's wheel
       depends on it, so python3-cvxpy-pip installs it -->
  <!-- geo-referenced plans: WGS84 <-> ENU at the plan's origin (Debian and Ubuntu ship python3-pymap3d) -->
  <exec_depend>python3-pymap3d</exec_depend>
  <!-- pypi: dask (no rosdep key): uav-isac-sweep and the reproduction's scheduler -->
  <!-- pypi: distributed (no rosdep key): Dask distributed, the sweeps' engine -->
  <!-- pypi: rotorpy (no rosdep key): the follower's vehicle_model rotorpy (RotorPy's multirotor, pinned in
       constraints.txt) -->
  <!-- optional, not required: tqdm (python3-tqdm) draws the sweeps' progress bar when it is installed -->

  <!-- tests (test/), the lint and the colcon layout test -->
  <test_depend>rosgraph_msgs</test_depend>  <!-- /clock of the simulated-time follower test -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-jsonschema</test_depend>
  <test_depend>python3-geojson</test_depend>
  <test_depend>python3-shapely</test_depend>
  <!-- the export tests read the WPL files with pymavlink's own parser -->
  <test_depend>python3-pymavlink-pip</test_depend>
  <test_depend>python3-ruff-pip</test_depend>
  <test_depend>python3-colcon-common-extensions</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uav_isac_ros</name>
  <version>0.1.0</version>
  <description>
    Trajectory and user-scheduling planner for a UAV doing integrated sensing and
    communication: maximizes the minimum user throughput while guaranteeing
    on-demand detection and localization (CRB) over a whole sensing region.
  </description>
  <maintainer email="dev@uav-isac.invalid">uav_isac_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosdistro's pip key; the PyPI wheel bundles IPOPT (the default method's NLP solver) -->
  <exec_depend>casadi-pip</exec_depend>
  <!-- geo-referenced plans: WGS84 <-> ENU at the plan's origin (Debian and Ubuntu ship python3-pymap3d) -->
  <exec_depend>python3-pymap3d</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

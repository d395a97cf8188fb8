<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>owc_bringup</name>
  <version>0.1.0</version>
  <description>How the owc graph starts: launch descriptions (sim twin, rig) as data and as ros2 launch files, parameter YAML, the MCAP recorder node and the run report. Top of the dependency graph: nothing imports it.</description>
  <maintainer email="dev@owc.local">owc developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>owc_msgs</exec_depend>
  <exec_depend>owc_common</exec_depend>
  <!-- the nodes its launch descriptions start -->
  <exec_depend>owc_sim</exec_depend>
  <exec_depend>owc_hw</exec_depend>
  <exec_depend>owc_policy</exec_depend>
  <!-- launch/*.launch.py; the PyPI wheels have neither (scripts/run_graph.sh reads the same
       description through owc_bringup.graph instead) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- recorder_node, graph_report -->
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

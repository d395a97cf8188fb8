<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>owc_common</name>
  <version>0.1.0</version>
  <description>What every owc package shares: node parameters and exit codes, the graph's QoS profiles, input checks and drop counters, scan/image codec, model files as data, the world of a checkpoint. Imports no other owc package.</description>
  <maintainer email="dev@owc.local">owc developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- safe_torch and world read torch.save files (imported when called) -->
  <exec_depend>python3-torch</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>owc_hw</name>
  <version>0.1.0</version>
  <description>Rig side of owc: OWC link layer and transceiver (owc_hw.phy: sim and serial links), camera line scan and Sim2Real, toio drive, Arduino firmware. Depends on owc_common, not on owc_sim.</description>
  <maintainer email="dev@owc.local">owc developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>owc_msgs</exec_depend>
  <exec_depend>owc_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python-cobs-pip</exec_depend>
  <!-- toio_node: the BLE cube (toio-py over bleak) -->
  <exec_depend>python3-toio-py-pip</exec_depend>
  <exec_depend>python3-bleak</exec_depend>
  <!-- Not listed: owc_sim. Only the offline Sim2Real trainer (owc_hw.sim2real_data.sim_world)
       imports owc_sim.core, lazily, to render the sim scan of a recorded pose; no node does.
       picamera2 (camera source "picamera2") is apt python3-picamera2 on Raspberry Pi OS only. -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

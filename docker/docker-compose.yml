# N robots on one host (e.g. the host PC next to the mat, or one Raspberry Pi per robot with
# `docker compose up robot1`). One service per robot namespace, all from one image.
#   docker compose -f docker/docker-compose.yml up --build
# Per-robot settings: cube name, camera, Arduino serial port. Devices that a host lacks must be
# removed from its service, or the container does not start.
x-robot: &robot
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: owc-rig
  # host networking: DDS discovery and shared memory between the robots' containers and the
  # operator's tools; discovery is kept to this subnet by the range below
  network_mode: host
  ipc: host
  restart: on-failure
  environment: &env
    ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-42}"
    ROS_AUTOMATIC_DISCOVERY_RANGE: "${ROS_AUTOMATIC_DISCOVERY_RANGE:-SUBNET}"
    RMW_IMPLEMENTATION: rmw_fastrtps_cpp
    N_ROBOTS: "3"
    SIM2REAL_MODEL: /models/sim2real.pt
    CHECKPOINT: "${CHECKPOINT:-}"
  volumes:
    # bleak talks to the host's BlueZ daemon over the system D-Bus
    - /run/dbus:/run/dbus:ro
    - ../models:/models:ro

services:
  robot0:
    <<: *robot
    environment:
      <<: *env
      ROBOT_ID: "0"
      CUBE_NAME: "toio-a9R"
      CAMERA_SOURCE: /dev/video0
      SERIAL_PORT: /dev/ttyUSB0
    devices: ["/dev/video0:/dev/video0", "/dev/ttyUSB0:/dev/ttyUSB0"]
  robot1:
    <<: *robot
    environment:
      <<: *env
      ROBOT_ID: "1"
      CUBE_NAME: "toio-M0p"
      CAMERA_SOURCE: /dev/video2
      SERIAL_PORT: /dev/ttyUSB1
    devices: ["/dev/video2:/dev/video2", "/dev/ttyUSB1:/dev/ttyUSB1"]
  robot2:
    <<: *robot
    environment:
      <<: *env
      ROBOT_ID: "2"
      CUBE_NAME: "toio-C3P"
      CAMERA_SOURCE: /dev/video4
      SERIAL_PORT: /dev/ttyUSB2
    devices: ["/dev/video4:/dev/video4", "/dev/ttyUSB2:/dev/ttyUSB2"]

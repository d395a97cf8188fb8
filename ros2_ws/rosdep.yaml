# rosdep keys of this workspace's package.xml files that rosdistro's rosdep/*.yaml do not define
# (checked against ros/rosdistro master, 2026): pip keys, named as rosdistro names them,
# python3-<PyPI name>-pip. Every other key is rosdistro's (python3-numpy, python3-torch,
# python3-numba, python-cobs-pip, mcap-ros2-support, python3-gymnasium-pip, ...) or a ROS
# package. Use it as an extra rosdep source (docs/RIG.md, "Dependencies"; docker/Dockerfile):
#   echo "yaml file://$PWD/ros2_ws/rosdep.yaml" > /etc/ros/rosdep/sources.list.d/50-owc.list
#   rosdep update && rosdep check --from-paths ros2_ws/src --ignore-src --rosdistro jazzy
# The versions are pinned by requirements.lock (here) and docker/Dockerfile (the rig image).
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-pettingzoo-pip:
  debian:
    pip:
      packages: [pettingzoo]
  ubuntu:
    pip:
      packages: [pettingzoo]
python3-toio-py-pip:
  debian:
    pip:
      packages: [toio-py]
  ubuntu:
    pip:
      packages: [toio-py]

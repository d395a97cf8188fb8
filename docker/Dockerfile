# The rig image: ROS 2 Jazzy from apt, torch (CPU) + toio.py from pip, ros2_ws built with colcon.
# One image for every robot; docker-compose.yml starts one container per robot namespace.
#   docker build -f docker/Dockerfile -t owc-rig .        (from the repository root)
FROM ros:jazzy

ARG DEBIAN_FRONTEND=noninteractive
# Extra pip arguments for torch, e.g. "--index-url <the PyTorch CPU wheel index>" on x86_64 to
# skip the CUDA libraries; on arm64 (Raspberry Pi 5 / Jetson-less boards) PyPI's wheel is CPU.
ARG TORCH_PIP_ARGS=""

# ros-jazzy-* : the messages the graph uses; python3-*: numpy/OpenCV/pyserial from Ubuntu;
# bluez/dbus client libs for bleak (the BLE daemon itself runs on the host, reached over D-Bus);
# python3-picamera2 exists only on Raspberry Pi OS, so it is not installed here.
RUN apt-get update && apt-get install -y --no-install-recommends \
        ros-jazzy-rmw-fastrtps-cpp ros-jazzy-sensor-msgs ros-jazzy-std-msgs \
        ros-jazzy-rosidl-default-generators python3-colcon-common-extensions \
        python3-pip python3-numpy python3-opencv python3-serial \
        bluez dbus \
    && rm -rf /var/lib/apt/lists/*

# Ubuntu 24.04 marks the system Python as externally managed; the image is single-purpose.
# toio-py 1.1.0 declares setuptools<70, which it never imports and which torch's setuptools>=77
# contradicts, so it is installed without deps, next to its real ones (bleak, typing-extensions).
RUN pip3 install --break-system-packages --no-cache-dir ${TORCH_PIP_ARGS} torch==2.13.0 \
 && pip3 install --break-system-packages --no-cache-dir bleak typing-extensions cobs==1.2.2 \
 && pip3 install --break-system-packages --no-cache-dir --no-deps toio-py==1.1.0

WORKDIR /opt/owc
COPY ros2_ws/src ros2_ws/src
COPY ros2_ws/rosdep.yaml ros2_ws/rosdep.yaml
COPY scripts scripts
COPY docker/robot.sh docker/robot.sh
# Every run dependency of every package.xml, through rosdep (the image's rosdep is initialised;
# ros2_ws/rosdep.yaml adds the pip keys rosdistro lacks). The keys pinned by the pip lines above
# (torch CPU, toio-py without its setuptools pin, cobs) are skipped here; `rosdep check` then
# fails the build if any other key is missing, so a new import without its package.xml key
# (tests/test_package_deps.py) cannot ship an image that crashes on it.
ARG ROSDEP_SKIP="python3-torch python3-toio-py-pip python-cobs-pip"
RUN echo "yaml file:///opt/owc/ros2_ws/rosdep.yaml" > /etc/ros/rosdep/sources.list.d/50-owc.list \
 && apt-get update && rosdep update --rosdistro jazzy \
 && PIP_BREAK_SYSTEM_PACKAGES=1 rosdep install --from-paths ros2_ws/src --ignore-src -y \
        --rosdistro jazzy --skip-keys "$ROSDEP_SKIP" \
 && rosdep check --from-paths ros2_ws/src --ignore-src --rosdistro jazzy --skip-keys "$ROSDEP_SKIP" \
 && rm -rf /var/lib/apt/lists/*
RUN . /opt/ros/jazzy/setup.sh \
 && cd ros2_ws && colcon build --event-handlers console_cohesion- \
        --cmake-args -DBUILD_TESTING=OFF \
 && rm -rf build log

ENV RMW_IMPLEMENTATION=rmw_fastrtps_cpp \
    ROS_LOG_DIR=/tmp/ros_log \
    PYTHONUNBUFFERED=1
ENTRYPOINT ["/opt/owc/docker/robot.sh"]

#!/usr/bin/env bash
# Run inside `unshare -n` (a network namespace of its own): give it a loopback and one veth
# "off-host" interface, run two nodes exchanging messages for a few seconds, then print how many
# packets left through the veth. Usage: netns_probe.sh DISCOVERY_RANGE
set -euo pipefail
range=$1
ip link add owc0 type veth peer name owc1
sysctl -qw net.ipv6.conf.owc0.disable_ipv6=1 net.ipv6.conf.owc1.disable_ipv6=1
ip addr add 10.213.0.1/24 dev owc0
ip link set lo up; ip link set owc0 up; ip link set owc1 up
ip route add 224.0.0.0/4 dev owc0
before=$(awk '/owc0:/ {print $11}' /proc/net/dev)
cd "$(dirname "$0")/../.."
. scripts/env.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=$range
python tests/nodes/msg_echo.py > /dev/null 2>&1 &
echo_pid=$!
python - <<'PY'
import time, rclpy
from owc_msgs.msg import RobotPose
rclpy.init(); node = rclpy.create_node("netns_probe")
got = []
node.create_subscription(RobotPose, "out/RobotPose", got.append, 10)
pub = node.create_publisher(RobotPose, "in/RobotPose", 10)
end = time.monotonic() + 4.0
while time.monotonic() < end:
    pub.publish(RobotPose(robot_id=3)); rclpy.spin_once(node, timeout_sec=0.05)
print("echoed", len(got))
PY
kill -INT $echo_pid; wait $echo_pid || true
after=$(awk '/owc0:/ {print $11}' /proc/net/dev)
echo "offhost_tx_packets $((after - before))"

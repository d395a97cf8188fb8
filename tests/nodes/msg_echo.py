"""Test helper node: echoes every owc_msgs type from in/<Type> to out/<Type> and serves
reset_world, so a test in another process can check each type crosses real DDS intact."""
import rclpy

from owc_msgs import msg as owc_msg
from owc_common.node_params import run_node  # the nodes' own main(): Ctrl-C exits 0, race-free
from owc_msgs.srv import ResetWorld

TYPES = ["LineScan", "Beacon", "OwcFrame", "OpticalSignal", "RobotPose", "MoveCommand", "EpisodeStatus"]


def make_node():
    node = rclpy.create_node("msg_echo")
    pubs = {}
    for name in TYPES:
        cls = getattr(owc_msg, name)
        pubs[name] = node.create_publisher(cls, f"out/{name}", 10)
        node.create_subscription(cls, f"in/{name}", lambda m, n=name: pubs[n].publish(m), 10)

    def reset(request, response):
        response.success = len(request.robot_x) == len(request.robot_y)
        response.message = f"{len(request.robot_x)} robots, seed {request.seed}"
        response.episode = request.seed + 1
        return response

    node.create_service(ResetWorld, "reset_world", reset)
    node.get_logger().info("msg_echo ready")
    return node


def main() -> None:
    run_node(make_node, "msg_echo")


if __name__ == "__main__":
    main()

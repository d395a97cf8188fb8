"""ros2 launch owc_bringup rig.launch.py robot_id:=K [checkpoint:=DIR serial_port:=... ...]

One rig robot: the nodes of owc_bringup.graph.rig (the description docker/robot.sh starts,
parameters from config/link_serial.yaml), as launch_ros Nodes. Needs ROS 2 launch (the apt
ROS of the rig; the PyPI wheels have none: docker/robot.sh starts the same). Every argument is
one of rig()'s, named and typed as there (tests/test_launch_descriptions.py).
"""
from __future__ import annotations

import inspect

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from owc_bringup import graph

KINDS = {"int": int, "float": float, "str": str}   # graph's annotations (postponed: strings)
BUILD = graph.rig


def arguments():
    """(name, default, type) of every argument of BUILD; robot_id has no default (required)."""
    for name, p in inspect.signature(BUILD).parameters.items():
        required = p.default is inspect.Parameter.empty
        kind = KINDS[p.annotation] if required else type(p.default)
        yield name, None if required else p.default, kind


def nodes(context):
    kw = {}
    for name, _, kind in arguments():
        kw[name] = kind(LaunchConfiguration(name).perform(context))
    return [Node(package=n.package, executable=n.executable, name=None,
                 namespace=n.namespace or None, parameters=[n.parameters], output="screen")
            for n in BUILD(**kw)]


def generate_launch_description() -> LaunchDescription:
    declared = [DeclareLaunchArgument(name) if default is None else
                DeclareLaunchArgument(name, default_value=str(default))
                for name, default, _ in arguments()]
    return LaunchDescription(declared + [OpaqueFunction(function=nodes)])

"""ros2 launch owc_bringup sim_twin.launch.py checkpoint:=DIR [robots:=3 comm:=owc ...]

The sim twin: the nodes of owc_bringup.graph.sim_twin (the description scripts/run_graph.sh
starts, parameters from config/*.yaml), as launch_ros Nodes. Needs ROS 2 launch (the rig's apt
ROS); with the PyPI wheels, which have none, run scripts/run_graph.sh instead. Every argument is
one of sim_twin()'s, named and typed as there (tests/test_launch_descriptions.py).
"""
from __future__ import annotations

import inspect

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from owc_bringup import graph

KINDS = {"int": int, "float": float, "str": str}   # graph's annotations (postponed: strings)
BUILD = graph.sim_twin


def arguments():
    """(name, default, type) of every argument of BUILD; checkpoint has no default (required)."""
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

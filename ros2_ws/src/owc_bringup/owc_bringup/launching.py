"""A graph description of owc_bringup.graph (sim_twin, rig) as a ROS 2 LaunchDescription: one
launch argument per parameter of the builder, named and typed as there, and its nodes as
launch_ros Nodes. launch / launch_ros are imported when called (the apt ROS of the rig has
them; the PyPI wheels have none), so importing this module needs neither.
"""
from __future__ import annotations

import inspect
from typing import Callable, Iterator, Optional, Tuple

KINDS = {"int": int, "float": float, "str": str}   # graph's annotations (postponed: strings)


def arguments(build: Callable) -> Iterator[Tuple[str, Optional[object], type]]:
    """(name, default, type) of every parameter of ``build``; None default = required."""
    for name, p in inspect.signature(build).parameters.items():
        required = p.default is inspect.Parameter.empty
        kind = KINDS[p.annotation] if required else type(p.default)
        yield name, None if required else p.default, kind


def launch_description(build: Callable):
    """The LaunchDescription of ``build`` (graph.sim_twin or graph.rig)."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def nodes(context):
        kw = {name: kind(LaunchConfiguration(name).perform(context))
              for name, _, kind in arguments(build)}
        return [Node(package=n.package, executable=n.executable, name=None,
                     namespace=n.namespace or None, parameters=[n.parameters], output="screen")
                for n in build(**kw)]

    declared = [DeclareLaunchArgument(name) if default is None else
                DeclareLaunchArgument(name, default_value=str(default))
                for name, default, _ in arguments(build)]
    return LaunchDescription(declared + [OpaqueFunction(function=nodes)])

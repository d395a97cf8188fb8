"""Node parameters from ONE dataclass per node, validated at start (shared by every owc node).

A node's parameter dataclass gives the names, types and defaults; its ``__post_init__`` (or
``check``) raises ``ParamError`` naming the parameter and the allowed values. ``declare(node,
cls)`` declares every field as a ROS parameter, reads the values given on the command line,
coerces them (an int given for a float is fine, anything else is an error) and returns the
validated instance. ``run_node`` wraps a node's main: a ``ParamError`` at start logs one clear
line and exits 2; SIGINT / SIGTERM (``ExternalShutdownException`` in Jazzy) exit 0.

The rclpy imports are inside the functions, so the dataclasses and ``check_choice`` can be used
(and tested) without ROS.
"""
from __future__ import annotations

import math
import sys
from dataclasses import MISSING, fields
from typing import Any, Callable, Sequence

from .errors import Finished, ParamError

__all__ = ["Finished", "ParamError", "check_choice", "check_range", "declare", "from_values",
           "robot_index", "run_node"]


def check_choice(name: str, value: Any, allowed: Sequence[Any]) -> None:
    if value not in allowed:
        raise ParamError(f"parameter '{name}' = {value!r} is invalid: allowed {list(allowed)}")


def check_range(name: str, value: float, low: float | None = None, high: float | None = None,
                low_open: bool = False) -> None:
    ok = isinstance(value, (int, float)) and math.isfinite(value)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value <= high
    if not ok:
        lo = "" if low is None else (f"> {low}" if low_open else f">= {low}")
        hi = "" if high is None else f"<= {high}"
        raise ParamError(f"parameter '{name}' = {value!r} is invalid: allowed a number "
                         f"{' and '.join(x for x in (lo, hi) if x)}")


def _coerce(name: str, want: type, value: Any) -> Any:
    if want is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if want is bool and not isinstance(value, bool):
        raise ParamError(f"parameter '{name}' = {value!r} is invalid: allowed true or false")
    if want is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ParamError(f"parameter '{name}' = {value!r} is invalid: allowed an integer")
    if want is float and not isinstance(value, float):
        raise ParamError(f"parameter '{name}' = {value!r} is invalid: allowed a number")
    if want is str and not isinstance(value, str):
        raise ParamError(f"parameter '{name}' = {value!r} is invalid: allowed a string")
    return value


def from_values(cls, values: dict):
    """Build ``cls`` from name -> value (already typed), coercing and validating."""
    kw = {}
    for f in fields(cls):
        if f.name in values:
            want = f.type if isinstance(f.type, type) else {"float": float, "int": int,
                                                            "str": str, "bool": bool}[f.type]
            kw[f.name] = _coerce(f.name, want, values[f.name])
    try:
        return cls(**kw)
    except ParamError:
        raise
    except (TypeError, ValueError) as e:  # a core config refusing a value: say it as is
        raise ParamError(str(e)) from e


def declare(node, cls, world: bool = False):
    """Declare every field of ``cls`` on ``node`` and return the validated instance.

    world: the node's world fields (task, n_agents, fov_deg, ...) come from its ``checkpoint``
    parameter when set; one set explicitly that disagrees is refused (owc_common.world).
    """
    from rcl_interfaces.msg import ParameterDescriptor

    values = {}
    desc = ParameterDescriptor(dynamic_typing=True)
    for f in fields(cls):
        default = f.default if f.default is not MISSING else f.default_factory()
        param = node.declare_parameter(f.name, default, desc)
        values[f.name] = param.value
    known = {f.name for f in fields(cls)}
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    unknown = sorted(k for k in overrides if k not in known and k != "use_sim_time")
    if unknown:
        raise ParamError(f"unknown parameter(s) {unknown}: allowed {sorted(known)}")
    if world:
        from .world import with_world
        values = with_world(values, explicit=set(overrides) & known)
    return from_values(cls, values)


def run_node(make: Callable[[], Any], name: str) -> None:
    """main() body of every node: build, spin, exit 0 on Ctrl-C, exit 2 on a bad parameter."""
    import signal

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    # Own signal handling, so that close() can still publish (a stop command) after Ctrl-C.
    # The handler only sets a flag: an exception raised from it could land inside a pybind11
    # call of the executor (seen: "Unable to convert call argument" RuntimeError, exit 1).
    # spin_once returns at least every 0.1 s, so the flag is seen promptly.
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = {"requested": False}

    def interrupt(signum, frame):
        stop["requested"] = True

    signal.signal(signal.SIGINT, interrupt)
    signal.signal(signal.SIGTERM, interrupt)
    node = None
    try:
        node = make()
        executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(node)
        while not stop["requested"]:
            executor.spin_once(timeout_sec=0.1)
    except ParamError as e:
        print(f"[{name}] bad parameter, not starting: {e}", file=sys.stderr, flush=True)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        sys.exit(2)
    except (KeyboardInterrupt, ExternalShutdownException, Finished):
        pass
    if node is not None:
        closer = getattr(node, "close", None)
        if closer is not None:
            try:
                closer()
            except Exception as e:  # pragma: no cover - best effort on shutdown
                print(f"[{name}] close: {e}", file=sys.stderr)
        node.destroy_node()
    rclpy.try_shutdown()


def robot_index(node, given: int) -> int:
    """The robot index: ``given`` when >= 0, else K of the node's namespace /robotK."""
    if given >= 0:
        return given
    ns = node.get_namespace().strip("/").split("/")[-1]
    if ns.startswith("robot") and ns[5:].isdigit():
        return int(ns[5:])
    raise ParamError(f"parameter 'robot_id' = {given} and namespace {node.get_namespace()!r}: "
                     "allowed a robot_id >= 0, or -1 with a namespace /robotK")

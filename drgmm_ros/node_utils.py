"""What every node shares: the loopback environment, parameter declaration with descriptions and ranges, status
publishing, and a ``main`` that accepts ``--ros-args`` exactly as ``ros2 run`` passes them."""

from __future__ import annotations

import signal
import sys
import time
from typing import Any, Callable, Sequence

from . import env

env.configure()  # before rclpy is imported anywhere

import rclpy  # noqa: E402
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,  # noqa: E402
                                SetParametersResult)
from rclpy.node import Node  # noqa: E402


def declare(node: Node, name: str, default: Any, description: str, *, lo: float | None = None,
            hi: float | None = None, choices: Sequence[str] | None = None, read_only: bool = False) -> Any:
    """Declare a parameter with a description (and a numeric range or a list of choices); returns its value."""
    d = ParameterDescriptor(description=description + (f" One of: {', '.join(choices)}." if choices else ""),
                            read_only=read_only)
    if lo is not None and hi is not None:
        if isinstance(default, bool):
            pass
        elif isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        elif isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    node.declare_parameter(name, default, d)
    value = node.get_parameter(name).value
    if choices is not None and value not in choices:
        raise ValueError(f"parameter {name}={value!r} must be one of {list(choices)}")
    return value


def choices_guard(node: Node, allowed: dict[str, Sequence[str]],
                  extra: Callable[[list], SetParametersResult | None] | None = None) -> None:
    """Reject run-time parameter changes outside the allowed choices (ranges are enforced by rclpy itself)."""

    def check(params: list) -> SetParametersResult:
        for p in params:
            if p.name in allowed and p.value not in allowed[p.name]:
                return SetParametersResult(successful=False,
                                           reason=f"{p.name} must be one of {list(allowed[p.name])}")
        if extra is not None:
            r = extra(params)
            if r is not None:
                return r
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)


def run(node_factory: Callable[[], Node], argv: Sequence[str] | None = None,
        executor_threads: int = 1) -> int:
    """rclpy.init with the given arguments (``--ros-args`` and all), spin until SIGINT/SIGTERM, clean shutdown."""
    args = list(sys.argv if argv is None else argv)
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
    except Exception as exc:  # a bad parameter or a bad model file: one line, non-zero exit
        print(f"{args[0] if args else 'node'}: error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

    executor = MultiThreadedExecutor(executor_threads) if executor_threads > 1 else SingleThreadedExecutor()
    executor.add_node(node)

    def stop(*_: Any) -> None:
        executor.create_task(lambda: None)
        rclpy.try_shutdown()

    signal.signal(signal.SIGTERM, stop)
    try:
        executor.spin()
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    except RuntimeError:
        # a SIGINT that lands while the executor takes a message breaks the take (rclpy: "Unable to convert call
        # argument") before Python raises the KeyboardInterrupt it is pending: that is the requested shutdown
        try:
            time.sleep(0.2)  # a pending SIGINT surfaces here
        except KeyboardInterrupt:
            pass
        else:
            if rclpy.ok():
                raise
    finally:
        try:
            node.destroy_node()
        except Exception:
            pass
        rclpy.try_shutdown()
    return 0

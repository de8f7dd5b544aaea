"""What both nodes share: the latched QoS profile, the scenario parameters, input-message
conversion that drops a bad message with a warning, and ``main()`` (init, spin, clean shutdown)."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Callable, Optional

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from msg_adapters.parameters import load_params_file, parameter_defaults, scalar_descriptor

from .paths import default_params_path

DROPPED = object()  # what ``convert_input`` returns for a message it dropped


def latched_qos(depth: int = 1) -> QoSProfile:
    """Reliable + transient local: a late subscriber still gets the last ``depth`` messages."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def declare_scenario_parameters(node: Node, keys: tuple[str, ...]) -> Path:
    """Declare each scenario key as a parameter with its descriptor, the default from the installed
    params file (``config/params.yaml``); returns that file's path."""
    path = default_params_path()
    defaults = parameter_defaults(load_params_file(path, node.get_name()), keys)
    for key in keys:
        node.declare_parameter(key, defaults[key], scalar_descriptor(key))
    return path


def convert_input(node: Node, topic: str, keeping: str, convert: Callable[[], Any]) -> Any:
    """``convert()`` an input message; a bad one (``ValueError``, which ``ScenarioError`` is) is dropped
    with a warning naming the problem, any other error is logged; both return ``DROPPED`` (a callback
    never raises, and the node keeps its previous ``keeping``)."""
    try:
        return convert()
    except ValueError as exc:
        node.get_logger().warning(f"dropped a {topic} message: {exc}; keeping the previous {keeping}")
    except Exception as exc:
        node.get_logger().error(f"{topic} callback failed: {exc!r}")
    return DROPPED


def run_node(make_node: Callable[[], Node], name: str, num_threads: int, args: Optional[list[str]] = None) -> int:
    """Spin the node until Ctrl-C or an external shutdown; 0 then, 2 if it cannot start (the message says why)."""
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        executor = MultiThreadedExecutor(num_threads=num_threads)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # bad parameter file, bad override: say which and exit non-zero
        print(f"{name}: cannot start: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0

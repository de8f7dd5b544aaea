"""What both nodes share: ``ManagedNode`` (the lifecycle base: autostart, state label, a
``destroy_node`` that ends the node), the QoS profiles, the scenario parameters, input-message
conversion that drops a bad message with a warning, taking a burst of pending requests at once,
and ``main()`` (init, spin, clean shutdown)."""
from __future__ import annotations

import os
import signal
import sys
import threading
from pathlib import Path
from typing import Any, Callable, Optional

import rclpy
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from msg_adapters.parameters import flag_descriptor, load_params_file, parameter_defaults, scalar_descriptor

from uav_isac_ros.operations.qos_match import Endpoint, unmatched_publishers
from uav_isac_ros.paths import default_params_path

DROPPED = object()  # what ``convert_input`` returns for a message it dropped
RESULTS_DEPTH = 2000  # answers kept for a slow reader (a burst of 1000 requests fits twice)
TAKE_AT_ONCE = 256  # requests answered together in one callback (vectorized)
QOS_WATCH_S = 2.0  # how often a node reads the graph for publishers its subscriptions cannot match (QuietEvents)


def latched_qos(depth: int = 1) -> QoSProfile:
    """Reliable + transient local: a late subscriber still gets the last ``depth`` messages."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def request_qos() -> QoSProfile:
    """Reliable, KEEP_ALL, volatile: a request subscription keeps every request until it is answered."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def vehicle_pose_qos() -> QoSProfile:
    """Best effort, volatile, depth 10 (CONTRACT section 5): matches a reliable publisher and MAVROS' sensor-data
    ``/mavros/local_position/pose`` alike; a late pose is worth nothing, so none is kept."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def results_qos(depth: int = RESULTS_DEPTH) -> QoSProfile:
    """Reliable, volatile, a deep KEEP_LAST: answers to a burst wait for a slow reader, and a reader
    that stopped acknowledging can never block the publisher (KEEP_ALL could)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def take_pending(subscription, limit: int = TAKE_AT_ONCE) -> list:
    """Up to ``limit`` more messages already waiting on ``subscription``, taken the way the executor
    takes one (``handle.take_message``), so a burst is answered in vectorized batches instead of one
    executor round per message. Every message taken is returned exactly once; on any error (an rclpy
    without this handle API, a destroyed subscription) the messages taken so far are returned."""
    out: list = []
    try:
        with subscription.handle:
            while len(out) < limit:
                info = subscription.handle.take_message(subscription.msg_type, subscription.raw)
                if info is None:
                    break
                out.append(info[0])
    except Exception:  # noqa: BLE001 - a missing API or a destroyed handle: answer what was taken
        pass
    return out


class QuietEvents:
    """Publishers and subscriptions without QoS event handlers (a node passes its own ``event_callbacks`` to
    watch one).

    rclpy gives every publisher and subscription two default handlers: incompatible QoS and incompatible type.
    With any handler attached, Fast DDS' wait (rmw_fastrtps 8.4, Jazzy) can return at once, thousands of times
    a second, for seconds on end, while another participant joins or leaves the domain. Measured around a
    planner's ``kill -9`` and restart (14 cycles each): the trajectory server's executor thread at 80 to 98 % of
    a core for 2 to 7 s with the default handlers and with the incompatible-QoS handler alone, 1 to 3 % with
    none. That loop releases the GIL and takes it again within microseconds, and a Python thread waiting for the
    GIL then loses it as long: the setpoint thread (niceness -10) woke up to 2.4 s late, past PX4's 0.5 s
    OFFBOARD timeout. What the handlers told is not lost: a QoS mismatch shows in the graph
    (``get_publishers_info_by_topic``) and as a subscriber that never receives; the QoS of every topic is in
    docs/ros_interfaces.md."""

    def create_publisher(self, msg_type, topic: str, qos_profile, **kwargs):
        kwargs.setdefault("event_callbacks", PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(msg_type, topic, qos_profile, **kwargs)

    def create_subscription(self, msg_type, topic: str, callback, qos_profile, **kwargs):
        kwargs.setdefault("event_callbacks", SubscriptionEventCallbacks(use_default_callbacks=False))
        return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)

    def watch_publisher_qos(self, period_s: float = QOS_WATCH_S, callback_group=None) -> None:
        """What the event handlers told, from the graph: every ``period_s`` a warning, once, for each publisher
        that cannot match one of this node's subscriptions (``report_unmatched_publishers``)."""
        self.create_timer(period_s, self.report_unmatched_publishers, callback_group=callback_group)

    def report_unmatched_publishers(self) -> list[str]:
        """The publishers that cannot match a subscription of this node (``operations/qos_match.py``), one line each;
        a line not reported before is logged as a warning (again after it went away and came back)."""
        me = self.get_fully_qualified_name()
        lines: list[str] = []
        try:
            for sub in list(self.subscriptions):
                offers = [_endpoint(f"{info.node_namespace.rstrip('/')}/{info.node_name}", info.qos_profile)
                          for info in self.get_publishers_info_by_topic(sub.topic_name)]
                lines += unmatched_publishers(sub.topic_name, _endpoint(me, sub.qos_profile), offers)
        except Exception:  # noqa: BLE001 - the node is shutting down: nothing to report
            return []
        reported = getattr(self, "_unmatched_reported", set())
        for line in lines:
            if line not in reported:
                self.get_logger().warning(line + " (its QoS cannot match: see docs/ros_interfaces.md, \"QoS that clients need\")")
        self._unmatched_reported = set(lines)
        return lines


def _endpoint(node: str, qos: QoSProfile) -> Endpoint:
    return Endpoint(node, qos.reliability.name.lower(), qos.durability.name.lower())


class ManagedNode(QuietEvents, LifecycleNode):
    """A lifecycle node whose ``destroy_node`` really ends it.

    rclpy's ``LifecycleNode`` keeps its state machine (which holds the rcl node) until the garbage
    collector breaks the node's reference cycles. Only then does rcl finalize the node, and that
    unregisters the process-wide /rosout publisher of the node's *name*: a node of the same name
    created since (a new world in the same process: tests, a restart) then logs nothing to /rosout.
    Releasing the state machine here finalizes the node at ``destroy_node`` instead.

    The node serves (answers requests, plans) only while active: ``_serving`` is set by
    ``on_activate`` and cleared by every transition out of it; subclasses add their own work.
    """

    _serving = False

    def declare_autostart(self) -> None:
        """The read-only ``autostart`` parameter ``start_lifecycle`` reads."""
        self.declare_parameter("autostart", True, flag_descriptor(
            "autostart", "configure and activate the node at start (lifecycle); read at start only", read_only=True))

    def start_lifecycle(self) -> None:
        """With ``autostart`` true, configure and activate the node (as Nav2's servers do)."""
        if not self.get_parameter("autostart").value:
            self.get_logger().info("autostart is false: the node is unconfigured; configure and activate it with "
                                   f"{self.resolve_service_name('~/change_state')}")
            return
        try:
            for transition, name in ((self.trigger_configure, "configure"), (self.trigger_activate, "activate")):
                ret = transition()
                if ret != TransitionCallbackReturn.SUCCESS:
                    raise RuntimeError(f"autostart: the {name} transition returned {ret.to_label()}")
        except BaseException:
            # The constructor raises, so ``run_node`` has no node to destroy: what configure started (the
            # planner's worker process, the trajectory server's stream) ends here. A stop signal at activation
            # makes rclpy raise after ``on_activate`` ran (the transition event has no valid context to go to).
            try:
                self.destroy_node()
            except Exception:  # noqa: BLE001 - the constructor's own error is the one to report
                pass
            raise

    def inactive_text(self, what: str) -> str:
        """The answer of a node that is not active: ``inactive: the <what> is <state>; activate it (<change_state>)``."""
        return (f"inactive: the {what} is {self.lifecycle_state()}; activate it "
                f"({self.resolve_service_name('~/change_state')})")

    def lifecycle_state(self) -> str:
        """The label of the current state (``unconfigured``, ``inactive``, ``active``, ...)."""
        try:
            return str(self._state_machine.current_state[1])  # rclpy keeps it there; there is no public getter
        except Exception:  # noqa: BLE001
            return "unknown"

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._serving = False
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._serving = False
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self) -> None:
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()


def declare_scenario_parameters(node: Node, keys: tuple[str, ...]) -> Path:
    """Declare each scenario key as a parameter with its descriptor, the default from the installed
    params file (``config/params.yaml``); returns that file's path."""
    path = default_params_path()
    defaults = parameter_defaults(load_params_file(path, node.get_name()), keys)
    for key in keys:
        node.declare_parameter(key, defaults[key], scalar_descriptor(key))
    return path


def log_callback_error(node: Node, what: str, exc: BaseException, **log_options: Any) -> None:
    """A callback's error, logged as ``<what> failed: <exc>`` while the context is up. Once a stop signal has shut
    the context down, a publish under way fails with "context is invalid": that is the node ending, not an error,
    and it is logged at debug level only (a node stopped by a signal logs no error; CONTRACT section 5)."""
    if node.context.ok():
        node.get_logger().error(f"{what} failed: {exc!r}", **log_options)
    else:
        node.get_logger().debug(f"{what} not done at shutdown: {exc!r}")


def convert_input(node: Node, topic: str, keeping: str, convert: Callable[[], Any]) -> Any:
    """``convert()`` an input message; a bad one (``ValueError``, which ``ScenarioError`` is) is dropped
    with a warning naming the problem, any other error is logged; both return ``DROPPED`` (a callback
    never raises, and the node keeps its previous ``keeping``)."""
    try:
        return convert()
    except ValueError as exc:
        node.get_logger().warning(f"dropped a {topic} message: {exc}; keeping the previous {keeping}")
    except Exception as exc:
        log_callback_error(node, f"{topic} callback", exc)
    return DROPPED


class _StopSignals:
    """SIGINT and SIGTERM shut the ROS context down (the executor then returns); no handler raises, so a
    signal at any moment of start-up, spinning or shutdown ends the node without a traceback.

    The handler itself only writes a byte to a pipe; a thread started here reads it and shuts the context down.
    A handler runs on the main thread wherever that thread was, and rclpy's ``Context.ok`` (which the executor's
    loop calls at every turn) holds the context's lock, a ``threading.Lock``: a ``try_shutdown`` in the handler
    waited for that lock under its own holder for ever (a CI stress run: the follower did not end within 30 s
    of SIGINT, its main thread in ``try_shutdown`` inside ``ok``). ``os.write`` takes no Python lock.
    """

    def __init__(self, context: Optional[rclpy.context.Context] = None) -> None:
        self.received: Optional[int] = None
        self._context = context
        read_fd, write_fd = os.pipe()
        os.set_blocking(write_fd, False)  # a handler never waits (the pipe holds 64 KiB of signals)
        self._read_fd: Optional[int] = read_fd
        self._write_fd: Optional[int] = write_fd
        self._thread = threading.Thread(target=self._shut_down_at_a_signal, name="stop-signals", daemon=True)
        self._thread.start()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)

    def _handle(self, signum, frame) -> None:  # noqa: ARG002 - the signal handler's signature
        self.received = signum
        fd = self._write_fd  # None once closed (``close`` runs on this same thread: it cannot be half done here)
        if fd is not None:
            try:
                os.write(fd, b"s")
            except OSError:  # a full pipe: a shutdown is already asked
                pass

    def _shut_down_at_a_signal(self) -> None:
        try:
            asked = os.read(self._read_fd, 1)
        except OSError:
            return
        if asked == b"s":
            try:
                rclpy.try_shutdown(context=self._context)
            except Exception:  # noqa: BLE001 - a context already gone: the node is ending anyway, without a traceback
                pass

    def close(self) -> None:
        """End the thread (a later signal is then ignored, as one after the shutdown always was) and the pipe."""
        fd, self._write_fd = self._write_fd, None
        if fd is None:
            return
        try:
            os.write(fd, b"q")
        except OSError:
            pass
        self._thread.join(5.0)
        os.close(fd)
        if not self._thread.is_alive():
            os.close(self._read_fd)


def run_node(make_node: Callable[[], Node], name: str, num_threads: int, args: Optional[list[str]] = None) -> int:
    """Spin the node until a stop signal or an external shutdown: 0 then (also for a signal during
    start-up or shutdown), 2 if it cannot start (bad parameter file, bad override; the message says
    why), 1 if it fails while running (the error is printed). The node's ``ready_text`` is logged
    once the executor spins (not when the node is built)."""
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - bad --ros-args
        print(f"{name}: cannot start: {exc}", file=sys.stderr)
        return 2
    stop = _StopSignals()
    node = None
    executor = None
    code = 0
    try:
        try:
            node = make_node()
        except Exception as exc:  # noqa: BLE001
            if stop.received is not None or not rclpy.ok():
                return 0  # stopped while starting: the context went down under the constructor
            print(f"{name}: cannot start: {exc}", file=sys.stderr)
            return 2
        if stop.received is not None or not rclpy.ok():
            return 0
        executor = MultiThreadedExecutor(num_threads=num_threads)
        executor.add_node(node)
        text = getattr(node, "ready_text", f"{name} ready")
        executor.create_task(lambda: node.get_logger().info(text))  # runs once the executor spins
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 - the executor itself failed: not a start-up error
        if stop.received is None and rclpy.ok():
            print(f"{name}: stopped by an error: {type(exc).__name__}: {exc}", file=sys.stderr)
            code = 1
    finally:
        try:
            if node is not None:
                node.destroy_node()
            if executor is not None:
                executor.shutdown(timeout_sec=5.0)  # after destroy_node, which stops a running plan first
        except Exception as exc:  # noqa: BLE001 - nothing at shutdown is worth a traceback
            if stop.received is None:
                print(f"{name}: error at shutdown: {type(exc).__name__}: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        stop.close()
    return code

"""Helpers of the ROS tests: a background executor in an isolated context, deadline waits, node processes."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Optional

import rclpy
from rclpy._rclpy_pybind11 import InvalidHandle
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, ShutdownException
from rclpy.node import Node

from uav_isac_ros.nodes.base import QuietEvents

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
PARAMS = ROOT / "config" / "params.yaml"
PAPER = ROOT / "config" / "paper.yaml"


def child_pids(parent_pid: int, command_has: Optional[bytes] = None) -> list[int]:
    """The processes whose parent is ``parent_pid`` (any of its threads), read from /proc; with ``command_has``
    only those whose command line holds it (``b"uav_isac_ros.planner.worker"``: the planning workers)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) != parent_pid:
                continue
            if command_has is not None and command_has not in (stat.parent / "cmdline").read_bytes():
                continue
        except (OSError, ValueError, IndexError):  # ended meanwhile
            continue
        out.append(int(stat.parent.name))
    return out


def wait_until(predicate: Callable[[], Any], timeout_s: float, what: str, poll_s: float = 0.02,
               raise_on_timeout: bool = True) -> Any:
    """Poll ``predicate`` (the executor spins in its own thread) until truthy; fail naming ``what``
    (or return the last falsy value, with ``raise_on_timeout`` false)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            if not raise_on_timeout:
                return value
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(poll_s)


def repeat_until(act: Callable[[], Any], found: Callable[[], Any], timeout_s: float, what: str,
                 every_s: float = 0.5) -> Any:
    """Do ``act`` again every ``every_s`` until ``found()`` is truthy: a message sent while discovery
    still settles may be lost, a repeated one is not (the caller tolerates the repeats)."""
    def attempt():
        act()
        return wait_until(found, every_s, what, raise_on_timeout=False)
    return wait_until(attempt, timeout_s, what)


class TestNode(QuietEvents, Node):
    """A plain node whose publishers and subscriptions have no QoS event handlers."""


class Spinner:
    """An isolated rclpy context with a MultiThreadedExecutor spinning in a background thread."""

    def __init__(self, num_threads: int = 6):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=num_threads, context=self.context)
        self.nodes: list[Node] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        """``executor.spin`` that survives rclpy's race of a test destroying a publisher or subscription while this
        thread builds its wait set (``InvalidHandle: cannot use Destroyable because destruction was requested``, seen
        once in a CI run: it ended the spin thread, and every later test of the module timed out): the next turn
        goes on without the destroyed entity."""
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin()  # returns at shutdown
                return
            except InvalidHandle:
                continue
            except (ShutdownException, ExternalShutdownException):
                return

    def add(self, node: Node) -> Node:
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def node(self, name: str, **kwargs: Any) -> Node:
        """A test node of this world, without QoS event handlers as the project's nodes (``QuietEvents``: with
        them, Fast DDS' wait can spin for seconds while a node process starts or dies, and starve this
        process' other threads of the GIL)."""
        return self.add(TestNode(name, context=self.context, **kwargs))

    def close(self) -> None:
        """Stop spinning, destroy the nodes (a planner cancels and waits for its running plan), wait for
        callbacks still running, then shut the context down: every rcl node of this world ends here, not
        later (a late end unregisters the /rosout publisher of a same-named node of the next world)."""
        self._stop.set()
        self.executor.shutdown(timeout_sec=10.0)  # rclpy 7.1 does not wait for running callbacks here
        self._thread.join(timeout=10.0)  # spin() has returned: no wait set holds a node any more
        for node in reversed(self.nodes):
            node.destroy_node()
        self.executor._executor.shutdown(wait=True)  # the worker pool: running callbacks end (rclpy internal)
        rclpy.try_shutdown(context=self.context)


class Collector:
    """Messages of one subscription, thread-safe."""

    def __init__(self, node: Node, msg_type, topic: str, qos):
        self._lock = threading.Lock()
        self._msgs: list = []
        self.sub = node.create_subscription(msg_type, topic, self._cb, qos)

    def _cb(self, msg) -> None:
        with self._lock:
            self._msgs.append(msg)

    @property
    def messages(self) -> list:
        with self._lock:
            return list(self._msgs)

    def clear(self) -> None:
        with self._lock:
            self._msgs.clear()

    def wait_for(self, predicate: Callable[[Any], bool], timeout_s: float, what: str):
        """The first message satisfying ``predicate``."""
        def find():
            for m in self.messages:
                if predicate(m):
                    return m
            return None
        return wait_until(find, timeout_s, what)


def call(client, request, timeout_s: float, what: str = ""):
    assert client.wait_for_service(timeout_sec=min(timeout_s, 20.0)), f"service {client.srv_name} not available"
    future = client.call_async(request)
    wait_until(future.done, timeout_s, what or f"the answer of {client.srv_name}")
    return future.result()


def console_script(name: str, folder: Path) -> Path:
    """The venv's console script ``name``, or (a venv installed before the script existed) an equivalent
    wrapper written to ``folder`` that calls the same ``uav_isac_ros.nodes.launch`` function."""
    exe = BIN / name
    if exe.exists():
        return exe
    wrapper = folder / f"{name}-script"
    wrapper.write_text(f"#!{sys.executable}\nimport sys\nfrom uav_isac_ros.nodes.launch import {name.replace('-', '_')}\n"
                       f"sys.exit({name.replace('-', '_')}())\n")
    wrapper.chmod(0o755)
    return wrapper


class NodeProcess:
    """A console-script node (venv bin) in a subprocess, its output in a log file."""

    def __init__(self, name: str, args: list[str], log_dir: Path, env: Optional[dict] = None, exe: Optional[Path] = None):
        self.name = name
        self.log = log_dir / f"{name}.log"
        exe = exe or BIN / name
        assert exe.exists(), f"{exe} missing: run `make venv` (it installs the console scripts)"
        with open(self.log, "w") as fh:
            self.proc = subprocess.Popen([str(exe), *args], stdout=fh, stderr=subprocess.STDOUT,
                                         env=env or dict(os.environ), cwd=ROOT)

    def text(self) -> str:
        return self.log.read_text()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_for_log(self, needle: str, timeout_s: float, count: int = 1) -> None:
        """Wait until ``needle`` appears ``count`` times in the node's output."""
        try:
            wait_until(lambda: self.text().count(needle) >= count or not self.alive(), timeout_s, f"'{needle}' x{count} in {self.log}")
        except AssertionError as exc:
            raise AssertionError(f"{exc}\n--- last output ---\n{self.text()[-3000:]}") from None
        assert self.text().count(needle) >= count, f"{self.name} exited with {self.proc.returncode}:\n{self.text()[-3000:]}"

    def stop(self, timeout_s: float = 15.0) -> int:
        """SIGINT and wait; the exit code (killed and -9 if it did not stop)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                return -9
        return self.proc.returncode

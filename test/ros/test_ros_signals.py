"""SIGINT or SIGTERM at any moment of a node's life ends it with exit 0 and no traceback (CONTRACT section 5).

Each node is started as its console script and signalled at delays spread over its start-up (imports,
rclpy.init, the constructor, the planning worker's spawn, activation) and its running state. The delays
count from the moment the package's first code runs (``nodes.launch`` has installed its handlers: the
process catches SIGTERM); before that the interpreter itself is starting, which no Python code can guard.
"""
from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from .rostest_utils import BIN, PARAMS

DELAYS_S = (0.0, 0.05, 0.15, 0.3, 0.45, 0.6, 0.8, 1.0, 1.3, 1.7, 2.2, 3.0)


def _caught_signals(pid: int) -> int:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("SigCgt:"):
            return int(line.split()[1], 16)
    return 0


def _wait_for_handlers(pid: int, timeout_s: float = 20.0) -> None:
    """Until the process catches SIGTERM (the interpreter does not; ``nodes.launch`` does)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            if _caught_signals(pid) & (1 << (signal.SIGTERM - 1)):
                return
        except FileNotFoundError:
            return
        time.sleep(0.001)
    raise AssertionError(f"process {pid} did not install its signal handlers within {timeout_s:g} s")


def node_command(name: str) -> list[str]:
    """The console script; a venv installed before the ``follower`` existed runs its entry point through Python."""
    if name == "follower" and not (BIN / name).exists():
        return [sys.executable, "-c", "import sys; from uav_isac_ros.nodes.launch import follower; sys.exit(follower())"]
    return [str(BIN / name)]


@pytest.mark.parametrize("name", ["planner", "sensing", "follower"])
@pytest.mark.parametrize("delay_s", DELAYS_S)
def test_a_stop_signal_at_any_moment_exits_0_without_a_traceback(name, delay_s, tmp_path):
    sig = signal.SIGINT if DELAYS_S.index(delay_s) % 2 == 0 else signal.SIGTERM
    log = tmp_path / f"{name}.log"
    extra = ["-p", f"state_dir:={tmp_path / 'state'}"] if name == "planner" else []
    with open(log, "w") as fh:
        proc = subprocess.Popen([*node_command(name), "--ros-args", "--params-file", str(PARAMS), *extra],
                                stdout=fh, stderr=subprocess.STDOUT)
    try:
        _wait_for_handlers(proc.pid)
        time.sleep(delay_s)
        proc.send_signal(sig)
        try:
            code = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:  # still running: its threads' stacks into the log (nodes.launch), then fail
            proc.send_signal(signal.SIGQUIT)
            time.sleep(1.0)
            raise AssertionError(f"{name} did not end within 30 s of {sig.name}: {log.read_text()[-6000:]}") from None
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log.read_text()
    assert "Traceback" not in text and "RCLError" not in text, text[-3000:]
    assert code == 0, (code, sig.name, text[-3000:])


def test_sigquit_prints_every_threads_stack_and_the_node_goes_on(tmp_path):
    log = tmp_path / "sensing.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen([*node_command("sensing"), "--ros-args", "--params-file", str(PARAMS)],
                                stdout=fh, stderr=subprocess.STDOUT)
    try:
        _wait_for_handlers(proc.pid)
        proc.send_signal(signal.SIGQUIT)
        end = time.monotonic() + 20.0
        while "most recent call first" not in log.read_text() and time.monotonic() < end:
            time.sleep(0.05)
        assert "most recent call first" in log.read_text(), log.read_text()[-3000:]
        assert proc.poll() is None  # it goes on
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


STOP_UNDER_THE_CONTEXT_LOCK = """
import os, signal, sys, time
import rclpy
from uav_isac_ros.nodes.base import _StopSignals

context = rclpy.Context()
rclpy.init(context=context)
stop = _StopSignals(context)
with context._lock:  # where a node's main thread mostly is: the executor's loop inside Context.ok
    os.kill(os.getpid(), signal.SIGINT)  # its handler runs here, on this thread, under the lock
    time.sleep(0.2)
end = time.monotonic() + 10.0
while context.ok() and time.monotonic() < end:
    time.sleep(0.01)
stop.close()
print("ok" if not context.ok() else "still up", signal.Signals(stop.received).name)
"""


def test_a_stop_signal_that_lands_inside_context_ok_shuts_the_context_down():
    """A SIGINT while the main thread holds the context's lock (``Context.ok``, at every turn of the executor): the
    handler must not take that lock itself. Before the fix it did (``rclpy.try_shutdown`` in the handler) and the
    node hung for ever (a stress run of the test above: the follower did not end within 30 s of SIGINT)."""
    proc = subprocess.run([sys.executable, "-c", STOP_UNDER_THE_CONTEXT_LOCK], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0 and proc.stdout.split() == ["ok", "SIGINT"], (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr


class _Logger:
    def __init__(self):
        self.lines = []

    def error(self, text, **options):
        self.lines.append(("error", text, options))

    def debug(self, text, **options):
        self.lines.append(("debug", text, options))


class _Node:
    def __init__(self, up: bool):
        self.context = type("Context", (), {"ok": lambda _self: up})()
        self.logger = _Logger()

    def get_logger(self):
        return self.logger


def test_a_callbacks_error_is_an_error_while_the_context_is_up_and_debug_once_it_is_shut_down():
    """A publish that a stop signal's shutdown cuts (a timer on an executor thread) is the node ending: no ERROR line
    (the stress run of the test above: "status failed: RCLError(... context is invalid)" in the sensing node's log)."""
    from uav_isac_ros.nodes.base import log_callback_error

    up, down = _Node(True), _Node(False)
    exc = RuntimeError("Failed to publish: publisher's context is invalid")
    log_callback_error(up, "status", exc, throttle_duration_sec=5.0)
    log_callback_error(down, "status", exc, throttle_duration_sec=5.0)
    assert up.logger.lines == [("error", f"status failed: {exc!r}", {"throttle_duration_sec": 5.0})]
    assert down.logger.lines == [("debug", f"status not done at shutdown: {exc!r}", {})]

"""Plans in a worker process: a solver that crashes, aborts or runs out of memory fails that plan only.

``PlanWorker`` keeps one spawned process (started once, so a plan does not pay for the imports)
that runs ``planner.plan`` for each job and sends back its progress records and its
``PlanResult``. The caller's process (the planner node: setpoints, latched outputs, services) never
runs native solver code. CONTRACT section 5, "Faults":

* the worker dies (a signal, the out-of-memory killer, an abort in IPOPT or Clarabel): the plan is
  ``failed`` with ``ReasonCode.WORKER_DIED`` and "planning worker died (...)"; the next plan starts
  a new worker;
* ``should_stop`` returns True: the worker's plan is asked to stop (it polls a shared flag with
  its clock); one that has not answered within ``stop_grace_s`` (1 s) is killed, and the plan is
  ``cancelled``;
* ``memory_limit_mb``: the worker's address space is capped (``RLIMIT_AS``), so a runaway plan
  ends in a ``MemoryError``, a clean ``failed`` plan (``ReasonCode.OUT_OF_MEMORY``), instead of
  the kernel killing a process.

The worker is spawned (not forked: the parent is a multi-threaded ROS process), so it starts with
a fresh interpreter and imports only the planner.
"""
from __future__ import annotations

import multiprocessing as mp
import signal
import threading
import time
import traceback
from typing import Callable, Optional

import numpy as np

from uav_isac_ros.planner.records import IterationRecord
from uav_isac_ros.planner.result import PlanResult
from uav_isac_ros.planner.status import PlanStatus, ReasonCode
from uav_isac_ros.scenario import Scenario

STOP_GRACE_S = 1.0  # a worker that has not stopped this long after the stop flag is killed
START_TIMEOUT_S = 60.0  # a worker that has not said it is ready by then is killed (its plan fails)
_READY, _RECORD, _RESULT, _ERROR = "ready", "record", "result", "error"


def _signal_name(exitcode: Optional[int]) -> str:
    if exitcode is None:
        return "still running"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


def _die_with_parent() -> None:
    """Linux: the kernel kills the worker when its parent dies (a SIGKILLed node leaves no orphan plan)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _serve(conn, stop_flag, memory_limit_mb: Optional[float]) -> None:
    """The worker's loop: one job at a time, records and the result back through ``conn``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole process group: the parent decides
    _die_with_parent()
    if memory_limit_mb is not None:
        import resource

        limit = int(memory_limit_mb * 2**20)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    from uav_isac_ros.planner import plan  # the imports happen once, in the worker

    conn.send((_READY, None))
    while True:
        try:
            job = conn.recv()
        except EOFError:  # the parent went away
            return
        if job is None:
            return
        try:
            res = plan(job["scenario"], method=job["method"], initial_xy_m=job["initial_xy_m"],
                       fixed_start_m=job["fixed_start_m"], should_stop=stop_flag.is_set,
                       progress=lambda rec: conn.send((_RECORD, rec)))
            conn.send((_RESULT, res))
        except MemoryError:
            conn.send((_ERROR, (ReasonCode.OUT_OF_MEMORY, f"the plan ran out of the worker's memory "
                                                          f"(worker_memory_limit_mb = {memory_limit_mb:g})")))
        except Exception as exc:  # noqa: BLE001 - any planner error is this plan's failure, reported
            conn.send((_ERROR, (ReasonCode.SOLVER_FAILURE, f"planner failure: {exc!r}\n{traceback.format_exc()}")))


class PlanWorker:
    """One planning process, reused across plans, replaced when it dies or must be killed."""

    def __init__(self, memory_limit_mb: Optional[float] = None, stop_grace_s: float = STOP_GRACE_S):
        self.memory_limit_mb = memory_limit_mb
        self.stop_grace_s = stop_grace_s
        self._ctx = mp.get_context("spawn")
        self._proc = None
        self._conn = None
        self._stop_flag = self._ctx.Event()
        self._lock = threading.Lock()  # one plan at a time

    @property
    def pid(self) -> Optional[int]:
        """The worker's process id (None before the first plan or after it died)."""
        return self._proc.pid if self._proc is not None and self._proc.is_alive() else None

    def start(self, timeout_s: float = START_TIMEOUT_S) -> None:
        """Start the worker now (else the first plan starts it) and wait until it has imported the planner."""
        if self._proc is not None and self._proc.is_alive():
            return
        self._discard()
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(target=_serve, args=(child, self._stop_flag, self.memory_limit_mb),
                                 name="uav-isac-plan-worker", daemon=True)
        # the worker starts with SIGINT blocked (the mask survives exec): a Ctrl-C to the process group during
        # its imports must not print a traceback; the parent ends it
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            proc.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        child.close()
        self._proc, self._conn = proc, parent
        if not parent.poll(timeout_s):
            self._discard()
            raise RuntimeError(f"the planning worker did not start within {timeout_s:g} s")
        kind, _ = parent.recv()
        if kind != _READY:
            self._discard()
            raise RuntimeError(f"the planning worker sent {kind!r} instead of ready")

    def warm_up(self) -> None:
        """Start the worker ahead of the first plan (a plan running meanwhile waits for it)."""
        with self._lock:
            self.start()

    def set_memory_limit(self, memory_limit_mb: Optional[float]) -> None:
        """A new cap takes effect with the next worker (the running one is replaced at the next plan)."""
        if memory_limit_mb != self.memory_limit_mb:
            self.memory_limit_mb = memory_limit_mb
            with self._lock:
                self._discard()

    def plan(self, scenario: Scenario, *, method: Optional[str] = None,
             progress: Optional[Callable[[IterationRecord], None]] = None, initial_xy_m: Optional[np.ndarray] = None,
             fixed_start_m: Optional[np.ndarray] = None, should_stop: Optional[Callable[[], bool]] = None,
             poll_s: float = 0.02) -> PlanResult:
        """``planner.plan`` in the worker; a dead or killed worker is a failed (or cancelled) PlanResult."""
        with self._lock:
            try:
                self.start()
            except RuntimeError as exc:
                return self._failed(scenario, method, ReasonCode.WORKER_DIED, f"planning worker died ({exc})")
            self._stop_flag.clear()  # before the job: a stop asked from now on reaches this plan
            self._conn.send({"scenario": scenario, "method": method, "initial_xy_m": initial_xy_m,
                             "fixed_start_m": fixed_start_m})
            stop_asked_at = None
            while True:
                if should_stop is not None and stop_asked_at is None and should_stop():
                    self._stop_flag.set()
                    stop_asked_at = time.monotonic()
                if stop_asked_at is not None and time.monotonic() - stop_asked_at > self.stop_grace_s:
                    self._kill()
                    return self._failed(scenario, method, ReasonCode.CANCELLED,
                                        f"cancelled: the planning worker did not stop within {self.stop_grace_s:g} s "
                                        f"and was killed", status=PlanStatus.CANCELLED)
                try:
                    ready = self._conn.poll(poll_s)
                    message = self._conn.recv() if ready else None
                except (EOFError, OSError):
                    message = None
                    ready = False
                    self._proc.join(1.0)
                if message is None:
                    if not self._proc.is_alive():
                        why = _signal_name(self._proc.exitcode)
                        self._discard()
                        return self._failed(scenario, method, ReasonCode.WORKER_DIED, f"planning worker died ({why})")
                    continue
                kind, body = message
                if kind == _RECORD:
                    if progress is not None:
                        progress(body)
                elif kind == _RESULT:
                    return body
                elif kind == _ERROR:
                    code, text = body
                    return self._failed(scenario, method, code, text)

    def close(self) -> None:
        """End the worker (asked first, then killed)."""
        with self._lock:
            if self._proc is not None and self._proc.is_alive():
                try:
                    self._conn.send(None)
                except (OSError, BrokenPipeError):
                    pass
                self._proc.join(1.0)
            self._discard()

    def _kill(self) -> None:
        if self._proc is not None and self._proc.is_alive():
            self._proc.kill()
            self._proc.join(5.0)
        self._discard()

    def _discard(self) -> None:
        if self._proc is not None and self._proc.is_alive():
            self._proc.kill()
            self._proc.join(5.0)
        if self._conn is not None:
            self._conn.close()
        self._proc, self._conn = None, None

    @staticmethod
    def _failed(scenario: Scenario, method: Optional[str], code: ReasonCode, reason: str,
                status: PlanStatus = PlanStatus.FAILED) -> PlanResult:
        return PlanResult(status=status, method=method or scenario.method, scenario=scenario, omega=None, reason=reason,
                          reason_code=code)

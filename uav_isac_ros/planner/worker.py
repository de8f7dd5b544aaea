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
* the plan's deadline (``time_limit_s``, CONTRACT section 6): the plan in the worker ends by its own clock
  (``planner.clock``); one that has not answered ``stop_grace_s`` after ``hard_limit_s(time_limit_s)`` (a native
  solver that does not return) is killed, and the plan is ``failed`` with ``ReasonCode.TIME_LIMIT``;
* ``memory_limit_mb``: the worker's address space is capped (``RLIMIT_AS``), so a runaway plan
  ends in a ``MemoryError``, a clean ``failed`` plan (``ReasonCode.OUT_OF_MEMORY``), instead of
  the kernel killing a process.

The worker is a fresh interpreter (``python -m uav_isac_ros.planner.worker``, not a fork of the
multi-threaded ROS process) that imports only the planner; jobs, records and results travel as
pickles over two pipes, and the stop flag is SIGUSR1 (sent again at every poll until the plan ends,
so no stop is lost between two jobs). It starts with SIGINT blocked (a Ctrl-C to the process group
is the parent's to handle). When its parent dies it ends too: the job pipe reaches its end, and a
running plan stops at its next poll (its parent id changed); an answer it cannot send (the parent's end
is closed, also before "ready") ends it quietly, with code 0 and no traceback in the node's log. (Not ``PR_SET_PDEATHSIG``: Linux sends
that when the *thread* that started the child exits, and the node starts it from a short-lived one.)
"""
from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import threading
import time
import traceback
from multiprocessing.connection import Connection
from typing import Callable, Optional

import numpy as np

from uav_isac_ros.planner.clock import hard_limit_s
from uav_isac_ros.planner.records import IterationRecord
from uav_isac_ros.planner.result import PlanResult
from uav_isac_ros.planner.status import PlanStatus, ReasonCode
from uav_isac_ros.scenario import Scenario

STOP_GRACE_S = 1.0  # a worker that has not stopped this long after the stop flag is killed
START_TIMEOUT_S = 60.0  # a worker that has not said it is ready by then is killed (its plan fails)
POLL_START_S = 0.05  # a start checks this often whether ``close`` was called meanwhile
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


_STOP = False  # set by SIGUSR1: the running plan's should_stop


def _on_stop(signum, frame) -> None:  # noqa: ARG001 - the signal handler's signature
    global _STOP
    _STOP = True


def _serve(jobs: Connection, answers: Connection, memory_limit_mb: Optional[float]) -> None:
    """The worker's loop: one job at a time, records and the result back through ``answers``."""
    global _STOP
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole process group: the parent decides
    signal.signal(signal.SIGUSR1, _on_stop)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGUSR1})
    parent = os.getppid()
    if memory_limit_mb is not None:
        import resource

        limit = int(memory_limit_mb * 2**20)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    from uav_isac_ros.planner import plan  # the imports happen once, in the worker

    answers.send((_READY, None))
    while True:
        try:
            job = jobs.recv()
        except (EOFError, OSError):  # the parent went away
            return
        if job is None:
            return
        _STOP = False
        try:  # an orphaned plan stops too: the parent that asked for it is gone
            res = plan(job["scenario"], method=job["method"], initial_xy_m=job["initial_xy_m"],
                       fixed_start_m=job["fixed_start_m"], should_stop=lambda: _STOP or os.getppid() != parent,
                       progress=lambda rec: answers.send((_RECORD, rec)))
            answers.send((_RESULT, res))
        except MemoryError:
            answers.send((_ERROR, (ReasonCode.OUT_OF_MEMORY, f"the plan ran out of the worker's memory "
                                                             f"(worker_memory_limit_mb = {memory_limit_mb:g})")))
        except Exception as exc:  # noqa: BLE001 - any planner error is this plan's failure, reported
            answers.send((_ERROR, (ReasonCode.SOLVER_FAILURE, f"planner failure: {exc!r}\n{traceback.format_exc()}")))


def _main(argv: list[str]) -> int:
    """``python -m uav_isac_ros.planner.worker JOBS_FD ANSWERS_FD [MEMORY_LIMIT_MB]``."""
    limit = float(argv[2]) if len(argv) > 2 else None
    try:
        _serve(Connection(int(argv[0]), writable=False), Connection(int(argv[1]), readable=False), limit)
    except BrokenPipeError:  # the parent closed its end (it ended or discarded this worker): no one to tell
        pass
    return 0


class PlanWorker:
    """One planning process, reused across plans, replaced when it dies or must be killed."""

    def __init__(self, memory_limit_mb: Optional[float] = None, stop_grace_s: float = STOP_GRACE_S):
        self.memory_limit_mb = memory_limit_mb
        self.stop_grace_s = stop_grace_s
        self._proc: Optional[subprocess.Popen] = None
        self._jobs: Optional[Connection] = None
        self._answers: Optional[Connection] = None
        self._lock = threading.Lock()  # one plan at a time
        self._closed = threading.Event()  # ``close`` was called: no new worker, a start waiting for "ready" gives up
        self.command = [sys.executable, "-m", "uav_isac_ros.planner.worker"]  # the worker's program (then its fds)

    @property
    def pid(self) -> Optional[int]:
        """The worker's process id (None before the first plan or after it died)."""
        return self._proc.pid if self._alive() else None

    @property
    def closed(self) -> bool:
        """``close`` was called: this worker plans no more."""
        return self._closed.is_set()

    def _alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def start(self, timeout_s: float = START_TIMEOUT_S) -> None:
        """Start the worker now (else the first plan starts it) and wait until it has imported the planner
        (``RuntimeError`` when it does not, or once ``close`` was called)."""
        if self._closed.is_set():
            raise RuntimeError("the planning worker was closed")
        if self._alive():
            return
        self._discard()
        job_r, job_w = os.pipe()
        ans_r, ans_w = os.pipe()
        args = [*self.command, str(job_r), str(ans_w)]
        if self.memory_limit_mb is not None:
            args.append(repr(float(self.memory_limit_mb)))
        # SIGINT blocked in the worker from its first instruction (the mask survives exec)
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            self._proc = subprocess.Popen(args, pass_fds=(job_r, ans_w), stdin=subprocess.DEVNULL, close_fds=True)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
            os.close(job_r)
            os.close(ans_w)
        self._jobs, self._answers = Connection(job_w, readable=False), Connection(ans_r, writable=False)
        end = time.monotonic() + timeout_s
        kind = None
        try:  # in short waits, so that ``close`` (a node's shutdown) need not wait for the worker's imports
            while not self._closed.is_set() and time.monotonic() < end:
                if self._answers.poll(min(POLL_START_S, max(end - time.monotonic(), 0.0))):
                    kind = self._answers.recv()[0]
                    break
        except (EOFError, OSError):
            kind = None
        if kind != _READY:
            why = ("closed while it started" if self._closed.is_set() else _signal_name(self._proc.poll())
                   if self._proc.poll() is not None else f"not ready within {timeout_s:g} s")
            self._discard()
            raise RuntimeError(f"the planning worker did not start ({why})")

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
            self._jobs.send({"scenario": scenario, "method": method, "initial_xy_m": initial_xy_m,
                             "fixed_start_m": fixed_start_m})
            stop_asked_at = None
            overdue_at = time.monotonic() + hard_limit_s(scenario.time_limit_s) + self.stop_grace_s
            while True:
                if time.monotonic() > overdue_at:  # the plan's own clock should have ended it: a stuck solver
                    self._discard()
                    return self._failed(scenario, method, ReasonCode.TIME_LIMIT,
                                        f"the planning worker did not answer within {hard_limit_s(scenario.time_limit_s):g} s "
                                        f"(time_limit_s = {scenario.time_limit_s:g} s) and {self.stop_grace_s:g} s more: "
                                        f"killed")
                if should_stop is not None and stop_asked_at is None and should_stop():
                    stop_asked_at = time.monotonic()
                if stop_asked_at is not None:
                    if time.monotonic() - stop_asked_at > self.stop_grace_s:
                        self._discard()
                        return self._failed(scenario, method, ReasonCode.CANCELLED,
                                            f"cancelled: the planning worker did not stop within {self.stop_grace_s:g} s "
                                            f"and was killed", status=PlanStatus.CANCELLED)
                    self._signal(signal.SIGUSR1)  # again at every poll: a stop sent before the job began is not lost
                try:
                    message = self._answers.recv() if self._answers.poll(poll_s) else None
                except (EOFError, OSError, pickle.UnpicklingError):
                    message = None
                    if self._proc is not None:
                        try:
                            self._proc.wait(1.0)
                        except subprocess.TimeoutExpired:
                            pass
                if message is None:
                    if not self._alive():
                        why = _signal_name(self._proc.poll() if self._proc is not None else None)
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

    def _signal(self, sig: int) -> None:
        if self._alive():
            try:
                self._proc.send_signal(sig)
            except ProcessLookupError:
                pass

    def close(self) -> None:
        """End the worker (asked first, then killed), for good: a later plan fails ("closed"). A start still waiting
        for the worker's "ready" (``warm_up`` on its thread, a node stopped while it starts) gives up at once rather
        than hold the lock for up to ``START_TIMEOUT_S``."""
        self._closed.set()
        with self._lock:
            if self._alive():
                try:
                    self._jobs.send(None)
                    self._proc.wait(1.0)
                except (OSError, subprocess.TimeoutExpired):
                    pass
            self._discard()

    def _discard(self) -> None:
        if self._alive():
            self._proc.kill()
        if self._proc is not None:
            try:
                self._proc.wait(5.0)
            except subprocess.TimeoutExpired:
                pass
        for conn in (self._jobs, self._answers):
            if conn is not None:
                conn.close()
        self._proc, self._jobs, self._answers = None, None, None

    @staticmethod
    def _failed(scenario: Scenario, method: Optional[str], code: ReasonCode, reason: str,
                status: PlanStatus = PlanStatus.FAILED) -> PlanResult:
        return PlanResult(status=status, method=method or scenario.method, scenario=scenario, omega=None, reason=reason,
                          reason_code=code)


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))

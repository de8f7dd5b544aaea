"""Every core: the starts of ``default`` on a pool of ``workers`` processes, the plan the same for every ``workers``.

``plan_nlp`` takes its starts (``starts.py``) in their order. ``one_start`` is one start as it always ran: the
continuation (``continuation.py``, not for the warm start) and the exchange (``exchange.py``), on the plan's own
``PlanContext``. With ``workers`` > 1 the parent runs the first start so, and a pool of up to
``workers - 1`` spawned processes runs the next ones at the same time (a start no process has is run by the
parent while it waits: a re-plan's star), each *speculatively*: on a
``ShadowContext`` (a ``PlanContext`` of the same ``PlanProblem`` and plan clock that logs what a start does to
its context: the progress records, the reference points F, the accepted iterates) with no earlier path to
join. Every accepted iterate there passed the exact check in that process. The parent then takes the starts
in their order and applies the rules that make start k depend on the earlier ones, as ``plan_nlp`` applies
them one start after the other:

* ``crb_slack`` (``relax.crb_slack``) before a start: the remaining starts are skipped (the pool is
  stopped, its results discarded);
* the path join (``continuation(earlier=...)``): a speculative path ran without the earlier paths, and a
  path's stages do not depend on them (the join is only a stop), so the first stage where it is on an
  earlier path's loop after the same stage (``continuation.same_loop``) is found afterwards; the run is
  then cut there (its later records and its exchange discarded), exactly where the sequential path stopped;
* the rest of the start is replayed on the plan's context in its order: ``ctx.add_reference``,
  ``ctx.record`` (with the worker's time) and ``ctx.accept`` (which refuses an unchecked iterate), so
  ``ctx.best`` is the best over the starts with the sequential tie rule (the earlier start wins a tie),
  ``ctx.accepted`` and F are the sequential ones, and the parent stays the one that returns a plan
  (``planner.pipeline``'s final check runs on it unchanged).

A start's inputs are then those of the sequential run, so its solves and checks are the same numbers: the
plan is bit for bit the one ``workers = 1`` returns (``test/planner/test_parallel_starts.py``;
``test_stored_plans`` at ``workers = 1``), as long as no time limit binds (each start's share of the time
differs: with ``c`` processes start i may take ``c / (S - i)`` of the time left instead of ``1 / (S - i)``).
Speculation needs the starts to be independent apart from those two rules; two things make a start depend
on the earlier ones beyond them, and then the starts run one after the other here as before (no pool):

* a tracking tolerance: the margin floor the exchanges learn (``TrajectoryNlp.margin_floor``) is kept from
  start to start, and a start that falls behind the best plan is cut (``behind_the_best``, and the
  continuation's own stop below the best);
* an Omega of more than ``instance.ALL_DISCS`` discs: its working set (``TrajectoryNlp._discs``) grows
  from start to start.

The relaxed pass (``relax.relax_best``) after the starts reads only the best plan (and whether its exchange
converged): with one pool process, that process goes on after its start with the relaxed pass from its own best
plan, speculatively too (``RelaxTask``), while the plan's process still runs the first start (measured on the
100-slot scenario: the star ended at 3.5 s, the tour at 7.3 s, and the relaxed pass took 2.3 s after it). The
plan takes that run (``StartPool.take_relaxed``) only when its best plan after every start *is* the iterate the
speculation began from (the same object, replayed from that start's run) and its exchange's convergence is the
same; otherwise the run is dropped and the plan's process relaxes its best plan itself, as before.

The pool (``StartPool``): ``concurrent.futures.ProcessPoolExecutor`` with the ``spawn`` context (no fork of a
process that has loaded CasADi, BLAS threads or ROS; the caller's ``__main__`` is not run again there), started
per plan when a second start exists and the plan has at least ``MIN_POOL_SLOTS`` slots (a smaller plan's
start takes about as long as starting a process: 0.7 s CPU). Each
process gets the pickled ``PlanProblem`` once (a few kB, cheaper than rebuilding it from the scenario) and
builds its own ``TrajectoryNlp`` (CasADi objects do not pickle), reused for every start it runs. A shared
event stops the processes' solves (the plan's cancel, its time limit, the skip rule, an error); a process
whose parent is gone ends itself (a watch thread on ``getppid``: a killed plan), and ``StartPool.close`` (always, in ``finally``) waits for
them a moment, then terminates what is left: no process outlives the plan. A process that dies (the pool
breaks) costs only time: its start runs again in the parent. ``jobs/`` (the sweeps' engine) runs independent
items to completion; this needs ordered, cancellable, stateful processes, so it has its own small pool.
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import pickle
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Optional, Sequence

import numpy as np

from uav_isac_ros.methods.nlp.budget import INITIAL_LOOP, continuation_end_s, round_s, start_end_s
from uav_isac_ros.methods.nlp.continuation import SAME_LOOP, PathEnd, continuation, same_loop
from uav_isac_ros.methods.nlp.exchange import run_exchange
from uav_isac_ros.methods.nlp.instance import ALL_DISCS, TrajectoryNlp
from uav_isac_ros.methods.nlp.relax import relax_best
from uav_isac_ros.model.schedule import best_schedule
from uav_isac_ros.planner.context import Iterate, PlanContext, ranks_above
from uav_isac_ros.planner.problem import PlanProblem
from uav_isac_ros.planner.records import Phase

if TYPE_CHECKING:
    from concurrent.futures import Future

MIN_POOL_SLOTS = 40  # smaller plans run on one process: a start takes about as long as starting a process (see below)
POLL_S = 0.05  # the parent polls its cancel and clock this often while it waits for a process
STOP_GRACE_S = 0.5  # processes still running this long after the stop are terminated (their runs are not taken)
PARENT_WATCH_S = 0.5  # a pool process checks this often that its parent is alive


# -- one start ---------------------------------------------------------------------------------------------------
def behind_the_best(ctx: PlanContext, end: PathEnd) -> bool:
    """With a tracking tolerance: a start whose continuation (at relaxed limits, where the throughput is at least what
    the limit allows) already ends below the best accepted plan is not worth its exchange (a robust exchange costs
    more certificates). Without one the starts run as they always did (the plans stay as they are)."""
    if ctx.model.tracking_tolerance_m <= 0.0 or ctx.best is None:
        return False
    _, value = best_schedule(ctx.slot_rates(end.xy_m))
    return value < ctx.best.min_throughput


def one_start(ctx: PlanContext, nlp: TrajectoryNlp, label: str, xy0_m: np.ndarray, deadline_s: float, tolerance: float,
              earlier: Sequence[PathEnd]) -> tuple[Optional[PathEnd], Optional[bool]]:
    """One start as ``plan_nlp`` runs it: the continuation from ``xy0_m`` (none for ``warm``), stopping where it
    joins an ``earlier`` path, then the exchange until ``deadline_s`` (plan clock). Returns the path's end (None
    for ``warm``; the caller records a join) and whether the exchange converged (None when none ran)."""
    if label in ("warm", INITIAL_LOOP):  # from a loop that passed the check (the initial loop: accepted) no continuation
        initial = label == INITIAL_LOOP
        st = run_exchange(ctx, nlp, xy0_m, label, deadline_s=deadline_s, tolerance=tolerance,
                          check0=ctx.best.check if initial else None,
                          round_s=round_s(ctx, deadline_s) if initial else np.inf)
        return None, st.converged
    path_end = continuation_end_s(ctx, deadline_s)  # issue 24: the path may use only part of the start's share
    stop = lambda: ctx.remaining_s() <= 0.0 or ctx.elapsed_s > deadline_s or ctx.elapsed_s > path_end  # noqa: E731
    end = continuation(ctx, nlp, xy0_m, label, stop, earlier=earlier)
    if end.same_as is not None:  # from here it would retrace an earlier start's path and exchange
        return end, None
    if behind_the_best(ctx, end):
        ctx.record(iteration=0, phase=Phase.CONTINUATION, iterate=None, max_crb_m2=float("nan"), solver_status="skipped",
                   accepted=False, note=f"{label}: skipped: its relaxed path ends below the best plan's min throughput "
                                        f"(robust planning: the exchange could only lose more)")
        return end, None
    st = run_exchange(ctx, nlp, end.xy_m, label, deadline_s=deadline_s, tolerance=tolerance, shares0=end.shares,
                      duals0=end.duals, t_ref=end.t_ref)
    return end, st.converged


def independent_starts(ctx: PlanContext) -> bool:
    """Whether the starts depend on each other only through the skip rule and the path join (see the module)."""
    return ctx.model.tracking_tolerance_m <= 0.0 and ctx.omega.radii_m.size <= ALL_DISCS


# -- a start in a shadow context -------------------------------------------------------------------------------
@dataclass
class StartRun:
    """What one speculative start did to its context, in order, and how it ended."""

    index: int
    events: list[tuple[str, Any, Any]] = field(default_factory=list)  # ("reference" | "record" | "accept", body, extra)
    end: Optional[PathEnd] = None
    converged: Optional[bool] = None
    error: Optional[BaseException] = None  # raised when the start is taken (replayed up to there)


class ShadowContext(PlanContext):
    """A ``PlanContext`` that also logs what a start does to it (``StartRun.events``), and sends no progress."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.events: list[tuple[str, Any, Any]] = []

    def record(self, **kwargs) -> None:
        self.events.append(("record", kwargs, self.elapsed_s))

    def accept(self, it: Iterate) -> Iterate:
        it = super().accept(it)
        self.events.append(("accept", it, None))
        return it

    def add_reference(self, points_m: np.ndarray, tolerance_m: float | None = None) -> np.ndarray:
        self.events.append(("reference", np.array(points_m, float), tolerance_m))
        return super().add_reference(points_m, tolerance_m)


@dataclass(frozen=True)
class StartTask:
    index: int
    label: str
    xy0_m: np.ndarray
    deadline_s: float  # plan clock
    tolerance: float
    t0_wall_s: float  # the plan clock's zero as ``time.time()`` (the processes' perf_counter differ)


@dataclass(frozen=True)
class RelaxTask:
    """The relaxed pass from the best plan of start ``index``, in the process that ran it (``_PROCESS["last"]``)."""

    index: int
    tolerance: float


@dataclass
class RelaxRun:
    """What a speculative relaxed pass did to its context, in order (``events`` as ``StartRun.events``); ``events``
    None when the process had no best plan of that start to relax."""

    index: int
    events: Optional[list[tuple[str, Any, Any]]] = None
    error: Optional[BaseException] = None


def shadow_run(problem: PlanProblem, nlp: TrajectoryNlp, task: StartTask, should_stop: Callable[[], bool],
               keep: Optional[Callable[[ShadowContext, StartRun], None]] = None) -> StartRun:
    """``one_start`` of ``task`` on a ``ShadowContext`` of ``problem`` on the same plan clock, without earlier paths;
    ``keep`` gets the context and the run (a pool process keeps them for the relaxed pass)."""
    t0 = time.perf_counter() - (time.time() - task.t0_wall_s)
    ctx = ShadowContext(problem, None, should_stop=should_stop, t0=t0)
    ctx.start_label = "warm" if task.label == "warm" else "cold"
    run = StartRun(task.index)
    try:
        run.end, run.converged = one_start(ctx, nlp, task.label, task.xy0_m, task.deadline_s, task.tolerance, ())
    except Exception as exc:  # noqa: BLE001 - raised again where the sequential run would have raised it
        run.error = exc
    run.events = ctx.events
    if keep is not None:
        keep(ctx, run)
    return run


def run_best(run: StartRun) -> Optional[Iterate]:
    """The best plan of a start's run alone: its accepted iterates as ``PlanContext.accept`` ranks them
    (``context.ranks_above``), the objects of ``run.events``."""
    best = None
    for kind, body, _ in run.events:
        if kind == "accept" and ranks_above(body, best):
            best = body
    return best


def run_converged(run: StartRun) -> bool:
    """``plan_nlp``'s ``best_converged`` after this start alone (False when its exchange did not run)."""
    return bool(run.converged) if run.converged is not None else False


def shadow_relax(ctx: ShadowContext, run: StartRun, nlp: TrajectoryNlp, task: RelaxTask) -> RelaxRun:
    """``relax_best`` from the best plan of ``run`` on its own context ``ctx`` (the events from here on only)."""
    out = RelaxRun(task.index)
    if run.error is not None or ctx.best is None:  # (ctx.best is ``run_best(run)``: the context saw only this start)
        return out
    ctx.events = out.events = []
    ctx.start_label = ctx.best_start
    try:
        relax_best(ctx, nlp, run_converged(run), task.tolerance)
    except Exception as exc:  # noqa: BLE001 - raised again where the sequential run would have raised it
        out.error = exc
    return out


def replay(ctx: PlanContext, run: StartRun, paths: Sequence[PathEnd]) -> tuple[Optional[PathEnd], Optional[bool]]:
    """Apply a speculative start to the plan's context as ``one_start(earlier=paths)`` would have run it: cut at the
    first stage that joins an earlier path, then its records, reference points and accepted iterates in order."""
    events, end, converged, error = run.events, run.end, run.converged, run.error
    if end is not None and end.stage_loops:
        tol_m = SAME_LOOP * ctx.model.max_step_m
        for i, loop in enumerate(end.stage_loops):
            j = next((j for j, e in enumerate(paths) if len(e.stage_loops) > i and same_loop(loop, e.stage_loops[i], tol_m)),
                     None)
            if j is None:
                continue
            # the sequential path stopped after stage i's record: the events up to it, then nothing of this start
            stages = [k for k, (kind, body, _) in enumerate(events) if kind == "record" and body["phase"] == Phase.CONTINUATION]
            events = events[:stages[i] + 1]
            # a joined path is only compared with later ones (its stages); its end's shares and duals go unused
            end = dataclasses.replace(end, xy_m=end.stage_loops[i], stage_loops=end.stage_loops[:i + 1], same_as=j)
            converged, error = None, None
            break
    apply_events(ctx, events)
    if error is not None:
        raise error
    return end, converged


def apply_events(ctx: PlanContext, events: Sequence[tuple[str, Any, Any]]) -> None:
    """A speculative run's reference points, accepted iterates and records, applied to the plan's context in order."""
    for kind, body, extra in events:
        if kind == "reference":
            ctx.add_reference(body, extra)
        elif kind == "accept":
            ctx.accept(body)
        else:
            ctx.record(**body, elapsed_s=extra)


# -- the pool's processes ----------------------------------------------------------------------------------------
_PROCESS: dict[str, Any] = {}  # in a pool process: its problem, NLP, stop event


def _watch_parent(parent_pid: int) -> None:
    """End this process once the plan's process is gone (killed: its ``close`` never runs; nothing takes a start)."""
    while os.getppid() == parent_pid:
        time.sleep(PARENT_WATCH_S)
    os._exit(3)


def _process_init(problem_pickle: bytes, margin: float, max_iterations: int, stop, parent_pid: int) -> None:
    """A pool process: SIGINT is the parent's to handle; the problem and its NLP, built once for every start here."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    problem = pickle.loads(problem_pickle)
    _PROCESS.update(problem=problem, stop=stop, nlp=TrajectoryNlp(problem.model, problem.users_m, problem.omega, margin,
                                                                 fixed_start_m=problem.fixed_start_m,
                                                                 max_iterations=max_iterations))
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="parent-watch", daemon=True).start()


def _process_run(task: StartTask) -> StartRun:
    stop = _PROCESS["stop"]
    _PROCESS.pop("last", None)
    return shadow_run(_PROCESS["problem"], _PROCESS["nlp"], task, should_stop=stop.is_set,
                      keep=lambda ctx, run: _PROCESS.update(last=(task.index, ctx, run)))


def _process_relax(task: RelaxTask) -> RelaxRun:
    index, ctx, run = _PROCESS.pop("last", (None, None, None))
    if index != task.index:  # another process ran that start
        return RelaxRun(task.index)
    return shadow_relax(ctx, run, _PROCESS["nlp"], task)


@contextlib.contextmanager
def _main_module_hidden():
    """Spawn without running the caller's ``__main__`` again in the new process (``multiprocessing.spawn`` imports it
    by name or path, so a script that plans without an ``if __name__ == "__main__"`` guard would plan again in every
    pool process): the pool's functions live in this module, nothing of ``__main__`` is needed there."""
    main = sys.modules.get("__main__")
    saved = {k: main.__dict__[k] for k in ("__spec__", "__file__") if main is not None and k in main.__dict__}
    try:
        if main is not None:
            main.__dict__.pop("__file__", None)
            main.__dict__["__spec__"] = None
        yield
    finally:
        if main is not None:
            main.__dict__.pop("__spec__", None)
            main.__dict__.update(saved)


class StartPool:
    """``workers - 1`` spawned processes (at most one per start after the first) that run the starts after the
    first speculatively, while the plan's process runs the first (``plan_nlp``); while it waits for a process, the
    plan's process runs a later start that no process has, speculatively as well (a re-plan's three starts on two
    cores: the warm start, then the star here, the tour in the pool)."""

    @classmethod
    def open(cls, ctx: PlanContext, nlp: TrajectoryNlp, todo: Sequence[tuple[str, np.ndarray]], tolerance: float,
             workers: int) -> Optional["StartPool"]:
        """The pool with the starts after the first given to its processes, one each; None when one process plans
        (``workers`` 1, one start, fewer than ``MIN_POOL_SLOTS`` slots, or starts that depend on each other:
        ``independent_starts``)."""
        processes = min(workers, len(todo)) - 1
        if processes <= 0 or ctx.model.num_slots < MIN_POOL_SLOTS or not independent_starts(ctx):
            return None
        pool = cls(ctx, nlp, todo, tolerance, processes)
        for i in range(1, processes + 1):
            pool.submit(pool.task(ctx, i))
        if processes == 1:  # the process goes on with the relaxed pass from its start's best plan (taken or not)
            pool.relax_task = RelaxTask(1, tolerance)
            pool.relax_future = pool._submit(_process_relax, pool.relax_task)
        return pool

    def __init__(self, ctx: PlanContext, nlp: TrajectoryNlp, todo: Sequence[tuple[str, np.ndarray]], tolerance: float,
                 processes: int):
        self.concurrent = processes + 1  # starts at once: the pool's and the plan's process
        self.nlp, self.todo, self.tolerance = nlp, list(todo), tolerance
        self.t0_wall_s = time.time() - ctx.elapsed_s  # the plan clock's zero on the wall clock
        import multiprocessing  # here: a plan on one process loads no process machinery
        from concurrent.futures import ProcessPoolExecutor

        mp = multiprocessing.get_context("spawn")
        self.stop = mp.Event()
        self.futures: dict[int, Future] = {}
        self.runs: dict[int, StartRun] = {}  # speculative runs the plan's process made itself
        self.taken: dict[int, StartRun] = {}  # the pool processes' runs the plan took (replayed)
        self.relax_task: Optional[RelaxTask] = None  # the speculative relaxed pass, and its future
        self.relax_future: Optional[Future] = None
        self.given = set(range(1))  # the starts given to a process or run (the first: by plan_nlp)
        self.broken = False
        self.executor = ProcessPoolExecutor(
            max_workers=processes, mp_context=mp, initializer=_process_init,
            initargs=(pickle.dumps(ctx.problem), nlp.margin, nlp.max_iterations, self.stop, os.getpid()))

    def task(self, ctx: PlanContext, index: int) -> StartTask:
        label, xy0 = self.todo[index]
        return StartTask(index, label, np.asarray(xy0, float), start_deadline_s(ctx, index, len(self.todo), self),
                         self.tolerance, self.t0_wall_s)

    def submit(self, task: StartTask) -> None:
        self.given.add(task.index)
        fut = self._submit(_process_run, task)
        if fut is not None:
            self.futures[task.index] = fut

    def _submit(self, fn: Callable[[Any], Any], task: Any) -> Optional["Future"]:
        """``fn(task)`` on a pool process (None, and the pool marked broken, if it cannot take it)."""
        from concurrent.futures.process import BrokenProcessPool

        try:
            with _main_module_hidden():  # the processes start here
                return self.executor.submit(fn, task)
        except (BrokenProcessPool, RuntimeError):
            self.broken = True
            return None

    def take_relaxed(self, ctx: PlanContext, best_converged: bool) -> Optional[RelaxRun]:
        """The speculative relaxed pass, when it began from the plan's best plan: ``ctx.best`` is the best iterate of
        the start it continued (the object replayed from that run) and ``best_converged`` is that run's; None
        otherwise (the pass is cancelled or left to ``close``) or when the process had none to give."""
        fut, self.relax_future = self.relax_future, None
        if fut is None:
            return None
        task_run = self.taken.get(self.relax_task.index)
        if (task_run is None or ctx.best is None or ctx.best is not run_best(task_run)
                or best_converged != run_converged(task_run)):
            fut.cancel()
            return None
        run = self._wait(ctx, fut)
        return run if run is not None and run.events is not None else None

    def _wait(self, ctx: PlanContext, fut: "Future") -> Any:
        """``fut``'s result, polling the plan's clock (past it the processes are told to stop); None if its process
        died."""
        from concurrent.futures.process import BrokenProcessPool

        while not fut.done():
            if ctx.remaining_s() <= 0.0:
                self.stop.set()
            try:
                fut.result(timeout=POLL_S)
            except TimeoutError:
                continue
            except BaseException:  # noqa: BLE001 - read below
                break
        try:
            return fut.result()
        except BrokenProcessPool:  # the process died (a signal, the out-of-memory killer): the parent runs it
            self.broken = True
            return None

    def take(self, ctx: PlanContext, index: int) -> Optional[StartRun]:
        """The speculative run of start ``index`` (waiting for it, polling the plan's cancel and clock: past them the
        processes are told to stop, and the run ends early); None if it was not given to the pool or its process died."""
        self.given.add(index)
        if index in self.runs:
            return self.runs.pop(index)
        fut = self.futures.pop(index, None)
        if fut is None:
            return None
        later = [j for j in range(index + 1, len(self.todo)) if j not in self.given]
        if later and not fut.done():  # a later start no process has: run it here meanwhile, speculatively too
            self.given.add(later[0])
            self.runs[later[0]] = shadow_run(ctx.problem, self.nlp, self.task(ctx, later[0]),
                                             should_stop=lambda: ctx.remaining_s() <= 0.0)
        run = self._wait(ctx, fut)
        if run is not None:
            self.taken[index] = run
        return run

    def close(self) -> None:
        """Stop every process and wait for them (then terminate what is left): none outlives the plan."""
        self.stop.set()
        procs = list((getattr(self.executor, "_processes", None) or {}).values())  # CPython keeps them here
        self.executor.shutdown(wait=False, cancel_futures=True)
        until = time.monotonic() + STOP_GRACE_S
        for p in procs:
            p.join(max(0.0, until - time.monotonic()))
        for p in procs:
            if p.is_alive():
                p.terminate()
                p.join(1.0)
            if p.is_alive():
                p.kill()
                p.join(1.0)
        self.futures.clear()


# -- the deadline of a start -----------------------------------------------------------------------------------
def start_deadline_s(ctx: PlanContext, index: int, count: int, pool: Optional[StartPool]) -> float:
    """The plan-clock deadline of start ``index`` of ``count`` (``budget.start_end_s``: an equal share of the time left
    among the starts left, less the last resort's while none is accepted), as many at once as there are processes."""
    concurrent = pool.concurrent if pool is not None and not pool.broken else 1
    return start_end_s(ctx, index, count, concurrent)

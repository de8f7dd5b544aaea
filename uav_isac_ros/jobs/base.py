"""What the two back ends of the job engine share: the unit of work (``Item``), the engine's error, the
native thread limit of worker processes, and the handling of one finished item (``deliver``)."""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Callable, Optional, Protocol

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class EngineError(RuntimeError):
    """The engine cannot start or reach its scheduler (a one-line message for people)."""


@dataclass(frozen=True)
class Item:
    """One unit of work: ``key`` unique within the run, ``payload`` the argument of the job's function,
    ``cost`` its expected cost (the biggest run first; the progress bar's time left), ``label`` its name
    on the progress bar."""

    key: str
    payload: Any
    cost: float = 1.0
    label: str = ""


#: ``on_result(item, out, error)``: ``out`` the function's value, or ``error`` the exception when the job
#: raised (after its retries) or its workers kept dying; returns the follow-up items (may be empty).
OnResult = Callable[[Item, Any, Optional[BaseException]], Optional[list[Item]]]
#: ``label(item, out)``: the progress bar's text for a finished item (default: ``item.label``).
Label = Callable[[Item, Any], str]


def limit_native_threads(env: dict | None = None) -> dict:
    """One BLAS/OpenMP thread per process (the workers already use every core); returns ``env`` (default
    ``os.environ``) with the variables set where unset. Only effective before numpy loads in that process."""
    env = os.environ if env is None else env
    for var in THREAD_VARS:
        env.setdefault(var, "1")
    return env


class Bar(Protocol):
    """What the back ends ask of a progress bar (``progress.Progress``)."""

    def update(self, item: Item, failed: bool = False, label: Optional[str] = None) -> None: ...

    def add(self, item: Item) -> None: ...


def deliver(item: Item, out: Any, error: Optional[BaseException], on_result: OnResult,
            progress: Optional[Bar], label: Optional[Label]) -> list[Item]:
    """One finished item: the progress bar moves, ``on_result`` sees it; returns its follow-ups (each
    already counted on the bar)."""
    if progress is not None:
        progress.update(item, failed=error is not None,
                        label=label(item, out) if label is not None and error is None else None)
    follow = list(on_result(item, out, error) or [])
    if progress is not None:
        for nxt in follow:
            progress.add(nxt)
    return follow

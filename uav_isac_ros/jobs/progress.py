"""The one progress bar of the job engine, on stderr: items done of all, failed, time elapsed and left
(from the costs done, as the biggest go first), the dashboard's address when there is one. tqdm when
it is installed and stderr is a terminal, else one line per finished item."""
from __future__ import annotations

import importlib.util
import shutil
import sys
import time
from typing import Optional

from uav_isac_ros.jobs.base import Item


def hms(s: float) -> str:
    """Seconds as ``m:ss``, or ``h:mm:ss`` from an hour on."""
    s = int(round(s))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:d}:{s % 60:02d}"


class Progress:
    """The bar: ``total`` items of ``total_cost`` to run, ``unit`` their name. ``expected`` follow-up items
    not known yet (each of ``expected_cost``) are counted from the start, so the time left does not jump
    when they arrive; a follow-up takes an expected place while there is one (``add``), else adds one."""

    def __init__(self, total: int, total_cost: float, enabled: bool = True, dashboard: str = "", stream=None,
                 unit: str = "runs", expected: int = 0, expected_cost: float = 0.0):
        self.expected, self.expected_cost = int(expected), float(expected_cost)
        self.total = total + self.expected
        self.total_cost = max(float(total_cost) + self.expected * self.expected_cost, 1e-9)
        self.enabled = enabled
        self.done = self.failed = 0
        self.done_cost = 0.0
        self.dashboard, self.unit = dashboard, unit
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.bar = None
        if enabled and getattr(self.stream, "isatty", lambda: False)() and importlib.util.find_spec("tqdm") is not None:
            from tqdm import tqdm

            size = shutil.get_terminal_size((0, 0))
            sized = size.columns > 0 and size.lines > 0  # a terminal of unknown size (tqdm would hide the bar): a fixed one
            self.bar = tqdm(total=self.total, file=self.stream, unit=unit[:-1] if unit.endswith("s") else unit,
                            dynamic_ncols=sized, ncols=None if sized else 100, nrows=None if sized else 24)
        if enabled and dashboard:
            self.stream.write(f"Dask dashboard: {dashboard}\n")

    def add(self, item: Item) -> None:
        """A follow-up item: it takes an expected place, or adds one to the total."""
        if self.expected > 0:
            self.expected -= 1
            self.total_cost = max(self.total_cost - self.expected_cost, 1e-9)
        else:
            self.total += 1
        self.total_cost += item.cost
        if self.bar is not None:
            self.bar.total = self.total
            self.bar.refresh()

    def seconds_left(self) -> float:
        el = time.perf_counter() - self.t0
        frac = min(self.done_cost / self.total_cost, 1.0)
        return el / frac - el if frac > 0 else float("nan")

    def line(self, label: str = "") -> str:
        left = self.seconds_left()
        return (f"{self.done}/{self.total} {self.unit} done, {self.failed} failed, "
                f"{hms(time.perf_counter() - self.t0)} elapsed, ~{hms(left) if left == left else '?'} left"
                + (f" | {label}" if label else ""))

    def update(self, item: Item, failed: bool = False, label: Optional[str] = None) -> None:
        """One item finished (``label``: its text on the line, default ``item.label``)."""
        self.done += 1
        self.failed += int(failed)
        self.done_cost += item.cost
        if not self.enabled:
            return
        if self.bar is not None:
            left = self.seconds_left()
            self.bar.set_postfix_str(f"failed {self.failed}, ~{left:.0f} s left" if left == left else f"failed {self.failed}")
            self.bar.update(1)
        else:
            self.stream.write(self.line(item.label if label is None else label) + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

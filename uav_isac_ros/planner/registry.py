"""Methods as plug-ins: one small interface, registered by name (as Nav2's planner server loads its
planner plug-ins by id, and pyrobosim's planners register themselves when defined).

A method subclasses ``PlanningMethod`` with ``name=...`` in its class statement; that registers it.
``method_for(name)`` imports the module ``methods.METHOD_MODULES`` names for a built-in method
(only that one), then builds the registered class.
"""
from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from typing import ClassVar, Optional

import numpy as np

from uav_isac_ros.methods import METHOD_MODULES
from uav_isac_ros.planner.context import Outcome, PlanContext

_REGISTERED: dict[str, type["PlanningMethod"]] = {}


class PlanningMethod(ABC):
    """What the pipeline asks of a method: plan within ``ctx`` and say how the iterations ended.

    ``run`` leaves every trajectory it accepted in ``ctx`` (``ctx.accept``; ``ctx.best`` is the one to
    return) and returns an ``Outcome``; a plan that ends with no trajectory raises ``PlanEnded`` (status
    and typed reason), a cancelled one ``PlanStopped``. The pipeline does the rest: Omega's checks
    before, the final check and the result after.
    """

    name: ClassVar[str] = ""

    def __init_subclass__(cls, name: Optional[str] = None, **kwargs):
        super().__init_subclass__(**kwargs)
        if name is not None:
            if name in _REGISTERED and _REGISTERED[name] is not cls:
                raise ValueError(f"planning method {name!r} is registered twice ({_REGISTERED[name].__qualname__}, "
                                 f"{cls.__qualname__})")
            cls.name = name
            _REGISTERED[name] = cls

    @abstractmethod
    def run(self, ctx: PlanContext, warm_xy_m: Optional[np.ndarray]) -> Outcome:
        """Plan; ``warm_xy_m`` is the caller's warm start, (N, 2) and finite, or None."""


def method_for(name: str) -> PlanningMethod:
    """The method registered under ``name``, importing its module first if it is a built-in one."""
    if name not in _REGISTERED and name in METHOD_MODULES:
        importlib.import_module(METHOD_MODULES[name])
    if name not in _REGISTERED:
        known = list(METHOD_MODULES) + [n for n in _REGISTERED if n not in METHOD_MODULES]
        raise ValueError(f"unknown method {name!r} (choose one of {', '.join(known)})")
    return _REGISTERED[name]()


def registered_methods() -> tuple[str, ...]:
    """The names registered so far (built-in methods register when first asked for)."""
    return tuple(_REGISTERED)

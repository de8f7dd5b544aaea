"""The error of a bad scenario input, ``ScenarioError`` (a ``ValueError`` whose ``key`` names the key).

It stands in a module of its own, below ``scenario.py`` and ``geo/inputs.py``, so that both raise it
without importing each other (``scenario`` converts the geographic inputs through ``geo.inputs`` at load
time). ``uav_isac_ros.scenario`` re-exports it: callers import it from there.
"""
from __future__ import annotations


class ScenarioError(ValueError):
    """Bad scenario input; ``key`` names the key (dotted path for nested items)."""

    def __init__(self, key: str, problem: str):
        self.key = key
        self.problem = problem
        super().__init__(f"scenario key '{key}': {problem}")

"""Regular closed loops: the circle and the star polygons that jump ``step`` vertices of an N-gon per slot.

The seed's initial loop (Algorithm 1, step a: ``methods/scp/initialization.py``) and the NLP's
starts (``methods/nlp/starts.py``) are drawn from these.
"""
from __future__ import annotations

import math

import numpy as np


def regular_loop(center_m: np.ndarray, radius_m: float, num_slots: int, step: int = 1, phase_rad: float = 0.0) -> np.ndarray:
    """q_n = c + r*(cos, sin)(phase + 2*pi*step*n/N): the circle for step 1, a star polygon for step > 1."""
    ang = phase_rad + 2.0 * np.pi * step * np.arange(num_slots) / num_slots
    return np.asarray(center_m) + radius_m * np.column_stack((np.cos(ang), np.sin(ang)))


def loop_through(start_m: np.ndarray, toward_m: np.ndarray, radius_m: float, num_slots: int, step: int = 1) -> np.ndarray:
    """The regular loop whose first pose is ``start_m``, centred on the ray from it toward ``toward_m``."""
    d = np.asarray(toward_m, float) - np.asarray(start_m, float)
    phase = math.atan2(-d[1], -d[0]) if np.linalg.norm(d) > 0 else 0.0
    center = np.asarray(start_m, float) - radius_m * np.array([math.cos(phase), math.sin(phase)])
    xy = regular_loop(center, radius_m, num_slots, step, phase)
    xy[0] = start_m
    return xy


def circle(center_m: np.ndarray, radius_m: float, num_slots: int) -> np.ndarray:
    return regular_loop(center_m, radius_m, num_slots, 1)

"""glibc's allocator kept from returning the certificate's temporaries to the system after every level.

A robust certificate (``robust.py``, ``hessian.py``) makes thousands of short-lived numpy arrays of 0.1 to 2 MB per
level. With glibc's defaults each one above the mmap threshold is a fresh ``mmap`` whose pages fault in on first
touch, and freed heap above 128 kB is trimmed back to the system: measured on the paper's 2 m plan, the interval
Hessian spent a third of its time so (0.17 s of the same work in 0.11 s with the settings below) and the whole 2 m
plan took 0.91 s against 0.83 s. ``tune_allocator`` sets, once per process, an mmap threshold of
``MMAP_THRESHOLD_BYTES`` (arrays up to it come from the heap), a trim threshold of ``TRIM_THRESHOLD_BYTES`` and a
top pad of ``TOP_PAD_BYTES`` (the heap grows and shrinks in steps of that): a process keeps up to about 0.3 GB of
freed heap for reuse instead of faulting it in again. Only the allocator's policy changes, never a result.

``certify`` calls it (the first call in a process does the work); elsewhere than glibc (no ``mallopt``) or with
the environment variable ``UAV_ISAC_MALLOC_TUNING=0`` it does nothing.
"""
from __future__ import annotations

import os

MMAP_THRESHOLD_BYTES = 32 << 20  # glibc's largest allowed value on 64-bit (its default: 128 kB, then dynamic)
TRIM_THRESHOLD_BYTES = 256 << 20
TOP_PAD_BYTES = 64 << 20
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3  # mallopt's parameter numbers (malloc.h)
ENV_SWITCH = "UAV_ISAC_MALLOC_TUNING"

_state: dict[str, bool] = {}


def tune_allocator() -> bool:
    """Set the allocator's thresholds (module docstring) once per process; True when they are set."""
    if "done" in _state:
        return _state["done"]
    _state["done"] = False
    if os.environ.get(ENV_SWITCH, "1").strip() == "0":
        return False
    import ctypes  # here: only a process that certifies loads it

    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library the interpreter runs on
    except (OSError, AttributeError):  # no mallopt (not glibc): nothing to tune
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    ok = all(mallopt(param, value) == 1 for param, value in ((_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
                                                            (_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES),
                                                            (_M_TOP_PAD, TOP_PAD_BYTES)))
    _state["done"] = ok
    return ok

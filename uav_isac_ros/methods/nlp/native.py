"""Native code for the NLP's kernels: CasADi's C code of a kernel, compiled once per machine and cached (issue 24).

An IPOPT iteration of (OP) evaluates every CRB row's Hessian kernel (``kernels.py``). In CasADi's SX virtual
machine that is most of the function-evaluation time: the non-robust arc row's Hessian is about 4600 instructions,
the robust one about 20000, so 100 rows took 3.5 ms and 14 ms per evaluation (measured with ``Function.map`` over
100 rows). The same instructions as C, compiled by the machine's C compiler, take 0.4 ms and 2.3 ms.

How it is used: ``NativeKernel.functions()`` gives the compiled functions once their shared library is in the
cache, else the SX ones, and then starts the compile as a detached process at the lowest priority
(``native_build.py``): a plan never waits for the compiler, so the deadline of issue 24 does not depend on it, and
the compile finishes even when the plan's process ends first. The library is named by the SHA-256 of the
functions' serialized form, CasADi's version, the machine and the compiler flags, in ``$UAV_ISAC_CACHE_DIR``
(default ``$XDG_CACHE_HOME/uav_isac_ros/kernels``, else ``~/.cache/uav_isac_ros/kernels``); a lock keeps two
processes from compiling the same one, and a library appears there only complete (``os.replace``). A compile that
failed leaves an error file: that kernel stays in the SX machine for a day (``RETRY_AFTER_S``) without another
attempt. A library that will not load or fails the check below is deleted (the next process compiles it again).

The compiled code evaluates the same IEEE operations in the same order (C99, no ``-ffast-math``,
``-ffp-contract=off``; SSE arithmetic on 32-bit x86), so its results equal the SX machine's bit for bit; each
library is checked against the SX functions on fixed inputs when it loads, and is not used if any output differs.
So no plan depends on whether a kernel was compiled, only its time does. Without a C compiler (``$CC``, which may
carry arguments, else ``cc``), or with ``UAV_ISAC_NATIVE_KERNELS=0``, every kernel stays in the SX machine.
"""
from __future__ import annotations

import functools
import hashlib
import logging
import os
import platform
import shlex
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Optional

import casadi as ca
import numpy as np

LOG = logging.getLogger(__name__)
ENABLE_ENV = "UAV_ISAC_NATIVE_KERNELS"  # "0", "false", "no" or "off": the SX machine only
CACHE_ENV = "UAV_ISAC_CACHE_DIR"
BASE_FLAGS = ("-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")
X87_FLAGS = ("-msse2", "-mfpmath=sse")  # 32-bit x86: no extended-precision intermediates
SMALL_SOURCE_CHARS = 200_000  # a C source up to this size compiles at -O1 (about 1 s), a larger one at -O0: the
# robust arc row (520 kB) took 15 s at -O1 against 1 s at -O0, and ran in 0.9 ms against 2.3 ms (SX: 14 ms)
RETRY_AFTER_S = 24 * 3600.0  # a failed compile (its error file) or a temporary file older than this is stale
BUILDER = Path(__file__).with_name("native_build.py")


def enabled() -> bool:
    """Native kernels are wanted (``UAV_ISAC_NATIVE_KERNELS``) and a C compiler is on the path."""
    if os.environ.get(ENABLE_ENV, "1").strip().lower() in ("0", "false", "no", "off"):
        return False
    return compiler() is not None


def compiler() -> Optional[list[str]]:
    """The C compiler's command: ``$CC`` (split as a shell would: ``ccache gcc``) if set, else ``cc``; None if its
    program is not on the path."""
    return _which(os.environ.get("CC", "") or "cc", os.environ.get("PATH", ""))


@functools.lru_cache(maxsize=8)
def _which(command: str, path: str) -> Optional[list[str]]:
    try:
        words = shlex.split(command)
    except ValueError:
        return None
    found = shutil.which(words[0], path=path) if words else None
    return [found, *words[1:]] if found else None


def cache_dir() -> Path:
    """Where compiled kernels live (``UAV_ISAC_CACHE_DIR``, else the XDG cache), read on every call."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "uav_isac_ros" / "kernels"


def _machine_flags() -> tuple[str, ...]:
    return X87_FLAGS if platform.machine().lower() in ("i386", "i486", "i586", "i686", "x86") else ()


def _flags(source: str) -> tuple[str, ...]:
    return ("-O1" if len(source) <= SMALL_SOURCE_CHARS else "-O0",) + BASE_FLAGS + _machine_flags()


class NativeKernel:
    """A kernel's SX functions and, once compiled and checked, the same functions from a shared library."""

    def __init__(self, functions: tuple[ca.Function, ...]):
        self.sx_functions = functions
        self._native: Optional[tuple[ca.Function, ...]] = None
        self._refused = False  # a library failed here, or its compile did: the SX functions from now on
        self._source: Optional[str] = None
        self._digest: Optional[str] = None
        self._started_in: Optional[Path] = None  # the cache folder this process started a compile in

    def _prepare(self) -> Path:
        """The library's path in the current cache folder: named by the SHA-256 of the functions' serialized form
        (which fixes every instruction), CasADi's version, the machine and the compiler flags (a quarter of the
        time of generating the C source, which only a compile needs: 0.03 s against 0.12 s for the robust arc
        row)."""
        if self._digest is None:
            h = hashlib.sha256(" ".join((ca.__version__, platform.machine(), platform.system(), *BASE_FLAGS,
                                         *_machine_flags(), str(SMALL_SOURCE_CHARS))).encode())
            for f in self.sx_functions:
                h.update(f.serialize().encode())
            self._digest = h.hexdigest()[:24]
        return cache_dir() / f"{self.sx_functions[0].name()}-{self._digest}.so"

    def source(self) -> str:
        """The C source of the functions (CasADi's code generator)."""
        if self._source is None:
            cg = ca.CodeGenerator("kernel.c", {"with_header": False})
            for f in self.sx_functions:
                cg.add(f)
            self._source = cg.dump()
        return self._source

    def functions(self) -> tuple[ca.Function, ...]:
        """The compiled functions if their library is ready and checked; else the SX ones (and, the first time, a
        detached compile starts)."""
        if self._refused or not enabled():
            return self.sx_functions
        if self._native is not None:
            return self._native
        try:
            path = self._prepare()
            if path.exists():
                self._native = self._load(path)
                return self._native or self.sx_functions
            error = _error_file(path)
            if error.exists() and time.time() - error.stat().st_mtime < RETRY_AFTER_S:
                LOG.warning("native kernel %s not compiled (an earlier compile failed, %s): %s", self.sx_functions[0].name(),
                            error, error.read_text(errors="replace").strip()[-300:])
                self._refused = True
            elif self._started_in != path.parent:
                self._started_in = path.parent
                _start_compile(self.source(), path)
        except Exception as exc:  # noqa: BLE001 (a cache that cannot be read or written: the SX functions, as before)
            LOG.warning("native kernel %s not used: %s", self.sx_functions[0].name(), exc)
            self._refused = True
        return self.sx_functions

    def wait_compiled(self, timeout_s: float = 300.0) -> bool:
        """Block until the library is loaded (tests; a plan never calls this). False at once when the kernel is
        refused (a failed compile or library) or switched off, else after ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while True:
            self.functions()
            if self._native is not None:
                return True
            if self._refused or not enabled() or time.monotonic() >= end:
                return False
            time.sleep(0.05)

    def _load(self, path: Path) -> Optional[tuple[ca.Function, ...]]:
        """The library's functions if each equals its SX function bit for bit on fixed inputs; else None: the
        library is deleted (a later process compiles it again) and this kernel keeps the SX functions."""
        try:
            loaded = tuple(ca.external(f.name(), str(path)) for f in self.sx_functions)
            problem = next((f"{sx.name()} differs from its SX function" for sx, native in zip(self.sx_functions, loaded)
                            if not same_outputs(sx, native)), None)
        except Exception as exc:  # noqa: BLE001
            problem = f"would not load: {exc}"
        if problem is None:
            return loaded
        LOG.warning("native kernel %s: the library %s %s; deleted, not used", self.sx_functions[0].name(), path, problem)
        self._refused = True
        path.unlink(missing_ok=True)
        return None


def same_outputs(a: ca.Function, b: ca.Function, trials: int = 3) -> bool:
    """``a`` and ``b`` give bit-for-bit equal outputs on ``trials`` fixed inputs (positive and mixed-sign values;
    NaN where the other has NaN, whatever its payload)."""
    rng = np.random.default_rng(20261224)
    for t in range(trials):
        lo = 0.05 if t == 0 else -2.0
        args = [rng.uniform(lo, 2.0, a.size_in(i)) for i in range(a.n_in())]
        out_a, out_b = a.call(args), b.call(args)
        if not all(bits_equal(np.asarray(x, float), np.asarray(y, float)) for x, y in zip(out_a, out_b)):
            return False
    return True


def bits_equal(a: np.ndarray, b: np.ndarray) -> bool:
    """The same shape and the same bits, except that a NaN's payload carries nothing: NaN only where the other is."""
    if a.shape != b.shape:
        return False
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    return bool(np.array_equal(nan_a, nan_b) and np.array_equal(a[~nan_a].view(np.int64), b[~nan_b].view(np.int64)))


def _error_file(path: Path) -> Path:
    return path.with_suffix(".error")


def _start_compile(source: str, path: Path) -> subprocess.Popen:
    """Write the C source and start ``native_build.py`` on it, detached (its own session, so it outlives this process
    and is not in the caller's process group); a daemon thread reaps it should this process outlive it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(path.parent)
    c_file = path.parent / f"{path.stem}.{os.getpid()}.tmp.c"
    c_file.write_text(source)
    cmd = [sys.executable, str(BUILDER), str(path.with_suffix(".lock")), str(c_file), str(path),
           str(_error_file(path)), "--", *(compiler() or ["cc"]), *_flags(source)]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True, close_fds=True)
    threading.Thread(target=proc.wait, name="kernel-compile-reaper", daemon=True).start()
    return proc


def _remove_stale(directory: Path) -> None:
    """Temporary files and error files older than ``RETRY_AFTER_S`` (left by a compile killed midway)."""
    now = time.time()
    for pattern in ("*.tmp.*", "*.error"):
        for f in directory.glob(pattern):
            try:
                if now - f.stat().st_mtime > RETRY_AFTER_S:
                    f.unlink()
            except OSError:
                pass

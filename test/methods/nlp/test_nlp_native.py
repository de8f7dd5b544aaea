"""The NLP's compiled kernels (``methods/nlp/native.py``): the same numbers as the SX functions, bit for bit, and
the SX functions whenever no trustworthy library is there.

* Each kernel kind (slot, linear and arc rows, with and without a tracking tolerance) compiled in a fresh cache
  gives the SX function's outputs bit for bit on random inputs (NaN where SX has NaN).
* A plan with every kernel compiled equals the plan with the SX machine only (``UAV_ISAC_NATIVE_KERNELS=0``),
  trajectory and shares bit for bit.
* Fallbacks: no compiler, the switch off, a library that will not load, and a library whose outputs differ from
  the SX function all leave the SX functions in use, and nothing fails.
* A second kernel object with the same functions finds the library in the cache (no compile).
* The compile is a detached process: it finishes after the process that started it has ended; a failed compile
  leaves an error file and the kernel is refused at once (no wait, no second attempt); stale temporary files go.
"""
from __future__ import annotations

import logging
import os
import shutil
import subprocess
import sys
import time

import casadi as ca
import numpy as np
import pytest

from uav_isac_ros.methods.nlp import kernels, native
from uav_isac_ros.methods.nlp.native import NativeKernel, bits_equal, same_outputs

needs_compiler = pytest.mark.skipif(native.compiler() is None, reason="no C compiler on this machine")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh, empty kernel cache for the test; the switch on."""
    monkeypatch.setenv(native.CACHE_ENV, str(tmp_path / "kernels"))
    monkeypatch.setenv(native.ENABLE_ENV, "1")
    return tmp_path / "kernels"


def _fresh(kernel: kernels.Kernel) -> NativeKernel:
    """A new ``NativeKernel`` of the kernel's derivatives (the ``lru_cache``d kernel may have loaded one already)."""
    return NativeKernel((kernel.jacobian, kernel.hessian))


KINDS = [("slot K=4", lambda: kernels.slot_kernel(4)),
         ("linear L=3", lambda: kernels.linear_row_kernel(3)),
         ("arc L=3", lambda: kernels.arc_row_kernel(3)),
         ("robust linear L=3", lambda: kernels.linear_row_kernel(3, True)),
         ("robust arc L=3", lambda: kernels.arc_row_kernel(3, True))]


@needs_compiler
@pytest.mark.parametrize("name,make", KINDS, ids=[k[0] for k in KINDS])
def test_compiled_kernel_equals_the_sx_function_bit_for_bit(cache, name, make):
    kernel = make()
    nk = _fresh(kernel)
    assert nk.functions() == nk.sx_functions  # nothing in the cache yet: the SX functions, and a compile starts
    assert nk.wait_compiled(), "the kernel did not compile"
    compiled = nk.functions()
    assert all(isinstance(f, ca.Function) for f in compiled)
    assert [f.is_a("External") for f in compiled] == [True, True]
    assert [f.is_a("External") for f in nk.sx_functions] == [False, False]
    rng = np.random.default_rng(7)
    for sx, c in zip(nk.sx_functions, compiled):
        for trial in range(40):
            scale = 10.0 ** rng.uniform(-3, 1)
            args = [rng.normal(scale=scale, size=sx.size_in(i)) + (0.5 if trial % 2 else 0.0) for i in range(sx.n_in())]
            for a, b in zip(sx.call(args), c.call(args)):
                assert bits_equal(np.asarray(a, float), np.asarray(b, float)), f"{sx.name()} differs on trial {trial}"


@needs_compiler
@pytest.mark.parametrize("eps_m", [0.0, 0.5])
def test_a_plan_with_compiled_kernels_equals_the_plan_without(cache, monkeypatch, small_scenario, eps_m):
    """eps 0.5 m: the robust rows' kernels too."""
    from uav_isac_ros.planner.pipeline import plan

    model_k, model_l = small_scenario.users_m.shape[0], small_scenario.localization_slots
    used = [kernels.slot_kernel(model_k), kernels.linear_row_kernel(model_l), kernels.arc_row_kernel(model_l)]
    if eps_m > 0.0:
        used += [kernels.linear_row_kernel(model_l, True), kernels.arc_row_kernel(model_l, True)]
    sc = small_scenario.with_updates(workers=1, tracking_tolerance_m=eps_m)
    monkeypatch.setenv(native.ENABLE_ENV, "0")
    assert all(k.evaluators()[2] is k.hessian for k in used)  # switched off: the SX machine
    sx_plan = plan(sc)
    monkeypatch.setenv(native.ENABLE_ENV, "1")
    for k in used:
        k.evaluators()
        assert k.native.wait_compiled()
        assert k.evaluators()[2].is_a("External")
    native_plan = plan(sc)
    assert sx_plan.status == native_plan.status
    assert sx_plan.feasible
    assert np.array_equal(sx_plan.xy_m, native_plan.xy_m)
    assert np.array_equal(sx_plan.schedule, native_plan.schedule)
    assert np.array_equal(sx_plan.throughput_bits_per_hz, native_plan.throughput_bits_per_hz)
    assert len(sx_plan.iterations) == len(native_plan.iterations)


def test_without_a_compiler_the_sx_functions_are_used(cache, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    nk = _fresh(kernels.slot_kernel(3))
    assert not native.enabled()
    assert nk.functions() == nk.sx_functions
    assert not nk.wait_compiled(timeout_s=1.0)
    assert not cache.exists()  # nothing was written


@pytest.mark.parametrize("value", ["0", "false", "off"])
def test_the_switch_off_keeps_the_sx_functions(cache, monkeypatch, value):
    monkeypatch.setenv(native.ENABLE_ENV, value)
    nk = _fresh(kernels.slot_kernel(3))
    assert nk.functions() == nk.sx_functions
    assert not cache.exists()


@needs_compiler
def test_a_library_that_will_not_load_is_refused(cache, caplog):
    nk = _fresh(kernels.slot_kernel(3))
    path = nk._prepare()
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not a shared library")
    with caplog.at_level(logging.WARNING, logger=native.LOG.name):
        assert nk.functions() == nk.sx_functions
    assert "would not load" in caplog.text
    assert not path.exists()  # deleted: the next process compiles it again
    assert nk.functions() == nk.sx_functions  # refused for good in this process
    assert not path.exists()


@needs_compiler
def test_a_library_whose_outputs_differ_is_refused(cache, caplog, tmp_path):
    """A library at the kernel's path whose functions have the right names and shapes but other numbers (as a stale
    or tampered cache would have) is found out by the check at load."""
    nk = _fresh(kernels.slot_kernel(3))
    path = nk._prepare()
    wrong = []
    for f in nk.sx_functions:  # the same signature, every output doubled
        args = [ca.SX.sym(f"i{i}", f.sparsity_in(i)) for i in range(f.n_in())]
        wrong.append(ca.Function(f.name(), args, [2 * o for o in f.call(args)]))
    src = tmp_path / "wrong.c"
    cg = ca.CodeGenerator(src.name, {"with_header": False})
    for f in wrong:
        cg.add(f)
    src.write_text(cg.dump())
    path.parent.mkdir(parents=True)
    subprocess.run([*native.compiler(), "-shared", "-fPIC", str(src), "-o", str(path), "-lm"], check=True)
    with caplog.at_level(logging.WARNING, logger=native.LOG.name):
        assert nk.functions() == nk.sx_functions
    assert "differs from its SX function" in caplog.text
    assert not path.exists()


@needs_compiler
def test_a_second_kernel_object_loads_the_cached_library(cache):
    first = _fresh(kernels.arc_row_kernel(2))
    first.functions()
    assert first.wait_compiled()
    libraries = sorted(cache.glob("*.so"))
    assert len(libraries) == 1
    mtime = libraries[0].stat().st_mtime_ns
    second = _fresh(kernels.arc_row_kernel(2))
    assert second.functions()[1].is_a("External")  # ready at once: loaded, not compiled
    assert libraries[0].stat().st_mtime_ns == mtime
    assert sorted(cache.glob("*.so")) == libraries


def test_same_outputs_tells_apart_a_function_that_differs_in_the_last_bit():
    x = ca.SX.sym("x", 3)
    f = ca.Function("f", [x], [ca.log(x) * x])
    one_ulp = ca.Function("f", [x], [ca.log(x) * x * (1.0 + 2.0**-52)])
    assert same_outputs(f, ca.Function("f", [x], [x * ca.log(x)]))  # the same bits (NaN at x < 0 on both sides)
    assert not same_outputs(f, one_ulp)
    assert not same_outputs(f, ca.Function("f", [x], [ca.fabs(ca.log(x) * x)]))  # NaN where f is NaN, else differs


@needs_compiler
def test_a_compile_finishes_after_the_process_that_started_it_has_ended(cache, tmp_path):
    """A process asks for a kernel that is not compiled yet and exits at once (as a half-second CLI plan does); the
    library still appears, complete, and no temporary file is left."""
    script = ("from uav_isac_ros.methods.nlp import kernels\n"
              "k = kernels.arc_row_kernel(4)\n"
              "assert k.evaluators()[2] is k.hessian\n")  # the SX function: nothing was in the cache
    env = dict(os.environ, **{native.CACHE_ENV: str(cache), native.ENABLE_ENV: "1"})
    subprocess.run([sys.executable, "-c", script], check=True, env=env, timeout=120)
    def libraries():  # complete libraries only (the builder's temporary output also ends in .so)
        return [p for p in cache.glob("*.so") if ".tmp" not in p.name]

    deadline = time.monotonic() + 180.0
    while time.monotonic() < deadline and not libraries():
        time.sleep(0.1)
    libraries = libraries()
    assert len(libraries) == 1, sorted(p.name for p in cache.iterdir())
    nk = _fresh(kernels.arc_row_kernel(4))
    assert nk._prepare() == libraries[0]
    assert nk.functions()[1].is_a("External")  # it loads and passes the check
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and list(cache.glob("*.tmp.*")):
        time.sleep(0.1)
    assert not list(cache.glob("*.tmp.*"))


def test_a_failed_compile_is_refused_at_once_and_not_tried_again(cache, monkeypatch, caplog):
    monkeypatch.setenv("CC", "false")  # a compiler that is on the path and always fails
    if native.compiler() is None:
        pytest.skip("no 'false' program")
    nk = _fresh(kernels.slot_kernel(5))
    assert nk.functions() == nk.sx_functions
    error = native._error_file(nk._prepare())
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and not error.exists():
        time.sleep(0.05)
    assert error.exists()
    t0 = time.monotonic()
    with caplog.at_level(logging.WARNING, logger=native.LOG.name):
        assert not nk.wait_compiled(timeout_s=60.0)
    assert time.monotonic() - t0 < 5.0  # refused, not waited for
    assert "an earlier compile failed" in caplog.text
    again = _fresh(kernels.slot_kernel(5))  # another process's view: the error file holds, no new compile
    assert again.functions() == again.sx_functions and again._refused
    assert not list(cache.glob("*.tmp.*"))  # the builder removed its C file
    assert not list(cache.glob("*.so"))


def test_an_unwritable_cache_keeps_the_sx_functions(monkeypatch, tmp_path, caplog):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv(native.CACHE_ENV, str(blocker / "kernels"))  # below a file: cannot be created
    monkeypatch.setenv(native.ENABLE_ENV, "1")
    nk = _fresh(kernels.slot_kernel(6))
    with caplog.at_level(logging.WARNING, logger=native.LOG.name):
        assert nk.functions() == nk.sx_functions
    assert "not used" in caplog.text
    assert not nk.wait_compiled(timeout_s=30.0)


def test_a_compiler_command_with_arguments_is_split(monkeypatch):
    if shutil.which("env") is None:
        pytest.skip("no env program")
    monkeypatch.setenv("CC", "env cc -w")
    found = native.compiler()
    assert found is not None and found[0].endswith("env") and found[1:] == ["cc", "-w"]
    monkeypatch.setenv("CC", "/nonexistent/cc -w")
    assert native.compiler() is None


def test_stale_temporary_and_error_files_are_removed(tmp_path):
    old = time.time() - 2 * native.RETRY_AFTER_S
    stale = [tmp_path / "k-abc.so.123.tmp.so", tmp_path / "k-abc.123.tmp.c", tmp_path / "k-abc.error"]
    fresh = tmp_path / "k-def.456.tmp.c"
    keep = tmp_path / "k-abc.so"
    for f in (*stale, fresh, keep):
        f.write_text("x")
    for f in (*stale, keep):
        os.utime(f, (old, old))
    native._remove_stale(tmp_path)
    assert not any(f.exists() for f in stale)
    assert fresh.exists() and keep.exists()

"""Property tests are reproducible in CI: ``test/conftest.py`` registers and loads the hypothesis profiles."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import settings

CONFTEST = Path(__file__).resolve().parent / "conftest.py"
PROBE = ("import runpy; runpy.run_path({path!r}); from hypothesis import settings; "
         "print(settings.default.derandomize, settings.default.database is None)")


def test_the_ci_profile_is_registered_and_derandomized():
    ci = settings.get_profile("ci")
    assert ci.derandomize and ci.database is None and ci.deadline is None


@pytest.mark.parametrize("env, derandomized", [({"CI": "true"}, True), ({"CI": "1"}, True), ({"CI": "false"}, False),
                                               ({}, False), ({"HYPOTHESIS_PROFILE": "ci"}, True)])
def test_the_profile_loaded_follows_the_ci_variable(env, derandomized):
    base = {k: v for k, v in os.environ.items() if k not in ("CI", "HYPOTHESIS_PROFILE")}
    run = subprocess.run([sys.executable, "-c", PROBE.format(path=str(CONFTEST))], env={**base, **env},
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == [str(derandomized), str(derandomized)]

"""A real Dask cluster for the sweep tests: ``dask scheduler`` and ``dask worker`` processes (the venv's CLI)
on 127.0.0.1, each in its own session so a test can kill one worker whole (nanny and process), all of
them ended in a ``finally``, whatever the test does. Waits by ``Client.wait_for_workers``, never sleeps.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 10.0
THREADS_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(proc: subprocess.Popen) -> None:
    """End a process started in its own session, and its children: SIGTERM, then SIGKILL."""
    if proc.poll() is not None:
        return
    for sig, wait_s in ((signal.SIGTERM, STOP_TIMEOUT_S), (signal.SIGKILL, STOP_TIMEOUT_S)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait_s)
            return
        except subprocess.TimeoutExpired:
            continue


@dataclass
class Cluster:
    address: str
    client: object
    workers: dict = field(default_factory=dict)  # name -> Popen of its `dask worker`

    def worker_names(self) -> dict:
        """address -> name of the workers the scheduler knows now."""
        return {a: w["name"] for a, w in self.client.scheduler_info()["workers"].items()}

    def kill_worker(self, name: str) -> None:
        """SIGKILL a worker's nanny and process at once (no goodbye to the scheduler)."""
        proc = self.workers[name]
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=STOP_TIMEOUT_S)


@pytest.fixture
def dask_cluster(tmp_path):
    """A scheduler and two workers (``w0``, ``w1``, one thread each) on 127.0.0.1, and a Client to them."""
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, **THREADS_ENV}
    logs = tmp_path / "dask-logs"
    logs.mkdir()
    procs: list[subprocess.Popen] = []
    client = None

    def start(name: str, argv: list[str]) -> subprocess.Popen:
        with (logs / f"{name}.log").open("w") as log:
            proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                    start_new_session=True)
        procs.append(proc)
        return proc

    try:
        start("scheduler", [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"])
        workers = {}
        for name in ("w0", "w1"):
            workers[name] = start(name, [str(BIN / "dask"), "worker", address, "--name", name, "--nworkers", "1",
                                         "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard",
                                         "--death-timeout", str(int(START_TIMEOUT_S))])
        client = Client(address, timeout=START_TIMEOUT_S)
        client.wait_for_workers(2, timeout=START_TIMEOUT_S)
        yield Cluster(address=address, client=client, workers=workers)
    finally:
        if client is not None:
            client.close()
        for proc in reversed(procs):
            stop(proc)

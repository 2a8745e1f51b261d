"""Fixtures of the sweep tests: the FMU folder and a real dask cluster on localhost.

``dask_cluster`` starts the command-line tools of ``distributed`` -- one ``dask
scheduler`` and two ``dask worker`` processes (one thread each, no nanny, so that a
killed worker stays dead) on 127.0.0.1 -- and stops them at the end of the module. Every
process is bounded: the scheduler ends itself after 10 idle minutes, a worker 60 s after
losing its scheduler, and teardown terminates (then, after 5 s, kills) each process group.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

DASK = shutil.which("dask", path=os.path.dirname(sys.executable) + os.pathsep
                    + os.environ.get("PATH", ""))


@pytest.fixture(scope="session")
def fmu_dir(built_fmus):
    """The folder holding RollingTorus.fmu and SteeringController.fmu."""
    return Path(next(iter(built_fmus.values())).fmu).parent


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + 5.0
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=5.0)


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """``{"address", "workers": [Popen, Popen], "pids": [...]}`` of a live cluster."""
    from distributed import Client

    if DASK is None:
        pytest.fail("the `dask` command of the distributed package is not installed")
    tmp = tmp_path_factory.mktemp("dask")
    sched_file = tmp / "scheduler.json"
    common = dict(cwd=tmp, stdout=open(tmp / "log.txt", "ab"), stderr=subprocess.STDOUT,
                  start_new_session=True)
    procs = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file),
                               "--idle-timeout", "600s"], **common)]
    try:
        deadline = time.monotonic() + 120.0
        address = None
        while address is None:
            if time.monotonic() > deadline or procs[0].poll() is not None:
                raise RuntimeError("dask scheduler did not start: "
                                   + (tmp / "log.txt").read_text()[-2000:])
            time.sleep(0.1)
            try:  # the file may exist before it is completely written
                address = json.loads(sched_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                pass
        workers = [subprocess.Popen([DASK, "worker", address, "--nthreads", "1",
                                     "--no-nanny", "--no-dashboard", "--name", f"w{i}",
                                     "--host", "127.0.0.1", "--death-timeout", "60s",
                                     "--local-directory", str(tmp / f"w{i}")], **common)
                   for i in range(2)]
        procs += workers
        with Client(address, timeout="60s") as c:
            c.wait_for_workers(2, timeout=180)
            pids = sorted(c.run(os.getpid).values())
        yield {"address": address, "workers": workers, "pids": pids}
    finally:
        _stop(procs[::-1])

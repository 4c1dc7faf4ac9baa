"""A sweep on a Dask deployment started the way a cluster user starts one.

`dask scheduler` and two `dask worker` processes are launched from the command line
(on localhost), `ringplug sweep ... --scheduler tcp://...` is run as a user would, and
one worker is killed with SIGKILL while it runs: every run must still finish, once,
complete, with nothing half-written.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from ringplug import io

pytest.importorskip("dask.distributed")

DASK = os.path.join(os.path.dirname(sys.executable), "dask")

# Tiny runs (a few seconds each): a 50 x 50 m patch at tau0 = 0.1.
SWEEP = """
output_dir = "out"
retries = 1
[base]
box_x = 50.0
box_y = 50.0
tau0 = 0.1
orbits = 1.5
output_every = 1613.5
checkpoint_every = 4034.0
[grid]
seed = [0, 1, 2, 3, 4, 5]
"""


def _start(cmd: list[str], cwd, log) -> subprocess.Popen:
    # cwd outside the repository: the processes must import the installed ringplug.
    return subprocess.Popen(cmd, cwd=cwd, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def _wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.time() + timeout
    while not predicate():
        if time.time() > deadline:
            raise TimeoutError(f"gave up waiting for {what}")
        time.sleep(0.1)


@pytest.mark.skipif(not os.path.exists(DASK), reason="the dask command is not installed")
def test_sweep_on_command_line_dask_survives_a_killed_worker(tmp_path) -> None:
    sched_file = tmp_path / "scheduler.json"
    log = open(tmp_path / "dask.log", "w")
    procs: list[subprocess.Popen] = []
    try:
        procs.append(_start([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0",
                             "--no-dashboard", "--scheduler-file", str(sched_file)],
                            tmp_path, log))
        _wait_for(sched_file.exists, 60, "the scheduler file")
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        workers = [_start([DASK, "worker", "--scheduler-file", str(sched_file),
                           "--nthreads", "1", "--no-nanny", "--no-dashboard",
                           "--name", f"w{i}"], tmp_path, log) for i in range(2)]
        procs += workers

        (tmp_path / "sweep.toml").write_text(SWEEP)
        sweep = subprocess.Popen(
            [sys.executable, "-m", "ringplug.cli", "sweep", "sweep.toml", "--scheduler",
             address], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True)
        out = tmp_path / "out"
        # Kill a worker (no nanny: it stays dead) once runs have started writing.
        _wait_for(lambda: any(out.glob("*.h5")) or sweep.poll() is not None, 300,
                  "the first run file")
        assert sweep.poll() is None, "the sweep ended before a worker could be killed"
        os.kill(workers[0].pid, signal.SIGKILL)
        stdout, stderr = sweep.communicate(timeout=600)
        assert sweep.returncode == 0, stderr
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
        log.close()

    assert workers[0].returncode == -signal.SIGKILL
    table = stdout.strip().splitlines()[-1]
    with open(table, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(int(r["seed"]) for r in rows) == list(range(6))
    assert all(r["status"] == "ok" for r in rows), rows
    for r in rows:
        assert io.read_run(out / r["file"]).attrs["complete"] == 1
    assert not list(out.glob("*.tmp"))

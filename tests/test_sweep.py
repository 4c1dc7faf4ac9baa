"""Sweeps on a real Dask LocalCluster: results, skipping, retries, a killed worker."""

from __future__ import annotations

import csv
import os
import signal
import threading
import time

import pytest

from ringplug import io
from ringplug.sweep import SweepSpec, load_sweep, run_sweep, run_sweeps

distributed = pytest.importorskip("dask.distributed")

# Tiny runs (~1 s each): a 50 x 50 m patch at tau0 = 0.1, half an orbit.
BASE = {"box_x": 50.0, "box_y": 50.0, "tau0": 0.1, "orbits": 0.5, "output_every": 1613.5,
        "checkpoint_every": 4034.0, "seed": 1}


def rows(table: str) -> list[dict[str, str]]:
    with open(table, newline="") as fh:
        return list(csv.DictReader(fh))


def test_sweep_runs_every_grid_point_and_gathers_one_table(tmp_path) -> None:
    spec = SweepSpec(base=BASE, grid={"theta": [0.8, 1.0], "eps_n": [0.1, 0.5]},
                     output_dir=str(tmp_path / "out"))
    table = run_sweep(spec, n_workers=2, progress=False)
    got = rows(table)
    assert len(got) == 4 and all(r["status"] == "ok" for r in got)
    assert {(float(r["theta"]), float(r["eps_n"])) for r in got} == {
        (0.8, 0.1), (0.8, 0.5), (1.0, 0.1), (1.0, 0.5)}
    for r in got:
        rec = io.read_run(tmp_path / "out" / r["file"])
        assert rec.attrs["complete"] == 1
        assert float(r["T_g_mean"]) == rec.summary["T_g_mean"]
    header = list(got[0])
    # grouped as a fresh summary has them: each mean beside its error, steady keys first
    assert header[:7] == ["theta", "eps_n", "file", "status", "error", "t_steady", "steady"]
    assert header.index("T_g_err") == header.index("T_g_mean") + 1
    # Running again skips the finished runs: the files are not rewritten, and the table
    # read back from them has the same columns in the same order (not HDF5's alphabet).
    mtimes = {r["file"]: os.path.getmtime(tmp_path / "out" / r["file"]) for r in got}
    again = rows(run_sweep(spec, n_workers=2, progress=False))
    assert mtimes == {f: os.path.getmtime(tmp_path / "out" / f) for f in mtimes}
    assert list(again[0]) == header
    assert again == got


def test_sweeps_share_one_cluster_and_runs_with_one_name_stay_apart(tmp_path) -> None:
    # Two sweeps with the same grid and base have the same run names: as one Dask key
    # they would be one task (the second file never written, its table a copy of the
    # first's).  Each sweep must get its own runs, files and table.
    a = SweepSpec(base=BASE, grid={"eps_n": [0.1, 0.5]}, output_dir=str(tmp_path / "a"))
    b = SweepSpec(base=BASE, grid={"eps_n": [0.1, 0.5]}, output_dir=str(tmp_path / "b"))
    c = SweepSpec(base={**BASE, "seed": 2}, grid={"theta": [0.8]},
                  output_dir=str(tmp_path / "c"))
    tables = run_sweeps([a, b, c], n_workers=2, progress=False)
    assert tables == [str(tmp_path / d / "summary.csv") for d in "abc"]
    got = [rows(t) for t in tables]
    assert [len(g) for g in got] == [2, 2, 1]
    assert all(r["status"] == "ok" for g in got for r in g)
    for d, g in zip("abc", got, strict=True):
        for r in g:
            rec = io.read_run(tmp_path / d / r["file"])
            assert rec.attrs["complete"] == 1
    # the same configuration in a and b: the same physics, written twice
    assert [r["T_g_mean"] for r in got[0]] == [r["T_g_mean"] for r in got[1]]
    with pytest.raises(ValueError, match="output_dir must differ"):
        run_sweeps([a, a], n_workers=1, progress=False)


def _attempts(client: object, key: str) -> int:
    """How many times the scheduler sent the task ``key`` to a worker (its story)."""
    def count(dask_scheduler: object, key: str = key) -> int:
        return sum(1 for s in dask_scheduler.story(key) if s[2] == "processing")
    return client.run_on_scheduler(count)


def test_failing_run_is_retried_then_reported_and_the_others_finish(tmp_path) -> None:
    # A contact duration of 2 s with dt = 2.5 s (0.8 steps per contact) is refused when
    # the run starts (ringplug.contact refuses fewer than 1 step per contact with
    # ghill's exact scheme, 3 with the force).
    spec = SweepSpec(base=BASE, grid={"t_contact": [None, 2.0]}, retries=1,
                     output_dir=str(tmp_path / "out"))
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    client = distributed.Client(cluster)
    try:
        got = rows(run_sweep(spec, scheduler=cluster.scheduler_address, progress=False))
        key = {c["t_contact"]: f"ringplug-{spec.run_name(c)}" for c in spec.runs()}
        # the failing run was tried 1 + retries times, the good one once
        assert _attempts(client, key[2.0]) == 2
        assert _attempts(client, key[None]) == 1
    finally:
        client.close()
        cluster.close()
    by = {r["t_contact"]: r for r in got}
    assert by[""]["status"] == "ok"
    assert by["2.0"]["status"] == "failed" and "t_contact" in by["2.0"]["error"]


def test_killed_worker_loses_no_finished_result(tmp_path) -> None:
    spec = SweepSpec(base={**BASE, "orbits": 1.5}, grid={"seed": list(range(6))},
                     output_dir=str(tmp_path / "out"), retries=2)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    client = distributed.Client(cluster)
    try:
        result: dict[str, str] = {}
        sweep = threading.Thread(target=lambda: result.update(
            table=run_sweep(spec, scheduler=cluster.scheduler_address, progress=False)))
        sweep.start()
        out = tmp_path / "out"
        deadline = time.time() + 120
        while time.time() < deadline and not any(out.glob("*.h5")):
            time.sleep(0.1)  # wait until the first run has checkpointed
        victim = next(iter(client.run(os.getpid).values()))
        os.kill(victim, signal.SIGKILL)  # the nanny restarts it; Dask reschedules its task
        sweep.join(timeout=600)
        assert not sweep.is_alive()
    finally:
        client.close()
        cluster.close()
    got = rows(result["table"])
    assert len(got) == 6 and all(r["status"] == "ok" for r in got), got
    for r in got:
        assert io.read_run(tmp_path / "out" / r["file"]).attrs["complete"] == 1
    assert not list((tmp_path / "out").glob("*.tmp"))


def test_sweep_file_is_read_and_checked(tmp_path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('output_dir = "res"\n[base]\norbits = 1.0\n[grid]\ntheta = [0.5, 2.0]\n')
    spec = load_sweep(path)
    assert spec.output_dir == str(tmp_path / "res") and len(spec.runs()) == 2
    path.write_text("[grid]\nnot_a_key = [1, 2]\n")
    with pytest.raises(ValueError, match="not_a_key"):
        load_sweep(path)
    path.write_text("oops = 1\n")
    with pytest.raises(ValueError, match="oops"):
        load_sweep(path)


def test_progress_counts_as_running_only_what_a_worker_can_execute() -> None:
    # One single-threaded worker holding three tasks executes one of them; the scheduler
    # lists all three as assigned to it, which the progress line once counted as running.
    # Without the scheduler's queuing (worker-saturation inf) every task is assigned to
    # the worker at once, the case the count has to get right.
    import dask

    from ringplug.sweep import _running

    with dask.config.set({"distributed.scheduler.worker-saturation": "inf"}), \
            distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                     dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        futs = [client.submit(time.sleep, 1.0, pure=False) for _ in range(3)]
        deadline = time.monotonic() + 10
        while sum(len(v) for v in client.processing().values()) < 3:
            assert time.monotonic() < deadline, "the scheduler never assigned the tasks"
            time.sleep(0.05)
        assert _running(client, {f.key for f in futs}) == 1
        assert _running(client, set()) == 0
        client.gather(futs)


def test_a_mistyped_sweep_key_is_refused_with_the_closest_known_key(tmp_path) -> None:
    path = tmp_path / "typo.toml"
    path.write_text("[bsae]\ntau0 = 0.1\n[grid]\ntheta = [1.0]\n")
    with pytest.raises(ValueError, match=r"^unknown sweep keys: bsae \(did you mean base\?\)"):
        load_sweep(path)

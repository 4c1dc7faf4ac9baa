"""Sweeps on a real Dask LocalCluster: results, skipping, retries, a killed worker."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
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


def test_each_progress_line_in_a_log_counts_what_its_text_says(tmp_path, capsys,
                                                               monkeypatch) -> None:
    # In a log (stderr not a terminal) a line is written when a run ends: its count of
    # runs and its "done" must be of the same moment (a line once said "1/1 runs [36:21,
    # done 0, running 1, failed 0, left 1").  Interval 0: every chance to write a line is
    # taken.
    import re

    from ringplug import runner

    monkeypatch.setattr(runner, "LOG_PROGRESS_INTERVAL", 0.0)
    spec = SweepSpec(base=BASE, grid={"theta": [0.8, 1.0]}, output_dir=str(tmp_path / "out"))
    table = run_sweep(spec, n_workers=1, progress=True)
    assert all(r["status"] == "ok" for r in rows(table))
    lines = [ln for ln in re.split(r"[\r\n]+", capsys.readouterr().err) if " runs [" in ln]
    seen = set()
    for ln in lines:
        m = re.search(r"(\d)/2 runs \[.*done (\d), running \d, failed 0, left (\d)", ln)
        if m is None:  # the bar's first line, before any postfix
            assert "0/2 runs" in ln, ln
            continue
        n, done, left = map(int, m.groups())
        assert n == done and left == 2 - done, ln
        seen.add(n)
    assert 2 in seen, lines


def test_a_mistyped_sweep_key_is_refused_with_the_closest_known_key(tmp_path) -> None:
    path = tmp_path / "typo.toml"
    path.write_text("[bsae]\ntau0 = 0.1\n[grid]\ntheta = [1.0]\n")
    with pytest.raises(ValueError, match=r"^unknown sweep keys: bsae \(did you mean base\?\)"):
        load_sweep(path)


# -- part of a sweep: SweepSpec.only, gather_sweep --------------------------------------

def test_only_keeps_the_whole_sweeps_run_names_in_the_order_listed() -> None:
    full = SweepSpec(base=BASE, grid={"theta": [0.8, 1.0, 2.0], "gravity": ["none", "tree"]},
                     output_dir="o")
    names = {tuple(sorted(c.items())): full.run_name(c) for c in full.runs()}
    part = full.only({"theta": ["2", 1], "gravity": ["tree"]})
    # the grid's own values (2.0, not "2"), in the order the selection lists them
    assert part.grid == {"theta": [2.0, 1.0], "gravity": ["tree"]}
    assert [c["theta"] for c in part.runs()] == [2.0, 1.0]
    for c in part.runs():
        assert part.run_name(c) == names[tuple(sorted(c.items()))]
    assert full.grid["theta"] == [0.8, 1.0, 2.0]  # the original is left as it was
    assert full.only({"theta": ["1", "1.0", 1.0]}).grid["theta"] == [1.0]  # one match, once


@pytest.mark.parametrize("selection, words", [
    ({"thta": [1.0]}, ["thta", "did you mean theta", "grid keys: theta, gravity"]),
    ({"tau0": [0.1]}, ["tau0 is a [base] key (the same in every run), not a grid key "
                       "(grid keys: theta, gravity)"]),  # in the base, not the grid
    ({"theta": [3.0]}, ["theta = 3.0", "its values: 0.8, 1.0"]),
    ({"gravity": ["None"]}, ["gravity = None", 'its values: "none", "tree"']),  # exact
    ({"theta": []}, ["no value", "theta"]),
])
def test_only_refuses_a_key_or_value_the_grid_does_not_have(selection, words) -> None:
    spec = SweepSpec(base=BASE, grid={"theta": [0.8, 1.0], "gravity": ["none", "tree"]},
                     output_dir="o")
    with pytest.raises(ValueError) as err:
        spec.only(selection)
    text = str(err.value)
    assert "\n" not in text
    for w in words:
        assert w in text, text


def test_selection_text_keeps_list_values_whole() -> None:
    from ringplug.sweep import parse_selection

    assert parse_selection(["theta=0.5,2", "gravity=none", "theta=5"]) == {
        "theta": ["0.5", "2", "5"], "gravity": ["none"]}
    sel = parse_selection(["scaled_frequencies=[1,1,1],[0.6, 1, 1]"])
    assert sel == {"scaled_frequencies": ["[1,1,1]", "[0.6, 1, 1]"]}
    spec = SweepSpec(base=BASE, grid={"scaled_frequencies": [[1.0, 1.0, 1.0], [0.6, 1.0, 1.0],
                                                             [1.4, 1.0, 1.0]]}, output_dir="o")
    assert spec.only(sel).grid["scaled_frequencies"] == [[1.0, 1.0, 1.0], [0.6, 1.0, 1.0]]
    for bad in ("theta", "theta=", "=1", "theta=,"):
        with pytest.raises(ValueError, match="KEY=V1,V2"):
            parse_selection([bad])
    for bad in ("theta=1,,2", "theta=1,", "theta=,1"):  # a value left out: refused
        with pytest.raises(ValueError, match="has an empty value") as err:
            parse_selection([bad])
        assert "\n" not in str(err.value)


def test_a_gathered_table_counts_the_files_of_other_configurations(tmp_path) -> None:
    from ringplug.sweep import gather_sweep, no_run_files_text, other_run_files

    spec = SweepSpec(base=BASE, grid={"theta": [0.8, 1.0]}, output_dir=str(tmp_path / "o"))
    assert other_run_files(spec) == []  # no directory yet
    longer = SweepSpec(base={**BASE, "orbits": 1.0}, grid=spec.grid,
                       output_dir=spec.output_dir)
    os.makedirs(spec.output_dir)
    for c in longer.runs():  # names are all that is read: the hash differs
        (tmp_path / "o" / f"{longer.run_name(c)}.h5").write_bytes(b"")
    (tmp_path / "o" / "notes.txt").write_text("not a run")
    table = gather_sweep(spec)
    assert {r["status"] for r in rows(table)} == {"not run"}
    assert other_run_files(spec) == sorted(f"{longer.run_name(c)}.h5" for c in longer.runs())
    assert no_run_files_text(spec, table, "why?") == (
        f"no run files of this sweep in {spec.output_dir}; {spec.output_dir} holds 2 run "
        "files of other configurations (why?)")
    assert no_run_files_text(longer, gather_sweep(longer), "why?") is None  # they exist
    os.remove(tmp_path / "o" / f"{longer.run_name(longer.runs()[0])}.h5")
    assert "holds 1 run file of another configuration (why?)" in \
        no_run_files_text(spec, gather_sweep(spec), "why?")


def _stop_mid_run(config: dict, path) -> float:
    """Run ``config`` into ``path`` and stop it by SIGTERM once its first checkpoint is
    written (what a batch scheduler does at the end of a job); return the time of the
    checkpoint it left, as a resume sees it."""
    from ringplug import Patch
    from ringplug.patch import config_from_mapping
    from ringplug.runner import Interrupted

    def stop() -> None:
        while not os.path.exists(path):
            time.sleep(0.02)
        os.kill(os.getpid(), signal.SIGTERM)  # the run stops after its next checkpoint

    threading.Thread(target=stop, daemon=True).start()
    with pytest.raises(Interrupted):
        Patch(config_from_mapping(config), progress=False).run(path, progress=False)
    return Patch.resume(path).sim.t


def test_gather_reports_ok_incomplete_failed_and_not_run_without_running(tmp_path) -> None:
    from ringplug.sweep import cost_text, failed_runs, gather_sweep, summary_figure

    out = tmp_path / "out"
    spec = SweepSpec(base=BASE, grid={"orbits": [0.5, 1.0, 1.5, 20.0]}, output_dir=str(out))
    run_sweep(spec.only({"orbits": [0.5]}), n_workers=1, progress=False)
    cfg = {c["orbits"]: c for c in spec.runs()}
    path = {o: out / f"{spec.run_name(c)}.h5" for o, c in cfg.items()}
    (path[1.5]).write_bytes(b"not a run file")
    t_ckpt = _stop_mid_run(cfg[20.0], path[20.0])
    assert 0 < t_ckpt < 0.5 * 20 * 32270.0  # stopped early in a 20-orbit run
    done = {f: os.path.getmtime(f) for f in out.glob("*.h5")}
    table = gather_sweep(spec)
    assert {f: os.path.getmtime(f) for f in out.glob("*.h5")} == done  # nothing ran
    by = {float(r["orbits"]): r for r in rows(table)}
    assert [float(r["orbits"]) for r in rows(table)] == [0.5, 1.0, 1.5, 20.0]
    assert {o: r["status"] for o, r in by.items()} == {
        0.5: "ok", 1.0: "not run", 1.5: "failed", 20.0: "incomplete"}
    rec = io.read_run(path[0.5])
    assert float(by[0.5]["T_g_mean"]) == rec.summary["T_g_mean"]
    assert float(by[0.5]["cpu_seconds"]) == rec.attrs["cpu_seconds"]
    assert by[1.0]["file"] == path[1.0].name and by[1.0]["T_g_mean"] == ""
    assert "not an HDF5 file" in by[1.5]["error"]
    inc = by[20.0]
    assert float(inc["t_checkpoint"]) == pytest.approx(t_ckpt, rel=1e-12)
    period = io.read_run(path[20.0]).body["period"]
    assert float(inc["done_fraction"]) == pytest.approx(t_ckpt / (20 * period), rel=1e-9)
    assert inc["error"].startswith(f"checkpoint at t = {t_ckpt:.6g} s of t_end")
    # the same columns, in the same order, as run_sweep's table for the finished run
    header = list(rows(table)[0])
    assert header[:6] == ["orbits", "file", "status", "error", "t_steady", "steady"]
    assert header.index("T_g_err") == header.index("T_g_mean") + 1
    assert failed_runs(table) == [path[1.5].name]  # not the incomplete, not the missing
    text = cost_text(table)
    assert text.startswith("ringplug sweep: 1 run, ")
    assert "of the table's 4 runs, 1 incomplete, 1 failed, 1 not run" in text
    assert summary_figure(table, spec) is not None  # from the one finished run


def test_a_subset_run_then_the_whole_sweep_reuses_the_subsets_files(tmp_path) -> None:
    spec = SweepSpec(base=BASE, grid={"eps_n": [0.1, 0.5]}, output_dir=str(tmp_path / "out"))
    first = rows(run_sweep(spec.only({"eps_n": ["0.5"]}), n_workers=2, progress=False))
    assert [(r["eps_n"], r["status"]) for r in first] == [("0.5", "ok")]
    f = tmp_path / "out" / first[0]["file"]
    mtime = os.path.getmtime(f)
    whole = {r["eps_n"]: r for r in rows(run_sweep(spec, n_workers=2, progress=False))}
    assert set(whole) == {"0.1", "0.5"} and all(r["status"] == "ok" for r in whole.values())
    assert whole["0.5"]["file"] == first[0]["file"]
    assert os.path.getmtime(f) == mtime  # read, not run again
    assert whole["0.5"]["cpu_seconds"] == first[0]["cpu_seconds"]
    assert whole["0.5"]["T_g_mean"] == first[0]["T_g_mean"]


def _cli(*argv: str, cwd) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ringplug.cli", *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


SWEEP_TOML = ('output_dir = "res"\n[base]\nbox_x = 50.0\nbox_y = 50.0\ntau0 = 0.1\n'
              'orbits = 0.5\noutput_every = 1613.5\nseed = 1\n[grid]\n'
              'eps_n = [0.1, 0.5]\ntheta = [0.8, 1.0]\n')


@pytest.mark.parametrize("only, words", [
    ("theta", ["--only", "KEY=V1,V2", "'theta'"]),
    ("thta=1", ["--only", "thta", "did you mean theta", "grid keys: eps_n, theta"]),
    ("theta=2", ["--only", "theta = 2", "its values: 0.8, 1.0"]),
])
def test_cli_only_refuses_bad_selections_in_one_line_and_writes_nothing(tmp_path, only,
                                                                        words) -> None:
    (tmp_path / "s.toml").write_text(SWEEP_TOML)
    res = _cli("sweep", "s.toml", "--only", only, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert lines[0].startswith("ringplug sweep: error: --only: ")
    for w in words:
        assert w in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_cli_gather_refuses_only_in_one_line_and_writes_nothing(tmp_path) -> None:
    # --only chooses what runs; --gather runs nothing and tabulates the whole sweep
    (tmp_path / "s.toml").write_text(SWEEP_TOML)
    res = _cli("sweep", "s.toml", "--gather", "--only", "theta=1", cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ringplug sweep: error: --gather "), lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_cli_help_says_a_repeated_only_key_adds_values() -> None:
    from ringplug.cli import build_parser

    sub = build_parser()._subparsers._group_actions[0].choices["sweep"]
    text = " ".join(sub.format_help().split())
    assert "the same key again adds values" in text
    assert "one key each" not in text


def test_cli_runs_a_subset_and_gathers_the_files_present(tmp_path) -> None:
    (tmp_path / "s.toml").write_text(SWEEP_TOML)
    res = _cli("sweep", "s.toml", "--gather", cwd=tmp_path)  # nothing there yet
    assert res.returncode == 0, res.stderr
    assert f"ringplug sweep: no run files of this sweep in {tmp_path / 'res'}\n" in res.stderr
    assert "no run is ok (finished): no figure drawn" in res.stderr
    res = _cli("sweep", "s.toml", "--only", "theta=1", "--only", "eps_n=0.5,0.1",
               "--workers", "2", "--no-progress", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    files = {p: os.path.getmtime(p) for p in (tmp_path / "res").glob("*.h5")}
    assert len(files) == 2
    # only theta = 1.0 ran, eps_n in the order listed; the table is the whole sweep's
    assert sorted(p.name for p in files) == sorted(
        r["file"] for r in rows(tmp_path / "res" / "summary.csv") if r["status"] == "ok")
    subset = rows(tmp_path / "res" / "summary.csv")
    assert [(r["eps_n"], r["theta"], r["status"]) for r in subset] == [
        ("0.1", "0.8", "not run"), ("0.1", "1.0", "ok"), ("0.5", "0.8", "not run"),
        ("0.5", "1.0", "ok")]
    assert "2 runs" in res.stderr and "2 not run (not counted)" in res.stderr
    res = _cli("sweep", "s.toml", "--gather", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert {p: os.path.getmtime(p) for p in (tmp_path / "res").glob("*.h5")} == files
    got = rows(res.stdout.strip())
    assert [(r["eps_n"], r["theta"], r["status"]) for r in got] == [
        ("0.1", "0.8", "not run"), ("0.1", "1.0", "ok"), ("0.5", "0.8", "not run"),
        ("0.5", "1.0", "ok")]
    assert "2 runs" in res.stderr and "2 not run (not counted)" in res.stderr
    assert (tmp_path / "res" / "summary.png").stat().st_size > 10_000
    assert got == subset  # the same table as the partial run wrote
    # a damaged file is a failed row, and the exit status says so
    (tmp_path / "res" / got[0]["file"]).write_bytes(b"junk")
    res = _cli("sweep", "s.toml", "--gather", cwd=tmp_path)
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    got = rows(tmp_path / "res" / "summary.csv")
    assert [r["status"] for r in got] == ["failed", "ok", "not run", "ok"]
    # a partial run then keeps the whole table: theta = 0.8, eps_n = 0.5 runs, the rest
    # (the damaged file too) as gathered
    res = _cli("sweep", "s.toml", "--only", "theta=0.8", "--only", "eps_n=0.5",
               "--workers", "1", "--no-progress", cwd=tmp_path)
    assert res.returncode == 1, res.stderr
    assert [r["status"] for r in rows(tmp_path / "res" / "summary.csv")] == [
        "failed", "ok", "ok", "ok"]


def test_a_partial_run_reports_its_failed_runs_as_failed_in_the_whole_table(tmp_path) -> None:
    # t_contact = 2 s is refused when the run starts, before it writes a file: gathered,
    # it would be "not run"; the table says what the run said.
    from ringplug.sweep import gather_sweep

    spec = SweepSpec(base=BASE, grid={"t_contact": [None, 2.0, 3.0]}, retries=0,
                     output_dir=str(tmp_path / "out"))
    part = run_sweep(spec.only({"t_contact": ["2.0"]}), n_workers=1, progress=False)
    assert [r["status"] for r in rows(part)] == ["failed"]
    whole = {r["t_contact"]: r for r in rows(gather_sweep(spec, ran=part))}
    assert whole["2.0"]["status"] == "failed" and "t_contact" in whole["2.0"]["error"]
    assert whole[""]["status"] == whole["3.0"]["status"] == "not run"
    assert not list((tmp_path / "out").glob("*.h5"))


def test_sigterm_stops_a_sweep_with_one_line(tmp_path) -> None:
    # a run of 50 orbits (~1 min): SIGTERM once the sweep's scheduler answers
    (tmp_path / "s.toml").write_text(SWEEP_TOML.replace("orbits = 0.5", "orbits = 50"))
    proc = subprocess.Popen([sys.executable, "-m", "ringplug.cli", "sweep", "s.toml",
                             "--only", "theta=1", "--only", "eps_n=0.1", "--workers", "1",
                             "--no-progress"], cwd=tmp_path, stderr=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not (tmp_path / "res").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "ringplug sweep: interrupted by SIGTERM" in err.splitlines()
    assert "Traceback" not in err

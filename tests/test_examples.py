"""The example reproductions run end to end: examples/saturn_vs_chariklo.py --run.

The ring runs are tiny here (50 particles, one orbit per run, 14 runs on a real Dask
LocalCluster of two workers: ~12 s of CPU, 35-45 s wall on the loaded 2-core
machine).  What is checked: the script writes its tables and figures with a row for
every body and gravity; the numbers in them are the runs' own (paper units and SI
consistent, ratios the ratios of the table); the bodies are set up as the docstring
says (the same step and contact duration per orbit; r_h from the Roche radius of
eq. C.7).
"""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ringplug import Patch, Spheroid

pytest.importorskip("dask.distributed")

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "saturn_vs_chariklo.py"
BODIES = ["Saturn-like, θ = 1", "Saturn-like, θ = 0.7", "Saturn, J2–J12 (Cassini)",
          "Chariklo, oblate, 400 km", "Chariklo, sphere, 400 km",
          "Chariklo, oblate, ζ = 11.05 (445 km)", "Chariklo, sphere, 445 km"]
QUANTITIES = ("T_g", "c_x", "t_v", "omega_c", "Q")


def read(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("chariklo")
    # output every 1/16 orbit: a one-orbit run then has enough samples for means.
    cmd = [sys.executable, str(SCRIPT), "--theta-range", "0.4", "5", "3", "--run",
           "--orbits", "1", "--N", "50", "--output-every", "0.0625", "--workers", "2",
           "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert res.returncode == 0, res.stderr[-3000:]
    return out


def test_tables_and_figures_have_every_body_and_gravity(tiny_run: Path) -> None:
    rows = read(tiny_run / "chariklo-runs.csv")
    assert [(r["body"], r["gravity"]) for r in rows] == [
        (b, g) for b in BODIES for g in ("NG", "SG")]
    for r in rows:
        assert r["status"] == "ok"
        # every run says whether it found a steady state, and from when or why not
        assert r["steady"] in ("yes", "no")
        if r["steady"] == "yes":
            assert 0 <= float(r["t_steady_orbits"]) < 1
        else:
            assert r["steady_reason"].startswith("not steady")
        for q in QUANTITIES:
            assert math.isfinite(float(r[f"{q}_paper"])) and float(r[f"{q}_paper_err"]) >= 0
        assert float(r["orbits_run"]) == pytest.approx(1.0, abs=0.01)  # whole gravity refreshes
    md = (tiny_run / "chariklo-runs.md").read_text()
    assert all(b in md for b in BODIES) and "N = 50" in md
    for name in ("chariklo-runs.png", "chariklo-snapshots.png"):
        assert (tiny_run / name).stat().st_size > 20_000  # a drawn figure, not an empty canvas


def test_paper_units_and_si_are_the_same_numbers(tiny_run: Path) -> None:
    # T_g/(r_p Omega)^2, c_x/(r_p Omega), omega_c * period: r_p = 1 m.
    for r in read(tiny_run / "chariklo-runs.csv"):
        om = float(r["Omega_1/s"])
        for q, scale in (("T_g", om**2), ("c_x", om), ("omega_c", om / (2 * math.pi)),
                         ("t_v", 1.0), ("Q", 1.0)):
            assert float(r[f"{q}_paper"]) * scale == pytest.approx(float(r[f"{q}_SI"]),
                                                                   rel=2e-3)  # 4 digits


def test_ratios_are_those_of_the_run_table(tiny_run: Path) -> None:
    runs = {(r["body"], r["gravity"]): r for r in read(tiny_run / "chariklo-runs.csv")}
    ratios = read(tiny_run / "chariklo-ratios.csv")
    assert len(ratios) == 5 * 2 * len(QUANTITIES)
    shape = [r for r in ratios if r["pair"].startswith("Chariklo's shape at 400 km")]
    assert {(r["gravity"], r["quantity"]) for r in shape} == {
        (g, q) for g in ("NG", "SG") for q in QUANTITIES}
    for r in shape:
        a = runs[("Chariklo, oblate, 400 km", r["gravity"])]
        b = runs[("Chariklo, sphere, 400 km", r["gravity"])]
        q = r["quantity"]
        va, vb = float(a[f"{q}_paper"]), float(b[f"{q}_paper"])
        ea, eb = float(a[f"{q}_paper_err"]), float(b[f"{q}_paper_err"])
        if va == 0 or vb == 0:  # e.g. no impact in one of the one-orbit runs
            assert math.isnan(float(r["ratio_paper"])) and r["verdict"].startswith("no number")
            continue
        want = va / vb
        err = want * math.hypot(ea / va, eb / vb)
        assert float(r["ratio_paper"]) == pytest.approx(want, rel=2e-3)
        assert float(r["ratio_err"]) == pytest.approx(err, rel=5e-3)
        assert float(r["n_sigma"]) == pytest.approx(abs(want - 1) / err, rel=1e-2, abs=0.01)
        steady = a["steady"] == "yes" and b["steady"] == "yes"
        assert r["verdict"].endswith("(not both steady)") == (not steady)


def test_bodies_share_steps_per_orbit_and_r_h_follows_the_roche_radius(tiny_run: Path) -> None:
    files = sorted((tiny_run / "runs").glob("*/*.h5"))
    assert len(files) == 2 * len(BODIES)
    steps_per_orbit = set()
    for f in files:
        patch = Patch.resume(f)  # the body as the run file's configuration gives it
        steps_per_orbit.add(round(patch.period / patch.config.dt, 6))
    # dt = P/12908 for every body, so contacts span the same steps (t_contact = P/1000)
    assert steps_per_orbit == {round(32270.287802354644 / 2.5, 6)}
    rows = read(tiny_run / "chariklo-runs.csv")
    chariklo = Spheroid(a_r=144.9e3, theta=0.787, density=1000.0)
    saturn = Spheroid(mass=5.68e26, density=687.0, theta=1.0)
    for r in rows:
        # For a sphere r_h = r/r_Roche exactly (eq. C.7 with a_z = a_r); for the
        # spheroid at its ring r_h is above 1 only outside r_Roche.
        body = {"Saturn-like, θ = 1": saturn, "Chariklo, sphere, 400 km":
                chariklo.equivalent_sphere()}.get(r["body"])
        if body is not None:
            r_roche = body.roche_radius(900.0)
            assert float(r["r_h"]) == pytest.approx(float(r["r_km"]) * 1e3 / r_roche, rel=1e-3)
            assert float(r["r_h_kepler"]) == pytest.approx(float(r["r_h"]), rel=1e-3)
    oblate = next(r for r in rows if r["body"] == "Chariklo, oblate, 400 km")
    assert float(oblate["r_h"]) > 1.0 and 400e3 > chariklo.roche_radius(900.0)


def test_bad_run_size_is_refused_in_one_line() -> None:
    res = subprocess.run([sys.executable, str(SCRIPT), "--run", "--orbits", "-1"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert "--orbits must be a finite number > 0, got -1" in res.stderr
    assert "Traceback" not in res.stderr


def test_tidal_r_h_is_one_at_the_roche_radius_of_an_oblate_body() -> None:
    # eq. C.7 defines r_Roche by 4 Omega^2 - kappa^2 = pi G rho_p / 3: the tidal r_h
    # must be 1 there to round-off, and the Kepler one (3 Omega^2) must not.
    import runpy

    ns = runpy.run_path(str(SCRIPT), run_name="saturn_vs_chariklo")
    chariklo = Spheroid(a_r=144.9e3, theta=0.787, density=1000.0)
    r_roche = chariklo.roche_radius(900.0)
    rh = ns["roche_parameter"](chariklo.frequencies(r_roche), 900.0)
    assert rh["r_h"] == pytest.approx(1.0, rel=1e-9)
    assert abs(rh["r_h_kepler"] - 1.0) > 1e-3


# -- part of a reproduction: --only and --analyse-only ------------------------------

EXAMPLES = SCRIPT.parent


def test_a_script_makes_its_tables_and_figures_from_no_runs_at_all(tmp_path: Path) -> None:
    # --analyse-only on an empty directory: nothing runs, every point is missing and
    # every claim says it was not evaluated.
    out = tmp_path / "wakes"
    res = subprocess.run([sys.executable, str(EXAMPLES / "section5_wakes.py"), "--analyse-only",
                          "--out", str(out)], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Traceback" not in res.stderr
    wakes = read(out / "wakes.csv")
    assert len(wakes) == 16 and all(math.isnan(float(r["Q"])) for r in wakes)
    assert {r["status"] for r in wakes} == {"not run"}
    for box in ("T1", "T2"):
        assert f"{box}: no run files of this sweep in {out / box}\n" in res.stderr
    claims = read(out / "claims.csv")
    assert len(claims) == 6
    assert all(r["holds"] == "not evaluated" and r["measured"].startswith(
        "not evaluated: runs missing (") for r in claims)
    assert [r["measured"].split("(")[1] for r in claims][:3] == [
        "8 of 8 not finished)", "8 of 8 not finished)", "2 of 2 not finished)"]  # Fig 12: a pair
    for box in ("T1", "T2"):
        assert {r["status"] for r in read(out / box / "summary.csv")} == {"not run"}
    for name in ("fig11b.png", "fig12.png"):
        assert (out / name).stat().st_size > 10_000
    assert not list(out.rglob("*.h5"))


def test_salo_s_table_has_a_status_column_and_no_number_for_a_run_missing(
        tmp_path: Path) -> None:
    out = tmp_path / "salo"
    res = subprocess.run([sys.executable, str(EXAMPLES / "salo_validation.py"), "--analyse-only",
                          "--out", str(out)], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert res.returncode == 0, res.stderr[-3000:]
    rows = read(out / "salo.csv")
    assert [(r["case"], r["gravity"]) for r in rows] == [
        ("B.19", "none"), ("B.19", "cutoff"), ("B.20", "none"), ("B.20", "tree")]
    assert {r["status"] for r in rows} == {"not run"}
    assert all(math.isnan(float(r["N"])) and math.isnan(float(r["Q"])) for r in rows)


@pytest.mark.parametrize("only, words", [
    ("box=T3", ["--only: box = T3", "their values: T1, T2"]),
    ("bxo=T2", ["--only: bxo (did you mean box?)", "grid keys: theta"]),
    ("theta", ["--only", "KEY=V1,V2"]),
])
def test_a_bad_only_stops_a_script_in_one_line_before_anything_is_written(
        tmp_path: Path, only: str, words: list[str]) -> None:
    res = subprocess.run([sys.executable, str(EXAMPLES / "section5_wakes.py"), "--only", only,
                          "--out", str(tmp_path / "o")], capture_output=True, text=True,
                         timeout=120, env={**os.environ, "MPLBACKEND": "Agg"})
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    for w in words:
        assert w in lines[0], lines[0]
    assert not (tmp_path / "o").exists()


def test_analyse_only_with_only_is_refused_in_one_line_before_anything_is_written(
        tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, str(EXAMPLES / "section5_wakes.py"), "--analyse-only",
                          "--only", "box=T2", "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "--analyse-only" in lines[0] and "--only" in lines[0], lines
    assert not (tmp_path / "o").exists()


def test_a_partial_run_keeps_every_run_in_the_tables_and_figures(tmp_path: Path) -> None:
    # One short T1 run (--t-end: the first output after 3000 s): the tables still have
    # all 16 runs, the T2 sweep that --only leaves out is gathered (not run), and a later
    # --analyse-only without --t-end finds the file under another configuration's name.
    out = tmp_path / "w"
    script = [sys.executable, str(EXAMPLES / "section5_wakes.py"), "--out", str(out)]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    res = subprocess.run(script + ["--t-end", "3000", "--only", "box=T1", "--only", "theta=1",
                                   "--workers", "1"], capture_output=True, text=True,
                         timeout=300, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "T1: 1 run in " in res.stdout and "T2: 8 runs gathered, none run" in res.stdout
    rows = read(out / "wakes.csv")
    assert [r["clumping_err_converged"] for r in rows if r["status"] == "ok"] == ["False"]
    wakes = {(r["box"], float(r["theta"])): r["status"] for r in rows}
    assert len(wakes) == 16 and wakes.pop(("T1", 1.0)) == "ok"
    assert set(wakes.values()) == {"not run"}
    assert len(read(out / "T1" / "summary.csv")) == len(read(out / "T2" / "summary.csv")) == 8
    assert len(list(out.rglob("*.h5"))) == 1
    res = subprocess.run(script + ["--analyse-only"], capture_output=True, text=True,
                         timeout=300, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    assert (f"T1: no run files of this sweep in {out / 'T1'}; {out / 'T1'} holds 1 run file "
            "of another configuration (other options, e.g. --t-end, --full?)") in res.stderr
    assert {r["status"] for r in read(out / "wakes.csv")} == {"not run"}


def test_wake_strength_gives_the_blocked_error_of_correlated_snapshots(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # Snapshots half an orbit apart are correlated: the clumping's error is
    # block_average's (here about three times the naive one for an AR(1) series with
    # lag-1 correlation 0.8), not that of independent samples.  The file and the
    # clumping of each snapshot are stand-ins; the statistics are the script's own.
    import importlib
    import types

    import numpy as np

    from ringplug.diagnostics import block_average

    monkeypatch.syspath_prepend(str(EXAMPLES))
    wakes = importlib.import_module("section5_wakes")
    rng = np.random.default_rng(3)
    n = 512
    series = np.empty(n)
    series[0] = 0.0
    for k in range(1, n):
        series[k] = 0.8 * series[k - 1] + rng.normal()
    series += 5.0
    t = np.arange(2 * n, dtype=float)  # the first half of the run is not averaged
    record = types.SimpleNamespace(snapshots={"t": t, "x": list(range(2 * n)),
                                              "y": [None] * (2 * n)})
    monkeypatch.setattr(wakes.io, "read_run", lambda path: record)
    values = np.concatenate([np.full(n, np.nan), series])
    monkeypatch.setattr(wakes.rp, "clumping", lambda x, y, lx, ly, cell: values[x])
    mean, err, converged = wakes.wake_strength("run.h5", 300.0, 300.0)
    blocked = block_average(series)  # t >= t[-1]/2 = n - 1/2: snapshots n .. 2n - 1
    assert (mean, err, converged) == (blocked.mean, blocked.error, blocked.converged)
    naive = series.std(ddof=1) / math.sqrt(n)
    assert 2.0 < err / naive < 4.5


def test_analyse_only_makes_the_tables_from_the_runs_that_exist(tiny_run: Path,
                                                                tmp_path: Path) -> None:
    # The tiny run's files, less the self-gravitating Chariklo ones: the tables keep a
    # row per body and gravity, the missing runs say so, their ratios are not evaluated.
    import shutil

    out = tmp_path / "part"
    shutil.copytree(tiny_run / "runs", out / "runs")
    for body in ("chariklo", "chariklo-sphere"):
        sg = [r for r in read(out / "runs" / body / "summary.csv") if r["gravity"] == "cutoff"]
        (out / "runs" / body / sg[0]["file"]).unlink()
    before = {p: p.stat().st_mtime for p in (out / "runs").rglob("*.h5")}
    cmd = [sys.executable, str(SCRIPT), "--theta-range", "0.4", "5", "3", "--run",
           "--analyse-only", "--orbits", "1", "--N", "50", "--output-every", "0.0625",
           "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert res.returncode == 0, res.stderr[-3000:]
    assert {p: p.stat().st_mtime for p in (out / "runs").rglob("*.h5")} == before  # none ran
    runs = {(r["body"], r["gravity"]): r for r in read(out / "chariklo-runs.csv")}
    assert len(runs) == 2 * len(BODIES)
    for body in ("Chariklo, oblate, 400 km", "Chariklo, sphere, 400 km"):
        assert runs[(body, "SG")]["steady_reason"] == "not run"
        assert (runs[(body, "SG")]["status"], runs[(body, "NG")]["status"]) == ("not run", "ok")
        assert math.isnan(float(runs[(body, "SG")]["T_g_paper"]))
        assert math.isfinite(float(runs[(body, "NG")]["T_g_paper"]))
    full = {(r["body"], r["gravity"]): r for r in read(tiny_run / "chariklo-runs.csv")}
    key = ("Saturn-like, θ = 1", "SG")
    assert runs[key]["T_g_paper"] == full[key]["T_g_paper"]  # the same files, the same numbers
    shape = [r for r in read(out / "chariklo-ratios.csv")
             if r["pair"].startswith("Chariklo's shape at 400 km")]
    assert {r["gravity"]: r["verdict"] for r in shape if r["quantity"] == "T_g"}["SG"] == \
        "not evaluated: runs missing"
    assert all(r["verdict"] != "not evaluated: runs missing" for r in shape
               if r["gravity"] == "NG")
    assert "analysed from the files present: 12 of 14 runs finished" in \
        (out / "chariklo-runs.md").read_text()

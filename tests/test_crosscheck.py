"""`ringplug crosscheck`: the same scene in ringplug and stock REBOUND, compared like with like.

End to end on a tiny scene (51 particles, one orbit, real Dask LocalCluster and a
given scheduler), the stock-REBOUND equivalent itself (frequencies, boundary,
gravity, restitution, impact counting), and the refusals.
"""

from __future__ import annotations

import json
import math
import os

import h5py
import numpy as np
import pytest

import ringplug
from ringplug import cli
from ringplug.crosscheck import (
    QUANTITIES,
    SYSTEMATIC,
    crosscheck,
    stock_rebound,
    unsupported,
)
from ringplug.diagnostics import DEFINITIONS, particle_state
from ringplug.patch import Patch

OMEGA = 1.947e-4  # rad/s
# 40 x 40 m, tau = 0.1: N = 51, a thousandth of the default scene's cost per orbit.
TINY = dict(box_x=40.0, box_y=40.0, tau0=0.1, orbits=1.0, seed=5, output_every=1000.0)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("cc") / "tiny"
    return crosscheck(TINY, out, n_workers=2), out


def test_tiny_scene_end_to_end_writes_table_figure_and_series(tiny) -> None:
    result, out = tiny
    for name in ("crosscheck.txt", "crosscheck.json", "crosscheck.h5", "crosscheck.png"):
        assert os.path.getsize(out / name) > 0
    with open(out / "crosscheck.png", "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    text = (out / "crosscheck.txt").read_text()
    # equal spheres: the mass-weighted rows would repeat the box RMS rows, so they are left
    # out, with a note saying why
    shown = [q for q in QUANTITIES if not q.endswith("_mw")]
    for q in shown:
        assert f"\n{q} " in text
    assert "_mw" not in text and "mass-weighted box RMS rows left out" in text
    assert "speed-up" in text and "stock REBOUND" not in text.split("\n")[0]
    data = json.loads((out / "crosscheck.json").read_text())
    assert [r["quantity"] for r in data["rows"]] == shown
    with h5py.File(out / "crosscheck.h5", "r") as f:
        for code in ("ringplug", "rebound"):
            g = f[f"{code}/seed5"]
            assert g["c_x_box"].attrs["definition"] == DEFINITIONS["c_x_box"]
            assert g["t"].shape == g["c_x"].shape
    assert result.cpu["ringplug_s"] > 0 and result.cpu["rebound_s"] > 0
    assert result.cpu["speedup"] == pytest.approx(result.cpu["rebound_s"] /
                                                  result.cpu["ringplug_s"])


def test_both_codes_start_from_the_same_particles_and_then_evolve(tiny) -> None:
    result, _ = tiny
    a, b = (next(r for r in result.runs if r["code"] == c) for c in ("ringplug", "rebound"))
    assert a["initial_digest"] == b["initial_digest"]
    assert a["N"] == b["N"] == 51 and a["steps"] == b["steps"]
    np.testing.assert_array_equal(a["series"]["t"], b["series"]["t"])
    # Same particles, same diagnostics: every quantity identical at t = 0 (bit for bit).
    for q in QUANTITIES:
        if q.startswith("omega_c"):
            continue  # no interval yet
        assert a["series"][q][0] == b["series"][q][0], q
    # ... and after an orbit each code has done its own physics (the initial
    # dispersion 2 Omega rp relaxes), yet they agree within the allowance: a wrong
    # REBOUND frequency, boundary or restitution would heat or cool the ring by far
    # more than the 3 sigma of 51 particles (~15% on c_x here).
    assert a["series"]["c_x_box"][-1] != b["series"]["c_x_box"][-1]
    rows = {r["quantity"]: r for r in result.rows}
    for q in ("c_x_box", "c_z_box", "t_v", "T_g_box"):
        assert rows[q]["within_allowance"], rows[q]
        assert rows[q]["ratio"] == pytest.approx(rows[q]["ringplug"] / rows[q]["rebound"])
    # omega_c_both counts every impact for both partners: exactly twice omega_c
    assert rows["omega_c_both"]["ringplug"] == pytest.approx(2 * rows["omega_c"]["ringplug"])
    assert rows["omega_c_both"]["rebound"] == pytest.approx(2 * rows["omega_c"]["rebound"])
    # ringplug counts a pair when it comes into contact: its onset rate is omega_c;
    # REBOUND's onsets are the resolutions that do not re-resolve an overlapping pair
    assert rows["omega_c_onset"]["ringplug"] == pytest.approx(rows["omega_c"]["ringplug"])
    assert 0 < rows["omega_c_onset"]["rebound"] <= rows["omega_c"]["rebound"]


def test_cli_with_a_given_scheduler_runs_and_prints_the_table(tmp_path, capsys) -> None:
    from dask.distributed import LocalCluster

    cfg = tmp_path / "tiny.toml"
    cfg.write_text("box_x = 40.0\nbox_y = 40.0\ntau0 = 0.1\norbits = 0.5\nseed = 2\n"
                   "output_every = 1000.0\n")
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster:
        code = cli.main(["crosscheck", str(cfg), "--scheduler", cluster.scheduler_address,
                         "--impact-threshold", "0.2"])
    cap = capsys.readouterr()
    out = cap.out
    assert "omega_c_both" in out and "0.2 Omega rp" in out
    # the exit status says whether every quantity agreed (a scripted check needs it):
    # 1 exactly when the table's agree column has a NO, the quantities named on stderr
    rows = [line.split() for line in out.splitlines() if line and not line.startswith("#")]
    off = [r[0] for r in rows[1:] if r[13] == "NO"]   # the agree column
    assert code == (1 if off else 0)
    assert all(q in cap.err for q in off)
    # before it starts, the cost of both codes (a bare crosscheck once ran ~25 CPU-min
    # without saying so)
    assert "of CPU in ringplug and" in cap.err and "in stock REBOUND" in cap.err
    assert (tmp_path / "tiny-crosscheck" / "crosscheck.png").exists()


def test_cli_exit_status_is_1_when_a_quantity_disagrees(tmp_path, capsys, monkeypatch) -> None:
    """The status follows the rows: one row off its allowance gives 1 and its name on
    stderr (the comparison itself replaced by rows as crosscheck returns them)."""
    import importlib

    cc = importlib.import_module("ringplug.crosscheck")   # the module, not the function

    def rows(off: set[str]) -> cc.CrosscheckResult:
        return cc.CrosscheckResult(
            rows=[{"quantity": q, "within_allowance": q not in off} for q in ("c_z", "T_g")],
            cpu={}, notes=[], runs=[], table="the table", files={})

    cfg = tmp_path / "tiny.toml"
    cfg.write_text("box_x = 40.0\nbox_y = 40.0\ntau0 = 0.1\norbits = 0.5\noutput_every = 1000.0\n")
    for off, status in ((set(), 0), ({"T_g"}, 1)):
        monkeypatch.setattr(cc, "crosscheck", lambda *a, off=off, **k: rows(off))
        assert cli.main(["crosscheck", str(cfg), "-o", str(tmp_path / "o")]) == status
        err = capsys.readouterr().err
        assert ("T_g disagrees" in err) == bool(off) and "c_z" not in err


# ------------------------------------------------------------ the stock equivalent


def test_stock_rebound_uses_omegaz_for_nu_and_keeps_the_particles() -> None:
    nu = 1.3 * OMEGA
    p = Patch(frequencies=[OMEGA, OMEGA, nu], box_x=40.0, box_y=40.0, tau0=0.1, seed=1)
    stock = stock_rebound(p)
    sim = stock.sim
    assert sim.integrator == "sei" and sim.boundary == "shear"
    assert sim.OMEGA == OMEGA and sim.OMEGAZ == nu
    assert sim.collision == "tree"  # hardsphere resolution: see the head-on test below
    a, b = particle_state(p.sim), particle_state(sim)
    for k in ("x", "y", "z", "vx", "vy", "vz", "m", "r"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    # A lone particle in that REBOUND simulation oscillates vertically at nu, not Omega.
    one = Patch(frequencies=[OMEGA, OMEGA, nu], box_x=40.0, box_y=40.0, N=1, v_disp0=0.0,
                seed=1)
    s1 = stock_rebound(one).sim
    s1.particles[0].z, s1.particles[0].vz = 1.0, 0.0
    quarter = 0.25 * 2 * math.pi / nu
    s1.dt = quarter / 400
    s1.steps(400)
    # sei's vertical flow is exact: z(T_nu/4) = 0 to round-off (at Omega it would
    # still be cos(pi/2.6) = 0.35 m)
    assert abs(s1.particles[0].z) < 1e-9


def head_on(eps_n: float, gap: float, speed: float, threshold: float):
    """Two particles at x = 0 approaching along y at relative speed 2 speed (m/s)."""
    p = Patch(frequencies=[OMEGA, OMEGA, OMEGA], box_x=40.0, box_y=40.0, N=2, seed=3,
              eps_n=eps_n)
    stock = stock_rebound(p, min_impact_speed=threshold)
    sim = stock.sim
    for i, sgn in enumerate((-1.0, 1.0)):
        q = sim.particles[i]
        q.x, q.y, q.z, q.vx, q.vy, q.vz = 0.0, sgn * (1.0 + gap / 2), 0.0, 0.0, -sgn * speed, 0.0
    sim.dt = 1.0
    return stock


def test_stock_rebound_counts_impacts_above_the_threshold_with_the_restitution() -> None:
    # 1 mm/s head-on, far above the threshold: one impact, and REBOUND's hard spheres
    # rebound at eps_n of the normal approach speed (within the 1 s step's Hill flow,
    # Omega dt = 2e-4 relative).
    stock = head_on(0.3, gap=1.0, speed=5e-4, threshold=1e-5)
    sim = stock.sim
    def rel_v() -> np.ndarray:
        a, b = sim.particles[0], sim.particles[1]
        return np.array([b.vx - a.vx, b.vy - a.vy, b.vz - a.vz])

    before = rel_v()
    for _ in range(2000):
        before = rel_v()
        sim.steps(1)
        if stock.impacts:
            break
    assert stock.impacts == 1
    a, b = sim.particles[0], sim.particles[1]
    n = np.array([b.x - a.x, b.y - a.y, b.z - a.z])
    n /= np.linalg.norm(n)  # the line of centres at the impact (Coriolis has bent it)
    assert -(rel_v() @ n) / (before @ n) == pytest.approx(0.3, rel=1e-3)
    sim.steps(500)
    assert stock.impacts == 1  # separating: no second count
    assert stock.onset_impacts == 1  # a pair coming into contact: onset in both rules
    # 1e-6 m/s, below the 1e-5 m/s threshold: REBOUND resolves it (collisions_log_n)
    # but the cross-check does not count it as an impact.
    slow = head_on(0.3, gap=1e-3, speed=5e-7, threshold=1e-5)
    slow.sim.steps(2000)
    assert slow.sim.collisions_log_n >= 1 and slow.impacts == 0


def bound_pair(threshold: float, wrapper: bool = True):
    """Two spheres 1 mm apart closing at 2 mm/s (they touch in the first 1 s step), held
    together by a gravity strong enough (G = 1e-7, 1500 x Newton's) to pull them back
    before they separate."""
    stock = head_on(0.1, gap=1e-3, speed=1e-3, threshold=threshold)
    sim = stock.sim
    sim.gravity = "basic"
    sim.G = 1e-7
    if not wrapper:
        sim.collision_resolve = "hardsphere"   # REBOUND's resolver, no counting wrapper
    return stock


def test_rebound_resolving_a_still_overlapping_pair_again_is_not_an_onset() -> None:
    # Resolved at the first step (approaching at 2 mm/s, an onset), the pair leaves
    # at 0.2 mm/s, still 1 mm deep; the mutual pull (2 G m / d^2 = 1.9e-4 m/s^2 for
    # 3.8 t at 2 m) turns it round within about a 1 s step, and REBOUND resolves it
    # again whenever it is found approaching while it overlaps: REBOUND's count grows,
    # the onsets stay 1.
    stock = bound_pair(threshold=1e-6)
    stock.sim.steps(100)
    assert stock.onset_impacts == 1
    assert stock.impacts >= 5
    # The counting wrapper calls REBOUND's own resolver: the run is bit-identical to
    # one with collision_resolve = "hardsphere".
    plain = bound_pair(threshold=1e-6, wrapper=False)
    plain.sim.steps(100)
    a, b = particle_state(stock.sim), particle_state(plain.sim)
    for k in ("x", "y", "z", "vx", "vy", "vz"):
        assert np.array_equal(getattr(a, k), getattr(b, k))


@pytest.mark.parametrize("gravity, stock", [("tree", "tree"), ("basic", "basic"),
                                            ("cutoff", "tree")])
def test_self_gravity_maps_to_rebound_gravity_with_ghost_boxes(gravity, stock) -> None:
    p = Patch(box_x=100.0, box_y=100.0, tau0=0.05, gravity=gravity, ghost_boxes=2, seed=1)
    sim = stock_rebound(p).sim
    assert sim.gravity == stock
    assert (sim.N_ghost_x, sim.N_ghost_y, sim.N_ghost_z) == (2, 2, 0)
    assert sim.opening_angle2 == pytest.approx(0.25)


# ------------------------------------------------------------ refusals


@pytest.mark.parametrize("config, match", [
    (dict(frequencies=[OMEGA, 0.9 * OMEGA, OMEGA]), "kappa = .* differs from Omega"),
    (dict(theta=0.7), "kappa = .* differs from Omega"),  # an oblate Saturn: kappa != Omega
    (dict(frequencies=[OMEGA, OMEGA, 0.0]), "OMEGAZ > 0"),
    (dict(friction=0.5), "hardsphere collisions are frictionless"),
])
def test_scenes_stock_rebound_cannot_represent_are_refused_with_the_reason(config, match,
                                                                           tmp_path) -> None:
    assert unsupported(dict(TINY, **config))
    with pytest.raises(ValueError, match=match):
        crosscheck(dict(TINY, **config), tmp_path / "out")
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_the_default_scene_is_representable() -> None:
    assert unsupported(cli.DEFAULT_SCENE) == []


def test_a_run_too_short_to_average_is_refused_before_it_runs(tmp_path) -> None:
    # 1 orbit with the default output every 1/4 orbit: 2-3 outputs in the second half
    with pytest.raises(ValueError, match=r"too short to compare.*at least 4.*run at least"):
        crosscheck(dict(TINY, output_every=None), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_cli_refusal_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    cfg = tmp_path / "oblate.toml"
    cfg.write_text("theta = 0.7\nbox_x = 40.0\nbox_y = 40.0\n")
    assert cli.main(["crosscheck", str(cfg), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    # one line: the refusal, not the cost estimate first
    assert len(err) == 1, err
    assert err[0].startswith("ringplug crosscheck: error: stock REBOUND cannot represent")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("kwargs, match", [
    (dict(seeds=0), "seeds"), (dict(impact_threshold=-1.0), "impact_threshold"),
    (dict(t_start=1.0), "t_start"), (dict(collision="direct"), "collision"),
    (dict(systematic={"c_x": 2.0}), "systematic"),
])
def test_bad_arguments_are_refused(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        crosscheck(TINY, **kwargs)


def test_every_compared_quantity_has_a_definition_and_an_allowance() -> None:
    for q in QUANTITIES:
        assert q in DEFINITIONS and 0 < SYSTEMATIC[q] < 0.2
    assert callable(ringplug.crosscheck)  # the Python entry point


def test_a_t2_box_runs_as_it_is() -> None:
    # A T2 patch (a strip in a 10:1 box) is representable: N_root_x = 10 root boxes.
    p = Patch(box="T2", box_x=400.0, box_y=40.0, strip=40.0, tau0=0.1, seed=2)
    assert unsupported(p.config) == []
    sim = stock_rebound(p).sim
    assert (sim.N_root_x, sim.N_root_y, sim.root_size) == (10, 1, 40.0)
    assert sim.N == p.sim.N

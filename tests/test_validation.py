"""Physics cross-validation: ringplug against stock REBOUND and the paper's Appendix B.

Scaled down so the default suite stays fast (this file: ~62 s of CPU, 2.7 min wall on
the shared 2-core machine under load);
the full-size versions are marked ``slow`` (``pytest -m slow tests/test_validation.py``).
ghill against REBOUND's sei for free particles and the shear boundary is in
tests/test_hill.py and is not repeated here.

Averages are taken over a fixed window after the transient (the second half of
each run) with block-averaging errors (`ringplug.diagnostics.block_average`);
tolerances are three combined standard errors plus a stated systematic allowance.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import rebound

from ringplug.diagnostics import (
    Box,
    block_average,
    impact_frequency,
    particle_state,
    snapshot,
)
from ringplug.patch import Patch

EPS_N = 0.1  # the paper's constant restitution

# -- helpers -----------------------------------------------------------------------


def window_mean(t: np.ndarray, y: np.ndarray, t0: float) -> tuple[float, float]:
    """Block-averaged mean and 1-sigma error of ``y`` over ``t >= t0``."""
    sel = (np.asarray(t) >= t0) & np.isfinite(y)
    b = block_average(np.asarray(y)[sel])
    return float(b.mean), float(b.error)


def agree(a: tuple[float, float], b: tuple[float, float], systematic: float) -> bool:
    """|a − b| within 3 combined errors plus ``systematic`` times their mean."""
    return abs(a[0] - b[0]) <= 3.0 * math.hypot(a[1], b[1]) + systematic * 0.5 * (a[0] + b[0])


def run_ringplug(patch: Patch) -> dict[str, np.ndarray]:
    patch.run(progress=False)
    return {k: np.asarray(v) for k, v in patch.history.timeseries.items()}


def run_stock_rebound(patch: Patch, eps_n: float, min_impact_speed: float,
                      output_every: int, n_outputs: int) -> dict[str, np.ndarray]:
    """The same initial particles in stock REBOUND: sei, shear box, tree collision
    search, hard spheres with constant restitution; measured with ringplug's diagnostics.

    REBOUND 5.2.2 has no constant-restitution setting: ``sim.coefficient_of_restitution``
    takes a function of the normal impact speed (here a Python constant function,
    called once per resolved collision, so it also counts them by speed).
    ``sim.minimum_collision_velocity`` (a rate, multiplied by the smaller radius) is
    left at 0: with ε = 0.1 it would add energy to the slowest impacts, which the
    soft-sphere law does not.
    """
    f = patch.frequencies
    src = particle_state(patch.sim)
    sim = rebound.Simulation()
    sim.G = patch.sim.G
    sim.integrator = "sei"
    sim.OMEGA = f.Omega  # sei's epicycles and the boundary's Keplerian shear 1.5 Omega
    sim.boundary = "shear"
    sim.gravity = "none"
    sim.collision = "tree"
    sim.collision_resolve = "hardsphere"
    sim.root_size = patch.ly
    sim.N_root_x, sim.N_root_y, sim.N_root_z = round(patch.lx / patch.ly), 1, 1
    sim.N_ghost_x, sim.N_ghost_y, sim.N_ghost_z = 1, 1, 0
    sim.dt = patch.config.dt
    fast = [0]

    def restitution(_sim: Any, v_n: float) -> float:
        if abs(v_n) >= min_impact_speed:
            fast[0] += 1
        return eps_n

    sim.coefficient_of_restitution = restitution
    for i in range(len(src.x)):
        sim.add(m=src.m[i], r=src.r[i], x=src.x[i], y=src.y[i], z=src.z[i],
                vx=src.vx[i], vy=src.vy[i], vz=src.vz[i])
    box = Box.from_sim(sim)
    ts: dict[str, list[float]] = {}
    last_raw = last_fast = 0
    for _ in range(n_outputs):
        sim.steps(output_every - 1)
        prev = particle_state(sim)
        sim.steps(1)
        d = snapshot(particle_state(sim), box, f, G=sim.G, previous=prev)
        span = output_every * sim.dt
        d["omega_c"] = impact_frequency(fast[0] - last_fast, sim.N, span)
        d["omega_c_raw"] = impact_frequency(sim.collisions_log_n - last_raw, sim.N, span)
        last_fast, last_raw = fast[0], sim.collisions_log_n
        for k, v in d.items():
            ts.setdefault(k, []).append(v)
    return {k: np.asarray(v) for k, v in ts.items()}


# -- 1. spherical body, non-gravitating: soft spheres vs stock REBOUND hard spheres -----


def compare_with_stock_rebound(box: float, orbits: float, seed: int) -> None:
    """Run both codes from the same initial state and compare the steady state.

    tau = 0.25 relaxes in ~5 orbits (t_v from 10 to 3 r_p), four times faster than
    the paper's tau = 0.05, so the second half of a 12-orbit run is steady.
    """
    period = 32270.287802354644  # s, Saturn-like body at 100,000 km
    cfg = dict(box_x=box, box_y=box, tau0=0.25, eps_n=EPS_N, orbits=orbits, seed=seed,
               output_every=period / 4)
    # Impacts are compared like with like: only those approaching faster than v_min.
    # Our rule counts a pair when it starts to overlap (at the first sample of the
    # overlap); REBOUND's collisions_log_n counts every resolved approaching overlap,
    # which re-detects the same slowly separating pair many times (tidal and shear
    # drifts of ~3 Omega^2 R dt ~ 3e-7 m/s make it approach again while still
    # overlapping).  v_min = 0.1 Omega R = 2e-5 m/s lies far above such re-detections
    # and well below the impact speeds (~c ~ 1e-3..5e-4 m/s).
    v_min = 2.0e-5
    ours_patch = Patch(**cfg)
    ours_patch.contacts.min_impact_speed = v_min
    ref = run_stock_rebound(Patch(**cfg), EPS_N, v_min, round(period / 4 / 2.5),
                            round(4 * orbits))
    ours = run_ringplug(ours_patch)
    t0 = 0.5 * orbits * period
    print(f"\nnon-gravitating, tau = 0.25, {box:g} x {box:g} m, N = {ours_patch.sim.N}, "
          f"{orbits:g} orbits, averages over t >= {t0 / period:g} orbits")
    # Soft-vs-hard allowance: a soft contact lasts t_contact = 1e-3 orbit (32 s); a
    # particle spends ~2 omega_c t_contact ~ 1% of its time in contact, which changes
    # the collisional transport at that level; 5% covers it and the step's
    # discretisation of the hard-sphere impacts (detected up to v dt ~ 1 mm deep).
    results = {}
    for q, syst in (("c_x", 0.05), ("c_y", 0.05), ("c_z", 0.05), ("t_v", 0.05),
                    ("omega_c", 0.15)):
        a = window_mean(ours["t"], ours[q], t0)
        b = window_mean(ref["t"], ref[q], t0)
        results[q] = (a, b, syst)
        print(f"  {q:8s} ringplug {a[0]:.4g} +- {a[1]:.2g}   REBOUND {b[0]:.4g} +- {b[1]:.2g}"
              f"   ratio {a[0] / b[0]:.3f}")
    raw = window_mean(ref["t"], ref["omega_c_raw"], t0)
    every = run_ringplug(Patch(**cfg))  # the same run, every new contact counted
    every_c = window_mean(every["t"], every["omega_c"], t0)
    print(f"  omega_c, every event counted: REBOUND collisions_log_n {raw[0]:.3g} 1/s "
          f"({raw[0] / results['omega_c'][1][0]:.0f}x its impacts above v_min); ringplug "
          f"new contacts {every_c[0]:.4g} +- {every_c[1]:.2g} 1/s")
    for q, (a, b, syst) in results.items():
        # omega_c: 15% -- the soft contact's dashpot slows the pair between touch and
        # the first sample (by up to ~30% within one step of 2.5 s), so ringplug sees
        # slightly lower approach speeds; impacts just above v_min are then missed.
        assert agree(a, b, syst), (q, a, b)


def test_non_gravitating_soft_spheres_match_stock_rebound_hard_spheres() -> None:
    compare_with_stock_rebound(box=60.0, orbits=12.0, seed=3)


@pytest.mark.slow
def test_non_gravitating_soft_spheres_match_stock_rebound_hard_spheres_large() -> None:
    compare_with_stock_rebound(box=120.0, orbits=24.0, seed=4)


# -- 2. spherical, self-gravitating: Salo (1995) as in the paper's Appendix B -----------

SALO = dict(tau0=0.1, radius=1.0, particle_density=900.0, eps_n=EPS_N, theta=1.0,
            r_gc=1.0e8)


def salo_run(box: float, gravity: str, orbits: float, seed: int = 1) -> dict[str, Any]:
    """A Salo (1995) validation patch (Appendix B) scaled to a ``box`` x ``box`` m patch."""
    p = Patch(**SALO, box_x=box, box_y=box, gravity=gravity, orbits=orbits, seed=seed)
    ts = run_ringplug(p)
    t0 = 0.5 * p.t_end
    out = {q: window_mean(ts["t"], ts[q], t0) for q in ("c_x", "c_z", "t_v", "Q", "omega_c")}
    ratio = ts["c_z"] / ts["c_x"]
    out["c_z/c_x"] = window_mean(ts["t"], ratio, t0)
    # "Settled": the third and the fourth quarter agree (no drift left).
    t1 = 0.75 * p.t_end
    out["drift"] = {q: (window_mean(ts["t"][ts["t"] < t1], ts[q][ts["t"] < t1], t0),
                        window_mean(ts["t"], ts[q], t1)) for q in ("c_x", "t_v", "Q")}
    out["OmegaR"] = p.frequencies.Omega * p.config.radius
    out["N"] = p.sim.N
    return out


@pytest.fixture(scope="module")
def salo_small() -> dict[str, dict[str, Any]]:
    # 100 m x 100 m (the smallest box the 50 m cut-off allows), N = 318, 12 orbits.
    # The non-gravitating ring cools towards a near-monolayer far more slowly (t_v
    # still falls after 12 orbits), so it runs 36 orbits (2 s).
    return {"none": salo_run(100.0, "none", 36.0),
            **{g: salo_run(100.0, g, 12.0) for g in ("cutoff", "tree")}}


def check_salo(runs: dict[str, dict[str, Any]]) -> None:
    sg, ng = runs["cutoff"], runs["none"]
    OR = sg["OmegaR"]
    print(f"\nSalo (1995) set-up scaled to N = {sg['N']}:")
    for q in ("c_x", "c_z/c_x", "t_v", "Q", "omega_c"):
        print(f"  {q:8s} SG {sg[q][0]:.4g} +- {sg[q][1]:.2g}   NG {ng[q][0]:.4g} +- "
              f"{ng[q][1]:.2g}")
    print(f"  c_x/(Omega R): SG {sg['c_x'][0] / OR:.2f}, NG {ng['c_x'][0] / OR:.2f}")
    # What the paper states.  Figure B.19 plots c_x, c_z/c_x, t_v and Q against time
    # for this set-up next to Salo's curves, but its text gives no values; the claims
    # in words are (i) Salo (1995) sees *thicker* self-gravitating rings than
    # non-gravitating ones around a spherical body (Sec. 5.1, footnote 1) and
    # (ii) Salo's runs have Q ~ 2-3 and show wakes there (App. C, item 10).
    assert sg["t_v"][0] > ng["t_v"][0] + 3 * math.hypot(sg["t_v"][1], ng["t_v"][1])
    # Where the curves must settle (physical bounds, stated because the figure's numbers
    # are not in the text): self-gravitating encounters heat the ring above the
    # non-gravitating, nearly collapsed state (c ~ Omega R) but not beyond the
    # particles' escape speed sqrt(2 G m / R) = 3.7 Omega R: 1.5 <= c_x/(Omega R) <= 4;
    # the dispersion is anisotropic as in every dilute ring simulation, c_z/c_x in
    # [0.4, 0.7]; t_v a few radii, [3, 7]; and Q the marginally stable range of
    # Salo's runs widened for tau = 0.1 (lower sigma than his wake runs): [2, 6].
    assert 1.5 <= sg["c_x"][0] / OR <= 4.0
    assert 0.4 <= sg["c_z/c_x"][0] <= 0.7
    assert 3.0 <= sg["t_v"][0] <= 7.0
    assert 2.0 <= sg["Q"][0] <= 6.0
    assert sg["c_x"][0] > ng["c_x"][0]  # self-gravity heats
    for q, (a, b) in sg["drift"].items():  # settled: 3rd and 4th quarters agree
        assert agree(a, b, 0.05), (q, a, b)


def test_salo_1995_self_gravitating_patch_settles_where_appendix_b_says(salo_small) -> None:
    check_salo(salo_small)


@pytest.mark.slow
def test_salo_1995_self_gravitating_patch_full_box() -> None:
    # The paper's 1000 m box has N = 31,830 (about an hour here); 300 m, N = 2865.
    check_salo({"none": salo_run(300.0, "none", 60.0), "cutoff": salo_run(300.0, "cutoff", 30.0)})


# -- 3. tree gravity and cut-off gravity give the same steady state -----------------------


def check_tree_vs_cutoff(tree: dict[str, Any], cutoff: dict[str, Any]) -> None:
    print("\ntree vs cut-off self-gravity:")
    for q in ("c_x", "c_z", "t_v", "Q", "omega_c"):
        a, b = tree[q], cutoff[q]
        print(f"  {q:8s} tree {a[0]:.4g} +- {a[1]:.2g}   cutoff {b[0]:.4g} +- {b[1]:.2g}")
        # 5%: the cut-off (50 m) drops the far sheet, whose vertical pull at height z
        # is ~2 pi G sigma z/R_cut: ~5% of the total vertical restoring force at
        # z ~ t_v/2 (t_v ~ 4 r_p), so t_v and c_z may differ at that level.  omega_c
        # is noisier (fewer, correlated impacts in a small box): 15%.
        assert agree(a, b, 0.15 if q == "omega_c" else 0.05), (q, a, b)


def test_tree_and_cutoff_gravity_give_the_same_steady_state(salo_small) -> None:
    check_tree_vs_cutoff(salo_small["tree"], salo_small["cutoff"])


@pytest.mark.slow
def test_tree_and_cutoff_gravity_give_the_same_steady_state_large() -> None:
    check_tree_vs_cutoff(salo_run(200.0, "tree", 30.0, seed=2),
                         salo_run(200.0, "cutoff", 30.0, seed=2))

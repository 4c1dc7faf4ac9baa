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

from ringplug.crosscheck import compare, run_code
from ringplug.diagnostics import block_average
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


# -- 1. spherical body, non-gravitating: soft spheres vs stock REBOUND hard spheres -----


def compare_with_stock_rebound(box: float, orbits: float, seed: int,
                               extra: dict[str, Any] | None = None) -> None:
    """Run both codes from the same initial state and compare the steady state.

    The stock-REBOUND side (sei, shear box, tree collision search, hard spheres with
    constant restitution) and the comparison are ringplug's own cross-check
    (`ringplug.crosscheck`), run here without Dask: both definitions of every
    dispersion (box RMS and the paper's local RVE), t_v about 0 and about the mean
    height, and impacts counted with one rule in both codes (normal approach speed
    >= 0.1 Omega R = 2e-5 m/s: far above REBOUND's re-detections of slowly separating,
    still overlapping pairs, ~3 Omega^2 R dt ~ 3e-7 m/s, and well below the impact
    speeds ~c ~ 1e-3..5e-4 m/s).

    tau = 0.25 relaxes in ~5 orbits (t_v from 10 to 3 r_p), four times faster than
    the paper's tau = 0.05, so the second half of a 12-orbit run is steady.
    """
    period = 32270.287802354644  # s, Saturn-like body at 100,000 km
    # The allowances were measured with ghill's force scheme, pinned here.  With the exact
    # scheme (the default since) this single seed gives c_x 1.046 (3.7 of its block
    # errors, outside 4 %), while the same exact scheme at dt = 0.625 s gives 0.991 and
    # rk4 at 2.5 s 0.979: one 12-orbit seed scatters by ~3 % between settings, more than
    # its block errors say (benchmarks/BENCHMARKS.md, "Contact accuracy: rings").
    cfg = dict(box_x=box, box_y=box, tau0=0.25, eps_n=EPS_N, orbits=orbits, seed=seed,
               output_every=period / 4, contact_scheme="force")
    cfg.update(extra or {})
    runs = [run_code(cfg, code, impact_threshold=0.1) for code in ("ringplug", "rebound")]
    assert runs[0]["initial_digest"] == runs[1]["initial_digest"]  # the same particles
    rows, window = compare(runs, t_start=0.5)
    print(f"\nnon-gravitating, tau = 0.25, {box:g} x {box:g} m, N = {runs[0]['N']}, {extra}, "
          f"{orbits:g} orbits, averages over t >= {window['t_start_s'] / period:g} orbits")
    for r in rows:
        print(f"  {r['quantity']:12s} ringplug {r['ringplug']:.4g} +- {r['ringplug_err']:.2g}"
              f"   REBOUND {r['rebound']:.4g} +- {r['rebound_err']:.2g}   ratio "
              f"{r['ratio']:.3f}   allowance {r['systematic']:.0%}")
    ref = runs[1]["series"]
    log = np.asarray(ref["collisions_log_n"])
    span = ref["t"][-1] - window["t_start_s"]
    i0 = int(np.searchsorted(ref["t"], window["t_start_s"]))
    raw = (log[-1] - log[i0]) / (runs[1]["N"] * span)
    om = next(r for r in rows if r["quantity"] == "omega_c")["rebound"]
    print(f"  REBOUND collisions_log_n (every resolved approaching overlap): {raw:.3g} 1/s, "
          f"{raw / om:.1f}x its impacts above the threshold")
    # Each quantity within the larger of 3 combined errors and the soft-vs-hard
    # allowance of ringplug.crosscheck.SYSTEMATIC (4% on a dispersion and t_v, 7% on
    # T_g, 15% on omega_c; measured differences and why: see SYSTEMATIC).
    bad = [(r["quantity"], r["ratio"], r["n_sigma"]) for r in rows if not r["within_allowance"]]
    assert not bad, bad


def test_non_gravitating_soft_spheres_match_stock_rebound_hard_spheres() -> None:
    compare_with_stock_rebound(box=60.0, orbits=12.0, seed=3)


@pytest.mark.slow
def test_non_gravitating_soft_spheres_match_stock_rebound_hard_spheres_large() -> None:
    compare_with_stock_rebound(box=120.0, orbits=24.0, seed=4)


# -- 1b. size distribution and Bridges restitution: soft vs stock REBOUND hard spheres ----
#
# The same non-gravitating tau = 0.25 ring with radii q = 3 between 0.5 and 2 m (both
# codes start from the same drawn radii and positions), with the constant eps_n = 0.1 and
# with the Bridges et al. (1984) law (REBOUND: a coefficient_of_restitution callback of
# the normal approach speed; ringplug: each contact's damping chosen at its onset).  The
# allowances are the identical-particle ones (ringplug.crosscheck.SYSTEMATIC), on the
# number- and the mass-weighted dispersions alike.  Each case runs with the scheme it was
# measured with (docs/particles.md, "Measured against stock REBOUND"): the Bridges ring
# with ghill's exact pair operator, its default (every quantity within 0.1-1.5 block
# errors of REBOUND, c_x 0.992 +- 0.011; the force scheme's ring was 3-4 % cooler, 3.4-4.9
# errors, its restitution deficit at 13 steps per contact), the eps = 0.1 ring with the
# force scheme (within 1.2-1.7 errors).  Only the long run is a test: the 60 m, 12-orbit
# version (N = 387) misses the allowances by 1-4 block errors in either direction (force
# scheme, eps 0.1: c_x_box 1.066, T_g_box 1.12; Bridges: c_x_box 0.947; exact scheme: 1.041
# and 1.046), the single-seed scatter between settings the identical-particle test above
# also notes; and nothing shorter is a test of the codes' agreement: a 40 m, 2-orbit
# version (N = 172, 4 s of CPU) gives c_x_box 1.06 against REBOUND with the Bridges law
# and 0.95 against REBOUND with a constant eps = 0.5 in place of the law: both pass.

SIZES = {"size_distribution": {"q": 3.0, "r_min": 0.5, "r_max": 2.0}}


@pytest.mark.slow
@pytest.mark.parametrize("eps_n, scheme", [(EPS_N, "force"), ("bridges", "exact")])
def test_size_distribution_matches_stock_rebound_large(eps_n, scheme) -> None:
    compare_with_stock_rebound(box=120.0, orbits=24.0, seed=4,
                               extra={**SIZES, "eps_n": eps_n, "contact_scheme": scheme})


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


# The steady state of the scaled Salo set-up (100 m x 100 m, N = 318, cut-off gravity,
# 12 orbits, averages over the second half), measured over seeds 2..9 (eight runs,
# re-measured by test_salo_small_reference_is_reproduced): the mean and the
# seed-to-seed standard deviation of one run's value.  One run's block-average error
# understates that scatter (c_z/c_x: 0.006 against 0.014; t_v: 0.05 against 0.11).
SALO_SMALL_SEEDS = tuple(range(2, 10))
SALO_SMALL_REFERENCE = {"c_x/OmegaR": (2.767, 0.041), "c_z/c_x": (0.4924, 0.014),
                        "t_v": (4.431, 0.11), "Q": (3.902, 0.057), "omega_c": (1.82e-4, 1.8e-5)}


def salo_values(run: dict[str, Any]) -> dict[str, float]:
    """The reference quantities of one Salo run (c_x in units of Omega R)."""
    return {"c_x/OmegaR": run["c_x"][0] / run["OmegaR"], "c_z/c_x": run["c_z/c_x"][0],
            "t_v": run["t_v"][0], "Q": run["Q"][0], "omega_c": run["omega_c"][0]}


def check_salo(runs: dict[str, dict[str, Any]],
               reference: dict[str, tuple[float, float]] | None = None) -> None:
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
    # (ii) self-gravitating encounters heat the ring.
    assert sg["t_v"][0] > ng["t_v"][0] + 3 * math.hypot(sg["t_v"][1], ng["t_v"][1])
    assert sg["c_x"][0] > ng["c_x"][0] + 3 * math.hypot(sg["c_x"][1], ng["c_x"][1])
    # Where it settles: the measured steady state of this set-up, within three
    # standard deviations of one run (and the reference's own error): a 30 % change
    # of any of them is 7 (omega_c: 3) standard deviations.
    if reference is not None:
        got = salo_values(sg)
        for q, (mean, sd) in reference.items():
            print(f"  {q:10s} {got[q]:.4g} against {mean:.4g} +- {sd:.2g} (seed scatter)")
            assert abs(got[q] - mean) <= 3.0 * math.hypot(sd, sd / math.sqrt(8)), (q, got[q])
    for q, (a, b) in sg["drift"].items():  # settled: 3rd and 4th quarters agree
        assert agree(a, b, 0.05), (q, a, b)


def test_salo_1995_self_gravitating_patch_settles_where_appendix_b_says(salo_small) -> None:
    check_salo(salo_small, SALO_SMALL_REFERENCE)


@pytest.mark.slow
def test_salo_small_reference_is_reproduced() -> None:
    # The eight runs behind SALO_SMALL_REFERENCE (about 35 s of CPU): their means
    # within three standard errors of the recorded ones, their scatter within a
    # factor 2 of the recorded (the spread of a standard deviation over 8 runs).
    values = [salo_values(salo_run(100.0, "cutoff", 12.0, seed=s)) for s in SALO_SMALL_SEEDS]
    for q, (mean, sd) in SALO_SMALL_REFERENCE.items():
        v = np.array([x[q] for x in values])
        print(f"{q}: mean {v.mean():.4g}, sd {v.std(ddof=1):.2g} over {len(v)} seeds")
        assert abs(v.mean() - mean) <= 3.0 * sd / math.sqrt(len(v)) + 5e-4 * abs(mean), q
        assert 0.5 * sd <= v.std(ddof=1) <= 2.0 * sd, q


@pytest.mark.slow
def test_salo_1995_self_gravitating_patch_full_box() -> None:
    # The paper's 1000 m box has N = 31,830 (about an hour here); 300 m, N = 2865.  Its
    # steady state was not measured over seeds (a finite-size change from the 100 m
    # box is expected): the paper's claims and the settling only.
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

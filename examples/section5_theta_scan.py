"""Section 5 of the paper: ring properties against the body's axis ratio θ (Figs. 5–11a).

T1 and T2 patches, non-gravitating (NG) and self-gravitating (SG, the paper's
pairwise cut-off gravity, 50 r_p, refreshed every 50 steps), τ0 = 0.05, at
θ ∈ {0.4, 0.5, 0.7, 1, 1.5, 2, 3, 5} around the Saturn-like body of fixed mass and
density (Table 2), ring at 100,000 km, ε = 0.1, dt = 2.5 s: 32 runs on Dask.

Default size: Table 2's boxes and particle numbers (N = 1432), but runs of
1.29e6 s (40 orbits of the spherical body) instead of 2.5e7 s (775 orbits).  That
is enough for T1 to settle and for the trends in θ, but not for the slow radial
spreading of T2 (its w_r is read long before the paper's): see docs/reproduction.md.
``--full`` runs the paper's 2.5e7 s (about 10 min per NG and 1 h per SG run here).

Writes into the output directory (default ``repro-section5``): fig5.png (t_v and
its c_z/ν model), fig6.png (p_z parts), fig7.png (T_g, ω_c), fig8.png (w_r and its
c_x/κ model), fig9.png (p_x parts), fig10.png (T1 vs T2), fig11a.png (Q),
section5.csv/.md (every number plotted) and claims.md/.csv (each claim of Sec. 5,
its measured value and whether it holds), plus the runs' HDF5 files.

Part of it: ``--only theta=0.5,5 --only box=T1`` runs those runs only (any grid key:
theta, box, gravity); ``--analyse-only`` runs nothing and makes the figures and
tables from the run files present (missing runs absent from the figures, NaN in
section5.csv/.md with their status, claims that need them "not evaluated: runs
missing").  With ``--only`` the figures and tables still show every run present.

Run:  python examples/section5_theta_scan.py [--full] [--out DIR] [--scheduler ADDR]
                                             [--only KEY=V1,V2 ...] [--analyse-only]
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import _repro as rp
import matplotlib.pyplot as plt
import numpy as np

from ringplug import Spheroid

MASS, DENSITY, R_GC = 5.68e26, 687.0, 1.0e8  # kg, kg/m^3, m (Table 2)
FULL_T_END = 2.5e7  # s (Table 2)
DEFAULT_T_END = 40 * rp.PERIOD_SPHERE  # s


def base_config(full: bool) -> dict:
    """The shared configuration (Table 2 with the default or the full run length)."""
    return {"tau0": 0.05, "eps_n": 0.1, "dt": 2.5, "gravity_every": 50, "seed": 1,
            "t_end": FULL_T_END if full else DEFAULT_T_END,
            "snapshot_every": 10 * rp.PERIOD_SPHERE}


def frequencies(thetas: list[float]) -> dict[str, np.ndarray]:
    """κ, ν (rad/s) at the ring for each θ."""
    f = [Spheroid(mass=MASS, density=DENSITY, theta=t).frequencies(R_GC) for t in thetas]
    return {"kappa": np.array([x.kappa for x in f]), "nu": np.array([x.nu for x in f])}


def normalised(y: np.ndarray) -> np.ndarray:
    """(y − min)/(max − min), as the paper's Figs. 5b and 8b."""
    return (y - np.nanmin(y)) / (np.nanmax(y) - np.nanmin(y))


def ratio_spread(a: np.ndarray, b: np.ndarray) -> float:
    """Coefficient of variation over θ of a/b: 0 when a ∝ b exactly."""
    r = a / b
    return float(np.nanstd(r) / np.nanmean(r))


def main(argv: list[str] | None = None) -> None:
    args = rp.parser(__doc__).parse_args(argv)
    out = args.out or "repro-section5"
    th = rp.THETAS
    rows = rp.run_grid("runs", rp.with_t_end(base_config(args.full), args),
                       {"theta": th, "box": ["T1", "T2"], "gravity": ["none", "cutoff"]},
                       out, args)
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        print(f"{len(failed)} runs not finished ({rp.status_text(failed)}); their points "
              "are missing")
    rp.add_spreading_rate(rows)
    fr = frequencies(th)

    def sel(box: str, grav: str) -> list[dict]:
        got = {r["theta"]: r for r in rp.pick(rows, box=box, gravity=grav)}
        return [got.get(t, {}) for t in th]

    runs = {(b, g): sel(b, g) for b in ("T1", "T2") for g in ("none", "cutoff")}
    lab = {"none": "NG", "cutoff": "SG"}

    def col(b: str, g: str, q: str) -> tuple[np.ndarray, np.ndarray]:
        return rp.column(runs[(b, g)], q)

    # -- Figure 5: t_v (T1) and the model t_v ∝ c_z/ν ------------------------------
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for g, mk in (("none", "-o"), ("cutoff", "--s")):
        rp.errorbar(a, th, runs[("T1", g)], "t_v", lab[g], mk)
        tv = col("T1", g, "t_v")[0]
        model = col("T1", g, "c_z")[0] / fr["nu"]
        b.plot(th, normalised(tv), mk, label=f"{lab[g]} t_v")
        b.plot(th, normalised(model), mk[:-1] + "x", label=f"{lab[g]} c_z/ν")
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_xlabel("θ")
        ax.legend(fontsize=8)
    a.set_ylabel("t_v (r_p)")
    b.set_ylabel("normalised")
    a.set_title("(a) T1 vertical thickness")
    b.set_title("(b) model t_v ∝ c_z/ν")
    rp.save(fig, os.path.join(out, "fig5.png"))

    # -- Figures 6 and 9: pressures ------------------------------------------------
    for figname, box, k in (("fig6.png", "T1", "z"), ("fig9.png", "T2", "x")):
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for ax, g in zip(axes, ("none", "cutoff"), strict=True):
            for q, mk in ((f"p_{k}_coll", "-o"), (f"p_{k}_str", ":s"), (f"p_{k}", "-x")):
                rp.errorbar(ax, th, runs[(box, g)], q, q, mk)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("θ")
            ax.set_ylabel(f"pressure at {k} = 0 (Pa)")
            ax.set_title(f"{box} {lab[g]}")
            ax.legend(fontsize=8)
        rp.save(fig, os.path.join(out, figname))

    # -- Figure 7: T_g and ω_c (T1) ------------------------------------------------
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, q, yl in zip(axes, ("T_g", "omega_c"), ("T_g (m²/s²)", "ω_c (1/s)"), strict=True):
        for g, mk in (("none", "-o"), ("cutoff", "--s")):
            rp.errorbar(ax, th, runs[("T1", g)], q, lab[g], mk)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("θ")
        ax.set_ylabel(yl)
        ax.legend(fontsize=8)
    rp.save(fig, os.path.join(out, "fig7.png"))

    # -- Figure 8: w_r (T2) and the model w_r ∝ c_x/κ --------------------------------
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for g, mk in (("none", "-o"), ("cutoff", "--s")):
        rp.errorbar(a, th, runs[("T2", g)], "w_r", lab[g], mk)
        wr = col("T2", g, "w_r")[0]
        model = col("T2", g, "c_x")[0] / fr["kappa"]
        b.plot(th, normalised(wr), mk, label=f"{lab[g]} w_r")
        b.plot(th, normalised(model), mk[:-1] + "x", label=f"{lab[g]} c_x/κ")
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_xlabel("θ")
        ax.legend(fontsize=8)
    a.set_ylabel("w_r (r_p)")
    b.set_ylabel("normalised")
    rp.save(fig, os.path.join(out, "fig8.png"))

    # -- Figure 10: T1 vs T2 --------------------------------------------------------
    fig, axes = plt.subplots(3, 2, figsize=(10, 9), sharex=True)
    for j, g in enumerate(("none", "cutoff")):
        for i, (q, yl) in enumerate((("t_v", "t_v (r_p)"), ("T_g", "T_g (m²/s²)"),
                                     ("omega_c", "ω_c (1/s)"))):
            for box, mk in (("T1", "-o"), ("T2", ":s")):
                rp.errorbar(axes[i, j], th, runs[(box, g)], q, box, mk)
            axes[i, j].set_xscale("log")
            axes[i, j].set_ylabel(yl)
            axes[i, j].legend(fontsize=8)
        axes[0, j].set_title(lab[g])
        axes[-1, j].set_xlabel("θ")
    rp.save(fig, os.path.join(out, "fig10.png"))

    # -- Figure 11a: Q (SG, τ0 = 0.05) -----------------------------------------------
    fig, ax = plt.subplots(figsize=(5, 4))
    for box, mk in (("T1", "-o"), ("T2", ":s")):
        rp.errorbar(ax, th, runs[(box, "cutoff")], "Q", box, mk)
    ax.set_xscale("log")
    ax.set_xlabel("θ")
    ax.set_ylabel("Toomre Q")
    ax.set_title("τ0 = 0.05, SG")
    ax.legend()
    rp.save(fig, os.path.join(out, "fig11a.png"))

    # -- the numbers ------------------------------------------------------------------
    qs = ["t_v", "T_g", "c_x", "c_z", "omega_c", "w_r", "s_wr", "Q", "p_z_str", "p_z_coll",
          "p_x_str", "p_x_coll"]
    header = (["box", "gravity", "theta", "status", "steady"]
              + [f"{q}{s}" for q in qs for s in ("", "_err")])
    table = []
    for (box, g), rs in runs.items():
        for t, r in zip(th, rs, strict=True):
            vals = []
            for q in qs:
                vals += [r.get(f"{q}_mean", math.nan), r.get(f"{q}_err", math.nan)]
            table.append([box, lab[g], t, rp.status_of(r), r.get("steady", "")] + vals)
    rp.write_table(os.path.join(out, "section5"), header, table)

    # -- the claims -------------------------------------------------------------------
    claims = []
    verdict = {True: "yes", False: "no", None: "cannot tell"}

    def claim(text: str, needs: list[tuple[str, str]],
              evaluate: Callable[[], tuple[str, bool | None]]) -> None:
        """Evaluate a claim that reads the (box, gravity) series ``needs``, if their runs
        all finished; otherwise say so."""
        missing = sum(r.get("status") != "ok" for b, g in needs for r in runs[(b, g)])
        if missing:
            claims.append([text, f"not evaluated: runs missing ({missing} of "
                           f"{len(needs) * len(th)} not finished)", "not evaluated"])
            return
        try:
            measured, holds = evaluate()
        except (ValueError, np.linalg.LinAlgError) as exc:  # e.g. a quantity NaN at every θ
            claims.append([text, f"not evaluated: {exc}", "not evaluated"])
            return
        claims.append([text, measured, verdict[holds]])

    thv = np.array(th)

    def fig5a_shape(g: str) -> tuple[str, bool]:
        tv, tve = col("T1", g, "t_v")
        i = int(np.nanargmin(tv))
        interior = 0 < i < len(th) - 1 and tv[0] - tv[i] > 2 * math.hypot(tve[0], tve[i]) \
            and tv[-1] - tv[i] > 2 * math.hypot(tve[-1], tve[i])
        return (f"t_v = {tv[0]:.2f} (θ=0.4), min {tv[i]:.2f} at θ={th[i]}, {tv[-1]:.2f} (θ=5)",
                bool(interior))

    for g in ("none", "cutoff"):
        claim(f"Fig 5a ({lab[g]}): t_v first falls with θ, has a minimum, then rises",
              [("T1", g)], lambda g=g: fig5a_shape(g))

    def fig5a_minimum() -> tuple[str, bool]:
        i_ng = int(np.nanargmin(col("T1", "none", "t_v")[0]))
        i_sg = int(np.nanargmin(col("T1", "cutoff", "t_v")[0]))
        return f"θ_min NG = {th[i_ng]}, SG = {th[i_sg]}", th[i_sg] < th[i_ng]

    t1_both = [("T1", "none"), ("T1", "cutoff")]
    claim("Fig 5a: the minimum of t_v is at a lower θ with self-gravity", t1_both,
          fig5a_minimum)

    def tv_diff() -> np.ndarray:
        return col("T1", "cutoff", "t_v")[0] - col("T1", "none", "t_v")[0]

    claim("Fig 5a: t_v(SG) > t_v(NG) at every θ", t1_both,
          lambda: (f"SG − NG = {np.round(tv_diff(), 2).tolist()}", bool(np.all(tv_diff() > 0))))
    claim("Fig 5a: the SG − NG difference grows towards prolate θ", t1_both,
          lambda: (f"slope of (SG − NG) vs ln θ = "
                   f"{np.polyfit(np.log(thv), tv_diff(), 1)[0]:.3g} r_p",
                   bool(np.polyfit(np.log(thv), tv_diff(), 1)[0] > 0)))

    def fig5b(g: str) -> tuple[str, bool]:
        cv = ratio_spread(col("T1", g, "t_v")[0], col("T1", g, "c_z")[0] / fr["nu"])
        rho = np.corrcoef(col("T1", g, "t_v")[0], col("T1", g, "c_z")[0] / fr["nu"])[0, 1]
        return (f"t_v ν/c_z varies by {100 * cv:.1f}% over θ; correlation {rho:.3f}",
                bool(cv < 0.1))

    for g in ("none", "cutoff"):
        claim(f"Fig 5b ({lab[g]}): t_v ∝ c_z/ν (eq. 10)", [("T1", g)], lambda g=g: fig5b(g))

    def fig6(g: str) -> tuple[str, bool]:
        s, c = col("T1", g, "p_z_str")[0], col("T1", g, "p_z_coll")[0]
        return (f"p_z,str > p_z,coll at {int(np.sum(s > c))} of {len(th)} θ; "
                f"coll/str = {np.round(c / s, 2).tolist()}", bool(np.sum(s > c) > len(th) / 2))

    for g in ("none", "cutoff"):
        claim(f"Fig 6 ({lab[g]}): the streaming part dominates p_z at most θ", [("T1", g)],
              lambda g=g: fig6(g))

    def fig7a(box: str, g: str) -> tuple[str, bool]:
        m, e = col(box, g, "T_g")
        arrow, el = rp.trend(th, m, e)
        lo = np.polyfit(np.log(thv[thv <= 1]), np.log(m[thv <= 1]), 1)[0]
        hi = np.polyfit(np.log(thv[thv >= 1]), np.log(m[thv >= 1]), 1)[0]
        return (f"trend {arrow}; d ln T_g/d ln θ = {lo:.2f} (θ≤1), {hi:.2f} (θ≥1)",
                arrow.startswith("↓") and lo < hi)

    for box in ("T1", "T2"):
        for g in ("none", "cutoff"):
            claim(f"Fig 7a/10 ({box} {lab[g]}): T_g falls monotonically with θ, more steeply "
                  "for θ < 1", [(box, g)], lambda box=box, g=g: fig7a(box, g))

    def omega_ratio() -> np.ndarray:
        return col("T1", "cutoff", "omega_c")[0] / col("T1", "none", "omega_c")[0]

    def fig7b_raised() -> tuple[str, bool]:
        dn = col("T1", "cutoff", "omega_c")[0] - col("T1", "none", "omega_c")[0]
        return f"ω_c(SG)/ω_c(NG) = {np.round(omega_ratio(), 2).tolist()}", bool(np.all(dn > 0))

    claim("Fig 7b: self-gravity raises ω_c at every θ", t1_both, fig7b_raised)
    claim("Fig 7b: the SG − NG difference in ω_c grows with θ", t1_both,
          lambda: (f"slope of ln(SG/NG) vs ln θ = "
                   f"{np.polyfit(np.log(thv), np.log(omega_ratio()), 1)[0]:.3g}",
                   bool(np.polyfit(np.log(thv), np.log(omega_ratio()), 1)[0] > 0)))

    def fig8a(g: str) -> tuple[str, bool]:
        m, e = col("T2", g, "w_r")
        arrow, el = rp.trend(th, m, e)
        return f"w_r = {np.round(m, 1).tolist()} r_p; trend {arrow}", arrow.startswith("↓")

    for g in ("none", "cutoff"):
        claim(f"Fig 8a ({lab[g]}): w_r falls with θ (T2)", [("T2", g)], lambda g=g: fig8a(g))

    t2_both = [("T2", "none"), ("T2", "cutoff")]

    def fig8a_sg() -> tuple[str, bool]:
        dw = col("T2", "cutoff", "w_r")[0] - col("T2", "none", "w_r")[0]
        return f"SG − NG = {np.round(dw, 1).tolist()} r_p", bool(np.all(dw > 0))

    claim("Fig 8a: w_r(SG) > w_r(NG)", t2_both, fig8a_sg)

    def fig8b(g: str) -> tuple[str, bool | None]:
        w = col("T2", g, "w_r")[0]
        model = col("T2", g, "c_x")[0] / fr["kappa"]
        spread = np.nanmax(w) / np.nanmin(w) - 1
        rho = np.corrcoef(w, model)[0, 1]
        return (f"correlation of w_r with c_x/κ {rho:.3f}; w_r varies by only "
                f"{100 * spread:.1f}% over θ", None if spread < 0.05 else bool(rho > 0.9))

    for g in ("none", "cutoff"):
        claim(f"Fig 8b ({lab[g]}): w_r ∝ c_x/κ (eq. 11)", [("T2", g)], lambda g=g: fig8b(g))

    def fig9_trends(g: str) -> tuple[str, str]:
        s, c = col("T2", g, "p_x_str")[0], col("T2", g, "p_x_coll")[0]
        ts_, _ = rp.trend(th, s, col("T2", g, "p_x_str")[1])
        tc_, _ = rp.trend(th, c, col("T2", g, "p_x_coll")[1])
        return ts_, tc_

    def fig9_dominates(g: str) -> tuple[str, bool]:
        s, c = col("T2", g, "p_x_str")[0], col("T2", g, "p_x_coll")[0]
        return (f"p_x,str > p_x,coll at {int(np.sum(s > c))} of {len(th)} θ",
                bool(np.sum(s > c) > len(th) / 2))

    for g in ("none", "cutoff"):
        claim(f"Fig 9 ({lab[g]}): streaming dominates p_x", [("T2", g)],
              lambda g=g: fig9_dominates(g))
        if g == "none":
            def fig9a() -> tuple[str, bool]:
                ts_, tc_ = fig9_trends("none")
                return f"trends str {ts_}, coll {tc_}", ts_.startswith("↓") and tc_.startswith("↓")

            claim("Fig 9a (NG): p_x,str and p_x,coll both fall with θ", [("T2", g)], fig9a)
        else:
            def fig9b() -> tuple[str, bool]:
                ts_, tc_ = fig9_trends("cutoff")
                return f"trends str {ts_}, coll {tc_}", ts_.startswith("↓") and tc_.startswith("↑")

            claim("Fig 9b (SG): p_x,coll rises and p_x,str falls with θ", [("T2", g)], fig9b)

    def t2_over_t1(g: str, q: str) -> np.ndarray:
        return col("T2", g, q)[0] / col("T1", g, q)[0]

    for q in ("t_v", "T_g", "omega_c"):
        claim(f"Fig 10 (NG): {q} nearly the same in T1 and T2",
              [("T1", "none"), ("T2", "none")],
              lambda q=q: (f"T2/T1 = {np.nanmin(t2_over_t1('none', q)):.2f} … "
                           f"{np.nanmax(t2_over_t1('none', q)):.2f}",
                           bool(np.all(np.abs(t2_over_t1("none", q) - 1) < 0.15))))
    sg_boxes = [("T1", "cutoff"), ("T2", "cutoff")]
    claim("Fig 10 (SG): t_v about the same in T1 and T2", sg_boxes,
          lambda: (f"T2/T1 = {np.nanmin(t2_over_t1('cutoff', 't_v')):.2f} … "
                   f"{np.nanmax(t2_over_t1('cutoff', 't_v')):.2f}",
                   bool(np.all(np.abs(t2_over_t1("cutoff", "t_v") - 1) < 0.15))))
    for q in ("T_g", "omega_c"):
        claim(f"Fig 10 (SG): {q} significantly lower in T2 than in T1", sg_boxes,
              lambda q=q: (f"T2/T1 = {np.round(t2_over_t1('cutoff', q), 2).tolist()}",
                           bool(np.all(t2_over_t1("cutoff", q) < 0.9))))

    def fig11a(box: str) -> tuple[str, bool]:
        m, e = col(box, "cutoff", "Q")
        arrow, _ = rp.trend(th, m, e)
        return (f"Q = {np.round(m, 2).tolist()}; trend {arrow}",
                arrow.startswith("↓") and bool(np.nanmin(m) > 2))

    for box in ("T1", "T2"):
        claim(f"Fig 11a ({box}): Q falls with θ; at τ0 = 0.05 too high for wakes",
              [(box, "cutoff")], lambda box=box: fig11a(box))
    rp.write_table(os.path.join(out, "claims"), ["claim", "measured", "holds"], claims)


if __name__ == "__main__":
    main()

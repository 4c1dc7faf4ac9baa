"""Section 6.2 and Appendix D of the paper: ring properties against κ*, Ω*, ν* (Fig. 17, D.21–D.23).

Self-gravitating T2 patches (the paper presents T2 only) whose Hill equations take
the scaled frequencies κ* = κ/κ0, Ω* = Ω/Ω0, ν* = ν/ν0 directly (eq. 13; the
reference frequencies are those of the spherical Saturn-like body at 100,000 km),
varying one at a time with the other two at 1.  No body needs to exist: such
frequency sets violate Laplace's equation (ringplug warns and runs them).  τ0 = 0.05,
ε = 0.1, cut-off gravity (50 r_p, every 50 steps; it handles any shear rate).

Values scanned: κ*, ν* ∈ {0.6, 0.8, 1, 1.2, 1.4}, Ω* ∈ {0.7, 0.85, 1, 1.2, 1.4} (Ω* ≤ 0.5
would stop the shear, Ψ = (κ² − 4Ω²)/2Ω ≥ 0): 13 distinct runs on Dask.

Default size: Table 2's T2 box and N = 1432, for 6.5e5 s (20 orbits of the spherical
body) instead of 2.5e7 s; ``--full`` runs 2.5e7 s.

Writes fig17.png (T_g, ω_c, t_v, w_r), figD21.png (pressures), figD22.png (n_s, Q),
figD23.png (|ξ|, s_wr), scan.csv/.md (every number) and tableD4.md/.csv (the Table
D.4 trends measured as arrows next to the paper's) into the output directory
(default ``repro-section6``).

Part of it: ``--only 'scaled_frequencies=[1,1,1],[0.6,1,1]'`` runs those points only
(the grid key is the list [κ*, Ω*, ν*]; the figures and tables still show every run
present, a missing one NaN in scan.csv/.md with its status); ``--analyse-only`` runs
nothing and makes the
figures and tables from the run files present (a scan with a run missing gets no
Table D.4 arrow: "not evaluated: runs missing").

Run:  python examples/section6_frequency_scan.py [--full] [--out DIR] [--scheduler ADDR]
                                                 [--only KEY=V1,V2 ...] [--analyse-only]
"""

from __future__ import annotations

import math
import os

import _repro as rp
import matplotlib.pyplot as plt

from ringplug import Spheroid

SCANS = {"kappa*": [0.6, 0.8, 1.0, 1.2, 1.4], "Omega*": [0.7, 0.85, 1.0, 1.2, 1.4],
         "nu*": [0.6, 0.8, 1.0, 1.2, 1.4]}
#: The paper's Table D.4 (κ*, Ω*, ν*); 'l' non-monotonic, '∼' no change.
PAPER_D4 = {
    "p_z": ("↑", "l", "↑↑"), "p_z_str": ("∼", "↑", "↑"), "p_z_coll": ("↑↑", "↓↓↓", "↑"),
    "p_x": ("↓", "↑", "↑"), "p_x_str": ("↓", "↑", "↑"), "p_x_coll": ("↑", "↓↓", "↑"),
    "T_g": ("↓↓", "↑↑", "↓"), "omega_c": ("↑↑", "↓↓↓", "↑"), "n_s": ("↑", "↓", "↑"),
    "t_v": ("↓", "↑", "↓"), "w_r": ("↓↓", "l", "↑"), "s_wr": ("↓↓", "l", "↑"),
    "Q": ("↓↓", "↑↑", "↑"), "|xi|": ("↓", "↑↑", "∼"), "c_x": ("↓↓", "↑↑", "↓"),
    "c_y": ("↓", "↓↓", "↓"), "c_z": ("↓", "↑", "∼"),
}


def scaled(scan: str, v: float) -> list[float]:
    """[κ*, Ω*, ν*] with ``scan`` set to ``v`` and the others 1."""
    out = [1.0, 1.0, 1.0]
    out[list(SCANS).index(scan)] = v
    return out


def main(argv: list[str] | None = None) -> None:
    args = rp.parser(__doc__).parse_args(argv)
    out = args.out or "repro-section6"
    points = []
    for s, vals in SCANS.items():
        points += [scaled(s, v) for v in vals if scaled(s, v) not in points]
    base = {"box": "T2", "tau0": 0.05, "eps_n": 0.1, "dt": 2.5, "gravity": "cutoff",
            "gravity_every": 50, "seed": 1,
            "t_end": 2.5e7 if args.full else 20 * rp.PERIOD_SPHERE}
    rows = rp.run_grid("runs", rp.with_t_end(base, args), {"scaled_frequencies": points},
                       out, args)
    rp.add_spreading_rate(rows)
    ref = Spheroid(mass=5.68e26, density=687.0, theta=1.0).frequencies(1.0e8)
    for r in rows:
        k, o, n = r["scaled_frequencies"]
        xi = (k * ref.kappa) ** 2 - 3.0 * (o * ref.Omega) ** 2  # s^-2, eq. 12
        r["|xi|_mean"], r["|xi|_err"] = abs(xi), 0.0
        r["xi_mean"], r["xi_err"] = xi, 0.0
    series = {}
    for s, vals in SCANS.items():
        got = {tuple(r["scaled_frequencies"]): r for r in rows}
        series[s] = [got.get(tuple(scaled(s, v)), {}) for v in vals]
    style = {"kappa*": ("--*", "κ*"), "Omega*": (":o", "Ω*"), "nu*": ("-.s", "ν*")}

    def panel(ax: plt.Axes, q: str, yl: str, log: bool = True) -> None:
        for s, vals in SCANS.items():
            rp.errorbar(ax, vals, series[s], q, style[s][1], style[s][0])
        ax.set_xscale("log")
        if log:
            ax.set_yscale("log")
        ax.set_xlabel("scaled frequency")
        ax.set_ylabel(yl)
        ax.legend(fontsize=8)

    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for ax, (q, yl) in zip(axes.flat, (("T_g", "(a) T_g (m²/s²)"), ("omega_c", "(b) ω_c (1/s)"),
                                        ("t_v", "(c) t_v (r_p)"), ("w_r", "(d) w_r (r_p)")),
                           strict=True):
        panel(ax, q, yl)
    rp.save(fig, os.path.join(out, "fig17.png"))
    fig, axes = plt.subplots(3, 2, figsize=(10, 10))
    for j, k in enumerate(("z", "x")):
        for i, q in enumerate((f"p_{k}", f"p_{k}_str", f"p_{k}_coll")):
            panel(axes[i, j], q, f"{q} (Pa)")
    rp.save(fig, os.path.join(out, "figD21.png"))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    panel(axes[0], "n_s", "(a) n_s (1/m³)")
    panel(axes[1], "Q", "(b) Toomre Q")
    rp.save(fig, os.path.join(out, "figD22.png"))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    panel(axes[0], "|xi|", "(a) |ξ| (1/s²)")
    panel(axes[1], "s_wr", "(b) s_wr (r_p/s)", log=False)
    rp.save(fig, os.path.join(out, "figD23.png"))

    qs = ["T_g", "c_x", "c_y", "c_z", "omega_c", "n_s", "t_v", "w_r", "s_wr", "Q", "p_z",
          "p_z_str", "p_z_coll", "p_x", "p_x_str", "p_x_coll", "xi"]
    header = (["kappa*", "Omega*", "nu*", "status", "steady"]
              + [f"{q}{e}" for q in qs for e in ("", "_err")])
    table = []
    for r in rows:
        vals = []
        for q in qs:
            vals += [r.get(f"{q}_mean", math.nan), r.get(f"{q}_err", math.nan)]
        table.append(list(r["scaled_frequencies"]) + [rp.status_of(r), r.get("steady", "")]
                     + vals)
    rp.write_table(os.path.join(out, "scan"), header, table)

    d4 = []
    agree = total = 0
    for q, paper in PAPER_D4.items():
        row = [q]
        for s, p in zip(SCANS, paper, strict=True):
            missing = sum(r.get("status") != "ok" for r in series[s])
            if missing:  # a trend over part of the scan is not the paper's trend
                row += [p, f"not evaluated: runs missing ({missing} of {len(SCANS[s])})",
                        "not evaluated"]
                continue
            m, e = rp.column(series[s], q)
            arrow, el = rp.trend(SCANS[s], m, e)
            same = arrow[:1] == p[:1]
            agree += same
            total += 1
            row += [p, f"{arrow} ({el:+.2f})", "yes" if same else "no"]
        d4.append(row)
    header = ["property"] + [f"{s} {c}" for s in ("κ*", "Ω*", "ν*")
                             for c in ("paper", "measured (elasticity)", "same sign")]
    rp.write_table(os.path.join(out, "tableD4"), header, d4)
    skipped = len(PAPER_D4) * len(SCANS) - total
    print(f"Table D.4: {agree} of {total} trend directions agree with the paper"
          + (f" ({skipped} not evaluated: runs missing)" if skipped else ""))


if __name__ == "__main__":
    main()

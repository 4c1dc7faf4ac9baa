"""Section 5.3 of the paper: Toomre Q against θ at τ0 = 0.5 and self-gravity wakes (Figs. 11b, 12).

Self-gravitating (cut-off gravity, 50 r_p) T1 and T2 patches at τ0 = 0.5 around the
Saturn-like body of Table 2, θ ∈ {0.4, …, 5}, ε = 0.1, dt = 2.5 s: 16 runs on Dask.
The paper's claims: Q falls as θ grows, low enough at τ0 = 0.5 for wakes, and the
wakes are stronger around prolate bodies (Fig. 12: T2 snapshots at θ = 0.5 and 5).

Default size: a T1 box of 100 × 100 r_p and a T2 box of 1000 × 100 r_p with a
100 r_p strip (N = 1592 each; the cut-off needs a box of at least 100 r_p), for
3.2e5 s (10 orbits of the spherical body).  The critical Toomre wavelength at τ = 0.5
is λ_cr = 4π²Gσ/κ² ≈ 42 m here, so the default box holds two to three wakes.
``--full``: Table 2's boxes (N = 14324) for 2.5e6 s.

Wake strength is measured as the clumping var(n)/mean(n) − 1 of the counts in
5 m × 5 m cells (0 for a uniform random layer), averaged over the snapshots of the
second half of each run, with `ringplug.diagnostics.block_average`'s error (the
snapshots are correlated; ``clumping_err_converged`` in wakes.csv says where the error
is only a lower bound).  Writes fig11b.png, fig12.png, wakes.csv/.md and claims.md/.csv
into the output directory (default ``repro-wakes``).

Part of it: ``--only box=T2 --only theta=0.5,5`` runs Fig. 12's pair only (box is a
key of the two sweeps' bases: the T1 sweep is not run); the figures and tables still
show every run whose file is present.  ``--analyse-only`` runs nothing and makes the
figures and tables from the run files present.  A missing run is NaN in wakes.csv/.md
(its ``status`` column: ok, incomplete, failed or not run), absent from Fig. 11b (the
panels count the missing ones) and a note in its Fig. 12 panel.

Run:  python examples/section5_wakes.py [--full] [--out DIR] [--scheduler ADDR]
                                        [--only KEY=V1,V2 ...] [--analyse-only]
"""

from __future__ import annotations

import math
import os

import _repro as rp
import matplotlib.pyplot as plt
import numpy as np

from ringplug import io
from ringplug.diagnostics import block_average

CELL = 5.0  # m, clumping cells: about λ_cr/8


def wake_strength(file: str, lx: float, ly: float) -> tuple[float, float, bool]:
    """Mean and standard error of the clumping over the second half's snapshots.

    The error is `ringplug.diagnostics.block_average`'s: snapshots half an orbit apart
    are correlated (a wake lives about an orbit; a spreading T2 ring's clumping drifts),
    so the naive error of independent samples would be too small.  The third value says
    whether the blocking converged; when it did not (a series too short for its
    correlation time) the error is a lower bound.  Fewer than 4 snapshots: the naive
    error, not converged.
    """
    rec = io.read_run(file)
    s = rec.snapshots
    t = np.asarray(s["t"])
    idx = [i for i in range(len(t)) if t[i] >= 0.5 * t[-1]]
    vals = np.array([rp.clumping(s["x"][i], s["y"][i], lx, ly, CELL) for i in idx])
    if len(vals) >= 4:
        b = block_average(vals)
        return b.mean, b.error, b.converged
    err = vals.std(ddof=1) / math.sqrt(len(vals)) if len(vals) > 1 else math.nan
    return float(vals.mean()), float(err), False


def main(argv: list[str] | None = None) -> None:
    args = rp.parser(__doc__).parse_args(argv)
    out = args.out or "repro-wakes"
    th = rp.THETAS
    side = 300.0 if args.full else 100.0
    t_end = 2.5e6 if args.full else 10 * rp.PERIOD_SPHERE
    base = {"tau0": 0.5, "eps_n": 0.1, "dt": 2.5, "gravity": "cutoff", "gravity_every": 50,
            "t_end": t_end, "seed": 1, "snapshot_every": rp.PERIOD_SPHERE / 2}
    boxes = {"T1": {"box": "T1", "box_x": side, "box_y": side},
             "T2": {"box": "T2", "box_x": 10 * side, "box_y": side, "strip": side}}
    runs = {}
    grids = {b: (rp.with_t_end({**base, **geo}, args), {"theta": th}) for b, geo in boxes.items()}
    by_box = rp.run_grids(grids, out, args)
    for b, geo in boxes.items():
        got = {r["theta"]: r for r in by_box[b]}
        runs[b] = [got.get(t, {}) for t in th]
        for r in runs[b]:
            if r.get("status") == "ok":
                r["clump_mean"], r["clump_err"], r["clump_converged"] = wake_strength(
                    r["file"], geo["box_x"], side)

    # -- Figure 11b: Q ------------------------------------------------------------------
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    missing = {box: sum(r.get("status") != "ok" for r in runs[box]) for box in runs}
    for box, mk in (("T1", "-o"), ("T2", ":s")):
        if missing[box] == len(th):  # no data: no legend entry
            continue
        rp.errorbar(a, th, runs[box], "Q", box, mk)
        rp.errorbar(b, th, runs[box], "clump", box, mk)
    note = "; ".join(f"{box}: {n} of {len(th)} runs missing" for box, n in missing.items()
                     if n)
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_xlabel("θ")
        if ax.get_lines():
            ax.legend()
        if note:
            ax.text(0.02, 0.02, note, transform=ax.transAxes, fontsize=8, color="0.3")
    a.set_ylabel("Toomre Q")
    a.set_title("τ0 = 0.5, SG")
    b.set_ylabel("clumping var(n)/⟨n⟩ − 1")
    b.set_title("wake strength (5 m cells)")
    rp.save(fig, os.path.join(out, "fig11b.png"))

    # -- Figure 12: T2 snapshots at θ = 0.5 and 5 ------------------------------------------
    fig, axes = plt.subplots(2, 1, figsize=(12, 4.5))
    for ax, t in zip(axes, (0.5, 5.0), strict=True):
        r = runs["T2"][th.index(t)]
        if r.get("status") == "ok":
            rp.snapshot_panel(ax, None, r["file"], f"T2, θ = {t}, final (Q = {r['Q_mean']:.2f}, "
                              f"clumping {r['clump_mean']:.2f})")
        else:
            ax.text(0.5, 0.5, f"T2, θ = {t:g}: {rp.status_of(r)}", transform=ax.transAxes,
                    ha="center", va="center", fontsize=11)
            ax.set_xticks([])
            ax.set_yticks([])
    axes[-1].set_xlabel("x (r_p)")
    rp.save(fig, os.path.join(out, "fig12.png"))

    # -- numbers and claims ---------------------------------------------------------------
    header = ["box", "theta", "status", "Q", "Q_err", "clumping", "clumping_err",
              "clumping_err_converged", "T_g", "t_v", "w_r", "omega_c"]
    table = [[box, t, rp.status_of(r), r.get("Q_mean", math.nan), r.get("Q_err", math.nan),
              r.get("clump_mean", math.nan), r.get("clump_err", math.nan),
              r.get("clump_converged", ""),
              r.get("T_g_mean", math.nan), r.get("t_v_mean", math.nan),
              r.get("w_r_mean", math.nan), r.get("omega_c_mean", math.nan)]
             for box in runs for t, r in zip(th, runs[box], strict=True)]
    rp.write_table(os.path.join(out, "wakes"), header, table)
    claims = []

    def not_evaluated(text: str, rs: list[dict]) -> bool:
        """Record ``text`` as not evaluated if a run of ``rs`` did not finish."""
        missing = sum(r.get("status") != "ok" for r in rs)
        if missing:
            claims.append([text, f"not evaluated: runs missing ({missing} of {len(rs)} not "
                           "finished)", "not evaluated"])
        return bool(missing)

    for box in runs:
        q, qe = rp.column(runs[box], "Q")
        c, ce = rp.column(runs[box], "clump")
        text = f"Fig 11b ({box}): Q falls with θ at τ0 = 0.5"
        if not not_evaluated(text, runs[box]):
            arrow, el = rp.trend(th, q, qe)
            claims.append([text, f"Q = {np.round(q, 2).tolist()}; trend {arrow}",
                           "yes" if arrow.startswith("↓") else "no"])
        text = f"Sec 5.3 ({box}): wakes at τ0 = 0.5 (clumping > 0, Q ≲ 2)"
        if not not_evaluated(text, runs[box]):
            claims.append([text, f"clumping {np.nanmin(c):.2f} … {np.nanmax(c):.2f}, "
                           f"Q ≤ {np.nanmax(q):.2f}",
                           "yes" if np.all(c > 3 * ce) and np.nanmax(q) < 2.5 else "no"])
        i, j = th.index(0.5), th.index(5.0)
        text = f"Fig 12 ({box}): wakes stronger at θ = 5 than at θ = 0.5"
        if not not_evaluated(text, [runs[box][i], runs[box][j]]):  # the pair alone
            stronger = c[j] - c[i] > 2 * math.hypot(ce[i], ce[j])
            claims.append([text, f"clumping {c[i]:.2f} ± {ce[i]:.2f} (θ=0.5), {c[j]:.2f} ± "
                           f"{ce[j]:.2f} (θ=5)", "yes" if stronger else "no"])
    rp.write_table(os.path.join(out, "claims"), ["claim", "measured", "holds"], claims)


if __name__ == "__main__":
    main()

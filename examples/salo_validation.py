"""Appendix B of the paper: validation against Salo (1995), Figures B.19 and B.20.

B.19: τ = 0.1, identical 1 m particles of 900 kg/m³, ε = 0.1, 100,000 km from a
spherical Saturn-sized body, self-gravitating (the paper's cut-off gravity): time
series of c_x, c_z/c_x, t_v and Q.  The paper's box is 1000 m × 1000 m with 31,830
particles; by default this script runs a 200 m × 200 m patch (N = 1273) for 20
orbits, plus the same patch without self-gravity for comparison (Salo, and the
paper's Sec. 5.1 footnote, find self-gravitating rings thicker).

B.20: Salo's Fig. 3 set-up, 1000 particles in a 65 m × 65 m box (τ = 0.74), ε = 0.5,
non-gravitating and self-gravitating (REBOUND's tree with shear ghost boxes: the
box is too small for a 50 m cut-off), initial and final snapshots face-on and
side-on; the self-gravitating run shows transient wakes at Q of order 1 (the paper:
Q ~ 0.8).  This part runs at the paper's size by default (10 orbits).

``--full``: the 1000 m box (N = 31,830) for 20 orbits, B.20 for 20 orbits.

Writes figB19.png, figB20.png, salo.csv/.md (the averaged values of the last half
of each run, with 1-sigma errors) into the output directory (default ``repro-salo``).

Part of it: ``--only gravity=none`` (the grid key of both sweeps) runs those runs
only (the figures and table still show every run present); ``--analyse-only`` runs
nothing and makes the figures and table from the run files present (a run not
finished is a row saying so).

Run:  python examples/salo_validation.py [--full] [--out DIR] [--scheduler ADDR]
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

SALO = {"tau0": 0.1, "radius": 1.0, "particle_density": 900.0, "eps_n": 0.1, "theta": 1.0,
        "r_gc": 1.0e8, "dt": 2.5, "seed": 1}


def averages(file: str) -> dict[str, tuple[float, float]]:
    """Means and errors of the last half of a run (c_x, c_z/c_x, t_v, Q, ω_c, T_g)."""
    ts = io.read_run(file).timeseries
    t = np.asarray(ts["t"])
    sel = t >= 0.5 * t[-1]
    out = {}
    series = {q: np.asarray(ts[q]) for q in ("c_x", "t_v", "Q", "omega_c", "T_g", "c_z")}
    series["c_z/c_x"] = series["c_z"] / series["c_x"]
    for q, y in series.items():
        y = y[sel]
        y = y[np.isfinite(y)]
        if len(y) < 4:  # a run too short to average (e.g. --t-end for a smoke test)
            out[q] = (math.nan, math.nan)
            continue
        b = block_average(y)
        out[q] = (float(b.mean), float(b.error))
    return out


def main(argv: list[str] | None = None) -> None:
    args = rp.parser(__doc__).parse_args(argv)
    out = args.out or "repro-salo"
    L = 1000.0 if args.full else 200.0
    orbits = 20.0
    b20_base = {**SALO, "N": 1000, "box_x": 65.0, "box_y": 65.0, "eps_n": 0.5,
                "gravity_cutoff": 30.0, "ghost_boxes": 2,
                "t_end": (20.0 if args.full else 10.0) * rp.PERIOD_SPHERE,
                "snapshot_every": rp.PERIOD_SPHERE}
    grids = rp.run_grids({
        "B19": (rp.with_t_end({**SALO, "box_x": L, "box_y": L,
                               "t_end": orbits * rp.PERIOD_SPHERE}, args),
                {"gravity": ["none", "cutoff"]}),
        "B20": (rp.with_t_end(b20_base, args), {"gravity": ["none", "tree"]})}, out, args)
    b19, b20 = grids["B19"], grids["B20"]

    # -- Figure B.19 -------------------------------------------------------------------
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    ylabels = ("(a) c_x (mm/s)", "(b) c_z/c_x", "(c) t_v (r_p)", "(d) Toomre Q")
    for g, style, label in (("cutoff", "-", "SG"), ("none", "--", "NG")):
        rows = rp.pick(b19, gravity=g)
        if not rows or rows[0]["status"] != "ok":
            continue
        ts = io.read_run(rows[0]["file"]).timeseries
        orb = np.asarray(ts["t"]) / rp.PERIOD_SPHERE
        panels = (ts["c_x"] * 1e3, ts["c_z"] / ts["c_x"], ts["t_v"], ts["Q"])
        for ax, y in zip(axes.flat, panels, strict=True):
            ax.plot(orb, y, style, lw=1, label=label)
    for ax, yl in zip(axes.flat, ylabels, strict=True):
        ax.set_ylabel(yl)  # also on the panels of runs missing
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        else:  # neither run finished: say so rather than draw empty axes
            ax.text(0.5, 0.5, "; ".join(f"{r['gravity']}: {rp.status_of(r)}" for r in b19),
                    transform=ax.transAxes, ha="center", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t (orbits)")
    fig.suptitle(f"Salo (1995) set-up, τ = 0.1, {L:g} m box")
    rp.save(fig, os.path.join(out, "figB19.png"))

    # -- Figure B.20 -------------------------------------------------------------------
    fig, axes = plt.subplots(2, 4, figsize=(14, 6), height_ratios=[3, 1])
    clump = {}
    for j, (g, label) in enumerate((("none", "NG"), ("tree", "SG"))):
        rows = rp.pick(b20, gravity=g)
        if not rows or rows[0]["status"] != "ok":
            continue
        for k, (idx, when) in enumerate(((0, "initial"), (-1, "final"))):
            s = rp.snapshot_panel(axes[0, 2 * j + k], axes[1, 2 * j + k], rows[0]["file"],
                                  f"{label} {when}", index=idx)
            clump[(g, when)] = rp.clumping(s["x"], s["y"], 65.0, 65.0, 5.0)
    rp.save(fig, os.path.join(out, "figB20.png"))

    # -- the numbers -------------------------------------------------------------------
    header = ["case", "gravity", "status", "N", "c_x (m/s)", "c_x err", "c_z/c_x", "c_z/c_x err",
              "t_v (r_p)", "t_v err", "Q", "Q err", "omega_c (1/s)", "omega_c err",
              "clumping final"]
    table = []
    for case, rows in (("B.19", b19), ("B.20", b20)):
        for r in rows:
            if r["status"] != "ok":  # failed, incomplete or not run: the status says which
                why = rp.status_of(r) + (f": {r['error']}" if r.get("error") else "")
                table.append([case, r["gravity"], why] + [math.nan] * 12)
                continue
            a = averages(r["file"])
            n = len(io.read_run(r["file"]).snapshots["x"][0])
            vals = []
            for q in ("c_x", "c_z/c_x", "t_v", "Q", "omega_c"):
                vals += list(a[q])
            c = clump.get((r["gravity"], "final"), math.nan) if case == "B.20" else math.nan
            table.append([case, r["gravity"], rp.status_of(r), n] + vals + [c])
    rp.write_table(os.path.join(out, "salo"), header, table)


if __name__ == "__main__":
    main()

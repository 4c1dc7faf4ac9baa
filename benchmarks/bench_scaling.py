"""Cost per particle-step against N, and a T2 box against a T1 box at the same N.

Scaling: square shear boxes at the T1 optical depth tau0 = 0.05, side
L = sqrt(N pi R^2 / tau0) (300 m for N = 1432), N from 1e3 to 1e6, `ringplug.Patch`
(ghill, contacts, streaming sums, dt = 2.5 s) without gravity, with the paper's
cut-off gravity (50 rp) and with REBOUND's tree (2 x 2 ghost boxes, opening
angle 0.5 rad), both refreshed every 50 steps.  The cost per particle-step
should stay flat without gravity (the neighbour grid is O(N)); the log-log slope
of cost against N is fitted for each.

T2 against T1: the same N (1432 and 14324) in the T1 box (300 x 300 rp, filled)
and in the T2 box (3000 x 300 rp, particles in the central 300 rp strip): the
empty 90 % of the T2 box must cost nothing.

Each case is warmed up, then timed (best of --repeats, CPU time of this process;
wall time too).  Results: section "Scaling with N, and T2 against T1" of
benchmarks/BENCHMARKS.md and benchmarks/scaling.png.

    python benchmarks/bench_scaling.py [--quick] [--sizes ...]
    python benchmarks/bench_scaling.py --fold 6 [--sizes ...]   # passes folded into ghill vs not
    python benchmarks/bench_scaling.py --fold 6 --fold-what rejection   # only the rejection test
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _report import HERE, Timer, machine, write_section  # noqa: E402

import ringplug  # noqa: E402

TAU0 = 0.05
GRAVITIES = ("none", "cutoff", "tree")
WORK = 2.0e7   # particle-steps per timed repeat (about a CPU second without gravity)


def make(n: int, gravity: str, box: str = "square", seed: int = 1) -> ringplug.Patch:
    kw = {"gravity": gravity, "dt": 2.5, "seed": seed}
    if gravity != "none":
        kw.update(gravity_every=50, ghost_boxes=2, opening_angle=0.5)
    if box == "square":
        side = math.sqrt(n * math.pi / TAU0)
        return ringplug.Patch(box="T1", N=n, box_x=side, box_y=side, **kw)
    return ringplug.Patch(box=box, N=n, **kw)


def cost(p: ringplug.Patch, warmup: int, repeats: int, gravity: str) -> dict:
    """Best CPU and wall seconds per particle-step."""
    n = p.sim.N
    k = 50 if gravity != "none" else 1
    steps = max(k, int(WORK / n) // k * k)
    p.steps(max(k, warmup // k * k))
    best_c = best_w = math.inf
    for _ in range(repeats):
        with Timer() as t:
            p.steps(steps)   # with the cache-order re-sort of N >= 1e4
        best_c = min(best_c, t.cpu / (n * steps))
        best_w = min(best_w, t.wall / (n * steps))
    return {"N": n, "cpu": best_c, "wall": best_w, "steps": steps,
            "builds": p.contacts.builds / max(1, p.contacts.evaluations)}


def _set_fold(p: ringplug.Patch, what: str, on: bool) -> None:
    if what == "rejection":   # only the rejection test in the folded copy loop, at any N
        p.contacts.fold_rejection_from = 0 if on else 2**62
    else:
        p.streaming.fold = p.contacts.fold = on


def fold_compare(n: int, gravity: str, warmup: int, pairs: int, what: str = "all") -> dict:
    """CPU ns per particle-step with the passes folded into ghill's loops (the streaming
    sums' and, without gravity, the exact operator's copy loop: `Streaming.fold`,
    `Contacts.fold`; what = "rejection": only the operator's rejection test in that
    loop, `Contacts.fold_rejection_from`) and done by the operators (the code before
    the folding), in alternating bursts on one patch."""
    p = make(n, gravity)
    k = 50 if gravity != "none" else 1
    steps = max(k, int(WORK / 4 / n) // k * k)
    p.steps(max(k, warmup // k * k))
    cost_of: dict[bool, list[float]] = {True: [], False: []}
    for i in range(pairs):
        for fold in ((True, False) if i % 2 else (False, True)):
            _set_fold(p, what, fold)
            with Timer() as t:
                p.steps(steps)
            cost_of[fold].append(t.cpu / (n * steps))
    _set_fold(p, what, True)
    a, b = np.array(cost_of[True]), np.array(cost_of[False])
    return {"N": n, "fold": float(np.median(a)), "operators": float(np.median(b)),
            "ratio": float(np.median(a / b)), "q1": float(np.quantile(a / b, 0.25)),
            "q3": float(np.quantile(a / b, 0.75)), "steps": steps}


def main_fold(sizes: list[int], warmup: int, pairs: int, what: str = "all") -> None:
    print("| gravity | N | folded (ns/particle-step) | operators | folded / operators "
          "(median of pairs, quartiles) |\n|---|---|---|---|---|")
    for gravity in ("none", "cutoff"):
        for n in sizes:
            r = fold_compare(n, gravity, warmup, pairs, what)
            print(f"| {gravity} | {n} | {r['fold'] * 1e9:.1f} | {r['operators'] * 1e9:.1f} | "
                  f"{r['ratio']:.3f} ({r['q1']:.3f}-{r['q3']:.3f}) |", flush=True)


def slope(rows: list[dict]) -> float:
    x = np.log([r["N"] for r in rows])
    y = np.log([r["cpu"] for r in rows])
    return float(np.polyfit(x, y, 1)[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N up to 3e4, one repeat")
    ap.add_argument("--sizes", type=int, nargs="+", default=None)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--no-write", action="store_true", help="print, do not touch BENCHMARKS.md")
    ap.add_argument("--fold", type=int, metavar="PAIRS", default=0,
                    help="only compare the passes folded into ghill's loops with the "
                         "operators' own passes, PAIRS alternating bursts per size (prints)")
    ap.add_argument("--no-t2", action="store_true",
                    help="only the scaling with N (no T2 against T1; with --no-write: a "
                         "shorter run for a quiet window)")
    ap.add_argument("--fold-what", choices=["all", "rejection"], default="all",
                    help="with --fold: every folded pass (all) or only the exact operator's "
                         "rejection test in the folded copy loop, at any N (rejection)")
    ap.add_argument("--gravity", nargs="+", choices=GRAVITIES, default=list(GRAVITIES),
                    help="the gravities of the scaling (default all; fewer need --no-write)")
    args = ap.parse_args()
    if set(args.gravity) != set(GRAVITIES) and not args.no_write:
        ap.error("--gravity with fewer than all three needs --no-write")
    if args.no_t2 and not args.no_write:
        ap.error("--no-t2 needs --no-write (the section holds both tables)")
    if args.fold:
        main_fold(args.sizes or [1000, 10000, 100000, 1000000], args.warmup, args.fold,
                  args.fold_what)
        return
    sizes = args.sizes or ([1000, 3000, 10000, 30000] if args.quick
                           else [1000, 3000, 10000, 30000, 100000, 300000, 1000000])
    repeats = args.repeats or (1 if args.quick else 2)
    where = machine()
    scaling: dict[str, list[dict]] = {}
    for gravity in args.gravity:
        rows = []
        for n in sizes:
            r = cost(make(n, gravity), args.warmup, repeats, gravity)
            rows.append(r)
            print(f"scaling gravity={gravity:6s} N={n:6d}: {r['cpu'] * 1e9:7.1f} ns CPU "
                  f"({r['wall'] * 1e9:7.1f} wall) per particle-step, list builds/step "
                  f"{r['builds']:.3f}", flush=True)
        scaling[gravity] = rows
    t2 = []
    for gravity in () if args.no_t2 else args.gravity:
        for n in (1432, 14324):
            r1 = cost(make(n, gravity, "T1"), args.warmup, repeats, gravity)
            r2 = cost(make(n, gravity, "T2"), args.warmup, repeats, gravity)
            t2.append({"gravity": gravity, "N": n, "T1": r1, "T2": r2})
            print(f"T2/T1 gravity={gravity:6s} N={n:6d}: T1 {r1['cpu'] * 1e9:.1f} ns, T2 "
                  f"{r2['cpu'] * 1e9:.1f} ns per particle-step (CPU): ratio "
                  f"{r2['cpu'] / r1['cpu']:.2f}", flush=True)
    lines = [
        "`Patch` (ghill, contacts eps_n = 0.1, t_contact = 32.3 s, streaming sums), dt = 2.5 s, "
        f"spherical Saturn at 100,000 km; scaling in square shear boxes at tau0 = {TAU0} (side "
        "sqrt(N pi R^2 / tau0)); gravity refreshed every 50 steps (cut-off 50 rp; REBOUND tree "
        f"with 2 x 2 ghost boxes, opening angle 0.5 rad). {args.warmup} warm-up steps, best of "
        f"{repeats} repeats of ~{WORK:.0e} particle-steps; CPU time of this process (wall in "
        f"brackets). {where}.", "",
        "| N | box side (m) | no gravity (ns/particle-step) | cut-off every 50 | tree every 50 |",
        "|---|---|---|---|---|"]
    for i, n in enumerate(sizes):
        side = math.sqrt(n * math.pi / TAU0)
        cells = [f"{scaling[g][i]['cpu'] * 1e9:.1f} ({scaling[g][i]['wall'] * 1e9:.0f})"
                 if g in scaling else "-" for g in GRAVITIES]
        lines.append(f"| {n} | {side:.0f} | " + " | ".join(cells) + " |")
    lines.append("| log-log slope | | " + " | ".join(
        f"{slope(scaling[g]):+.3f}" if g in scaling and len(sizes) > 1 else "-"
        for g in GRAVITIES) + " |")
    if t2:
        lines += ["", "T2 (3000 x 300 rp, particles in the central 300 rp) against T1 "
                  "(300 x 300 rp) at the same N:", "",
                  "| gravity | N | T1 (ns/particle-step) | T2 | T2 / T1 |", "|---|---|---|---|---|"]
    for r in t2:
        lines.append(f"| {r['gravity']} | {r['N']} | {r['T1']['cpu'] * 1e9:.1f} | "
                     f"{r['T2']['cpu'] * 1e9:.1f} | {r['T2']['cpu'] / r['T1']['cpu']:.2f} |")
    lines += ["", "![scaling](scaling.png)"]
    if args.no_write:
        print("\n".join(lines))
        return
    plot(scaling, os.path.join(HERE, "scaling.png"))
    write_section("Scaling with N, and T2 against T1 (bench_scaling.py)", "\n".join(lines))


def plot(scaling: dict[str, list[dict]], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for g, rows in scaling.items():
        label = {"none": "no gravity", "cutoff": "cut-off gravity / 50 steps",
                 "tree": "tree gravity / 50 steps"}[g]
        ax.loglog([r["N"] for r in rows], [r["cpu"] * 1e9 for r in rows], "o-",
                  label=f"{label} (slope {slope(rows):+.2f})")
    ax.set_xlabel("N")
    ax.set_ylabel("CPU ns per particle-step")
    ax.set_title(f"ringplug T1-density patches (tau0 = {TAU0}), dt = 2.5 s", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()

"""Throughput of ringplug against stock REBOUND, side by side in one process.

The paper's T1 patch (spherical Saturn at 100,000 km, Omega = 1.947e-4 1/s, ice
spheres of radius 1 m and 900 kg/m^3, a 300 x 300 m shear box for N = 1432,
tau0 = 0.05; 300 x 300 m with N = 14324, tau0 = 0.5), dt = 2.5 s, the same
initial particles (ringplug.Patch's T1 initial conditions) for both codes:

* ringplug: `ringplug.Patch` (integrator "ghill", spring-dashpot contacts with
  eps_n = 0.1 and t_contact = P/1000, the streaming-flux sums), optionally with
  self-gravity: REBOUND's tree through ringplug's refreshed gravity (2 x 2 ghost
  boxes, opening angle 0.5 rad) refreshed every step (the same gravity work as
  stock REBOUND) or every 50 steps (the paper), or the paper's cut-off gravity
  every 50 steps.
* stock REBOUND: integrator "sei", hard spheres (collision_resolve "hardsphere",
  coefficient of restitution 0.1 through a Python callback, minimum collision
  velocity 0.001 Omega R as in REBOUND's shearing-sheet example), collision
  search "tree" or "linetree", one ghost box per side without gravity (so
  collisions see across the faces), with gravity REBOUND's tree with 2 x 2 ghost
  boxes and opening angle 0.5 rad.

Each configuration is warmed up, then timed alternately (best of --repeats).
CPU time of this process is the primary measure on this shared 2-core machine
(other processes steal wall time); wall-time rates are reported too.  The ratio
of each ringplug row is against the faster stock REBOUND collision search at
the same N and gravity.  Targets (issue 7): >= 20x stock non-gravitating at both
N; >= 1x with the tree refreshed every step; >= 20x for refresh-50 self-gravity
against stock self-gravitating REBOUND; issue 15: >= 60x non-gravitating, one thread.

    python benchmarks/bench_throughput.py [--quick] [--steps S] [--repeats R]

Results go to the section "Throughput against stock REBOUND" of
benchmarks/BENCHMARKS.md and to benchmarks/throughput.png.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
import rebound

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _report import HERE, Restitution, Timer, machine, write_section  # noqa: E402

import ringplug  # noqa: E402

EPS = 0.1
DT = 2.5
OPENING = 0.5   # rad (REBOUND's opening_angle2 = 0.25)
GHOSTS = 2      # ghost boxes per side for tree gravity


def ringplug_patch(n: int, gravity: str, every: int, seed: int) -> ringplug.Patch:
    # the default 300 x 300 m T1 box: tau0 = N pi / 300^2 (0.05 at N = 1432, 0.5 at 14324)
    kw = {} if gravity == "none" else {"gravity_every": every, "ghost_boxes": GHOSTS,
                                        "opening_angle": OPENING}
    return ringplug.Patch(box="T1", N=n, gravity=gravity, dt=DT, seed=seed, **kw)


def stock_sim(patch: ringplug.Patch, collision: str, gravity: bool) -> tuple[rebound.Simulation,
                                                                             Restitution]:
    """Stock REBOUND with the patch's particles, box, dt and (Keplerian) shear."""
    src = patch.sim
    sim = rebound.Simulation()
    sim.G = src.G
    sim.root_size = src.root_size
    sim.N_root_x, sim.N_root_y, sim.N_root_z = src.N_root_x, src.N_root_y, src.N_root_z
    sim.boundary = "shear"
    sim.integrator = "sei"
    sim.OMEGA = patch.frequencies.Omega
    sim.dt = src.dt
    n = src.N
    xyz = np.empty((n, 3))
    v = np.empty((n, 3))
    m = np.empty(n)
    r = np.empty(n)
    src.serialize_particle_data(xyz=xyz, vxvyvz=v, m=m, r=r)
    for i in range(n):
        sim.add(m=m[i], r=r[i], x=xyz[i, 0], y=xyz[i, 1], z=xyz[i, 2],
                vx=v[i, 0], vy=v[i, 1], vz=v[i, 2])
    if gravity:
        sim.gravity = "tree"
        sim.opening_angle2 = OPENING**2
        sim.N_ghost_x = sim.N_ghost_y = GHOSTS
    else:
        sim.gravity = "none"
        sim.N_ghost_x = sim.N_ghost_y = 1
    sim.collision = collision
    sim.collision_resolve = "hardsphere"
    cor = Restitution(EPS)
    sim.coefficient_of_restitution = cor
    sim.minimum_collision_velocity = 0.001 * patch.frequencies.Omega * float(r.mean())
    return sim, cor


def timed(sim: rebound.Simulation, steps: int) -> tuple[float, float]:
    with Timer() as t:
        sim.steps(steps)
    return t.wall, t.cpu


def measure(cases: dict[str, rebound.Simulation], steps: dict[str, int], warmup: int,
            repeats: int) -> tuple[dict[str, tuple[float, float]], dict[str, list[float]]]:
    """Best (wall, CPU) particle-steps per second of every case, timed alternately, and
    every repeat's CPU rate (for the paired ratios: the cases of one repeat run within a
    few seconds of each other)."""
    for name, sim in cases.items():
        sim.steps(max(1, warmup * steps[name] // max(steps.values())))
    best = {name: (0.0, 0.0) for name in cases}
    rates: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(repeats):
        for name, sim in cases.items():
            wall, cpu = timed(sim, steps[name])
            work = sim.N * steps[name]
            best[name] = (max(best[name][0], work / wall), max(best[name][1], work / cpu))
            rates[name].append(work / cpu)
    return best, rates


def paired_ratios(rp: list[float], stock: list[list[float]]) -> np.ndarray:
    """Per repeat: ringplug's CPU rate over the faster stock search's in the same repeat."""
    return np.asarray(rp) / np.max(np.asarray(stock), axis=0)


def scenario(n: int, gravity: bool, args: argparse.Namespace) -> list[dict]:
    """Rows of one (N, gravity) comparison."""
    seed = 1
    cases: dict[str, rebound.Simulation] = {}
    steps: dict[str, int] = {}
    info: dict[str, dict] = {}
    base = args.steps if n == 1432 else max(20, args.steps // 10)
    if gravity:
        rp_cases = [("ringplug, tree every step", "tree", 1),
                    ("ringplug, tree every 50", "tree", 50),
                    ("ringplug, cut-off every 50", "cutoff", 50)]
    else:
        rp_cases = [("ringplug", "none", 1)]
    patches = {}
    for label, grav, every in rp_cases:
        p = ringplug_patch(n, grav, every, seed)
        if p.sort_every:   # what Patch.run does at its first step (cache order, N >= 1e4)
            p.sort()
        patches[label] = p
        cases[label] = p.sim
        # gravity every step is ~REBOUND's speed: fewer steps keep the repeat short
        steps[label] = base // 5 if (grav != "none" and every == 1) else base
        steps[label] = max(10, steps[label] // 50 * 50) if grav != "none" else steps[label]
        info[label] = {"code": "ringplug", "gravity": grav, "every": every}
    template = next(iter(patches.values()))
    cors = {}
    for coll in ("tree", "linetree"):
        label = f"REBOUND sei, {coll}" + (", tree gravity" if gravity else "")
        sim, cor = stock_sim(template, coll, gravity)
        cases[label] = sim
        cors[label] = cor
        steps[label] = max(10, base // 5) if gravity else max(20, base // 5)
        info[label] = {"code": "rebound", "gravity": "tree" if gravity else "none",
                       "collision": coll}
    warm = args.warmup if n == 1432 else max(20, args.warmup // 10)
    best, rates = measure(cases, steps, warm, args.repeats)
    stock_rates = [rates[k] for k in cases if info[k]["code"] == "rebound"]
    stock = max((best[k][1], k) for k in cases if info[k]["code"] == "rebound")
    stock_w = max(best[k][0] for k in cases if info[k]["code"] == "rebound")
    rows = []
    for label in cases:
        w, c = best[label]
        row = {"N": n, "label": label, "wall": w, "cpu": c, "steps": steps[label], **info[label]}
        if info[label]["code"] == "ringplug":
            row["ratio"] = c / stock[0]
            row["ratio_wall"] = w / stock_w
            row["stock"] = stock[1]
            q = np.percentile(paired_ratios(rates[label], stock_rates), [25, 50, 75])
            row["paired"] = (float(q[1]), float(q[0]), float(q[2]))
            done = max(1, cases[label].steps_done)
            row["impacts_per_step"] = patches[label].contacts.impacts / done
        else:
            row["collisions_per_step"] = cors[label].calls / max(1, cases[label].steps_done)
        rows.append(row)
        print(f"N={n:6d} {label:38s} {c:.3e} p-steps/s CPU ({w:.3e} wall)"
              + (f"  ratio {row['ratio']:.1f} (wall {row['ratio_wall']:.1f}; paired median "
                 f"{row['paired'][0]:.1f}, quartiles {row['paired'][1]:.1f}-{row['paired'][2]:.1f})"
                 if "ratio" in row
                 else f"  collisions/step {row['collisions_per_step']:.2f}"), flush=True)
    return rows


TARGETS = {  # (N, gravity, ringplug label) -> (target ratio, what)
    ("none", "ringplug"): (60.0, ">= 60x stock non-gravitating (issue 15)"),
    ("grav", "ringplug, tree every step"): (1.0, ">= 1x with the tree at the same work"),
    ("grav", "ringplug, tree every 50"): (20.0, ">= 20x, refresh 50 vs stock self-gravitating"),
    ("grav", "ringplug, cut-off every 50"): (20.0, ">= 20x, refresh 50 vs stock self-gravitating"),
}


def plot(rows: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    labels = [f"N={r['N']}\n{r['label']}" for r in rows]
    colours = ["C0" if r["code"] == "ringplug" else "C3" for r in rows]
    ax.barh(range(len(rows)), [r["cpu"] for r in rows], color=colours)
    ax.set_yticks(range(len(rows)), labels, fontsize=7)
    ax.set_xscale("log")
    ax.invert_yaxis()
    ax.set_xlabel("particle-steps per CPU second")
    ax.set_title("ringplug (blue) vs stock REBOUND (red), T1 patch, dt = 2.5 s")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short timings (a smoke run)")
    ap.add_argument("--steps", type=int, default=None,
                    help="timed steps of ringplug at N = 1432 (others scaled down)")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--warmup", type=int, default=None)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1432, 14324])
    ap.add_argument("--no-write", action="store_true", help="do not touch BENCHMARKS.md")
    ap.add_argument("--no-gravity", action="store_true",
                    help="only the non-gravitating comparison (the one-thread target; with "
                         "--no-write: a run short enough for a quiet window)")
    args = ap.parse_args()
    if args.no_gravity and not args.no_write:
        ap.error("--no-gravity needs --no-write (the section holds every comparison)")
    if args.steps is None:
        args.steps = 500 if args.quick else 5000
    if args.repeats is None:
        args.repeats = 2 if args.quick else 3
    if args.warmup is None:
        args.warmup = 200 if args.quick else 2000
    where = machine()
    rows = []
    for gravity in (False,) if args.no_gravity else (False, True):
        for n in args.sizes:
            rows.extend(scenario(n, gravity, args))
    lines = [
        "Same initial particles (Patch T1 initial conditions, seed 1), dt = 2.5 s, shear box "
        "300 x 300 m, spherical Saturn at 100,000 km; ringplug = `Patch` (ghill, contacts "
        "eps_n = 0.1, t_contact = 32.3 s, streaming sums); stock = REBOUND sei + hard spheres "
        "(eps = 0.1), one ghost box per side without gravity, tree gravity with 2 x 2 ghost "
        f"boxes and opening angle 0.5 rad with it. Warm-up {args.warmup} steps (N = 1432), best "
        f"of {args.repeats} alternating repeats; rates per CPU second of this process (wall in "
        f"brackets). Ratios against the faster stock collision search: best rate over best "
        "rate, and the median (quartiles) of the paired ratios, each repeat's ringplug rate "
        "over the faster stock rate of the same repeat (the timings of one repeat lie "
        "seconds apart, so a machine whose speed drifts between repeats moves both sides); "
        "a target counts as met when the paired median reaches it. "
        f"{where}.",
        "",
        "| N | code | particle-steps/s CPU (wall) | ratio CPU (wall) | paired ratio, median "
        "(quartiles) | impacts or collisions per step | target | met |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        kind = "none" if r["gravity"] == "none" and r["code"] == "ringplug" else "grav"
        target = TARGETS.get((kind, r["label"])) if r["code"] == "ringplug" else None
        if r["code"] == "ringplug":
            med, q1, q3 = r["paired"]
            met = ("met" if med >= target[0] else "not met") if target else ""
            lines.append(f"| {r['N']} | {r['label']} | {r['cpu']:.3e} ({r['wall']:.2e}) | "
                         f"{r['ratio']:.1f} ({r['ratio_wall']:.1f}) | "
                         f"{med:.1f} ({q1:.1f}-{q3:.1f}) | "
                         f"{r['impacts_per_step']:.3f} impacts | "
                         f"{target[1] if target else ''} | {met} |")
        else:
            lines.append(f"| {r['N']} | {r['label']} | {r['cpu']:.3e} ({r['wall']:.2e}) | 1 | | "
                         f"{r['collisions_per_step']:.2f} collisions | | |")
    lines += ["", "![throughput](throughput.png)"]
    if not args.no_write:
        plot(rows, os.path.join(HERE, "throughput.png"))
        write_section("Throughput against stock REBOUND (bench_throughput.py)", "\n".join(lines))
    else:
        print("\n".join(lines))


if __name__ == "__main__":
    main()

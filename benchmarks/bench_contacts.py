"""Colliding ring throughput: ghill + ringplug contacts against stock REBOUND.

The paper's non-gravitating T1 patch: a 300 x 300 m shear box at Saturn's
100,000 km (Omega = 1.947e-4 1/s), ice spheres of radius 1 m (900 kg/m^3),
eps = 0.1, dt = 2.5 s; N = 1432 (tau = 0.05) and N = 14324 (tau = 0.5).

* ringplug: integrator "ghill", add_contacts(sim, 0.1) (default t_contact =
  P/1000 = 32.3 s), Verlet skin as given (default: the library's).
* REBOUND:  integrator "sei", collision "tree" (or --collision linetree),
  collision_resolve "hardsphere", coefficient of restitution 0.1 (a Python
  callback, as REBOUND's Python examples set it: called once per collision),
  minimum_collision_velocity = 0.001 Omega R as in REBOUND's shearing-sheet
  example, one ghost box in x and y so collisions see across the faces.

Same initial particles and dt for both, measured side by side in this process
after a common warm-up (best of several repeats, alternating).  Prints
particle-steps per CPU second and per wall second and their ratios (CPU time is
the fairer measure on this shared machine); ``--markdown`` writes the table to
its own section of benchmarks/BENCHMARKS.md (benchmarks/_report.py).

    python benchmarks/bench_contacts.py [--steps 2000] [--repeats 3] [--markdown]
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np
import rebound
from scipy.spatial import cKDTree

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _report import Restitution, Timer, machine, write_section  # noqa: E402

import ringplug  # noqa: E402

G = 6.67430e-11
OMEGA = math.sqrt(G * 5.68e26 / 1e8**3)    # Saturn at 100,000 km, 1.947e-4 1/s
RADIUS = 1.0                               # m
MASS = 4.0 / 3.0 * math.pi * RADIUS**3 * 900.0
BOX = 300.0                                # m (300 rp)
EPS = 0.1
DT = 2.5


def initial_conditions(n: int, seed: int = 1) -> np.ndarray:
    """n non-overlapping particles in the box, |z| < 5 m, 2 mm/s random velocities."""
    rng = np.random.default_rng(seed)
    pos = np.column_stack([rng.uniform(-BOX / 2, BOX / 2, (n, 2)), rng.uniform(-5, 5, n)])
    while True:
        # periodic in x and y (the slip is 0 at t = 0), so no pair overlaps across a face
        tree = cKDTree(pos + [BOX / 2, BOX / 2, 50.0], boxsize=[BOX, BOX, 1e3])
        pairs = tree.query_pairs(2.0 * RADIUS * 1.01, output_type="ndarray")
        if len(pairs) == 0:
            break
        redo = np.unique(pairs[:, 1])
        pos[redo] = np.column_stack([rng.uniform(-BOX / 2, BOX / 2, (len(redo), 2)),
                                     rng.uniform(-5, 5, len(redo))])
    vel = rng.normal(0.0, 2e-3, (n, 3))
    vel[:, 1] += -1.5 * OMEGA * pos[:, 0]
    return np.hstack([pos, vel])


def base_sim(state: np.ndarray) -> rebound.Simulation:
    sim = rebound.Simulation()
    sim.G = G
    sim.gravity = "none"
    sim.root_size = BOX
    sim.N_root_x = sim.N_root_y = sim.N_root_z = 1
    sim.boundary = "shear"
    for x, y, z, vx, vy, vz in state:
        sim.add(m=MASS, r=RADIUS, x=x, y=y, z=z, vx=vx, vy=vy, vz=vz)
    return sim


def ringplug_sim(state: np.ndarray, skin: float | None) -> tuple[rebound.Simulation, object]:
    sim = base_sim(state)
    ringplug.attach(sim, ringplug.Frequencies.keplerian(OMEGA), "ghill")
    sim.dt = DT
    contacts = ringplug.add_contacts(sim, EPS)
    if skin is not None:
        contacts.skin = skin
    return sim, contacts


def rebound_sim(state: np.ndarray, collision: str) -> tuple[rebound.Simulation, Restitution]:
    sim = base_sim(state)
    sim.integrator = "sei"
    sim.OMEGA = OMEGA
    sim.dt = DT
    sim.N_ghost_x = 1
    sim.N_ghost_y = 1
    sim.collision = collision
    sim.collision_resolve = "hardsphere"
    cor = Restitution(EPS)
    sim.coefficient_of_restitution = cor
    sim.minimum_collision_velocity = 0.001 * OMEGA * RADIUS
    return sim, cor


def rates(sim: rebound.Simulation, steps: int) -> tuple[float, float]:
    """Particle-steps per wall second and per CPU second of ``steps`` steps."""
    with Timer() as t:
        sim.steps(steps)
    return sim.N * steps / t.wall, sim.N * steps / max(t.cpu, 1e-9)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="steps per timed run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=400, help="untimed steps first")
    ap.add_argument("--collision", default="tree", choices=["tree", "linetree"])
    ap.add_argument("--skin", type=float, default=None,
                    help="Verlet skin (m) for ringplug; 0 rebuilds the grid every step")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1432, 14324])
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    rows = []
    where = machine()
    for n in args.sizes:
        state = initial_conditions(n)
        rp, contacts = ringplug_sim(state, args.skin)
        rb, cor = rebound_sim(state, args.collision)
        rp.steps(args.warmup)
        rb.steps(args.warmup)
        wall = {"ringplug": 0.0, "rebound": 0.0}
        cpu = {"ringplug": 0.0, "rebound": 0.0}
        imp0, cor0, steps = contacts.impacts, cor.calls, 0
        for _ in range(args.repeats):          # alternate, keep the best of each
            for name, sim in (("ringplug", rp), ("rebound", rb)):
                w, c = rates(sim, args.steps)
                wall[name] = max(wall[name], w)
                cpu[name] = max(cpu[name], c)
            steps += args.steps
        row = {"n": n, "wall": wall, "cpu": cpu,
               "ratio_cpu": cpu["ringplug"] / cpu["rebound"],
               "ratio_wall": wall["ringplug"] / wall["rebound"],
               "impacts": (contacts.impacts - imp0) / steps,
               "collisions": (cor.calls - cor0) / steps, "skin": contacts.skin,
               "builds": contacts.builds / contacts.evaluations}
        rows.append(row)
        print(f"N={n:6d}  per CPU s: ringplug {cpu['ringplug']:.3e}  REBOUND "
              f"{cpu['rebound']:.3e} particle-steps/s, ratio {row['ratio_cpu']:.1f}  "
              f"(per wall s: {wall['ringplug']:.3e} vs {wall['rebound']:.3e}, ratio "
              f"{row['ratio_wall']:.1f}); impacts/step {row['impacts']:.2f}, REBOUND "
              f"collisions/step {row['collisions']:.2f}, skin {contacts.skin:g} m, list "
              f"builds per step {row['builds']:.3f}")
    if args.markdown:
        write_markdown(rows, args, where)


def write_markdown(rows: list[dict], args: argparse.Namespace, where: str) -> None:
    lines = [
        "Non-gravitating T1 patch (300 x 300 m shear box, R = 1 m ice, eps = 0.1, dt = 2.5 s): "
        "ringplug `ghill` + `add_contacts` (t_contact = P/1000 = 32.3 s, Verlet list) against "
        f"REBOUND `sei` + collision {args.collision!r} + hard spheres (coefficient of "
        "restitution 0.1 as a Python callback, called once per collision; one ghost box in x "
        "and y), same initial particles and dt, side by side, "
        f"{args.warmup} warm-up steps, best of {args.repeats} x {args.steps} steps each. "
        f"{where}.",
        "",
        "| N | tau | ringplug (particle-steps per CPU s) | REBOUND (per CPU s) | ratio (CPU) |"
        " ratio (wall) | impacts/step (ringplug) | collisions/step (REBOUND) | skin (m) |"
        " list builds/step |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        tau = r["n"] * math.pi * RADIUS**2 / BOX**2
        lines.append(f"| {r['n']} | {tau:.2f} | {r['cpu']['ringplug']:.3e} | "
                     f"{r['cpu']['rebound']:.3e} | {r['ratio_cpu']:.1f} | {r['ratio_wall']:.1f} |"
                     f" {r['impacts']:.2f} | {r['collisions']:.2f} | {r['skin']:g} |"
                     f" {r['builds']:.3f} |")
    lines += [
        "",
        "Target: at least 10x stock REBOUND at both N.  The two codes count differently: "
        "ringplug counts a pair once when it starts to overlap, REBOUND's hard spheres "
        "resolve every approaching overlapping pair it detects after a step.  Skin chosen by "
        "measurement: 0 (grid rebuilt every step), 0.25, 0.5, 1, 1.5, 2 m gave ratios of "
        "about 18, 32, 36, 39, 48 (noisy), 43 at N = 1432 and 13, 37, 41, 45, 59 (noisy), "
        "40 at N = 14324 in one wall-clock sweep under load; 1 R is the default.",
    ]
    write_section("Colliding T1 ring: ghill + contacts vs REBOUND sei + hard spheres "
                  "(bench_contacts.py)", "\n".join(lines))


if __name__ == "__main__":
    main()

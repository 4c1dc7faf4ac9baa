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
particle-steps per second and the ratio; ``--markdown`` writes the table to its
own section of benchmarks/BENCHMARKS.md (replacing an older one).

    python benchmarks/bench_contacts.py [--steps 2000] [--repeats 3] [--markdown]
"""

from __future__ import annotations

import argparse
import math
import os
import re
import time

import numpy as np
import rebound
from scipy.spatial import cKDTree

import ringplug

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


class _Restitution:
    """Constant coefficient of restitution for REBOUND, counting its calls."""

    def __init__(self, eps: float) -> None:
        self.eps = eps
        self.calls = 0

    def __call__(self, sim_pointer: object, v: float) -> float:
        self.calls += 1
        return self.eps


def rebound_sim(state: np.ndarray, collision: str) -> tuple[rebound.Simulation, _Restitution]:
    sim = base_sim(state)
    sim.integrator = "sei"
    sim.OMEGA = OMEGA
    sim.dt = DT
    sim.N_ghost_x = 1
    sim.N_ghost_y = 1
    sim.collision = collision
    sim.collision_resolve = "hardsphere"
    cor = _Restitution(EPS)
    sim.coefficient_of_restitution = cor
    sim.minimum_collision_velocity = 0.001 * OMEGA * RADIUS
    return sim, cor


def rate(sim: rebound.Simulation, steps: int) -> float:
    t0 = time.perf_counter()
    sim.steps(steps)
    return sim.N * steps / (time.perf_counter() - t0)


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
    for n in args.sizes:
        state = initial_conditions(n)
        rp, contacts = ringplug_sim(state, args.skin)
        rb, cor = rebound_sim(state, args.collision)
        rp.steps(args.warmup)
        rb.steps(args.warmup)
        best = {"ringplug": 0.0, "rebound": 0.0}
        imp0, cor0, steps = contacts.impacts, cor.calls, 0
        for _ in range(args.repeats):
            best["ringplug"] = max(best["ringplug"], rate(rp, args.steps))
            best["rebound"] = max(best["rebound"], rate(rb, args.steps))
            steps += args.steps
        ratio = best["ringplug"] / best["rebound"]
        imp = (contacts.impacts - imp0) / steps
        col = (cor.calls - cor0) / steps
        rows.append((n, best["ringplug"], best["rebound"], ratio, imp, col, contacts.skin,
                     contacts.builds / contacts.evaluations))
        print(f"N={n:6d}  ringplug {best['ringplug']:.3e}  rebound {best['rebound']:.3e} "
              f"particle-steps/s  ratio {ratio:.1f}   impacts/step {imp:.2f} "
              f"(REBOUND collisions/step {col:.2f}), skin {contacts.skin:g} m, "
              f"list builds per step {contacts.builds / contacts.evaluations:.3f}")
    if args.markdown:
        write_markdown(rows, args)


def write_markdown(rows: list[tuple], args: argparse.Namespace) -> None:
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "BENCHMARKS.md")
    title = ("## Colliding T1 ring: ghill + contacts vs REBOUND sei + hard spheres "
             "(bench_contacts.py)")
    lines = [title, "",
             "Non-gravitating T1 patch (300 x 300 m shear box, R = 1 m ice, eps = 0.1, "
             "dt = 2.5 s),"
             f" same initial particles, {args.warmup} warm-up steps, best of {args.repeats} x "
             f"{args.steps} steps, REBOUND collision = {args.collision!r}, "
             f"{time.strftime('%Y-%m-%d')}, this machine (2 cores, one thread used).", "",
             "| N | tau | ringplug (particle-steps/s) | REBOUND (particle-steps/s) | ratio |"
             " impacts/step (ringplug) | collisions/step (REBOUND) | skin (m) | list builds/step |",
             "|---|---|---|---|---|---|---|---|---|"]
    for n, a, b, r, imp, col, skin, builds in rows:
        tau = n * math.pi * RADIUS**2 / BOX**2
        lines.append(f"| {n} | {tau:.2f} | {a:.3e} | {b:.3e} | {r:.1f} | {imp:.2f} | {col:.2f} |"
                     f" {skin:g} | {builds:.3f} |")
    section = "\n".join(lines) + "\n"
    text = open(path).read() if os.path.exists(path) else "# Benchmarks\n"
    pattern = re.compile(re.escape(title) + r"\n.*?(?=\n## |\Z)", re.S)
    if pattern.search(text):
        text = pattern.sub(section.rstrip("\n"), text)
    else:
        text = text.rstrip("\n") + "\n\n" + section
    with open(path, "w") as fh:
        fh.write(text)


if __name__ == "__main__":
    main()

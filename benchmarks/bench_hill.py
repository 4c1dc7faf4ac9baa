"""Free-particle throughput: ringplug's ``ghill`` against REBOUND's ``sei``.

Same particles, same dt, same shear box, no gravity and no collisions, measured
side by side in this process (best of several repeats, alternating the two).
Prints particle-steps per second and the ratio; ``--markdown`` appends a table
to benchmarks/BENCHMARKS.md.

    python benchmarks/bench_hill.py [--steps 2000] [--repeats 5] [--markdown]
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
import rebound

import ringplug

OMEGA = math.sqrt(6.67430e-11 * 5.68e26 / 1e8**3)  # Saturn at 100,000 km


def make(n: int, integrator: str, seed: int = 1) -> rebound.Simulation:
    box = 300.0 * math.sqrt(n / 1432)  # the T1 box scaled to keep tau = 0.05
    rng = np.random.default_rng(seed)
    sim = rebound.Simulation()
    sim.gravity = "none"
    sim.root_size = box
    sim.boundary = "shear"
    x = rng.uniform(-box / 2, box / 2, n)
    for xi, yi, zi, v in zip(x, rng.uniform(-box / 2, box / 2, n), rng.normal(0, 1, n),
                             rng.normal(0, 1e-3, (n, 3)), strict=True):
        sim.add(m=3.8e3, r=1.0, x=xi, y=yi, z=zi, vx=v[0], vy=-1.5 * OMEGA * xi + v[1], vz=v[2])
    if integrator == "sei":
        sim.integrator = "sei"
        sim.OMEGA = OMEGA
    else:
        ringplug.attach(sim, ringplug.Frequencies.keplerian(OMEGA), integrator)
    sim.dt = 2.5
    return sim


def rate(sim: rebound.Simulation, steps: int) -> float:
    t0 = time.perf_counter()
    sim.steps(steps)
    return sim.N * steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    rows = []
    for n in (1432, 14324):
        sims = {name: make(n, name) for name in ("ghill", "sei")}
        best = {name: 0.0 for name in sims}
        for _ in range(args.repeats):
            for name, sim in sims.items():
                best[name] = max(best[name], rate(sim, args.steps))
        ratio = best["ghill"] / best["sei"]
        rows.append((n, best["ghill"], best["sei"], ratio))
        print(f"N={n:6d}  ghill {best['ghill']:.3e}  sei {best['sei']:.3e} particle-steps/s"
              f"  ratio {ratio:.2f}")
    if args.markdown:
        path = os.path.join(os.path.dirname(__file__), "BENCHMARKS.md")
        with open(path, "a") as fh:
            fh.write("\n## Free particles: ghill vs REBOUND sei (bench_hill.py)\n\n")
            fh.write(f"dt = 2.5 s, shear box, no gravity/collisions, best of {args.repeats}"
                     f" x {args.steps} steps, {time.strftime('%Y-%m-%d')}.\n\n")
            fh.write("| N | ghill (particle-steps/s) | sei (particle-steps/s) | ratio |\n")
            fh.write("|---|---|---|---|\n")
            for n, g, s, r in rows:
                fh.write(f"| {n} | {g:.3e} | {s:.3e} | {r:.2f} |\n")


if __name__ == "__main__":
    main()

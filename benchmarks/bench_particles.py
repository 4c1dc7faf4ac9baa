"""Cost of size distributions, Bridges restitution and friction per particle-step.

A non-gravitating 100 x 100 m patch at tau = 0.25 (Saturn at 100,000 km, dt = 2.5 s,
eps_n = 0.5 or the Bridges law, ghill, one thread), each case after a warm-up of a
quarter orbit (so contacts and spins are in their steady state):

* ``exact``            constant eps_n, exact pair operator (the default)
* ``exact_bridges``    eps_n = "bridges", exact operator
* ``force``            constant eps_n, force scheme
* ``force_bridges``    eps_n = "bridges", force scheme
* ``force_friction``   constant eps_n, friction mu = 0.5, eps_t = 0.5 (force scheme)
* ``exact_sizes``      constant eps_n, q = 3 between 0.5 and 2 m, exact operator

Reported: CPU seconds per particle-step (best of ``--repeats``, the cases alternated so
the shared machine's load falls on all alike) and each feature's ratio to its scheme's
constant-eps case.  The size-distribution case has other particles (and more contacts
per particle), so its ratio is the cost of the mixture, not of code.

"Zero cost when off": ``--baseline-tree DIR`` (a build of ringplug from before these
features, e.g. ``git worktree add /tmp/base 807abae && (cd /tmp/base && python setup.py
build_ext --inplace)``) runs the ``exact`` and ``force`` cases from that tree in
subprocesses, alternating with this tree's, and reports this/baseline.

    python benchmarks/bench_particles.py [--steps 1500] [--repeats 3]
        [--baseline-tree DIR] [--markdown]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))

CASES = {
    "exact": {"eps_n": 0.5},
    "exact_bridges": {"eps_n": "bridges"},
    "force": {"eps_n": 0.5, "contact_scheme": "force"},
    "force_bridges": {"eps_n": "bridges", "contact_scheme": "force"},
    "force_friction": {"eps_n": 0.5, "friction": 0.5, "eps_t": 0.5},
    "exact_sizes": {"eps_n": 0.5, "size_distribution": {"q": 3.0, "r_min": 0.5, "r_max": 2.0}},
}
BASE = {"box_x": 100.0, "box_y": 100.0, "tau0": 0.25, "orbits": 10.0, "seed": 1}


def make(case: str) -> object:
    import warnings

    from ringplug.patch import Patch

    cfg = {**BASE, **CASES[case]}
    try:
        import ringplug

        if hasattr(ringplug, "set_threads"):
            cfg["threads"] = 1
    except ImportError:
        pass
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the force scheme's few-steps warning
        p = Patch(progress=False, **cfg)
    p.sim.steps(int(0.25 * p.period / p.sim.dt))   # warm-up
    return p


def cost(p: object, steps: int) -> float:
    """CPU seconds per particle-step of ``steps`` steps."""
    c0 = time.process_time()
    p.sim.steps(steps)
    return (time.process_time() - c0) / (steps * p.sim.N)


def in_tree(tree: str, case: str, steps: int) -> float:
    """One case's cost measured by a subprocess importing ringplug from ``tree``."""
    code = ("import sys; sys.path.insert(0, sys.argv[1]); sys.path.insert(0, sys.argv[2]); "
            "import bench_particles as b; p = b.make(sys.argv[3]); "
            "print(b.cost(p, int(sys.argv[4])))")
    out = subprocess.run([sys.executable, "-c", code, tree, HERE, case, str(steps)],
                         capture_output=True, text=True, check=True, cwd="/tmp")
    return float(out.stdout.split()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline-tree", default=None)
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    patches = {c: make(c) for c in CASES}
    best = dict.fromkeys(CASES, float("inf"))
    for _ in range(args.repeats):
        for c, p in patches.items():
            best[c] = min(best[c], cost(p, args.steps))
    rows = []
    for c in CASES:
        ref = "exact" if c.startswith("exact") else "force"
        rows.append({"case": c, "N": patches[c].sim.N, "ns_per_particle_step": 1e9 * best[c],
                     "ratio": best[c] / best[ref], "to": ref})
    base = {}
    if args.baseline_tree:
        tree = os.path.abspath(args.baseline_tree)
        here_tree = os.path.dirname(HERE)
        for c in ("exact", "force"):
            b, h = float("inf"), float("inf")
            for _ in range(args.repeats):
                b = min(b, in_tree(tree, c, args.steps))
                h = min(h, in_tree(here_tree, c, args.steps))
            base[c] = {"this_ns": 1e9 * h, "baseline_ns": 1e9 * b, "ratio": h / b}
    print(json.dumps({"rows": rows, "off_vs_baseline": base}, indent=1))
    if args.markdown:
        sys.path.insert(0, HERE)
        from _report import machine, write_section

        lines = [f"Measured {machine()}; {args.steps} steps x best of {args.repeats}, "
                 "after a quarter-orbit warm-up (benchmarks/bench_particles.py).", "",
                 "| case | N | ns per particle-step | ratio to |", "|---|---|---|---|"]
        lines += [f"| {r['case']} | {r['N']} | {r['ns_per_particle_step']:.0f} | "
                  f"{r['ratio']:.3f} x {r['to']} |" for r in rows]
        for c, v in base.items():
            lines.append(f"\nfeatures off, {c}: {v['this_ns']:.0f} ns against "
                         f"{v['baseline_ns']:.0f} ns before them (ratio {v['ratio']:.3f})")
        write_section("Ring physics: size distributions, Bridges, friction",
                      "\n".join(lines))


if __name__ == "__main__":
    main()

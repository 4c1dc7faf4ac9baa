"""Cost of the cut-off self-gravity in a ring patch, against a baseline build.

The paper's Section 5.3 wake runs (`examples/section5_wakes.py --full`): a T1 box of
300 x 300 rp at tau0 = 0.5 (N = 14324), eps_n = 0.1, dt = 2.5 s, cut-off gravity
(50 rp) refreshed every 50 steps; and Table 2's T1 box at tau0 = 0.05 (N = 1432)
with the same gravity.  Each case runs in a fresh process for this source tree and
for a baseline tree (another checkout with its C library built in place, e.g. main
before a change, from ``git archive``), alternating, one thread:

* CPU time (``time.process_time``) of ``--steps`` steps after ``--warmup`` steps
  (both multiples of 50, so that each timed block holds the same refreshes), as ns
  per particle-step and CPU s per orbit (P/dt steps); best of ``--repeats``.
* with ``--callgrind``: valgrind instruction counts inside ``reb_simulation_step``
  per particle-step, from the difference of runs of S and 2S steps after the
  warm-up (S = ``--cg-steps``), so that set-up and warm-up cancel.
* the kernel alone: one refresh (``ringplug.gravity.cutoff_accelerations``) on the
  particles after the warm-up, CPU us per particle, best of ``--repeats``.
* with ``--slope N ...``: issue 15's slope of the cost per particle-step against N
  (square boxes at tau0 = 0.05, no gravity and the cut-off every 50 steps, through
  bench_scaling.py's `make` and `cost`: best CPU time of 2 repeats after
  ``--slope-warmup`` steps), for both trees, and the log-log slope of each.

    python benchmarks/bench_gravity_cutoff.py --baseline /tmp/main-tree [--callgrind]
        [--steps 300] [--warmup 100] [--repeats 3] [--cases wakes t1]
        [--slope 1000 10000 100000 1000000] [--no-write]

Results: section "Cut-off gravity: cost in a ring patch (bench_gravity_cutoff.py)"
of benchmarks/BENCHMARKS.md.  Run time ~1 min, plus ~6 min with --callgrind and ~4 min
with --slope up to 1e6.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
TREE = os.path.dirname(HERE)

CASES = {
    "wakes": {"label": "Section 5.3 wakes, T1 300 x 300 rp, tau0 = 0.5",
              "cfg": {"box": "T1", "tau0": 0.5, "box_x": 300.0, "box_y": 300.0,
                      "eps_n": 0.1}},
    "t1": {"label": "Table 2 T1, tau0 = 0.05",
           "cfg": {"box": "T1", "N": 1432}},
}
GRAVITY = {"dt": 2.5, "seed": 1, "gravity": "cutoff", "gravity_every": 50}


def child(case: str, warmup: int, steps: int, repeats: int) -> None:
    """Runs in the tree under test (PYTHONPATH): prints one JSON line."""
    import numpy as np

    import ringplug
    from ringplug.gravity import cutoff_accelerations

    p = ringplug.Patch(progress=False, threads=1, **CASES[case]["cfg"], **GRAVITY)
    sim = p.sim
    p.steps(warmup)
    t0 = time.process_time()
    p.steps(steps)
    cpu = time.process_time() - t0
    xyz, m = np.empty((sim.N, 3)), np.empty(sim.N)
    sim.serialize_particle_data(xyz=xyz, m=m)
    lx, ly = sim.root_size * sim.N_root_x, sim.root_size * sim.N_root_y
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        cutoff_accelerations(xyz, m, p.gravity_cutoff, G=sim.G, box=(lx, ly), slip=7.0)
        best = min(best, time.process_time() - t0)
    print(json.dumps({"N": sim.N, "cpu": cpu, "steps": steps, "kernel": best,
                      "steps_per_orbit": p.period / sim.dt}))


def slope_child(n: int, gravity: str, warmup: int) -> None:
    from bench_scaling import cost, make

    print(json.dumps(cost(make(n, gravity), warmup, 2, gravity)))


def slope(rows: list[dict]) -> float:
    import numpy as np

    return float(np.polyfit(np.log([r["N"] for r in rows]), np.log([r["cpu"] for r in rows]),
                            1)[0])


def run(tree: str, args: list[str], valgrind: list[str] | None = None) -> str:
    env = dict(os.environ, PYTHONPATH=tree, OMP_NUM_THREADS="1")
    with tempfile.TemporaryDirectory() as d:   # not the repository: import from PYTHONPATH
        cmd = (valgrind or []) + [sys.executable, os.path.abspath(__file__), *args]
        return subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=d,
                              env=env).stdout


def timed(tree: str, case: str, warmup: int, steps: int, repeats: int) -> dict:
    out = run(tree, ["--child", case, str(warmup), str(steps), str(repeats)])
    return json.loads(out.splitlines()[-1])


def instructions(tree: str, case: str, warmup: int, steps: int) -> int:
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "cg.out")
        run(tree, ["--child", case, str(warmup), str(steps), "1"],
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
             "--collect-atstart=no", "--toggle-collect=reb_simulation_step"])
        text = open(out).read()
    return int(re.search(r"^(?:summary|totals):\s*(\d+)", text, re.M).group(1))


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]))
        return
    if len(sys.argv) > 1 and sys.argv[1] == "--slope-child":
        slope_child(int(sys.argv[2]), sys.argv[3], int(sys.argv[4]))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True,
                    help="a source tree with its C library built in place (the reference)")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--callgrind", action="store_true")
    ap.add_argument("--cg-steps", type=int, default=100)
    ap.add_argument("--slope", type=int, nargs="+", default=None, metavar="N")
    ap.add_argument("--slope-warmup", type=int, default=50)
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args()
    if a.steps % 50 or a.warmup % 50 or a.cg_steps % 50:
        ap.error("--steps, --warmup and --cg-steps must be multiples of 50 (the refresh)")
    base = os.path.abspath(a.baseline)
    trees = {"this": TREE, "baseline": base}
    rows = []
    for case in a.cases:
        best: dict[str, dict] = {}
        for _ in range(a.repeats):
            for name, tree in trees.items():   # alternating: both see the same load
                r = timed(tree, case, a.warmup, a.steps, a.repeats)
                if name not in best or r["cpu"] < best[name]["cpu"]:
                    best[name] = {**r, "kernel": min(r["kernel"], best.get(name, r)["kernel"])}
                else:
                    best[name]["kernel"] = min(best[name]["kernel"], r["kernel"])
        row = {"case": case, "N": best["this"]["N"],
               "steps_per_orbit": best["this"]["steps_per_orbit"]}
        for name, r in best.items():
            ns = 1e9 * r["cpu"] / (r["steps"] * r["N"])
            row[name] = {"ns": ns, "orbit_s": ns * 1e-9 * r["N"] * r["steps_per_orbit"],
                         "kernel_us": 1e6 * r["kernel"] / r["N"]}
        if a.callgrind:
            for name, tree in trees.items():
                one = instructions(tree, case, a.warmup, a.cg_steps)
                two = instructions(tree, case, a.warmup, 2 * a.cg_steps)
                row[name]["ir"] = (two - one) / (a.cg_steps * row["N"])
        rows.append(row)
        print(json.dumps(row), flush=True)
    slopes: dict[tuple[str, str], list[dict]] = {}
    for n in a.slope or []:
        for gravity in ("none", "cutoff"):
            for name, tree in trees.items():
                out = run(tree, ["--slope-child", str(n), gravity, str(a.slope_warmup)])
                slopes.setdefault((name, gravity), []).append(json.loads(out.splitlines()[-1]))
                print(name, gravity, n, slopes[name, gravity][-1]["cpu"] * 1e9, flush=True)
    lines = [f"{machine()}; `python benchmarks/bench_gravity_cutoff.py --baseline "
             f"{a.baseline}{' --callgrind' if a.callgrind else ''}` ({a.steps} steps after "
             f"{a.warmup}, best of {a.repeats}, alternating processes, CPU time).", "",
             "| case | N | tree | ns per particle-step | CPU s per orbit | one refresh, "
             "us per particle |" + (" Ir per particle-step |" if a.callgrind else ""),
             "|---|---|---|---|---|---|" + ("---|" if a.callgrind else "")]
    for row in rows:
        for name in ("baseline", "this"):
            r = row[name]
            lines.append(f"| {CASES[row['case']]['label']} | {row['N']} | {name} | "
                         f"{r['ns']:.1f} | {r['orbit_s']:.1f} | {r['kernel_us']:.2f} |"
                         + (f" {r['ir']:.1f} |" if a.callgrind else ""))
        b, t = row["baseline"], row["this"]
        lines.append(f"| | | this / baseline | {t['ns'] / b['ns']:.3f} | | "
                     f"{t['kernel_us'] / b['kernel_us']:.3f} |"
                     + (f" {t['ir'] / b['ir']:.3f} |" if a.callgrind else ""))
    if slopes:
        lines += ["", f"Cost per particle-step against N (square boxes at tau0 = 0.05, "
                  f"bench_scaling.py's patches, {a.slope_warmup} warm-up steps, best of 2, CPU "
                  "time; ns per particle-step):", "",
                  "| tree | gravity | " + " | ".join(f"N = {n}" for n in a.slope)
                  + " | log-log slope |", "|---|---|" + "---|" * (len(a.slope) + 1)]
        for (name, gravity), rows in slopes.items():
            lines.append(f"| {name} | {gravity} | "
                         + " | ".join(f"{r['cpu'] * 1e9:.1f}" for r in rows)
                         + f" | {slope(rows):.3f} |")
    print("\n".join(lines))
    if not a.no_write:
        write_section("Cut-off gravity: cost in a ring patch (bench_gravity_cutoff.py)",
                      "\n".join(lines))


if __name__ == "__main__":
    sys.path.insert(0, HERE)
    from _report import machine, write_section  # noqa: E402

    main()

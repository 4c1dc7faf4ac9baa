"""Where a step's wall time goes, per threaded region and per thread (issue 15).

Builds a profiling copy of the C library (``-DRP_PROFILE``: csrc/prof.h marks the start
and end of every threaded region of a ghill step on the calling thread, the entry and
end of the work inside it on each thread, and the serial spans between: REBOUND's
acceleration update, the list check/build, the exact operator's sweeps (threaded in
blocks from N = 8192), and what REBOUND and REBOUNDx run between two steps -- the
boundary wrap, the post- and pre-step operators).  The copy goes into a temporary
package next to the sources, so the library of the working tree is left as it is.  Then,
for each N, the bench_threads patch (T1 density, tau0 = 0.05 square box, ghill with the
exact contact operator, no gravity) is stepped with 1 and 2 threads in child processes,
alternating, and the medians over steps of every span are printed (us per step) with
each region's work on the calling thread ("main") and on the other one ("worker"), and
the time the calling thread waits for the worker at the region's end.

Wall time: needs an otherwise idle machine (run it through the machine's quiet
wrapper); the marks cost ~40 ns each, ~30 per step.

    python benchmarks/profile_regions.py [--sizes 14324 100000] [--steps 600] [--repeats 2]
        [--no-contacts] [--tau0 0.05] [--warmup 20] [--sweep-blocks-from N]
"""

from __future__ import annotations

import argparse
import glob
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

REGIONS = {1: "streaming start (copy x, z, vx, vz)", 2: "first drift (+ acceleration reset)",
           3: "contact copy loop (+ half kick)", 4: "free-flight rejection",
           5: "final kick + drift", 6: "streaming end (crossing sums)"}
SERIAL = {13: "acceleration update (REBOUNDx forces; REBOUND's reset if not own)",
          12: "neighbour-list check and builds",
          10: "exact operator's sweeps (blocks on the threads from N = 8192)"}
EV = np.dtype([("t", "f8"), ("id", "i4"), ("ph", "i4")])


def build(tmp: str) -> str:
    """A package copy with the profiling library; returns the directory for PYTHONPATH."""
    lib_dir, build_dir, pkg = (os.path.join(tmp, d) for d in ("lib", "build", "pkg"))
    env = dict(os.environ, CFLAGS=(os.environ.get("CFLAGS", "") + " -DRP_PROFILE").strip())
    subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "--build-lib", lib_dir,
                    "--build-temp", build_dir, "--force"], cwd=REPO, env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    shutil.copytree(os.path.join(REPO, "ringplug"), os.path.join(pkg, "ringplug"),
                    ignore=shutil.ignore_patterns("*.so", "__pycache__"))
    for so in glob.glob(os.path.join(lib_dir, "ringplug", "_libringplug*.so")):
        shutil.copy(so, os.path.join(pkg, "ringplug"))
    return pkg


def child(n: int, threads: int, steps: int, out: str, contacts: bool = True,
          tau0: float = 0.05, warmup: int = 20, blocks_from: int = -1) -> None:
    import ctypes

    import ringplug

    libs = glob.glob(os.path.join(os.path.dirname(ringplug.__file__), "_libringplug*.so"))
    lib = ctypes.CDLL(libs[0])
    if not hasattr(lib, "rp_prof_dump"):
        sys.exit("not a profiling build")
    side = math.sqrt(n * math.pi / tau0)
    p = ringplug.Patch(box="T1", N=n, box_x=side, box_y=side, dt=2.5, seed=1, progress=False)
    if not contacts:   # the drift alone: ghill's two loops, nothing serial of ringplug's
        p.contacts._rebx.remove_force(p.contacts._force)
    ringplug.set_threads(p.sim, threads)
    if contacts and blocks_from >= 0:
        p.contacts.sweep_blocks_from = blocks_from
    p.steps(warmup)
    lib.rp_prof_reset()
    p.steps(steps)
    lib.rp_prof_dump(out.encode())


def load(path: str) -> list[np.ndarray]:
    th = []
    with open(path, "rb") as f:
        for _ in range(4):
            k = int(np.frombuffer(f.read(8), "i8")[0])
            th.append(np.frombuffer(f.read(k * EV.itemsize), EV) if k else np.zeros(0, EV))
    return th


def spans(path: str) -> dict[str, float]:
    """Median over steps (us) of every span, from one run's marks."""
    th = load(path)
    e0, e1 = th[0], th[1]
    starts = e0["t"][(e0["id"] == 15) & (e0["ph"] == 0)]   # streaming start: a step's first mark
    n_steps = len(starts) - 1

    def per_step(t_a: np.ndarray, t_b: np.ndarray, at: np.ndarray) -> np.ndarray:
        out = np.zeros(n_steps)
        k = np.searchsorted(starts, at, side="right") - 1
        ok = (k >= 0) & (k < n_steps)
        np.add.at(out, k[ok], (t_b - t_a)[ok])
        return out

    def marks(ev: np.ndarray, rid: int, ph: int) -> np.ndarray:
        return ev["t"][(ev["id"] == rid) & (ev["ph"] == ph)]

    res = {"step (total)": np.median(np.diff(starts)), "step (mean)": np.mean(np.diff(starts))}
    region_wall = np.zeros(n_steps)
    for rid, name in REGIONS.items():
        b0, en0, d0, a0 = (marks(e0, rid, ph) for ph in (0, 1, 2, 3))
        w = per_step(b0, a0, b0)
        region_wall += w
        res[f"{name}: wall"] = np.median(w)
        res[f"{name}: main's work"] = np.median(per_step(en0, d0, en0))
        res[f"{name}: main waits at the end"] = np.median(per_step(d0, a0, d0))
        en1, d1 = marks(e1, rid, 1), marks(e1, rid, 2)
        if len(en1):
            m = min(len(en1), len(d1))
            res[f"{name}: worker's work"] = np.median(per_step(en1[:m], d1[:m], en1[:m]))
    serial = np.zeros(n_steps)
    for rid, name in SERIAL.items():
        s = per_step(marks(e0, rid, 0), marks(e0, rid, 3), marks(e0, rid, 0))
        serial += s
        res[name] = np.median(s)
        if rid == 12:   # builds are rare: their median is 0
            res[name + " (mean)"] = np.mean(s)
    # streaming end's last mark (14) to the next step's first (15): REBOUND's boundary
    # wrap, steps_done, heartbeat, REBOUNDx's post/pre operator walks
    end, nxt = marks(e0, 14, 0), starts[1:]
    m = min(len(end), len(nxt))
    between = per_step(end[:m], nxt[:m], end[:m])
    serial += between
    res["between steps: REBOUND's boundary wrap, operators' walks"] = np.median(between)
    res["all other serial spans"] = np.median(np.diff(starts) - region_wall - serial)
    return {k: v * 1e6 for k, v in res.items()}


def main() -> None:
    if len(sys.argv) == 10 and sys.argv[1] == "--child":
        child(int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5],
              sys.argv[6] == "contacts", float(sys.argv[7]), int(sys.argv[8]),
              int(sys.argv[9]))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[14324, 100000])
    ap.add_argument("--steps", type=int, default=600, help="steps at N = 14324 (fewer above)")
    ap.add_argument("--repeats", type=int, default=2, help="alternating runs per thread count")
    ap.add_argument("--no-contacts", action="store_true",
                    help="remove the contact force: ghill's drift and kick alone")
    ap.add_argument("--tau0", type=float, default=0.05,
                    help="optical depth of the square box (0.5 at N = 14324: "
                         "bench_throughput's 300 x 300 m box)")
    ap.add_argument("--warmup", type=int, default=20,
                    help="steps before the timed ones (the dense box settles over "
                         "thousands: its contacts and list grow)")
    ap.add_argument("--sweep-blocks-from", type=int, default=-1,
                    help="Contacts.sweep_blocks_from (default: the library's)")
    args = ap.parse_args()
    what = "drift" if args.no_contacts else "contacts"
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        pkg = build(tmp)
        print(f"profiling build: {time.perf_counter() - t0:.0f} s", flush=True)
        env = dict(os.environ, PYTHONPATH=pkg)
        for n in args.sizes:
            steps = max(50, int(args.steps * 14324 / n))
            runs: dict[int, list[dict[str, float]]] = {1: [], 2: []}
            for rep in range(args.repeats):
                for nt in (1, 2):
                    out = os.path.join(tmp, f"{n}_{nt}_{rep}.bin")
                    subprocess.run([sys.executable, os.path.abspath(__file__), "--child", str(n),
                                    str(nt), str(steps), out, what, str(args.tau0),
                                    str(args.warmup), str(args.sweep_blocks_from)],
                                   env=env, check=True,
                                   cwd=tmp)
                    runs[nt].append(spans(out))
            # the repeat with the shortest median step of each thread count
            best = {nt: min(rs, key=lambda d: d["step (total)"]) for nt, rs in runs.items()}
            print(f"\nN = {n}{' without contacts' if args.no_contacts else ''}, tau0 = "
                  f"{args.tau0:g}, {steps} steps after {args.warmup}, best of {args.repeats} "
                  "alternating runs (medians over steps, us "
                  "per step):\n")
            print("| span | 1 thread | 2 threads |\n|---|---|---|")
            keys = list(best[2].keys())
            for k in keys:
                one = best[1].get(k)
                print(f"| {k} | {'-' if one is None else f'{one:.1f}'} | {best[2][k]:.1f} |")
            print(f"\nspeed-up of the median step: "
                  f"{best[1]['step (total)'] / best[2]['step (total)']:.2f}", flush=True)


if __name__ == "__main__":
    main()

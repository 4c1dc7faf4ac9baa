"""Threads, cache order and large self-gravitating patches (issue 15), in one short run.

Parts (each timed in this process; wall time for thread scaling, which CPU time
cannot show, CPU time otherwise):

* ``threads``: the T1-density patch (tau0 = 0.05 square box; N = 14324 and
  1e5) and a dense one (tau0 = 0.5, --tau0), ghill with contacts, no gravity:
  particle-steps per wall second with 1 and 2 threads, alternating repeats: best
  over best of --repeats, and the median (quartiles) of each repeat's back-to-back
  pair, 2-thread rate over 1-thread rate (robust where the machine's speed drifts
  between repeats).  Target: the paired
  median of 2 threads >= 1.8x one.  Needs an otherwise idle machine.  Each window is
  bracketed by a probe of every CPU's speed (``_report.CpuProbe``: a pinned
  pure-Python loop on each CPU at once, 20 ms, after 50 ms asleep so that this
  process's spinning libgomp thread has gone to sleep); a pair counts as "both CPUs at full
  speed" when its three probes (before the 1-thread window, between, after the
  2-thread window) read within 15 % of one another on every CPU (the slowest reading
  >= 0.85 of the fastest: the CPUs equally fast and steady over the pair), and the
  median of those pairs is given beside the median of all (a host that slows one
  virtual CPU for seconds makes a 2-thread window time the host).
* ``ceiling`` (with ``threads``): the same patch stepped on one thread by one
  process alone, then by two processes at once (started together).  Two independent
  processes share nothing but the machine (its memory bandwidth, caches, a host's SMT
  sibling), so their speed-up is the most two threads of this code could reach on it.
  It is given two ways: the processes' particle-steps over the wall time until the
  last of them ends (the makespan, which is how a 2-thread run is timed: the target's
  like for like), and the sum of each process's own rate, which is higher whenever one
  process ends first and the other then runs alone (it is not the machine's two-core
  throughput).  The same for a pure-compute loop (no memory traffic) tells shared
  memory bandwidth (compute scales, ringplug does not) from shared cores (neither
  scales).
* ``versus``: the two side by side within seconds: each repeat times this process's
  patch on 1 thread, then on 2 threads, then two one-thread processes at once, back to
  back, and gives the median (quartiles) of the repeats' 2-thread / 1-thread and
  2-process / 1-thread ratios (makespan, and the summed rates) and of 2-thread /
  2-process (makespan).  ``threads`` and ``ceiling`` time minutes apart, and on a VM
  whose speed moves between minutes a gap between them may be the VM's.
* ``setup``: wall time of `ringplug.Patch` placing N = 1e6 particles (target < 10 s).
* ``tree``: the CPU cost of one refresh of REBOUND's tree against its ghost
  boxes (1 or 2 per side) and opening angle (0.5, 0.7, 1.0 rad), and of the
  cut-off gravity, at N = 1e5.
* ``large``: N = 1e6 at tau0 = 0.05 (7.9 km square box) and the paper's T2 box
  (3000 x 300 rp) filled at tau = 0.5 (N = 143,239), with the cut-off gravity
  and with REBOUND's tree (2 x 2 ghost boxes, opening angle 0.5 rad) refreshed
  every 50 steps: --large-steps
  steps (a multiple of 50), the refresh steps timed apart from the others, the
  cost per orbit extrapolated, and the peak memory of the process.

    python benchmarks/bench_threads.py [--quick]
        [--parts threads ceiling versus setup large tree orbit]

Results go to the section "Threads, cache order, large patches (bench_threads.py)"
of benchmarks/BENCHMARKS.md (not with --no-write).  Full run: ~7 min on an idle
2-core machine; --quick: ~2.5 min.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _report import CpuProbe, Timer, machine, median_quartiles, start_together, write_section  # noqa: E402

import ringplug  # noqa: E402

TAU0 = 0.05


def square(n: int, tau0: float = TAU0, **kw) -> ringplug.Patch:
    side = math.sqrt(n * math.pi / tau0)
    return ringplug.Patch(box="T1", N=n, box_x=side, box_y=side, dt=2.5, seed=1,
                          progress=False, **kw)


def thread_rates(p: ringplug.Patch, n: int, steps: int) -> dict[int, float]:
    """Particle-steps per wall second of ``steps`` steps on 1, then on 2 threads."""
    rate = {}
    for nt in (1, 2):
        ringplug.set_threads(p.sim, nt)
        with Timer() as t:
            p.steps(steps)
        rate[nt] = n * steps / t.wall
    return rate


EVEN = 0.85   # a pair's probes: the slowest reading >= this share of its fastest


def part_threads(sizes: list[int], steps_work: float, repeats: int,
                 tau0s: list[float]) -> list[str]:
    rows = ["| N | tau0 | 1 thread (particle-steps/s, wall) | 2 threads | speed-up, best over "
            "best | paired speed-up, median (quartiles) | pairs with both CPUs at full speed: "
            "median (quartiles) | a pair's slowest probe reading over its fastest "
            "| target >= 1.8 |",
            "|---|---|---|---|---|---|---|---|---|"]
    with CpuProbe() as probe:
        for tau0, n in ((t, n) for t in tau0s for n in sizes):
            p = square(n, tau0)
            steps = max(10, int(steps_work / n))
            p.steps(20)
            best = {1: 0.0, 2: 0.0}
            pairs, probes = [], []
            for _ in range(repeats):
                before = probe.rates()
                ringplug.set_threads(p.sim, 1)
                with Timer() as t1:
                    p.steps(steps)
                between = probe.rates()
                ringplug.set_threads(p.sim, 2)
                with Timer() as t2:
                    p.steps(steps)
                after = probe.rates()
                rate = {1: n * steps / t1.wall, 2: n * steps / t2.wall}
                for nt in (1, 2):
                    best[nt] = max(best[nt], rate[nt])
                pairs.append(rate[2] / rate[1])   # the two timings of one repeat, back to back
                probes.append(before + between + after)
            ratio = best[2] / best[1]
            share = [min(r) / max(r) for r in probes]
            clean = [x for x, f in zip(pairs, share, strict=True) if f >= EVEN]
            q1, med, q3 = np.percentile(pairs, [25, 50, 75])
            full = (f"{median_quartiles(clean)}, {len(clean)} of {len(pairs)}" if clean
                    else f"none of {len(pairs)}")
            print(f"threads N={n}, tau0={tau0}: 1 thread {best[1]:.3e}, 2 threads "
                  f"{best[2]:.3e} p-steps/s wall: x{ratio:.2f}; paired median x{med:.2f} "
                  f"(quartiles {q1:.2f}-{q3:.2f}, {len(pairs)} pairs); both CPUs at full "
                  f"speed: {full}; a pair's slowest probe over its fastest "
                  f"{min(share):.2f}-{max(share):.2f}", flush=True)
            verdict = "met" if med >= 1.8 else "not met"
            if clean:
                verdict += "; at full speed " + ("met" if np.median(clean) >= 1.8 else "not met")
            rows.append(f"| {n} | {tau0} | {best[1]:.3e} | {best[2]:.3e} | {ratio:.2f} | "
                        f"{med:.2f} ({q1:.2f}-{q3:.2f}) | {full} | {min(share):.2f}-"
                        f"{max(share):.2f} (median {np.median(share):.2f}) | {verdict} |")
    return rows


def child_rate(n: int, steps: int) -> None:
    """Child of the ceiling part: set up, say ready, wait for 'go', time, print."""
    p = square(n)
    ringplug.set_threads(p.sim, 1)
    p.steps(20)
    print("ready", flush=True)
    sys.stdin.readline()
    with Timer() as t:
        p.steps(steps)
    print(f"{n * steps / t.wall:.6e}", flush=True)


def child_busy() -> None:
    """Child of the ceiling part: a pure-compute loop (no memory traffic), timed."""
    print("ready", flush=True)
    sys.stdin.readline()
    with Timer() as t:
        x = 0
        for i in range(10_000_000):
            x += i ^ 3
    print(f"{1e7 / t.wall:.6e}", flush=True)


def rates_together(n: int, steps: int, k: int) -> tuple[float, float]:
    """Particle-steps per wall second of k single-thread processes run at once, each
    doing the same work (n = 0: loop iterations per second of the pure-compute loop):
    over the makespan (all the work over the wall time until the slowest process ends,
    k times the slowest rate), and summed over the processes' own rates."""
    cmd = [sys.executable, os.path.abspath(__file__), "--child-rate", str(n), str(steps)]
    if n == 0:
        cmd = [sys.executable, os.path.abspath(__file__), "--child-busy"]
    rates = [float(line) for line in start_together(cmd, k, dict(os.environ, OMP_NUM_THREADS="1"))]
    return k * min(rates), sum(rates)


def part_ceiling(sizes: list[int], steps_work: float, repeats: int) -> list[str]:
    rows = ["| N | 1 process (particle-steps/s, wall) | 2 processes at once, makespan | "
            "ceiling for 2 threads (makespan) | 2 processes, sum of own rates | its ratio |",
            "|---|---|---|---|---|---|"]
    for n in sizes:
        steps = max(10, int(steps_work / n))
        one = max(rates_together(n, steps, 1)[0] for _ in range(repeats))
        two = [rates_together(n, steps, 2) for _ in range(repeats)]
        span, summed = max(t[0] for t in two), max(t[1] for t in two)
        print(f"ceiling N={n}: 1 process {one:.3e}, 2 processes {span:.3e} p-steps/s over "
              f"the makespan: x{span / one:.2f} (summed own rates {summed:.3e}: "
              f"x{summed / one:.2f})", flush=True)
        rows.append(f"| {n} | {one:.3e} | {span:.3e} | {span / one:.2f} | {summed:.3e} | "
                    f"{summed / one:.2f} |")
    one = max(rates_together(0, 0, 1)[0] for _ in range(repeats))
    two = [rates_together(0, 0, 2) for _ in range(repeats)]
    span, summed = max(t[0] for t in two), max(t[1] for t in two)
    print(f"ceiling pure compute: 1 process {one:.3e}, 2 processes {span:.3e} iterations/s "
          f"over the makespan: x{span / one:.2f} (summed x{summed / one:.2f})", flush=True)
    rows.append(f"| pure compute (a Python loop, iterations/s) | {one:.3e} | {span:.3e} | "
                f"{span / one:.2f} | {summed:.3e} | {summed / one:.2f} |")
    return rows


def part_versus(sizes: list[int], steps_work: float, repeats: int) -> list[str]:
    rows = ["| N | 2 threads / 1 thread, paired median (quartiles) | 2 processes / 1 thread, "
            "makespan | 2 processes / 1 thread, summed own rates | 2 threads / 2 processes "
            "(makespan) | pairs |", "|---|---|---|---|---|---|"]
    for n in sizes:
        p = square(n)
        steps = max(10, int(steps_work / n))
        p.steps(20)
        thr, span, summed, both = [], [], [], []
        for _ in range(repeats):
            rate = thread_rates(p, n, steps)
            two = rates_together(n, steps, 2)   # started right after, the same steps each
            thr.append(rate[2] / rate[1])
            span.append(two[0] / rate[1])
            summed.append(two[1] / rate[1])
            both.append(rate[2] / two[0])
        med = [np.median(v) for v in (thr, span, summed, both)]
        print(f"versus N={n}: 2 threads / 1 x{med[0]:.2f}, 2 processes / 1 "
              f"x{med[1]:.2f} over the makespan (summed x{med[2]:.2f}), threads / "
              f"processes {med[3]:.2f} (medians of {repeats})", flush=True)
        rows.append(f"| {n} | " + " | ".join(median_quartiles(v) for v in (thr, span, summed, both))
                    + f" | {repeats} |")
    return rows


def part_setup(n: int) -> list[str]:
    with Timer() as t:
        p = square(n)
    print(f"setup N={p.sim.N}: {t.wall:.1f} s wall, {t.cpu:.1f} s CPU", flush=True)
    return [f"Set-up of N = {p.sim.N} (tau0 = {TAU0}): {t.wall:.1f} s wall ({t.cpu:.1f} s CPU); "
            f"target < 10 s: {'met' if t.wall < 10 else 'not met'}."]


def t2_filled(tau0: float, **kw) -> ringplug.Patch:
    """The paper's T2 box (3000 x 300 rp) filled at optical depth tau0."""
    return ringplug.Patch(box="T2", tau0=tau0, strip=3000.0, dt=2.5, seed=1, progress=False,
                          **kw)


def part_large(cases: list[tuple[str, int, float]], steps: int, threads: int) -> list[str]:
    rows = ["| box | N | gravity | s per step, refresh steps | s per step, others | "
            "CPU s per orbit (extrapolated) | peak RSS (GB) |", "|---|---|---|---|---|---|---|"]
    for label, n, tau0 in cases:
        for grav in ("cutoff", "tree"):
            kw = {"gravity": grav, "gravity_every": 50, "ghost_boxes": 2,
                  "opening_angle": 0.5, "threads": threads}
            p = t2_filled(tau0, **kw) if n == 0 else square(n, tau0, **kw)
            p.steps(1)   # the first refresh (and list build) outside the timing
            p.steps(49)
            t_ref = t_oth = 0.0
            done = 0
            while done < steps:
                with Timer() as t:
                    p.steps(1)          # steps_done % 50 == 0: the refresh step
                t_ref += t.cpu
                with Timer() as t:
                    p.steps(49)
                t_oth += t.cpu
                done += 50
            n_ref = steps // 50
            per_ref, per_oth = t_ref / n_ref, t_oth / (49 * n_ref)
            per_orbit = (p.period / 2.5) * (per_ref / 50 + per_oth * 49 / 50)
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6   # kB -> GB
            print(f"large {label} N={p.sim.N} {grav}: refresh step {per_ref:.3f} s, other "
                  f"steps {per_oth:.4f} s, {per_orbit:.0f} CPU s/orbit, peak RSS {rss:.2f} GB",
                  flush=True)
            rows.append(f"| {label} | {p.sim.N} | {grav} every 50 | {per_ref:.3f} | "
                        f"{per_oth:.4f} | {per_orbit:.0f} | {rss:.2f} |")
            del p
    return rows


def part_orbit(n: int, threads: int) -> list[str]:
    """One whole orbit (P/dt steps) of the square tau0 = 0.05 patch with the cut-off
    gravity every 50 steps, timed end to end (not extrapolated), with its peak memory."""
    p = square(n, TAU0, gravity="cutoff", gravity_every=50, threads=threads)
    steps = round(p.period / 2.5)
    with Timer() as t:
        p.steps(steps)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6   # kB -> GB
    print(f"orbit N={p.sim.N} cutoff, {threads} thread(s): {steps} steps, {t.cpu:.0f} CPU s, "
          f"{t.wall:.0f} s wall, peak RSS {rss:.2f} GB", flush=True)
    return ["| N | threads | steps (one orbit) | CPU s | wall s | peak RSS (GB) |",
            "|---|---|---|---|---|---|",
            f"| {p.sim.N} | {threads} | {steps} | {t.cpu:.0f} | {t.wall:.0f} | {rss:.2f} |"]


def part_tree(n: int, refreshes: int) -> list[str]:
    """CPU seconds of one gravity refresh of REBOUND's tree against its ghost boxes and
    opening angle, and of the cut-off gravity, at the same N (tau0 = 0.05)."""
    rows = ["| gravity | ghost boxes per side | opening angle (rad) | CPU s per refresh | "
            "per particle (us) |", "|---|---|---|---|---|"]
    settings = [("tree", 1, 0.5), ("tree", 2, 0.5), ("tree", 2, 0.7), ("tree", 2, 1.0),
                ("cutoff", 0, 0.0)]
    for grav, ghosts, theta in settings:
        kw = {"gravity": grav, "gravity_every": 1}
        if grav == "tree":
            kw.update(ghost_boxes=ghosts, opening_angle=theta)
        p = square(n, **kw)
        p.steps(1)
        with Timer() as t:
            p.steps(refreshes)   # gravity_every = 1: a refresh at every step
        q = square(n)
        q.steps(1)
        with Timer() as t0:
            q.steps(refreshes)
        per = max(t.cpu - t0.cpu, 0.0) / refreshes
        print(f"tree-params N={n} {grav} ghosts={ghosts} theta={theta}: {per:.3f} s per "
              "refresh", flush=True)
        rows.append(f"| {grav} | {ghosts if grav == 'tree' else '-'} | "
                    f"{theta if grav == 'tree' else '-'} | {per:.3f} | {per / n * 1e6:.2f} |")
    return rows


def main() -> None:
    if len(sys.argv) == 4 and sys.argv[1] == "--child-rate":
        child_rate(int(sys.argv[2]), int(sys.argv[3]))
        return
    if len(sys.argv) == 2 and sys.argv[1] == "--child-busy":
        child_busy()
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter timings, smaller boxes")
    ap.add_argument("--parts", nargs="+", default=["threads", "ceiling", "setup", "large", "tree"],
                    choices=["threads", "ceiling", "versus", "setup", "large", "tree",
                             "orbit"],
                    help="'orbit' (not in the default: ~10 CPU min) times a whole orbit "
                         "of N = 1e6 with the cut-off gravity")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--large-steps", type=int, default=None)
    ap.add_argument("--threads", type=int, default=1, help="threads of the 'large' part")
    ap.add_argument("--tau0", type=float, nargs="+", default=[TAU0, 0.5],
                    help="optical depths of the 'threads' part's boxes (0.5: dense, the "
                         "exact operator's sweeps in blocks on the threads)")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    repeats = args.repeats or (2 if args.quick else 3)
    where = machine(threads="threads as given in each table")
    out = [f"{where}; `python benchmarks/bench_threads.py"
           + (" --quick" if args.quick else "") + "`.", ""]
    t0 = time.perf_counter()
    if "threads" in args.parts:
        out += ["Thread scaling (ghill, contacts, no gravity, square boxes; wall time, "
                "alternating repeats, 20 steps after the set-up):", ""]
        out += part_threads([14324, 100000], 5e5 if args.quick else 3e6, repeats,
                            args.tau0) + [""]
    if "ceiling" in args.parts:
        out += ["What the machine allows two threads (one-thread processes, alone and two at "
                "once; wall time, over the makespan and summed):", ""]
        out += part_ceiling([14324, 100000], 5e5 if args.quick else 3e6, repeats) + [""]
    if "versus" in args.parts:
        out += ["Threads against processes within seconds (each repeat: 1 thread, 2 threads, "
                "two one-thread processes at once; wall time):", ""]
        out += part_versus([14324, 100000], 5e5 if args.quick else 3e6, repeats) + [""]
    if "setup" in args.parts:
        out += part_setup(300_000 if args.quick else 1_000_000) + [""]
    if "large" in args.parts:
        steps = args.large_steps or (50 if args.quick else 100)
        steps = max(50, steps // 50 * 50)
        # n = 0: the T2 box filled (N = 143,239 at tau0 = 0.5)
        cases = ([("square, tau0 = 0.5", 30_000, 0.5), ("square, tau0 = 0.05", 100_000, TAU0)]
                 if args.quick else
                 [("T2 filled, tau0 = 0.5", 0, 0.5), ("square, tau0 = 0.05", 1_000_000, TAU0)])
        out += [f"Large self-gravitating patches ({args.threads} thread(s), {steps} steps after "
                "50 of warm-up, gravity refreshed every 50 steps; CPU time; cost per orbit = "
                "P/dt steps at the measured mix):", ""]
        out += part_large(cases, steps, args.threads)
    if "tree" in args.parts:
        n = 30_000 if args.quick else 100_000
        out += ["", f"What a refresh costs (N = {n}, tau0 = 0.05, one thread; a step with the "
                "refresh minus a step without, CPU time):", ""]
        out += part_tree(n, 2 if args.quick else 3)
    if "orbit" in args.parts:
        n = 100_000 if args.quick else 1_000_000
        out += ["", f"One whole self-gravitating orbit (N = {n}, tau0 = 0.05 square box, "
                "cut-off gravity every 50 steps; set-up not included):", ""]
        out += part_orbit(n, args.threads)
    print(f"total {time.perf_counter() - t0:.0f} s wall", flush=True)
    text = "\n".join(out)
    if args.no_write:
        print(text)
    else:
        write_section("Threads, cache order, large patches (bench_threads.py)", text)


if __name__ == "__main__":
    main()

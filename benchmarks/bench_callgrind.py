"""Single-thread work of ringplug against stock REBOUND, and its memory traffic, in
instruction counts (valgrind), which do not depend on the load of a shared machine.

* ``ratio``: instructions (callgrind Ir) per particle-step inside REBOUND's
  ``reb_simulation_step`` of the T1 patch (dt = 2.5 s; N = 1432 at tau0 = 0.05 and
  N = 14324 at tau0 = 0.5 in the 300 x 300 m box, as bench_throughput.py), for
  ringplug (`Patch`: ghill, exact contact operator, streaming sums) and for stock
  REBOUND (sei, hard spheres with eps = 0.1 through a Python callback, collision
  search "tree" and "linetree"; the callback is counted, it is what stock REBOUND
  needs for a restitution below 1).  Each case runs twice under valgrind with S
  and 2S counted steps after the same warm-up; the difference divided by S N
  is the cost of a particle-step without set-up or warm-up.  Target (issue 15):
  stock / ringplug >= 60 at both N (instructions stand in for one-thread time).
* ``cache``: cachegrind's simulated last-level data misses (reads + writes) per
  particle-step at tau0 = 0.05, N = 1e4 .. 1e6, with the particles in placement
  order scrambled (as after many orbits) and with the cache-order re-sort
  (`Patch.sort`, as ``sort_every`` does from N = 1e4 on): the memory traffic
  that makes the cost per particle-step grow with N at a flat instruction count.

* ``serial``: the serial fraction of a two-thread step (tau0 = 0.05 square boxes,
  N = 14324 and 1e5, ghill, exact contacts, streaming sums, no gravity; and N =
  14324 with the cut-off gravity every 50 steps): callgrind with
  ``--separate-threads=yes`` under OMP_NUM_THREADS=2 and OMP_WAIT_POLICY=passive
  (a waiting thread sleeps, so it executes next to nothing), S and 2S steps after
  the same warm-up.  What the main thread executes beyond what the worker does
  is serial work (REBOUND's own loops, ringplug's serial sweeps and builds, load
  imbalance): the serial fraction is f = (T_main - T_worker)/(T_main + T_worker)
  and Amdahl's bound for two threads (T_main + T_worker)/T_main; also the share of
  the functions only the main thread runs (serial by construction, robust where a
  loop's schedule is dynamic).  The functions of the excess are listed.  Instructions
  are not time: memory traffic and the cost of waking a thread are not in them (see
  bench_threads.py's ceiling).

* ``reject``: the exact operator's free-flight rejection test run in ghill's copy loop
  (`Contacts.fold_rejection_from` = 0) against its separate pass, at N = 14324 and 1e5
  (and 1e6 without --quick): instructions and cachegrind's D1 misses per particle-step.

* ``fold``: the passes folded into ghill's loops (the streaming sums' start
  record and crossing test, `Streaming.fold`; the exact operator's copy loop,
  `Contacts.fold`; both the default) against the operators' own passes, i.e. the
  code before the folding: instructions and cachegrind's D1 / last-level data
  misses per particle-step at N = 1432, 14324 (and 1e5 without --quick), tau0 =
  0.05 square boxes, no gravity.

    python benchmarks/bench_callgrind.py [--quick] [--no-write]
        [--parts ratio cache serial fold reject]

Results: section "Instruction counts (bench_callgrind.py)" of BENCHMARKS.md.
Run time: --quick ~4 min, full ~12 min (valgrind runs 30-100x slower); serial
alone ~6 min.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

HERE = os.path.dirname(os.path.abspath(__file__))


def child(case: str, n: int, steps: int, warmup: int, sort: int) -> None:
    """Runs under valgrind: set up, warm up, then ``steps`` steps."""
    import numpy as np

    import ringplug

    if case.startswith("serial"):
        side = math.sqrt(n * math.pi / 0.05)
        kw = {"gravity": "cutoff", "gravity_every": 50} if case == "serial-cutoff" else {}
        p = ringplug.Patch(box="T1", N=n, box_x=side, box_y=side, dt=2.5, seed=1,
                           progress=False, threads=2, **kw)
        p.steps(warmup)
        p.steps(steps)
        return
    if case == "cache":
        side = math.sqrt(n * math.pi / 0.05)
        p = ringplug.Patch(box="T1", N=n, box_x=side, box_y=side, dt=2.5, seed=1,
                           sort_every=0, progress=False)
        sim = p.sim
        # scramble the order (a long run's state), keeping the contact memory empty
        xyz = np.empty((n, 3))
        v = np.empty((n, 3))
        sim.serialize_particle_data(xyz=xyz, vxvyvz=v)
        perm = np.random.default_rng(2).permutation(n)
        sim.set_serialized_particle_data(xyz=np.ascontiguousarray(xyz[perm]),
                                         vxvyvz=np.ascontiguousarray(v[perm]))
        if sort:
            p.sort()
        sim.steps(warmup)
        sim.steps(steps)
        return
    if case.startswith("reject"):   # reject-on / reject-off: the rejection test's fold
        side = math.sqrt(n * math.pi / 0.05)
        p = ringplug.Patch(box="T1", N=n, box_x=side, box_y=side, dt=2.5, seed=1,
                           progress=False)
        p.contacts.fold_rejection_from = 0 if case == "reject-on" else 2**62
        p.steps(warmup)
        p.sim.steps(steps)
        return
    if case.startswith("fold"):   # fold-on / fold-off: tau0 = 0.05 square boxes
        side = math.sqrt(n * math.pi / 0.05)
        p = ringplug.Patch(box="T1", N=n, box_x=side, box_y=side, dt=2.5, seed=1,
                           progress=False)
        p.streaming.fold = p.contacts.fold = case == "fold-on"
        p.sim.steps(warmup)
        p.sim.steps(steps)
        return
    # the default 300 x 300 m T1 box: tau0 = N pi / 300^2 (0.05 at N = 1432)
    p = ringplug.Patch(box="T1", N=n, dt=2.5, seed=1, progress=False)
    if case == "ringplug":
        sim = p.sim
    else:
        from bench_throughput import stock_sim

        sim, _ = stock_sim(p, case.split("-")[1], False)
    sim.steps(warmup)
    sim.steps(steps)


def valgrind(tool: str, case: str, n: int, steps: int, warmup: int, sort: int = 0) -> dict:
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "out")
        cmd = ["valgrind", f"--tool={tool}", f"--{tool}-out-file={out}"]
        if tool == "callgrind":
            cmd += ["--collect-atstart=no", "--toggle-collect=reb_simulation_step"]
        else:
            cmd += ["--cache-sim=yes"]
        cmd += [sys.executable, os.path.abspath(__file__), "--child", case, str(n), str(steps),
                str(warmup), str(sort)]
        subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=d)
        text = open(out).read()
    events = re.search(r"^events:\s*(.+)$", text, re.M).group(1).split()
    totals = re.search(r"^(?:summary|totals):\s*(.+)$", text, re.M).group(1).split()
    return dict(zip(events, map(int, totals), strict=False))


def thread_functions(path: str) -> dict[str, int]:
    """Exclusive instructions per function of one callgrind output file."""
    out = subprocess.run(["callgrind_annotate", "--inclusive=no", "--threshold=100",
                          "--auto=no", path], capture_output=True, text=True,
                         check=True).stdout
    funcs: dict[str, int] = {}
    for line in out.splitlines():
        m = re.match(r"\s*([\d,]+)\s+(?:\([^)]*\)\s+)?(\S.*)$", line)
        if not m or ":" not in m.group(2) or "PROGRAM TOTALS" in line:
            continue
        name = m.group(2).split(" [")[0].rsplit(":", 1)[-1]
        funcs[name] = funcs.get(name, 0) + int(m.group(1).replace(",", ""))
    return funcs


def threads_run(case: str, n: int, steps: int, warmup: int) -> list[dict[str, int]]:
    """Per-thread function counts (callgrind, two OpenMP threads, passive waits)."""
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "out")
        env = dict(os.environ, OMP_NUM_THREADS="2", OMP_WAIT_POLICY="passive")
        cmd = ["valgrind", "--tool=callgrind", "--separate-threads=yes",
               f"--callgrind-out-file={out}", sys.executable, os.path.abspath(__file__),
               "--child", case, str(n), str(steps), str(warmup), "0"]
        subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=d, env=env)
        files = sorted(f for f in os.listdir(d) if f.startswith("out-"))
        return [thread_functions(os.path.join(d, f)) for f in files]


def serial_fraction(case: str, n: int, steps: int, warmup: int) -> dict:
    """Main-thread and worker instructions per particle-step, the serial excess by
    function, from the difference of S and 2S steps."""
    a = threads_run(case, n, steps, warmup)
    b = threads_run(case, n, 2 * steps, warmup)
    per = []
    for fa, fb in zip(a, b, strict=True):
        diff = {k: (fb.get(k, 0) - fa.get(k, 0)) / (steps * n) for k in set(fa) | set(fb)}
        per.append(diff)
    per.sort(key=lambda d: -sum(d.values()))
    main_t, worker = per[0], per[1]    # the others (Python's helper threads) do ~nothing
    t_main, t_work = sum(main_t.values()), sum(worker.values())
    excess = {k: main_t.get(k, 0.0) - worker.get(k, 0.0) for k in set(main_t) | set(worker)}
    # Work only the main thread does (functions the worker never runs): serial by
    # construction.  main - worker adds the imbalance of the threaded loops, which for
    # a dynamic schedule (the cut-off gravity's strips) is valgrind's: it runs one
    # thread at a time, so the running one takes more chunks.
    only = sum(v for k, v in main_t.items() if abs(worker.get(k, 0.0)) < 1e-9 and v > 0)
    return {"main": t_main, "worker": t_work, "only": only,
            "f": (t_main - t_work) / (t_main + t_work), "bound": (t_main + t_work) / t_main,
            "f_only": only / (t_main + t_work),
            "excess": sorted(excess.items(), key=lambda kv: -kv[1])}


def per_step(tool: str, case: str, n: int, steps: int, warmup: int, key: str,
             sort: int = 0) -> float:
    a = valgrind(tool, case, n, steps, warmup, sort)
    b = valgrind(tool, case, n, 2 * steps, warmup, sort)
    keys = key.split("+")
    return sum(b[k] - a[k] for k in keys) / (steps * n)



def _counts(cases: tuple[str, ...], n: int, steps: int, warm: int,
            events: tuple[str, ...]) -> list[dict[str, float]]:
    """Per particle-step counts of each event for each case: instructions ("Ir") from
    callgrind, cache misses (any other event) from cachegrind."""
    return [{c: per_step("callgrind" if ev == "Ir" else "cachegrind", c, n, steps, warm, ev)
             for c in cases} for ev in events]

def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]),
              int(sys.argv[6]))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--parts", nargs="+", default=["ratio", "cache", "serial"],
                    choices=["ratio", "cache", "serial", "fold", "reject"])
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    from _report import machine, write_section

    import ringplug  # noqa: F401  (before reboundx, which machine() imports)

    lines = [machine() + "; valgrind " + subprocess.run(
        ["valgrind", "--version"], capture_output=True, text=True).stdout.strip() + ".", ""]
    if "ratio" in args.parts:
        lines += ["Instructions per particle-step (callgrind, inside reb_simulation_step; "
                  "difference of S and 2S steps after a warm-up):", "",
                  "| N | ringplug (ghill, exact contacts) | stock sei + tree | stock sei + "
                  "linetree | stock (faster) / ringplug | target >= 60 |",
                  "|---|---|---|---|---|---|"]
        for n in (1432, 14324):
            s_rp = 200 if n == 1432 else 40
            s_st = 10 if args.quick else 20
            if n != 1432:
                s_st = max(2, s_st // 5)
            warm = 100 if n == 1432 else 20
            rp = per_step("callgrind", "ringplug", n, s_rp, warm, "Ir")
            st = {c: per_step("callgrind", f"stock-{c}", n, s_st, 5, "Ir")
                  for c in ("tree", "linetree")}
            ratio = min(st.values()) / rp
            print(f"ratio N={n}: ringplug {rp:.0f} Ir, stock {st}, x{ratio:.1f}", flush=True)
            lines.append(f"| {n} | {rp:.0f} | {st['tree']:.0f} | {st['linetree']:.0f} | "
                         f"{ratio:.1f} | {'met' if ratio >= 60 else 'not met'} |")
        lines.append("")
    if "cache" in args.parts:
        sizes = [10_000, 100_000] if args.quick else [10_000, 100_000, 1_000_000]
        lines += ["Last-level data-cache misses per particle-step (cachegrind's simulated "
                  "caches, DLmr + DLmw; tau0 = 0.05 square boxes, ghill, contacts, no gravity; "
                  "order scrambled as after a long run, then as is or re-sorted):", "",
                  "| N | scrambled | re-sorted | instructions scrambled | re-sorted |",
                  "|---|---|---|---|---|"]
        for n in sizes:
            steps = max(2, 200_000 // n)
            row = {}
            for sort in (0, 1):
                a = valgrind("cachegrind", "cache", n, steps, 2, sort)
                b = valgrind("cachegrind", "cache", n, 2 * steps, 2, sort)
                miss = (b["DLmr"] + b["DLmw"] - a["DLmr"] - a["DLmw"]) / (steps * n)
                ir = (b["Ir"] - a["Ir"]) / (steps * n)
                row[sort] = (miss, ir)
            print(f"cache N={n}: misses {row[0][0]:.2f} -> {row[1][0]:.2f}, Ir {row[0][1]:.0f} "
                  f"-> {row[1][1]:.0f} per particle-step", flush=True)
            lines.append(f"| {n} | {row[0][0]:.2f} | {row[1][0]:.2f} | {row[0][1]:.0f} | "
                         f"{row[1][1]:.0f} |")
    if "serial" in args.parts:
        lines += ["", "Serial fraction of a two-thread step (callgrind --separate-threads=yes, "
                  "OMP_NUM_THREADS=2, OMP_WAIT_POLICY=passive; instructions per particle-step "
                  "of the main thread and of the worker; f = (main - worker)/(main + worker); "
                  "tau0 = 0.05 square boxes, ghill, exact contacts, streaming sums):", "",
                  "| case | N | main thread | worker | serial fraction f | Amdahl bound, "
                  "2 threads | main-thread-only functions: fraction | largest serial parts "
                  "(Ir per particle-step) |",
                  "|---|---|---|---|---|---|---|---|"]
        cases = [("no gravity", "serial", 14324, 100, 100),
                 ("cut-off gravity every 50", "serial-cutoff", 14324, 100, 100)]
        if not args.quick:
            cases.append(("no gravity", "serial", 100_000, 50, 20))
        for label, case, n, steps, warm in cases:
            r = serial_fraction(case, n, steps, warm)
            top = ", ".join(f"{k} {v:.1f}" for k, v in r["excess"][:6] if v > 0.3)
            print(f"serial {label} N={n}: main {r['main']:.1f}, worker {r['worker']:.1f} Ir "
                  f"per particle-step, f = {r['f']:.3f}, bound x{r['bound']:.2f}, main-only "
                  f"{r['only']:.1f} ({r['f_only']:.3f}); {top}", flush=True)
            lines.append(f"| {label} | {n} | {r['main']:.1f} | {r['worker']:.1f} | "
                         f"{r['f']:.3f} | {r['bound']:.2f} | {r['f_only']:.3f} | {top} |")
    if "fold" in args.parts:
        lines += ["", "Passes folded into ghill's loops (`Streaming.fold`, `Contacts.fold`) "
                  "against the operators' own passes (tau0 = 0.05 square boxes, ghill, exact "
                  "contacts, no gravity; per particle-step, difference of S and 2S steps; "
                  "callgrind Ir inside reb_simulation_step; cachegrind D1 and last-level "
                  "data misses, reads + writes, whole process):", "",
                  "| N | Ir folded | Ir operators | D1 misses folded | operators | LL misses "
                  "folded | operators |", "|---|---|---|---|---|---|---|"]
        for n in ((1432, 14324) if args.quick else (1432, 14324, 100_000)):
            steps, warm = (200, 100) if n == 1432 else ((40, 20) if n == 14324 else (6, 4))
            ir, d1, ll = _counts(("fold-on", "fold-off"), n, steps, warm,
                                 ("Ir", "D1mr+D1mw", "DLmr+DLmw"))
            print(f"fold N={n}: Ir {ir}, D1 misses {d1}, LL misses {ll}", flush=True)
            lines.append(f"| {n} | {ir['fold-on']:.1f} | {ir['fold-off']:.1f} | "
                         f"{d1['fold-on']:.2f} | {d1['fold-off']:.2f} | {ll['fold-on']:.2f} | "
                         f"{ll['fold-off']:.2f} |")
    if "reject" in args.parts:
        lines += ["", "The exact operator's rejection test in ghill's copy loop "
                  "(`Contacts.fold_rejection_from` 0) against its separate pass (tau0 = 0.05 "
                  "square boxes, ghill, exact contacts, no gravity, after the cache-order "
                  "sort; per particle-step, difference of S and 2S steps; callgrind Ir inside "
                  "reb_simulation_step, cachegrind D1 data misses, reads + writes):", "",
                  "| N | Ir folded | Ir separate | D1 misses folded | separate |",
                  "|---|---|---|---|---|"]
        for n in ((14324, 100_000) if args.quick else (14324, 100_000, 1_000_000)):
            steps, warm = (40, 20) if n == 14324 else ((6, 4) if n == 100_000 else (2, 2))
            ir, d1 = _counts(("reject-on", "reject-off"), n, steps, warm,
                             ("Ir", "D1mr+D1mw"))
            print(f"reject N={n}: Ir {ir}, D1 misses {d1}", flush=True)
            lines.append(f"| {n} | {ir['reject-on']:.1f} | {ir['reject-off']:.1f} | "
                         f"{d1['reject-on']:.2f} | {d1['reject-off']:.2f} |")
    text = "\n".join(lines)
    if args.no_write:
        print(text)
    else:
        write_section("Instruction counts (bench_callgrind.py)", text)


if __name__ == "__main__":
    main()

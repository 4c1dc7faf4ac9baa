"""What two cores of this machine give to small C kernels with nothing of ringplug in them.

Issue 15 asks two threads for 1.8x one.  Whether a shortfall is ringplug's or the
machine's needs the machine measured alone: this script compiles ``cores.c`` (next
to it; the system's C compiler with OpenMP) and times each kernel on 1 thread, on 2
threads of one process and as two one-thread processes started together, back to
back, ``--repeats`` times.  The speed-up of 2 threads or 2 processes is the work of
both over the wall time of the slower (as a 2-thread ringplug step is timed), over
the work of one alone; the tables give the median and quartiles over the repeats.
The kernels (cores.c says more):

* ``compute``: multiply-add chains, no memory traffic;
* ``stream``: read-modify-write of 128-byte records, each thread its own array, in
  L2 (7162 records, 0.9 MB) and beyond it (60,000 records, 7.7 MB);
* ``random``: pointer chases through 4 MB and 16 MB of one's own;
* ``halves``: one array of 14324 records (a T1 patch's particles), each thread its
  own half, a barrier after every pass: a parallel loop of a step;
* ``serial``: the same with thread 0 updating the whole array alone after each
  barrier (a serial pass between two parallel loops): the parallel pass's speed-up
  and the serial pass's time against one thread's whole pass (above 1: the lines
  the other core wrote come over from it);
* ``handoff``: one cache line passed between the two threads: ns per one-way hand-off
  (the cost of each line a thread reads after the other core wrote it).

Then the ``uneven`` count (``--uneven R`` runs each, 0: skipped): cores.c's ``drift``
kernel (ghill's step without contacts: two parallel regions per step over one array of
14324 records, the Hill flow's arithmetic) on two threads, 1500 steps, each run a fresh
process: R runs as the C program, and R runs called through ctypes from a Python process
that has imported ringplug and set up a `Patch` first (as a user's script would).  A run
is uneven when one thread's work per record in the first region exceeds the other's by
30 %: on the AMD VM of 2026-12-18 a ringplug thread was slow like that for a whole run in
part of the runs, and so was one of this kernel's, as the C program and from Python.

    python benchmarks/bench_cores.py [--repeats 5] [--uneven 15] [--no-write]

Results go to the section "Two cores with nothing of ringplug (bench_cores.py)" of
benchmarks/BENCHMARKS.md.  ~2 min on an idle 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _report import machine, start_together, write_section  # noqa: E402
from _report import median_quartiles as quartiles  # noqa: E402

import ringplug  # noqa: E402,F401  (first: machine() then imports rebound and reboundx)

HERE = os.path.dirname(os.path.abspath(__file__))

# (kernel, size, reps, label): reps for ~0.3 s per timing on the AMD machine
CASES = [("compute", 1_000_000, 60, "compute (multiply-add chains)"),
         ("stream", 7162, 30_000, "stream, own 0.9 MB (L2)"),
         ("stream", 60_000, 2_500, "stream, own 7.7 MB"),
         ("random", 65_536, 200, "random, own 4 MB"),
         ("random", 262_144, 10, "random, own 16 MB"),
         ("halves", 14_324, 15_000, "halves of one 1.8 MB array, a barrier per pass"),
         ("serial", 14_324, 5_000, "halves, then thread 0 alone over all")]


def build(tmp: str) -> tuple[str, str]:
    """Compile cores.c into tmp: the program and the shared library (main renamed
    cores_main) for ctypes; returns both paths."""
    cc = (sysconfig.get_config_var("CC") or "cc").split()[0]
    cc = shutil.which(cc) or shutil.which("cc") or "gcc"
    src = os.path.join(HERE, "cores.c")
    exe, lib = os.path.join(tmp, "cores"), os.path.join(tmp, "cores.so")
    flags = ["-O3", "-std=c99", "-fopenmp"]
    subprocess.run([cc, *flags, src, "-o", exe, "-lm"], check=True)
    subprocess.run([cc, *flags, "-fPIC", "-shared", "-Dmain=cores_main", src, "-o", lib, "-lm"],
                   check=True)
    return exe, lib


# A user's script: ringplug imported and a patch set up, then the drift kernel through
# ctypes (its printf goes to this process's stdout, flushed by the kernel).
IN_PYTHON = """
import ctypes, math, sys
import ringplug
n = 14324
side = math.sqrt(n * math.pi / 0.05)
ringplug.Patch(box="T1", N=n, box_x=side, box_y=side, dt=2.5, seed=1, progress=False)
args = [b"cores", b"drift", b"2", str(n).encode(), b"1500"]
argv = (ctypes.c_char_p * len(args))(*args)
sys.exit(ctypes.CDLL(sys.argv[1]).cores_main(len(args), argv))
"""


def uneven(exe: str, lib: str, runs: int) -> tuple[int, int, list[float], list[float]]:
    """Uneven two-thread runs of the drift kernel, as the C program and from Python,
    and each run's ratio of the slower thread's work to the faster's."""
    def ratio(out: str) -> float:
        a, b = (float(v) for v in out.split()[:2])
        return max(a, b) / min(a, b)

    c_runs = [ratio(subprocess.run([exe, "drift", "2", "14324", "1500"], check=True,
                                   capture_output=True, text=True).stdout)
              for _ in range(runs)]
    py_runs = [ratio(subprocess.run([sys.executable, "-c", IN_PYTHON, lib], check=True,
                                    capture_output=True, text=True).stdout)
               for _ in range(runs)]
    return (sum(r > 1.3 for r in c_runs), sum(r > 1.3 for r in py_runs), c_runs, py_runs)


def one_process(exe: str, kernel: str, threads: int, size: int, reps: int) -> list[float]:
    """Per-thread ns per unit of one process (for 'serial': the parallel pass's, then
    thread 0's serial pass as the last number)."""
    out = subprocess.run([exe, kernel, str(threads), str(size), str(reps)], check=True,
                         capture_output=True, text=True).stdout.split()
    vals = [float(v) for v in out]
    if kernel == "serial":
        return [vals[0], vals[2], vals[1]] if threads == 2 else [vals[0], vals[1]]
    return vals


def two_processes(exe: str, kernel: str, size: int, reps: int) -> list[float]:
    """ns per unit of each of two one-thread processes whose timed parts start together."""
    lines = start_together([exe, kernel, "1", str(size), str(reps), "wait"], 2)
    return [float(line.split()[0]) for line in lines]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--uneven", type=int, default=15, help="runs of each kind (0: skip)")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    rows = ["| kernel | 1 thread (ns per unit) | 2 threads / 1, median (quartiles) | "
            "2 processes / 1 | 2 threads / 2 processes |", "|---|---|---|---|---|"]
    serial_rows = []
    with tempfile.TemporaryDirectory() as tmp:
        exe, lib = build(tmp)
        hand = [one_process(exe, "handoff", 2, 1_000_000, 1)[0] for _ in range(args.repeats)]
        print(f"handoff: {quartiles(hand)} ns per one-way hand-off", flush=True)
        for kernel, size, reps, label in CASES:
            one, thr, proc, both, ser = [], [], [], [], []
            for _ in range(args.repeats):
                t1 = one_process(exe, kernel, 1, size, reps)[0]
                t2 = one_process(exe, kernel, 2, size, reps)
                tp = two_processes(exe, kernel, size, reps)
                one.append(t1)
                # the units of both over the slower one's wall time
                thr.append(2 * t1 / max(t2[:2]))
                proc.append(2 * t1 / max(tp))
                both.append(max(tp) / max(t2[:2]))
                if kernel == "serial":
                    ser.append(t2[2] / t1)
            print(f"{label}: 1 thread {np.median(one):.3g} ns; 2 threads x{quartiles(thr)}, "
                  f"2 processes x{quartiles(proc)}, threads / processes {quartiles(both)}",
                  flush=True)
            rows.append(f"| {label} | {np.median(one):.3g} | {quartiles(thr)} | "
                        f"{quartiles(proc)} | {quartiles(both)} |")
            if ser:
                print(f"  serial pass after the parallel one: {quartiles(ser)} x one thread's "
                      "whole pass", flush=True)
                serial_rows.append(f"Thread 0's serial pass over the whole array right after "
                                   f"the parallel halves: {quartiles(ser)} x the time of one "
                                   "thread's pass (median, quartiles).")
        if args.uneven > 0:
            k_c, k_py, c_runs, py_runs = uneven(exe, lib, args.uneven)
            line = (f"Uneven two-thread runs of the drift kernel (one thread's work > 1.3 x the "
                    f"other's, 1500 steps, a fresh process each): as the C program {k_c} of "
                    f"{args.uneven} (slower / faster thread: median {np.median(c_runs):.2f}, "
                    f"largest {max(c_runs):.2f}); called from Python after ringplug's set-up "
                    f"{k_py} of {args.uneven} (median {np.median(py_runs):.2f}, largest "
                    f"{max(py_runs):.2f}).")
            print(line, flush=True)
            serial_rows += ["", line]
    body = [f"{machine(threads='1 and 2 threads')}; `python benchmarks/bench_cores.py "
            f"--repeats {args.repeats}`.", "",
            f"One-way hand-off of a cache line between the two cores: {quartiles(hand)} ns "
            "(median, quartiles).", "", *rows, "", *serial_rows]
    text = "\n".join(body)
    print(text)
    if not args.no_write:
        write_section("Two cores with nothing of ringplug (bench_cores.py)", text)


if __name__ == "__main__":
    main()

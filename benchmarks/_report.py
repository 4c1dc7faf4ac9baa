"""Shared helpers of the issue-7 benchmark scripts: timing and BENCHMARKS.md sections.

Each script owns one or more sections of benchmarks/BENCHMARKS.md, each keyed by
its ``## `` heading; `write_section` replaces that section (or appends it) and
leaves every other section alone.  The file is read, edited and written under an
exclusive ``flock`` so that two scripts (or two developers) writing at the same
time do not lose each other's sections (the lock is taken on the benchmarks/
directory itself, so no lock file is left behind).
"""

from __future__ import annotations

import fcntl
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Callable

HERE = os.path.dirname(os.path.abspath(__file__))
MARKDOWN = os.path.join(HERE, "BENCHMARKS.md")


def write_section(title: str, body: str, path: str = MARKDOWN) -> None:
    """Replace (or append) the section headed ``## title`` of ``path`` with ``body``."""
    heading = "## " + title
    section = heading + "\n\n" + body.strip("\n") + "\n"
    fd = os.open(os.path.dirname(os.path.abspath(path)), os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        text = open(path).read() if os.path.exists(path) else "# Benchmarks\n"
        pattern = re.compile(r"^" + re.escape(heading) + r"\n.*?(?=^## |\Z)", re.S | re.M)
        if pattern.search(text):
            text = pattern.sub(lambda _m: section + "\n", text, count=1).rstrip("\n") + "\n"
        else:
            text = text.rstrip("\n") + "\n\n" + section
        tmp = path + ".tmp"
        with open(tmp, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    finally:
        os.close(fd)   # releases the lock


def machine(threads: str = "one thread") -> str:
    """One line naming this machine, its load, the threads used and the software versions."""
    import rebound
    import reboundx

    import ringplug

    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo")
                   if line.startswith("model name"))
    except (OSError, StopIteration):
        cpu = platform.processor() or "unknown CPU"
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    try:
        rev = subprocess.run(["git", "-C", HERE, "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        rev = "?"
    return (f"{time.strftime('%Y-%m-%d %H:%M')}, {cpu}, {os.cpu_count()} cores, load average "
            f"{load:.1f} at start, {threads}; ringplug {ringplug.__version__} (git {rev}), "
            f"REBOUND {rebound.__version__}, REBOUNDx {reboundx.__version__}")


class Timer:
    """Wall and CPU time of a block (``with Timer() as t: ...; t.wall, t.cpu``).

    On this shared 2-core machine other processes steal cycles: the process's CPU
    time is the better measure of the work done, the wall time what a user waits.
    """

    def __enter__(self) -> Timer:
        self._w = time.perf_counter()
        self._c = time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall = time.perf_counter() - self._w
        self.cpu = time.process_time() - self._c


def start_together(cmd: list[str], k: int, env: dict[str, str] | None = None) -> list[str]:
    """Run k copies of ``cmd`` whose timed parts start together: each prints "ready"
    after its set-up and waits for a line on stdin; once all are ready each gets "go".
    Returns each copy's next output line (its result), in start order."""
    procs = [subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                              env=env) for _ in range(k)]
    for q in procs:
        if q.stdout.readline().strip() != "ready":
            raise RuntimeError(f"{' '.join(cmd)}: no 'ready'")
    for q in procs:
        q.stdin.write("go\n")
        q.stdin.flush()
    lines = []
    for q in procs:
        lines.append(q.stdout.readline())
        q.wait()
    return lines


# The child of CpuProbe: pinned to one CPU, idle on its stdin; on each line it runs a
# pure-Python loop for the given seconds and prints its iterations per second.
_PROBE = """
import os, sys, time
os.sched_setaffinity(0, {int(sys.argv[1])})
T = float(sys.argv[2])
print("ready", flush=True)
for _ in sys.stdin:
    n, t0 = 0, time.perf_counter()
    while True:
        for _ in range(200):
            pass
        n += 200
        t = time.perf_counter()
        if t - t0 >= T:
            break
    print(n / (t - t0), flush=True)
"""


class CpuProbe:
    """How fast each CPU of this machine runs right now.

    On a virtual machine the host can give a virtual CPU a fraction of a core for
    seconds at a time (on the 2-vCPU AMD VM of 2026-12-18 a pinned C loop ran at
    25-80 % of the other CPU's speed on one of them for seconds, then the other way):
    a two-thread timing taken then measures the host, not the code.  One process per
    CPU, pinned to it, waits on a pipe; `rates` has all of them run a pure-Python loop
    for ``seconds`` at the same time and returns each one's iterations per second, in
    CPU order.  Idle between calls (a blocking read): it costs the timings nothing.
    """

    def __init__(self, seconds: float = 0.02) -> None:
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else [0]
        self.cpus = cpus
        self._procs = [subprocess.Popen([sys.executable, "-c", _PROBE, str(c), str(seconds)],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        text=True) for c in cpus]
        for q in self._procs:
            if q.stdout.readline().strip() != "ready":
                raise RuntimeError("CpuProbe: a probe process did not start")

    def rates(self, settle: float = 0.05) -> list[float]:
        """Each CPU's loop iterations per second, all CPUs busy at once, after
        ``settle`` seconds of sleep (a libgomp thread of the caller's last parallel
        region spins ~10-15 ms before it sleeps, and would take a probe's CPU)."""
        time.sleep(settle)
        for q in self._procs:
            q.stdin.write("go\n")
            q.stdin.flush()
        return [float(q.stdout.readline()) for q in self._procs]

    def close(self) -> None:
        for q in self._procs:
            q.stdin.close()
            q.wait()

    def __enter__(self) -> CpuProbe:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def median_quartiles(values: list[float]) -> str:
    """"median (lower quartile-upper quartile)", two decimals."""
    import numpy as np

    q1, med, q3 = np.percentile(values, [25, 50, 75])
    return f"{med:.2f} ({q1:.2f}-{q3:.2f})"


def best_rate(fn: Callable[[], float], repeats: int) -> tuple[float, float]:
    """Run ``fn`` (returns work units done) ``repeats`` times; best units per wall
    second and per CPU second."""
    best_w = best_c = 0.0
    for _ in range(repeats):
        with Timer() as t:
            work = fn()
        best_w = max(best_w, work / t.wall)
        best_c = max(best_c, work / max(t.cpu, 1e-9))
    return best_w, best_c


class Restitution:
    """Constant coefficient of restitution for REBOUND, counting its calls."""

    def __init__(self, eps: float) -> None:
        self.eps = eps
        self.calls = 0

    def __call__(self, sim_pointer: object, v: float) -> float:
        self.calls += 1
        return self.eps

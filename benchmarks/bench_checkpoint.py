"""Cost of one checkpoint against the length of the run behind it.

A patch of N particles is given the outputs and snapshots of a run of ``n`` outputs
at the default cadences (an output every 1/4 orbit, a snapshot every 5 orbits = 20
outputs), its run file is written, and then one more output is recorded and one
checkpoint (`Patch.save`) timed: wall time (it is mostly file I/O) and CPU time
(time.process_time), the best of ``--repeat``.  The same script runs against
older ringplug versions (which rewrote the whole file at each checkpoint), so the
numbers of two versions come from one script::

    python benchmarks/bench_checkpoint.py                  # N = 1432 and 1e5, n = 10, 1000
    /ref/.venv/bin/python benchmarks/bench_checkpoint.py   # the same for another checkout

The outputs are copies of one measurement and the snapshots copies of the initial
particles (their values do not change the cost: the snapshots are compressed, so
real ones cost somewhat more to compress than these repeated rows).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time


def _patch(n_particles: int):
    from ringplug.patch import Patch

    side = 300.0 * math.sqrt(n_particles / 1432.0)  # tau0 = 0.05 as the paper's T1
    side = 50.0 * max(1, round(side / 50.0))
    return Patch(N=n_particles, box_x=side, box_y=side, progress=False, orbits=1000.0)


def _fill(p, n_out: int, n_snap: int) -> None:
    m = p.measure()
    rec = p.history
    if hasattr(rec, "record"):  # the recorder (growable arrays)
        for _ in range(n_out):
            rec.record(m)
        for _ in range(n_snap):
            p._take_snapshot()
    else:  # before the recorder: dict of arrays
        for _ in range(n_out):
            p._record(m)
        for _ in range(n_snap):
            p._snapshot()


def _one_more(p) -> None:
    p.sim.steps(1)
    m = p.measure()
    if hasattr(p.history, "record"):
        p.history.record(m)
    else:
        p._record(m)


def bench(n_particles: int, n_out: int, repeat: int, d: str) -> dict[str, float]:
    p = _patch(n_particles)
    n_snap = n_out // 20 + 1
    _fill(p, n_out, n_snap)
    path = os.path.join(d, f"ck-{n_particles}-{n_out}.h5")
    p.save(path)  # the file as the run has written it so far
    wall, cpu = [], []
    for _ in range(repeat):
        _one_more(p)
        w0, c0 = time.perf_counter(), time.process_time()
        p.save(path)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    size = os.path.getsize(path)
    os.remove(path)
    return {"N": n_particles, "outputs": n_out, "snapshots": n_snap, "wall_s": min(wall),
            "cpu_s": min(cpu), "file_MB": size / 1e6}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=float, nargs="+", default=[1432, 1e5])
    ap.add_argument("--outputs", type=int, nargs="+", default=[10, 1000])
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    import ringplug

    print(f"ringplug {ringplug.__version__} from {os.path.dirname(ringplug.__file__)}")
    print(f"{'N':>8} {'outputs':>8} {'snapshots':>9} {'wall (s)':>9} {'CPU (s)':>8} "
          f"{'file (MB)':>9}")
    with tempfile.TemporaryDirectory() as d:
        for n in a.N:
            for k in a.outputs:
                r = bench(int(n), k, a.repeat, d)
                print(f"{r['N']:>8} {r['outputs']:>8} {r['snapshots']:>9} {r['wall_s']:>9.4f} "
                      f"{r['cpu_s']:>8.4f} {r['file_MB']:>9.2f}", flush=True)


if __name__ == "__main__":
    main()

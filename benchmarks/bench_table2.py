"""Wall time of the paper's full Table 2 T1 non-gravitating run.

1432 particles of radius 1 m (tau0 = 0.05) in the 300 x 300 rp T1 box around a
spherical Saturn at 100,000 km, eps_n = 0.1, dt = 2.5 s, 2.5e7 s = 1e7 steps,
no self-gravity, run through the ordinary driver (`ringplug.Patch.run`: a
measurement every 1/4 orbit, snapshots and checkpoints every 5 orbits, one HDF5
run file).  Target (issue 7): under 15 minutes on one core of this machine;
stock REBOUND would need about 4.5 hours at its measured 8.7e5 particle-steps/s.

    python benchmarks/bench_table2.py [--quick] [--out run.h5]

``--quick`` runs 1/100 of the length (1e5 steps) and extrapolates.  The result
is written to the section "Full Table 2 T1 run" of benchmarks/BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _report import Timer, machine, write_section  # noqa: E402

import ringplug  # noqa: E402

T_END = 2.5e7        # s (paper Table 2)
DT = 2.5             # s
# particle-steps/s of stock REBOUND, non-gravitating T1 (bench_throughput.py, BENCHMARKS.md)
STOCK_RATE = 8.7e5
TARGET_S = 15 * 60.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1e5 steps, extrapolated")
    ap.add_argument("--out", default=None, help="HDF5 run file (default: a temporary file)")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    t_end = T_END / 100 if args.quick else T_END
    where = machine()
    with tempfile.TemporaryDirectory() as d:
        out = args.out or os.path.join(d, "table2.h5")
        with Timer() as setup:
            p = ringplug.Patch(box="T1", tau0=0.05, gravity="none", dt=DT, t_end=t_end,
                               seed=args.seed)
        with Timer() as t:
            summary = p.run(out, progress=sys.stderr.isatty(), overwrite=True)
        size = os.path.getsize(out)
    steps = p.sim.steps_done
    N = p.sim.N
    scale = T_END / DT / steps
    wall, cpu = t.wall * scale, t.cpu * scale
    rate_w, rate_c = N * steps / t.wall, N * steps / t.cpu
    stock_h = N * T_END / DT / STOCK_RATE / 3600
    verdict = "met" if wall < TARGET_S else "not met"
    print(f"{steps} steps of {N} particles: wall {t.wall:.1f} s, cpu {t.cpu:.1f} s "
          f"({rate_w:.3e} particle-steps/s wall, {rate_c:.3e} cpu); full run "
          f"{wall / 60:.1f} min wall ({verdict}), set-up {setup.wall:.1f} s")
    lines = [
        f"{'Extrapolated from 1e5 steps (--quick)' if args.quick else 'Measured'}: the paper's "
        "Table 2 T1 non-gravitating run, N = 1432 (tau0 = 0.05), 300 x 300 m shear box, "
        "spherical Saturn at 100,000 km, eps_n = 0.1, t_contact = P/1000 = 32.3 s, dt = 2.5 s, "
        f"t_end = 2.5e7 s, through `Patch.run` (measurement every 1/4 orbit, HDF5 file of "
        f"{size / 1e6:.1f} MB with checkpoints every 5 orbits). {where}.",
        "",
        "| steps | wall (min) | CPU (min) | particle-steps/s (wall) | particle-steps/s (CPU) |"
        " stock REBOUND estimate (h) | target < 15 min |",
        "|---|---|---|---|---|---|---|",
        f"| {steps:.4g} | {wall / 60:.1f} | {cpu / 60:.1f} | {rate_w:.3e} | {rate_c:.3e} |"
        f" {stock_h:.1f} | {verdict} |",
        "",
        f"Steady state: {summary['steady']} ({summary['steady_reason']}); "
        f"T_g = {summary['T_g_mean']:.3e} +- {summary['T_g_err']:.1e} m^2/s^2, "
        f"t_v = {summary['t_v_mean']:.3f} +- {summary['t_v_err']:.3f} rp, "
        f"omega_c = {summary['omega_c_mean']:.3e} +- {summary['omega_c_err']:.1e} 1/s, "
        f"largest overlap {p.contacts.max_overlap:.3g} min(Ri, Rj), "
        f"|u|, |w| at the end {abs(p.history.timeseries['u'][-1]):.1e}, "
        f"{abs(p.history.timeseries['w'][-1]):.1e} m/s.",
    ]
    write_section("Full Table 2 T1 run (bench_table2.py)", "\n".join(lines))


if __name__ == "__main__":
    main()

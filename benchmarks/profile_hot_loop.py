"""Instruction profile of ringplug's hot loop with valgrind's callgrind.

Instruction counts (Ir) are repeatable to a fraction of a per cent on this noisy
shared machine, where wall-clock timings scatter by tens of per cent.  The script
runs itself under

    valgrind --tool=callgrind --collect-atstart=no --toggle-collect=reb_simulation_step

so only the integration steps are counted (not Python start-up, imports or the
set-up), for three cases of the paper's T1 patch at dt = 2.5 s: ghill and rk4
without gravity (N = 1432), and ghill with the cut-off gravity refreshed every
50 steps.  Each case is warmed up for 1000 steps outside the collection and then
profiled for --steps steps.  The per-function inclusive/exclusive counts per
particle-step are written to the section "Profile of the hot loop" of
benchmarks/BENCHMARKS.md (the raw callgrind files are left in --keep DIR if given).

    python benchmarks/profile_hot_loop.py [--quick] [--steps 1000] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

CASES = {
    "ghill": {"integrator": "ghill", "gravity": "none"},
    "rk4": {"integrator": "rk4", "gravity": "none"},
    "ghill-cutoff50": {"integrator": "ghill", "gravity": "cutoff", "gravity_every": 50},
    # the same density in a box 8.4 times wider (bench_scaling.py's largest N): do the
    # instructions per particle-step grow with N, or only the time (memory)?
    "ghill-N100000": {"integrator": "ghill", "gravity": "none", "N": 100_000},
}


def case_steps(case: str, steps: int) -> int:
    """Profiled steps of a case: the same particle-steps as ``steps`` at N = 1432."""
    n = CASES[case].get("N", 1432)
    return max(10, steps * 1432 // n)


def child(case: str, steps: int, warmup: int) -> None:
    """Runs under valgrind: set up, warm up (not collected), then the profiled steps."""
    import ringplug

    kw = dict(CASES[case])
    if "N" in kw:
        side = (kw["N"] * 3.141592653589793 / 0.05) ** 0.5
        kw.update(box_x=side, box_y=side)
    p = ringplug.Patch(box="T1", tau0=0.05, dt=2.5, seed=1, **kw)
    p.sim.steps(warmup)           # collected too (reb_simulation_step): subtracted below
    print(f"MARK warmup-done N={p.sim.N}", flush=True)
    p.sim.steps(steps)


def annotate(path: str) -> tuple[int, list[tuple[int, int, str]]]:
    """Total Ir and (exclusive, inclusive, function) rows from a callgrind file."""
    ex = subprocess.run(["callgrind_annotate", "--auto=no", "--threshold=99.9", path],
                        capture_output=True, text=True, check=True).stdout
    inc = subprocess.run(["callgrind_annotate", "--auto=no", "--inclusive=yes",
                          "--threshold=99.9", path],
                         capture_output=True, text=True, check=True).stdout
    total = int(re.search(r"^\s*([\d,]+)\s+\(100\.0%\)\s+PROGRAM TOTALS", ex, re.M)
                .group(1).replace(",", ""))

    def rows(text: str) -> dict[str, int]:
        out = {}
        for m in re.finditer(r"^\s*([\d,]+)\s+\([\s\d.]+%\)\s+(\S.*?)\s*$", text, re.M):
            name = m.group(2)
            if "PROGRAM TOTALS" in name:
                continue
            # "/path/to/file.c:function [/path/lib.so]" -> "file.c:function"
            name = name.split(" [")[0]
            if ":" in name:
                path_part, func = name.rsplit(":", 1)
                name = f"{os.path.basename(path_part)}:{func}"
            out[name] = out.get(name, 0) + int(m.group(1).replace(",", ""))
        return out

    e, i = rows(ex), rows(inc)
    table = [(e.get(f, 0), i.get(f, 0), f) for f in set(e) | set(i)]
    table.sort(key=lambda r: -r[0])
    return total, table


def profile(case: str, steps: int, warmup: int, outdir: str, reuse: bool = False) -> dict:
    steps = case_steps(case, steps)
    warmup = case_steps(case, warmup)
    out = {}
    for n, label in ((warmup, "warmup"), (warmup + steps, "total")):
        path = os.path.join(outdir, f"callgrind.{case}.{label}")
        if reuse and os.path.exists(path) and os.path.exists(path + ".N"):
            n_part = int(open(path + ".N").read())
            out[label] = annotate(path)
            continue
        cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={path}",
               "--collect-atstart=no", "--toggle-collect=reb_simulation_step",
               sys.executable, os.path.abspath(__file__), "--child", case,
               "--steps", str(n - warmup), "--warmup", str(warmup)]
        res = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if res.returncode != 0:
            raise RuntimeError(f"valgrind failed for {case}: {res.stderr[-2000:]}")
        n_part = int(re.search(r"MARK warmup-done N=(\d+)", res.stdout).group(1))
        with open(path + ".N", "w") as fh:
            fh.write(str(n_part))
        out[label] = annotate(path)
    # The profiled steps alone: the total run minus the warm-up-only run.
    t_tot, rows_tot = out["total"]
    t_w, rows_w = out["warmup"]
    w = {f: (e, i) for e, i, f in rows_w}
    rows = [(e - w.get(f, (0, 0))[0], i - w.get(f, (0, 0))[1], f) for e, i, f in rows_tot]
    rows.sort(key=lambda r: -r[0])
    return {"case": case, "N": n_part, "steps": steps, "total": t_tot - t_w, "rows": rows}


CATEGORIES = ("contacts", "integrator", "gravity", "streaming", "REBOUND", "REBOUNDx", "libc",
              "other")


def category(func: str) -> str:
    """Which part of a step a profiled function belongs to."""
    f = func.split(":")[0]
    if f in ("contact.c", "grid.c", "grid.h"):
        return "contacts"
    if f in ("hill.c", "ringplug.h"):      # ringplug.h: the inlined Hill acceleration
        return "integrator"
    if f in ("gravity.c", "dgrid.h") or "gravity" in func:
        return "gravity"
    if f == "streaming.c":
        return "streaming"
    if "rebx" in func or f in ("rebx_force.c", "core.c", "linkedlist.c"):
        return "REBOUNDx"
    if f.startswith(("mem", "str", "s_", "e_")) or "libc" in func or f.endswith(".S"):
        return "libc"
    if f.endswith(".c"):
        return "REBOUND"
    return "other"


def categorise(rows: list[tuple[int, int, str]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for e, _i, f in rows:
        c = category(f)
        out[c] = out.get(c, 0) + e
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--warmup", type=int, default=1000)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--keep", default=None, help="directory to keep the callgrind files in")
    ap.add_argument("--reuse", action="store_true",
                    help="annotate the callgrind files already in --keep instead of running")
    ap.add_argument("--title", default="Profile of the hot loop (profile_hot_loop.py)")
    ap.add_argument("--markdown", default=None,
                    help="file to write the section to (default benchmarks/BENCHMARKS.md)")
    args = ap.parse_args()
    if args.child:
        child(args.child, args.steps, args.warmup)
        return
    from _report import machine, write_section

    steps = args.steps or (200 if args.quick else 1000)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        outdir = args.keep or tmp
        os.makedirs(outdir, exist_ok=True)
        for case in args.cases:
            r = profile(case, steps, args.warmup, outdir, args.reuse)
            results.append(r)
            ps = r["N"] * r["steps"]
            print(f"{case}: {r['total'] / ps:.1f} Ir per particle-step", flush=True)
            for e, _i, f in r["rows"][:12]:
                print(f"   {e / ps:9.2f} self  {f}  [{category(f)}]")
    lines = [
        "valgrind --tool=callgrind, instructions (Ir) counted inside REBOUND's "
        f"reb_simulation_step only, {steps} steps after a {args.warmup}-step warm-up (the "
        "warm-up's counts subtracted; N = 1e5: as many particle-steps), T1 patch at "
        "tau0 = 0.05 (N = 1432 in 300 x 300 m unless stated), dt = 2.5 s, `Patch` set-up "
        "(contacts, streaming sums); numbers are Ir per particle-step, self cost of each "
        "function (inlined helpers are listed under the header they come from, e.g. grid.h). "
        f"{machine()}.", "",
        "| case | N | total | " + " | ".join(CATEGORIES) + " |",
        "|---|---|---|" + "---|" * len(CATEGORIES)]
    for r in results:
        ps = r["N"] * r["steps"]
        cats = categorise(r["rows"])
        lines.append(f"| {r['case']} | {r['N']} | {r['total'] / ps:.0f} | "
                     + " | ".join(f"{cats.get(c, 0) / ps:.0f}" for c in CATEGORIES) + " |")
    lines.append("")
    for r in results:
        ps = r["N"] * r["steps"]
        lines += [f"**{r['case']}**: {r['total'] / ps:.1f} Ir per particle-step.", "",
                  "| function (self) | Ir / particle-step | share |", "|---|---|---|"]
        for e, _i, f in r["rows"][:10]:
            lines.append(f"| `{f}` | {e / ps:.1f} | {e / r['total']:.1%} |")
        lines.append("")
    if args.markdown:
        write_section(args.title, "\n".join(lines), path=args.markdown)
    else:
        write_section(args.title, "\n".join(lines))


if __name__ == "__main__":
    main()

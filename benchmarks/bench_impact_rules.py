"""Impact counts of ringplug and stock REBOUND in a self-gravitating box, rule by rule.

The scene of the self-gravitating cross-check (100 x 100 m, tau = 0.1, eps_n = 0.1,
N = 318, REBOUND's tree gravity, Saturn at 100,000 km), spun up with ringplug (ghill,
exact contacts, 2.5 s) for ``--spin`` orbits; then, from the same particles, ``--orbits``
orbits of stock REBOUND (`ringplug.crosscheck.stock_rebound`: sei, shear boundary, tree
collisions, hard spheres) and of ringplug.  Impacts above 0.1 Omega rp, each once:

* REBOUND, every resolved approach (REBOUND's count, the cross-check's omega_c);
* REBOUND, onsets only: pairs that did not overlap one step earlier
  (``StockRebound.onset_impacts``, the cross-check's omega_c_onset: ringplug's rule);
* ringplug (a pair counts when it comes into contact).

A log of every resolved pair (a wrapper around the cross-check's collision_resolve
callback) also gives the approach speeds of both kinds and how many onsets repeat a
pair within one soft contact time (hard spheres chattering where a soft contact lasts).

    python benchmarks/bench_impact_rules.py [--seeds 1 2] [--orbits 3] [--spin 8]
        [--json out.json]      # run (one JSON per invocation), then
    python benchmarks/bench_impact_rules.py --report a.json b.json

About 90 CPU s per seed and 3 orbits (REBOUND ~25 s per orbit).

``--t-contact-factors 1 0.25 0.125`` instead measures ringplug alone: how its impact rate
(same rule) changes as its contacts are made stiffer, t_contact times each factor at the
same dt (the exact operator is exact for any dt <= t_contact), each seed and factor spun
up on its own for ``--spin`` orbits and counted over ``--orbits``.  As t_contact -> 0 a
soft sphere approaches a hard one, so the trend says how much of the gap to REBOUND is
the contacts' softness (~3.5 CPU s per orbit and run).

    python benchmarks/bench_impact_rules.py --t-contact-factors 1 0.25 0.125 \
        --seeds 11 12 13 14 15 16 17 18 19 20 --orbits 20 --json tc.json
    python benchmarks/bench_impact_rules.py --report-t-contact tc.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _report import machine, write_section  # noqa: E402

import ringplug  # noqa: E402
from ringplug.crosscheck import stock_rebound  # noqa: E402

SCENE = dict(box_x=100.0, box_y=100.0, tau0=0.1, eps_n=0.1, gravity="tree", dt=2.5)
SECTION = "Self-gravitating impact-rate gap (bench_impact_rules.py)"
SECTION_TC = "Impact rate against the soft contact's duration (bench_impact_rules.py)"


def run_seed(seed: int, orbits: float, spin: float) -> dict:
    """One seed: ringplug spin-up, then REBOUND and ringplug from the same particles."""
    p = ringplug.Patch(**SCENE, seed=seed, orbits=spin + orbits)
    P, dt = p.period, p.config.dt
    v_min = 0.1 * p.frequencies.Omega * p.config.radius
    p.contacts.min_impact_speed = v_min
    k = p.config.gravity_every
    p.sim.steps(k * round(spin * P / dt / k))
    stock = stock_rebound(p, min_impact_speed=v_min)
    sim = stock.sim
    counting = stock._callbacks[1]        # the cross-check's own resolve wrapper
    log: list[tuple[int, int, int, float, float]] = []

    def logged(sim_p, col) -> int:        # type: ignore[no-untyped-def]
        s = sim_p.contents
        a, b, g = s._particles[col.p1], s._particles[col.p2], col.gb
        x, y, z = a.x + g.x - b.x, a.y + g.y - b.y, a.z + g.z - b.z
        d = math.sqrt(x * x + y * y + z * z)
        vr = ((a.vx + g.vx - b.vx) * x + (a.vy + g.vy - b.vy) * y
              + (a.vz + g.vz - b.vz) * z) / d
        before = stock.counts[:]
        out = counting(sim_p, col)
        if stock.counts[0] > before[0]:   # a counted impact
            i, j = sorted((int(col.p1), int(col.p2)))
            log.append((s.steps_done, i, j, -vr, stock.counts[1] - before[1]))
        return out

    sim.collision_resolve = logged
    n = k * round(orbits * P / dt / k)
    t0 = time.process_time()
    sim.steps(n)
    cpu_reb = time.process_time() - t0
    imp0 = p.contacts.impacts
    t0 = time.process_time()
    p.sim.steps(n)
    cpu_rp = time.process_time() - t0
    return {"seed": seed, "N": sim.N, "steps": n, "dt": dt, "period": P, "v_min": v_min,
            "t_contact": p.contacts.t_contact, "spin": spin,
            "rebound_all": stock.impacts, "rebound_onsets": stock.onset_impacts,
            "ringplug": p.contacts.impacts - imp0, "cpu_rebound": cpu_reb,
            "cpu_ringplug": cpu_rp, "log": log}


def run_t_contact(seed: int, factor: float, orbits: float, spin: float) -> dict:
    """ringplug's impact rate (impacts per particle and orbit) at t_contact * factor."""
    tc0 = ringplug.Patch(**SCENE, seed=seed, orbits=1).contacts.t_contact
    p = ringplug.Patch(**SCENE, seed=seed, orbits=spin + orbits, t_contact=factor * tc0)
    P, dt, k = p.period, p.config.dt, p.config.gravity_every
    p.contacts.min_impact_speed = 0.1 * p.frequencies.Omega * p.config.radius
    p.sim.steps(k * round(spin * P / dt / k))
    i0 = p.contacts.impacts
    n = k * round(orbits * P / dt / k)
    t0 = time.process_time()
    p.sim.steps(n)
    imp = p.contacts.impacts - i0
    return {"seed": seed, "factor": factor, "t_contact": factor * tc0, "dt": dt,
            "impacts": imp, "N": p.sim.N, "orbits": n * dt / P,
            "rate": imp / (p.sim.N * n * dt / P), "cpu": time.process_time() - t0}


def load(paths: list[str]) -> tuple[list[dict], list[str]]:
    """The runs and machine lines of these JSON files, in order."""
    runs, machines = [], []
    for path in paths:
        res = json.load(open(path))
        runs += res["runs"]
        machines.append(res["machine"])
    return runs, machines


def report_t_contact(paths: list[str]) -> None:
    rows, machines = load(paths)
    base = {r["seed"]: r["rate"] for r in rows if r["factor"] == 1}
    r0 = rows[0]
    lines = [
        "ringplug alone in the self-gravitating cross-check's scene (100 x 100 m, tau = 0.1, "
        "eps_n = 0.1, N = 318, tree gravity, ghill exact at dt = "
        f"{r0['dt']:g} s): impacts above 0.1 Omega rp per particle and orbit over "
        f"{r0['orbits']:.3g} orbits after an 8-orbit spin-up, with the contacts made stiffer "
        "(t_contact times a factor, same restitution). Each seed and factor is its own run; "
        "the ratio is to the same seed at factor 1. Errors: the scatter over seeds / sqrt(n). "
        + "; ".join(sorted(set(machines))), "",
        "| t_contact factor | t_contact (s) | runs | impacts per particle and orbit | "
        "ratio to factor 1 (same seed) | CPU s per run |", "|---|---|---|---|---|---|"]
    for f in sorted({r["factor"] for r in rows}, reverse=True):
        sel = [r for r in rows if r["factor"] == f]
        rate = np.array([r["rate"] for r in sel])
        q = np.array([r["rate"] / base[r["seed"]] for r in sel if r["seed"] in base])
        qs = (f"{q.mean():.3f} +- {q.std(ddof=1) / math.sqrt(q.size):.3f}"
              if f != 1 and q.size > 1 else "1")
        lines.append(f"| {f:g} | {sel[0]['t_contact']:.3g} | {len(sel)} | "
                     f"{rate.mean():.3f} +- {rate.std(ddof=1) / math.sqrt(rate.size):.3f} | {qs} | "
                     f"{np.mean([r['cpu'] for r in sel]):.1f} |")
    write_section(SECTION_TC, "\n".join(lines))


def ratio(a: float, b: float) -> tuple[float, float]:
    """a / b and its Poisson error (independent counts)."""
    r = a / b
    return r, r * math.sqrt(1.0 / a + 1.0 / b)


def report(paths: list[str]) -> None:
    runs, machines = load(paths)
    span = runs[0]["steps"] * runs[0]["dt"] / runs[0]["period"]
    lines = [
        "The self-gravitating cross-check's scene (100 x 100 m, tau = 0.1, eps_n = 0.1, "
        "N = 318, tree gravity), spun up with ringplug (ghill exact, 2.5 s) for "
        f"{runs[0]['spin']:g} orbits, then {span:.3g} "
        "orbits of stock REBOUND (sei, tree collisions, hard spheres) and of ringplug from "
        "the same particles; impacts above 0.1 Omega rp, each once. 'REBOUND all': every "
        "resolved approach (REBOUND's count); 'onsets': pairs that did not overlap one "
        "step earlier (ringplug's rule); 'chatter': onsets of a pair within one soft "
        "contact time of its previous counted impact. Errors: Poisson (the two codes' "
        "rings also drift apart after the common start). " + "; ".join(sorted(set(machines))),
        "",
        "| seed | ringplug | REBOUND all | REBOUND onsets | re-resolved while overlapping | "
        "chatter | ringplug / REBOUND all | ringplug / REBOUND onsets | median v_n / v_min: "
        "onsets, re-resolved | REBOUND all, per orbit | CPU s: REBOUND, ringplug |",
        "|---|---|---|---|---|---|---|---|---|---|---|"]
    tot = {"rp": 0, "all": 0, "on": 0}
    for r in runs:
        L = np.array(r["log"], dtype=float).reshape(-1, 5)
        onset = L[:, 4] > 0
        w = round(r["t_contact"] / r["dt"])
        last: dict[tuple[int, int], float] = {}
        chatter = 0
        for k, i, j, _v, o in L:
            key = (int(i), int(j))
            if o > 0 and key in last and k - last[key] <= w:
                chatter += 1
            last[key] = k
        n_all, n_on = r["rebound_all"], r["rebound_onsets"]
        a, ea = ratio(r["ringplug"], n_all)
        b, eb = ratio(r["ringplug"], n_on)
        vm = r["v_min"]
        per_orbit = np.bincount((L[:, 0] * r["dt"] / r["period"]).astype(int))
        per_orbit = per_orbit[:int(round(r["steps"] * r["dt"] / r["period"]))]
        lines.append(
            f"| {r['seed']} | {r['ringplug']} | {n_all} | {n_on} | "
            f"{n_all - n_on} ({(n_all - n_on) / n_all:.1%}) | {chatter} ({chatter / n_all:.1%}) | "
            f"{a:.3f} +- {ea:.3f} | {b:.3f} +- {eb:.3f} | "
            f"{np.median(L[onset, 3]) / vm:.1f}, {np.median(L[~onset, 3]) / vm:.1f} | "
            f"{' / '.join(str(int(x)) for x in per_orbit)} | "
            f"{r['cpu_rebound']:.0f}, {r['cpu_ringplug']:.1f} |")
        tot["rp"] += r["ringplug"]
        tot["all"] += n_all
        tot["on"] += n_on
    if len(runs) > 1:
        a, ea = ratio(tot["rp"], tot["all"])
        b, eb = ratio(tot["rp"], tot["on"])
        lines.append(f"| all | {tot['rp']} | {tot['all']} | {tot['on']} | "
                     f"{tot['all'] - tot['on']} ({(tot['all'] - tot['on']) / tot['all']:.1%}) | | "
                     f"{a:.3f} +- {ea:.3f} | {b:.3f} +- {eb:.3f} | | | |")
    write_section(SECTION, "\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--orbits", type=float, default=3.0)
    ap.add_argument("--spin", type=float, default=8.0)
    ap.add_argument("--json", default="impact_rules.json")
    ap.add_argument("--report", nargs="+", default=None, metavar="JSON",
                    help="tabulate these JSON files into BENCHMARKS.md instead of running")
    ap.add_argument("--t-contact-factors", type=float, nargs="+", default=None, metavar="F",
                    help="measure ringplug's impact rate at t_contact times each factor")
    ap.add_argument("--report-t-contact", nargs="+", default=None, metavar="JSON",
                    help="tabulate --t-contact-factors JSON files into BENCHMARKS.md")
    args = ap.parse_args()
    if args.report:
        report(args.report)
        return
    if args.report_t_contact:
        report_t_contact(args.report_t_contact)
        return
    if args.t_contact_factors:
        out = {"machine": machine(), "runs": []}
        for seed in args.seeds:
            for f in args.t_contact_factors:
                if not 0 < f <= 1:
                    sys.exit(f"--t-contact-factors: each factor must be in (0, 1], got {f:g}")
                out["runs"].append(run_t_contact(seed, f, args.orbits, args.spin))
                r = out["runs"][-1]
                print(f"seed {seed}, t_contact x {f:g}: {r['rate']:.3f} impacts per particle "
                      f"and orbit (cpu {r['cpu']:.1f} s)", flush=True)
                with open(args.json, "w") as fh:
                    json.dump(out, fh)
        return
    out = {"machine": machine(), "runs": []}
    for seed in args.seeds:
        out["runs"].append(run_seed(seed, args.orbits, args.spin))
        r = out["runs"][-1]
        print(f"seed {seed}: ringplug {r['ringplug']}, REBOUND all {r['rebound_all']}, "
              f"onsets {r['rebound_onsets']} (cpu {r['cpu_rebound']:.0f} s)", flush=True)
        with open(args.json, "w") as fh:
            json.dump(out, fh)


if __name__ == "__main__":
    main()

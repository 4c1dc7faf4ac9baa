"""Step bias of ring statistics from short paired branches (the systematic part only).

Long paired branches (bench_work_precision.py, part ``rings``) compare 26-orbit means
of branches that share a start but decorrelate within their first few orbits: what
they measure is a bias plus a difference of two nearly independent means, and their
error is the replicas' scatter.  This benchmark measures the bias alone.  From ``K``
states of one run (``--gap`` orbits apart) every setting and the reference run the
same ``--window`` orbits; over so short a window the branches still follow one
trajectory, so their T_g and c_x differ only by what the step does to the ring's
energy budget, not by chaos.  A bias b of the steady state shows in such a window
as b g, with g the part of a perturbation the ring relaxes within the window:
measured by scaling every peculiar velocity at a start by 1.15 and 0.87 and
following T_g and c_x against the unperturbed run (the response R(t); g = 1 - the
window mean of R).  The implied steady-state bias is the window difference / g.

Controls with a known bias: ghill exact at 2.5 s with eps_n changed (``:eps_n`` in a
setting; ring A: eps_n = 0.4944 gave T_g -3.9 +- 0.9 % in long paired branches).

    python benchmarks/bench_ring_drift.py --ring B --json drift_B.json
    python benchmarks/bench_ring_drift.py --report drift_A.json drift_B.json

Cost (CPU, one thread): ring B with the default settings ~8 min, ring A (``--starts 24
--window 1 --gap 1``, as in BENCHMARKS.md) ~4 min.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _report import Timer, machine, write_section  # noqa: E402
from bench_work_precision import RINGS, _load, _mean_se, _parse_setting, ring_branch  # noqa: E402

import ringplug  # noqa: E402

#: settings per ring (the last is the reference); controls carry a changed eps_n
DEFAULT_SETTINGS = {
    "A": ["ghill:exact:20", "ghill:exact:10", "ghill:exact:5", "ghill:exact:2.5", "ghill:force:2.5",
          "rk4:force:2.5", "ghill:exact:2.5:0.494416", "ghill:exact:0.625"],
    "B": ["ghill:exact:20", "ghill:exact:10", "ghill:exact:5", "ghill:exact:2.5",
          "ghill:exact:1.25", "ghill:force:2.5", "ghill:exact:2.5:0.2", "ghill:exact:0.3125",
          "ghill:exact:0.625"],
}
FACTORS = (1.15, 0.87)


def _blob(sim: object) -> bytes:
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "s.bin")   # a new file: save_to_file appends
        sim.save_to_file(path)
        with open(path, "rb") as fh:
            return fh.read()


def _cfg(ring_cfg: dict, eps: float | None) -> dict:
    return {**ring_cfg, **({"gravity_every": 50} if "gravity" in ring_cfg else {}),
            **({"eps_n": eps} if eps is not None else {})}


def episodes(ring_cfg: dict, blob: bytes, dt: float, orbits: float) -> dict:
    """Contact episodes over ``orbits`` from a state, step by step (ghill exact): each
    pair's time in contact from its first to its last step in the contact memory, the
    energy it dissipated (the pair's relative Hill energy, 1/2 |dv|^2 + 1/2 (kappa^2 -
    4 Omega^2) dx^2 + 1/2 nu^2 dz^2 times the reduced mass, conserved between
    contacts, before minus after; pairs across an x face left out) and how many
    particle-steps have two or more contacts."""
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "s.bin")
        with open(path, "wb") as fh:
            fh.write(blob)
        sim = _load(path)
    sim.dt = dt
    p = ringplug.Patch._from_checkpoint(
        ringplug.PatchConfig(**ring_cfg, dt=dt, orbits=orbits, contact_scheme="exact"), sim)
    f = p.frequencies
    N = sim.N
    m = np.array([sim.particles[i].m for i in range(N)])
    half_box = 0.5 * sim.root_size * sim.N_root_x

    def state() -> tuple[np.ndarray, np.ndarray]:
        xyz, v = np.empty((N, 3)), np.empty((N, 3))
        sim.serialize_particle_data(xyz=xyz, vxvyvz=v)
        return xyz, v

    def energy(x: np.ndarray, v: np.ndarray, i: int, j: int) -> tuple[float, bool]:
        d, w = x[i] - x[j], v[i] - v[j]
        e = 0.5 * (w @ w) + 0.5 * (f.kappa**2 - 4 * f.Omega**2) * d[0]**2 + 0.5 * f.nu2 * d[2]**2
        return float(e * m[i] * m[j] / (m[i] + m[j])), abs(d[0]) > half_box

    prev = state()
    live: dict[tuple[int, int], list] = {}
    done: list[tuple[float, float, bool]] = []    # duration, dissipation, across a face
    multi = single = 0
    for s in range(int(round(orbits * p.period / dt))):
        sim.steps(1)
        now = state()
        pairs = p.contacts.get_state()["pairs"]
        count = np.bincount(pairs.ravel(), minlength=N) if len(pairs) else np.zeros(N, int)
        multi += int((count >= 2).sum())
        single += int((count == 1).sum())
        cur = set(map(tuple, pairs.tolist()))
        for q in cur - live.keys():
            live[q] = [s, *energy(*prev, *q)]
        for q in live.keys() - cur:
            s0, e0, face0 = live.pop(q)
            e1, face1 = energy(*now, *q)
            done.append(((s - s0) * dt, e0 - e1, face0 or face1))
        prev = now
    dur = np.array([x[0] for x in done])
    diss = np.array([x[1] for x in done])
    ok = ~np.array([x[2] for x in done])
    long_, short = (dur >= 1000.0) & ok, (dur < 40.0) & ok
    return {"dt": dt, "orbits": orbits, "episodes": len(done),
            "mean_duration": float(dur.mean()), "median_duration": float(np.median(dur)),
            "long": int(long_.sum()), "short": int(short.sum()),
            "long_time_share": float(dur[long_].sum() / dur[ok].sum()),
            "long_dissipation_share": float(diss[long_].sum() / diss[ok].sum()),
            "short_dissipation_share": float(diss[short].sum() / diss[ok].sum()),
            "dissipation": float(diss[ok].sum()),
            "multi_share": multi / max(multi + single, 1)}


def run(args: argparse.Namespace) -> None:
    label, ring_cfg, spin_orbits = RINGS[args.ring]
    spin_orbits = args.spin_orbits if args.spin_orbits is not None else spin_orbits
    texts = args.settings or DEFAULT_SETTINGS[args.ring]
    settings = [_parse_setting(x) for x in texts]
    p = ringplug.Patch(**ring_cfg, dt=args.spin_dt, integrator="ghill", seed=args.seed,
                       orbits=spin_orbits)
    with Timer() as t:
        p.sim.integrate(p.sim.t + spin_orbits * p.period, exact_finish_time=0)
    print(f"ring {args.ring} seed {args.seed}: N = {p.sim.N}, spin-up {spin_orbits} orbits "
          f"cpu {t.cpu:.0f} s", flush=True)
    out = {"ring": args.ring, "label": label, "seed": args.seed, "N": p.sim.N,
           "spin_orbits": spin_orbits, "spin_dt": args.spin_dt, "gap": args.gap,
           "window": args.window, "settings": texts, "starts": [], "machine": machine()}
    # The ring's response to a T_g perturbation, from the first start, with the spin-up's
    # step (a property of the ring, not of the step).
    blob = _blob(p.sim)
    resp: dict[str, list[list[float]]] = {"Tg": [], "cx": []}
    base = (ring_branch(_cfg(ring_cfg, None), blob, "ghill", "exact", args.spin_dt,
                        args.relax_orbits, 0.0) if args.relax_orbits > 0 else {})
    for f in FACTORS if args.relax_orbits > 0 else ():
        r = ring_branch(_cfg(ring_cfg, None), blob, "ghill", "exact", args.spin_dt,
                        args.relax_orbits, 0.0, velocity_factor=f)
        for q, power in (("Tg", 2), ("cx", 1)):
            a, b = np.asarray(r[q + "_series"]), np.asarray(base[q + "_series"])
            resp[q].append(list((a / b - 1.0) / (f**power - 1.0)))
    out["response"] = {q: list(np.mean(v, axis=0)) if v else [] for q, v in resp.items()}
    out["episodes"] = [episodes(ring_cfg, blob, dt, args.episode_orbits)
                       for dt in sorted({args.spin_dt, settings[-1][2]}, reverse=True)
                       if args.episode_orbits > 0]
    with open(args.json, "w") as fh:
        json.dump(out, fh, indent=1)
    for k in range(args.starts):
        rows = []
        for integ, scheme, dt, eps in settings:
            r = ring_branch(_cfg(ring_cfg, eps), blob, integ, scheme, dt, args.window, 0.0)
            rows.append({"integrator": integ, "scheme": scheme, "dt": dt, "eps_n": eps,
                         "Tg": r["Tg"], "cx": r["cx"], "cpu_per_orbit": r["cpu_per_orbit"]})
        ref = rows[-1]
        print(f"start {k}: " + " ".join(f"{x}: {r['Tg'] / ref['Tg'] - 1:+.3%}"
                                        for x, r in zip(texts[:-1], rows[:-1], strict=True)),
              flush=True)
        out["starts"].append({"t": p.sim.t, "rows": rows})
        with open(args.json, "w") as fh:   # after every start: a partial run reports
            json.dump(out, fh, indent=1)
        p.sim.integrate(p.sim.t + args.gap * p.period, exact_finish_time=0)
        blob = _blob(p.sim)


def report(paths: list[str]) -> None:
    lines = [
        "Short paired branches: from K states of one run of each ring (seed, spin-up as in "
        "the 'rings' part, then states every `gap` orbits of the same ghill exact run at "
        "2.5 s), every setting and the reference (the last row) run the same `window` "
        "orbits; 'window' is the mean over starts of each start's relative difference "
        "of the window-mean box-RMS T_g (c_x) from the reference's +- its standard "
        "error (sigma). Over so short a window the branches follow one trajectory: the "
        "difference is what the step does to the ring's energy budget, without the "
        "scatter of independent means. g: the part of a steady-state bias a window "
        "shows, 1 - the window mean of the ring's response R(t) to scaling every "
        "peculiar velocity by 1.15 and by 0.87 at the first start (R = 1 at t = 0, "
        "decaying as the ring relaxes). 'steady' = window / g, the implied bias of the "
        "steady state. Controls: eps_n changed at the same step (a known bias).", ""]
    machines = []
    for path in paths:
        with open(path) as fh:
            res = json.load(fh)
        machines.append(res["machine"])
        n = int(round(8 * res["window"]))
        g = {q: 1.0 - float(np.mean(res["response"][q][:n])) if res["response"][q] else math.nan
             for q in ("Tg", "cx")}
        resp_orbit = {q: [float(np.mean(res["response"][q][8 * i:8 * i + 8]))
                          for i in range(len(res["response"][q]) // 8)] for q in ("Tg", "cx")}
        starts = res["starts"]
        lines += [f"**Ring {res['ring']}: {res['label']}**, N = {res['N']}, seed "
                  f"{res['seed']}, K = {len(starts)} starts {res['gap']:g} orbits apart, "
                  f"windows of {res['window']:g} orbits; g(T_g) = {g['Tg']:.3f}, "
                  f"g(c_x) = {g['cx']:.3f}; response R of T_g by orbit: "
                  + ", ".join(f"{x:.2f}" for x in resp_orbit["Tg"]) + ".", "",
                  "| integrator | scheme | dt (s) | window T_g | steady T_g | window c_x "
                  "| steady c_x | CPU s/orbit |", "|---|---|---|---|---|---|---|---|"]
        nset = len(res["settings"])
        for i in range(nset):
            r0 = starts[0]["rows"][i]
            scheme = r0["scheme"] + (f" (eps_n = {r0['eps_n']:g})" if r0["eps_n"] is not None
                                     else "")
            cpu = float(np.mean([s["rows"][i]["cpu_per_orbit"] for s in starts]))
            if i == nset - 1:
                lines.append(f"| {r0['integrator']} | {scheme} | {r0['dt']:g} | ref. | ref. "
                             f"| ref. | ref. | {cpu:.2f} |")
                continue
            cells = []
            for q in ("Tg", "cx"):
                d = [s["rows"][i][q] / s["rows"][-1][q] - 1.0 for s in starts]
                m, e = _mean_se(d)
                sig = m / e if e > 0 else math.nan
                cells += [f"{m:+.3%} +- {e:.3%} ({sig:+.1f})",
                          f"{m / g[q]:+.2%} +- {e / g[q]:.2%}"]
            lines.append(f"| {r0['integrator']} | {scheme} | {r0['dt']:g} | "
                         + " | ".join(cells) + f" | {cpu:.2f} |")
        if res.get("episodes"):
            lines.append("")
        for e in res.get("episodes", []):
            lines.append(
                f"Contact episodes over {e['orbits']:g} orbits at dt = {e['dt']:g} s (from "
                f"the first start): {e['episodes']}, mean {e['mean_duration']:.0f} s, "
                f"median {e['median_duration']:.1f} s; {e['long']} lasting >= 1000 s hold "
                f"{e['long_time_share']:.1%} of the contact time and dissipate "
                f"{e['long_dissipation_share']:.2%} of the energy, {e['short']} shorter "
                f"than 40 s dissipate {e['short_dissipation_share']:.1%}; total "
                f"dissipation {e['dissipation']:.5g} J; particle-steps in contact with "
                f"two or more partners: {e['multi_share']:.2%}.")
        lines.append("")
    lines.append("Machines: " + "; ".join(machines))
    write_section("Contact accuracy: step bias from short paired branches (bench_ring_drift.py)",
                  "\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ring", choices=sorted(DEFAULT_SETTINGS), default="B")
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--starts", type=int, default=16)
    ap.add_argument("--gap", type=float, default=2.0, help="orbits between starts")
    ap.add_argument("--window", type=float, default=2.0, help="orbits per branch")
    ap.add_argument("--relax-orbits", type=float, default=12.0)
    ap.add_argument("--spin-orbits", type=float, default=None,
                    help="spin-up length (default: the ring's, as in the 'rings' part)")
    ap.add_argument("--spin-dt", type=float, default=2.5)
    ap.add_argument("--episode-orbits", type=float, default=2.0,
                    help="orbits of contact-episode statistics at the spin-up's and the "
                         "reference's dt (0: none)")
    ap.add_argument("--settings", nargs="+", default=[],
                    help="integrator:scheme:dt[:eps_n], the reference last")
    ap.add_argument("--json", default="drift.json")
    ap.add_argument("--report", nargs="+", default=[], help="tabulate these JSON files")
    args = ap.parse_args()
    if args.report:
        report(args.report)
    else:
        run(args)


if __name__ == "__main__":
    main()

"""Saturn-like body vs Chariklo: how much a ring feels its body's shape (paper Sec. 6.1.1).

For a homogeneous spheroid the frequencies scaled by the equal-volume sphere's,
κ* = κ/κ₀, Ω* = Ω/Ω₀, ν* = ν/ν₀ (paper eq. 13), depend only on the axis ratio θ and
ζ = r²/(a_r² a_z)^{2/3}.  A ring far out in units of its body's size (large ζ) feels
the shape less.  This script compares

* a Saturn-like body: M = 5.68e26 kg, ρ = 687 kg/m³ (effective radius 58,224 km), ring
  at r = 100,000 km, ζ ≈ 2.95, at θ = 1 and at Chariklo's θ;
* Chariklo: a_r = 144.9 km, oblateness 1 − θ = 0.213, ring at r = 400 km.

The paper quotes ζ_Chariklo = 11.05, but that geometry gives ζ = 8.94 (a_z = 114.0 km,
effective radius 133.8 km).  ζ = 11.05 corresponds to a ring at ≈ 445 km for that body.
By default the script uses the geometry; ``--chariklo-zeta paper`` reproduces the
paper's curves (the ring is then moved to the radius that gives ζ = 11.05).

Absolute frequencies scale with √ρ; Chariklo's density is not in the paper, so
``--chariklo-density`` (default 1000 kg/m³, an assumption) only affects Ω, κ, ν, not
the scaled values.

Ring runs (``--run``): the frequencies alone do not say how much a ring changes.
``--run`` simulates T1 patches, non-gravitating (NG) and self-gravitating (SG, the
paper's cut-off gravity, 50 r_p, refreshed every 50 steps), with the same particles
(r_p = 1 m, 900 kg/m³, ε = 0.1, the same τ and box) around

* the Saturn-like body as the homogeneous spheroid θ = 0.7 and as the sphere θ = 1,
  ring at 100,000 km;
* Chariklo as its oblate spheroid, ring at 400 km (ζ = 8.94), and at the radius of the
  paper's ζ = 11.05;
* a spherical Chariklo of the same mass, ring at the same two radii (the assumption
  the paper criticises, Sec. 6.1);
* the real, centrally condensed Saturn from its zonal harmonics J2–J12 (ringplug's
  ``preset = "saturn"``: Iess et al. 2019, Jacobson et al. 2006), ring at 100,000 km.

In a local patch the body enters only through Ω, κ, ν.  Every run therefore uses the
same step and contact duration *per orbit* (dt = P/12908, the paper's 2.5 s at the
spherical Saturn-like body; t_contact = P/1000), so that in the paper's units (r_p Ω,
orbits) two bodies differ only by κ/Ω, ν/Ω and, with self-gravity, by the Roche
parameter r_h = (πGρ_p/(3(4Ω² − κ²)))^{1/3} (1 at the Roche radius of eq. C.7).  A
non-gravitating ring around the spherical Chariklo is then the same dynamical system
as one around the spherical Saturn: the script reports that ratio as a control.

Default size: a 100 × 100 r_p T1 box at τ = 0.25 (N = 796), 45 orbits per run, 14
runs: 742 s of worker CPU (25 min wall on 2 workers of a shared 2-core machine).
At 30 orbits most runs are not yet flagged steady (their averaging windows hold
fewer than the 8 independent blocks the detector asks for).  τ = 0.25 instead of
Table 2's 0.05 because a dilute non-gravitating ring cools with an e-folding of ~9
orbits at τ = 0.05 and would not reach a steady state in a few minutes; the impact
rate, and with it the relaxation, grows with τ.  ``--full``: Table 2's T1 (300 × 300 r_p, τ0 = 0.05,
N = 1432) for the paper's 2.5e7 s (775 orbits) per body.  Each run's steady state is
detected (`ringplug.diagnostics.steady_state`); a run without one is reported so.

Writes into ``--out`` (default ``repro-chariklo``): chariklo-runs.md/.csv (T_g, c_x,
t_v, ω_c, Q and r_h per body and gravity, in the paper's units and SI, with errors),
chariklo-ratios.md/.csv (oblate/spherical Chariklo and the other pairs, with the
propagated error and |ratio − 1|/σ), chariklo-runs.png and chariklo-snapshots.png.

Part of the ring runs: ``--only gravity=none`` (the grid key of every body's sweep),
``--only preset=saturn`` or ``--only theta=0.7`` (base keys: the bodies whose base has
that value; a body that does not set the key is not run) runs those runs only; the
tables and figures still cover every body, from every run file present.
``--analyse-only`` runs nothing and makes the tables and figures from the run files
present (a pair with a run missing: "not evaluated: runs missing"); not with
``--only``.

Run:  python examples/saturn_vs_chariklo.py [--chariklo-zeta paper] [--plot fig15.png]
      python examples/saturn_vs_chariklo.py --run [--full] [--out DIR] [--scheduler ADDR]
                                            [--only KEY=V1,V2 ...] [--analyse-only]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass
from typing import Any

# _repro lies beside this script; put it on the path also when run through runpy.
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _repro as rp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.constants import G  # noqa: E402

from ringplug import (  # noqa: E402
    Frequencies,
    Multipole,
    Spheroid,
    frequency_squares_over_beta,
    io,
    preset,
)
from ringplug.sweep import SweepSpec, gather_sweep, no_run_files_text, run_sweeps  # noqa: E402

SATURN_MASS = 5.68e26  # kg
SATURN_DENSITY = 687.0  # kg/m^3
SATURN_RING = 1.0e8  # m
CHARIKLO_A_R = 144.9e3  # m
CHARIKLO_OBLATENESS = 0.213  # 1 - a_z/a_r
CHARIKLO_RING = 4.0e5  # m
PAPER_ZETA_CHARIKLO = 11.05


def scaled_vs_theta(thetas: np.ndarray, zeta: float) -> tuple[np.ndarray, ...]:
    """κ*, Ω*, ν* over θ at fixed ζ (the body's volume fixed), closed forms."""
    O2, k2, n2 = frequency_squares_over_beta(thetas, zeta)
    O20, k20, n20 = frequency_squares_over_beta(1.0, zeta)
    with np.errstate(invalid="ignore"):
        kstar = np.sqrt(np.where(k2 > 0.0, k2, np.nan) / k20)
    return kstar, np.sqrt(O2 / O20), np.sqrt(n2 / n20)


def describe(name: str, body: Spheroid, r: float) -> str:
    f = body.frequencies(r)
    s = f.scaled(body.equivalent_sphere().frequencies(r))
    return (f"{name:<22} {body.theta:6.3f} {r / 1e3:9.1f} {body.zeta(r):7.3f} "
            f"{f.Omega:11.4e} {f.kappa:11.4e} {f.nu:11.4e} {f.xi:11.3e} {f.Psi:11.3e} "
            f"{s.kappa:7.4f} {s.Omega:7.4f} {s.nu:7.4f} {body.roche_radius(900.0) / 1e3:9.1f}")


# -- ring runs (--run) ---------------------------------------------------------

PARTICLE = {"radius": 1.0, "particle_density": 900.0, "eps_n": 0.1}  # m, kg/m^3, -
STEPS_PER_ORBIT = 32270.287802354644 / 2.5  # the paper's dt = 2.5 s at the spherical Saturn
FULL = {"box": 300.0, "tau": 0.05, "orbits": 2.5e7 / 32270.287802354644}  # Table 2, T1
DEFAULT = {"box": 100.0, "tau": 0.25, "orbits": 45.0}
QUANTITIES = ("T_g", "c_x", "t_v", "omega_c", "Q")
GRAVITY = {"none": "NG", "cutoff": "SG"}


@dataclass(frozen=True)
class Case:
    """One body with its ring radius: a label, the spheroid and r (m)."""

    key: str
    label: str
    body: Spheroid | Multipole
    r: float
    short: str  # the figures' tick label

    @property
    def freqs(self) -> Frequencies:
        return self.body.frequencies(self.r)

    @property
    def keys(self) -> dict[str, Any]:
        """The body's `ringplug.PatchConfig` keys."""
        if isinstance(self.body, Multipole):
            return {"preset": self.body.name}
        return {"mass": self.body.mass, "density": self.body.density, "theta": self.body.theta}


def roche_parameter(f: Frequencies, particle_density: float) -> dict[str, float]:
    """r_h of a pair of touching particles: its Hill radius over their separation 2 r_p.

    Two accepted definitions, both reported:

    * ``r_h`` (tidal): the Hill radius from the radial tidal term of the Hill equations,
      R_H³ = 2Gm/(4Ω² − κ²), so r_h = (πGρ_p/(3(4Ω² − κ²)))^{1/3}; r_h = 1 exactly at
      the Roche radius of the paper's eq. (C.7) (`Spheroid.roche_radius`).
    * ``r_h_kepler``: the usual r_h = (πGρ_p/(9Ω²))^{1/3} of ring simulations
      (0.82 at 100,000 km from Saturn), which assumes 4Ω² − κ² = 3Ω².
    """
    tidal = 4.0 * f.Omega**2 - f.kappa**2
    return {"r_h": (math.pi * G * particle_density / (3.0 * tidal)) ** (1.0 / 3.0),
            "r_h_kepler": (math.pi * G * particle_density / (9.0 * f.Omega**2)) ** (1.0 / 3.0)}


def cases(chariklo_density: float) -> list[Case]:
    """The bodies of the ring runs (module docstring)."""
    saturn = Spheroid(mass=SATURN_MASS, density=SATURN_DENSITY, theta=1.0)
    chariklo = Spheroid(a_r=CHARIKLO_A_R, theta=1.0 - CHARIKLO_OBLATENESS,
                        density=chariklo_density)
    sphere = chariklo.equivalent_sphere()
    r11 = chariklo.effective_radius * math.sqrt(PAPER_ZETA_CHARIKLO)
    return [
        Case("saturn-sphere", "Saturn-like, θ = 1", saturn, SATURN_RING, "Saturn\nθ = 1"),
        Case("saturn-0.7", "Saturn-like, θ = 0.7", saturn.with_theta(0.7), SATURN_RING,
             "Saturn\nθ = 0.7"),
        Case("saturn-real", "Saturn, J2–J12 (Cassini)", preset("saturn"), SATURN_RING,
             "Saturn\nJ2–J12"),
        Case("chariklo", "Chariklo, oblate, 400 km", chariklo, CHARIKLO_RING,
             "Chariklo\noblate\n400 km"),
        Case("chariklo-sphere", "Chariklo, sphere, 400 km", sphere, CHARIKLO_RING,
             "Chariklo\nsphere\n400 km"),
        Case("chariklo-z11", f"Chariklo, oblate, ζ = 11.05 ({r11 / 1e3:.0f} km)", chariklo, r11,
             f"Chariklo\noblate\n{r11 / 1e3:.0f} km"),
        Case("chariklo-sphere-z11", f"Chariklo, sphere, {r11 / 1e3:.0f} km", sphere, r11,
             f"Chariklo\nsphere\n{r11 / 1e3:.0f} km"),
    ]


#: Pairs (numerator, denominator, what the ratio tells) of the ratio table.
PAIRS = (
    ("chariklo", "chariklo-sphere", "Chariklo's shape at 400 km (the paper's argument)"),
    ("chariklo-z11", "chariklo-sphere-z11", "Chariklo's shape at the paper's ζ = 11.05"),
    ("saturn-0.7", "saturn-sphere", "a Saturn-sized body's shape, θ = 0.7 (ζ = 2.95)"),
    ("saturn-real", "saturn-sphere", "real Saturn (J2–J12) vs the Saturn-like sphere "
     "(GM 0.06 % below Saturn's; Saturn's own shape at 100,000 km)"),
    ("chariklo-sphere", "saturn-sphere", "spherical Chariklo vs spherical Saturn "
     "(NG: the same dynamics, a control)"),
)


def run_config(case: Case, index: int, args: argparse.Namespace) -> dict[str, Any]:
    """The sweep base of one body: the shared particles, the body, dt = P/12908.

    Each body gets its own seed (``--seed`` + ``index``): the runs of different bodies
    are independent realisations, so the error of a ratio is that of independent
    means (with one seed the initial state in r_p and r_p Ω would be the same for
    every body, and two spherical bodies would start on the same trajectory).
    """
    size = FULL if args.full else DEFAULT
    period = case.freqs.period
    orbits = args.orbits if args.orbits is not None else size["orbits"]
    box = (args.box if args.box is not None else size["box"]) * PARTICLE["radius"]
    base = {**PARTICLE, **case.keys, "r_gc": case.r, "box": "T1", "box_x": box, "box_y": box,
            "gravity_every": 50, "dt": period / STEPS_PER_ORBIT, "orbits": orbits,
            "output_every": args.output_every * period,
            "snapshot_every": min(5.0, orbits) * period, "seed": args.seed + index}
    if args.N is not None:
        base["N"] = args.N
    else:
        base["tau0"] = args.tau if args.tau is not None else size["tau"]
    return base


def run_all(specs: dict[str, SweepSpec], args: argparse.Namespace) -> dict[str, Any]:
    """Run every body's sweep (a grid over gravity) on one Dask cluster; return timing.

    One sweep per body (the bodies cannot share one grid: each has its own step), all
    submitted at once by `ringplug.sweep.run_sweeps` to the same scheduler (a
    `LocalCluster` started here unless ``--scheduler`` is given), so that a worker
    whose run ended takes the next run of any body instead of waiting for the slowest
    run of its own.  Worker CPU time is read from the workers before and after.
    """
    from dask.distributed import Client, LocalCluster

    cluster = None
    address = args.scheduler
    if address is None:
        cluster = LocalCluster(n_workers=args.workers or os.cpu_count() or 1,
                               threads_per_worker=1, processes=True, dashboard_address=None)
        address = cluster.scheduler_address
    try:
        with Client(address) as client:
            cpu0 = sum(client.run(time.process_time).values())
            t0 = time.time()
            paths = run_sweeps(list(specs.values()), scheduler=address, progress=True)
            tables = dict(zip(specs, paths, strict=True))
            wall = time.time() - t0
            cpu1 = sum(client.run(time.process_time).values())
            n_workers = len(client.scheduler_info()["workers"])
    finally:
        if cluster is not None:
            cluster.close()
    return {"tables": tables, "wall": wall, "cpu": cpu1 - cpu0, "workers": n_workers}


def ratio(a: float, ea: float, b: float, eb: float) -> tuple[float, float]:
    """a/b and its 1-σ error from independent errors of a and b (NaN if a or b is 0)."""
    if not (a and b):  # e.g. no impact at all in a very short run
        return math.nan, math.nan
    r = a / b
    return r, abs(r) * math.hypot(ea / a, eb / b)


def pm(v: float, e: float) -> str:
    """'v ± e' with the error's two significant digits deciding the decimals."""
    if not (math.isfinite(v) and math.isfinite(e)):
        return f"{v:.4g}" if math.isfinite(v) else "nan"
    if e <= 0:
        return f"{v:.4g} ± 0"
    exp = int(math.floor(math.log10(abs(v)))) if v != 0 else 0
    if abs(exp) >= 4:
        scale = 10.0**exp
        d = max(0, 1 - int(math.floor(math.log10(e / scale))))
        return f"({v / scale:.{d}f} ± {e / scale:.{d}f})e{exp}"
    d = max(0, 1 - int(math.floor(math.log10(e))))
    return f"{v:.{d}f} ± {e:.{d}f}"


def collect(case: Case, rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per gravity: the run's steadiness and every quantity in paper units and SI."""
    f = case.freqs
    rp_ = PARTICLE["radius"]
    scale = {"T_g": (rp_ * f.Omega) ** 2, "c_x": rp_ * f.Omega, "t_v": 1.0,
             "omega_c": 1.0 / f.period, "Q": 1.0}
    out = {}
    for r in rows:
        g = r["gravity"]
        d: dict[str, Any] = {"status": r.get("status"), "status_text": rp.status_of(r),
                             "file": r.get("file"),
                             "steady": str(r.get("steady")) == "True",
                             "t_steady": r.get("t_steady", math.nan),
                             "reason": r.get("steady_reason", r.get("error", ""))}
        if d["status"] != "ok":  # failed, incomplete or not run: say which
            d["reason"] = f"{d['status']}: {r['error']}" if r.get("error") else d["status"]
        d["N"] = d["orbits"] = math.nan
        if d["status"] == "ok":
            ts = io.read_run(d["file"]).timeseries
            d["N"] = float(ts["N"][-1])
            d["orbits"] = float(ts["t"][-1]) / f.period
        for q in QUANTITIES + ("overlapping",):
            m = r.get(f"{q}_mean", math.nan)
            e = r.get(f"{q}_err", math.nan)
            d[q] = (m if isinstance(m, float) else math.nan,
                    e if isinstance(e, float) else math.nan)
        for q in QUANTITIES:
            m, e = d[q]
            d[q + "*"] = (m / scale[q], e / scale[q])
        out[g] = d
    return out


def run_rings(args: argparse.Namespace) -> None:
    """The ring runs, their table, ratios and figures (``--run``)."""
    out = args.out
    cs = cases(args.chariklo_density)
    specs = {}
    for i, c in enumerate(cs):
        base = run_config(c, i, args)
        specs[c.key] = SweepSpec(base=base, grid={"gravity": ["none", "cutoff"]},
                                 output_dir=os.path.join(out, "runs", c.key), retries=1)
    chosen = {k: s for k, s in rp.select_sweeps(specs, args).items() if s is not None}
    os.makedirs(out, exist_ok=True)  # once --only is known to be good
    n_runs = sum(len(s.runs()) for s in specs.values())
    n_now = sum(len(s.runs()) for s in chosen.values())
    size = "full (Table 2)" if args.full else "default"
    if args.analyse_only:
        print(f"\nRing runs ({size} size): {rp.runs_text(n_runs)} gathered from {out}, "
              "none run")
        timing = {"tables": {}, "wall": math.nan, "cpu": math.nan, "workers": 0}
    elif chosen:
        print(f"\nRing runs ({size} size): {rp.runs_text(n_now)} on Dask ...")
        timing = run_all(chosen, args)
        print(f"{rp.runs_text(n_now)} in {timing['wall']:.0f} s wall, {timing['cpu']:.0f} s "
              f"of worker CPU on {timing['workers']} workers")
    else:
        timing = {"tables": {}, "wall": 0.0, "cpu": 0.0, "workers": 0}
    # the tables and figures cover every body's sweep whole, from every file present
    for key, spec in specs.items():
        ran = timing["tables"].get(key)
        if ran is None or len(chosen[key].runs()) != len(spec.runs()):
            timing["tables"][key] = gather_sweep(spec, ran=ran)
        if ran is None:
            line = no_run_files_text(spec, timing["tables"][key],
                                     "other options, e.g. --orbits, --N, --full?")
            if line:
                print(f"{os.path.basename(sys.argv[0])}: {key}: {line}", file=sys.stderr)
    res = {c.key: collect(c, rp.read_table(timing["tables"][c.key]))
           if c.key in timing["tables"] else {} for c in cs}
    finished = [d for r in res.values() for d in r.values() if d["status"] == "ok"]
    cfg = specs[cs[0].key].base  # the runs' shared size (each body's own dt and seed)
    n_part = next((d["N"] for d in finished), math.nan)
    orbits = cfg["orbits"]
    if args.analyse_only:
        how = (f"analysed from the files present: {len(finished)} of {n_runs} runs "
               "finished (--analyse-only, none run here)")
    else:
        how = (f"{rp.runs_text(n_now)} in {timing['wall']:.0f} s wall, {timing['cpu']:.0f} s "
               "worker CPU"
               + (f"; {len(finished)} of {n_runs} runs finished, read from the files present"
                  if n_now != n_runs else ""))
    meta = (f"T1 box {cfg['box_x']:g} x {cfg['box_y']:g} r_p, N = "
            + (f"{n_part:g}" if math.isfinite(n_part) else "? (no run finished)")
            + f", r_p = {PARTICLE['radius']:g} m, ρ_p = {PARTICLE['particle_density']:g} "
            f"kg/m³, ε = {PARTICLE['eps_n']}, {orbits:g} orbits per run, "
            f"dt = P/{STEPS_PER_ORBIT:.0f}, SG = cut-off gravity {50:g} r_p every 50 steps; "
            + how)
    write_runs_table(os.path.join(out, "chariklo-runs"), cs, res, meta)
    write_ratio_table(os.path.join(out, "chariklo-ratios"), cs, res, meta)
    plot_runs(os.path.join(out, "chariklo-runs.png"), cs, res, timing["tables"])
    plot_snapshots(os.path.join(out, "chariklo-snapshots.png"), cs, res)


def write_runs_table(stem: str, cs: list[Case], res: dict, meta: str) -> None:
    """chariklo-runs.md/.csv: one row per body and gravity."""
    header = ["body", "gravity", "status", "r_km", "zeta", "Omega_1/s", "kappa/Omega",
              "nu/Omega", "r_h", "r_h_kepler", "steady", "t_steady_orbits"]
    for q in QUANTITIES:
        header += [f"{q}_paper", f"{q}_paper_err", f"{q}_SI", f"{q}_SI_err"]
    header += ["contacts_per_particle", "orbits_run", "steady_reason"]
    rows, md = [], []
    for c in cs:
        f = c.freqs
        rh = roche_parameter(f, PARTICLE["particle_density"])
        for g, lab in GRAVITY.items():
            d = res[c.key].get(g)
            if d is None:
                continue
            ts = d["t_steady"] / f.period if d["steady"] else math.nan
            row = [c.label, lab, d["status_text"], c.r / 1e3, float(c.body.zeta(c.r)), f.Omega,
                   f.kappa / f.Omega, f.nu / f.Omega, rh["r_h"], rh["r_h_kepler"],
                   "yes" if d["steady"] else "no", ts]
            for q in QUANTITIES:
                row += [*d[q + "*"], *d[q]]
            contacts = d["overlapping"][0] / d["N"]
            row += [contacts, d["orbits"], d["reason"]]
            rows.append(row)
            steady = f"yes, from {ts:.1f}" if d["steady"] else "**no**"
            if d["status"] != "ok":
                steady = "-"
            status = d["status_text"] if d["status"] == "ok" else f"**{d['status_text']}**"
            rhs = f"{rh['r_h']:.3f} ({rh['r_h_kepler']:.3f})"
            md.append([c.label, lab, status, f"{c.r / 1e3:.1f}", f"{row[4]:.2f}",
                       f"{f.Omega:.4e}", f"{row[6]:.4f}", f"{row[7]:.4f}", rhs,
                       steady, pm(*d["T_g*"]), pm(*d["T_g"]), pm(*d["c_x*"]), pm(*d["c_x"]),
                       pm(*d["t_v*"]), pm(*d["omega_c*"]), pm(*d["omega_c"]), pm(*d["Q"]),
                       f"{contacts:.3f}"])
    rp.write_table(stem, header, rows)  # the .csv (and a raw .md, replaced below)
    mdh = ["body", "grav.", "status", "r (km)", "ζ", "Ω (1/s)", "κ/Ω", "ν/Ω", "r_h (Kepler)",
           "steady (orbit)", "T_g/(r_pΩ)²", "T_g (m²/s²)", "c_x/(r_pΩ)", "c_x (m/s)",
           "t_v (r_p)", "ω_c (per orbit)", "ω_c (1/s)", "Q", "contacts/particle"]
    with open(stem + ".md", "w") as fh:
        fh.write(meta + "\n\n")
        fh.write("| " + " | ".join(mdh) + " |\n|" + "---|" * len(mdh) + "\n")
        for r in md:
            fh.write("| " + " | ".join(r) + " |\n")
    print(open(stem + ".md").read())


def write_ratio_table(stem: str, cs: list[Case], res: dict, meta: str) -> None:
    """chariklo-ratios.md/.csv: the ratio of each pair, in paper units, with its error."""
    header = ["pair", "gravity", "quantity", "ratio_paper", "ratio_err", "n_sigma",
              "ratio_SI", "both_steady", "verdict"]
    rows = []
    for num, den, what in PAIRS:
        for g, lab in GRAVITY.items():
            a, b = res[num].get(g), res[den].get(g)
            if a is None or b is None or a["status"] != "ok" or b["status"] != "ok":
                for q in QUANTITIES:  # left out by --only, or not finished
                    rows.append([what, lab, q, math.nan, math.nan, math.nan, math.nan, "no",
                                 "not evaluated: runs missing"])
                continue
            steady = a["steady"] and b["steady"]
            for q in QUANTITIES:
                r, e = ratio(*a[q + "*"], *b[q + "*"])
                rsi = a[q][0] / b[q][0] if b[q][0] else math.nan
                ns = abs(r - 1.0) / e if e > 0 else math.nan  # NaN > 0 is False
                if not math.isfinite(ns):
                    verdict = "no number"
                elif ns <= 2.0:
                    verdict = "same within 2σ"
                else:
                    verdict = f"differs ({ns:.1f}σ)"
                if not steady:
                    verdict += " (not both steady)"
                rows.append([what, lab, q, r, e, ns, rsi, "yes" if steady else "no", verdict])
    rp.write_table(stem, header, rows)
    with open(stem + ".md", "w") as fh:
        fh.write(meta + "\n\nRatios in the paper's units (each body's own r_p Ω and orbit); "
                 "the SI ratio adds the bodies' ratio of Ω (T_g: Ω², c_x: Ω, ω_c: Ω).\n\n")
        h = ["pair", "grav.", "quantity", "ratio (paper units)", "|ratio − 1|/σ", "ratio (SI)",
             "verdict"]
        fh.write("| " + " | ".join(h) + " |\n|" + "---|" * len(h) + "\n")
        for r in rows:
            fh.write(f"| {r[0]} | {r[1]} | {r[2]} | {pm(r[3], r[4])} | {r[5]:.1f} | "
                     f"{r[6]:.4f} | {r[8]} |\n")
    print(open(stem + ".md").read())


def plot_runs(path: str, cs: list[Case], res: dict, tables: dict[str, str]) -> None:
    """Five panels of the steady quantities per body (paper units), one of T_g(t)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(15, 8))
    ylab = {"T_g": "T_g / (r_p Ω)²", "c_x": "c_x / (r_p Ω)", "t_v": "t_v (r_p)",
            "omega_c": "ω_c (impacts per particle per orbit)", "Q": "Toomre Q"}
    x = np.arange(len(cs))
    for ax, q in zip(axes.flat, QUANTITIES, strict=False):
        for j, (g, lab) in enumerate(GRAVITY.items()):
            m = np.array([res[c.key].get(g, {}).get(q + "*", (math.nan,) * 2)[0] for c in cs])
            e = np.array([res[c.key].get(g, {}).get(q + "*", (math.nan,) * 2)[1] for c in cs])
            st = np.array([res[c.key].get(g, {}).get("steady", False) for c in cs])
            xs = x + (j - 0.5) * 0.2
            ax.errorbar(xs, m, yerr=e, fmt="o" if g == "none" else "s", color=f"C{j}",
                        ms=5, capsize=3, label=lab, mfc="none")
            ax.plot(xs[st], m[st], "o" if g == "none" else "s", color=f"C{j}", ms=5)
        ax.set_xticks(x)
        ax.set_xticklabels([c.short for c in cs], fontsize=6.5)
        ax.set_ylabel(ylab[q])
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8, title="filled: steady", title_fontsize=7)
    ax = axes.flat[5]
    for i, c in enumerate(cs):
        for g in GRAVITY:
            d = res[c.key].get(g)
            if d is None or d.get("status") != "ok":
                continue
            ts = io.read_run(d["file"]).timeseries
            f = c.freqs
            t = np.asarray(ts["t"]) / f.period
            ax.plot(t, np.asarray(ts["T_g"]) / (PARTICLE["radius"] * f.Omega) ** 2,
                    color=f"C{i}", ls="-" if g == "none" else "--", lw=0.8,
                    label=f"{c.key} {GRAVITY[g]}")
            if d["steady"]:
                ax.axvline(d["t_steady"] / f.period, color=f"C{i}", lw=0.5, ls=":")
    ax.set_yscale("log")
    ax.set_xlabel("t (orbits)")
    ax.set_ylabel("T_g / (r_p Ω)²")
    ax.set_title("T_g(t); dotted: start of the steady window", fontsize=8)
    ax.legend(fontsize=5, ncol=2)
    fig.suptitle("Same ring particles around Saturn-like and Chariklo bodies "
                 "(open: run not steady)", fontsize=10)
    rp.save(fig, path)


def plot_snapshots(path: str, cs: list[Case], res: dict) -> None:
    """The last face-on snapshot of every run (self-gravity: aggregates at r_h > 1.2)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(cs), figsize=(2.3 * len(cs), 5), squeeze=False)
    for i, c in enumerate(cs):
        for j, g in enumerate(GRAVITY):
            ax = axes[j, i]
            d = res[c.key].get(g)
            if d is None or d.get("status") != "ok":
                ax.set_axis_off()
                continue
            rh = roche_parameter(c.freqs, PARTICLE["particle_density"])["r_h"]
            rp.snapshot_panel(ax, None, d["file"],
                              f"{c.key} {GRAVITY[g]}\nr_h = {rh:.2f}")
            ax.set_xlabel("x (r_p)")
    rp.save(fig, path)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--chariklo-zeta", choices=("geometry", "paper"), default="geometry",
                   help="zeta of Chariklo's ring: from its stated geometry (default) or "
                        f"the paper's quoted {PAPER_ZETA_CHARIKLO}")
    p.add_argument("--chariklo-density", type=float, default=1000.0, metavar="KG/M3",
                   help="Chariklo's density (kg/m^3, assumed; default 1000)")
    p.add_argument("--theta-range", nargs=3, type=float, default=(0.4, 5.0, 47),
                   metavar=("START", "STOP", "N"), help="theta grid (default 0.4 5 47)")
    p.add_argument("--plot", metavar="FILE", help="write the Figure 15 analogue to FILE")
    r = p.add_argument_group("ring runs")
    r.add_argument("--run", action="store_true", help="also run the ring patches (Dask)")
    r.add_argument("--full", action="store_true",
                   help="Table 2's T1 size and the paper's 2.5e7 s (hours per run here)")
    r.add_argument("--out", default="repro-chariklo", help="output directory")
    r.add_argument("--scheduler", default=None,
                   help="address of an existing Dask scheduler (default: a LocalCluster)")
    r.add_argument("--workers", type=int, default=None,
                   help="LocalCluster workers (default: the number of cores)")
    r.add_argument("--orbits", type=float, default=None,
                   help="orbits per run (default 45; --full 775)")
    r.add_argument("--N", type=int, default=None, help="particles per run (overrides --tau)")
    r.add_argument("--tau", type=float, default=None,
                   help="initial optical depth (default 0.25; --full 0.05)")
    r.add_argument("--box", type=float, default=None,
                   help="T1 box side in particle radii (default 100; --full 300)")
    r.add_argument("--output-every", type=float, default=0.25, metavar="ORBITS",
                   help="time-series cadence in orbits (default 0.25)")
    r.add_argument("--seed", type=int, default=1, help="seed of the initial conditions")
    rp.add_selection_options(r)
    args = p.parse_args(argv)
    for name in ("orbits", "tau", "box", "output_every"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            p.error(f"--{name.replace('_', '-')} must be a finite number > 0, got {v}")
    if args.N is not None and args.N < 1:
        p.error(f"--N must be an integer >= 1, got {args.N}")
    if not (math.isfinite(args.chariklo_density) and args.chariklo_density > 0):
        p.error(f"--chariklo-density must be a finite number > 0 kg/m^3, "
                f"got {args.chariklo_density}")

    chariklo = Spheroid(a_r=CHARIKLO_A_R, theta=1.0 - CHARIKLO_OBLATENESS,
                        density=args.chariklo_density)
    zeta_geom = chariklo.zeta(CHARIKLO_RING)
    r_paper = chariklo.effective_radius * math.sqrt(PAPER_ZETA_CHARIKLO)
    print(f"Chariklo: a_r = {chariklo.a_r / 1e3:.1f} km, a_z = {chariklo.a_z / 1e3:.2f} km, "
          f"effective radius = {chariklo.effective_radius / 1e3:.2f} km")
    print(f"  zeta of a ring at {CHARIKLO_RING / 1e3:.0f} km from this geometry: {zeta_geom:.3f}")
    print(f"  the paper quotes zeta = {PAPER_ZETA_CHARIKLO}: that differs by "
          f"{PAPER_ZETA_CHARIKLO / zeta_geom - 1:+.1%}; it would need a ring at "
          f"{r_paper / 1e3:.1f} km for this body")
    if args.chariklo_zeta == "paper":
        r_chariklo = r_paper
        print(f"  using the paper's zeta = {PAPER_ZETA_CHARIKLO} (ring moved to "
              f"{r_chariklo / 1e3:.1f} km)")
    else:
        r_chariklo = CHARIKLO_RING
        print(f"  using the geometry's zeta = {zeta_geom:.3f} "
              "(--chariklo-zeta paper for the paper's value)")
    zeta_c = chariklo.zeta(r_chariklo)

    saturn = Spheroid(mass=SATURN_MASS, density=SATURN_DENSITY, theta=1.0)
    zeta_s = saturn.zeta(SATURN_RING)
    print(f"Saturn-like: effective radius = {saturn.effective_radius / 1e3:.0f} km, "
          f"zeta at {SATURN_RING / 1e3:.0f} km = {zeta_s:.3f}")
    print()
    print(f"{'body':<22} {'theta':>6} {'r [km]':>9} {'zeta':>7} {'Omega[1/s]':>11} "
          f"{'kappa[1/s]':>11} {'nu[1/s]':>11} {'xi[1/s^2]':>11} {'Psi[1/s]':>11} "
          f"{'kappa*':>7} {'Omega*':>7} {'nu*':>7} {'rRoche':>9}")
    print(describe("Saturn-like, sphere", saturn, SATURN_RING))
    print(describe(f"Saturn-like, θ={chariklo.theta:.3f}", saturn.with_theta(chariklo.theta),
                   SATURN_RING))
    print(describe("Chariklo", chariklo, r_chariklo))
    print("(rRoche in km for particles of 900 kg/m^3, paper eq. C.7; * = scaled by the "
          "equal-volume sphere, eq. 13)")

    start, stop, n = args.theta_range
    thetas = np.linspace(start, stop, int(n))
    curves = {f"Saturn zeta={zeta_s:.2f}": scaled_vs_theta(thetas, zeta_s),
              f"Chariklo zeta={zeta_c:.2f}": scaled_vs_theta(thetas, zeta_c)}
    print()
    print("Figure 15 analogue: kappa*, Omega*, nu* vs theta")
    header = "  theta " + " ".join(f"{name + ' ' + q:>26}" for name in curves
                                   for q in ("kappa*", "Omega*", "nu*"))
    print(header)
    for i, t in enumerate(thetas):
        vals = " ".join(f"{c[j][i]:26.5f}" for c in curves.values() for j in range(3))
        print(f"{t:7.3f} {vals}")
    print()
    # The paper (Sec. 6.1) finds kappa's maximum at theta ~ 2 for Saturn and none for
    # Chariklo; whether Chariklo's lies inside the range depends on which zeta is used.
    fine = np.linspace(start, stop, 2001)
    for label, z in (("Saturn", zeta_s), ("Chariklo, geometry", zeta_geom),
                     ("Chariklo, paper", PAPER_ZETA_CHARIKLO)):
        i = int(np.nanargmax(scaled_vs_theta(fine, z)[0]))
        note = ("interior maximum" if 0 < i < len(fine) - 1
                else "no interior maximum: kappa* rises over the whole range")
        print(f"  {label} (zeta = {z:.2f}): kappa* largest at theta = {fine[i]:.3f} "
              f"on [{start:g}, {stop:g}], {note}")

    if args.plot:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7, 5), layout="constrained")
        ax = fig.subplots()
        for (name, (k, o, nu)), ls in zip(curves.items(), ("-", "--"), strict=True):
            ax.plot(thetas, k, ls=ls, color="C0", label=rf"$\kappa^*$, {name}")
            ax.plot(thetas, o, ls=ls, color="C1", label=rf"$\Omega^*$, {name}")
            ax.plot(thetas, nu, ls=ls, color="C2", label=rf"$\nu^*$, {name}")
        ax.axvline(chariklo.theta, color="0.6", lw=0.8)
        ax.set(xlabel=r"$\theta = a_z/a_r$", ylabel="scaled frequency",
               title="Scaled frequencies vs axis ratio (paper Fig. 15 analogue)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")

    if args.run:
        run_rings(args)


if __name__ == "__main__":
    main()

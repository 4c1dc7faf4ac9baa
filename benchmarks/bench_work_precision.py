"""Run time against error: free epicycles, binary impacts and ring patches.

Parts (``--parts ...``; the first three by default), each writing its own section
of benchmarks/BENCHMARKS.md and a PNG next to it:

epicycles
    64 free particles on epicycles (amplitudes 1-10 m, guiding centres within
    +-150 m, vertical amplitudes ~1 m) around an oblate body (theta = 0.7, Saturn's
    mass and density, r_gc = 100,000 km: Omega, kappa, nu all different), boundary
    "none", no forces.  Position error after 100 orbits against the closed-form
    solution (written here, independently of the C flow) against CPU time, for
    ``ghill``, ``rk4`` and ``ias15`` + the Hill force, over a range of dt (for ias15:
    of its tolerance epsilon).  REBOUND's ``leapfrog`` + the Hill force, which
    blew up here (errors up to 4.7e106 m), is refused by `ringplug.attach`.
impacts
    16 isolated head-on pairs (t_contact = 32.3 s, no Hill terms to speak of),
    their touch falling at 16 evenly spread phases within a step
    (ringplug.contact.measure_effective_law).  Restitution and contact duration
    against steps per contact for ghill's exact contact scheme, ghill's force
    scheme and rk4, and at 13 steps per contact for eps = 0.1, 0.5, 0.9; with the
    cost of a step of each on the T1 patch, the cost ratio at equal impact
    accuracy.
patches
    The paper's T1 patch, non-gravitating and self-gravitating (the cut-off
    gravity of its Appendix A), spun up once with ghill at dt = 2.5 s and then
    branched: steady-state T_g, t_v and omega_c (`Patch.run`'s summary: means
    and block-averaging errors, inflated to the scatter of equally long means
    measured in a continuation of the spin-up) against dt for ghill and rk4, and
    against the gravity refresh interval.  The reference of each quantity is the
    run with the smallest dt (refresh interval); the cheapest setting is the
    largest dt (interval) whose three quantities agree with the reference within
    1 %, or within the combined statistical error (2 sigma).  The target "at equal
    accuracy ghill costs at most a quarter of rk4" compares the CPU time per orbit
    of each integrator's cheapest accurate dt.
rings
    The contact-accuracy comparison of two rings (``--ring A``: tau = 0.25,
    eps = 0.5 in a 100 m box; ``B``: the paper's T1, tau = 0.05, eps = 0.1;
    ``C``: tau = 0.5 with cut-off self-gravity) over ``--replicas`` spin-ups:
    box-RMS c_x and T_g of ghill (exact and force schemes) and rk4 at several
    dt against rk4 at 0.625 s; one ring per process (``--json``), tabulated by
    ``rings-report --ring-json a.json b.json``.
replicas
    The non-gravitating dt scan over ``--replicas`` independent spin-ups (seeds
    1..R), errors from the replica-to-replica scatter: the honest version of the
    patches part's comparison (~20 CPU minutes for R = 3).

    python benchmarks/bench_work_precision.py [--quick | --full] [--parts ...]

Default: tens of minutes on this machine.  ``--quick`` is a smoke run of a few
minutes whose patch numbers mean nothing; ``--full`` runs 60-orbit branches of a
10 times larger T1-density patch (N = 14324, hours).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import warnings

import numpy as np
import rebound

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _report import HERE, Timer, machine, write_section  # noqa: E402

import ringplug  # noqa: E402

G = 6.67430e-11
SATURN_MASS, SATURN_DENSITY, R_GC = 5.68e26, 687.0, 1.0e8


# ------------------------------------------------------------- epicycles ---
def exact_free(freqs: ringplug.Frequencies, s: np.ndarray, t: float) -> np.ndarray:
    """Closed form of the free generalised Hill equations at time t (explicit phase)."""
    Om, k, n2 = freqs.Omega, freqs.kappa, freqs.nu2
    x, y, z, vx, vy, vz = s.T
    C = vy + 2 * Om * x
    xg = 2 * Om * C / k**2
    A = x - xg
    kt = k * t
    out = np.empty_like(s)
    out[:, 0] = xg + A * np.cos(kt) + vx / k * np.sin(kt)
    out[:, 3] = -A * k * np.sin(kt) + vx * np.cos(kt)
    out[:, 4] = C - 2 * Om * out[:, 0]
    out[:, 1] = y + (C - 2 * Om * xg) * t - 2 * Om * (A * np.sin(kt) / k
                                                      + vx * (1 - np.cos(kt)) / k**2)
    nu = math.sqrt(n2)
    out[:, 2] = z * np.cos(nu * t) + vz / nu * np.sin(nu * t)
    out[:, 5] = -z * nu * np.sin(nu * t) + vz * np.cos(nu * t)
    return out


def epicycle_states(freqs: ringplug.Frequencies, n: int = 64, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xg = rng.uniform(-150, 150, n)
    amp = rng.uniform(1, 10, n)
    phase = rng.uniform(0, 2 * math.pi, n)
    k, Om = freqs.kappa, freqs.Omega
    x = xg + amp * np.cos(phase)
    vx = -amp * k * np.sin(phase)
    # guiding centre xg: C = kappa^2 xg / (2 Omega), vy = C - 2 Omega x
    vy = k**2 * xg / (2 * Om) - 2 * Om * x
    z = rng.normal(0, 1, n)
    vz = rng.normal(0, 1, n) * freqs.nu
    return np.column_stack([x, rng.uniform(-150, 150, n), z, vx, vy, vz])


def state_of(sim: rebound.Simulation) -> np.ndarray:
    xyz = np.empty((sim.N, 3))
    v = np.empty((sim.N, 3))
    sim.serialize_particle_data(xyz=xyz, vxvyvz=v)
    return np.hstack([xyz, v])


def free_sim(states: np.ndarray, freqs: ringplug.Frequencies, integrator: str,
             dt: float) -> rebound.Simulation:
    sim = rebound.Simulation()
    sim.G = G
    sim.gravity = "none"
    for s in states:
        sim.add(m=1.0, r=0.5, x=s[0], y=s[1], z=s[2], vx=s[3], vy=s[4], vz=s[5])
    ringplug.attach(sim, freqs, integrator)
    sim.dt = dt
    return sim


def run_epicycles(args: argparse.Namespace) -> None:
    freqs = ringplug.Spheroid(mass=SATURN_MASS, density=SATURN_DENSITY,
                              theta=0.7).frequencies(R_GC)
    P = freqs.period
    orbits = 100
    T = orbits * P
    s0 = epicycle_states(freqs)
    exact = exact_free(freqs, s0, T)
    per_orbit = [10, 30, 100, 300, 1000, 3000, 12907] if not args.quick else [10, 100, 1000]
    if args.full:
        per_orbit += [30000]
    results = {}
    for integ in ("ghill", "rk4", "ias15"):
        rows = []
        settings = per_orbit if integ != "ias15" else (
            [1e-3, 1e-5, 1e-7, 1e-9] if not args.quick else [1e-5, 1e-9])
        for val in settings:
            dt = P / val if integ != "ias15" else P / 100
            sim = free_sim(s0, freqs, integ, dt)
            if integ == "ias15":
                sim.integrator.epsilon = val
            n_steps = round(T / dt) if integ != "ias15" else None
            with Timer() as t:
                if integ == "ias15":
                    sim.integrate(T, exact_finish_time=1)
                else:
                    sim.steps(n_steps)
            # the time the particles evolved (REBOUND's two half-steps round sim.t)
            t_done = sim.t
            ref = exact if abs(t_done - T) < 1e-9 * T else exact_free(freqs, s0, t_done)
            with np.errstate(over="ignore", invalid="ignore"):   # a blown-up run
                err = float(np.max(np.linalg.norm(state_of(sim)[:, :3] - ref[:, :3], axis=1)))
            steps = sim.steps_done
            rows.append({"setting": val, "dt": dt if integ != "ias15" else T / max(steps, 1),
                         "steps": steps, "cpu": t.cpu, "wall": t.wall, "err": err})
            print(f"epicycles {integ:8s} {'eps' if integ == 'ias15' else 'P/dt'}={val:<8g} "
                  f"steps {steps:8d} cpu {t.cpu:8.3f} s  max position error {err:.3e} m",
                  flush=True)
        results[integ] = rows
    plot_path = os.path.join(HERE, "work_precision_epicycles.png")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for integ, rows in results.items():
        ax.loglog([max(r["cpu"], 1e-5) for r in rows], [max(r["err"], 1e-16) for r in rows],
                  "o-", label=integ + (" + Hill force" if integ == "ias15" else ""))
    ax.set_xlabel("CPU time for 100 orbits, 64 particles (s)")
    ax.set_ylabel("max position error after 100 orbits (m)")
    ax.set_title(f"free epicycles, theta = 0.7 (kappa/Omega = {freqs.kappa / freqs.Omega:.3f}, "
                 f"nu/Omega = {freqs.nu / freqs.Omega:.3f})", fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(plot_path, dpi=110)
    plt.close(fig)
    lines = [
        f"64 free particles (epicycle amplitudes 1-10 m, guiding centres within +-150 m), "
        f"Saturn-mass spheroid theta = 0.7 at 100,000 km (Omega = {freqs.Omega:.5e}, "
        f"kappa = {freqs.kappa:.5e}, nu = {freqs.nu:.5e} rad/s, P = {P:.1f} s), boundary none, "
        "100 orbits; error = largest distance from the closed-form solution. "
        f"{machine()}.", "",
        "| integrator | P/dt (ias15: epsilon) | steps | CPU (s) | max position error (m) |",
        "|---|---|---|---|---|"]
    for integ, rows in results.items():
        name = integ + (" + Hill force" if integ == "ias15" else "")
        for r in rows:
            lines.append(f"| {name} | {r['setting']:g} | {r['steps']} | {r['cpu']:.3g} | "
                         f"{r['err']:.2e} |")
    lines += ["", "ghill's drift is the exact flow: its error is round-off at any step. "
              "ias15 converges to round-off at a higher cost. REBOUND's leapfrog, which takes "
              "the velocity-dependent Coriolis term at the start-of-step velocity and whose "
              "epicycles grow exponentially, is refused by ringplug.attach.", "",
              "![epicycles](work_precision_epicycles.png)"]
    write_section("Work-precision: free epicycles (bench_work_precision.py)", "\n".join(lines))


# --------------------------------------------------------------- impacts ---
IMPACT_SPEED = 0.01     # m/s
T_CONTACT = 32.3        # s, P/1000 of Saturn at 100,000 km (add_contacts' default)
EPS_N = 0.1


def impact_run(integrator: str, steps_per_contact: float, eps_n: float = EPS_N,
               scheme: str = "force") -> dict:
    """16 touch phases of an isolated head-on impact (ringplug.contact's probe)."""
    from ringplug.contact import measure_effective_law

    dt = T_CONTACT / steps_per_contact
    with Timer() as t:
        e = measure_effective_law(integrator, dt, eps_n, T_CONTACT, scheme=scheme)
    return {"steps_per_contact": steps_per_contact, "dt": dt, "eps_n": eps_n,
            "eps_mean": e.eps_mean, "eps_spread": e.eps_spread, "dur_mean": e.duration_mean,
            "dur_spread": e.duration_spread, "cpu_per_impact": t.cpu / e.phases}


#: the integrators and contact schemes compared on isolated impacts
IMPACT_SCHEMES = (("ghill", "exact"), ("ghill", "force"), ("ghill_rk4", "force"))


def _scheme_label(integ: str, scheme: str) -> str:
    return {"ghill_rk4": "rk4"}.get(integ, integ) + f" ({scheme})"


def run_impacts(args: argparse.Namespace) -> None:
    spc = [1.1, 2.0, 3.0, 4.0, 5.0, 6.5, 8.0, 10.0, 12.92, 20.0, 30.0, 50.0, 100.0, 300.0]
    if args.quick:
        spc = [3.0, 5.0, 12.92, 30.0, 100.0]
    results = {}
    for integ, scheme in IMPACT_SCHEMES:
        rows = []
        for s in spc:
            if scheme == "force" and s < 3.0:
                continue            # refused: below 3 steps per contact
            r = impact_run(integ, s, EPS_N, scheme)
            rows.append(r)
            print(f"impacts {integ:9s} {scheme:5s} steps/contact {s:6.2f}: eps {r['eps_mean']:.6f} "
                  f"(+-{r['eps_spread']:.1e} over phases), duration {r['dur_mean']:.4f} s "
                  f"(+-{r['dur_spread']:.2f})", flush=True)
        results[(integ, scheme)] = rows
    # the targets: 13 steps per contact (dt = 2.5 s), eps = 0.1, 0.5, 0.9
    at_paper = []
    for eps in (0.1, 0.5, 0.9):
        for integ, scheme in IMPACT_SCHEMES:
            at_paper.append(impact_run(integ, 12.92, eps, scheme) | {"integ": integ,
                                                                       "scheme": scheme})
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for (integ, scheme), rows in results.items():
        s = [r["steps_per_contact"] for r in rows]
        lab = _scheme_label(integ, scheme)
        axes[0].loglog(s, [max(abs(r["eps_mean"] / EPS_N - 1), 1e-12) for r in rows], "o-",
                       label=lab)
        axes[1].loglog(s, [max(abs(r["dur_mean"] / T_CONTACT - 1), 1e-12) for r in rows], "o-",
                       label=lab)
    axes[0].set_ylabel("|eps / eps_n - 1| (mean over 16 phases)")
    axes[1].set_ylabel("|duration / t_contact - 1| (mean over 16 phases)")
    for ax in axes:
        ax.set_xlabel("steps per contact, t_contact / dt")
        ax.axvline(12.92, color="0.7", ls=":", label="paper: dt = 2.5 s")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(HERE, "work_precision_impacts.png"), dpi=110)
    plt.close(fig)
    ratio = step_cost_ratios()
    lines = [
        "16 isolated head-on pairs (R = 1 m, masses equal; the law is linear so the speed "
        "does not matter), t_contact = 32.3 s, no Hill terms, touches at 16 evenly spread "
        "phases of a step (`ringplug.contact.measure_effective_law`, what `add_contacts` runs "
        "at set-up); restitution = outgoing / incoming relative speed, duration = time in "
        "contact (exact scheme: from the closed-form flow; force scheme: sampled steps with "
        "a non-zero force x dt), mean over the phases (spread = their standard deviation). "
        f"{machine()}.", "",
        "**Targets at 13 steps per contact (dt = 2.5 s)**: eps and duration within 1 % for "
        "eps = 0.1, 0.5, 0.9.", "",
        "| integrator (scheme) | eps_n | eps (spread over phases) | eps error | duration (s) "
        "(spread) | duration error | within 1 % |",
        "|---|---|---|---|---|---|---|"]
    for r in at_paper:
        ee, de = r["eps_mean"] / r["eps_n"] - 1, r["dur_mean"] / T_CONTACT - 1
        lines.append(f"| {_scheme_label(r['integ'], r['scheme'])} | {r['eps_n']:g} | "
                     f"{r['eps_mean']:.6f} ({r['eps_spread']:.1e}) | {ee:+.2e} | "
                     f"{r['dur_mean']:.4f} ({r['dur_spread']:.2f}) | {de:+.2e} | "
                     f"{'yes' if abs(ee) <= 0.01 and abs(de) <= 0.01 else 'no'} |")
    lines += ["", f"Against steps per contact, eps_n = {EPS_N} (the force scheme is refused "
              "below 3 steps per contact, the exact one below 1):", "",
              "| integrator (scheme) | steps per contact | dt (s) | eps (spread) | eps error | "
              "duration (s) (spread) | duration error |", "|---|---|---|---|---|---|---|"]
    for (integ, scheme), rows in results.items():
        for r in rows:
            lines.append(
                f"| {_scheme_label(integ, scheme)} | {r['steps_per_contact']:g} | {r['dt']:.3g} "
                f"| {r['eps_mean']:.6f} ({r['eps_spread']:.1e}) | {r['eps_mean'] / EPS_N - 1:+.2e} "
                f"| {r['dur_mean']:.3f} ({r['dur_spread']:.2f}) | "
                f"{r['dur_mean'] / T_CONTACT - 1:+.2e} |")
    lines += ["", "Cost of a step on the T1 patch (N = 1432, dt = 2.5 s, contacts, no gravity; "
              "CPU, best of 3 x 2000 steps, alternating): " + ", ".join(
                  f"{k} {v:.3f}" for k, v in ratio.items()) + " (relative to rk4).", "",
              "| tolerance on eps and duration | " + " | ".join(
                  f"{_scheme_label(*k)}: steps per contact" for k in IMPACT_SCHEMES)
              + " | ghill exact cost / rk4 cost at equal accuracy |",
              "|---|" + "---|" * len(IMPACT_SCHEMES) + "---|"]
    for tol in (0.001, 0.01, 0.02, 0.05, 0.10):
        need = {k: steps_needed(results[k], tol) for k in IMPACT_SCHEMES}
        cells = [f"{need[k]:g}" if need[k] else f"> {max(spc):g}" for k in IMPACT_SCHEMES]
        g, k4 = need[("ghill", "exact")], need[("ghill_rk4", "force")]
        rel = (f"{g / k4 * ratio['ghill exact']:.2f}" if g and k4 else "-")
        lines.append(f"| {tol:.1%} | " + " | ".join(cells) + f" | {rel} |")
    lines += ["", "The force scheme's ghill kick takes the dashpot force -c v_n with the "
              "velocity half a kick behind the mid-step: a first-order error in the damping "
              "that lowers the restitution and shortens contacts (worst for the paper's "
              "overdamped eps = 0.1). The exact scheme follows each touching pair's normal "
              "motion in closed form (free flight, damped oscillator, the clipped force's "
              "zero, free flight), conjugated by free flight around ghill's half drifts: an "
              "isolated impact is exact (round-off) at any step and touch phase.", "",
              "![impacts](work_precision_impacts.png)"]
    write_section("Work-precision: binary impacts (bench_work_precision.py)", "\n".join(lines))


def steps_needed(rows: list[dict], tol: float) -> float | None:
    """Fewest steps per contact from which on eps and duration stay within ``tol``."""
    ok = None
    for r in sorted(rows, key=lambda r: -r["steps_per_contact"]):
        if abs(r["eps_mean"] / EPS_N - 1) <= tol and abs(r["dur_mean"] / T_CONTACT - 1) <= tol:
            ok = r["steps_per_contact"]
        else:
            break
    return ok


def step_cost_ratios(steps: int = 2000, repeats: int = 3) -> dict[str, float]:
    """CPU time of a step on the T1 patch, relative to an rk4 step."""
    sims = {}
    for name, integ, scheme in (("ghill exact", "ghill", "exact"),
                                ("ghill force", "ghill", "force"), ("rk4", "rk4", "force")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            p = ringplug.Patch(box="T1", tau0=0.05, integrator=integ, contact_scheme=scheme,
                               seed=1)
        p.sim.steps(200)
        sims[name] = p.sim
    best = {k: math.inf for k in sims}
    for _ in range(repeats):
        for k, sim in sims.items():
            with Timer() as t:
                sim.steps(steps)
            best[k] = min(best[k], t.cpu)
    return {k: best[k] / best["rk4"] for k in sims}


# --------------------------------------------------------------- patches ---
QUANTITIES = ("T_g", "t_v", "omega_c")


def _load(path: str) -> rebound.Simulation:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "You have to reset function pointers")
        return rebound.Simulation(path)


def spin_up(config: dict, orbits: float, path: str, windows: int, length: float) -> dict:
    """The common start of the branches, saved to ``path``, then ``windows`` x ``length``
    more orbits of the same run to measure how much means over ``length`` orbits scatter.

    Block averaging within one branch cannot see fluctuations slower than a few
    orbits (the T1 ring's thickness wanders over tens of orbits: over the 775-orbit
    Table 2 run, 30-orbit means of t_v scatter by 0.95 % while their blocking errors
    say 0.3 %), so each branch's error is taken as the larger of its blocking error
    and this empirical scatter.
    """
    p = ringplug.Patch(**config, dt=2.5, integrator="ghill", orbits=orbits)
    with Timer() as t:
        p.run(progress=False)
        p.sim.save_to_file(path)
        n0 = len(p.history.timeseries["t"])
        if windows:
            p.config.orbits = orbits + windows * length
            p.run(progress=False)
    ts = p.history.timeseries
    t0 = ts["t"][n0 - 1]
    scatter = {}
    for q in QUANTITIES if windows >= 2 else ():
        means = []
        for k in range(windows):
            sel = (ts["t"] > t0 + k * length * p.period) & \
                  (ts["t"] <= t0 + (k + 1) * length * p.period)
            x = np.asarray(ts[q])[sel]
            means.append(float(np.mean(x[np.isfinite(x)])))
        scatter[q] = float(np.std(means, ddof=1))
        scatter[q + "_mean"] = float(np.mean(means))
    print(f"spin-up {config} {orbits} + {windows} x {length} orbits: cpu {t.cpu:.0f} s; "
          + ", ".join(f"{q} {scatter[q + '_mean']:.4g} (scatter of {length}-orbit means "
                      f"{scatter[q] / abs(scatter[q + '_mean']):.2%})" for q in QUANTITIES
                      if q in scatter), flush=True)
    return {"cpu": t.cpu, "orbits": orbits, "windows": windows, "length": length,
            "scatter": scatter}


def branch(config: dict, start: str, integrator: str, dt: float, orbits: float,
           every: int | None = None) -> dict:
    """A `Patch.run` of ``orbits`` from the spun-up state with another dt/integrator."""
    sim = _load(start)
    sim.dt = dt
    sim.steps_done = 0   # Patch.run counts its steps from 0; the time goes on (shear slip)
    cfg = dict(config)
    if every is not None:
        cfg["gravity_every"] = every
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # few steps per contact: intended
        p = ringplug.Patch._from_checkpoint(ringplug.PatchConfig(
            **cfg, dt=dt, integrator=integrator, orbits=orbits), sim)
        with Timer() as t:
            summary = p.run(progress=False)
    row = {"integrator": integrator, "dt": dt, "every": every, "orbits": orbits,
           "cpu_per_orbit": t.cpu / orbits, "wall_per_orbit": t.wall / orbits,
           "steady": summary["steady"], "max_overlap": p.contacts.max_overlap}
    for q in QUANTITIES:
        row[q] = summary[f"{q}_mean"]
        row[q + "_block"] = row[q + "_err"] = summary[f"{q}_err"]
    print(f"  {integrator:5s} dt {dt:6.3f} every {every}: " + ", ".join(
        f"{q} {row[q]:.4g} +- {row[q + '_err']:.2g}" for q in QUANTITIES)
        + f"  cpu/orbit {row['cpu_per_orbit']:.2f} s, steady {row['steady']}", flush=True)
    return row


def compare(rows: list[dict], ref: dict) -> None:
    """Mark each row: within 1 % of the reference, within 2 combined sigma."""
    for r in rows:
        r["is_ref"] = r is ref
        r["dev"] = {}
        within1, within_stat, resolved = True, True, True
        for q in QUANTITIES:
            d = r[q] - ref[q]
            sig = math.hypot(r[q + "_err"], ref[q + "_err"]) if r is not ref else 0.0
            r["dev"][q] = (d / ref[q], sig / abs(ref[q]))
            within1 &= abs(d) <= 0.01 * abs(ref[q])
            within_stat &= abs(d) <= 2.0 * sig
            resolved &= 2.0 * sig <= 0.01 * abs(ref[q])
        r["within1"] = within1 and resolved
        r["resolved1"] = resolved
        r["within_stat"] = within_stat


def cheapest(rows: list[dict], key: str) -> dict | None:
    """The cheapest row that passes ``key``, the reference row itself not counted
    (it passes trivially)."""
    ok = [r for r in rows if r[key] and not r.get("is_ref")]
    return min(ok, key=lambda r: r["cpu_per_orbit"]) if ok else None


def patch_table(rows: list[dict], ref: dict, what: str) -> list[str]:
    lines = [f"| {what} | integrator | dt (s) | refresh every | " + " | ".join(
        f"{q} (dev. from ref., 1 sigma)" for q in QUANTITIES)
        + " | steady | CPU s/orbit | within 1 % | within 2 sigma |",
        "|---|---|---|---|" + "---|" * len(QUANTITIES) + "---|---|---|---|"]
    for r in rows:
        cells = []
        for q in QUANTITIES:
            dv, sg = r["dev"][q]
            cells.append(f"{r[q]:.4g} +- {r[q + '_err']:.2g} ({dv:+.1%}, {sg:.1%})")
        w1 = "ref." if r is ref else ("yes" if r["within1"] else
                                      ("no" if r["resolved1"] else "unresolved"))
        ws = "ref." if r is ref else ("yes" if r["within_stat"] else "no")
        lines.append(f"| {what} | {r['integrator']} | {r['dt']:g} | {r['every'] or '-'} | "
                     + " | ".join(cells)
                     + f" | {r['steady']} | {r['cpu_per_orbit']:.2f} | {w1} | {ws} |")
    return lines


def inflate(rows: list[dict], spin: dict) -> None:
    """Each branch's error: the larger of its blocking error and the spin-up's
    empirical scatter of means over as many orbits (scaled by sqrt(length))."""
    for r in rows:
        for q in QUANTITIES:
            emp = spin["scatter"][q] * math.sqrt(spin["length"] / r["orbits"])
            r[q + "_err"] = max(r[q + "_block"], emp)


def run_patches(args: argparse.Namespace) -> None:
    import tempfile

    if args.quick:
        spin, windows, length, sg_spin, sg_windows, sg_length = 10, 2, 5, 5, 2, 4
        dts = {"ghill": [1.25, 2.5, 5.0], "rk4": [1.25, 5.0]}
        everies, sg_dts = [5, 50, 250], {"ghill": [2.5], "rk4": [2.5]}
        n_part = 1432
    elif args.full:
        spin, windows, length, sg_spin, sg_windows, sg_length = 60, 4, 60, 40, 4, 40
        dts = {"ghill": [0.3125, 0.625, 1.25, 2.5, 3.23, 5.0, 6.46, 8.07],
               "rk4": [0.625, 1.25, 2.5, 3.23, 5.0, 6.46, 8.07]}
        everies = [1, 5, 10, 25, 50, 100, 250, 500]
        sg_dts = {"ghill": [1.25, 2.5, 5.0], "rk4": [1.25, 2.5, 5.0]}
        n_part = 14324     # tau0 = 0.05 in a 948 m box: fluctuations / sqrt(10)
    else:
        spin, windows, length, sg_spin, sg_windows, sg_length = 60, 4, 40, 30, 4, 20
        dts = {"ghill": [0.625, 1.25, 2.5, 5.0, 8.07], "rk4": [1.25, 2.5, 5.0, 8.07]}
        everies = [5, 25, 50, 100, 250]
        sg_dts = {"ghill": [1.25, 2.5, 5.0], "rk4": [1.25, 2.5, 5.0]}
        n_part = 1432
    side = math.sqrt(n_part * math.pi / 0.05)
    where = machine()
    with tempfile.TemporaryDirectory() as d:
        # -- non-gravitating: dt scan, both integrators
        cfg = {"box": "T1", "N": n_part, "box_x": side, "box_y": side, "gravity": "none",
               "seed": 1}
        start = os.path.join(d, "nograv.bin")
        su = spin_up(cfg, spin, start, windows, length)
        rows = [branch(cfg, start, integ, dt, length) for integ in dts for dt in dts[integ]]
        inflate(rows, su)
        ref = min((r for r in rows if r["integrator"] == "rk4"), key=lambda r: r["dt"])
        compare(rows, ref)
        ng = {"rows": rows, "ref": ref, "spin": su}
        # -- self-gravitating (cut-off gravity): refresh scan at dt = 2.5 s, dt scan at a
        #    fixed refresh time of 125 s
        sg_cfg = {**cfg, "gravity": "cutoff"}
        sg_start = os.path.join(d, "grav.bin")
        sg_su = spin_up({**sg_cfg, "gravity_every": 50}, sg_spin, sg_start, sg_windows,
                        sg_length)
        ev_rows = [branch(sg_cfg, sg_start, "ghill", 2.5, sg_length, every=k) for k in everies]
        inflate(ev_rows, sg_su)
        ev_ref = min(ev_rows, key=lambda r: r["every"])
        compare(ev_rows, ev_ref)
        dt_rows = [branch(sg_cfg, sg_start, integ, dt, sg_length, every=max(1, round(125 / dt)))
                   for integ in sg_dts for dt in sg_dts[integ]]
        inflate(dt_rows, sg_su)
        dt_ref = min(dt_rows, key=lambda r: (r["dt"], r["integrator"] != "rk4"))
        compare(dt_rows, dt_ref)
    plot_patches(ng["rows"], ev_rows, dt_rows)

    # -- verdicts
    def verdict(rows: list[dict], key: str) -> tuple[str, float | None]:
        def pick(integ: str) -> dict | None:
            mine = [r for r in rows if r["integrator"] == integ]
            return cheapest(mine, key) or next((r for r in mine if r["is_ref"]), None)

        g, k = pick("ghill"), pick("rk4")
        if g is None or k is None:
            return (f"no {'ghill' if g is None else 'rk4'} setting qualifies", None)
        ratio = g["cpu_per_orbit"] / k["cpu_per_orbit"]
        return (f"ghill dt = {g['dt']:g} s ({g['cpu_per_orbit']:.2f} CPU s/orbit) vs rk4 dt = "
                f"{k['dt']:g} s ({k['cpu_per_orbit']:.2f}): ratio {ratio:.2f}", ratio)

    ng_stat, ng_ratio = verdict(ng["rows"], "within_stat")
    ng_one, ng_ratio1 = verdict(ng["rows"], "within1")
    sg_stat, sg_ratio = verdict(dt_rows, "within_stat")
    ev_best = cheapest(ev_rows, "within_stat")
    ev_best1 = cheapest(ev_rows, "within1")
    met = ng_ratio is not None and ng_ratio <= 0.25
    emp = ", ".join(f"{q} {su['scatter'][q] / abs(su['scatter'][q + '_mean']):.2%}"
                    for q in QUANTITIES)
    sg_emp = ", ".join(f"{q} {sg_su['scatter'][q] / abs(sg_su['scatter'][q + '_mean']):.2%}"
                       for q in QUANTITIES)
    lines = [
        f"T1-density patch (N = {n_part}, tau0 = 0.05, {side:.0f} m shear box, spherical Saturn "
        "at 100,000 km, eps_n = 0.1, t_contact = 32.3 s), spun up with ghill at dt = 2.5 s "
        f"({spin} orbits without gravity, {sg_spin} with the cut-off gravity every 50 steps), "
        f"then branched for {length} (self-gravitating: {sg_length}) orbits per setting; means "
        "from `Patch.run`'s summary (steady-state window, block averaging). The 1-sigma error "
        "of a branch is the larger of its blocking error and the scatter of "
        f"{length}-orbit ({sg_length}-orbit) means over {windows} further windows of the "
        f"spin-up run ({emp}; self-gravitating: {sg_emp}): blocking inside one branch misses "
        "the ring's slow wander (over the 775-orbit Table 2 run 30-orbit means of t_v scatter "
        "by 0.95 % while their blocking errors say 0.3 %). Deviations are from the reference "
        "row (smallest dt, rk4; smallest refresh interval); 'within 1 %' needs all of T_g, "
        "t_v, omega_c within 1 % *and* 2 combined sigma below 1 % (else 'unresolved'); "
        "'within 2 sigma' compares with the combined statistical error (so a bias smaller "
        f"than that passes). CPU seconds per orbit of this process. {where}.", "",
        "### Non-gravitating: dt", ""]
    lines += patch_table(ng["rows"], ng["ref"], "no gravity")
    lines += ["", "### Self-gravitating (cut-off gravity, 50 rp): refresh interval at dt = 2.5 s",
              ""]
    lines += patch_table(ev_rows, ev_ref, "cut-off")
    lines += ["", "### Self-gravitating: dt at a fixed refresh time (every x dt = 125 s)", ""]
    lines += patch_table(dt_rows, dt_ref, "cut-off")
    lines += [
        "", "### Cheapest settings and the target", "",
        f"* Non-gravitating, within the statistical error: {ng_stat}.",
        f"* Non-gravitating, within 1 %: {ng_one}.",
        f"* Self-gravitating dt scan, within the statistical error: {sg_stat}.",
        "* Self-gravitating refresh interval, cheapest within the statistical error: "
        + (f"every {ev_best['every']} ({ev_best['cpu_per_orbit']:.2f} CPU s/orbit)"
           if ev_best else "none but the reference") + "; within 1 %: "
        + (f"every {ev_best1['every']}" if ev_best1 else "none shown at this length") + ".",
        "* Target 'at equal accuracy ghill costs at most a quarter of rk4' (non-gravitating, "
        "equal accuracy = within the statistical error of the reference): "
        + (f"ratio {ng_ratio:.2f}, **{'met' if met else 'not met'}**." if ng_ratio is not None
           else "**not established** (no qualifying setting)."),
        "", "![patches](work_precision_patches.png)"]
    write_section("Work-precision: ring patches (bench_work_precision.py)", "\n".join(lines))


def run_replicas(args: argparse.Namespace) -> None:
    """The non-gravitating dt scan over independent replicas (spin-ups with seeds 1..R).

    One branch per setting cannot tell a 2-3 % bias from the ring's slow wander (the
    errors of single 40-orbit branches are underestimated even after inflation).
    Independent replicas give the honest error: the standard deviation of the R
    replica means divided by sqrt(R).
    """
    import tempfile

    R = args.replicas
    spin, length = (10, 5) if args.quick else (60, 40)
    # rk4 on every dt ghill gets from 1.25 s up, so that the cheapest accurate setting of
    # each is found on the same grid (rk4 at 0.625 s would only refine the reference)
    dts = {"ghill": [0.625, 1.25, 2.5, 5.0], "rk4": [1.25, 2.5, 5.0]}
    if args.quick:
        dts = {"ghill": [1.25, 5.0], "rk4": [1.25]}
    per: dict[tuple[str, float], list[dict]] = {}
    with tempfile.TemporaryDirectory() as d:
        for seed in range(1, R + 1):
            cfg = {"box": "T1", "tau0": 0.05, "gravity": "none", "seed": seed}
            start = os.path.join(d, f"seed{seed}.bin")
            spin_up(cfg, spin, start, 0, length)
            for integ in dts:
                for dt in dts[integ]:
                    per.setdefault((integ, dt), []).append(branch(cfg, start, integ, dt, length))
    rows = []
    for (integ, dt), reps in per.items():
        row = {"integrator": integ, "dt": dt, "every": None, "orbits": length * R,
               "cpu_per_orbit": float(np.mean([r["cpu_per_orbit"] for r in reps])),
               "steady": sum(bool(r["steady"]) for r in reps), "replicas": reps}
        for q in QUANTITIES:
            x = np.array([r[q] for r in reps])
            row[q] = float(x.mean())
            spread = float(x.std(ddof=1)) / math.sqrt(R) if R > 1 else 0.0
            block = float(np.sqrt(np.sum([r[q + "_block"] ** 2 for r in reps]))) / R
            row[q + "_err"] = max(spread, block)
            row[q + "_spread"] = float(x.std(ddof=1)) if R > 1 else math.nan
        rows.append(row)
    ref = min((r for r in rows if r["integrator"] == "rk4"), key=lambda r: r["dt"])
    compare(rows, ref)
    g = cheapest([r for r in rows if r["integrator"] == "ghill"], "within_stat")
    k = cheapest([r for r in rows if r["integrator"] == "rk4"], "within_stat") or ref
    lines = [
        f"The non-gravitating T1 patch (N = 1432, tau0 = 0.05) dt scan over {R} independent "
        f"replicas: spin-ups of {spin} orbits (ghill, dt = 2.5 s) with seeds 1..{R}, then "
        f"{length}-orbit branches per setting; each row is the mean of the {R} replica means, "
        f"its 1-sigma error their standard deviation / sqrt({R}) (or the combined blocking "
        "error, if larger); 'spread' is the standard deviation of a single replica's mean. "
        f"Reference: rk4 at the smallest dt. {machine()}."
        + (" **--quick smoke run: too short to mean anything.**" if args.quick else ""), "",
        "| integrator | dt (s) | " + " | ".join(
            f"{q} (dev., 1 sigma; spread of one replica)" for q in QUANTITIES)
        + " | CPU s/orbit | within 2 sigma |",
        "|---|---|" + "---|" * len(QUANTITIES) + "---|---|"]
    for r in rows:
        cells = []
        for q in QUANTITIES:
            dv, sg = r["dev"][q]
            cells.append(f"{r[q]:.4g} +- {r[q + '_err']:.2g} ({dv:+.1%}, {sg:.1%}; "
                         f"{r[q + '_spread'] / abs(r[q]):.1%})")
        ws = "ref." if r["is_ref"] else ("yes" if r["within_stat"] else "no")
        lines.append(f"| {r['integrator']} | {r['dt']:g} | " + " | ".join(cells)
                     + f" | {r['cpu_per_orbit']:.2f} | {ws} |")
    if g is not None:
        ratio = g["cpu_per_orbit"] / k["cpu_per_orbit"]
        verdict = (f"cheapest within 2 sigma: ghill dt = {g['dt']:g} s ({g['cpu_per_orbit']:.2f} "
                   f"CPU s/orbit), rk4 dt = {k['dt']:g} s ({k['cpu_per_orbit']:.2f}): ghill / rk4 "
                   f"= {ratio:.2f}, target <= 0.25 **{'met' if ratio <= 0.25 else 'not met'}**")
    else:
        verdict = ("no ghill setting is within 2 sigma of the reference: the target <= 0.25 is "
                   "**not met** in the scanned range")
    lines += ["", f"At equal accuracy (within the replicas' statistical error): {verdict}."]
    write_section("Work-precision: ring patches over replicas (bench_work_precision.py)",
                  "\n".join(lines))


def plot_patches(ng_rows: list[dict], ev_rows: list[dict], dt_rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 3, figsize=(12, 9), squeeze=False)
    panels = [(ng_rows, "dt", "no gravity: dt (s)"), (dt_rows, "dt", "cut-off gravity: dt (s)"),
              (ev_rows, "every", "cut-off gravity: refresh every (steps), dt = 2.5 s")]
    for col, (rows, xkey, title) in enumerate(panels):
        for row_i, q in enumerate(QUANTITIES):
            ax = axes[row_i][col]
            for integ, mk in (("ghill", "o"), ("rk4", "s")):
                rs = sorted((r for r in rows if r["integrator"] == integ), key=lambda r: r[xkey])
                if rs:
                    ax.errorbar([r[xkey] for r in rs], [r[q] for r in rs],
                                yerr=[r[q + "_err"] for r in rs], marker=mk, capsize=3,
                                label=integ)
            ax.set_xscale("log")
            ax.set_ylabel(q)
            if row_i == 0:
                ax.set_title(title, fontsize=9)
            if row_i == 2:
                ax.set_xlabel(xkey)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(HERE, "work_precision_patches.png"), dpi=100)
    plt.close(fig)


# ----------------------------------------------------------------- rings ---
#: the rings of the contact-accuracy comparison: (label, PatchConfig keys, spin-up orbits)
RINGS = {
    "A": ("tau = 0.25, eps = 0.5 (100 m box)",
          {"box_x": 100.0, "box_y": 100.0, "tau0": 0.25, "eps_n": 0.5}, 20),
    "B": ("tau = 0.05, eps = 0.1 (paper T1)", {"box": "T1", "tau0": 0.05, "eps_n": 0.1}, 60),
    "C": ("tau = 0.5, eps = 0.1, cut-off self-gravity (60 m box)",
          {"box_x": 60.0, "box_y": 60.0, "tau0": 0.5, "eps_n": 0.1, "gravity": "cutoff",
           "gravity_cutoff": 30.0}, 15),
}
#: the settings of each branch, cheapest first: (integrator, contact scheme, dt); the last
#: ones are the references (rk4 at 0.625 s where affordable, else ghill exact at 0.625 s)
RING_SETTINGS = [("ghill", "exact", 10.0), ("ghill", "exact", 5.0), ("ghill", "exact", 2.5),
                 ("ghill", "force", 2.5), ("rk4", "force", 2.5), ("ghill", "exact", 0.625),
                 ("rk4", "force", 0.625)]


def box_rms(sim: rebound.Simulation, Psi: float) -> tuple[float, float, float]:
    """Box-RMS velocity dispersions about the mean shear flow (m/s)."""
    xyz = np.empty((sim.N, 3))
    v = np.empty((sim.N, 3))
    sim.serialize_particle_data(xyz=xyz, vxvyvz=v)
    v[:, 1] -= Psi * xyz[:, 0]
    c = v.std(axis=0)
    return float(c[0]), float(c[1]), float(c[2])


def ring_branch(cfg: dict, blob: bytes, integrator: str, scheme: str, dt: float,
                orbits: float, skip: float, velocity_factor: float = 1.0) -> dict:
    """``orbits`` from a spun-up state (bytes of a saved simulation); box-RMS c_x, T_g
    sampled every 1/8 orbit after the first ``skip`` orbits.  ``velocity_factor``
    scales every velocity relative to the mean shear flow at the start (a T_g
    perturbation, to measure how the ring relaxes)."""
    import tempfile

    with tempfile.NamedTemporaryFile(suffix=".bin") as f:
        f.write(blob)
        f.flush()
        sim = _load(f.name)
    sim.dt = dt
    every = cfg.get("gravity_every", 50)
    c = {**cfg, "dt": dt, "integrator": integrator, "contact_scheme": scheme}
    if "gravity" in cfg:   # the same refresh interval in time as 50 steps of 2.5 s
        c["gravity_every"] = max(1, round(every * 2.5 / dt))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # few steps per contact: intended
        p = ringplug.Patch._from_checkpoint(ringplug.PatchConfig(**c, orbits=orbits), sim)
    if velocity_factor != 1.0:
        psi = p.frequencies.Psi
        for q in sim.particles:
            shear = psi * q.x
            q.vx *= velocity_factor
            q.vz *= velocity_factor
            q.vy = shear + velocity_factor * (q.vy - shear)
    P = p.period
    n_out = int(round(orbits * 8))
    steps = int(round(P / 8 / dt))
    if "gravity" in cfg:
        steps = max(c["gravity_every"], steps // c["gravity_every"] * c["gravity_every"])
    cx, tg = [], []
    imp0 = p.contacts.impacts
    t_skip = sim.t + skip * P
    with Timer() as t:
        for _ in range(n_out):
            sim.steps(steps)
            if sim._status > 0:
                raise RuntimeError(f"branch {integrator} {scheme} {dt} failed")
            if sim.t >= t_skip:
                x, y, z = box_rms(sim, p.frequencies.Psi)
                cx.append(x)
                tg.append((x * x + y * y + z * z) / 3.0)
    span = n_out * steps * dt
    return {"integrator": integrator, "scheme": scheme, "dt": dt, "cx": float(np.mean(cx)),
            "Tg": float(np.mean(tg)), "cpu_per_orbit": t.cpu / (span / P),
            # the samples, for paired and blocked errors in rings-report
            "cx_series": [float(f"{x:.6g}") for x in cx],
            "Tg_series": [float(f"{x:.6g}") for x in tg],
            "builds": p.contacts.builds,
            "impact_rate": (p.contacts.impacts - imp0) / span / sim.N,
            "max_overlap": p.contacts.max_overlap,
            "eps_effective": p.contacts.effective.eps_mean if p.contacts.effective else None}


def _parse_setting(text: str) -> tuple[str, str, float, float | None]:
    """'ghill:exact:2.5' -> ('ghill', 'exact', 2.5, None); an optional fourth field
    replaces the ring's eps_n in that branch ('ghill:exact:2.5:0.4944')."""
    try:
        integ, scheme, dt, *eps = text.split(":")
        if integ not in ("ghill", "rk4") or scheme not in ("exact", "force") or len(eps) > 1:
            raise ValueError
        return integ, scheme, float(dt), (float(eps[0]) if eps else None)
    except ValueError:
        raise SystemExit(f"--ring-settings: {text!r} is not integrator:scheme:dt[:eps_n] "
                         "with integrator ghill or rk4, scheme exact or force, dt in s") from None


def run_rings(args: argparse.Namespace) -> None:
    import json

    label, ring_cfg, spin_orbits = RINGS[args.ring]
    orbits, skip = (4, 1) if args.quick else (args.ring_orbits, 4)
    if args.quick:
        spin_orbits = 3
    out = {"ring": args.ring, "label": label, "orbits": orbits, "skip": skip,
           "spin_orbits": spin_orbits, "replicas": []}
    if args.ring_settings:
        settings = [_parse_setting(x) for x in args.ring_settings]
    else:
        settings = [(*x, None) for x in
                    (RING_SETTINGS if args.with_rk4_reference else RING_SETTINGS[:-1])]
    out["spin_dt"] = args.spin_dt
    for seed in range(args.first_seed, args.first_seed + args.replicas):
        import tempfile

        p = ringplug.Patch(**ring_cfg, dt=args.spin_dt, integrator="ghill", seed=seed,
                           orbits=spin_orbits)
        with Timer() as t:
            p.sim.integrate(p.sim.t + spin_orbits * p.period, exact_finish_time=0)
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "spun-up.bin")   # a new file: save_to_file appends
            p.sim.save_to_file(path)
            blob = open(path, "rb").read()
        print(f"ring {args.ring} seed {seed}: N = {p.sim.N}, spin-up {spin_orbits} orbits "
              f"cpu {t.cpu:.0f} s", flush=True)
        rows = []
        for integ, scheme, dt, eps in settings:
            cfg = {**ring_cfg, **({"gravity_every": 50} if "gravity" in ring_cfg else {}),
                   **({"eps_n": eps} if eps is not None else {})}
            r = ring_branch(cfg, blob, integ, scheme, dt, orbits, skip)
            r["eps_n"] = eps
            rows.append(r)
            print(f"  {integ:5s} {scheme:5s} dt {dt:6.3f}: c_x {r['cx']:.5g} T_g {r['Tg']:.5g} "
                  f"impacts/particle/s {r['impact_rate']:.4g} cpu/orbit "
                  f"{r['cpu_per_orbit']:.2f}", flush=True)
            # written after every branch: a partial run still reports what it measured
            done = out["replicas"] + [{"seed": seed, "N": p.sim.N, "rows": rows}]
            with open(args.json, "w") as fh:
                json.dump({**out, "replicas": done, "machine": machine()}, fh, indent=1)
        out["replicas"].append({"seed": seed, "N": p.sim.N, "rows": rows})


def _blocking_error(x: np.ndarray, block: int) -> float:
    """Standard error of the mean of a correlated series from means of ``block`` samples."""
    nb = len(x) // block
    if nb < 2:
        return math.nan
    m = x[:nb * block].reshape(nb, block).mean(axis=1)
    return float(m.std(ddof=1) / math.sqrt(nb))


def _mean_se(v: list[float]) -> tuple[float, float]:
    a = np.asarray(v, dtype=float)
    return float(a.mean()), (float(a.std(ddof=1) / math.sqrt(len(a))) if len(a) > 1
                             else math.nan)


def rings_report(args: argparse.Namespace) -> None:
    """The BENCHMARKS.md section from the JSON files of run_rings.

    Two errors per setting: unpaired (the replica means' scatter, pooled over the
    settings, as a difference of two independent settings) and paired (the scatter
    over replicas of each replica's relative difference from the reference branch of
    the same spin-up: what sharing the start cancels, it cancels).  The verdict uses
    the paired error when there are at least 3 paired replicas.
    """
    import json

    lines = []
    by_ring: dict[str, dict] = {}
    for path in args.ring_json:   # several files of one ring (other seeds) are merged
        res = json.load(open(path))
        for rep in res["replicas"]:
            rep.setdefault("orbits", res["orbits"])
            rep.setdefault("skip", res["skip"])
        if res["ring"] in by_ring:
            by_ring[res["ring"]]["replicas"] += res["replicas"]
            by_ring[res["ring"]].setdefault("machines", []).append(res.get("machine", ""))
        else:
            res["machines"] = [res.get("machine", "")]
            by_ring[res["ring"]] = res
    for res in by_ring.values():
        reps = res["replicas"]

        def key(r: dict) -> tuple[str, str, float, float | None]:
            return (r["integrator"], r["scheme"], r["dt"], r.get("eps_n"))

        keys: list[tuple[str, str, float]] = []
        for rep in reps:
            keys += [key(r) for r in rep["rows"] if key(r) not in keys]
        keys.sort(key=lambda k: (-k[2], k[0] != "ghill", k[1] != "exact", k[3] or 0.0))
        have = {k: [rep for rep in reps if any(key(r) == k for r in rep["rows"])]
                for k in keys}

        def row_of(rep: dict, k: tuple[str, str, float]) -> dict:
            return next(r for r in rep["rows"] if key(r) == k)

        stats = {k: {q: _mean_se([row_of(rep, k)[q] for rep in have[k]])
                     for q in ("cx", "Tg", "cpu_per_orbit", "impact_rate")} for k in keys}
        ref_key = ("rk4", "force", 0.625, None)
        if len(have.get(ref_key, [])) < 3:
            ref_key = ("ghill", "exact", 0.625, None)
        ref = stats[ref_key]
        # The scatter of one setting's replica mean, pooled over the settings (they
        # differ by less than it): a steadier estimate than each setting's own.
        pooled = {q: math.sqrt(float(np.nanmean([stats[k][q][1] ** 2 * len(have[k])
                                                 for k in keys]))) for q in ("cx", "Tg")}
        # Blocking error of one branch mean (blocks of 2 orbits) against the replica
        # scatter: if the first is much smaller, branch means wander on longer times.
        block = [_blocking_error(np.asarray(row_of(rep, ref_key)["Tg_series"]), 16)
                 / row_of(rep, ref_key)["Tg"] for rep in have[ref_key]
                 if "Tg_series" in row_of(rep, ref_key)]
        seeds = sorted(rep["seed"] for rep in reps)
        orbits = sorted({rep["orbits"] for rep in reps})
        skip = sorted({rep["skip"] for rep in reps})
        lines += [
            f"**Ring {res['ring']}: {res['label']}**, N = {reps[0]['N']}, {len(reps)} replicas "
            f"(seeds {', '.join(map(str, seeds))}: spin-up {res['spin_orbits']} orbits with "
            f"ghill exact at {res.get('spin_dt', 2.5):g} s, then "
            f"{'/'.join(f'{o:g}' for o in orbits)} orbits per setting from the same state, "
            f"the first {'/'.join(f'{x:g}' for x in skip)} not averaged); box-RMS c_x and "
            "T_g sampled every 1/8 orbit. Reference: "
            f"{ref_key[0]} ({ref_key[1]}) at 0.625 s. Columns: mean of the replica means "
            "+- their standard error; 'unpaired': deviation from the reference in units of "
            "the standard error of a difference of independent settings, sqrt(2/R) x the "
            "scatter of one replica mean pooled over the settings (T_g: "
            f"{pooled['Tg'] / ref['Tg'][0]:.1%} per replica, c_x "
            f"{pooled['cx'] / ref['cx'][0]:.1%}); 'paired': mean over replicas of each "
            "replica's relative difference from its own reference branch +- its standard "
            "error (sigma); 'halves': the paired T_g difference over the first and the "
            "second half of the averaged window. The blocking error (2-orbit blocks) of "
            "one reference branch's T_g mean is "
            f"{np.nanmean(block) if block else math.nan:.1%}.", "",
            "| integrator | scheme | dt (s) | R | c_x (m/s) | unpaired | paired c_x "
            "| T_g (m^2/s^2) | unpaired | paired T_g | halves T_g | impacts per particle "
            "per s | CPU s/orbit | within 1 sigma |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for k in keys:
            s = stats[k]
            cells, ok = [], True
            paired_reps = [rep for rep in have[k] if rep in have[ref_key]]
            for q in ("cx", "Tg"):
                m, e = s[q]
                mr, _er = ref[q]
                sig = pooled[q] * math.sqrt(1.0 / len(have[k]) + 1.0 / len(have[ref_key]))
                dev = (m - mr) / sig if k != ref_key else 0.0
                cells.append(f"{m:.4g} +- {e:.2g} | {m / mr - 1:+.1%} ({dev:+.1f})")
                if k == ref_key:
                    cells.append("ref.")
                    continue
                d = [row_of(rep, k)[q] / row_of(rep, ref_key)[q] - 1.0 for rep in paired_reps]
                dm, de = _mean_se(d)
                pdev = dm / de if de > 0 else math.nan
                cells.append(f"{dm:+.2%} +- {de:.2%} ({pdev:+.1f})")
                ok &= (abs(pdev) <= 1.0) if len(d) >= 3 else (abs(dev) <= 1.0)
            halves = "ref."
            if k != ref_key:
                hs = []
                for part in (0, 1):
                    d = []
                    for rep in paired_reps:
                        a_, b_ = (np.asarray(row_of(rep, kk).get("Tg_series", []))
                                  for kk in (k, ref_key))
                        n = min(len(a_), len(b_)) // 2
                        if n:
                            sl = slice(part * n, (part + 1) * n)
                            d.append(a_[sl].mean() / b_[sl].mean() - 1.0)
                    hs.append(f"{_mean_se(d)[0]:+.1%} +- {_mean_se(d)[1]:.1%}" if len(d) > 1
                              else "-")
                halves = " / ".join(hs)
            scheme = k[1] + (f" (eps_n = {k[3]:g})" if k[3] is not None else "")
            lines.append(f"| {k[0]} | {scheme} | {k[2]:g} | {len(have[k])} | " + " | ".join(cells)
                         + f" | {halves} | {s['impact_rate'][0]:.4g} | "
                         f"{s['cpu_per_orbit'][0]:.2f} | "
                         + ("ref." if k == ref_key else ("yes" if ok else "no")) + " |")
        # Each setting against ghill exact (eps_n of the ring) at the same dt, paired: what
        # the scheme, or the changed eps_n, does at that step.
        same = []
        for k in keys:
            base = ("ghill", "exact", k[2], None)
            pr = [rep for rep in have[k] if base != k and rep in have.get(base, [])]
            if len(pr) < 2:
                continue
            cells = []
            for q in ("cx", "Tg"):
                dm, de = _mean_se([row_of(rep, k)[q] / row_of(rep, base)[q] - 1.0
                                   for rep in pr])
                cells.append(f"{dm:+.2%} +- {de:.2%}")
            same.append(f"| {k[0]} | {k[1]}" + (f" (eps_n = {k[3]:g})" if k[3] is not None
                                                 else "") + f" | {k[2]:g} | {len(pr)} | "
                        + " | ".join(cells) + " |")
        if same:
            lines += ["", "Paired against ghill exact with the ring's eps_n at the same dt:", "",
                      "| integrator | scheme | dt (s) | R | c_x | T_g |",
                      "|---|---|---|---|---|---|", *same]
        lines += ["", "Machines: " + "; ".join(sorted(set(res["machines"]))), ""]
    write_section("Contact accuracy: rings at the paper's step (bench_work_precision.py)",
                  "\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    size = ap.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="smoke run, a few minutes")
    size.add_argument("--full", action="store_true", help="longer patch runs (hours)")
    ap.add_argument("--parts", nargs="+", default=["epicycles", "impacts", "patches"],
                    choices=["epicycles", "impacts", "patches", "replicas", "rings",
                             "rings-report"],
                    help="'replicas' (not run by default): the non-gravitating dt scan over "
                         "--replicas independent spin-ups")
    ap.add_argument("--replicas", type=int, default=3)
    ap.add_argument("--ring", choices=sorted(RINGS), default="A",
                    help="'rings': which ring (one per process, to run them in parallel)")
    ap.add_argument("--ring-orbits", type=float, default=30.0)
    ap.add_argument("--first-seed", type=int, default=1,
                    help="'rings': seeds first-seed .. first-seed + replicas - 1")
    ap.add_argument("--with-rk4-reference", action="store_true",
                    help="'rings': also rk4 at 0.625 s (the most expensive branch)")
    ap.add_argument("--ring-settings", nargs="+", default=[],
                    help="'rings': the branches as integrator:scheme:dt (default: all of "
                         "RING_SETTINGS)")
    ap.add_argument("--spin-dt", type=float, default=2.5,
                    help="'rings': dt of the ghill (exact) spin-up (s)")
    ap.add_argument("--json", default="rings.json", help="'rings': where to write the results")
    ap.add_argument("--ring-json", nargs="+", default=[],
                    help="'rings-report': the JSON files to tabulate")
    args = ap.parse_args()
    if "epicycles" in args.parts:
        run_epicycles(args)
    if "impacts" in args.parts:
        run_impacts(args)
    if "patches" in args.parts:
        run_patches(args)
    if "replicas" in args.parts:
        run_replicas(args)
    if "rings" in args.parts:
        run_rings(args)
    if "rings-report" in args.parts:
        rings_report(args)


if __name__ == "__main__":
    main()

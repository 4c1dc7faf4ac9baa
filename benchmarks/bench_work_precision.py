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
    16 isolated head-on pairs (R = 1 m ice spheres, 1 cm/s, eps_n = 0.1,
    t_contact = 32.3 s, frequencies 1e-9 rad/s so that only the contact acts),
    their touch falling at 16 evenly spread phases within a step.  Restitution
    (outgoing over incoming normal speed) and contact duration (kicks with a
    contact force x dt: an unbiased estimate over the phases) against steps per
    contact, for ``ghill`` and ``rk4``; with the cost of a step of each on the T1
    patch, the cost ratio at equal impact accuracy.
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


def impact_run(integrator: str, steps_per_contact: float, n_pairs: int = 16) -> dict:
    dt = T_CONTACT / steps_per_contact
    mass = 4 / 3 * math.pi * 900.0
    sim = rebound.Simulation()
    sim.G = G
    sim.gravity = "none"
    # the pair spacing keeps pairs out of each other's reach
    for j in range(n_pairs):
        gap = IMPACT_SPEED * dt * (2.0 + j / n_pairs)   # touch at evenly spread phases
        y = 10.0 * j
        sim.add(m=mass, r=1.0, x=-1.0 - gap / 2, y=y, vx=IMPACT_SPEED / 2)
        sim.add(m=mass, r=1.0, x=1.0 + gap / 2, y=y, vx=-IMPACT_SPEED / 2)
    tiny = ringplug.Frequencies(1e-9, 1e-9, 1e-9)   # no Hill terms to speak of
    ringplug.attach(sim, tiny, integrator)
    sim.dt = dt
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # few steps per contact: intended
        contacts = ringplug.add_contacts(sim, EPS_N, t_contact=T_CONTACT)
    n_steps = int(math.ceil((3.0 * IMPACT_SPEED * dt + 4.0 * T_CONTACT) / dt))
    kicks = np.zeros(n_pairs)
    with Timer() as t:
        for _ in range(n_steps):
            sim.steps(1)
            for j in range(n_pairs):
                kicks[j] += sim.particles[2 * j].ax != 0.0
    v = np.empty((sim.N, 3))
    sim.serialize_particle_data(vxvyvz=v)
    v_rel = v[1::2, 0] - v[0::2, 0]
    eps = v_rel / IMPACT_SPEED
    duration = kicks * dt
    return {"steps_per_contact": steps_per_contact, "dt": dt, "eps_mean": float(eps.mean()),
            "eps_spread": float(eps.std()), "dur_mean": float(duration.mean()),
            "dur_spread": float(duration.std()), "impacts": contacts.impacts,
            "max_overlap": contacts.max_overlap, "cpu_per_impact": t.cpu / n_pairs}


def run_impacts(args: argparse.Namespace) -> None:
    spc = [3.0, 4.0, 5.0, 6.5, 8.0, 10.0, 12.9, 20.0, 30.0, 50.0, 100.0, 300.0]
    if args.quick:
        spc = [3.0, 5.0, 10.0, 30.0, 100.0]
    results = {}
    for integ in ("ghill", "rk4"):
        rows = []
        for s in spc:
            r = impact_run(integ, s)
            rows.append(r)
            print(f"impacts {integ:6s} steps/contact {s:6.1f}: eps {r['eps_mean']:.5f} "
                  f"(+-{r['eps_spread']:.1e} over phases), duration {r['dur_mean']:.3f} s "
                  f"(+-{r['dur_spread']:.2f}), impacts {r['impacts']}", flush=True)
        results[integ] = rows
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for integ, rows in results.items():
        s = [r["steps_per_contact"] for r in rows]
        axes[0].loglog(s, [max(abs(r["eps_mean"] / EPS_N - 1), 1e-7) for r in rows], "o-",
                       label=integ)
        axes[1].loglog(s, [max(abs(r["dur_mean"] / T_CONTACT - 1), 1e-7) for r in rows], "o-",
                       label=integ)
    axes[0].set_ylabel("|eps / eps_n - 1| (mean over 16 phases)")
    axes[1].set_ylabel("|duration / t_contact - 1| (mean over 16 phases)")
    for ax in axes:
        ax.set_xlabel("steps per contact, t_contact / dt")
        ax.axvline(12.9, color="0.7", ls=":", label="paper: dt = 2.5 s")
        ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(HERE, "work_precision_impacts.png"), dpi=110)
    plt.close(fig)
    lines = [
        "16 isolated head-on pairs of R = 1 m ice spheres at 1 cm/s, eps_n = 0.1 (clipped "
        "linear spring-dashpot, damping ratio 1.243), t_contact = 32.3 s, Hill frequencies "
        "1e-9 rad/s (only the contact acts), touches at 16 evenly spread phases of a step; "
        "restitution = outgoing / incoming relative speed, duration = (kicks with a contact "
        f"force) x dt, both averaged over the phases (spread = their standard deviation). "
        f"{machine()}.", "",
        "| integrator | steps per contact | dt (s) | eps (spread) | eps error | duration (s) "
        "(spread) | duration error | largest overlap / R |",
        "|---|---|---|---|---|---|---|---|"]
    for integ, rows in results.items():
        for r in rows:
            lines.append(
                f"| {integ} | {r['steps_per_contact']:g} | {r['dt']:.3g} | {r['eps_mean']:.4f} "
                f"({r['eps_spread']:.1e}) | {r['eps_mean'] / EPS_N - 1:+.2%} | "
                f"{r['dur_mean']:.2f} ({r['dur_spread']:.2f}) | "
                f"{r['dur_mean'] / T_CONTACT - 1:+.2%} | {r['max_overlap']:.2e} |")
    # Equal accuracy: the fewest steps per contact from which on (every finer setting
    # too) both errors stay within a tolerance, and what a step costs on a T1 patch.
    ratio = step_cost_ratio()
    lines += ["", f"Cost of a step on the T1 patch (N = 1432, dt = 2.5 s, contacts, no gravity): "
              f"ghill / rk4 = {ratio:.3f} (CPU, best of 3 x 2000 steps, alternating).", "",
              "| tolerance on eps and duration | ghill: steps per contact | rk4: steps per "
              "contact | ghill cost / rk4 cost at equal accuracy | <= 1/4 |",
              "|---|---|---|---|---|"]
    for tol in (0.01, 0.02, 0.05, 0.10, 0.20):
        need = {integ: steps_needed(rows, tol) for integ, rows in results.items()}
        if None in need.values():
            lines.append(f"| {tol:.0%} | {need['ghill'] or '> ' + str(max(spc))} | "
                         f"{need['rk4'] or '> ' + str(max(spc))} | - | - |")
            continue
        rel = need["ghill"] / need["rk4"] * ratio
        lines.append(f"| {tol:.0%} | {need['ghill']:g} | {need['rk4']:g} | {rel:.2f} | "
                     f"{'met' if rel <= 0.25 else 'not met'} |")
    from ringplug.contact import clipped_dashpot_impact, damping_ratio_for_restitution

    zeta = damping_ratio_for_restitution(EPS_N)
    omega0 = clipped_dashpot_impact(zeta)[1] / T_CONTACT
    lines += ["", "ghill's kick takes the dashpot force -c v_n with the velocity at the start of "
              "the kick (the drifted velocity, half a kick behind the mid-step): a first-order "
              "error in the damping, which for the paper's overdamped dashpot (damping ratio "
              f"{zeta:.3f}, c dt / m* = {2 * zeta * omega0 * 2.5:.2f} at dt = 2.5 s) shortens "
              "contacts and lowers the restitution. RK4 re-evaluates the force at its stages "
              "and stays within ~2 % from 5-10 steps per contact.", "",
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


def step_cost_ratio(steps: int = 2000, repeats: int = 3) -> float:
    """CPU time of a ghill step over that of an rk4 step on the T1 patch."""
    sims = {}
    for integ in ("ghill", "rk4"):
        p = ringplug.Patch(box="T1", tau0=0.05, integrator=integ, seed=1)
        p.sim.steps(200)
        sims[integ] = p.sim
    best = {k: math.inf for k in sims}
    for _ in range(repeats):
        for k, sim in sims.items():
            with Timer() as t:
                sim.steps(steps)
            best[k] = min(best[k], t.cpu)
    return best["ghill"] / best["rk4"]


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
        p = ringplug.Patch(ringplug.PatchConfig(**cfg, dt=dt, integrator=integrator,
                                                orbits=orbits), _sim=sim)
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    size = ap.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="smoke run, a few minutes")
    size.add_argument("--full", action="store_true", help="longer patch runs (hours)")
    ap.add_argument("--parts", nargs="+", default=["epicycles", "impacts", "patches"],
                    choices=["epicycles", "impacts", "patches", "replicas"],
                    help="'replicas' (not run by default): the non-gravitating dt scan over "
                         "--replicas independent spin-ups")
    ap.add_argument("--replicas", type=int, default=3)
    args = ap.parse_args()
    if "epicycles" in args.parts:
        run_epicycles(args)
    if "impacts" in args.parts:
        run_impacts(args)
    if "patches" in args.parts:
        run_patches(args)
    if "replicas" in args.parts:
        run_replicas(args)


if __name__ == "__main__":
    main()

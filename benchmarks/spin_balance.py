"""Why a sheared ring's spin ratio T_rot/T_trans is not the rough-sphere kinetic theory's.

For rough spheres of tangential restitution beta (sticking) an impact changes the pair's
rotational energy by

    dE_rot = m eta (-g_t . s + (eta/q) |g_t|^2),   eta = q (1 + beta) / (2 (1 + q)),

(q = I/(m R^2) = 2/5, identical spheres of mass m), with g_t = u + s the contact point's
tangential relative velocity before the impact: u its translational part (the tangential
part of v_i - v_j), s = -R (w_i + w_j) x n the spins' part.  In a steady state the mean of
dE_rot over impacts vanishes:

    (1 - eta/q) <s^2> + (1 - 2 eta/q) <u.s> = (eta/q) <u^2>.

The kinetic theory (Luding et al. 1998; the ratio 2(1 + beta)/(14 - 5(1 + beta)) of
Morishima & Salo) takes, for an isotropic Maxwellian gas with uncorrelated spins, the
impact-weighted <u^2> = 4 T_trans, <s^2> = 4 T_rot / q and <u.s> = 0.  With the measured
a = <u^2>/(4 T_trans), b = <s^2>/(4 T_rot/q), c = <u.s>/(4 T_trans) the balance gives

    T_rot/T_trans = ratio_KT(beta) (a - (q/eta - 2) c) / b,

which this script evaluates from the impacts of a ring and compares with the measured
ratio.  It runs a non-gravitating Patch with friction (mu = 1000, sticking) to
equilibrium, then steps it one step at a time and records every impact (a pair that
overlaps at the end of a step and did not at the end of the previous one): the state at
the end of the last step before it (free flight: no force has acted) and at the end of
the first step after the pair separates.  From these: the per-impact tangential
restitution beta_eff = -g_t'.g_t/|g_t|^2 (|g_t|^2-weighted over impacts; also its median
and spread per impact), the balance,
a, b, c, the mean shear's part of u (u_shear: the tangential part of Psi (x_i - x_j) y),
and, for comparison, the a that a triaxial Gaussian of the ring's c_x, c_y, c_z gives
for the measured impact normals, with and without the mean shear across the pair.
Errors: bootstrap over impacts (a, b, c, beta_eff, the implied ratio), block averages
(the measured ratio).  Identical particles only; pairs whose two states straddle an x
face of the shear box are dropped (a handful).

    python benchmarks/spin_balance.py [--cases t05,t25,br4,br16,rough] [--markdown]

(about 30-45 s of CPU per case.)
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from typing import Any

import numpy as np

Q = 0.4  # I/(m R^2) of a homogeneous sphere

#: The rings: non-gravitating, ghill at dt = 2.5 s (force scheme), eps_t = beta.
CASES: dict[str, dict[str, Any]] = {
    "t05": {"tau0": 0.05, "box": 150.0, "eps_n": 0.5, "eps_t": 0.5, "orbits": (20.0, 10.0)},
    "t25": {"tau0": 0.25, "box": 60.0, "eps_n": 0.5, "eps_t": 0.5, "orbits": (10.0, 6.0)},
    # Bridges et al. (1984) restitution with 4 and 16 times their v_c: hotter rings
    "br4": {"tau0": 0.05, "box": 150.0, "eps_n": "bridges", "eps_v_c": 3.08e-4,
            "eps_t": 0.5, "orbits": (25.0, 10.0)},
    "br16": {"tau0": 0.05, "box": 150.0, "eps_n": "bridges", "eps_v_c": 1.232e-3,
             "eps_t": 0.5, "orbits": (25.0, 10.0)},
    "rough": {"tau0": 0.05, "box": 150.0, "eps_n": 0.5, "eps_t": 1.0, "orbits": (20.0, 10.0)},
}


def record_impacts(case: dict[str, Any], seed: int = 3) -> dict[str, Any]:
    """Run one ring to equilibrium, then record its impacts step by step.

    Parameters
    ----------
    case : dict
        ``tau0``, ``box`` (m), ``eps_n``, ``eps_t``, optionally ``eps_v_c`` (m/s), and
        ``orbits`` = (equilibration, recording) in orbits.
    seed : int
        The Patch's seed.

    Returns
    -------
    dict
        ``pre``, ``post``: arrays (n_impacts, 9) of n, g = v_i - v_j (m/s) and
        w_i + w_j (rad/s) at the two states; ``e_rot``: (n, 2) the pair's rotational
        energy (J) at both; ``dx``: x_i - x_j (m) before; ``isolated``: neither
        particle had another contact during it; ``snaps``: c_x, c_z, T_trans, T_rot every
        200 steps; ``R``, ``m``, ``Omega``, ``Psi``.
    """
    from scipy.spatial import cKDTree

    from ringplug.particles import spin_diagnostics
    from ringplug.patch import Patch

    kw = {"box_x": case["box"], "box_y": case["box"], "tau0": case["tau0"],
          "eps_n": case["eps_n"], "friction": 1000.0, "eps_t": case["eps_t"],
          "orbits": case["orbits"][0], "seed": seed}
    if "eps_v_c" in case:
        kw["eps_v_c"] = case["eps_v_c"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # the force scheme's 13 steps
        p = Patch(**kw, progress=False)
    p.run(progress=False)
    sim, contacts, f = p.sim, p.contacts, p.frequencies
    N, L, R = sim.N, case["box"], p.config.radius
    m = sim.particles[0].m

    def state() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = np.zeros((N, 3))
        v = np.zeros((N, 3))
        sim.serialize_particle_data(xyz=x, vxvyvz=v)
        return x, v, contacts.spins()

    def touching(x: np.ndarray) -> set[tuple[int, int]]:
        # periodic in y only: pairs across the x faces are not looked for
        w = np.column_stack([x[:, 0] + 2 * L, x[:, 1] % L, x[:, 2] + 1e4])
        pr = cKDTree(w, boxsize=(10 * L, L, 1e5)).query_pairs(2 * R, output_type="ndarray")
        return {(int(a), int(b)) for a, b in pr}

    def pair(st: tuple[np.ndarray, np.ndarray, np.ndarray], i: int, j: int) -> list[float]:
        x, v, w = st
        d = x[i] - x[j]
        d[1] -= L * round(d[1] / L)
        return [*(d / np.linalg.norm(d)), *(v[i] - v[j]), *(w[i] + w[j])]

    def e_rot(w: np.ndarray, i: int, j: int) -> float:
        return 0.5 * Q * m * R * R * float(w[i] @ w[i] + w[j] @ w[j])

    prev = state()
    prev_pairs = touching(prev[0])
    open_: dict[tuple[int, int], dict[str, Any]] = {}
    pre, post, erot, dx, iso, snaps = [], [], [], [], [], []
    for k in range(int(case["orbits"][1] * p.period / p.config.dt)):
        sim.steps(1)
        cur = state()
        now = touching(cur[0])
        degree: dict[int, int] = {}
        for a, b in now:
            degree[a] = degree.get(a, 0) + 1
            degree[b] = degree.get(b, 0) + 1
        for i, j in now - prev_pairs:
            open_[(i, j)] = {"pre": pair(prev, i, j), "e0": e_rot(prev[2], i, j),
                             "dx": float(prev[0][i, 0] - prev[0][j, 0]), "iso": True}
        for (i, j), o in open_.items():
            if (i, j) in now and (degree[i] > 1 or degree[j] > 1):
                o["iso"] = False
        for i, j in [pj for pj in open_ if pj not in now]:
            o = open_.pop((i, j))
            pre.append(o["pre"])
            post.append(pair(cur, i, j))
            erot.append((o["e0"], e_rot(cur[2], i, j)))
            dx.append(o["dx"])
            iso.append(o["iso"])
        prev, prev_pairs = cur, now
        if k % 200 == 0:
            x, v, w = cur
            vv = np.column_stack([v[:, 0], v[:, 1] - f.Psi * x[:, 0], v[:, 2]])
            d = spin_diagnostics(np.full(N, m), np.full(N, R), vv, w, f.Omega)
            snaps.append((float(np.std(vv[:, 0])), float(np.std(vv[:, 2])), d["T_trans"],
                          d["T_rot"]))
    return {"pre": np.array(pre), "post": np.array(post), "e_rot": np.array(erot),
            "dx": np.array(dx), "isolated": np.array(iso), "snaps": np.array(snaps),
            "R": R, "m": m, "Omega": f.Omega, "Psi": f.Psi, "eps_t": case["eps_t"]}


def _bootstrap(x: np.ndarray, fn: Any, n: int = 400, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    return float(np.std([fn(x[rng.integers(0, len(x), len(x))]) for _ in range(n)]))


def _split(s: np.ndarray, R: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n, g, w = s[:, 0:3], s[:, 3:6], s[:, 6:9]
    gn = np.sum(g * n, axis=1)
    return gn, g - gn[:, None] * n, -R * np.cross(w, n)


def _gaussian_a(n: np.ndarray, sig2: np.ndarray, shear: float, T: float,
                draws: int = 2000, seed: int = 1) -> float:
    """<u^2>/(4T) over impacts with the measured normals n of a triaxial Gaussian of
    relative velocity (variances 2 sig2) plus ``shear`` (m/s per unit n_x) along y."""
    rng = np.random.default_rng(seed)
    tot = 0.0
    for nk in n:
        g = rng.normal(size=(draws, 3)) * np.sqrt(2.0 * sig2)
        g[:, 1] += shear * nk[0]
        gn = g @ nk
        wgt = np.maximum(0.0, -gn)
        tot += float(np.sum(wgt * (np.sum(g * g, axis=1) - gn**2)) / np.sum(wgt))
    return tot / len(n) / (4.0 * T)


def analyse(rec: dict[str, Any]) -> dict[str, float]:
    """The balance and the implied ratio of one ring's impacts (`record_impacts`)."""
    from ringplug.diagnostics import block_average
    from ringplug.particles import luding_rotational_ratio

    R, m, beta_nom = rec["R"], rec["m"], rec["eps_t"]
    cx, cz, Tt, Tr = rec["snaps"].T
    T, Trot = float(Tt.mean()), float(Tr.mean())
    gn0, u, s = _split(rec["pre"], R)
    gn1, u1, s1 = _split(rec["post"], R)
    g0, g1 = rec["pre"][:, 3:6], rec["post"][:, 3:6]
    cap = 20.0 * math.sqrt(T)   # a particle crossed an x face: the shear box's jump
    ok = ((gn0 < 0) & (np.abs(rec["dx"]) < 4 * R) & (np.linalg.norm(g0, axis=1) < cap)
          & (np.linalg.norm(g1, axis=1) < cap))
    u, s, u1, s1, gn0 = u[ok], s[ok], u1[ok], s1[ok], gn0[ok]
    t0, t1 = u + s, u1 + s1
    num, den = -np.sum(t1 * t0, axis=1), np.sum(t0 * t0, axis=1)
    beta = float(num.sum() / den.sum())
    eta = Q * (1.0 + beta) / (2.0 * (1.0 + Q))
    uu, ss, us = np.sum(u * u, axis=1), np.sum(s * s, axis=1), np.sum(u * s, axis=1)

    def implied(x: np.ndarray) -> float:
        a_, c_ = x[:, 0].mean() / (4 * T), x[:, 2].mean() / (4 * T)
        b_ = x[:, 1].mean() / (4 * Trot / Q)
        return (eta * a_ - (Q - 2 * eta) * c_) / ((1.0 - eta / Q) * b_)

    X = np.column_stack([uu, ss, us])
    de = (rec["e_rot"][:, 1] - rec["e_rot"][:, 0])[ok]
    e_t = 0.25 * m * den   # (1/2) m* |g_t|^2, the scale of dE_rot
    dxs = rec["dx"][ok]
    ush = np.zeros_like(u)
    ush[:, 1] = rec["Psi"] * dxs
    n0 = rec["pre"][ok, 0:3]
    ush -= np.sum(ush * n0, axis=1)[:, None] * n0
    sig2 = np.array([np.mean(cx**2), 3 * T - np.mean(cx**2) - np.mean(cz**2), np.mean(cz**2)])
    ratio = block_average(Tr / Tt)
    return {
        "impacts": int(ok.sum()), "isolated": float(rec["isolated"][ok].mean()),
        "c_x/(R Omega)": float(np.mean(cx)) / (R * rec["Omega"]),
        "ratio": float(ratio.mean), "ratio_err": float(ratio.error),
        "ratio_KT(eps_t)": luding_rotational_ratio(beta_nom),
        "beta_eff": beta,
        "beta_eff_err": _bootstrap(np.column_stack([num, den]),
                                   lambda x: x[:, 0].sum() / x[:, 1].sum()),
        # per impact: median and half the 16-84 % range (a few grazing touches have
        # |g_t| -> 0 and any ratio, so no standard deviation)
        "beta_median": float(np.median(num / den)),
        "beta_spread": float(np.diff(np.percentile(num / den, [16.0, 84.0]))[0] / 2.0),
        "ratio_KT(beta_eff)": luding_rotational_ratio(beta),
        "dE_rot/E_t": float(de.mean() / e_t.mean()),
        "dE_rot/E_t_err": _bootstrap(de, np.mean) / float(e_t.mean()),
        "a": float(uu.mean() / (4 * T)), "a_err": _bootstrap(uu, np.mean) / (4 * T),
        "a_shear": float(np.mean(np.sum(ush * ush, axis=1)) / (4 * T)),
        "a_gauss": _gaussian_a(n0, sig2, 0.0, T),
        "a_gauss_shear": _gaussian_a(n0, sig2, 2.0 * R * rec["Psi"], T),
        "b": float(ss.mean() / (4 * Trot / Q)), "b_err": _bootstrap(ss, np.mean) / (4 * Trot / Q),
        "c": float(us.mean() / (4 * T)), "c_err": _bootstrap(us, np.mean) / (4 * T),
        "implied": float(implied(X)), "implied_err": _bootstrap(X, implied),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES),
                    help="comma-separated, of " + ", ".join(CASES))
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    rows = []
    for name in args.cases.split(","):
        t0 = time.process_time()
        r = analyse(record_impacts(CASES[name], args.seed))
        r["case"], r["cpu_s"] = name, time.process_time() - t0
        rows.append(r)
        print(name, {k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()},
              flush=True)
    if args.markdown:
        print("| ring | c_x/(R Ω) | impacts | β_eff | ⟨ΔE_rot⟩/⟨E_t⟩ | a | a: shear part "
              "| a: Gaussian, + shear | b | c | T_rot/T_trans | KT(β_eff) "
              "| KT · (a − (q/η − 2) c)/b |")
        print("|---" * 13 + "|")
        for r in rows:
            c = CASES[r["case"]]
            name = (f"τ = {c['tau0']:g}, ε_n = "
                    + (f"Bridges v_c = {c['eps_v_c']:.3g} m/s" if c["eps_n"] == "bridges"
                       else f"{c['eps_n']:g}") + f", β = {c['eps_t']:g}")
            print(f"| {name} | {r['c_x/(R Omega)']:.2f} | {r['impacts']} | "
                  f"{r['beta_eff']:.3f} ± {r['beta_eff_err']:.3f} | "
                  f"{r['dE_rot/E_t']:+.3f} ± {r['dE_rot/E_t_err']:.3f} | "
                  f"{r['a']:.3f} ± {r['a_err']:.3f} | {r['a_shear']:.3f} | "
                  f"{r['a_gauss']:.3f}, {r['a_gauss_shear']:.3f} | "
                  f"{r['b']:.3f} ± {r['b_err']:.3f} | "
                  f"{r['c']:+.3f} ± {r['c_err']:.3f} | {r['ratio']:.3f} ± {r['ratio_err']:.3f} | "
                  f"{r['ratio_KT(beta_eff)']:.3f} | {r['implied']:.3f} ± {r['implied_err']:.3f} |")


if __name__ == "__main__":
    main()

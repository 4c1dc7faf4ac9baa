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

Run:  python examples/saturn_vs_chariklo.py [--chariklo-zeta paper] [--plot fig15.png]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from ringplug import Spheroid, frequency_squares_over_beta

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
    args = p.parse_args(argv)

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


if __name__ == "__main__":
    main()

"""Real Saturn vs a homogeneous spheroid of its figure: the ring frequencies, and a check.

Real Saturn is centrally condensed: its J2 (Cassini, Iess et al. 2019) is 0.0163 at
60,330 km, while a homogeneous spheroid of its mass and 1-bar figure (a_r = 60,268 km,
a_z = 54,364 km) has J2 = (a_r² − a_z²)/(5 a_r²) = 0.037.  This script tabulates, at the
B and A rings, Ω, κ, ν of

* ``saturn``             the Multipole preset (GM, R = 60,330 km, J2..J12),
* ``saturn-homogeneous`` the homogeneous spheroid of Saturn's mass and figure,
* the point mass of the same GM,

and the relative differences homogeneous/real − 1.  It then checks real Saturn's local
κ and ν against a global REBOUND orbit (IAS15, J2..J12 as ringplug's C force) at each
radius: the particle's measured radial and vertical frequencies at its guiding centre.

The ring radii are the approximate edges of the B ring (92,000 and 117,580 km) and the
A ring (122,170 and 136,775 km), as the usual ring tables give them.

Run:  python examples/saturn_real_vs_homogeneous.py [--no-orbit]
"""

from __future__ import annotations

import argparse

from ringplug import measure_orbit_frequencies, preset

RINGS = (("B ring inner edge", 92.0e6), ("B ring outer edge", 117.58e6),
         ("A ring inner edge", 122.17e6), ("A ring outer edge", 136.775e6))


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--no-orbit", action="store_true",
                   help="skip the global REBOUND orbit check (about 0.1 s per radius)")
    args = p.parse_args(argv)

    real = preset("saturn")
    homog = preset("saturn-homogeneous")
    pm = real.equivalent_sphere()
    J2_homog = homog.J2 * (homog.a_r / real.R) ** 2
    print(f"real Saturn:        {real!r}")
    print(f"homogeneous Saturn: {homog!r}")
    print(f"J2 at R = {real.R / 1e3:.0f} km: real {real.J2:.6f}, homogeneous {J2_homog:.6f} "
          f"({J2_homog / real.J2:.2f} x)")
    print()
    print(f"{'radius':<19} {'r [km]':>9} {'body':<12} {'Omega [1/s]':>13} {'kappa [1/s]':>13} "
          f"{'nu [1/s]':>13}   {'Omega/real-1':>12} {'kappa/real-1':>12} {'nu/real-1':>12}")
    for label, r in RINGS:
        f_real = real.frequencies(r)
        for name, body in (("real", real), ("homogeneous", homog), ("point mass", pm)):
            f = body.frequencies(r)
            rel = (f.Omega / f_real.Omega - 1, f.kappa / f_real.kappa - 1,
                   f.nu / f_real.nu - 1)
            diffs = "" if body is real else " ".join(f"{x:+12.3e}" for x in rel)
            print(f"{label if body is real else '':<19} {r / 1e3 if body is real else '':>9} "
                  f"{name:<12} {f.Omega:13.6e} {f.kappa:13.6e} {f.nu:13.6e}   {diffs}")
    print()
    print("Precession rates that these differences drive (rad/s): apsidal Omega - kappa, "
          "nodal nu - Omega")
    print(f"{'radius':<19} {'real O-k':>11} {'homog O-k':>11} {'real n-O':>11} {'homog n-O':>11}")
    for label, r in RINGS:
        a, b = real.frequencies(r), homog.frequencies(r)
        print(f"{label:<19} {a.Omega - a.kappa:11.4e} {b.Omega - b.kappa:11.4e} "
              f"{a.nu - a.Omega:11.4e} {b.nu - b.Omega:11.4e}")

    if args.no_orbit:
        return
    print()
    print("Global check: a test particle around real Saturn (IAS15, J2..J12 as a C force), "
          "excursions 1e-5 r, 20 radial periods")
    print(f"{'radius':<19} {'r_g [km]':>14} {'kappa meas/local-1':>19} {'nu meas/local-1':>16} "
          f"{'Omega meas/local-1':>19} {'kappa at r0':>12}")
    worst = 0.0
    for label, r in RINGS:
        res = measure_orbit_frequencies(real, r, amplitude=1e-5, periods=20)
        worst = max(worst, abs(res.kappa_rel), abs(res.nu_rel), abs(res.Omega_rel))
        at_start = res.kappa / real.frequencies(r).kappa - 1  # the wrong radius
        print(f"{label:<19} {res.r_g / 1e3:14.6f} {res.kappa_rel:+19.2e} {res.nu_rel:+16.2e} "
              f"{res.Omega_rel:+19.2e} {at_start:+12.2e}")
    print(f"worst |measured/local - 1| = {worst:.1e} at the guiding centre (the second-order "
          "amplitude shift; target 1e-6); 'kappa at r0' compares with the starting radius "
          "instead, which is off at first order")


if __name__ == "__main__":
    main()

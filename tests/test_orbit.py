"""A global REBOUND orbit around a body checks its local Omega, kappa, nu; the C force."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rebound

from ringplug import Multipole, Spheroid, add_body_force, measure_orbit_frequencies, preset

SATURN = preset("saturn")
AMP = 1e-5  # radial and vertical excursions of 1e-5 r


def _gradient(body, x, y, z, d):
    """-grad Phi by centred differences of the Python potential (m/s^2)."""
    def P(x, y, z):
        return body.potential(math.hypot(x, y), z)
    return np.array([-(P(x + d, y, z) - P(x - d, y, z)) / (2 * d),
                     -(P(x, y + d, z) - P(x, y - d, z)) / (2 * d),
                     -(P(x, y, z + d) - P(x, y, z - d)) / (2 * d)])


@pytest.mark.parametrize("body", [SATURN, Spheroid(a_r=1e5, theta=0.3, density=1e3),
                                  Spheroid(a_r=1e5, theta=1.0, density=1e3),
                                  Spheroid(a_r=1e5, theta=1.05, density=1e3),
                                  Spheroid(a_r=1e5, theta=3.0, density=1e3)],
                         ids=["saturn", "oblate", "sphere", "near-sphere", "prolate"])
def test_c_force_is_the_gradient_of_the_python_potential(body):
    sim = rebound.Simulation()
    force = add_body_force(sim, body)
    size = body.R if isinstance(body, Multipole) else max(body.a_r, body.a_z)
    r = 1.7 * size
    sq = body.frequency_squares(r)
    ax, ay, az = force.acceleration(r, 0.0, 0.0)
    # In the plane the C field is -Omega^2 r exactly (one formula, a few flops apart).
    assert ax == pytest.approx(-sq.Omega2 * r, rel=1e-14) and ay == 0.0 and az == 0.0
    h = 1e-6 * r  # a_z is linear in z to O(h^2) = 1e-12 relative
    assert force.acceleration(r, 0.0, h)[2] == pytest.approx(-sq.nu2 * h, rel=1e-11)
    for x, y, z in ((0.9 * r, 0.4 * r, 0.6 * r), (0.2 * r, -1.1 * r, -0.9 * r)):
        a = np.array(force.acceleration(x, y, z))
        # centred differences with d = 1e-5 r: truncation ~(d/r)^2 = 1e-10 of |a|,
        # round-off ~eps r/d = 2e-11 of |a|; 1e-9 of |a| holds both.
        np.testing.assert_allclose(a, _gradient(body, x, y, z, 1e-5 * r),
                                   rtol=0, atol=1e-9 * np.linalg.norm(a))


def test_c_force_refuses_particles_inside_the_reference_sphere():
    sim = rebound.Simulation()
    sim.gravity = "none"
    sim.integrator = "ias15"
    force = add_body_force(sim, SATURN)
    with pytest.raises(ValueError, match="inside the body's reference sphere"):
        force.acceleration(5e7, 0.0, 0.0)
    sim.add(m=0.0, x=5.0e7, vy=1e4)
    with pytest.raises(RuntimeError, match="reference sphere"):
        sim.integrate(10.0)
    with pytest.raises(TypeError, match="Multipole or Spheroid"):
        add_body_force(rebound.Simulation(), "saturn")


@pytest.mark.parametrize("body, via, r0", [
    (SATURN, "ringplug", 9.2e7),  # B ring inner edge, J2..J12 by ringplug's C force
    (SATURN, "ringplug", 1.3677e8),  # A ring outer edge
    (Multipole(GM=SATURN.GM, R=SATURN.R, J=SATURN.J[:2]), "reboundx", 1.0e8),
    (Spheroid(mass=5.68e26, density=687.0, theta=0.6), "ringplug", 1.0e8),
    (Spheroid(mass=5.68e26, density=687.0, theta=2.0), "ringplug", 1.0e8),
    (preset("chariklo"), "ringplug", 4.0e5),
], ids=["saturn-B", "saturn-A", "J2J4-reboundx", "oblate-spheroid", "prolate-spheroid",
        "chariklo"])
def test_global_orbit_oscillates_at_the_local_kappa_and_nu_of_its_guiding_centre(body, via, r0):
    res = measure_orbit_frequencies(body, r0, amplitude=AMP, periods=20, via=via)
    print(f"{body!r} via {via} at r0 = {r0:g} m (r_g = {res.r_g:.10g} m): "
          f"Omega {res.Omega_rel:+.2e}, kappa {res.kappa_rel:+.2e}, nu {res.nu_rel:+.2e}")
    # A finite oscillation's frequencies differ from the linear ones at second order in
    # its amplitude: |shift| = c AMP^2 with |c| <= 10 measured for these bodies (the
    # next test checks the scaling), i.e. <= 1e-9; the period fits' own errors are
    # ~1e-13.  The target is 1e-6.
    for rel in (res.Omega_rel, res.kappa_rel, res.nu_rel):
        assert abs(rel) <= 20 * AMP**2
    assert res.kappa_err / res.kappa < 1e-11 and res.nu_err / res.nu < 1e-11
    # The guiding centre is not the starting radius: there kappa is off at first order
    # (~3 AMP = 3e-5 here), which alone would miss the 1e-6 target.
    start = body.frequencies(r0)
    assert abs(res.kappa / start.kappa - 1) > 1e-5


def test_global_orbit_residual_is_the_second_order_amplitude_shift():
    small = measure_orbit_frequencies(SATURN, 1.2e8, amplitude=1e-5)
    big = measure_orbit_frequencies(SATURN, 1.2e8, amplitude=1e-4)
    for name in ("Omega_rel", "kappa_rel", "nu_rel"):
        ratio = getattr(big, name) / getattr(small, name)
        print(f"{name}: {getattr(small, name):.3e} at 1e-5, {getattr(big, name):.3e} at 1e-4")
        # (1e-4/1e-5)^2 = 100, up to the O(AMP^3) and round-off (1e-12) parts
        assert ratio == pytest.approx(100.0, rel=0.05)


def test_measure_orbit_frequencies_refuses_bad_input():
    with pytest.raises(ValueError, match="amplitude must be in \\(0, 0.01\\]"):
        measure_orbit_frequencies(SATURN, 1e8, amplitude=0.1)
    with pytest.raises(ValueError, match="periods must be an integer >= 4"):
        measure_orbit_frequencies(SATURN, 1e8, periods=2)
    with pytest.raises(ValueError, match="via must be"):
        measure_orbit_frequencies(SATURN, 1e8, via="tides")
    with pytest.raises(ValueError, match="J2 and J4 only"):
        measure_orbit_frequencies(SATURN, 1e8, via="reboundx")
    with pytest.raises(ValueError, match="r must be > R"):
        measure_orbit_frequencies(SATURN, 5e7)


def test_example_real_vs_homogeneous_saturn_tabulates_the_rings(capsys, monkeypatch):
    import re
    import runpy
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "saturn_real_vs_homogeneous.py"
    monkeypatch.setattr(sys, "argv", [str(script)])
    runpy.run_path(str(script), run_name="__main__")
    out = capsys.readouterr().out
    assert "B ring inner edge" in out and "A ring outer edge" in out
    ratio = float(re.search(r"J2 at R = 60330 km: .*\(([0-9.]+) x\)", out).group(1))
    assert 2.2 < ratio < 2.4  # J2 of the homogeneous figure / Cassini's J2
    worst = float(out.split("worst |measured/local - 1| = ")[1].split()[0])
    assert worst <= 1e-6

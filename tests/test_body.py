"""Central bodies: spheroid frequencies, zeta scaling, Roche radius, frequency-defined bodies."""

from __future__ import annotations

import json
import math
import re
import runpy
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.constants import G

import ringplug
from ringplug import Frequencies, LaplaceWarning, Spheroid, frequency_squares_over_beta
from ringplug.cli import main

SATURN_MASS = 5.68e26  # kg, paper Table 1
SATURN_DENSITY = 687.0  # kg/m^3
SATURN_RING = 1.0e8  # m

# Round-off budget of the closed forms: a cube root, a square root, arctan/log1p and
# ~20 flops, each within an ulp (2.2e-16), plus ~1/|g| <= 10 amplification of the
# cancelling differences at the series switch |g| = 0.1.
ROUNDOFF = 1e-13

# theta in [0.05, 20] including the neighbourhood of the sphere, where the closed forms
# switch between series and elementary functions.
THETAS = np.array([0.05, 0.08, 0.15, 0.3, 0.5, 0.7, 0.9, 0.97, 0.999, 0.9999999, 1.0,
                   1.0000001, 1.001, 1.03, 1.1, 1.5, 2.0, 3.5, 6.0, 10.0, 20.0])


def zeta_grid(theta: float, n: int = 14) -> np.ndarray:
    """zeta from just outside the body's equator (r = a_r (1 + 1e-9)) to 1000."""
    z_surface = theta ** (-2.0 / 3.0)  # r = a_r
    return np.concatenate([[z_surface * (1 + 2e-9), z_surface * 1.001],
                           np.geomspace(z_surface * 1.05, 1000.0, n - 2)])


def saturn_family(theta: float) -> Spheroid:
    return Spheroid(mass=SATURN_MASS, density=SATURN_DENSITY, theta=theta)


# ---------------------------------------------------------------------------
# the sphere
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["closed", "quad"])
def test_sphere_gives_keplerian_frequencies_to_roundoff(method):
    bodies = [Spheroid.sphere(SATURN_MASS, 5.8e7), saturn_family(1.0),
              Spheroid(a_r=1.3e5, a_z=1.3e5, density=1000.0)]
    for body in bodies:
        r = body.a_r * np.array([1.0 + 1e-9, 1.01, 1.7, 3.0, 30.0, 1e3])
        kepler = np.sqrt(G * body.mass / r**3)
        sq = body.frequency_squares(r, method=method)
        for name, x2 in zip(("Omega", "kappa", "nu"), sq, strict=True):
            # closed: theta = 1 exactly is g = 0, where the series is exactly A = 1,
            # B = 1/3, C = 2/3: only the flops of GM/r^3 remain (~1e-15).  quad: QUADPACK
            # asked for 1e-13 relative.
            np.testing.assert_allclose(np.sqrt(x2), kepler, rtol=ROUNDOFF, atol=0, err_msg=name)


def test_spherical_saturn_at_100000_km():
    body = saturn_family(1.0)
    f = body.frequencies(SATURN_RING)
    # The paper quotes 1.94e-4 (Sec. 6.1.1), i.e. sqrt(G M / r^3) = 1.9470e-4 s^-1.
    assert f.Omega == pytest.approx(1.947e-4, rel=2e-4)
    assert f.kappa == pytest.approx(f.Omega, rel=ROUNDOFF)
    assert f.nu == pytest.approx(f.Omega, rel=ROUNDOFF)
    # Effective radius 58,224 km from M/rho (the paper rounds it to 58,232 km).
    assert body.effective_radius == pytest.approx(5.8224e7, rel=1e-4)
    assert body.zeta(SATURN_RING) == pytest.approx(2.95, abs=0.005)


# ---------------------------------------------------------------------------
# small oblateness: J2 (and J4) expansion
# ---------------------------------------------------------------------------

# For a homogeneous spheroid J4 = -(15/7) J2^2, so the next terms of the equatorial
# expansion are second order in x = J2 (a_r/r)^2:
#   Omega^2 r^3/GM = 1 + 3/2 x - 15/8 J4 (a_r/r)^4 = 1 + 3/2 x + 225/56 x^2 + O(x^3)
#   kappa^2 r^3/GM = 1 - 3/2 x + 45/8 J4 (a_r/r)^4 = 1 - 3/2 x - 675/56 x^2 + O(x^3)
#   nu^2 r^3/GM    = 2 Omega^2 - kappa^2         = 1 + 9/2 x + 1125/56 x^2 + O(x^3)
J2_FIRST = {"Omega": 1.5, "kappa": -1.5, "nu": 4.5}
J4_SECOND = {"Omega": 225 / 56, "kappa": -675 / 56, "nu": 1125 / 56}


@pytest.mark.parametrize("r_over_a", [1.2, 3.0])
@pytest.mark.parametrize("side", ["oblate", "prolate"])
def test_small_oblateness_matches_J2_expansion_to_second_order(side, r_over_a):
    deltas = np.geomspace(1e-2, 1e-4, 5)
    thetas = 1.0 - deltas if side == "oblate" else 1.0 + deltas
    err = {k: [] for k in J2_FIRST}
    xs = []
    for th in thetas:
        body = Spheroid(a_r=6.0e7, theta=th, density=SATURN_DENSITY)
        r = r_over_a * body.a_r
        x = body.J2 * (body.a_r / r) ** 2
        sq = body.frequency_squares(r)
        kepler2 = G * body.mass / r**3
        xs.append(abs(x))
        for k, x2 in zip(J2_FIRST, sq, strict=True):
            err[k].append(x2 / kepler2 - (1.0 + J2_FIRST[k] * x))
    xs = np.array(xs)
    for k, e in err.items():
        e = np.array(e)
        # The error of the first-order (J2) expansion scales as the square of x ...
        slope = np.polyfit(np.log(xs), np.log(np.abs(e)), 1)[0]
        print(f"{side} r/a_r={r_over_a} {k}: |err| = {np.abs(e[0]):.2e} .. {np.abs(e[-1]):.2e}"
              f" for x = {xs[0]:.1e} .. {xs[-1]:.1e}; log-log slope {slope:.4f}")
        assert slope == pytest.approx(2.0, abs=0.02)
        # ... with the coefficient of the J4 term.  The remainder is O(x^3), a relative
        # correction c x to the x^2 term with |c| <= 6 measured here; 10 x leaves margin.
        # Round-off (1e-16) is far below the smallest error, 8e-11.
        np.testing.assert_allclose(e / xs**2, J4_SECOND[k], rtol=10 * xs.max())


# ---------------------------------------------------------------------------
# Laplace's equation; closed forms vs quadrature
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["closed", "quad"])
def test_laplace_equation_kappa2_plus_nu2_equals_2_Omega2_for_every_spheroid(method):
    worst = 0.0
    for th in THETAS:
        O2, k2, n2 = frequency_squares_over_beta(th, zeta_grid(th), method=method)
        worst = max(worst, float(np.max(np.abs(k2 + n2 - 2 * O2) / O2)))
    print(f"{method}: max |kappa^2 + nu^2 - 2 Omega^2|/Omega^2 = {worst:.2e}")
    # An identity of the exact integrals (2/(a^2+u) + 1/(c^2+u) = -2 Delta d(1/Delta)/du);
    # numerically it is round-off (closed) or the 1e-13 quadrature tolerance (quad).
    assert worst <= 1e-10
    f = saturn_family(0.6).frequencies(SATURN_RING)
    assert abs(f.laplace_residual) <= 1e-10


def test_closed_form_agrees_with_quadrature_over_theta_and_zeta():
    worst = {"Omega2": 0.0, "kappa2": 0.0, "nu2": 0.0}
    for th in THETAS:
        zeta = zeta_grid(th)
        closed = frequency_squares_over_beta(th, zeta, method="closed")
        quad = frequency_squares_over_beta(th, zeta, method="quad")
        scale = quad[0]
        for name, c, q in zip(worst, closed, quad, strict=True):
            # kappa^2 crosses zero close to bodies flatter than theta ~ 0.56 (circular orbits
            # become radially unstable), where a relative error of kappa^2 itself is
            # meaningless: compare it on the scale of Omega^2, the size of its two terms.
            ref = np.abs(q) if name != "kappa2" else np.maximum(np.abs(q), scale)
            worst[name] = max(worst[name], float(np.max(np.abs(c - q) / ref)))
    print("closed vs quad, max relative difference:",
          ", ".join(f"{k} {v:.2e}" for k, v in worst.items()))
    assert max(worst.values()) <= 1e-10


def test_spheroid_frequencies_depend_only_on_theta_and_zeta():
    # Two bodies of one shape but different size, density: scaled by beta = 2 pi G rho,
    # their frequencies at equal zeta coincide (paper Sec. 6.1.1).
    big = Spheroid(mass=SATURN_MASS, density=SATURN_DENSITY, theta=0.787)
    small = Spheroid(a_r=144.9e3, theta=0.787, density=1000.0)
    zeta = np.array([1.9, 2.95, 8.94, 40.0])
    sb = big.frequency_squares(big.effective_radius * np.sqrt(zeta))
    ss = small.frequency_squares(small.effective_radius * np.sqrt(zeta))
    vec = frequency_squares_over_beta(0.787, zeta)
    for b, s, v in zip(sb, ss, vec, strict=True):
        np.testing.assert_allclose(b / big.beta, v, rtol=ROUNDOFF)
        np.testing.assert_allclose(s / small.beta, v, rtol=ROUNDOFF)
    # vectorised over theta too (broadcast against zeta)
    grid = frequency_squares_over_beta(THETAS[:, None], np.array([[10.0, 50.0]]))
    assert grid[0].shape == (len(THETAS), 2)


def test_potential_closed_form_agrees_with_quadrature_inside_and_outside():
    for th in (0.05, 0.5, 1.0, 2.0, 20.0):
        body = Spheroid(a_r=1e5, theta=th, density=1000.0)
        c = body.a_z
        r = np.array([0.0, 0.5e5, 1.0e5, 1.5e5, 3e5, 1e6, 1e7, 1e9, 0.0])
        z = np.array([0.0, 0.3 * c, 0.0, 0.7 * c, 2 * c, 5 * c, -50 * c, 3e3 * c, 1.5 * c])
        pc = body.potential(r, z)
        pq = body.potential(r, z, method="quad")
        np.testing.assert_allclose(pc, pq, rtol=1e-10)


def test_potential_far_field_interior_and_derivatives():
    sphere = Spheroid.sphere(1e20, 1e5)
    # Sphere: -GM/r outside, -3GM/(2a) at the centre (homogeneous interior).
    assert sphere.potential(3e5, 4e5) == pytest.approx(-G * 1e20 / 5e5, rel=ROUNDOFF)
    assert sphere.potential(0.0, 0.0) == pytest.approx(-1.5 * G * 1e20 / 1e5, rel=ROUNDOFF)
    for th in (0.3, 1.0, 4.0):
        body = Spheroid(a_r=1e5, theta=th, density=1000.0)
        r, h = 3e5, 1e2
        P = body.potential
        O2 = (P(r + h, 0) - P(r - h, 0)) / (2 * h) / r
        xi = (P(r + h, 0) - 2 * P(r, 0) + P(r - h, 0)) / h**2
        n2 = (P(r, h) - 2 * P(r, 0) + P(r, -h)) / h**2
        sq = body.frequency_squares(r)
        # Centred differences: truncation ~(h/r)^2 ~ 1e-7 of the scale; the potential's
        # round-off 1e-16 |Phi| / h^2 r^-2 ~ 1e-16 * 1e7 = 1e-9 of Omega^2.  5e-7 covers both.
        assert O2 == pytest.approx(sq.Omega2, rel=5e-7)
        assert xi + 3 * O2 == pytest.approx(sq.kappa2, abs=5e-7 * sq.Omega2)
        assert n2 == pytest.approx(sq.nu2, abs=5e-7 * sq.Omega2)


# ---------------------------------------------------------------------------
# the paper's trends (Sec. 6.1, Fig. 14) and the Roche radius
# ---------------------------------------------------------------------------

def test_saturn_family_trends_omega_nu_xi_decrease_kappa_has_interior_maximum():
    thetas = np.linspace(0.4, 5.0, 231)
    sq = np.array([saturn_family(t).frequency_squares(SATURN_RING) for t in thetas])
    O2, k2, n2 = sq.T
    xi = k2 - 3 * O2
    assert np.all(np.diff(O2) < 0), "Omega decreases with theta"
    assert np.all(np.diff(n2) < 0), "nu decreases with theta"
    assert np.all(xi < 0) and np.all(np.diff(np.abs(xi)) < 0), "|xi| decreases with theta"
    i = int(np.argmax(k2))
    print(f"Saturn family (zeta = 2.95): kappa largest at theta = {thetas[i]:.3f}")
    assert 0 < i < len(thetas) - 1, "kappa has an interior maximum"
    assert np.all(np.diff(k2[: i + 1]) > 0) and np.all(np.diff(k2[i:]) < 0)
    # The paper: "for a body like Saturn, the maximum occurs at theta ~ 2".
    assert 1.5 < thetas[i] < 3.0
    # Fig. 14(c): the Roche radius decreases with theta.
    roche = [saturn_family(t).roche_radius(900.0) for t in thetas]
    assert np.all(np.diff(roche) < 0)


def test_roche_radius_solves_eq_C7_and_balances_tides_with_mutual_gravity():
    sphere = Spheroid.sphere(SATURN_MASS, 5.8e7)
    rho_p = 900.0
    # Sphere: r^3 = 12 rho' a^3.
    expected = sphere.a_r * (12 * sphere.density / rho_p) ** (1 / 3)
    assert sphere.roche_radius(rho_p) == pytest.approx(expected, rel=ROUNDOFF)
    for th in (0.2, 0.787, 1.0, 3.0, 20.0):
        body = saturn_family(th)
        r = body.roche_radius(rho_p)
        rho1 = body.density / rho_p
        lhs = r**6 + r**4 * (body.a_z**2 - body.a_r**2)
        assert lhs == pytest.approx((12 * rho1 * body.a_r**2 * body.a_z) ** 2, rel=1e-12)
        if r > body.a_r:
            # C.7 is 4 Omega^2 - kappa^2 = pi G rho_p / 3: the tidal stretching of a
            # synchronously rotating touching pair equals G m/(2 R)^2/R.
            sq = body.frequency_squares(r)
            assert 4 * sq.Omega2 - sq.kappa2 == pytest.approx(math.pi * G * rho_p / 3, rel=1e-12)


# ---------------------------------------------------------------------------
# frequency-defined bodies (Sec. 6.2)
# ---------------------------------------------------------------------------

def test_scaled_frequencies_round_trip_and_warn_only_when_laplace_fails():
    body = saturn_family(2.0)
    ref = body.equivalent_sphere().frequencies(SATURN_RING)
    f = body.frequencies(SATURN_RING)
    s = f.scaled(ref)
    assert (s.kappa, s.Omega, s.nu) == pytest.approx(
        (f.kappa / ref.kappa, f.Omega / ref.Omega, f.nu / ref.nu), rel=1e-15)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a real field: no LaplaceWarning anywhere
        back = Frequencies.from_scaled(s.kappa, s.Omega, s.nu, ref)
        assert f.check_laplace() == pytest.approx(0.0, abs=1e-10)
        # the plain constructor never warns, even for non-Laplacian input
        Frequencies(1e-4, 1.3e-4, 1e-4)
    assert (back.Omega, back.kappa, back.nu) == pytest.approx((f.Omega, f.kappa, f.nu),
                                                              rel=1e-14)
    # The paper's Sec. 6.2 varies one scaled frequency at a time: allowed, with a warning.
    with pytest.warns(LaplaceWarning, match="kappa\\*=1.2"):
        g = Frequencies.from_scaled(1.2, 1.0, 1.0, ref)
    assert g.kappa == pytest.approx(1.2 * ref.kappa)
    assert g.laplace_residual == pytest.approx(1.2**2 - 1.0)
    with pytest.warns(LaplaceWarning):
        assert g.check_laplace() == pytest.approx(0.44)


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, match", [
    (dict(mass=SATURN_MASS, density=SATURN_DENSITY, theta=0.0), "theta .*> 0.*got 0.0"),
    (dict(mass=SATURN_MASS, density=SATURN_DENSITY, theta=-0.5), "theta .*got -0.5"),
    (dict(mass=SATURN_MASS, density=SATURN_DENSITY, theta=math.nan), "theta .*finite.*nan"),
    (dict(mass=SATURN_MASS, density=SATURN_DENSITY, theta=math.inf), "theta .*finite.*inf"),
    (dict(mass=math.nan, density=SATURN_DENSITY, theta=1.0), "mass .*kg.*nan"),
    (dict(mass=SATURN_MASS, density=-687.0, theta=1.0), "density .*kg/m\\^3.*-687"),
    (dict(a_r=0.0, a_z=1e5, density=1e3), "a_r .*> 0 m.*got 0.0"),
    (dict(a_r=1e5, a_z=math.inf, density=1e3), "a_z .*finite.*inf"),
    (dict(a_r=1e5, a_z=8e4, theta=0.5, density=1e3), "inconsistent axes.*theta = 0.5"),
    (dict(a_r=1e5, a_z=1e5, density=1e3, mass=1e10), "inconsistent mass, density and axes"),
    (dict(a_r=1e5, density=1e3), "two of a_r, a_z"),
    (dict(a_r=1e5, a_z=1e5), "density .* or mass"),
    (dict(mass=SATURN_MASS, theta=1.0), "missing density"),
    (dict(density=1e3, theta=1.0), "missing mass"),
])
def test_bad_body_parameters_raise_clear_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Spheroid(**kwargs)


def test_bad_ring_and_particle_inputs_raise_clear_value_errors():
    body = Spheroid(a_r=1e5, theta=0.3, density=1e3)
    with pytest.raises(ValueError, match="r must be > a_r = 1e5 m.*got r = 1e5 m"):
        body.frequencies(1e5)
    with pytest.raises(ValueError, match="r must be > a_r.*got r = 5e4 m"):
        body.frequency_squares([2e5, 5e4])
    with pytest.raises(ValueError, match="r must be finite and > 0 m, got nan"):
        body.frequency_squares([2e5, math.nan])
    with pytest.raises(ValueError, match="kappa\\^2 = .* <= 0 at r = 101000.0 m"):
        body.frequencies(1.01e5)  # too close to a flat body: no epicycles
    for bad in (0.0, -900.0, math.nan):
        with pytest.raises(ValueError, match="particle_density must be finite and > 0 kg/m\\^3"):
            body.roche_radius(bad)
    with pytest.raises(ValueError, match="method must be one of"):
        body.frequencies(2e5, method="simpson")
    with pytest.raises(ValueError, match="zeta must be > theta\\*\\*\\(-2/3\\)"):
        frequency_squares_over_beta(0.5, 1.0)
    with pytest.raises(ValueError, match="theta must be finite and > 0"):
        frequency_squares_over_beta([1.0, -2.0], 5.0)
    ref = Frequencies.keplerian(1e-4)
    with pytest.raises(ValueError, match="kappa_star must be > 0.*got -1.0"):
        Frequencies.from_scaled(-1.0, 1.0, 1.0, ref)
    with pytest.raises(ValueError, match="reference.nu2 must be > 0"):
        Frequencies(1e-4, 1e-4, 0.0).scaled(Frequencies(1e-4, 1e-4, nu2=-1e-8))
    with pytest.raises(TypeError, match="mass must be a real number"):
        Spheroid(mass="heavy", density=1e3, theta=1.0)


# ---------------------------------------------------------------------------
# command line and example
# ---------------------------------------------------------------------------

def test_cli_frequencies_prints_a_table(capsys):
    rc = main(["frequencies", "--mass", "5.68e26", "--density", "687", "--theta", "1",
               "--radius", "1e8", "2e8"])
    out = capsys.readouterr().out
    assert rc == 0
    lines = out.strip().splitlines()
    assert lines[0].startswith("#") and "method=closed" in lines[0]
    for col in ("theta", "zeta", "Omega", "kappa", "nu", "xi", "Psi", "Laplace"):
        assert col in lines[1]
    row = lines[2].split()
    assert float(row[1]) == pytest.approx(1e8)
    assert float(row[2]) == pytest.approx(2.95, abs=0.005)
    assert float(row[3]) == pytest.approx(1.947e-4, rel=1e-3)
    assert len(lines) == 4


def test_cli_frequencies_json_theta_range_matches_the_library(capsys):
    rc = main(["frequencies", "--mass", "5.68e26", "--density", "687", "--radius", "1e8",
               "--theta-range", "0.4", "5", "5", "--json", "--method", "quad"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert data["method"] == "quad" and len(data["rows"]) == 5
    assert [row["theta"] for row in data["rows"]] == pytest.approx(np.linspace(0.4, 5, 5))
    for row in data["rows"]:
        f = saturn_family(row["theta"]).frequencies(1e8)
        assert (row["Omega"], row["kappa"], row["nu"]) == pytest.approx(
            (f.Omega, f.kappa, f.nu), rel=1e-10)
        assert abs(row["laplace_residual"]) < 1e-10
        assert row["roche_radius"] > 0


def test_cli_frequencies_reports_no_epicycles_as_null_in_json(capsys):
    rc = main(["frequencies", "--a-r", "1e5", "--theta", "0.1", "--density", "1000",
               "--radius", "1.01e5", "--json"])
    assert rc == 0
    row = json.loads(capsys.readouterr().out)["rows"][0]
    assert row["kappa"] is None and row["kappa2"] < 0


def test_cli_frequencies_plot_writes_a_figure(tmp_path, capsys):
    path = tmp_path / "freq.png"
    rc = main(["frequencies", "--a-r", "6.0e7", "--a-z", "5.4e7", "--density", "687",
               "--zeta", "2.95", "--theta-range", "0.4", "5", "12", "--plot", str(path)])
    assert rc == 0
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 10_000
    assert "wrote" in capsys.readouterr().err


@pytest.mark.parametrize("argv, match", [
    (["--theta", "0"], "theta must be finite and > 0"),
    # the option the user typed and the limit rounded, not the library's r and 58223860.33...
    (["--theta", "1", "--radius", "1e6"],
     r"error: --radius must be > a_r = 5\.822e7 m \(the body's equatorial radius: a ring "
     r"lies outside it\), got --radius = 1e6 m$"),
    (["--theta", "1", "--zeta", "0.5"], r"the radius from --zeta must be > a_r = 5\.822e7 m"),
    (["--theta-range", "1", "2", "1"], "--theta-range"),
])
def test_cli_bad_input_exits_2_with_message(argv, match, capsys):
    base = ["frequencies", "--mass", "5.68e26", "--density", "687"]
    if "--radius" not in argv and "--zeta" not in argv:
        argv = argv + ["--radius", "1e8"]
    assert main(base + argv) == 2
    err = capsys.readouterr().err
    assert "ringplug frequencies: error:" in err
    assert re.search(match, err.strip()), err


def test_a_ring_inside_the_body_in_a_configuration_names_r_gc(tmp_path):
    cfg = tmp_path / "inside.toml"
    cfg.write_text("[body]\nr_gc = 1e6\n")
    with pytest.raises(ValueError, match=r"^r_gc must be > a_r = 5\.822e7 m \(the body's "
                       r"equatorial radius: a ring lies outside it\), got r_gc = 1e6 m$"):
        ringplug.Patch(ringplug.load_config(cfg))
    with pytest.raises(ValueError, match=r"^r_gc must be > R = 6\.033e7 m .* got r_gc = 5e7 m$"):
        ringplug.Patch(preset="saturn", r_gc=5e7)


def test_cli_frequencies_body_saturn_matches_the_library_and_cites_its_source(capsys):
    radii = [9.2e7, 1.1758e8, 1.2217e8, 1.36775e8]  # B ring edges, A ring edges
    rc = main(["frequencies", "--body", "saturn", "--radius", *map(str, radii), "--json"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    saturn = ringplug.preset("saturn")
    assert data["body"]["preset"] == "saturn" and "Iess et al. (2019)" in data["body"]["source"]
    assert data["body"]["J"] == list(saturn.J) and data["body"]["R"] == 60330e3
    for row, r in zip(data["rows"], radii, strict=True):
        f = saturn.frequencies(r)
        assert (row["Omega"], row["kappa"], row["nu"]) == (f.Omega, f.kappa, f.nu)
        assert row["theta"] is None and abs(row["laplace_residual"]) < 1e-15
        assert row["zeta"] == pytest.approx((r / 58232e3) ** 2, rel=1e-15)
        # relative to Saturn's point mass
        assert row["kappa_star"] == pytest.approx(f.kappa / math.sqrt(G * saturn.mass / r**3))
    rc = main(["frequencies", "--body", "saturn", "--zeta", "2.95"])
    out = capsys.readouterr().out
    assert rc == 0 and "Multipole('saturn'" in out.splitlines()[0]
    # no theta column for a multipole: r is the first column
    assert float(out.splitlines()[2].split()[0]) == pytest.approx(58232e3 * math.sqrt(2.95))


def test_cli_frequencies_body_chariklo_is_the_papers_spheroid(capsys):
    rc = main(["frequencies", "--body", "chariklo", "--radius", "4e5", "--json"])
    assert rc == 0
    row = json.loads(capsys.readouterr().out)["rows"][0]
    f = Spheroid(a_r=144.9e3, theta=0.787, density=1000.0).frequencies(4e5)
    assert (row["Omega"], row["kappa"], row["nu"]) == pytest.approx((f.Omega, f.kappa, f.nu),
                                                                    rel=1e-15)


@pytest.mark.parametrize("argv, match", [
    (["--body", "saturn", "--theta", "0.9"], "--body saturn is a complete body: drop --theta"),
    (["--body", "saturn", "--theta-range", "0.5", "1", "3"], "--theta-range and --plot"),
    (["--body", "saturn", "--radius", "5e7"], "--radius must be > R = 6.033e7 m"),
])
def test_cli_frequencies_body_bad_combinations_exit_2(argv, match, capsys):
    if "--radius" not in argv:
        argv = argv + ["--radius", "1e8"]
    assert main(["frequencies", *argv]) == 2
    err = capsys.readouterr().err
    assert "ringplug frequencies: error:" in err and re.search(match, err)


def test_example_saturn_vs_chariklo_reports_both_zetas(capsys, monkeypatch, tmp_path):
    script = Path(__file__).resolve().parents[1] / "examples" / "saturn_vs_chariklo.py"
    fig = tmp_path / "fig15.png"
    monkeypatch.setattr(sys, "argv", [str(script), "--theta-range", "0.4", "5", "5",
                                      "--plot", str(fig)])
    runpy.run_path(str(script), run_name="__main__")
    out = capsys.readouterr().out
    # a_r = 144.9 km, a_z = 0.787 a_r, r = 400 km: zeta = 400^2/(144.9^2 * 114.04)^(2/3)
    assert "this geometry: 8.940" in out
    assert "11.05" in out
    assert fig.exists()
    chariklo = Spheroid(a_r=144.9e3, theta=0.787, density=1000.0)
    assert chariklo.zeta(4e5) == pytest.approx(8.94, abs=0.005)


def test_public_names_are_exported():
    for name in ("Spheroid", "Frequencies", "FrequencySquares", "LaplaceWarning",
                 "ScaledFrequencies", "frequency_squares_over_beta"):
        assert name in ringplug.__all__ and hasattr(ringplug, name)

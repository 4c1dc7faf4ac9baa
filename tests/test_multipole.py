"""Bodies given by zonal harmonics: closed forms, Laplace, the spheroid's own harmonics,
Roche radius, presets and the configuration keys."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.constants import G

import ringplug
from ringplug import Multipole, Patch, Spheroid, load_config, preset
from ringplug.multipole import PRESETS, _legendre_at_zero
from ringplug.patch import config_from_mapping

EPS = np.finfo(float).eps
SATURN = preset("saturn")


def random_body(seed: int = 1, n: int = 10) -> Multipole:
    """Harmonics far larger than any planet's (|J| ~ 0.05, ten of them): every term of
    the series matters near R."""
    rng = np.random.default_rng(seed)
    return Multipole(GM=1.0e16, R=1.0e7, J=rng.normal(0.0, 0.05, n))


def terms_needed(theta: float, r_over_ar: float, tol: float = 1e-15) -> int:
    """Harmonics for which the spheroid's series (ratio q = |1 - theta^2| (a_r/r)^2,
    terms ~3 q^n in nu^2) has dropped below tol."""
    q = abs(1.0 - theta**2) / r_over_ar**2
    return 1 if q == 0.0 else max(1, math.ceil(math.log(tol / 3.0) / math.log(q)))


# ---------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("body", [SATURN, random_body(),
                                  Spheroid(a_r=1e5, theta=0.5, density=1e3).multipole(30),
                                  Spheroid(a_r=1e5, theta=1.6, density=1e3).multipole(30)],
                         ids=["saturn", "random-J", "oblate-spheroid", "prolate-spheroid"])
def test_multipole_frequencies_closed_forms_agree_with_contour_quadrature(body):
    # "quad" differentiates the potential series itself (Legendre recurrence in
    # complex r and z) by the trapezoid rule on a circle of radius h = min(r/4,
    # 0.9 (r - R)): round-off eps |Phi| / h^2 relative to Omega^2 r^2 gives
    # ~eps (r/h)^2 ~ 3e-13 at r = 1.02 R, ~1e-15 beyond 1.5 R.  Both sides sum the
    # same truncated series; the spheroids' start at 1.7 R, where their terms decrease
    # (q = |1 - theta^2| (a_r/r)^2 <= 0.54) even on the circles.
    r_min = 1.02 if body.J2 < 0.05 else 1.7
    r = body.R * np.concatenate([[r_min], np.geomspace(1.1 * r_min, 1e3, 12)])
    closed = body.frequency_squares(r)
    quad = body.frequency_squares(r, method="quad")
    worst = max(float(np.max(np.abs(c - q) / closed.Omega2)) for c, q in zip(closed, quad,
                                                                             strict=True))
    print(f"{body!r}: max |closed - quad|/Omega^2 = {worst:.2e}")
    assert worst <= 1e-12


def test_multipole_laplace_residual_is_roundoff():
    # kappa^2 + nu^2 = 2 Omega^2 holds term by term; what remains is the round-off of
    # the three sums, bounded by a few eps times the sum of the terms' magnitudes.
    for body in (SATURN, random_body(2), Spheroid(a_r=1e5, theta=0.4,
                                                  density=1e3).multipole(200)):
        r = body.R * np.geomspace(1.0001, 1e4, 60)
        sq = body.frequency_squares(r)
        res = np.abs(sq.kappa2 + sq.nu2 - 2.0 * sq.Omega2) / sq.Omega2
        n = np.arange(1, len(body.J) + 1)
        mags = (2 * n + 1) ** 2 * np.abs(_legendre_at_zero(len(body.J)) * np.array(body.J))
        scale = 1.0 + np.array([np.sum(mags * (body.R / ri) ** (2 * n)) for ri in r])
        print(f"{body!r}: max Laplace residual {res.max():.2e}")
        assert np.all(res <= 8 * EPS * scale)
    f = SATURN.frequencies(1.0e8)
    assert abs(f.laplace_residual) <= 4 * EPS


def test_multipole_J2_only_matches_the_first_order_expansion_and_a_point_mass_is_kepler():
    body = Multipole(GM=3.8e16, R=6e7, J=[0.016])
    r = np.array([6.1e7, 1e8, 1e10])
    x = 0.016 * (6e7 / r) ** 2
    kepler = 3.8e16 / r**3
    sq = body.frequency_squares(r)
    # J2 alone: the brackets are exactly 1 + 1.5 x, 1 - 1.5 x, 1 + 4.5 x.
    np.testing.assert_allclose(sq.Omega2, kepler * (1 + 1.5 * x), rtol=4 * EPS)
    np.testing.assert_allclose(sq.kappa2, kepler * (1 - 1.5 * x), rtol=4 * EPS)
    np.testing.assert_allclose(sq.nu2, kepler * (1 + 4.5 * x), rtol=4 * EPS)
    pm = body.equivalent_sphere()
    assert pm.J == () and pm.frequencies(1e8).kappa == pytest.approx(
        math.sqrt(3.8e16 / 1e24), rel=4 * EPS)


# ---------------------------------------------------------------------------
# a homogeneous spheroid as a multipole
# ---------------------------------------------------------------------------

def test_spheroid_harmonics_closed_form_signs_and_low_orders():
    oblate = Spheroid(a_r=1e5, theta=0.8, density=1e3)
    prolate = Spheroid(a_r=1e5, theta=1.3, density=1e3)
    Jo, Jp = oblate.zonal_harmonics(6), prolate.zonal_harmonics(6)
    assert Jo[0] == pytest.approx(oblate.J2, rel=4 * EPS)
    assert Jp[0] == pytest.approx(prolate.J2, rel=4 * EPS) and Jp[0] < 0
    # J4 = -(15/7) J2^2 for any homogeneous spheroid
    assert Jo[1] == pytest.approx(-15 / 7 * Jo[0] ** 2, rel=8 * EPS)
    assert Jp[1] == pytest.approx(-15 / 7 * Jp[0] ** 2, rel=8 * EPS)
    assert np.all(np.sign(Jo) == [1, -1, 1, -1, 1, -1])  # oblate: alternating
    assert np.all(Jp < 0)  # prolate: all negative
    assert np.all(Spheroid.sphere(1e20, 1e5).zonal_harmonics(4) == 0.0)


def test_spheroid_as_multipole_potential_agrees_with_the_exact_potential_off_the_plane():
    # The J_2n are read off the axis; off the axis the series must still reproduce the
    # exact potential (P_2n(sin latitude)), for oblate and prolate bodies alike.
    for th in (0.3, 0.8, 1.25, 2.0):
        body = Spheroid(a_r=1e5, theta=th, density=1e3)
        c2 = abs(1 - th**2) * body.a_r**2
        rho = np.sqrt(c2) * np.array([1.6, 2.5, 6.0]) + max(body.a_r, body.a_z)
        lat = np.radians([0.0, 20.0, 55.0, 89.0])
        R, L = np.meshgrid(rho, lat)
        r, z = R * np.cos(L), R * np.sin(L)
        q = c2 / R.min() ** 2
        n = max(1, math.ceil(math.log(1e-17) / math.log(q)))
        exact = body.potential(r, z)
        series = body.multipole(n).potential(r, z)
        err = float(np.max(np.abs(series / exact - 1)))
        print(f"theta = {th}: {n} terms, max |series/exact - 1| = {err:.2e}")
        # the closed-form potential's own round-off (~1e-15) dominates
        assert err <= 1e-13


def test_spheroid_as_multipole_frequencies_agree_with_closed_form_at_zeta_ge_2():
    # Where the series converges (q = |a_r^2 - a_z^2|/r^2 < 1; prolate bodies with
    # theta > ~2.1 have q > 1 at zeta = 2 and are left out), enough terms make the
    # series and the spheroid's closed forms agree to round-off.
    worst, table = 0.0, []
    for th in (0.36, 0.5, 0.7, 0.9, 0.99, 1.0, 1.01, 1.1, 1.5, 2.0):
        body = Spheroid(a_r=1e5, theta=th, density=1e3)
        for zeta in (2.0, 3.0, 5.0, 10.0, 100.0):
            r = body.effective_radius * math.sqrt(zeta)
            n = terms_needed(th, r / body.a_r)
            exact = body.frequency_squares(r)
            series = body.multipole(n).frequency_squares(r)
            err = max(abs(a - b) / exact.Omega2 for a, b in zip(exact, series, strict=True))
            worst = max(worst, err)
            table.append(f"theta={th:<5} zeta={zeta:<6} terms={n:<4} {err:.1e}")
    print("\n".join(table))
    # Round-off of the spheroid's closed forms and of the series sums (a few eps each).
    assert worst <= 1e-14
    body = Spheroid(a_r=1e5, theta=0.5, density=1e3)
    m = body.multipole()
    assert m.R == body.a_r and m.mass == pytest.approx(body.mass, rel=4 * EPS)
    assert m.zeta(3e5) == pytest.approx(body.zeta(3e5), rel=4 * EPS)


def test_roche_radius_of_a_multipole_balances_tides_and_matches_the_spheroid():
    rho_p = 900.0
    pm = Multipole(GM=G * 5.68e26, R=5.8e7)
    # point mass: 3 GM/r^3 = pi G rho_p / 3
    assert pm.roche_radius(rho_p) == pytest.approx(
        (9 * 5.68e26 / (math.pi * rho_p)) ** (1 / 3), rel=1e-14)
    for th in (0.7, 1.4):
        sph = Spheroid(mass=5.68e26, density=687.0, theta=th)
        r_sph = sph.roche_radius(rho_p)
        assert r_sph > sph.a_r
        n = terms_needed(th, r_sph / sph.a_r)
        # brentq to 4 eps on each side plus the series' round-off
        assert sph.multipole(n).roche_radius(rho_p) == pytest.approx(r_sph, rel=1e-13)
    r = SATURN.roche_radius(rho_p)
    sq = SATURN.frequency_squares(r)
    assert 4 * sq.Omega2 - sq.kappa2 == pytest.approx(math.pi * G * rho_p / 3, rel=1e-13)
    with pytest.raises(ValueError, match="Roche radius .* lies inside R"):
        SATURN.roche_radius(1e5)


def test_guiding_centre_radius_has_the_orbits_angular_momentum():
    for body in (SATURN, Spheroid(mass=5.68e26, density=687.0, theta=0.6)):
        r = 1.1e8
        L = r * r * body.frequencies(r).Omega
        assert body.guiding_centre_radius(L) == pytest.approx(r, rel=1e-14)
    with pytest.raises(ValueError, match="L_z .* below"):
        SATURN.guiding_centre_radius(1.0)


def test_multipole_refuses_points_inside_R_and_bad_input():
    with pytest.raises(ValueError, match="r must be > R = 6.033e7 m.*got r = 6e7 m"):
        SATURN.frequencies(6.0e7)
    with pytest.raises(ValueError, match="r must be > R"):
        SATURN.frequency_squares([1e8, 6.033e7])
    with pytest.raises(ValueError, match="sqrt\\(r\\^2 \\+ z\\^2\\) must be > R"):
        SATURN.potential(3e7, 4e7)
    assert SATURN.potential(1e8, 1e7) < 0
    with pytest.raises(ValueError, match="zeta needs the body's mean_radius"):
        Multipole(GM=1e16, R=1e7).zeta(2e7)
    for kwargs, err, match in (
            (dict(GM=-1.0, R=1e7), ValueError, "GM must be finite and > 0"),
            (dict(GM=1e16, R=0.0), ValueError, "R must be finite and > 0"),
            (dict(GM=1e16, R=1e7, J=[0.01, math.nan]), ValueError, "J must be finite"),
            (dict(GM=1e16, R=1e7, J=0.01), TypeError, "J must be a sequence"),
            (dict(GM=1e16, R=1e7, J=["a"]), TypeError, "J must be a sequence"),
            (dict(GM="big", R=1e7), TypeError, "GM must be a real number"),
            (dict(GM=1e16, R=1e7, mean_radius=-2.0), ValueError, "mean_radius must be")):
        with pytest.raises(err, match=match):
            Multipole(**kwargs)
    with pytest.raises(ValueError, match="method must be one of"):
        SATURN.frequencies(1e8, method="simpson")
    with pytest.raises(ValueError, match="n_terms must be an integer >= 0"):
        Spheroid(a_r=1e5, theta=0.5, density=1e3).multipole(-1)
    # a body so flat in its harmonics that circular orbits are radially unstable
    with pytest.raises(ValueError, match="no stable circular orbit"):
        Multipole(GM=1e16, R=1e7, J=[0.8]).frequencies(1.05e7)  # 1.5 J2 x > 1


# ---------------------------------------------------------------------------
# presets
# ---------------------------------------------------------------------------

def test_presets_are_documented_and_saturn_is_centrally_condensed():
    for name, p in PRESETS.items():
        assert p.description and p.source and preset(name) is p.body
        assert name in ringplug.multipole.__doc__ or name in preset.__doc__
    homog = preset("saturn-homogeneous")
    # A homogeneous body of Saturn's figure has J2 = (a_r^2 - a_z^2)/(5 a_r^2) ~ 0.037;
    # the real, centrally condensed planet 0.0163 (relative to 60,330 km).
    J2_homog_60330 = homog.J2 * (homog.a_r / SATURN.R) ** 2
    assert 2.0 < J2_homog_60330 / SATURN.J2 < 2.5
    assert SATURN.mass == pytest.approx(homog.mass, rel=1e-15)
    # Chariklo's ring at 400 km: zeta = 8.94 for the paper's stated geometry.
    assert preset("chariklo").zeta(4.0e5) == pytest.approx(8.94, abs=0.005)
    with pytest.raises(ValueError, match="preset must be one of saturn"):
        preset("jupiter")


# ---------------------------------------------------------------------------
# configuration keys: TOML and Patch
# ---------------------------------------------------------------------------

def test_toml_body_preset_and_multipole_keys_give_the_bodys_frequencies(tmp_path):
    cfg = tmp_path / "saturn.toml"
    cfg.write_text('[body]\npreset = "saturn"\nr_gc = 1.2e8\n[particles]\nN = 10\n')
    c = load_config(cfg)
    assert Patch(c).frequencies == SATURN.frequencies(1.2e8)
    cfg2 = tmp_path / "multipole.toml"
    cfg2.write_text("[body]\nGM = 3.79e16\nR = 6.0e7\nJ = [0.0163, -9.3e-4]\n"
                    "r_gc = 1.0e8\n[particles]\nN = 10\n")
    p = Patch(load_config(cfg2))
    assert p.frequencies == Multipole(GM=3.79e16, R=6.0e7, J=[0.0163, -9.3e-4]).frequencies(1e8)
    assert "J = [0.0163, -0.00093]" in p.config.to_toml()
    scaled = config_from_mapping({"preset": "saturn", "scaled_frequencies": [1.0, 1.0, 1.0]})
    f = Patch(scaled, N=10).frequencies  # relative to Saturn's point mass: Keplerian
    assert f.kappa == pytest.approx(f.Omega, rel=1e-15) and f.nu == pytest.approx(f.Omega)


def test_a_preset_without_r_gc_puts_the_patch_in_its_rings(tmp_path, capsys):
    from ringplug.cli import main

    cfg = tmp_path / "chariklo.toml"
    cfg.write_text('[body]\npreset = "chariklo"\n[particles]\nN = 10\nbox_x = 60.0\n'
                   'box_y = 60.0\norbits = 0.25\n')
    c = load_config(cfg)
    # Chariklo's ring C1R (Braga-Ribas et al. 2014), not Saturn's 1e8 m
    assert c.r_gc == PRESETS["chariklo"].ring_radius == 390.6e3
    assert Patch(c).frequencies == preset("chariklo").frequencies(390.6e3)
    assert load_config(cfg).to_dict()["r_gc"] == 390.6e3  # stored explicitly in a run file
    assert config_from_mapping({"preset": "saturn"}).r_gc == 1.0e8  # Saturn: as before
    assert config_from_mapping({}).r_gc == 1.0e8
    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # 2.9 radii: no far-away warning
        assert main(["run", str(cfg), "-o", str(tmp_path / "c.h5"), "--no-progress"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "r_gc = 390600 m (chariklo's rings: the preset's default)" in first, first


def test_r_gc_far_outside_any_ring_region_warns_with_the_steps_an_orbit_takes():
    # 1e8 m is 747 radii of Chariklo (mean radius 133.8 km): Omega = 2.6e-8 rad/s
    with pytest.warns(UserWarning, match=r"r_gc = 1e\+08 m is 747 body radii .* an orbit "
                      r"takes 9.71e\+07 steps there; chariklo's rings are at r_gc = "
                      r"3.906e\+05 m"):
        Patch(preset="chariklo", r_gc=1e8, N=10, box_x=60.0, box_y=60.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # Saturn's B ring, 1.7 radii; 19.9 radii of Chariklo
        Patch(N=10, box_x=60.0, box_y=60.0)
        Patch(preset="chariklo", r_gc=19.9 * preset("chariklo").effective_radius, N=10,
              box_x=60.0, box_y=60.0)


@pytest.mark.parametrize("keys, match", [
    ({"preset": "saturn", "theta": 0.8}, "preset = 'saturn' defines the central body: drop theta"),
    ({"preset": "saturn", "GM": 1e16}, "drop GM"),
    ({"preset": "saturn", "frequencies": [1e-4, 1e-4, 1e-4]}, "drop frequencies"),
    ({"GM": 3.79e16, "J": [0.01]}, "needs GM .* and R"),
    ({"GM": 3.79e16, "R": 6e7, "density": 1000.0}, "GM, R, J defines the central body"),
    ({"preset": "pluto"}, "preset must be one of"),
    ({"GM": 3.79e16, "R": 6e7, "J": "0.01"}, "J must be a sequence"),
    ({"GM": 3.79e16, "R": -6e7}, "R must be finite and > 0"),
])
def test_config_body_keys_refuse_conflicts_with_one_line_value_errors(keys, match):
    with pytest.raises(ValueError, match=match):
        config_from_mapping(keys)


def test_ring_patch_around_real_saturn_runs_and_resumes(tmp_path):
    out = tmp_path / "saturn.h5"
    patch = Patch(preset="saturn", r_gc=1.1758e8, N=30, box_x=60.0, box_y=60.0,
                  orbits=0.5, output_every=None)
    assert isinstance(patch.body, Multipole)
    assert patch.frequencies == SATURN.frequencies(1.1758e8)
    summary = patch.run(out, progress=False)
    assert patch.sim.t > 0 and "T_g_mean" in summary
    again = Patch.resume(out)
    assert again.config.preset == "saturn" and again.frequencies == patch.frequencies


def test_cli_run_of_a_toml_multipole_body_writes_and_resumes(tmp_path, capsys):
    from ringplug.cli import main

    cfg = tmp_path / "ring.toml"
    cfg.write_text("[body]\nGM = 3.7931e16\nR = 6.033e7\nJ = [0.01629, -9.35e-4, 8.6e-5]\n"
                   "r_gc = 1.3e8\n[particles]\nN = 12\nbox_x = 40.0\nbox_y = 40.0\n"
                   "[run]\norbits = 0.25\n")
    out = tmp_path / "ring.h5"
    assert main(["run", str(cfg), "-o", str(out), "--no-progress"]) == 0
    body = Multipole(GM=3.7931e16, R=6.033e7, J=[0.01629, -9.35e-4, 8.6e-5])
    f = body.frequencies(1.3e8)
    assert f"Omega = {f.Omega:.6g} rad/s, kappa = {f.kappa:.6g} rad/s" in capsys.readouterr().out
    again = Patch.resume(out)  # the body keys survive the HDF5 round trip
    assert again.config.J == [0.01629, -9.35e-4, 8.6e-5] and again.frequencies == f

"""Appendix C diagnostics on particle sets whose answers are known, and time-series statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rebound
from scipy.constants import G
from scipy.special import gammaln

import ringplug
from ringplug.diagnostics import (
    DEFINITIONS,
    SNAPSHOT_KEYS,
    Box,
    ContactSums,
    ParticleState,
    block_average,
    box_dispersion,
    collisional,
    gravitational_stress,
    impact_frequency,
    linear_trend,
    local_dispersion,
    particle_state,
    snapshot,
    spreading_rate,
    steady_state,
    streaming_pressure,
    vertical_thickness,
)

OMEGA = 1.947e-4  # Saturn at 100,000 km (rad/s)
KEPLER = ringplug.Frequencies.keplerian(OMEGA)
FREQS = ringplug.Frequencies(OMEGA, 0.83 * OMEGA, 1.21 * OMEGA)  # Psi = -1.66 Omega
FREQS_PSI_POSITIVE = ringplug.Frequencies(OMEGA, 2.5 * OMEGA, 1.1 * OMEGA)  # Psi > 0
M_P = 900.0 * 4.0 / 3.0 * math.pi  # a 1 m ice particle (kg)


def random_state(n: int, L: float, freqs: ringplug.Frequencies, seed: int, *, t: float = 0.0,
                 sig: tuple[float, float, float] = (1e-3, 5e-4, 3e-4), H: float = 1.0,
                 Ly: float | None = None) -> ParticleState:
    """Uniform in a box L x Ly, Gaussian in z (sd H), Gaussian velocities about the shear flow."""
    rng = np.random.default_rng(seed)
    Ly = L if Ly is None else Ly
    x = rng.uniform(-L / 2, L / 2, n)
    y = rng.uniform(-Ly / 2, Ly / 2, n)
    z = rng.normal(0.0, H, n)
    v = rng.normal(0.0, 1.0, (3, n)) * np.asarray(sig)[:, None]
    m = M_P * rng.uniform(0.5, 1.5, n)
    return ParticleState(x, y, z, v[0], freqs.Psi * x + v[1], v[2], m, np.ones(n), t=t)


def image_offsets(box: Box, Psi: float, t: float) -> list[tuple[float, float]]:
    """(dx, dy) of the 3 x 3 copies of the box around it, independently of Box.slip."""
    s = Psi * box.Lx * t
    s -= box.Ly * round(s / box.Ly)  # slips of many box lengths: the copy nearest the box
    return [(sx * box.Lx, sx * s + sy * box.Ly) for sx in (-1, 0, 1) for sy in (-1, 0, 1)]


def brute_neighbours(state: ParticleState, box: Box, Psi: float, R: float):
    """All (k, j, r_k - r_j', sx) with r_j' the image of j in copy sx within R of k, j' != k."""
    P = np.stack([state.x, state.y, state.z], axis=1)
    out = []
    for dx, dy in image_offsets(box, Psi, state.t):
        d = P[:, None, :] - (P[None, :, :] + np.array([dx, dy, 0.0]))
        r2 = np.sum(d * d, axis=-1)
        k, j = np.nonzero(r2 < R * R)
        keep = ~((k == j) & (dx == 0.0))
        out.append((k[keep], j[keep], d[k[keep], j[keep]], np.full(keep.sum(), dx / box.Lx)))
    # With Lx, Ly >= 2R no pair is within R through two different copies.
    return tuple(np.concatenate([o[i] for o in out]) for i in range(4))


@pytest.mark.parametrize("freqs", [FREQS, FREQS_PSI_POSITIVE])
@pytest.mark.parametrize("Lx, Ly", [(40.0, 25.0), (20.0, 20.0), (150.0, 21.0)])
def test_rve_dispersion_kernel_matches_brute_force_over_sheared_images(freqs, Lx, Ly) -> None:
    # RVE radius 10 m in boxes of 2 to 7 radii: a large share of every RVE lies in
    # the images (down to boxes just one RVE wide, where the grid has fewer rows
    # than its stencil), and t makes the slip a non-trivial fraction of Ly for
    # either sign of Psi.
    box = Box(Lx, Ly)
    state = random_state(300, Lx, freqs, seed=11, t=3.7e4, Ly=Ly)
    c, count = local_dispersion(state, box, freqs.Psi, rve_diameter=20.0)
    k, j, _, _ = brute_neighbours(state, box, freqs.Psi, 10.0)
    v = np.stack([state.vx, state.vy - freqs.Psi * state.x, state.vz], axis=1)
    n = state.n
    ref_count = 1 + np.bincount(k, minlength=n)
    assert np.array_equal(count, ref_count)
    s1 = v.copy()
    s2 = v**2
    for a in range(3):
        s1[:, a] += np.bincount(k, weights=v[j, a], minlength=n)
        s2[:, a] += np.bincount(k, weights=v[j, a] ** 2, minlength=n)
    ref = np.sqrt(np.maximum(s2 / ref_count[:, None] - (s1 / ref_count[:, None]) ** 2, 0.0))
    # Different summation orders: the difference of squares loses ~1e-8 relative
    # in the reference (velocities 1e-3 with shear-free parts), the kernel less.
    np.testing.assert_allclose(c, ref, rtol=1e-6, atol=1e-12)
    assert (count > 1).all()


@pytest.mark.parametrize("freqs", [FREQS, FREQS_PSI_POSITIVE])
def test_gravity_stress_kernel_matches_brute_force_pair_sum(freqs) -> None:
    box = Box(70.0, 50.0)
    state = random_state(250, 70.0, freqs, seed=5, t=2.2e4, Ly=50.0, H=2.0)
    R = 20.0
    got = gravitational_stress(state, box, freqs, cutoff=R)
    k, j, d, sx = brute_neighbours(state, box, freqs.Psi, R)
    r = np.sqrt(np.sum(d * d, axis=1))
    F = (-G * state.m[k] * state.m[j] / r**3)[:, None] * d  # on k by j
    V = 0.5 * np.einsum("pa,pb->ab", d, F)  # each pair met from both sides
    A = box.Lx * box.Ly
    scale = np.abs(V).max()
    # Sums of ~1e4 terms in different orders: round-off ~1e-13 of the largest entry.
    for a, name in ((0, "xx"), (1, "yy"), (2, "zz")):
        assert got[f"Pi_grav_{name}"] * A == pytest.approx(V[a, a], abs=1e-12 * scale)
    assert got["Pi_grav_xy"] * A == pytest.approx(V[0, 1], abs=1e-12 * scale)
    assert got["nu_grav"] == pytest.approx(V[0, 1] / (state.M * -freqs.Psi), abs=1e-12 * scale
                                           / (state.M * abs(freqs.Psi)))
    z = state.z
    up = (z[k] >= 0) & (z[j] < 0)  # each straddling pair once, from its upper member
    Fz = F[up, 2].sum()
    assert got["p_z_grav"] * A == pytest.approx(Fz, rel=1e-10)
    inner = (state.x[k] >= 0) & (state.x[j] < 0) & (sx == 0)  # not through an x face
    t_v_m = math.sqrt(12 * np.mean(z**2))
    assert got["p_x_grav"] * t_v_m * box.Ly == pytest.approx(F[inner, 0].sum(), rel=1e-10)
    assert got["p_z_grav"] < 0 and got["p_x_grav"] < 0  # gravity pulls the halves together


def expected_rve_factor(n: np.ndarray) -> np.ndarray:
    """E[sqrt(population variance)]/sigma for n Gaussian samples: sqrt(2/n) G(n/2)/G((n-1)/2)."""
    n = np.asarray(n, dtype=float)
    return np.sqrt(2.0 / n) * np.exp(gammaln(n / 2) - gammaln((n - 1) / 2))


def test_gaussian_velocities_about_the_shear_give_their_dispersions() -> None:
    sig = np.array([1.2e-3, 6e-4, 3e-4])
    N, L = 8000, 120.0
    state = random_state(N, L, FREQS, seed=21, t=7.7e4, sig=tuple(sig), H=0.5)
    d = snapshot(state, Box(L, L), FREQS)
    # Given the positions, each RVE of n_k particles has an exactly known expected
    # dispersion (Gaussian velocities, the paper's divide-by-n variance).
    _, count = local_dispersion(state, Box(L, L), FREQS.Psi)
    expected = sig * expected_rve_factor(count).mean()
    got = np.array([d["c_x"], d["c_y"], d["c_z"]])
    print("c / expected - 1:", got / expected - 1, "n_rve", d["n_rve"])
    # A dispersion estimated from N Gaussian samples scatters by 1/sqrt(2N) relative
    # (0.8% here); overlapping RVEs and their local means keep it there (measured
    # 0.014-0.019 over 40 seeds at N = 2000, against 1/sqrt(2N) = 0.016): 5 sigma.
    np.testing.assert_allclose(got, expected, rtol=5 / math.sqrt(2 * N))
    assert d["T_g"] == pytest.approx(np.sum(got**2) / 3, rel=1e-14)
    # Raw y velocities include the shear Psi x (|Psi x| up to 2e-2 m/s, 30x c_y):
    # without subtracting it c_y would be dominated by the shear across the RVE.
    assert d["c_y"] < 1.1 * sig[1]


def lattice_state(a: float, L: float = 30.0, spacing: float = 3.0) -> ParticleState:
    """Pairs stacked at z = +-0.5 m on a square lattice, with vx = +a and -a."""
    g = np.arange(-L / 2, L / 2, spacing) + spacing / 2
    X, Y = np.meshgrid(g, g, indexing="ij")
    X, Y = X.ravel(), Y.ravel()
    n = X.size
    x = np.concatenate([X, X])
    y = np.concatenate([Y, Y])
    z = np.concatenate([np.full(n, 0.5), np.full(n, -0.5)])
    vx = np.concatenate([np.full(n, a), np.full(n, -a)])
    vy = KEPLER.Psi * x  # exactly on the shear flow
    return ParticleState(x, y, z, vx, vy, np.zeros(2 * n), np.full(2 * n, M_P),
                         np.ones(2 * n), t=0.0)


def test_stacked_pairs_give_exact_dispersion_and_hand_computed_toomre_q() -> None:
    # Lattice sites 3 m apart: horizontal distances d^2 = 9(i^2 + j^2) avoid (99, 100] m^2,
    # so every RVE (radius 10 m) holds both members of each pair it touches, and
    # each pair contributes +a and -a: the local dispersion in x is exactly a.
    a = 2e-3
    state = lattice_state(a)
    d = snapshot(state, Box(30.0, 30.0), KEPLER)
    assert d["c_x"] == pytest.approx(a, rel=1e-12)
    assert d["c_y"] < 1e-15 and d["c_z"] == 0.0
    sigma = 200 * M_P / (30.0 * 30.0)
    assert d["sigma"] == pytest.approx(sigma, rel=1e-14)
    Q = a * OMEGA / (3.36 * 6.67430e-11 * sigma)  # eq. C.8 by hand: 0.2866...
    assert d["Q"] == pytest.approx(Q, rel=1e-12)
    assert d["tau"] == pytest.approx(200 * math.pi / 900.0, rel=1e-14)  # eq. C.3
    assert d["u"] == pytest.approx(0.0, abs=1e-19) and d["w"] == pytest.approx(0.0, abs=1e-19)


def test_uniform_slab_gives_its_thickness_and_a_filled_box_its_width() -> None:
    N, L, h = 20000, 100.0, 6.0
    rng = np.random.default_rng(3)
    x = rng.uniform(-L / 2, L / 2, N)
    z = rng.uniform(-h / 2, h / 2, N)
    r = np.full(N, 0.5)  # rp = 0.5 m: t_v and w_r are in units of rp
    state = ParticleState(x, rng.uniform(-L / 2, L / 2, N), z, 0 * x, KEPLER.Psi * x, 0 * x,
                          np.full(N, 1.0), r)
    d = snapshot(state, Box(L, L), KEPLER)
    # <z^2> of a uniform slab is h^2/12, so t_v = h/rp (eq. C.4).  The sample mean of
    # z^2 scatters by 0.894/sqrt(N) relative, t_v by half of it (0.32%): 4 sigma.
    assert d["t_v"] == pytest.approx(h / 0.5, rel=4 * 0.447 / math.sqrt(N))
    assert d["w_r"] == pytest.approx(L / 0.5, rel=4 * 0.447 / math.sqrt(N))  # eq. C.5
    # n_s = N / (area x thickness of the slab)
    assert d["n_s"] == pytest.approx(N / (L * L * h), rel=4 * 0.447 / math.sqrt(N))
    assert d["tau"] == pytest.approx(N * math.pi * 0.25 / (L * L), rel=1e-14)


def test_centre_of_mass_invariants_vanish_when_constructed_to_and_see_offsets() -> None:
    state = random_state(1000, 100.0, FREQS, seed=8, t=1e5)
    m, M = state.m, state.M
    vx = state.vx - np.sum(m * state.vx) / M
    vy = state.vy - np.sum(m * (state.vy - FREQS.Psi * state.x)) / M
    zero = ParticleState(state.x, state.y, state.z, vx, vy, state.vz, m, state.r, t=state.t)
    d = snapshot(zero, Box(100.0, 100.0), FREQS)
    # Velocities ~1e-3 m/s, means of 1000 of them: round-off ~1e-18 m/s.
    assert abs(d["u"]) < 1e-17 and abs(d["w"]) < 1e-17
    moved = ParticleState(state.x, state.y, state.z, vx + 2e-4, vy - 3e-4, state.vz, m,
                          state.r, t=state.t)
    d2 = snapshot(moved, Box(100.0, 100.0), FREQS)
    assert d2["u"] == pytest.approx(2e-4, rel=1e-12)
    assert d2["w"] == pytest.approx(-3e-4, rel=1e-12)
    # A uniform offset of the whole ring is no velocity dispersion and no stress.
    for k in ("c_x", "c_y", "c_z", "nu_trans"):
        assert d2[k] == pytest.approx(d[k], rel=1e-9)


def shear_translate(state: ParticleState, box: Box, Psi: float, dx: float, dy: float
                    ) -> ParticleState:
    """The same ring moved by dx radially (carrying its shear flow) and dy, wrapped.

    x -> x + dx, y -> y + Psi dx t + dy, y' -> y' + Psi dx is a symmetry of the
    shearing sheet; particles leaving through x = +Lx/2 re-enter with the slip.
    """
    x = state.x + dx
    y = state.y + Psi * dx * state.t + dy
    vy = state.vy + Psi * dx
    n = np.floor((x + box.Lx / 2) / box.Lx)  # crossings of the x faces
    x = x - n * box.Lx
    y = y - n * Psi * box.Lx * state.t
    vy = vy - n * Psi * box.Lx
    y = (y + box.Ly / 2) % box.Ly - box.Ly / 2
    return ParticleState(x, y, state.z, state.vx, vy, state.vz, state.m, state.r, t=state.t)


@pytest.mark.parametrize("freqs", [FREQS, FREQS_PSI_POSITIVE])
def test_ring_moved_across_the_x_faces_with_the_slip_keeps_its_diagnostics(freqs) -> None:
    L = 80.0
    box = Box(L, L)
    state = random_state(1500, L, freqs, seed=17, t=4.4e5)
    moved = shear_translate(state, box, freqs.Psi, 0.37 * L, 0.21 * L)
    assert np.count_nonzero(moved.x < state.x) > 400  # a third of the ring crossed a face
    a = snapshot(state, box, freqs, self_gravity=True, gravity_cutoff=30.0)
    b = snapshot(moved, box, freqs, self_gravity=True, gravity_cutoff=30.0)
    # Only round-off of the wrapped coordinates (slips of ~1e3 box lengths) differs.
    for k in ("c_x", "c_y", "c_z", "T_g", "n_rve", "t_v", "tau", "Q", "u", "w", "nu_trans",
              "nu_grav", "p_z_grav"):
        assert b[k] == pytest.approx(a[k], rel=1e-9, abs=1e-18), k
    ca, cnt_a = local_dispersion(state, box, freqs.Psi)
    cb, cnt_b = local_dispersion(moved, box, freqs.Psi)
    assert np.array_equal(cnt_a, cnt_b)  # every RVE keeps exactly its neighbours
    np.testing.assert_allclose(cb, ca, rtol=1e-8, atol=1e-15)


def test_collisional_pressures_and_viscosity_from_hand_made_accumulators() -> None:
    # Four force evaluations of the same three contacts, in a 100 m x 50 m box:
    #  A: a pair straddling z = 0, 0.3 m apart vertically, pushing with 2e-3 N;
    #  B: a pair straddling x = 0, 0.4 m apart radially, pushing with 5e-3 N;
    #  C: a pair with x_i - x_j = 1.5 m, y_i - y_j = 1.2 m and force F_ij on i
    #     (3e-3, 1e-3, 0) N (a sheared, repulsive-and-tangential toy force).
    n_ev = 4
    Fz = n_ev * 2e-3
    Fx = n_ev * 5e-3
    V = np.zeros((3, 3))
    V[2, 2] += 0.3 * 2e-3
    V[0, 0] += 0.4 * 5e-3
    V[0, 0] += 1.5 * 3e-3
    V[0, 1] += 1.5 * 1e-3
    V[1, 0] += 1.2 * 3e-3
    V[1, 1] += 1.2 * 1e-3
    acc = {"samples": n_ev, "Fz_cross": Fz, "Fx_cross": Fx, "virial": n_ev * V}
    box = Box(100.0, 50.0)
    state = random_state(500, 100.0, KEPLER, seed=2, Ly=50.0, H=1.5)
    got = collisional(acc, state, box, KEPLER)
    t_v_m = math.sqrt(12 * np.mean(state.z**2))
    assert got["p_z_coll"] == pytest.approx(2e-3 / (100.0 * 50.0), rel=1e-14)
    assert got["p_x_coll"] == pytest.approx(5e-3 / (t_v_m * 50.0), rel=1e-14)
    assert got["Pi_coll_zz"] == pytest.approx(0.3 * 2e-3 / 5000.0, rel=1e-14)
    assert got["Pi_coll_xx"] == pytest.approx((0.4 * 5e-3 + 1.5 * 3e-3) / 5000.0, rel=1e-14)
    assert got["Pi_coll_xy"] == pytest.approx(1.5e-3 / 5000.0, rel=1e-14)
    # nu = Pi_xy / (sigma (-Psi)), sigma = M/A: (1.5 m x 1e-3 N) / (M 1.5 Omega)
    assert got["nu_coll"] == pytest.approx(1.5e-3 / (state.M * 1.5 * OMEGA), rel=1e-14)
    assert got == collisional(ContactSums(**acc), state, box, KEPLER)
    both = snapshot(state, box, KEPLER, contacts=acc)
    assert both["p_z_coll"] == got["p_z_coll"] and math.isnan(both["p_z"])  # no previous
    with pytest.raises(ValueError, match="virial"):
        collisional({**acc, "virial": np.zeros(3)}, state, box, KEPLER)
    with pytest.raises(ValueError, match="samples > 0"):
        collisional({**acc, "samples": 0}, state, box, KEPLER)
    with pytest.raises(ValueError, match="samples must be an int >= 0"):
        collisional({**acc, "samples": -1}, state, box, KEPLER)
    with pytest.raises(ValueError, match="lack Fz_cross, Fx_cross, virial"):
        collisional({"samples": 1}, state, box, KEPLER)
    with pytest.raises(TypeError, match="ContactSums or a mapping"):
        collisional([1, 2.0, 3.0, V], state, box, KEPLER)
    # what Contacts.read_accumulators returns is this very class
    assert ringplug.contact.ContactSums is ContactSums


def test_streaming_pressure_counts_each_crossing_with_its_momentum() -> None:
    box = Box(100.0, 100.0, 100.0)
    m = np.array([2.0, 3.0, 5.0, 7.0, 11.0])
    z0 = np.array([-0.1, 0.2, 0.5, 49.9, 1.0])
    z1 = np.array([0.1, -0.1, 0.6, -49.9, 1.1])  # #3 wraps through the z face: no crossing
    vz0 = np.array([1e-3, -2e-3, 1e-3, 1e-3, 0.0])
    vz1 = np.array([3e-3, -4e-3, 1e-3, 1e-3, 0.0])
    x0 = np.array([-0.1, 49.9, 3.0, 1.0, -2.0])
    x1 = np.array([0.2, -49.9, 3.0, 1.0, 2.0])  # #1 wraps through the x face
    vx0 = np.array([4e-3, 1e-3, 0.0, 0.0, 2e-3])
    vx1 = np.array([2e-3, 1e-3, 0.0, 0.0, 6e-3])
    zeros = np.zeros(5)
    before = ParticleState(x0, zeros, z0, vx0, zeros, vz0, m, np.ones(5), t=10.0)
    after = ParticleState(x1, zeros, z1, vx1, zeros, vz1, m, np.ones(5), t=12.5)
    got = streaming_pressure(before, after, box)
    # Upward #0 brings 2 kg x 2e-3 m/s, downward #1 takes 3 kg x (-3e-3 m/s) out: both add.
    assert got["n_cross_z"] == 2
    assert got["p_z_str"] == pytest.approx((2 * 2e-3 + 3 * 3e-3) / (2.5 * 100 * 100), rel=1e-14)
    t_v_m = math.sqrt(12 * np.mean(z1**2))
    assert got["n_cross_x"] == 2
    assert got["p_x_str"] == pytest.approx((2 * 3e-3 + 11 * 4e-3) / (2.5 * t_v_m * 100),
                                           rel=1e-14)
    with pytest.raises(ValueError, match="> 0 s"):
        streaming_pressure(after, before, box)


def test_streaming_pressure_of_a_vertical_oscillator_ensemble_is_its_kinetic_pressure() -> None:
    # Free vertical oscillations (z'' = -nu^2 z) with Gaussian z (sd c_z/nu) and vz (sd c_z):
    # the momentum flux through z = 0 is rho(0) c_z^2 = sigma c_z^2 / (sqrt(2 pi) H).
    nu, c_z, N, L = FREQS.nu, 1e-3, 200_000, 300.0
    H = c_z / nu
    rng = np.random.default_rng(4)
    z0 = rng.normal(0, H, N)
    vz0 = rng.normal(0, c_z, N)
    dt = 0.05 / nu  # 1/(20 nu): no double crossings, v-bar error ~(nu dt)^2
    z1 = z0 * math.cos(nu * dt) + vz0 / nu * math.sin(nu * dt)
    vz1 = -z0 * nu * math.sin(nu * dt) + vz0 * math.cos(nu * dt)
    x = rng.uniform(-L / 2, L / 2, N)
    y = rng.uniform(-L / 2, L / 2, N)
    m, r = np.full(N, M_P), np.ones(N)
    a = ParticleState(x, y, z0, 0 * x, FREQS.Psi * x, vz0, m, r, t=0.0)
    b = ParticleState(x, y, z1, 0 * x, FREQS.Psi * x, vz1, m, r, t=dt)
    got = streaming_pressure(a, b, Box(L, L))
    expected = N * M_P / (L * L) * c_z**2 / (math.sqrt(2 * math.pi) * H)
    n = got["n_cross_z"]
    # Each crossing carries m|v|, |v| with the flux-weighted (Rayleigh) distribution:
    # relative scatter sqrt((4/pi) / n_crossings) (2.9% for ~1600): 4 sigma.
    print("p_z_str / rho(0) c_z^2 =", got["p_z_str"] / expected, "crossings", n)
    assert got["p_z_str"] == pytest.approx(expected, rel=4 * math.sqrt(4 / math.pi / n))


def test_box_rms_dispersion_thicknesses_and_q_match_numpy_brute_force() -> None:
    # An independent computation of the hard-sphere codes' definitions: plain numpy
    # over a known particle set with a mean flow and a raised mid-plane, so that
    # "about the box mean" and "about the mean shear flow" are both exercised.
    L = 80.0
    st0 = random_state(150, L, FREQS, seed=31, t=2.3e4, H=1.3)
    off = np.array([2e-4, -3e-4, 1e-4])  # a mean drift of each effective velocity (m/s)
    state = ParticleState(st0.x, st0.y, st0.z + 0.8, st0.vx + off[0], st0.vy + off[1],
                          st0.vz + off[2], st0.m, st0.r, t=st0.t)
    v = np.stack([state.vx, state.vy - FREQS.Psi * state.x, state.vz])
    ref_c = np.array([math.sqrt(sum((vi - sum(vi) / vi.size) ** 2) / vi.size) for vi in v])
    c, mean = box_dispersion(state, FREQS.Psi)
    # Two-pass sums in C vs numpy's pairwise sums of the same numbers: round-off only.
    np.testing.assert_allclose(c, ref_c, rtol=1e-12)
    np.testing.assert_allclose(mean, v.mean(axis=1), rtol=1e-10)
    z = state.z
    ref_tv = math.sqrt(12 * np.mean(z**2)) / state.rp
    ref_tvc = math.sqrt(12 * np.mean((z - z.mean()) ** 2)) / state.rp
    tv, tvc = vertical_thickness(state)
    assert tv == pytest.approx(ref_tv, rel=1e-12)
    assert tvc == pytest.approx(ref_tvc, rel=1e-12)
    assert tv > tvc  # the raised mid-plane adds 12 <z>^2 to t_v^2 only
    assert tv**2 == pytest.approx(tvc**2 + 12 * z.mean() ** 2 / state.rp**2, rel=1e-10)
    d = snapshot(state, Box(L, L), FREQS)
    assert [d["c_x_box"], d["c_y_box"], d["c_z_box"]] == pytest.approx(list(ref_c), rel=1e-12)
    assert d["T_g_box"] == pytest.approx(np.sum(ref_c**2) / 3, rel=1e-12)
    sigma = state.M / (L * L)
    assert d["Q_box"] == pytest.approx(ref_c[0] * FREQS.kappa / (3.36 * G * sigma), rel=1e-12)
    assert d["t_v"] == pytest.approx(ref_tv, rel=1e-12)
    assert d["t_v_centred"] == pytest.approx(ref_tvc, rel=1e-12)
    # The paper's local c_x is a different estimator of the same distribution: with
    # ~8 particles per RVE (here) its divide-by-n local mean shrinks it (by ~0.94 for
    # Gaussian velocities; 0.91 in this sample), so the box value must be the larger.
    assert d["c_x"] < 0.97 * d["c_x_box"]
    for k in ("c_x", "c_x_box", "T_g", "T_g_box", "Q", "Q_box", "t_v", "t_v_centred",
              "omega_c", "omega_c_both"):
        assert DEFINITIONS[k]  # every labelled quantity says what it is


def test_box_rms_of_gaussian_velocities_about_the_shear_is_their_sigma() -> None:
    # Velocities drawn about the shear flow: the box RMS estimates sigma itself (no
    # RVE factor), with relative scatter 1/sqrt(2N) = 0.8% at N = 8000: 5 sigma.
    sig = np.array([1.2e-3, 6e-4, 3e-4])
    N, L = 8000, 120.0
    state = random_state(N, L, FREQS, seed=21, t=7.7e4, sig=tuple(sig), H=0.5)
    d = snapshot(state, Box(L, L), FREQS)
    got = np.array([d["c_x_box"], d["c_y_box"], d["c_z_box"]])
    np.testing.assert_allclose(got, sig, rtol=5 / math.sqrt(2 * N))


def test_impact_frequency_is_new_contacts_per_particle_per_second() -> None:
    assert impact_frequency(1432, 1432, 2.5) == pytest.approx(0.4)
    # each impact counted for both partners: twice the paper's omega_c
    assert impact_frequency(1432, 1432, 2.5, count="both") == pytest.approx(0.8)
    with pytest.raises(ValueError, match="count"):
        impact_frequency(1, 1, 1.0, count="twice")
    assert impact_frequency(0, 10, 1.0) == 0.0
    with pytest.raises(ValueError, match="impacts_delta"):
        impact_frequency(-1, 10, 1.0)
    with pytest.raises(ValueError, match="n_particles"):
        impact_frequency(1, 0, 1.0)
    with pytest.raises(ValueError, match="dt_elapsed"):
        impact_frequency(1, 1, 0.0)


def test_particle_state_and_box_are_read_from_a_rebound_simulation() -> None:
    sim = rebound.Simulation()
    sim.G = G
    sim.boundary = "shear"
    sim.root_size = 30.0
    sim.N_root_x = 10
    sim.N_root_y = 1
    sim.N_root_z = 1
    for i in range(5):
        sim.add(m=M_P * (1 + i), r=1.0 + 0.1 * i, x=i - 2.0, y=0.5 * i, z=0.1 * i,
                vx=1e-3 * i, vy=2e-3, vz=-1e-4 * i)
    sim.t = 123.0
    s = particle_state(sim)
    assert s.n == 5 and s.t == 123.0
    assert np.array_equal(s.x, [p.x for p in sim.particles])
    assert np.array_equal(s.vz, [p.vz for p in sim.particles])
    assert np.array_equal(s.m, [p.m for p in sim.particles])
    assert np.array_equal(s.r, [p.r for p in sim.particles])
    assert s.x.flags.c_contiguous and s.vy.flags.c_contiguous
    box = Box.from_sim(sim)
    assert (box.Lx, box.Ly, box.Lz) == (300.0, 30.0, 30.0)  # a T2-shaped box
    assert box.slip(-1.5 * OMEGA, 0.0) == 0.0


def test_bad_input_is_refused_with_the_parameter_named() -> None:
    state = random_state(50, 30.0, KEPLER, seed=1)
    with pytest.raises(ValueError, match="rve_diameter"):
        snapshot(state, Box(15.0, 30.0), KEPLER)  # RVE of 20 m in a 15 m box
    with pytest.raises(ValueError, match="cutoff"):
        gravitational_stress(state, Box(30.0, 30.0), KEPLER)  # 50 m cut-off
    with pytest.raises(ValueError, match="ring_width"):
        snapshot(state, Box(30.0, 30.0), KEPLER, ring_width="wide")
    with pytest.raises(TypeError, match="freqs"):
        snapshot(state, Box(30.0, 30.0), (1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="Box.Lx"):
        Box(-1.0, 2.0)
    with pytest.raises(ValueError, match="non-finite"):
        ParticleState(*(np.array([np.nan]),) * 6, np.ones(1), np.ones(1))
    with pytest.raises(ValueError, match="entries"):
        ParticleState(np.zeros(2), *(np.zeros(3),) * 5, np.ones(3), np.ones(3))
    d = snapshot(state, Box(30.0, 30.0), KEPLER)
    assert tuple(d) == SNAPSHOT_KEYS and all(isinstance(v, float) for v in d.values())


def ar1(n: int, phi: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    e = rng.normal(0.0, 1.0, n)
    x = np.empty(n)
    x[0] = e[0] / math.sqrt(1 - phi**2)  # start in the stationary distribution
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


def test_block_average_of_white_noise_is_sigma_over_sqrt_n() -> None:
    n = 2**14
    x = np.random.default_rng(0).normal(5.0, 2.0, n)
    ba = block_average(x)
    mean, err = ba
    assert mean == x.mean()
    # The error of an error estimate from n_b blocks is 1/sqrt(2(n_b - 1)) relative: 4 sigma.
    assert err == pytest.approx(2.0 / math.sqrt(n), rel=4 / math.sqrt(2 * (ba.n_blocks - 1)))
    # g = (err/naive)^2 has twice that relative scatter (0.076 measured over 1000 seeds).
    assert ba.converged and ba.g == pytest.approx(1.0, abs=8 / math.sqrt(2 * (ba.n_blocks - 1)))


def test_block_average_of_ar1_matches_its_analytic_autocorrelation_error() -> None:
    n, phi = 2**16, 0.9
    x = ar1(n, phi, seed=1)
    ba = block_average(x)
    # Var of the mean of AR(1): var_x/n (1 + phi)/(1 - phi), var_x = 1/(1 - phi^2): g = 19.
    analytic = math.sqrt(1 / (1 - phi**2) / n * (1 + phi) / (1 - phi))
    naive = x.std(ddof=1) / math.sqrt(n)
    print(f"AR(1): error {ba.error:.4g}, analytic {analytic:.4g}, naive {naive:.4g}, "
          f"blocks {ba.n_blocks} of {ba.block_size}, g {ba.g:.1f}")
    assert ba.error > 3.5 * naive  # sqrt(19) = 4.36 times the naive error
    # 4 sigma of the blocked estimate plus its finite-block bias ~ tau/B (2% at B = 512).
    assert ba.error == pytest.approx(analytic, rel=4 / math.sqrt(2 * (ba.n_blocks - 1)) + 0.02)
    assert ba.n_eff == pytest.approx(n / 19, rel=0.3)


def relaxing_series(orbits: float, seed: int, *, tau_orbits: float = 9.0, per_orbit: int = 20,
                    amplitude: float = 1.0, noise: float = 0.05):
    """A quantity decaying as exp(-t/9 orbits) onto 0 with AR(1) noise (phi = 0.5)."""
    period = 2 * math.pi / OMEGA
    n = int(orbits * per_orbit)
    t = np.arange(n) * period / per_orbit
    y = amplitude * np.exp(-t / (tau_orbits * period)) + noise * math.sqrt(0.75) * ar1(n, 0.5,
                                                                                      seed)
    return t, y, period


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_steady_state_waits_for_an_exponential_relaxation_to_finish(seed: int) -> None:
    t, y, period = relaxing_series(150, seed)
    ss = steady_state(t, y)
    print(ss.reason, f"t_start = {ss.t_start / period:.1f} orbits, remaining "
          f"{math.exp(-ss.t_start / (9 * period)):.2g}, mean {ss.mean:.3g} +- {ss.error:.2g}")
    assert ss.steady
    # What the transient still adds to the window's mean is about its error or less
    # (over 100 seeds: median 0.64, 90% 0.8, worst 2.1 errors), and the average
    # (true value 0) is within 3 error bars.
    bias = np.exp(-t[ss.i_start:] / (9 * period)).mean()
    assert bias < 2.5 * ss.error
    assert abs(ss.mean) < 3 * ss.error


def test_steady_state_refuses_a_run_stopped_during_the_transient() -> None:
    # A dilute non-gravitating T1 ring (tau 0.05, eps 0.1) cools with an e-folding of ~9
    # orbits (measured in the first-wave runs); this series mimics it, stopped after
    # 12 orbits (after 5 the noise swamps nothing yet): still trending, not steady.
    for orbits in (5, 12, 25):
        t, y, period = relaxing_series(orbits, seed=3)
        ss = steady_state(t, y)
        print(orbits, ss.reason)
        assert not ss.steady, f"{orbits} orbits declared steady: {ss.reason}"


def test_steady_state_of_a_stationary_series_starts_early_and_averages_honestly() -> None:
    t = np.arange(4000) * 10.0
    y = 3.0 + 0.1 * ar1(4000, 0.8, seed=9)
    ss = steady_state(t, y)
    assert ss.steady and ss.t_start <= 0.25 * t[-1]
    assert abs(ss.mean - 3.0) < 4 * ss.error  # 4 sigma
    with pytest.raises(ValueError, match="increasing"):
        steady_state(t[::-1], y)


def test_steady_state_finds_a_transient_much_shorter_than_an_eighth_of_a_long_run() -> None:
    # A long run (3000 outputs, noise correlated over g ~ 19 outputs, like the 775-orbit
    # runs) whose first 1 % relaxes from 10 noise sigma: the first eighth's mean is
    # barely moved, so a test of the first eighth and quarter alone accepted the whole
    # run in 39 of 100 seeds (measured), the transient inside its mean (up to 1.2 errors
    # of bias).  The halving short-head test catches it in all 100; 20 seeds here.
    n, phi = 3000, 0.9
    sd = 1 / math.sqrt(1 - phi**2)
    t = np.arange(n) * 10.0
    transient = 10 * sd * np.exp(-np.arange(n) / (0.01 * n))
    for seed in range(1000, 1020):
        ss = steady_state(t, 5.0 + ar1(n, phi, seed) + transient)
        assert ss.steady, ss.reason
        assert ss.i_start > 0, f"seed {seed}: window from the start, {ss.reason}"
        # What the transient still adds to the mean is well below the error.
        assert transient[ss.i_start:].mean() < 0.5 * ss.error
        assert abs(ss.mean - 5.0) < 4 * ss.error  # 4 sigma


def test_short_head_tests_do_not_refuse_stationary_long_runs_more_often() -> None:
    # The short heads share one false-alarm probability (Sidak): over 40 stationary
    # series of 3000 outputs the detector still starts the window at the first output
    # as often as the eighth-and-quarter test alone (measured 182 vs 184 of 200 seeds;
    # 32 of 40 is 3 binomial sigma below the old rate of 0.92).
    n, phi = 3000, 0.9
    t = np.arange(n) * 10.0
    from_start = sum(steady_state(t, ar1(n, phi, seed)).i_start == 0 for seed in range(40))
    assert from_start >= 32


def test_spreading_rate_recovers_linear_growth_of_w_r_squared_and_its_viscosity() -> None:
    # w_r^2 = w0^2 + a t with noise; for a Keplerian disk <nu> = d<x^2>/dt / 6.
    t = np.linspace(0.0, 1e6, 500)
    a = 2e-3  # rp^2/s
    w = np.sqrt(300.0**2 + a * t) * (1 + 1e-4 * np.random.default_rng(6).normal(size=t.size))
    s = spreading_rate(t, w, KEPLER, rp=1.0)
    assert s["dwr2_dt"] == pytest.approx(a, abs=4 * s["dwr2_dt_err"])  # 4 sigma
    assert s["dwr2_dt_err"] < 0.05 * a
    assert s["nu_spread"] == pytest.approx(s["dwr2_dt"] / 12 / 6, rel=1e-12)
    assert s["s_wr"] == pytest.approx(np.polyfit(t, w, 1)[0], rel=1e-9)
    b, e = linear_trend(t, 2.0 * t + 1.0)
    assert b == pytest.approx(2.0, rel=1e-12) and e < 1e-12


def test_collisional_pressure_of_a_real_contact_straddling_the_midplane() -> None:
    # Two particles resting on each other across z = 0 (overlap 0.2 m) in a Hill
    # patch: after one step the contact force's own sums give p_z_coll = k delta / A.
    box = Box(60.0, 60.0, 60.0)
    sim = rebound.Simulation()
    sim.G = G
    sim.gravity = "none"
    sim.boundary = "shear"
    sim.root_size = 60.0
    sim.N_root_x = sim.N_root_y = sim.N_root_z = 1
    for z in (0.9, -0.9):
        sim.add(m=M_P, r=1.0, x=0.0, y=0.0, z=z, vy=0.0)
    ringplug.attach(sim, KEPLER)
    # the force scheme samples the force at mid-step (the exact scheme sums the
    # step-averaged force, whose dashpot part responds within the step: 1.7e-3 here)
    contacts = ringplug.add_contacts(sim, 0.5, t_contact=400.0, scheme="force")
    sim.dt = 1.0  # 400 steps per contact: the overlap hardly changes in one step
    sim.steps(1)
    acc = contacts.read_accumulators()
    got = collisional(acc, particle_state(sim), box, KEPLER)
    k = contacts.pair_law(M_P, M_P).k
    # The sampled evaluation is at mid-step, when the overlap has changed by
    # ~(k delta/m*) dt^2/8 ~ 1e-5 of delta: 1e-3 covers it and the damping term.
    assert got["p_z_coll"] == pytest.approx(k * 0.2 / (60.0 * 60.0), rel=1e-3)
    assert got["Pi_coll_zz"] == pytest.approx(k * 0.2 * 1.8 / 3600.0, rel=1e-3)
    assert got["p_z_coll"] > 0  # the halves push each other apart


def test_patch_summary_and_run_file_carry_both_definitions_labelled(tmp_path) -> None:
    import h5py

    from ringplug.patch import Patch

    # 51 particles, 16 outputs: enough for the summary's block averages.
    p = Patch(box_x=40.0, box_y=40.0, tau0=0.1, orbits=1.0, output_every=2000.0, seed=4)
    summary = p.run(tmp_path / "r.h5", progress=False)
    for k in ("c_x", "c_x_box", "T_g", "T_g_box", "Q", "Q_box", "t_v", "t_v_centred",
              "omega_c", "omega_c_both"):
        assert math.isfinite(summary[f"{k}_mean"]), k
        assert summary[f"{k}_definition"] == DEFINITIONS[k]
    # each impact for both partners is exactly twice each impact once, sample by sample
    ts = p.history.timeseries
    np.testing.assert_array_equal(ts["omega_c_both"][1:], 2 * ts["omega_c"][1:])
    with h5py.File(tmp_path / "r.h5", "r") as f:
        assert f["timeseries/c_x_box"].attrs["definition"] == DEFINITIONS["c_x_box"]
        assert f["timeseries/c_x"].attrs["definition"] == DEFINITIONS["c_x"]
        # in particle radii: a UDUNITS-valid "1", the long name saying which radius
        assert f["timeseries/t_v_centred"].attrs["units"] == "1"
        assert "particle radii rp" in f["timeseries/t_v_centred"].attrs["long_name"]
        assert (f["summary/omega_c_both_definition"].asstr()[()]
                == DEFINITIONS["omega_c_both"])
        assert "definition" not in f["timeseries/tau"].attrs  # one accepted definition

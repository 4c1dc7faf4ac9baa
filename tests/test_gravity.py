"""Self-gravity refreshed every few steps: REBOUND's tree/basic and the cut-off gravity."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
import rebound

import ringplug
from ringplug import Frequencies, Patch, add_self_gravity
from ringplug._lib import rebound_lib
from ringplug.diagnostics import particle_state
from ringplug.gravity import cutoff_accelerations

G = 6.67430e-11
SATURN = Frequencies(1.9470496655196e-4, 1.9470496655196e-4, nu=1.9470496655196e-4)
rebound_lib.reb_simulation_update_acceleration.argtypes = [ctypes.c_void_p]


def _accelerations(sim: rebound.Simulation) -> np.ndarray:
    """All forces of ``sim`` at its current state (one force evaluation), (N, 3) m/s²."""
    rebound_lib.reb_simulation_update_acceleration(ctypes.addressof(sim))
    return np.array([[p.ax, p.ay, p.az] for p in sim.particles])


def _shear_sim(L: float, Psi: float, t: float, gravity: str = "none") -> rebound.Simulation:
    sim = rebound.Simulation()
    sim.G = G
    sim.root_size = L
    sim.N_root_x = sim.N_root_y = sim.N_root_z = 1
    sim.boundary = "shear"
    sim.OMEGA = -2.0 * Psi / 3.0  # ringplug.attach's convention: 1.5 OMEGA = -Psi
    sim.gravity = gravity
    sim.t = t
    return sim


def _slip(Psi: float, Lx: float, Ly: float, t: float) -> float:
    s = math.fmod(Psi * Lx * t, Ly)
    return s - Ly if s >= Ly / 2 else (s + Ly if s < -Ly / 2 else s)


def _brute_force(pos: np.ndarray, m: np.ndarray, R: float, box: tuple[float, float] | None,
                 slip: float, images: int = 1, inside: bool = True,
                 softening: float = 0.0, y_offsets: dict[int, float] | None = None) -> np.ndarray:
    """sum_j G m_j d/(d^2 + eps^2)^1.5 over explicit images, d = r_j' - r_i, with
    |d| < R (inside) or >= R (not inside).  The image i boxes along x is shifted in y
    by i slip, or by y_offsets[i] (REBOUND's ghost boxes wrap each one differently)."""
    p = pos.copy()
    if box is not None:  # wrap into the box as REBOUND's shear boundary would
        Lx, Ly = box
        sx = np.floor(p[:, 0] / Lx + 0.5)
        p[:, 0] -= sx * Lx
        p[:, 1] -= sx * slip
        p[:, 1] -= Ly * np.floor(p[:, 1] / Ly + 0.5)
        off = y_offsets or {i: i * slip for i in range(-images, images + 1)}
        shifts = [(i * Lx, off[i] + j * Ly) for i in range(-images, images + 1)
                  for j in range(-images, images + 1)]
    else:
        shifts = [(0.0, 0.0)]
    acc = np.zeros_like(p)
    for sx_, sy_ in shifts:
        d = p[None, :, :] + np.array([sx_, sy_, 0.0]) - p[:, None, :]
        r2 = np.einsum("ijk,ijk->ij", d, d)
        keep = (r2 < R * R) if inside else (r2 >= R * R)
        keep &= r2 > 0.0
        w = np.where(keep, G * m[None, :] / np.where(keep, r2 + softening**2, 1.0) ** 1.5, 0.0)
        acc += np.einsum("ij,ijk->ik", w, d)
    return acc


# ------------------------------------------------------------ the cut-off kernel ---


def test_a_pair_feels_exactly_newtons_force_equal_and_opposite() -> None:
    m1, m2, d = 3770.0, 1.3e4, 3.0
    pos = np.array([[-1.0, 0.5, 0.2], [-1.0 + d, 0.5, 0.2]])
    a = cutoff_accelerations(pos, np.array([m1, m2]), 50.0)
    # G m/d^2 along the line of centres, to round-off (a few ulps)
    assert a[0] == pytest.approx([G * m2 / d**2, 0.0, 0.0], rel=1e-15, abs=0.0)
    assert a[1] == pytest.approx([-G * m1 / d**2, 0.0, 0.0], rel=1e-15, abs=0.0)
    assert abs(m1 * a[0, 0] + m2 * a[1, 0]) <= 1e-16 * m1 * abs(a[0, 0])
    # beyond the cut-off: nothing; exactly at it: nothing (the cut-off is |d| < R)
    assert not cutoff_accelerations(pos, np.array([m1, m2]), 2.999).any()
    assert not cutoff_accelerations(pos, np.array([m1, m2]), 3.0).any()
    # Plummer softening: G m d/(d^2 + eps^2)^1.5
    a = cutoff_accelerations(pos, np.array([m1, m2]), 50.0, softening=4.0)
    assert a[0, 0] == pytest.approx(G * m2 * d / (d**2 + 16.0) ** 1.5, rel=1e-15)
    # a pair across the +x face of a sheared box: through the image shifted by the slip
    Lx, Ly, slip = 100.0, 60.0, 17.0
    pos = np.array([[49.0, 20.0, 0.0], [-49.0, 20.0 - slip + 1.0, 0.5]])
    a = cutoff_accelerations(pos, np.array([m1, m2]), 30.0, box=(Lx, Ly), slip=slip)
    d_vec = np.array([2.0, 1.0, 0.5])  # the -x particle's +Lx image (y + slip), from the other
    assert a[0] == pytest.approx(G * m2 * d_vec / np.linalg.norm(d_vec) ** 3, rel=1e-14)
    assert a[1] == pytest.approx(-G * m1 * d_vec / np.linalg.norm(d_vec) ** 3, rel=1e-14)


@pytest.mark.parametrize("Psi", [-1.5 * 1.947e-4, +0.7 * 1.947e-4])
@pytest.mark.parametrize("t", [0.0, 3.3e5])
def test_cutoff_sum_equals_brute_force_over_explicit_images(Psi: float, t: float) -> None:
    # Through a real simulation (boundary shear, slip from sim.t and sim.OMEGA, both
    # signs of Psi), particles crowded near the x faces so many pairs cross them.
    rng = np.random.default_rng(11)
    L, R, n = 80.0, 25.0, 500
    sim = _shear_sim(L, Psi, t)
    x = np.concatenate([rng.uniform(-L / 2, L / 2, n - 200), rng.uniform(L / 2 - R, L / 2, 100),
                        rng.uniform(-L / 2, -L / 2 + R, 100)])
    pos = np.column_stack([x, rng.uniform(-L / 2, L / 2, n), rng.normal(0.0, 3.0, n)])
    m = rng.uniform(1e3, 1e4, n)
    for p, mi in zip(pos, m, strict=True):
        sim.add(m=mi, r=1.0, x=p[0], y=p[1], z=p[2])
    g = add_self_gravity(sim, "cutoff", every=1, cutoff=R)
    assert g.cutoff == R
    got = _accelerations(sim)
    slip = _slip(Psi, L, L, t)
    want = _brute_force(pos, m, R, (L, L), slip)
    scale = np.abs(want).max()
    # Sums of ~250 terms each, in a different order: round-off, 1e-13 of the largest.
    assert np.abs(got - want).max() <= 1e-13 * scale
    if t > 0.0:  # the slip matters: without it the face pairs are wrong
        assert np.abs(_brute_force(pos, m, R, (L, L), 0.0) - want).max() > 1e-3 * scale
    # each pair once, equal and opposite: the total force vanishes to round-off
    assert np.abs((m[:, None] * got).sum(0)).max() <= 1e-14 * np.abs(m[:, None] * got).sum()


def test_cutoff_handles_rectangular_boxes_particles_outside_them_and_no_images() -> None:
    rng = np.random.default_rng(2)
    n, Lx, Ly, R, slip = 300, 120.0, 50.0, 20.0, -11.5
    pos = np.column_stack([rng.uniform(-Lx / 2, Lx / 2, n), rng.uniform(-Ly / 2, Ly / 2, n),
                           rng.normal(0.0, 2.0, n)])
    pos[:20, 0] += np.sign(pos[:20, 0]) * 0.01  # just outside, as in the middle of a step
    m = rng.uniform(1e3, 1e4, n)
    got = cutoff_accelerations(pos, m, R, box=(Lx, Ly), slip=slip)
    want = _brute_force(pos, m, R, (Lx, Ly), slip)
    assert np.abs(got - want).max() <= 1e-13 * np.abs(want).max()
    # without a box: plain pairs closer than R, anywhere (a wide, mostly empty region)
    pos[:50] *= 30.0
    got = cutoff_accelerations(pos, m, R)
    want = _brute_force(pos, m, R, None, 0.0)
    assert np.abs(got - want).max() <= 1e-13 * np.abs(want).max()
    # softened sum
    got = cutoff_accelerations(pos, m, R, softening=0.5)
    want = _brute_force(pos, m, R, None, 0.0, softening=0.5)
    assert np.abs(got - want).max() <= 1e-13 * np.abs(want).max()


def _crowded(rng: np.random.Generator, n: int, xs: tuple[float, float], Ly: float,
             R: float) -> tuple[np.ndarray, np.ndarray]:
    """Particles over x in xs, |y| < Ly/2: a uniform layer, a quarter crowded within R
    of the x and y faces (pairs through every face and corner), a few coincident."""
    x = rng.uniform(*xs, n)
    y = rng.uniform(-Ly / 2, Ly / 2, n)
    k = n // 8
    x[:k] = xs[1] - rng.uniform(0.0, R, k)
    x[k:2 * k] = xs[0] + rng.uniform(0.0, R, k)
    y[2 * k:3 * k] = Ly / 2 - rng.uniform(0.0, R, k)
    y[3 * k:4 * k] = -Ly / 2 + rng.uniform(0.0, R, k)
    pos = np.column_stack([x, y, rng.normal(0.0, 2.0, n)])
    pos[-3:] = pos[-6:-3]   # coincident pairs: no force between them
    return pos, rng.uniform(1e3, 1e4, n)


# (n, Lx, Ly, particles' x range, R): a dense square box whose cut-off is almost half
# of it (the finest cells), a dilute one (the coarsest), one between, and a long box
# whose particles fill a strip (the grid covers the strip; many strips for threads).
_CUTOFF_SCENES = {
    "dense": (1500, 100.0, 100.0, (-50.0, 50.0), 49.0),
    "dilute": (1500, 100.0, 100.0, (-50.0, 50.0), 12.0),
    "between": (1500, 100.0, 100.0, (-50.0, 50.0), 21.0),
    "wide": (1600, 400.0, 60.0, (-200.0, 200.0), 25.0),
    "strip": (1200, 400.0, 100.0, (-60.0, 40.0), 30.0),
}


@pytest.mark.parametrize("scene", list(_CUTOFF_SCENES))
def test_every_cutoff_kernel_and_thread_count_gives_the_direct_sum_with_one_set_of_bits(
        scene: str) -> None:
    """The cell grid's windows keep exactly the pairs closer than R: each kernel this
    CPU runs (the build's own SSE2 and, where the CPU has it, the AVX2 copy chosen at
    run time) with 1 and 2 threads equals the O(N^2) sum over the minimum images, and
    all of them give the same bits (the sums' order is fixed by the grid alone)."""
    from ringplug.gravity import _cutoff_accelerations, _cutoff_kernels

    n, Lx, Ly, xs, R = _CUTOFF_SCENES[scene]
    rng = np.random.default_rng(21)
    pos, m = _crowded(rng, n, xs, Ly, R)
    slip = -0.37 * Ly
    want = _brute_force(pos, m, R, (Lx, Ly), slip)
    got = {(k, t): _cutoff_accelerations(pos, m, R, G=G, box=(Lx, Ly), slip=slip,
                                         threads=t, kernel=k)
           for k in _cutoff_kernels() for t in (1, 2)}
    ref = got["base", 1]
    # sums of up to ~1000 terms in another order than the direct sum's: round-off
    assert np.abs(ref - want).max() <= 1e-13 * np.abs(want).max()
    for key, a in got.items():
        assert np.array_equal(a.view(np.int64), ref.view(np.int64)), key
    best = _cutoff_accelerations(pos, m, R, G=G, box=(Lx, Ly), slip=slip)
    assert np.array_equal(best.view(np.int64), ref.view(np.int64))
    # without images: the plain pairs closer than R (the grid then spans the extent)
    free = {k: _cutoff_accelerations(pos, m, R, G=G, threads=2, kernel=k)
            for k in _cutoff_kernels()}
    want = _brute_force(pos, m, R, None, 0.0)
    assert np.abs(free["base"] - want).max() <= 1e-13 * np.abs(want).max()
    assert all(np.array_equal(a.view(np.int64), free["base"].view(np.int64))
               for a in free.values())


def test_cutoff_kernel_choice_is_checked() -> None:
    from ringplug.gravity import _cutoff_accelerations, _cutoff_kernels

    pos, m = np.zeros((2, 3)), np.ones(2)
    pos[1, 0] = 1.0
    with pytest.raises(ValueError, match="kernel must be one of"):
        _cutoff_accelerations(pos, m, 5.0, kernel="avx512")
    with pytest.raises(ValueError, match="threads"):
        cutoff_accelerations(pos, m, 5.0, threads=-1)
    if "avx2" not in _cutoff_kernels():
        with pytest.raises(ValueError, match="cannot run on this machine"):
            _cutoff_accelerations(pos, m, 5.0, kernel="avx2")


def test_cutoff_gravity_of_boundary_none_and_periodic_simulations() -> None:
    rng = np.random.default_rng(5)
    for boundary in ("none", "periodic"):
        sim = rebound.Simulation()
        sim.G = G
        sim.root_size = 60.0
        sim.boundary = boundary
        pos = rng.uniform(-30.0, 30.0, (200, 3)) * np.array([1.0, 1.0, 0.1])
        m = rng.uniform(1e3, 1e4, 200)
        for p, mi in zip(pos, m, strict=True):
            sim.add(m=mi, r=1.0, x=p[0], y=p[1], z=p[2])
        add_self_gravity(sim, "cutoff", every=1, cutoff=20.0)
        box = (60.0, 60.0) if boundary == "periodic" else None
        want = _brute_force(pos, m, 20.0, box, 0.0)
        assert np.abs(_accelerations(sim) - want).max() <= 1e-13 * np.abs(want).max()


def test_total_momentum_is_conserved_to_round_off_with_cutoff_gravity() -> None:
    # No Hill terms: a periodic box of self-gravitating particles, leapfrog.
    rng = np.random.default_rng(8)
    sim = rebound.Simulation()
    sim.G = G
    sim.root_size = 100.0
    sim.boundary = "periodic"
    sim.integrator = "leapfrog"
    sim.dt = 20.0
    for _ in range(400):
        x, y = rng.uniform(-50.0, 50.0, 2)
        sim.add(m=3770.0, r=1.0, x=x, y=y, z=rng.normal(0.0, 1.0),
                vx=rng.normal(0.0, 1e-3), vy=rng.normal(0.0, 1e-3), vz=rng.normal(0.0, 1e-3))
    add_self_gravity(sim, "cutoff", every=1, cutoff=40.0, softening=1.0)
    s0 = particle_state(sim)
    P0 = np.array([np.sum(s0.m * v) for v in (s0.vx, s0.vy, s0.vz)])
    sim.steps(2000)  # ~ 1.6 free-fall times of the layer: particles move and clump
    s1 = particle_state(sim)
    P1 = np.array([np.sum(s1.m * v) for v in (s1.vx, s1.vy, s1.vz)])
    scale = np.sum(s1.m * np.sqrt(s1.vx**2 + s1.vy**2 + s1.vz**2))
    assert np.abs(s1.vx - s0.vx).max() > 1e-4  # gravity did something
    # 2000 steps x round-off of sums of 400 momenta
    assert np.abs(P1 - P0).max() <= 1e-13 * scale


def test_u_and_w_stay_at_round_off_in_a_self_gravitating_patch_with_contacts() -> None:
    # The paper's invariants (Sec. 2.3.2): pairwise symmetric contacts and cut-off
    # gravity keep u = w = 0 at round-off; measured ~1e-17 m/s after 6 orbits (tree
    # gravity drifts to ~5e-7 m/s in the same patch).
    p = Patch(box_x=100.0, box_y=100.0, tau0=0.2, seed=4, gravity="cutoff")
    assert p.gravity.module == "cutoff" and p.gravity.cutoff == 50.0
    sim, f = p.sim, p.frequencies
    n_orbit = round(p.period / sim.dt / 50) * 50
    worst = 0.0
    for _ in range(6):
        sim.steps(n_orbit)
        s = particle_state(sim)
        M = s.m.sum()
        u = np.sum(s.m * s.vx) / M
        w = np.sum(s.m * (s.vy - f.Psi * s.x)) / M
        worst = max(worst, abs(u), abs(w))
    assert p.contacts.impacts > 10_000 and p.gravity.refreshes == 6 * n_orbit // 50
    assert worst < 1e-13  # m/s; velocities ~1e-3 m/s, round-off of sums of 637 terms


def test_cutoff_gravity_runs_with_positive_shear_rate_where_the_tree_is_refused() -> None:
    freqs = Frequencies(2e-4, 2.2 * 2e-4, nu=2e-4)  # kappa > 2 Omega: Psi > 0
    assert freqs.Psi > 0
    with pytest.raises(ValueError, match="Psi > 0"):
        Patch(box_x=100.0, box_y=100.0, tau0=0.2, frequencies=[2e-4, 4.4e-4, 2e-4],
              gravity="tree")
    p = Patch(box_x=100.0, box_y=100.0, tau0=0.2, frequencies=[2e-4, 4.4e-4, 2e-4],
              gravity="cutoff", gravity_every=10)
    assert p.sim.OMEGA < 0
    # The patch's field at a late time equals the brute-force sum over explicit images.
    p.sim.steps(8_000)
    s = particle_state(p.sim)
    assert np.isfinite(s.x).all()
    pos = np.column_stack([s.x, s.y, s.z])
    slip = _slip(freqs.Psi, 100.0, 100.0, p.sim.t)
    assert abs(slip) > 1.0
    want = _brute_force(pos, s.m, 50.0, (100.0, 100.0), slip)
    got = cutoff_accelerations(pos, s.m, 50.0, G=p.sim.G, box=(100.0, 100.0), slip=slip)
    assert np.abs(got - want).max() <= 1e-13 * np.abs(want).max()
    M = s.m.sum()
    assert abs(np.sum(s.m * s.vx) / M) < 1e-13
    assert abs(np.sum(s.m * (s.vy - freqs.Psi * s.x)) / M) < 1e-13


def test_tree_and_cutoff_gravity_agree_within_what_the_cutoff_omits() -> None:
    # A dense patch (tau = 0.5, 100 x 100 m, N = 1592, cut-off 50 m = half the box).
    # Measured: rms |a| = 1.45e-7 m/s^2; tree - cutoff rms 1.94e-8 (13 %), equal to the
    # omitted part (basic - cutoff) 2.02e-8 up to the tree's own error (tree - basic
    # 2.1e-9, 1.5 %).  Most of what is omitted is smooth: the vertical pull of the
    # sheet beyond R (~ -4.1e-9 s^-2 z; 2 pi G sigma/R = 5.0e-9 s^-2) and a field
    # linear in x and y from where REBOUND's 5 x 5 ghost boxes end (not physics).
    # Without those linear parts basic and cutoff differ by 0.9 % of |a|, tree and
    # cutoff by 1.4 % (the tree's own error).
    L, R = 100.0, 50.0
    p = Patch(box_x=L, box_y=L, tau0=0.5, seed=7, z0=3.0)
    s = particle_state(p.sim)
    t = 12345.0
    pos = np.column_stack([s.x, s.y, s.z])

    def rebound_gravity(module: str) -> np.ndarray:
        sim = _shear_sim(L, p.frequencies.Psi, t, gravity=module)
        sim.N_ghost_x = sim.N_ghost_y = 2
        sim.opening_angle2 = 0.25
        for q, mi in zip(pos, s.m, strict=True):
            sim.add(m=mi, r=1.0, x=q[0], y=q[1], z=q[2])
        return _accelerations(sim)

    tree, basic = rebound_gravity("tree"), rebound_gravity("basic")
    cut = cutoff_accelerations(pos, s.m, R, G=G, box=(L, L), slip=_slip(p.frequencies.Psi, L, L, t))

    def rms(a: np.ndarray) -> float:
        return float(np.sqrt((a**2).sum(axis=1).mean()))

    scale = rms(tree)
    assert scale == pytest.approx(1.45e-7, rel=0.02)
    # What the cut-off omits, summed independently: pairs at >= R over REBOUND's 5 x 5
    # ghost boxes (y offsets as reb_boundary_get_ghostbox computes them).
    def ghost_y(i: int) -> float:
        vy = i * p.frequencies.Psi * L
        if i == 0:
            return 0.0
        if i > 0:
            return math.fmod(vy * t - L / 2, L) + L / 2
        return math.fmod(vy * t + L / 2, L) - L / 2

    far = _brute_force(pos, s.m, R, (L, L), 0.0, images=2, inside=False,
                       y_offsets={i: ghost_y(i) for i in range(-2, 3)})
    assert np.abs(basic - cut - far).max() <= 1e-12 * scale
    assert rms(tree - basic) < 0.02 * scale
    assert rms(tree - cut) == pytest.approx(rms(far), rel=0.1)
    assert 0.1 * scale < rms(tree - cut) < 0.2 * scale
    # Remove the smooth omitted field (linear in x, y, z) from the differences: what
    # is left is the far field of the density fluctuations (0.9 %), plus for the tree
    # its own error (1.4 % in all).
    def detrended(a: np.ndarray) -> np.ndarray:
        a = a.copy()
        for k, q in enumerate((s.x, s.y, s.z)):
            a[:, k] -= np.polyval(np.polyfit(q, a[:, k], 1), q)
        return a

    assert rms(detrended(basic - cut)) < 0.012 * scale
    assert rms(detrended(tree - cut)) < 0.02 * scale


def test_cutoff_larger_than_half_the_box_is_refused() -> None:
    sim = _shear_sim(100.0, -1.5 * 1.947e-4, 0.0)
    sim.N_root_x = 3  # 300 x 100 m
    sim.add(m=1.0, r=1.0)
    for R in (50.000001, 120.0):
        with pytest.raises(ValueError, match="larger than half the box.*minimum-image"):
            add_self_gravity(sim, "cutoff", cutoff=R)
    add_self_gravity(sim, "cutoff", cutoff=50.0)  # exactly half of Ly: allowed
    with pytest.raises(ValueError, match="larger than half the box"):
        cutoff_accelerations(np.zeros((2, 3)), np.ones(2), 31.0, box=(100.0, 60.0))
    # the patch: default 50 rp fits the paper's boxes; a too large one is refused
    with pytest.raises(ValueError, match="gravity_cutoff = 60 m is larger than half the box"):
        Patch(box_x=100.0, box_y=100.0, N=10, gravity="cutoff", gravity_cutoff=60.0)
    with pytest.raises(ValueError, match="gravity_cutoff"):
        Patch(box_x=100.0, box_y=100.0, N=10, gravity="cutoff", gravity_cutoff=-1.0)
    with pytest.raises(ValueError, match="gravity_cutoff"):
        Patch(box_x=100.0, box_y=100.0, N=10, gravity="tree", gravity_cutoff=math.inf)


def test_cutoff_bad_input_is_refused() -> None:
    sim = _shear_sim(100.0, -1e-4, 0.0)
    with pytest.raises(ValueError, match="no default"):
        add_self_gravity(sim, "cutoff")
    sim.add(m=1.0, r=1.0)
    with pytest.raises(ValueError, match="cutoff must be finite and > 0"):
        add_self_gravity(sim, "cutoff", cutoff=0.0)
    with pytest.raises(ValueError, match="softening must be finite and >= 0"):
        add_self_gravity(sim, "cutoff", cutoff=10.0, softening=-1.0)
    with pytest.raises(TypeError, match="cutoff must be a real number"):
        add_self_gravity(sim, "cutoff", cutoff="10")
    with pytest.raises(ValueError, match="belong to module='cutoff'"):
        add_self_gravity(sim, "tree", cutoff=10.0)
    with pytest.raises(ValueError, match=r"positions must be \(N, 3\)"):
        cutoff_accelerations(np.zeros((3, 2)), np.ones(3), 1.0)
    with pytest.raises(ValueError, match="non-finite"):
        cutoff_accelerations(np.array([[np.nan, 0.0, 0.0], [1.0, 0.0, 0.0]]), np.ones(2), 5.0)
    g = add_self_gravity(sim, "cutoff", cutoff=10.0)  # default cut-off 50 rp = 50 m here
    assert "cutoff=10 m" in repr(g)
    with pytest.raises(ValueError, match="already added"):
        add_self_gravity(sim, "cutoff", cutoff=10.0)
    # the box shrinks after set-up: the C side stops the run with an error, no abort
    sim.root_size = 15.0
    sim.dt = 1.0
    with pytest.raises(RuntimeError, match="larger than half the box"):
        sim.steps(1)


def test_patch_default_cutoff_is_50_particle_radii() -> None:
    p = Patch(box_x=300.0, box_y=300.0, N=50, radius=1.5, gravity="cutoff")
    assert p.gravity.cutoff == 75.0 and p.gravity_cutoff == 75.0
    assert "gravity_cutoff" not in p.config.to_toml()  # unset: the default
    q = Patch(box_x=300.0, box_y=300.0, N=50, gravity="cutoff", gravity_cutoff=30.0)
    assert q.gravity.cutoff == 30.0
    assert "gravity_cutoff = 30.0" in q.config.to_toml()
    m = q.measure()  # the gravitational stress within the same cut-off
    assert np.isfinite(m["nu_grav"]) and np.isfinite(m["p_z_grav"])


# ------------------------------------------------ REBOUND's modules, refreshed ---


def _ghill_patch(gravity: str, n: int = 300, seed: int = 3) -> rebound.Simulation:
    rng = np.random.default_rng(seed)
    L = 60.0
    sim = _shear_sim(L, SATURN.Psi, 0.0, gravity=gravity)
    sim.dt = 2.5
    sim.N_ghost_x = sim.N_ghost_y = 1
    sim.opening_angle2 = 0.25
    for _ in range(n):
        x, y = rng.uniform(-L / 2, L / 2, 2)
        sim.add(m=3770.0, r=1.0, x=x, y=y, z=rng.normal(0.0, 2.0), vx=rng.normal(0.0, 1e-3),
                vy=SATURN.Psi * x + rng.normal(0.0, 1e-3), vz=rng.normal(0.0, 1e-3))
    ringplug.attach(sim, SATURN, "ghill", rebound_gravity=True)
    return sim


def test_tree_refreshed_every_step_equals_rebounds_own_tree_bit_for_bit() -> None:
    own = _ghill_patch("tree")
    ours = _ghill_patch("none")
    g = add_self_gravity(ours, "tree", every=1, opening_angle=0.5, ghost_boxes=(1, 1))
    assert ours.gravity == "none"
    for _ in range(5):
        own.steps(40)
        ours.steps(40)
        a, b = particle_state(own), particle_state(ours)
        for q in ("x", "y", "z", "vx", "vy", "vz"):
            assert np.array_equal(getattr(a, q), getattr(b, q)), q
    assert g.refreshes == 200
    assert np.abs(particle_state(own).vz).max() > 0  # something moved


def test_basic_refreshed_every_step_equals_rebounds_own_direct_sum() -> None:
    own = _ghill_patch("basic", n=120)
    ours = _ghill_patch("none", n=120)
    add_self_gravity(ours, "basic", every=1, ghost_boxes=(1, 1))
    own.steps(50)
    ours.steps(50)
    assert np.array_equal(particle_state(own).x, particle_state(ours).x)


@pytest.mark.parametrize("module", ["tree", "cutoff"])
def test_refreshes_happen_at_multiples_of_every_and_the_cache_is_reused(module: str) -> None:
    sim = _ghill_patch("none", n=100)
    kw = {"cutoff": 25.0} if module == "cutoff" else {}
    g = add_self_gravity(sim, module, every=7, **kw)
    assert g.refreshes == 0
    sim.steps(1)
    assert g.refreshes == 1  # step 0
    sim.steps(22)
    assert g.refreshes == 4  # steps 0, 7, 14, 21
    # between refreshes the cached field is reused: a run refreshing every step differs
    ref = _ghill_patch("none", n=100)
    gr = add_self_gravity(ref, module, every=1, **kw)
    ref.steps(23)
    assert gr.refreshes == 23
    assert not np.array_equal(particle_state(ref).x, particle_state(sim).x)
    # rk4 evaluates forces four times per step; a refresh still happens once per due step
    rk = _rk4_patch(100)
    g4 = add_self_gravity(rk, module, every=7, **kw)
    rk.steps(23)
    assert g4.refreshes == 4


def _rk4_patch(n: int) -> rebound.Simulation:
    rng = np.random.default_rng(3)
    L = 60.0
    sim = _shear_sim(L, SATURN.Psi, 0.0)
    sim.dt = 2.5
    for _ in range(n):
        x, y = rng.uniform(-L / 2, L / 2, 2)
        sim.add(m=3770.0, r=1.0, x=x, y=y, z=rng.normal(0.0, 2.0), vy=SATURN.Psi * x)
    ringplug.attach(sim, SATURN, "rk4")
    return sim


def test_refreshed_gravity_bad_input_is_refused() -> None:
    sim = _ghill_patch("none", n=10)
    for kw, words in (
        ({"module": "fmm"}, "module must be one of"),
        ({"every": 0}, "every must be an integer >= 1"),
        ({"every": 2.5}, "every must be an integer >= 1"),
        ({"every": True}, "every must be an integer >= 1"),
        ({"opening_angle": 0.0}, "opening_angle"),
        ({"opening_angle": 2.0}, "opening_angle"),
        ({"ghost_boxes": (1, -1)}, "ghost_boxes"),
    ):
        with pytest.raises(ValueError, match=words):
            add_self_gravity(sim, **kw)
    add_self_gravity(sim, "tree")
    with pytest.raises(ValueError, match="already added"):
        add_self_gravity(sim, "basic")
    psi_pos = _shear_sim(60.0, +1e-4, 0.0)
    with pytest.raises(ValueError, match="Psi > 0"):
        add_self_gravity(psi_pos, "tree")
    add_self_gravity(psi_pos, "tree", ghost_boxes=(0, 0))  # no ghost boxes: allowed
    with pytest.raises(ValueError, match="gravity must be"):
        Patch(N=10, box_x=100.0, box_y=100.0, gravity="pm")

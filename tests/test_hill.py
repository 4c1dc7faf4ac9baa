"""The generalised Hill equations: exact drift, RK4, Hill force, shear boundary, invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rebound
import reboundx

import ringplug
from ringplug._lib import ReboundVersionError, check_versions

# Saturn-like ring at 100,000 km: Omega ~ 1.95e-4 rad/s.  Three distinct frequencies.
OMEGA = 1.947e-4
FREQS_DISTINCT = ringplug.Frequencies(OMEGA, 0.83 * OMEGA, 1.21 * OMEGA)


def analytic(freqs: ringplug.Frequencies, state: np.ndarray, t: float | np.ndarray) -> np.ndarray:
    """Closed-form solution of the free Hill equations (paper eq. 8), unwrapped.

    state: (..., 6) array of x, y, z, vx, vy, vz at t = 0.  Written independently of
    the integrator's flow (explicit epicycle phase, no composition over steps).
    """
    Om, k, n2 = freqs.Omega, freqs.kappa, freqs.nu2
    x, y, z, vx, vy, vz = np.moveaxis(np.asarray(state, dtype=float), -1, 0)
    C = vy + 2 * Om * x
    xg = 2 * Om * C / k**2  # guiding-centre radius
    A = x - xg
    out = np.empty(np.broadcast(x, t).shape + (6,))
    kt = k * t
    out[..., 0] = xg + A * np.cos(kt) + vx / k * np.sin(kt)
    out[..., 3] = -A * k * np.sin(kt) + vx * np.cos(kt)
    out[..., 4] = C - 2 * Om * out[..., 0]
    out[..., 1] = (y + (C - 2 * Om * xg) * t
                   - 2 * Om * (A * np.sin(kt) / k + vx * (1 - np.cos(kt)) / k**2))
    if n2 > 0:
        nu = math.sqrt(n2)
        out[..., 2] = z * np.cos(nu * t) + vz / nu * np.sin(nu * t)
        out[..., 5] = -z * nu * np.sin(nu * t) + vz * np.cos(nu * t)
    else:
        mu = math.sqrt(-n2)
        out[..., 2] = z * np.cosh(mu * t) + vz / mu * np.sinh(mu * t)
        out[..., 5] = z * mu * np.sinh(mu * t) + vz * np.cosh(mu * t)
    return out


def state_of(sim: rebound.Simulation) -> np.ndarray:
    xyz = np.empty((sim.N, 3))
    vxyz = np.empty((sim.N, 3))
    sim.serialize_particle_data(xyz=xyz, vxvyvz=vxyz)  # needs C-contiguous buffers
    return np.hstack([xyz, vxyz])


def new_sim(states: np.ndarray, boundary: str = "none", box: float | None = None,
            mass: float = 1.0) -> rebound.Simulation:
    sim = rebound.Simulation()
    sim.G = 6.67430e-11
    sim.gravity = "none"
    if box is not None:
        sim.root_size = box  # REBOUND 5.2: box = root_size x N_root_x/y/z (1 each)
    sim.boundary = boundary
    for s in np.atleast_2d(states):
        sim.add(m=mass, r=0.5, x=s[0], y=s[1], z=s[2], vx=s[3], vy=s[4], vz=s[5])
    return sim


def rel_err(num: np.ndarray, ref: np.ndarray) -> float:
    """Worst of the position and velocity errors, each relative to its own norm."""
    ep = np.linalg.norm(num[..., :3] - ref[..., :3]) / np.linalg.norm(ref[..., :3])
    ev = np.linalg.norm(num[..., 3:] - ref[..., 3:]) / np.linalg.norm(ref[..., 3:])
    return max(ep, ev)


ONE_PARTICLE = np.array([12.0, -3.0, 0.7, 1.3e-3, -2.1e-3, 4e-4])


@pytest.mark.parametrize("dt_over_epicycle", [0.013, 0.1, 0.37, 1.0, 2.71])
def test_free_particle_follows_exact_epicycle_at_any_step(dt_over_epicycle: float) -> None:
    # Steps up to 2.7 epicycle periods: the exact drift makes step size irrelevant.
    f = FREQS_DISTINCT
    dt = dt_over_epicycle * 2 * math.pi / f.kappa
    n_steps = math.ceil(100 * f.period / dt)  # at least 100 orbits
    sim = new_sim(ONE_PARTICLE)
    ringplug.attach(sim, f)
    sim.dt = dt
    sim.steps(n_steps)
    err = rel_err(state_of(sim)[0], analytic(f, ONE_PARTICLE, sim.t))
    print(f"dt = {dt_over_epicycle} epicycles, {n_steps} steps: relative error {err:.2e}")
    # Round-off only: each step costs ~1e-16 relative, and the secular y grows
    # linearly; 1e-9 leaves room for 1e5 steps of accumulated rounding.
    assert err < 1e-9


def test_vertically_unstable_plane_follows_cosh_flow() -> None:
    f = ringplug.Frequencies(OMEGA, 0.9 * OMEGA, nu2=-(0.05 * OMEGA) ** 2)
    sim = new_sim(ONE_PARTICLE)
    ringplug.attach(sim, f)
    sim.dt = 900.0
    sim.steps(3000)  # 43 orbits: z grows by e^(0.05*2*pi*43) ~ 7e5
    err = rel_err(state_of(sim)[0], analytic(f, ONE_PARTICLE, sim.t))
    assert err < 1e-9  # round-off, as above


def random_patch(n: int, box: float, seed: int, Psi: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    s = np.empty((n, 6))
    s[:, 0] = rng.uniform(-box / 2, box / 2, n)
    s[:, 1] = rng.uniform(-box / 2, box / 2, n)
    s[:, 2] = rng.normal(0, 1.0, n)
    s[:, 3:] = rng.normal(0, 5e-3, (n, 3))
    s[:, 4] += Psi * s[:, 0]
    return s


@pytest.mark.parametrize("nu_factor", [1.0, 1.37])
def test_ghill_reproduces_rebound_sei_step_for_step(nu_factor: float) -> None:
    # kappa = Omega (Keplerian); nu = Omega, or nu != Omega with sei's OMEGAZ.
    box = 100.0
    f = ringplug.Frequencies(OMEGA, OMEGA, nu_factor * OMEGA)
    states = random_patch(200, box, seed=1, Psi=f.Psi)
    ours = new_sim(states, "shear", box)
    ringplug.attach(ours, f)
    ref = new_sim(states, "shear", box)
    ref.integrator = "sei"
    ref.OMEGA = OMEGA
    ref.OMEGAZ = nu_factor * OMEGA
    assert ours.OMEGA == pytest.approx(ref.OMEGA, rel=1e-15)
    worst = 0.0
    for sim in (ours, ref):
        sim.dt = 0.01 * f.period
    for _ in range(500):  # 5 orbits, hundreds of boundary crossings
        ours.steps(1)
        ref.steps(1)
        a, b = state_of(ours), state_of(ref)
        dpos = np.abs(a[:, :3] - b[:, :3]).max() / box
        dvel = np.abs(a[:, 3:] - b[:, 3:]).max() / (OMEGA * box)
        worst = max(worst, dpos, dvel)
    print(f"ghill vs sei worst difference {worst:.2e} (box / Omega*box units)")
    # sei rotates the epicycle with three shears, ghill with sin/cos: the two agree
    # to round-off per step; 1e-10 allows 500 steps of accumulated rounding.
    assert worst < 1e-10


def test_rk4_converges_at_fourth_order() -> None:
    f = FREQS_DISTINCT
    T = 10 * f.period
    errors = []
    dts = [f.period / 40, f.period / 80, f.period / 160]
    for dt in dts:
        sim = new_sim(ONE_PARTICLE)
        ringplug.attach(sim, f, "rk4")
        sim.dt = dt
        sim.steps(round(T / dt))
        errors.append(rel_err(state_of(sim)[0], analytic(f, ONE_PARTICLE, sim.t)))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    print(f"rk4 errors {errors}, measured orders {orders}")
    # Classical RK4: global error ~ dt^4; at these step sizes the asymptotic regime is
    # reached, so halving dt must gain a factor 2^4 within +-0.3 in the exponent.
    for p in orders:
        assert 3.7 < p < 4.3


def test_ias15_with_hill_force_matches_analytic_solution() -> None:
    f = FREQS_DISTINCT
    sim = new_sim(ONE_PARTICLE)
    ringplug.attach(sim, f, "ias15")
    sim.integrate(100 * f.period)
    err = rel_err(state_of(sim)[0], analytic(f, ONE_PARTICLE, sim.t))
    print(f"ias15 + Hill force after 100 orbits: relative error {err:.2e}")
    assert err < 1e-9  # IAS15 is accurate to machine precision per step


def test_bs_with_hill_force_matches_analytic_solution() -> None:
    f = FREQS_DISTINCT
    sim = new_sim(ONE_PARTICLE)
    ringplug.attach(sim, f, "bs")
    sim.integrate(100 * f.period)
    err = rel_err(state_of(sim)[0], analytic(f, ONE_PARTICLE, sim.t))
    print(f"bs + Hill force after 100 orbits: relative error {err:.2e}")
    assert err < 1e-8  # Gragg-Bulirsch-Stoer at its default tolerances (1e-9 per step)


def test_attach_reads_integrator_names_without_regard_to_case() -> None:
    sim = new_sim(ONE_PARTICLE)
    ringplug.attach(sim, FREQS_DISTINCT, "BS")   # as REBOUND's sim.integrator = "BS"
    assert str(sim.integrator) == "bs"
    sim.integrate(FREQS_DISTINCT.period)
    err = rel_err(state_of(sim)[0], analytic(FREQS_DISTINCT, ONE_PARTICLE, sim.t))
    assert err < 1e-8


def test_leapfrog_with_hill_force_is_refused() -> None:
    # Leapfrog takes the velocity-dependent Coriolis term at the start-of-step
    # velocity: the epicycles grow exponentially (tests/test_reboundx.py shows it).
    sim = new_sim(ONE_PARTICLE)
    with pytest.raises(ValueError, match="start-of-step velocity"):
        ringplug.attach(sim, FREQS_DISTINCT, "leapfrog")


def test_hill_force_composes_with_reboundx_effect() -> None:
    # A constant radial acceleration g (a REBOUNDx force added before ringplug's)
    # moves the epicycle centre to x_c = (2 Omega C + g)/kappa^2: with C = 0 the
    # particle oscillates as x = g/kappa^2 + A cos(kappa t), only if both forces act.
    f = FREQS_DISTINCT
    g, A = 1e-7, 1.0
    xc = g / f.kappa**2
    sim = new_sim(np.array([xc + A, 0, 0, 0, -2 * f.Omega * (xc + A), 0]))
    rebx = reboundx.Extras(sim)
    push = rebx.create_force("push")
    push.force_type = "pos"

    def accel(simp, force, particles, n):  # Python is fine in a test, not in the package
        for i in range(n):
            particles[i].ax += g

    push.update_accelerations = accel
    rebx.add_force(push)
    ringplug.attach(sim, f, "ias15")
    sim.integrate(3.3 * f.period)
    expected = xc + A * math.cos(f.kappa * sim.t)
    assert sim.particles[0].x == pytest.approx(expected, rel=1e-9)  # IAS15: machine precision


@pytest.mark.parametrize("kappa_factor", [0.83, 2.0, 2.5])  # Psi < 0, Psi = 0, Psi > 0
@pytest.mark.parametrize("integrator", ["ghill", "ias15"])
def test_shear_periodic_images_match_unwrapped_analytic(kappa_factor: float,
                                                        integrator: str) -> None:
    f = ringplug.Frequencies(OMEGA, kappa_factor * OMEGA, 1.1 * OMEGA)
    box = 50.0
    states = random_patch(300, box, seed=7, Psi=f.Psi)
    states[:, 3] *= 20  # large epicycles: many crossings of the x faces
    sim = new_sim(states, "shear", box)
    ringplug.attach(sim, f, integrator)
    # Not a whole number of orbits: after 100 orbits with kappa = 0.83 Omega every
    # epicycle would be back at its start and no particle outside the box.
    if integrator == "ghill":
        sim.dt = f.period / 7
        sim.steps(7 * 100 + 3)
    else:
        sim.integrate(3.4 * f.period)
    num = state_of(sim)
    ref = analytic(f, states, sim.t)
    n = np.round((ref[:, 0] - num[:, 0]) / box)
    assert (n != 0).sum() > 50, "the test needs particles that crossed the x faces"
    x = ref[:, 0] - n * box
    y = ref[:, 1] - n * f.Psi * box * sim.t
    vy = ref[:, 4] - n * f.Psi * box
    dy = (num[:, 1] - y + box / 2) % box - box / 2  # compare y modulo the box
    errs = {  # positions relative to the box, velocities to Omega * box
        "x": np.abs(num[:, 0] - x).max() / box,
        "y": np.abs(dy).max() / box,
        "vy": np.abs(num[:, 4] - vy).max() / (f.Omega * box),
        "vx": np.abs(num[:, 3] - ref[:, 3]).max() / (f.Omega * box),
    }
    print(integrator, kappa_factor, errs)
    # The slip n*Psi*L*t reaches ~1e5 box lengths times rounding 1e-16: round-off
    # only, so 1e-9 of the box.
    assert max(errs.values()) < 1e-9


def com_invariants(sim: rebound.Simulation, f: ringplug.Frequencies) -> tuple[float, float]:
    s = state_of(sim)
    m = np.array([p.m for p in sim.particles])
    u = np.sum(m * s[:, 3]) / m.sum()
    w = np.sum(m * (s[:, 4] - f.Psi * s[:, 0])) / m.sum()
    return u, w


@pytest.mark.parametrize("integrator", ["ghill", "rk4"])
def test_centre_of_mass_at_rest_stays_at_rest(integrator: str) -> None:
    f = FREQS_DISTINCT
    box = 60.0
    states = random_patch(400, box, seed=3, Psi=f.Psi)
    states[:, 3] -= states[:, 3].mean()
    states[:, 4] -= (states[:, 4] - f.Psi * states[:, 0]).mean()
    sim = new_sim(states, "shear", box)
    ringplug.attach(sim, f, integrator)
    sim.dt = f.period / 50
    worst = 0.0
    for _ in range(20):
        sim.steps(250)  # 100 orbits in all
        worst = max(worst, *np.abs(com_invariants(sim, f)))
    print(f"{integrator}: max |u|, |w| = {worst:.2e} m/s")
    # Velocities are ~5e-3 m/s; the means of 400 of them round at ~1e-18 m/s.
    assert worst < 1e-13


def test_centre_of_mass_epicycle_invariant_is_conserved() -> None:
    f = FREQS_DISTINCT
    box = 60.0
    states = random_patch(400, box, seed=4, Psi=f.Psi)
    sim = new_sim(states, "shear", box)
    ringplug.attach(sim, f)
    sim.dt = f.period / 50
    u, w = com_invariants(sim, f)
    I0 = u**2 + (4 * f.Omega**2 / f.kappa**2) * w**2
    assert abs(u) > 1e-5 and abs(w) > 1e-5
    sim.steps(5000)
    u, w = com_invariants(sim, f)
    I1 = u**2 + (4 * f.Omega**2 / f.kappa**2) * w**2
    assert abs(I1 / I0 - 1) < 1e-10  # round-off over 5000 steps


def test_frequencies_are_visible_and_settable_on_the_integrator() -> None:
    sim = new_sim(ONE_PARTICLE, boundary="shear", box=1000.0)
    terms = ringplug.attach(sim, FREQS_DISTINCT)
    assert sim.integrator.Omega == FREQS_DISTINCT.Omega
    assert sim.integrator.kappa == FREQS_DISTINCT.kappa
    assert sim.integrator.nu2 == FREQS_DISTINCT.nu2
    new = ringplug.Frequencies.keplerian(2 * OMEGA)
    terms.frequencies = new
    assert sim.integrator.Omega == 2 * OMEGA
    assert sim.OMEGA == pytest.approx(2 * OMEGA)  # -2 Psi / 3 with Psi = -1.5 Omega
    sim.steps(2)                                   # the handle keeps the shear rate
    sim.integrator.kappa = 3 * OMEGA
    assert terms.frequencies.kappa == 3 * OMEGA
    # on the integrator alone, the boundary's shear rate is left behind: stopped
    with pytest.raises(RuntimeError, match="sim.OMEGA = .* is not -2 Psi/3"):
        sim.steps(1)
    terms.frequencies = terms.frequencies          # through the handle: both set
    sim.steps(2)
    assert sim.steps_done == 4


def test_shear_rate_parameters() -> None:
    f = ringplug.Frequencies(2.0, 3.0, 1.0)
    assert f.Psi == (9.0 - 16.0) / 4.0
    assert f.xi == 9.0 - 12.0
    assert ringplug.Frequencies.keplerian(1.0).Psi == -1.5


@pytest.mark.parametrize(
    "args, kwargs, exc, words",
    [
        (("1", 1.0, 1.0), {}, TypeError, "Omega"),
        ((math.nan, 1.0, 1.0), {}, ValueError, "Omega"),
        ((1.0, math.inf, 1.0), {}, ValueError, "kappa"),
        ((-1.0, 1.0, 1.0), {}, ValueError, "Omega"),
        ((1.0, 0.0, 1.0), {}, ValueError, "kappa"),
        ((1.0, 1.0, -1.0), {}, ValueError, "nu"),
        ((1.0, 1.0), {}, TypeError, "nu"),
        ((1.0, 1.0, 1.0), {"nu2": 1.0}, TypeError, "nu"),
    ],
)
def test_bad_frequencies_are_refused(args, kwargs, exc, words) -> None:
    with pytest.raises(exc, match=words):
        ringplug.Frequencies(*args, **kwargs)


def test_negative_kappa_squared_is_refused() -> None:
    with pytest.raises(ValueError, match="kappa2"):
        ringplug.Frequencies.from_squares(1.0, -0.5, 1.0)


def test_attach_refuses_bad_input_and_leaves_sim_unchanged() -> None:
    sim = new_sim(ONE_PARTICLE, "periodic", 100.0)
    before = (str(sim.integrator), sim.OMEGA)
    with pytest.raises(ValueError, match="boundary"):
        ringplug.attach(sim, FREQS_DISTINCT)
    with pytest.raises(TypeError, match="sim"):
        ringplug.attach("not a sim", FREQS_DISTINCT)
    with pytest.raises(TypeError, match="freqs"):
        ringplug.attach(new_sim(ONE_PARTICLE), (1.0, 1.0, 1.0))
    good = new_sim(ONE_PARTICLE)
    with pytest.raises(ValueError, match="integrator"):
        ringplug.attach(good, FREQS_DISTINCT, "no-such-integrator")
    assert (str(sim.integrator), sim.OMEGA) == before
    assert str(good.integrator) == "ias15" and good.extras is None
    ringplug.attach(good, FREQS_DISTINCT, "ias15")
    with pytest.raises(ValueError, match="already attached"):
        ringplug.attach(good, FREQS_DISTINCT, "ias15")


def test_ghill_without_frequencies_stops_with_an_error() -> None:
    sim = new_sim(ONE_PARTICLE)
    sim.integrator = "ghill"  # selected by hand, frequencies never set
    sim.dt = 1.0
    with pytest.raises(RuntimeError, match="Omega"):
        sim.integrate(10.0)


def test_version_mismatch_is_refused() -> None:
    check_versions("5.2.2", "5.1.0", 1000, "5.2.2", "5.1.0", 1000)
    with pytest.raises(ReboundVersionError, match="rebound 5.3.0"):
        check_versions("5.2.2", "5.1.0", 1000, "5.3.0", "5.1.0", 1000)
    with pytest.raises(ReboundVersionError, match="bytes"):
        check_versions("5.2.2", "5.1.0", 1000, "5.2.2", "5.1.0", 1008)


def test_simulation_saved_with_ghill_reloads_with_its_frequencies(tmp_path) -> None:
    sim = new_sim(ONE_PARTICLE)
    ringplug.attach(sim, FREQS_DISTINCT)
    sim.dt = 100.0
    sim.steps(10)
    path = str(tmp_path / "sim.bin")
    sim.save_to_file(path)
    loaded = rebound.Simulation(path)
    assert str(loaded.integrator) == "ghill"
    assert loaded.integrator.kappa == FREQS_DISTINCT.kappa
    sim.steps(10)
    loaded.steps(10)
    assert np.array_equal(state_of(sim), state_of(loaded))  # bit for bit

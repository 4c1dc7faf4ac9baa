"""Spring-dashpot contacts: restitution and duration, momentum, sheared x faces,
a packed layer, the pressure sums, checkpoints, and bad input."""

from __future__ import annotations

import ctypes
import math
import re

import numpy as np
import pytest
import rebound
from conftest import spread_spheres
from scipy.integrate import solve_ivp

import ringplug
from ringplug.contact import clipped_dashpot_impact, damping_ratio_for_restitution

OMEGA = 1.947e-4                      # Saturn at 100,000 km (rad/s)
KEPLER = ringplug.Frequencies.keplerian(OMEGA)
# kappa > 2 Omega: Psi > 0, so sim.OMEGA < 0 and REBOUND's ghost-box fmod is one box off
PSI_POSITIVE = ringplug.Frequencies(OMEGA, 2.5 * OMEGA, OMEGA)
RHO_ICE = 900.0                       # kg/m^3


def sphere_mass(radius: float) -> float:
    return 4.0 / 3.0 * math.pi * radius**3 * RHO_ICE


def positions_velocities(sim: rebound.Simulation) -> tuple[np.ndarray, np.ndarray]:
    xyz = np.empty((sim.N, 3))
    v = np.empty((sim.N, 3))
    sim.serialize_particle_data(xyz=xyz, vxvyvz=v)
    return xyz, v


def plain_sim(dt: float, boundary: str = "none", box: float = 0.0,
              integrator: str = "leapfrog") -> rebound.Simulation:
    sim = rebound.Simulation()
    sim.G = 6.67430e-11
    sim.gravity = "none"
    sim.integrator = integrator
    sim.dt = dt
    if boundary != "none":
        sim.boundary = boundary
        sim.root_size = box
        sim.N_root_x = sim.N_root_y = sim.N_root_z = 1
    return sim


def shear_sim(freqs: ringplug.Frequencies, box: float, dt: float, t0: float = 0.0,
              integrator: str = "ghill") -> rebound.Simulation:
    sim = plain_sim(dt, "shear", box)
    sim.t = t0
    ringplug.attach(sim, freqs, integrator)
    return sim


# ------------------------------------------------------------------ 1. impacts ---
T_CONTACT = 10.0          # s
STEPS_PER_CONTACT = 2000


def head_on(eps: float, m1: float, m2: float, R1: float, R2: float,
            speed: float) -> tuple[float, float, ringplug.Contacts]:
    """Measured restitution and contact duration of an isolated head-on impact.

    Leapfrog without Hill terms (an isolated pair), centre-of-mass frame.  The
    duration is the time during which the pair exchanges momentum: leapfrog kicks
    once per step with that step's force, so it is (steps with a non-zero
    contact acceleration) x dt.
    """
    dt = T_CONTACT / STEPS_PER_CONTACT
    sim = plain_sim(dt)
    gap = 10.3 * speed * dt              # touch inside a step, not on its edge
    sim.add(m=m1, r=R1, x=-R1 - gap / 2, vx=speed * m2 / (m1 + m2))
    sim.add(m=m2, r=R2, x=R2 + gap / 2, vx=-speed * m1 / (m1 + m2))
    contacts = ringplug.add_contacts(sim, eps, t_contact=T_CONTACT)
    v_in = sim.particles[1].vx - sim.particles[0].vx
    steps_with_force = 0
    # the clipped law ends the force with the pair still overlapping: run well past
    for _ in range(int(gap / speed / dt) + 3 * STEPS_PER_CONTACT):
        sim.steps(1)
        steps_with_force += sim.particles[0].ax != 0.0
    v_out = sim.particles[1].vx - sim.particles[0].vx
    return -v_out / v_in, steps_with_force * dt, contacts


def _deepest_overlap(zeta: float, omega0: float) -> float:
    """Largest overlap (m) of the linear spring-dashpot for a unit approach speed (1 m/s).

    The overlap obeys d'' + 2 zeta omega0 d' + omega0^2 d = 0 from d = 0, d' = 1
    until its maximum, which the clipping (at the end of the contact) does not reach.
    """
    sol = solve_ivp(lambda t, y: [y[1], -2.0 * zeta * omega0 * y[1] - omega0**2 * y[0]],
                    (0.0, math.pi / omega0), [0.0, 1.0], rtol=1e-12, atol=1e-15,
                    dense_output=True)
    return float(np.max(sol.sol(np.linspace(0.0, math.pi / omega0, 200001))[0]))


@pytest.mark.parametrize("eps", [0.1, 0.5, 0.9])
@pytest.mark.parametrize("pair", ["equal", "unequal"])
def test_head_on_impact_has_calibrated_restitution_and_duration_at_any_speed(eps, pair):
    if pair == "equal":
        m1 = m2 = sphere_mass(1.0)
        R1 = R2 = 1.0
    else:                                  # 8x the mass, 2x the radius
        m1, m2, R1, R2 = sphere_mass(1.0), sphere_mass(2.0), 1.0, 2.0
    speeds = (1e-3, 1e-2)
    results = [head_on(eps, m1, m2, R1, R2, v) for v in speeds]
    dt = T_CONTACT / STEPS_PER_CONTACT
    zeta = damping_ratio_for_restitution(eps)
    omega0 = clipped_dashpot_impact(zeta)[1] / T_CONTACT
    lag = zeta * omega0 * dt          # leapfrog's first-order lag of the dashpot (~1e-3)
    for v, (e, duration, contacts) in zip(speeds, results, strict=True):
        # Leapfrog lags the dashpot by half a step: a first-order error of about
        # zeta * omega0 * dt ~ 1e-3 at 2000 steps per contact, well inside 1%.
        assert e == pytest.approx(eps, rel=0.01)
        # Exact but for where touch and release fall within a step: +-1 step
        # (measured: -1 step for eps = 0.1, 0 for 0.5 and 0.9).
        assert abs(duration - T_CONTACT) <= dt * (1.0 + 1e-9)
        assert contacts.impacts == 1
        # separated at the end, after an overlap of the law's depth: the clipped
        # linear law's deepest overlap for an approach at v, off by the dashpot's
        # lag (measured 1.0-1.2 times zeta omega0 dt)
        assert contacts.overlapping == 0
        deepest = v * _deepest_overlap(zeta, omega0) / min(R1, R2)
        assert abs(contacts.max_overlap / deepest - 1.0) < 2.0 * lag
    # Linear law: the impact does not depend on its speed; what is left is where
    # touch falls within a step (seen: 2e-10).
    assert results[0][0] == pytest.approx(results[1][0], rel=1e-5)
    # ... and the overlap scales with it
    assert results[1][2].max_overlap == pytest.approx(10 * results[0][2].max_overlap, rel=1e-3)


def test_calibration_solves_the_clipped_law():
    # Clipping makes the restitution of critical damping e^-2, not 0 (docs/physics.md).
    assert clipped_dashpot_impact(1.0)[0] == pytest.approx(math.exp(-2.0), rel=1e-12)
    # Undamped: a half period of the spring.
    assert clipped_dashpot_impact(0.0) == (1.0, math.pi)
    # The paper's eps = 0.1 needs an overdamped dashpot, zeta ~ 1.24.
    assert damping_ratio_for_restitution(0.1) == pytest.approx(1.2432, abs=1e-4)
    for eps in (1e-3, 0.1, 0.3, 0.5, 0.9, 0.999):
        assert clipped_dashpot_impact(damping_ratio_for_restitution(eps))[0] == pytest.approx(
            eps, rel=1e-10)


def test_min_impact_speed_excludes_slow_contacts_from_the_count():
    m = sphere_mass(1.0)
    sim = plain_sim(T_CONTACT / 200)
    # two pairs far apart, approaching at 1 mm/s and 1 cm/s
    for y, v in ((0.0, 1e-3), (50.0, 1e-2)):
        sim.add(m=m, r=1.0, x=-1.01, y=y, vx=v / 2)
        sim.add(m=m, r=1.0, x=1.01, y=y, vx=-v / 2)
    contacts = ringplug.add_contacts(sim, 0.5, t_contact=T_CONTACT, min_impact_speed=5e-3)
    sim.integrate(200.0)
    assert contacts.impacts == 1
    contacts.min_impact_speed = 0.0
    assert contacts.min_impact_speed == 0.0


# ------------------------------------------------- grid against brute force ---
def nearest_images(xyz, v, L, slip, dvy, periodic):
    """Distances, separations r_i - r_j' and velocity differences v_i - v_j' to the
    nearest image j' of every j, searched over 3^3 neighbouring images (5 in y),
    without the minimal-image shortcuts of the C code."""
    images = [(0, 0, 0)]
    if periodic:
        images = [(a, b, c) for a in (-1, 0, 1) for b in (-2, -1, 0, 1, 2) for c in (-1, 0, 1)]
    n = len(xyz)
    best = np.full((n, n), np.inf)
    sep = np.zeros((n, n, 3))
    dv = np.zeros((n, n, 3))
    for a, b, c in images:
        shift = np.array([a * L, a * slip + b * L, c * L])
        d = xyz[:, None, :] - (xyz[None, :, :] + shift)
        dist = np.sqrt((d**2).sum(axis=-1))
        nearer = dist < best
        best[nearer] = dist[nearer]
        sep[nearer] = d[nearer]
        dv[nearer] = (v[:, None, :] - (v[None, :, :] + [0.0, a * dvy, 0.0]))[nearer]
    np.fill_diagonal(best, np.inf)
    return best, sep, dv


def brute_force_accelerations(xyz, v, r, m, L, slip, dvy, periodic, omega0, zeta):
    """O(N^2) contact accelerations of the clipped law over nearest images."""
    best, sep, dv = nearest_images(xyz, v, L, slip, dvy, periodic)
    delta = r[:, None] + r[None, :] - best
    touching = delta > 0
    nvec = np.where(touching[..., None], sep / np.where(touching, best, 1.0)[..., None], 0.0)
    ms = m[:, None] * m[None, :] / (m[:, None] + m[None, :])
    vn = (dv * nvec).sum(axis=-1)
    F = np.where(touching, np.maximum(0.0, ms * (omega0**2 * delta - 2 * zeta * omega0 * vn)), 0.0)
    # F[i, j] n[i, j] is the force on i from j; the (j, i) entry mirrors it
    return (F[..., None] * nvec).sum(axis=1) / m[:, None]


def check_against_brute_force(boundary, freqs, skin, t, layer, seed):
    rng = np.random.default_rng(seed)
    L = 13.0
    sim = plain_sim(0.5, boundary, L) if boundary != "none" else plain_sim(0.5)
    sim.t = t
    if freqs is not None:
        ringplug.attach(sim, freqs, "ias15")       # the Hill terms as a REBOUNDx force
    slip = math.remainder(freqs.Psi * L * t, L) if freqs is not None else 0.0
    dvy = freqs.Psi * L if freqs is not None else 0.0
    # Random particles filling the box (pairs touch at every angle across every
    # face, and the z faces, which REBOUND also wraps) or a dense ring layer
    # (many pairs across the sheared x faces), thinned so that no overlap exceeds
    # 40% of the smaller radius.
    n_try = 600
    if layer:
        xyz = np.column_stack([rng.uniform(-L / 2, L / 2, (n_try, 2)),
                               rng.uniform(-1, 1, n_try)])
    else:
        xyz = rng.uniform(-L / 2, L / 2, (n_try, 3))
    r = rng.uniform(0.8, 1.0, n_try)
    v = rng.normal(0, 0.01, xyz.shape)
    images = np.array([[a * L, a * slip + b * L, c * L] for a in (-1, 0, 1)
                       for b in (-2, -1, 0, 1, 2) for c in (-1, 0, 1)])
    if boundary == "none":
        images = np.zeros((1, 3))
    keep = [0]                                 # random sequential addition
    for i in range(1, n_try):
        d = xyz[i] - (xyz[keep][:, None, :] + images)           # (kept, images, 3)
        dist = np.sqrt((d**2).sum(axis=-1)).min(axis=1)
        if np.all(r[i] + r[keep] - dist < 0.4 * np.minimum(r[i], r[keep])):
            keep.append(i)
    xyz, r, v = xyz[keep], r[keep], v[keep]
    m = sphere_mass(1.0) * rng.uniform(0.5, 2.0, len(xyz))
    for p, vv, rr, mm in zip(xyz, v, r, m, strict=True):
        sim.add(m=mm, r=rr, x=p[0], y=p[1], z=p[2], vx=vv[0], vy=vv[1], vz=vv[2])
    contacts = ringplug.add_contacts(sim, 0.3, t_contact=10.0)
    contacts.skin = skin
    if boundary != "none":
        # Particles of the -x column moved to their +x images, up to 1 m outside the
        # box (as REBOUND leaves particles mid-step, if further): the C side must
        # wrap them back with the slip.  The brute force keeps the in-box copies.
        for i in np.flatnonzero(xyz[:, 0] < -L / 2 + 1.0)[:25]:
            p = sim.particles[int(i)]
            p.x += L
            p.y += slip
            p.vy += dvy
    expected = brute_force_accelerations(xyz, v, r, m, L, slip, dvy,
                                         boundary != "none", contacts.omega0,
                                         contacts.damping_ratio)
    hill = np.zeros_like(xyz)
    xyz_c, v_c = positions_velocities(sim)
    if freqs is not None:                  # the Hill force sees the C side's copies
        hill[:, 0] = 2 * OMEGA * v_c[:, 1] - (freqs.kappa**2 - 4 * OMEGA**2) * xyz_c[:, 0]
        hill[:, 1] = -2 * OMEGA * v_c[:, 0]
        hill[:, 2] = -freqs.nu2 * xyz_c[:, 2]
    for _ in range(2):                     # the second evaluation reuses the Verlet list
        ringplug._lib.rebound_lib.reb_simulation_update_acceleration(ctypes.byref(sim))
        got = np.array([[p.ax, p.ay, p.az] for p in sim.particles]) - hill
        assert contacts.overlapping > 50
        # the same sums in another order: round-off of the largest accelerations
        assert np.abs(got - expected).max() < 1e-12 * np.abs(expected).max()
    assert contacts.builds == (2 if skin == 0.0 else 1)


@pytest.mark.parametrize("boundary,freqs", [("none", None), ("periodic", None),
                                            ("shear", KEPLER), ("shear", PSI_POSITIVE)],
                         ids=["none", "periodic", "shear", "shear-Psi>0"])
@pytest.mark.parametrize("skin", [0.0, 0.7])
@pytest.mark.parametrize("layer", [False, True], ids=["volume", "layer"])
def test_grid_finds_the_same_contacts_as_brute_force_over_images(boundary, freqs, skin, layer):
    # several times: slips at different fractions of a grid column
    for k, t in enumerate((9876.5, 3210.0, 777.7)):
        check_against_brute_force(boundary, freqs, skin, t, layer, seed=7 + k)
        if freqs is None:
            break


# ---------------------------------------------------------------- 2. momentum ---
def test_momentum_is_conserved_to_round_off_with_hundreds_of_contacts():
    rng = np.random.default_rng(1)
    n, spacing = 10, 2.04               # 10^3 unit spheres 4 cm apart: volume fraction 0.49
    L = n * spacing
    sim = plain_sim(0.5, "periodic", L)
    m0 = sphere_mass(1.0)
    grid = (np.arange(n) + 0.5) * spacing - L / 2
    for x in grid:
        for y in grid:
            for z in grid:
                v = rng.normal(0.0, 0.01, 3)
                sim.add(m=m0 * rng.uniform(0.5, 2.0), r=rng.uniform(0.95, 1.0),
                        x=x, y=y, z=z, vx=v[0], vy=v[1], vz=v[2])
    contacts = ringplug.add_contacts(sim, 0.5, t_contact=10.0)
    m = np.array([p.m for p in sim.particles])
    _, v0 = positions_velocities(sim)
    p0 = m @ v0
    scale = m @ np.abs(v0).sum(axis=1)
    most = 0
    for _ in range(20):
        sim.steps(10)
        most = max(most, contacts.overlapping)
    _, v1 = positions_velocities(sim)
    assert most >= 300
    assert contacts.impacts >= 300
    # Every pair force is applied once to each partner, with opposite signs:
    # what is left is round-off of ~1e3 particles' sums (scale * 1e-16 * a few).
    assert np.abs(m @ v1 - p0).max() < 1e-14 * scale


# ------------------------------------------ 2b. ghill's exact pair operator ---
TINY = ringplug.Frequencies(1e-9, 1e-9, 1e-9)     # no Hill terms to speak of


def clipped_reference(eps: float, t_contact: float, gap: float, speed: float,
                      t_end: float) -> tuple[float, float]:
    """Separation minus R1 + R2 (m) and relative velocity (m/s) at t_end of a head-on
    impact under the clipped law, from scipy's DOP853 (independent of contact.c)."""
    from scipy.integrate import solve_ivp

    zeta = damping_ratio_for_restitution(eps)
    w = clipped_dashpot_impact(zeta)[1] / t_contact
    a = zeta * w
    t_touch = gap / speed

    def rhs(_t, y):            # y = (overlap, its rate)
        return [y[1], -w * w * y[0] - 2.0 * a * y[1]]

    def force_zero(_t, y):
        return w * w * y[0] + 2.0 * a * y[1]
    force_zero.terminal, force_zero.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 10.0 * t_contact), [0.0, speed], method="DOP853",
                    events=force_zero, rtol=1e-13, atol=1e-18)
    t_c = sol.t_events[0][0]
    d_end, u_end = sol.y_events[0][0]
    assert t_touch + t_c < t_end
    d = d_end + u_end * (t_end - t_touch - t_c)
    return -d, -u_end


@pytest.mark.parametrize("eps", [0.1, 0.5, 0.9])
@pytest.mark.parametrize("steps_per_contact", [1.1, 3.2, 12.9, 200.0])
def test_exact_scheme_follows_the_clipped_law_at_any_step(eps, steps_per_contact):
    t_c, speed = 32.3, 0.01
    dt = t_c / steps_per_contact
    m1, m2 = sphere_mass(1.0), sphere_mass(1.3)
    sim = plain_sim(dt)
    ringplug.attach(sim, TINY)                    # ghill, boundary none
    gap = 1.37 * speed * dt                       # touch inside a step
    x1, x2 = -1.0 - gap / 2, 1.3 + gap / 2
    com = (m1 * x1 + m2 * x2) / (m1 + m2)       # at x = 0: no net tidal force
    sim.add(m=m1, r=1.0, x=x1 - com, vx=speed * m2 / (m1 + m2))
    sim.add(m=m2, r=1.3, x=x2 - com, vx=-speed * m1 / (m1 + m2))
    contacts = ringplug.add_contacts(sim, eps, t_contact=t_c)
    assert contacts.scheme == "exact"
    n = int(math.ceil((gap / speed + 3.0 * t_c) / dt))
    w_prev = -speed
    for _ in range(n):
        sim.steps(1)
        w = sim.particles[1].vx - sim.particles[0].vx
        # the clipped law never attracts: the relative velocity only grows
        assert w >= w_prev - 1e-15
        w_prev = w
    ref_s, ref_w = clipped_reference(eps, t_c, gap, speed, sim.t)
    s = sim.particles[1].x - sim.particles[0].x - 2.3
    # Exact flow at any step: what is left is round-off of positions ~1 m over a few
    # hundred steps (measured ~1e-12 m) and of the closed-form flow (~1e-10 relative,
    # the calibration's brentq tolerance), far inside these bounds.
    assert w == pytest.approx(ref_w, rel=1e-8)
    assert s == pytest.approx(ref_s, abs=1e-9)
    assert contacts.impacts == 1
    assert contacts.contact_time == pytest.approx(t_c, rel=1e-8)
    # momentum: each pair change is applied with m_j/M and -m_i/M (round-off of a
    # few hundred updates of velocities ~1e-2 m/s)
    p = m1 * sim.particles[0].vx + m2 * sim.particles[1].vx
    assert abs(p) < 1e-14 * m1 * speed


def test_effective_law_of_each_scheme_is_measured_at_set_up():
    # ghill, the paper's step and default contact: exact scheme exact (round-off),
    # the force scheme the lagged dashpot (eps -12 %, BENCHMARKS.md) and warned about
    sim = shear_sim(KEPLER, 40.0, dt=2.5)
    sim.add(m=1.0, r=1.0)
    eff = ringplug.add_contacts(sim, 0.1).effective
    assert eff.scheme == "exact" and eff.phases == 16
    assert abs(eff.eps_error) < 1e-8 and eff.eps_spread < 1e-8
    assert abs(eff.duration_error) < 1e-8
    sim = shear_sim(KEPLER, 40.0, dt=2.5)
    sim.add(m=1.0, r=1.0)
    with pytest.warns(RuntimeWarning, match=r"restitution of 0\.08.*\(tolerance 1%\)"):
        forced = ringplug.add_contacts(sim, 0.1, scheme="force")
    assert forced.scheme == "force"
    assert -0.2 < forced.effective.eps_error < -0.05
    assert forced.effective.eps_spread > 1e-3          # depends on the touch phase
    # the scheme can be switched later, and "exact" needs ghill
    forced.scheme = "exact"
    assert abs(forced.effective_law().eps_error) < 1e-8
    with pytest.raises(ValueError, match="scheme 'exact' needs the ghill integrator"):
        ringplug.add_contacts(two_particle_sim(), 0.5, t_contact=10.0, scheme="exact")
    with pytest.raises(ValueError, match="scheme must be one of"):
        ringplug.add_contacts(two_particle_sim(), 0.5, t_contact=10.0, scheme="implicit")


def test_the_step_warning_with_friction_names_a_step_that_meets_the_tolerance():
    # Friction needs the force scheme (add_contacts refuses 'exact' with it), so the
    # warning at the paper's step must not send the user there; the step it names
    # instead must give isolated impacts within the 1 % tolerance (measured here
    # again), and be the ~1 % step, not just any short one: twice it is outside.
    sim = shear_sim(KEPLER, 40.0, dt=2.5)
    sim.add(m=1.0, r=1.0)
    with pytest.warns(RuntimeWarning, match="gives isolated impacts") as caught:
        contacts = ringplug.add_contacts(sim, 0.1, friction=0.5)
    (msg,) = [str(w.message) for w in caught if "gives isolated impacts" in str(w.message)]
    assert "or use ghill's exact scheme" not in msg and "\n" not in msg
    found = re.search(r"shorten the step: at sim\.dt = ([0-9.e-]+) s these impacts are "
                      r"within it \(restitution ([+-][0-9.]+)%, duration ([+-][0-9.]+)%\) "
                      r"or lengthen t_contact \(friction needs the 'force' scheme\)$", msg)
    assert found, msg
    dt_ok = float(found.group(1))
    tol = ringplug.contact.EFFECTIVE_LAW_TOLERANCE
    def worst(e):
        return max(abs(e.eps_error), abs(e.duration_error))
    there = contacts.effective_law(dt_ok)
    assert dt_ok < 2.5 and worst(there) <= tol
    assert float(found.group(2)) == pytest.approx(100 * there.eps_error, abs=0.01)
    assert worst(contacts.effective_law(2 * dt_ok)) > tol
    with pytest.raises(ValueError, match="friction > 0 needs scheme 'force'"):
        ringplug.add_contacts(shear_sim(KEPLER, 40.0, dt=2.5), 0.1, friction=0.5,
                              scheme="exact")


def test_the_step_warning_without_friction_still_offers_the_exact_scheme():
    sim = shear_sim(KEPLER, 40.0, dt=2.5)
    sim.add(m=1.0, r=1.0)
    with pytest.warns(RuntimeWarning, match=r"shorten the step: at sim\.dt = [0-9.e-]+ s "
                      r"these impacts are within it .*, lengthen t_contact or use ghill's "
                      r"exact scheme$"):
        ringplug.add_contacts(sim, 0.1, scheme="force")


@pytest.mark.parametrize(("integrator", "scheme", "dt", "need"),
                         [("leapfrog", "force", 4.0, 3), ("ghill", "exact", 12.0, 1)])
def test_raising_dt_beyond_the_contact_limit_refuses_the_step(integrator, scheme, dt, need):
    # add_contacts refuses such a step up front; raised later, the C side refuses it
    # (with the explicit force it used to warn only, and an impact gained energy)
    sim = plain_sim(0.5)
    if integrator == "ghill":
        ringplug.attach(sim, TINY)
        sim.dt = 0.5
    sim.add(m=1.0, r=1.0, x=-1.01, vx=0.01)
    sim.add(m=1.0, r=1.0, x=1.01, vx=-0.01)
    contacts = ringplug.add_contacts(sim, 0.5, t_contact=10.0)
    assert contacts.scheme == scheme
    sim.dt = dt
    with pytest.raises(RuntimeError, match=f"in {10.0 / dt:.3g} steps; at least {need} are "
                                           "needed: shorten sim.dt"):
        sim.steps(1)
    assert sim._status > 0


def test_few_steps_warning_is_given_once():
    sim = plain_sim(2.0)                # 5 steps per contact: warned by add_contacts ...
    sim.add(m=1.0, r=1.0, x=-1.01, vx=0.01)
    sim.add(m=1.0, r=1.0, x=1.01, vx=-0.01)
    with pytest.warns(RuntimeWarning, match="fewer than 10"):
        ringplug.add_contacts(sim, 0.5, t_contact=10.0)
    import warnings
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        sim.steps(20)                   # ... and not again by the C side
    assert not [w for w in seen if "fewer than 10" in str(w.message)]


def test_exact_scheme_keeps_the_centre_of_mass_invariants_with_hundreds_of_contacts():
    # ghill in a shear box: u = <vx> and w = <vy - Psi x> start at zero and stay there
    # up to round-off, since every pair change is equal and opposite
    rng = np.random.default_rng(4)
    n, spacing = 8, 2.04
    L = n * spacing
    sim = shear_sim(KEPLER, L, dt=2.5)
    grid = (np.arange(n) + 0.5) * spacing - L / 2
    m0 = sphere_mass(1.0)
    for x in grid:
        for y in grid:
            for z in grid:
                v = rng.normal(0.0, 0.01, 3)
                sim.add(m=m0 * rng.uniform(0.5, 2.0), r=rng.uniform(0.95, 1.0), x=x, y=y,
                        z=z, vx=v[0], vy=KEPLER.Psi * x + v[1], vz=v[2])
    m = np.array([p.m for p in sim.particles])
    xyz, v = positions_velocities(sim)
    w = v.copy()
    w[:, 1] -= KEPLER.Psi * xyz[:, 0]
    mean = m @ w / m.sum()
    for p in sim.particles:
        p.vx -= mean[0]
        p.vy -= mean[1]
        p.vz -= mean[2]
    contacts = ringplug.add_contacts(sim, 0.5)
    assert contacts.scheme == "exact"
    most = 0
    for _ in range(20):
        sim.steps(10)
        most = max(most, contacts.overlapping)
    xyz, v = positions_velocities(sim)
    w = v.copy()
    w[:, 1] -= KEPLER.Psi * xyz[:, 0]
    assert most >= 100 and contacts.impacts >= 200
    scale = m @ np.abs(w).sum(axis=1) / m.sum()
    # round-off of ~500 particles' sums over 200 steps (seen ~1e-16 scale); the mean
    # vz is not an invariant (nu^2 z pulls the centre of mass to z = 0)
    assert np.abs(m @ w[:, :2] / m.sum()).max() < 1e-13 * scale


@pytest.mark.parametrize("threads", [1, 2])
def test_exact_scheme_resolves_a_pair_wherever_its_row_lies_among_the_row_blocks(threads):
    # The operator's sweeps skip blocks of 64 row states (aligned) with nothing to do
    # and go eight at a time inside a block; a pair's row is its lower index.
    # Identical approaching pairs, one per block, whose rows lie at a block's first
    # and last row, in its first and last group, inside one and in the tail after the
    # last whole block, all else far apart: each must have had the same impact (the
    # flow does not depend on y).  N = 2100 is split between two threads at 1050, so
    # with two the pair (128, 1500) has its partner in the other thread's particles:
    # ghill's loop leaves its row to the operator's pending pass.
    sim = shear_sim(KEPLER, 8000.0, dt=1.0)
    m0 = sphere_mass(0.5)
    n = 2100
    pairs = [(10, 11), (120, 121), (128, 1500), (255, 256), (312, 313), (383, 384),
             (700, 701), (2090, 2091)]
    first = {a: b for a, b in pairs}
    second = {b: a for a, b in pairs}
    for k in range(n):
        y = 3.0 * second.get(k, k) - 3200.0
        x, vx = (-0.55, 2e-3) if k in first else (0.55, -2e-3) if k in second else (0.0, 0.0)
        sim.add(m=m0, r=0.5, x=x, y=y, vx=vx, vy=KEPLER.Psi * x)
    ringplug.set_threads(sim, threads)
    contacts = ringplug.add_contacts(sim, 0.5, t_contact=10.0)
    assert contacts.scheme == "exact"
    sim.steps(200)
    _, v = positions_velocities(sim)
    dvx = np.array([v[b, 0] - v[a, 0] for a, b in pairs])
    assert contacts.impacts == len(pairs)
    assert np.all(dvx > 1e-3)                      # approached at 4e-3 m/s, now apart
    np.testing.assert_allclose(dvx, dvx[0], rtol=1e-9, atol=0.0)
    lone = [k for k in range(n) if k not in first and k not in second]
    assert np.all(v[lone, 0] == 0.0)


def cradle(integrator: str, dt: float, eps: float) -> np.ndarray:
    """Final velocities (over the impact speed) of a sphere hitting a touching pair."""
    sim = plain_sim(dt)
    ringplug.attach(sim, TINY, integrator)
    sim.dt = dt
    m = sphere_mass(1.0)
    sim.add(m=m, r=1.0, x=-2.05, vx=0.01)
    sim.add(m=m, r=1.0, x=0.0)
    sim.add(m=m, r=1.0, x=2.0)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # rk4's effective law, warned
        ringplug.add_contacts(sim, eps, t_contact=32.3)
    sim.integrate(270.0, exact_finish_time=0)
    return np.array([p.vx for p in sim.particles]) / 0.01


@pytest.mark.parametrize("eps", [0.1, 0.5, 0.9])
def test_simultaneous_contacts_compose_to_second_order(eps):
    # Two contacts of the middle sphere at once: the pairwise, symmetrically ordered
    # operator is not exact here, but second order.  Measured against rk4 at 1600 steps
    # per contact: max |dv| / v = 3e-4 - 1e-3 at dt = 2.5 s (rk4 at 2.5 s: 1.3e-3 -
    # 3.4e-3), 2e-5 - 6e-5 at 0.625 s; bounds at about twice those.
    ref = cradle("rk4", 0.02, eps)
    assert np.abs(cradle("ghill", 2.5, eps) - ref).max() < 2e-3
    assert np.abs(cradle("ghill", 0.625, eps) - ref).max() < 1.2e-4


def touching_layer() -> rebound.Simulation:
    """A 10 x 10 layer of touching spheres (2.04 m apart) in a 20.4 m shear box, ghill."""
    rng = np.random.default_rng(5)
    sim = shear_sim(KEPLER, 20.4, dt=2.5)
    for x in np.arange(-9.18, 10.0, 2.04):
        for y in np.arange(-9.18, 10.0, 2.04):
            v = rng.normal(0, 0.01, 3)
            sim.add(m=sphere_mass(1.0), r=1.0, x=x, y=y, vx=v[0],
                    vy=KEPLER.Psi * x + v[1], vz=v[2])
    return sim


@pytest.mark.filterwarnings("ignore:You have to reset function pointers")
def test_exact_scheme_checkpoint_resumes_bit_for_bit(tmp_path):
    sim = touching_layer()
    contacts = ringplug.add_contacts(sim, 0.3)
    sim.steps(57)
    path = str(tmp_path / "sim.bin")
    sim.save_to_file(path)
    state = contacts.get_state()
    assert len(state["pairs"]) > 0
    sim.steps(100)
    again = rebound.Simulation(path)             # ghill and its frequencies reload
    resumed = ringplug.add_contacts(again, 0.3)
    resumed.set_state(state)
    again.steps(100)
    a, va = positions_velocities(sim)
    b, vb = positions_velocities(again)
    assert np.array_equal(a, b) and np.array_equal(va, vb)
    assert resumed.impacts == contacts.impacts
    assert resumed.contact_time == contacts.contact_time


# ------------------------------------------------------------- 3. x faces ---
def pair_run(freqs: ringplug.Frequencies, x1: float, t0: float,
             dt: float = 0.5) -> tuple[np.ndarray, int]:
    """Two particles about to collide, particle 1 at radial position x1.

    Both particles get the shear-flow velocity Psi x of where they are, so the
    pair's relative state is the same wherever x1 is.  The partner's position
    past the +x face is wrapped into the box the way REBOUND's boundary does.
    Returns the final relative velocity (vx, vy - Psi x, vz) and the impacts.
    """
    L = 60.0
    sim = shear_sim(freqs, L, dt=dt, t0=t0)
    Psi = freqs.Psi
    r1 = np.array([x1, 3.0, 0.05])
    v1 = np.array([0.012, Psi * x1, 0.0])
    rel = np.array([2.3, 0.3, 0.1])          # 0.12 m apart, closing at ~1 cm/s
    r2 = r1 + rel
    v2 = v1 + np.array([-0.01, Psi * rel[0] - 0.002, 0.0005])
    if r2[0] > L / 2:
        slip = Psi * L * t0
        r2 += [-L, -slip, 0.0]
        v2[1] -= Psi * L
        r2[1] = (r2[1] + L / 2) % L - L / 2
    sim.add(m=sphere_mass(1.0), r=1.0, x=r1[0], y=r1[1], z=r1[2], vx=v1[0], vy=v1[1], vz=v1[2])
    sim.add(m=sphere_mass(1.2), r=1.2, x=r2[0], y=r2[1], z=r2[2], vx=v2[0], vy=v2[1], vz=v2[2])
    contacts = ringplug.add_contacts(sim, 0.5, t_contact=20.0)
    crossed = False
    for _ in range(40):                           # 400 s in 10 s chunks
        sim.steps(max(1, round(10.0 / dt)))
        crossed |= sim.particles[0].x < 0.0 < x1
    assert crossed or x1 == 0.0
    a, b = sim.particles[0], sim.particles[1]
    w = np.array([b.vx - a.vx, (b.vy - Psi * b.x) - (a.vy - Psi * a.x), b.vz - a.vz])
    return w, contacts.impacts


# dt = 0.5 s is 40 steps per contact; 2.5 s (8) and 10 s (2) put the touch, the face
# crossing and the end of the contact inside the exact operator's steps, whose ghost
# slip and velocity offset are taken at the mid-step.
@pytest.mark.parametrize("dt", [0.5, 2.5, 10.0])
@pytest.mark.parametrize("freqs", [KEPLER, PSI_POSITIVE], ids=["keplerian", "Psi>0"])
def test_pair_straddling_sheared_x_face_evolves_like_pair_in_box_middle(freqs, dt):
    t0 = 12345.6                    # slip Psi Lx t0 = -216 m (Keplerian): 2.4 box lengths
    assert abs(math.remainder(freqs.Psi * 60.0 * t0, 60.0)) > 5.0
    middle, n_middle = pair_run(freqs, 0.0, t0, dt)
    # particle 1 0.2 m inside the +x face, moving out: its partner starts beyond the
    # face (wrapped to the -x side) and particle 1 itself crosses during the contact
    face, n_face = pair_run(freqs, 29.8, t0, dt)
    assert n_middle == n_face == 1
    # Same relative state, evolved in coordinates ~30 m larger: round-off of those
    # coordinates (3e-15 m) over a contact, far inside 1e-9.
    assert np.abs(face - middle).max() <= 1e-9 * np.abs(middle).max()
    # and the impact did change the relative velocity
    assert np.abs(middle[0] + 0.01) > 1e-3


def _relative_hill_energy(sim: rebound.Simulation) -> float:
    """Energy of the pair's relative motion per reduced mass (m^2/s^2), conserved by the
    Hill flow between contacts: 1/2 |dv|^2 + 1/2 (kappa^2 - 4 Omega^2) dx^2 + 1/2 nu^2 dz^2."""
    a, q = sim.particles[0], sim.particles[1]
    w = np.array([q.vx - a.vx, q.vy - a.vy, q.vz - a.vz])
    dx, dz = q.x - a.x, q.z - a.z
    return float(0.5 * w @ w + 0.5 * (KEPLER.kappa**2 - 4 * KEPLER.Omega**2) * dx**2
                 + 0.5 * KEPLER.nu2 * dz**2)


def sustained_same_orbit_contact(dt: float, scheme: str = "exact",
                                 integrator: str = "ghill") -> tuple[np.ndarray, float, float, int]:
    """A pair meeting nearly on the same orbit in the Hill flow (Saturn at 100,000 km,
    eps = 0.1, the paper's t_contact = 32.3 s): the partner 2 m behind and 0.2 m inside
    is overtaken by the shear at 5.8e-5 m/s, and the shear and the Coriolis force keep
    the pair pressed together for ~30 contact durations, the long contacts of the
    paper's T1 ring (there 87 % of the contact time, one in 16 contacts).  Returns the
    shear-relative velocity (m/s) 3000 s later, the contact time (s), the energy the
    contact dissipated per reduced mass (m^2/s^2) and the impacts."""
    sim = shear_sim(KEPLER, 400.0, dt=dt, integrator=integrator)
    m = sphere_mass(1.0)
    b = -0.2
    sim.add(m=m, r=1.0)
    sim.add(m=m, r=1.0, x=b, y=-(math.sqrt(4.0 - b * b) + 0.002), vy=KEPLER.Psi * b)
    e0 = _relative_hill_energy(sim)
    contacts = ringplug.add_contacts(sim, 0.1, t_contact=KEPLER.period / 1000, scheme=scheme)
    sim.steps(round(3000.0 / dt))
    a, q = sim.particles[0], sim.particles[1]
    w = np.array([q.vx - a.vx, (q.vy - KEPLER.Psi * q.x) - (a.vy - KEPLER.Psi * a.x),
                  q.vz - a.vz])
    return w, contacts.contact_time, e0 - _relative_hill_energy(sim), contacts.impacts


def test_sustained_contact_in_the_hill_flow_is_second_order_at_the_papers_step():
    # ghill exact at 0.078 s (413 steps per contact) is the reference; the exact operator
    # leaves the Hill terms (shear, Coriolis, tide) to the drifts around it, an error
    # second order in dt that a contact of ~1000 s accumulates.  Measured |dw|/|w|:
    # 9.6e-7 at 0.625 s, 2.9e-6 at 1.25 s, 1.2e-5 at 2.5 s, 1.8e-4 at 10 s; contact time
    # -4e-5, -5.6e-4, -7.6e-3 and dissipated energy -1.1e-6, -1.5e-5, -3.7e-4 (relative,
    # at 0.625, 2.5, 10 s).  Bounds with 2.5-4x margin; the force scheme at 2.5 s
    # (|dw|/|w| 8.3e-5, contact +2.8 %, dissipation +4.3e-4) fails them.
    ref, t_ref, e_ref, n_ref = sustained_same_orbit_contact(0.078125)
    assert t_ref > 25 * KEPLER.period / 1000      # sustained: ~1000 s
    assert np.linalg.norm(ref) > 1e-4             # and it moved the pair
    assert e_ref > 0.0                            # dissipating
    err = {}
    for dt in (0.625, 2.5, 10.0):
        w, t_c, e, n = sustained_same_orbit_contact(dt)
        assert n == n_ref
        err[dt] = (np.linalg.norm(w - ref) / np.linalg.norm(ref), abs(t_c / t_ref - 1.0),
                   abs(e / e_ref - 1.0))
    assert err[2.5][0] < 3e-5 and err[2.5][1] < 2e-3 and err[2.5][2] < 5e-5
    assert err[10.0][0] < 6e-4 and err[10.0][1] < 3e-2 and err[10.0][2] < 1e-3
    assert err[0.625][0] < err[2.5][0] / 4        # converging faster than first order
    w, t_c, e, _ = sustained_same_orbit_contact(2.5, scheme="force")
    assert (np.linalg.norm(w - ref) / np.linalg.norm(ref) > 3e-5 and abs(t_c / t_ref - 1) > 2e-3
            and abs(e / e_ref - 1.0) > 5e-5)


# --------------------------------------------------------- 4. packed layer ---
def packed_layer(n_side: int, orbits: float, seed: int = 2) -> tuple[ringplug.Contacts,
                                                                     rebound.Simulation]:
    """Two staggered layers of unit ice spheres, optical depth ~1, in a ghill
    shear box at the paper's step and default contact duration."""
    rng = np.random.default_rng(seed)
    spacing = 2.5
    L = n_side * spacing
    sim = shear_sim(KEPLER, L, dt=2.5)
    m = sphere_mass(1.0)
    grid = (np.arange(n_side) + 0.5) * spacing - L / 2
    for layer, z in ((0.0, -0.9), (0.5, 0.9)):
        for x in grid + layer * spacing:
            for y in grid + layer * spacing:
                v = rng.normal(0.0, 2e-3, 3)
                sim.add(m=m, r=1.0, x=x, y=y, z=z, vx=v[0], vy=KEPLER.Psi * x + v[1], vz=v[2])
    contacts = ringplug.add_contacts(sim, 0.1)
    tau = sim.N * math.pi / L**2
    assert 0.95 < tau < 1.1
    sim.integrate(orbits * KEPLER.period, exact_finish_time=0)
    return contacts, sim


def check_packed_layer(contacts: ringplug.Contacts, sim: rebound.Simulation) -> None:
    xyz, v = positions_velocities(sim)
    assert np.isfinite(xyz).all() and np.isfinite(v).all()
    # Overlaps stay a few percent of a radius (impacts of mm/s on a 32 s contact).
    assert contacts.max_overlap < 0.1
    # No particle has passed through another: every nearest-image distance > 2R - 0.1 R.
    L = sim.root_size
    slip = math.remainder(KEPLER.Psi * L * sim.t, L)
    d = xyz[None, :, :] - xyz[:, None, :]
    shift = np.rint(d[..., 0] / L)
    d[..., 0] -= shift * L
    d[..., 1] -= shift * slip
    d[..., 1] -= np.rint(d[..., 1] / L) * L
    dist = np.sqrt((d**2).sum(axis=-1)) + 10.0 * np.eye(sim.N)
    assert dist.min() > 1.9
    # Settled: the initial 2 mm/s have cooled to the steady dispersion of a dense
    # non-gravitating ring, a few Omega R = 0.2 mm/s (seen: 0.12-0.22 mm/s from 3 to
    # 30 orbits), and the layer is a couple of radii thick (rms z seen: 1.2 m).
    w = v.copy()
    w[:, 1] -= KEPLER.Psi * xyz[:, 0]
    dispersion = np.sqrt((w**2).mean(axis=0))
    assert dispersion.max() < 1e-3
    assert np.sqrt((xyz[:, 2] ** 2).mean()) < 2.0
    assert contacts.impacts > sim.N            # seen: ~15 impacts per particle per orbit
    assert contacts.overlapping > 0


def test_packed_layer_settles_and_stays_finite_in_ghill_shear_box():
    contacts, sim = packed_layer(n_side=12, orbits=10)      # 288 particles, ~1.3e5 steps
    check_packed_layer(contacts, sim)


@pytest.mark.slow
def test_packed_layer_stays_finite_for_a_hundred_orbits():
    contacts, sim = packed_layer(n_side=24, orbits=100)     # 1152 particles, 1.3e6 steps
    check_packed_layer(contacts, sim)


# ---------------------------------------------- integrators and self-gravity ---
def _impact_in_a_shear_box(integrator: str, gravity: str, dt: float,
                           scheme: str = "auto") -> tuple[float, ringplug.Contacts]:
    """Relative x-velocity (m/s) 200 s after a head-on impact at 1 cm/s in a shear box."""
    sim = plain_sim(dt, "shear", 40.0)
    sim.gravity = gravity
    ringplug.attach(sim, KEPLER, integrator, rebound_gravity=gravity != "none")
    sim.dt = dt
    m = sphere_mass(1.0)
    sim.add(m=m, r=1.0, x=-1.05, vx=0.005)
    sim.add(m=m, r=1.0, x=1.05, vx=-0.005, vy=KEPLER.Psi * 2.1)
    contacts = ringplug.add_contacts(sim, 0.5, t_contact=20.0, scheme=scheme)
    sim.integrate(200.0)
    _, v = positions_velocities(sim)
    assert np.isfinite(v).all()
    return float(v[1, 0] - v[0, 0]), contacts


# Each integrator's error on the outgoing velocity, measured against ghill's exact
# scheme at a quarter of the step (itself converged to 2e-10), with about 3x margin:
# ghill (exact pair operator): 2.5e-7 (the Hill and gravity kicks split around it);
# ias15: 1.1e-3 (fixed step sim.dt, which add_contacts gives it: adaptive, with
# min_dt = t_contact/1000, it was 8e-5 here but stepped past contacts between impacts);
# bs: 2.2e-4; rk4 (force scheme, 20 steps per contact): +1.15 %, first order in dt
# (+0.28 % at dt/4): the dashpot force jumps at touch, which no fixed-step Runge-Kutta
# resolves, so rk4 is the loosest here, not the tightest.
_IMPACT_TOLERANCE = {"ghill": 1e-6, "ias15": 3e-3, "bs": 1e-3, "rk4": 0.03}


@pytest.mark.parametrize("integrator", ["ghill", "rk4", "ias15", "bs"])
@pytest.mark.parametrize("gravity", ["none", "basic", "tree"])
def test_contacts_work_with_every_integrator_and_gravity(integrator, gravity):
    vrel, contacts = _impact_in_a_shear_box(integrator, gravity, 1.0)
    assert contacts.impacts == 1
    reference, _ = _impact_in_a_shear_box("ghill", gravity, 0.25, scheme="exact")
    assert vrel == pytest.approx(reference, rel=_IMPACT_TOLERANCE[integrator])
    # the restitution of 0.5 is what sets it (Hill terms and the pair's gravity
    # change it by 0.3 % and 0.6 % over the 200 s)
    assert reference == pytest.approx(0.5 * 0.01, rel=0.01)


@pytest.mark.parametrize("integrator", ["ias15", "bs"])
def test_add_contacts_gives_adaptive_integrators_the_contact_step(integrator):
    # A hand-built ias15/bs patch with contacts (only Patch used to set the step):
    # between impacts the adaptive step grew past a contact's duration and a pair
    # passed through each other (the C side stops the run when a pair overlaps by
    # more than a radius): at t = 1095 s under ias15, 1554 s under bs in this 40 m box
    # of 60 particles (steps of up to 69 s).  add_contacts now gives both the step
    # sim.dt (ias15: fixed, bs: at most); 800 steps of 2.5 s, 12 per contact.
    rng = np.random.default_rng(1)
    sim = shear_sim(KEPLER, 40.0, dt=2.5, integrator=integrator)
    for q in spread_spheres(rng, 60, 20.0):
        sim.add(m=sphere_mass(1.0), r=1.0, x=q[0], y=q[1], z=q[2], vx=rng.normal(0, 5e-3),
                vy=KEPLER.Psi * q[0] + rng.normal(0, 5e-3), vz=rng.normal(0, 2e-3))
    contacts = ringplug.add_contacts(sim, 0.5, t_contact=30.0)
    largest = 0.0
    while sim.t < 2000.0:
        sim.steps(1)
        largest = max(largest, sim.dt_last_done)
    assert contacts.impacts > 10                     # the contacts did act (26) ...
    assert contacts.max_overlap < 0.3                # ... resolved (0.17 of a radius)
    if integrator == "ias15":
        assert largest == 2.5                        # fixed step: every step is sim.dt
    else:
        assert largest <= 2.5


def test_ias15_made_adaptive_again_is_refused_naming_epsilon_not_the_step():
    # IAS15 set adaptive again after add_contacts grows its step past the contact
    # (10 s, 40 s by t = 52.5 s here); the refusal said "shorten sim.dt" of a user who
    # never lengthened it: the cause is epsilon.
    rng = np.random.default_rng(1)
    sim = shear_sim(KEPLER, 40.0, dt=2.5, integrator="ias15")
    for q in spread_spheres(rng, 60, 20.0):
        sim.add(m=sphere_mass(1.0), r=1.0, x=q[0], y=q[1], z=q[2], vx=rng.normal(0, 5e-3),
                vy=KEPLER.Psi * q[0] + rng.normal(0, 5e-3), vz=rng.normal(0, 2e-3))
    ringplug.add_contacts(sim, 0.5, t_contact=30.0)
    sim.integrator.epsilon = 1e-9
    with pytest.raises(RuntimeError) as e, pytest.warns(RuntimeWarning, match="epsilon > 0"):
        while sim.t < 2000.0:
            sim.steps(1)
    assert ("are needed: IAS15 is adaptive again (sim.integrator.epsilon = 1e-09) and its "
            "step grew: set sim.integrator.epsilon = 0 and sim.dt <= 10 s.") in str(e.value)
    assert "shorten" not in str(e.value)


def test_add_contacts_refuses_an_ias15_step_longer_than_a_third_of_a_contact():
    # ias15/bs now step at sim.dt: it is checked against t_contact as for the others
    sim = shear_sim(KEPLER, 40.0, dt=12.0, integrator="ias15")
    sim.add(m=1.0, r=1.0)
    with pytest.raises(ValueError, match="sim.dt = 12 s resolves a contact of t_contact = 30 s "
                                         "in 2.5 steps; at least 3 are needed"):
        ringplug.add_contacts(sim, 0.5, t_contact=30.0)
    assert sim.integrator.epsilon == 1e-9            # refused: nothing changed


# --------------------------------------------------------------- the sums ---
def test_sums_give_the_momentum_carried_across_the_z_and_x_planes():
    dt = 0.01
    m = sphere_mass(1.0)
    sim = plain_sim(dt)
    # one pair colliding along z across z = 0, one along x across x = 0
    sim.add(m=m, r=1.0, x=50.0, z=-1.01, vz=0.005)
    sim.add(m=m, r=1.0, x=50.0, z=1.01, vz=-0.005)
    sim.add(m=m, r=1.0, y=50.0, x=-1.01, vx=0.005)
    sim.add(m=m, r=1.0, y=50.0, x=1.01, vx=-0.005)
    contacts = ringplug.add_contacts(sim, 0.5, t_contact=10.0)
    sim.integrate(40.0)
    sums = contacts.read_accumulators()
    assert sums.samples == contacts.samples == round(40.0 / dt)
    # leapfrog kicks each step with the sampled force: sum F dt is the momentum
    # the upper (outer) particle received, to round-off of the sums
    dp_up = m * (sim.particles[1].vz + 0.005)
    dp_out = m * (sim.particles[3].vx + 0.005)
    assert sums.Fz_cross * dt == pytest.approx(dp_up, rel=1e-9)
    assert sums.Fx_cross * dt == pytest.approx(dp_out, rel=1e-9)
    assert dp_up == pytest.approx(m * 0.0075, rel=0.01)       # (1 + eps) * m v / 2 ...
    # virial: repulsive contacts along z and x, nothing off-diagonal
    W = sums.virial
    assert W[2, 2] > 0 and W[0, 0] > 0
    assert np.abs(W - np.diag(np.diag(W))).max() < 1e-12 * W.max()
    assert contacts.read_accumulators().samples == 0          # read resets


def test_pair_across_an_x_face_is_not_across_the_x_plane():
    sim = shear_sim(KEPLER, 40.0, dt=0.5, t0=1000.0)
    m = sphere_mass(1.0)
    slip = math.remainder(KEPLER.Psi * 40.0 * 1000.0, 40.0)
    sim.add(m=m, r=1.0, x=19.0, vx=0.003, vy=KEPLER.Psi * 19.0)
    # partner's image at x = 21.05 (past the face), wrapped to the -x side
    sim.add(m=m, r=1.0, x=21.05 - 40.0, y=-slip, vx=-0.003, vy=KEPLER.Psi * (21.05 - 40.0))
    contacts = ringplug.add_contacts(sim, 0.5, t_contact=20.0)
    sim.integrate(1060.0)
    sums = contacts.read_accumulators()
    assert contacts.impacts == 1
    assert sums.Fx_cross == 0.0
    assert sums.virial[0, 0] > 0.0


# ------------------------------------------------------------- checkpoints ---
@pytest.mark.filterwarnings("ignore:You have to reset function pointers")
def test_checkpoint_resumes_bit_for_bit(tmp_path):
    rng = np.random.default_rng(3)
    sim = plain_sim(0.5, "periodic", 20.4)
    for x in np.arange(-9.18, 10.0, 2.04):
        for y in np.arange(-9.18, 10.0, 2.04):
            v = rng.normal(0, 0.01, 3)
            sim.add(m=sphere_mass(1.0), r=1.0, x=x, y=y, vx=v[0], vy=v[1], vz=v[2])
    contacts = ringplug.add_contacts(sim, 0.3, t_contact=10.0)
    sim.steps(113)
    path = str(tmp_path / "sim.bin")
    sim.save_to_file(path)
    state = contacts.get_state()
    assert len(state["pairs"]) > 0
    sim.steps(200)
    again = rebound.Simulation(path)
    resumed = ringplug.add_contacts(again, 0.3, t_contact=10.0)
    resumed.set_state(state)
    again.steps(200)
    a, va = positions_velocities(sim)
    b, vb = positions_velocities(again)
    assert np.array_equal(a, b) and np.array_equal(va, vb)
    assert resumed.impacts == contacts.impacts
    assert resumed.max_overlap == contacts.max_overlap


# --------------------------------------------------------------- bad input ---
def two_particle_sim() -> rebound.Simulation:
    sim = plain_sim(0.5)
    sim.add(m=1.0, r=1.0, x=-2.0)
    sim.add(m=1.0, r=1.0, x=2.0)
    return sim


@pytest.mark.parametrize("eps", [0.0, -0.1, 1.0001, math.nan, math.inf])
def test_restitution_outside_zero_one_is_refused(eps):
    with pytest.raises(ValueError, match=r"eps_n must be in \(0, 1\]"):
        ringplug.add_contacts(two_particle_sim(), eps, t_contact=10.0)


@pytest.mark.parametrize("tc", [-1.0, 0.0, math.inf, math.nan])
def test_non_positive_or_non_finite_contact_duration_is_refused(tc):
    with pytest.raises(ValueError, match="t_contact must be finite and > 0 s"):
        ringplug.add_contacts(two_particle_sim(), 0.5, t_contact=tc)


def test_k_and_c_are_an_alternative_to_t_contact():
    with pytest.raises(ValueError, match="either t_contact .* or k and c"):
        ringplug.add_contacts(two_particle_sim(), None, t_contact=10.0, k=1.0, c=0.1)
    with pytest.raises(ValueError, match="k .* and c .* together"):
        ringplug.add_contacts(two_particle_sim(), None, k=1.0)
    with pytest.raises(ValueError, match="eps_n=None"):
        ringplug.add_contacts(two_particle_sim(), 0.5, k=1.0, c=0.1)
    with pytest.raises(ValueError, match="k must be finite and > 0"):
        ringplug.add_contacts(two_particle_sim(), None, k=-1.0, c=0.1)
    sim = two_particle_sim()
    contacts = ringplug.add_contacts(sim, None, k=0.01, c=0.02)
    law = contacts.pair_law(1.0, 1.0)                     # m* = 0.5 kg
    assert (law.k, law.c) == (0.01, 0.02) == (contacts.k, contacts.c)
    zeta = 0.02 / (2 * math.sqrt(0.01 * 0.5))
    assert law.eps_n == pytest.approx(clipped_dashpot_impact(zeta)[0], rel=1e-14)


@pytest.mark.parametrize("field", ["r", "m"])
def test_zero_radius_or_mass_is_refused(field):
    sim = two_particle_sim()
    setattr(sim.particles[1], field, 0.0)
    with pytest.raises(ValueError, match="particle 1 has (radius|mass) 0.0"):
        ringplug.add_contacts(sim, 0.5, t_contact=10.0)


def test_zero_radius_particle_added_later_stops_the_run_with_an_error():
    sim = two_particle_sim()
    ringplug.add_contacts(sim, 0.5, t_contact=10.0)
    sim.add(m=1.0, r=0.0, x=10.0)
    with pytest.raises(RuntimeError, match="particle 2 has radius 0 m"):
        sim.integrate(10.0)


def test_non_finite_position_stops_the_run_with_an_error():
    sim = two_particle_sim()
    ringplug.add_contacts(sim, 0.5, t_contact=10.0)
    sim.particles[0].vx = math.nan
    with pytest.raises(RuntimeError, match="particle 0 has a non-finite position or velocity"):
        sim.integrate(10.0)


@pytest.mark.parametrize(("field", "value", "message"), [
    ("vy", math.inf, "non-finite position or velocity"),
    ("z", math.nan, "non-finite position or velocity"),
    ("vx", 1e300, "more than 1e\\+15 m from the origin"),   # v^2 overflows too
    ("x", 2e15, "more than 1e\\+15 m from the origin"),
    ("m", -1.0, "radius 1 m and mass -1 kg"),
    ("m", math.nan, "mass nan kg"),
    ("r", 0.0, "radius 0 m"),
    ("r", -0.0, "radius -0 m"),
    ("r", 1e300, "radius or mass of 1e300 or more"),
])
def test_bad_particle_stops_ghills_folded_copy_loop(field, value, message):
    """ghill's first loop runs the exact operator's checks (csrc/contact_copy.h) with
    shortcuts: one test of the body against the box's inner part stands for the
    position checks, a finite v^2 for the velocity checks, an unsigned compare of the
    bits for 0 < r, m < 1e300.  A particle spoilt between two folded steps of a ring
    patch (list built, window on) must still stop the next step with the error that
    names it."""
    p = ringplug.Patch(N=3000, seed=5, progress=False)
    p.sim.steps(5)
    folded = p.contacts.folded_copies
    assert folded == 5   # every step so far went through the folded loop
    q = p.sim.particles[1234]
    if field in ("r", "m"):
        q.r = 1.0
    setattr(q, field, value)
    with pytest.raises(RuntimeError, match=f"particle 1234 .*{message}|{message}"):
        p.sim.steps(1)


def test_runaway_overlap_stops_the_run_with_an_error():
    sim = plain_sim(0.5)
    sim.add(m=1.0, r=1.0, x=-1.1, vx=1.0)       # 2 m/s into a 10 s contact: overlap ~ 6 m
    sim.add(m=1.0, r=1.0, x=1.1, vx=-1.0)
    ringplug.add_contacts(sim, 0.5, t_contact=10.0)
    with pytest.raises(RuntimeError) as e:
        sim.integrate(20.0)
    # whole, advice included: REBOUND keeps 254 characters of a message, and the old
    # text lost its end ("... or the step is too lon")
    assert re.fullmatch(r"ringplug contacts: particles 0 and 1 overlap by \S+ m \(smaller "
                        r"radius 1 m\) at t = \S+ s: passing through each other; contacts "
                        r"too soft for these impacts \(shorten t_contact, raise k\) or "
                        r"sim.dt too long.", str(e.value)), str(e.value)


def test_rebound_collision_module_is_refused():
    sim = two_particle_sim()
    sim.collision = "direct"
    with pytest.raises(ValueError, match="sim.collision is 'direct'"):
        ringplug.add_contacts(sim, 0.5, t_contact=10.0)


def test_second_contact_force_and_missing_default_are_refused():
    sim = two_particle_sim()
    with pytest.raises(ValueError, match="no default without Hill terms"):
        ringplug.add_contacts(sim, 0.5)
    ringplug.add_contacts(sim, 0.5, t_contact=10.0)
    with pytest.raises(ValueError, match="already attached"):
        ringplug.add_contacts(sim, 0.5, t_contact=10.0)


def test_coarse_step_is_warned_about_or_refused():
    sim = two_particle_sim()
    sim.dt = 2.0
    with pytest.warns(RuntimeWarning, match=r"dt = 2 s .* t_contact = 10 s in only 5 steps"):
        ringplug.add_contacts(sim, 0.5, t_contact=10.0)
    sim = two_particle_sim()
    sim.dt = 5.0
    with pytest.raises(ValueError, match=r"dt = 5 s .* t_contact = 10 s in 2 steps"):
        ringplug.add_contacts(sim, 0.5, t_contact=10.0)


def test_default_contact_duration_is_a_thousandth_of_an_orbit():
    sim = shear_sim(KEPLER, 40.0, dt=2.5)
    sim.add(m=1.0, r=1.0)
    contacts = ringplug.add_contacts(sim, 0.1)
    assert contacts.t_contact == pytest.approx(KEPLER.period / 1000, rel=1e-12)
    assert contacts.damping_ratio == pytest.approx(1.2432, abs=1e-4)
    sim = plain_sim(2.5, "shear", 40.0)
    ringplug.attach(sim, KEPLER, "ias15")                   # Omega from the REBOUNDx Hill force
    sim.add(m=1.0, r=1.0)
    assert ringplug.add_contacts(sim, 0.1).t_contact == pytest.approx(KEPLER.period / 1000)


def test_bad_types_are_refused():
    with pytest.raises(TypeError, match="sim must be a rebound.Simulation"):
        ringplug.add_contacts("sim", 0.5, t_contact=10.0)
    with pytest.raises(TypeError, match="eps_n must be a real number"):
        ringplug.add_contacts(two_particle_sim(), "0.5", t_contact=10.0)


def test_box_too_small_for_the_grid_is_refused():
    sim = plain_sim(0.5, "periodic", 9.0)        # one R = 1 m sphere: a sparse box,
    sim.add(m=1.0, r=1.0)                        # range 2 R + skin R = 3 m: 3 cells, ok
    assert ringplug.contact.default_skin_per_radius(sim, np.array([1.0])) == 1.0
    ringplug.add_contacts(sim, 0.5, t_contact=10.0)
    sim = plain_sim(0.5, "periodic", 8.5)
    sim.add(m=1.0, r=1.0)
    with pytest.raises(ValueError, match="too small for contacts of range 3 m"):
        ringplug.add_contacts(sim, 0.5, t_contact=10.0)


def test_the_default_skin_follows_the_optical_depth():
    """One radius in a sparse box, half of it in a dense one, linear in between."""
    sim = plain_sim(0.5, "shear", 100.0)
    skin = ringplug.contact.default_skin_per_radius
    for tau, want in ((0.05, 1.0), (0.1, 1.0), (0.15, 0.75), (0.2, 0.5), (0.5, 0.5)):
        n = round(tau * 100.0**2 / math.pi)          # unit radii covering tau of the box
        assert skin(sim, np.ones(n)) == pytest.approx(want, rel=0.02, abs=0.01)
    assert skin(sim, np.zeros(0)) == ringplug.contact.SKIN_PER_RADIUS
    open_sim = rebound.Simulation()
    assert skin(open_sim, np.ones(10)) == ringplug.contact.SKIN_PER_RADIUS
    # what add_contacts then uses
    dense = ringplug.Patch(box="T1", N=14324, dt=2.5, seed=1, progress=False)
    sparse = ringplug.Patch(box="T1", N=1432, dt=2.5, seed=1, progress=False)
    assert dense.contacts.skin == pytest.approx(0.5)     # tau0 = 0.5, R = 1 m
    assert sparse.contacts.skin == pytest.approx(1.0)    # tau0 = 0.05


# ------------------------------------------------------- set_state refusals ---
def _packed_contacts(friction: float = 0.0) -> tuple[rebound.Simulation, ringplug.Contacts]:
    """The touching layer 30 steps in: contacts held."""
    sim = touching_layer()
    if friction:
        contacts = ringplug.add_contacts(sim, 0.3, friction=friction)
    else:
        contacts = ringplug.add_contacts(sim, 0.3)
    sim.steps(30)
    return sim, contacts


def _edit(state: dict, key: str, value: object) -> dict:
    out = dict(state)
    if value is None:
        del out[key]
    else:
        out[key] = value
    return out


@pytest.mark.parametrize("key,value,words", [
    ("pairs", None, "lacks 'pairs'"),
    ("counters_u64", None, "lacks 'counters_u64'"),
    ("counters_f64", None, "lacks 'counters_f64'"),
    ("counters_u64", np.zeros(8, np.uint64), r"counters_u64 \(8,\) \(needs \(9,\)\)"),
    ("counters_f64", np.zeros(14), r"counters_f64 \(14,\)"),
    ("counters_u64", np.full(9, -1, np.int64), "integers >= 0"),
    ("counters_f64", np.array(["a"] * 13), "numeric"),
    ("pairs", np.array([[0.0, 1.0]]), "integer index pairs"),
    ("pairs", np.array([0, 1, 2], np.uint32), "integer index pairs"),
    ("pairs", np.array([[3, 2]], np.uint32), r"pair 0 is \(3, 2\): pairs must be i < j"),
    ("pairs", np.array([[0, 1], [4, 100]], np.uint32), r"pair 1 is \(4, 100\).* in 0..99"),
    ("pairs", np.array([[-1, 2]], np.int64), r"pair 0 is \(-1, 2\)"),
    ("pairs", np.array([[0, 1], [0, 1]], np.uint32), "the same pair twice"),
])
def test_set_state_refuses_a_bad_state_and_writes_nothing(key, value, words) -> None:
    sim, contacts = _packed_contacts()
    state = contacts.get_state()
    assert len(state["pairs"]) > 0 and state["counters_u64"][7] == 1   # memory held
    sim.steps(5)
    now = contacts.get_state()
    with pytest.raises(ValueError, match=words):
        contacts.set_state(_edit(state, key, value))
    after = contacts.get_state()
    for k in now:                                       # nothing half-written
        assert np.array_equal(now[k], after[k]), k
    contacts.set_state(state)                           # the good state still loads
    assert np.array_equal(contacts.get_state()["pairs"], state["pairs"])


def test_set_state_refuses_history_and_spins_that_do_not_fit() -> None:
    sim, contacts = _packed_contacts(friction=0.5)
    state = contacts.get_state()
    n = len(state["pairs"])
    assert n > 0
    for key, value, words in (
            ("pair_flags", None, "lacks 'pair_flags'"),
            ("pair_state", np.zeros((n + 1, state["pair_state"].shape[1])), "wrong shape"),
            ("spins", None, "lacks 'spins'"),
            ("spins", np.zeros((sim.N, 2)), r"spins must be finite, of shape \(100, 3\)"),
            ("spins", np.full((sim.N, 3), np.nan), "spins must be finite")):
        with pytest.raises(ValueError, match=words):
            contacts.set_state(_edit(state, key, value))
    contacts.set_state(state)

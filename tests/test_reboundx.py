"""REBOUNDx effects composed with ringplug: real operators and forces under every
integrator ringplug supports (ghill, rk4, ias15, bs), refusals of the rest, the
guard against losing the Hill terms, and the save/restore round trip.

The reference answers are linear algebra written here, independent of the C code:
with a source particle at rest at the origin (a fixed point of the Hill
equations) and a massless test particle, the Hill terms, REBOUNDx's
``central_force`` with gamma = 1 (a = A r) and ``modify_orbits_forces`` with
``tau_a`` (a = v / (2 tau_a)) are all linear, so the exact solution is a matrix
exponential and one step of each scheme is a known matrix.
"""

from __future__ import annotations

import math
import os
import re
import warnings

import numpy as np
import pytest
import rebound
import reboundx
import scipy.constants
from conftest import replace_extras_unchecked, spread_spheres
from scipy.linalg import expm

import ringplug

G = scipy.constants.G
OMEGA = 1.947e-4                        # rad/s, Saturn at 100,000 km
FREQS = ringplug.Frequencies(OMEGA, 0.83 * OMEGA, 1.21 * OMEGA)
ALL = ["ghill", "rk4", "ias15", "bs"]   # every integrator ringplug supports


# ----------------------------------------------------------------- helpers ---
def hill_matrix(f: ringplug.Frequencies, A_central: float = 0.0,
                tau_a: float = math.inf) -> np.ndarray:
    """d/dt (x, y, z, vx, vy, vz) = M (x, y, z, vx, vy, vz) for the linear forces."""
    M = np.zeros((6, 6))
    M[0:3, 3:6] = np.eye(3)
    M[3, 0] = -(f.kappa**2 - 4 * f.Omega**2)
    M[3, 4] = 2 * f.Omega
    M[4, 3] = -2 * f.Omega
    M[5, 2] = -f.nu2
    M[3:6, 0:3] += A_central * np.eye(3)
    M[3:6, 3:6] += np.eye(3) / (2 * tau_a)
    return M


def taylor4(M: np.ndarray) -> np.ndarray:
    """One classical RK4 step of the linear system y' = (M/h) y over h."""
    out, term = np.eye(len(M)), np.eye(len(M))
    for k in range(1, 5):
        term = term @ M / k
        out = out + term
    return out


def velocity_scale(c: float) -> np.ndarray:
    """The map multiplying the velocity by c and leaving the position."""
    return np.diag([1.0, 1.0, 1.0, c, c, c])


def new_sim(test_state: np.ndarray, mass: float = 0.0) -> rebound.Simulation:
    """A source particle at rest at the origin and a test particle (SI, no gravity)."""
    sim = rebound.Simulation()
    sim.G = G
    sim.gravity = "none"
    sim.add(m=1.0)
    s = test_state
    sim.add(m=mass, x=s[0], y=s[1], z=s[2], vx=s[3], vy=s[4], vz=s[5])
    return sim


def state(sim: rebound.Simulation, i: int = 1) -> np.ndarray:
    p = sim.particles[i]
    return np.array([p.x, p.y, p.z, p.vx, p.vy, p.vz])


def all_states(sim: rebound.Simulation) -> np.ndarray:
    xyz = np.empty((sim.N, 3))
    v = np.empty((sim.N, 3))
    sim.serialize_particle_data(xyz=xyz, vxvyvz=v)
    return np.hstack([xyz, v])


def attach(sim: rebound.Simulation, integrator: str, dt: float) -> ringplug.HillTerms:
    hill = ringplug.attach(sim, FREQS, integrator)
    sim.dt = dt
    if integrator == "ias15":
        sim.integrator.epsilon = 0.0      # fixed steps: operators need them (REBOUNDx)
    return hill


def run(sim: rebound.Simulation, n: int, dt_max: float = math.inf) -> list[float]:
    """n steps, one at a time; returns the length of each (adaptive bs chooses them,
    here never longer than dt_max)."""
    dts = []
    for _ in range(n):
        sim.dt = min(sim.dt, dt_max)
        sim.steps(1)
        dts.append(sim.dt_last_done)
    return dts


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


X0 = np.array([12.0, -3.0, 0.7, 1.3e-3, -2.1e-3, 4e-4])   # m, m/s
DT = FREQS.period / 200


def quiet_add_operator(rebx: reboundx.Extras, op: object) -> None:
    # REBOUNDx warns on every add_operator not to change the integrator afterwards.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "REBOUNDx Warning: Do not change the integrator")
        rebx.add_operator(op)


# ---------------------------------------------------------- 1. operators ---
@pytest.mark.parametrize("integrator", ALL)
def test_modify_mass_loses_mass_exponentially(integrator: str) -> None:
    # modify_mass applies m += m h / tau_mass for each step fraction h it is given,
    # so m = m0 prod(1 + h_k/tau) exactly, and ln(m/m0) = t/tau - sum (h_k/tau)^2/2
    # + O(sum |h_k/tau|^3): the exponential m0 exp(t/tau) up to that known term.
    tau = -1e5                          # s
    m0 = 3400.0
    sim = new_sim(X0, mass=m0)
    attach(sim, integrator, 10.0)
    rebx = sim._extras_ref
    op = rebx.load_operator("modify_mass")
    quiet_add_operator(rebx, op)        # added after attach, as a REBOUNDx user would
    sim.particles[1].params["tau_mass"] = tau
    # modify_mass moves the simulation to its centre of mass at every application
    # (REBOUNDx's choice), which leaves bs so little relative motion that its steps
    # would grow by 8x per step: keep them at most 10 s.
    dts = run(sim, 100, dt_max=10.0)
    t = sum(dts)
    # ghill and rk4 give it half a step before and half after, REBOUNDx's leapfrog
    # splitting; ias15 and bs get REBOUNDx's own placement, once after each step.
    h = np.repeat(np.array(dts) / 2, 2) if integrator in ("ghill", "rk4") else np.array(dts)
    m = sim.particles[1].m
    assert m == pytest.approx(m0 * np.prod(1 + h / tau), rel=1e-13)   # 200 roundings
    x = h / tau
    lhs = math.log(m / m0) - t / tau + np.sum(x**2) / 2
    assert abs(lhs) <= np.sum(np.abs(x) ** 3) + 1e-13
    assert math.log(m / m0) == pytest.approx(t / tau, rel=1e-3)   # 3366.17 of 3400 kg
    print(f"{integrator}: m = {m:.6f} kg after {t:g} s; m0 exp(t/tau) = "
          f"{m0 * math.exp(t / tau):.6f} kg")


def test_ghill_places_operators_as_rebounds_leapfrog_does() -> None:
    # The same operator under REBOUND's leapfrog (no Hill terms; REBOUNDx's own
    # half-before/half-after splitting) gives the same masses bit for bit.
    masses = []
    for integrator in ("ghill", "rk4", "leapfrog"):
        sim = new_sim(X0, mass=3400.0)
        if integrator == "leapfrog":
            sim.integrator = "leapfrog"
            sim.dt = 10.0
            rebx = reboundx.Extras(sim)
        else:
            attach(sim, integrator, 10.0)
            rebx = sim._extras_ref
        quiet_add_operator(rebx, rebx.load_operator("modify_mass"))
        sim.particles[1].params["tau_mass"] = -1e5
        sim.steps(100)
        masses.append(sim.particles[1].m)
    assert masses[0] == masses[1] == masses[2]


def damping_operator(sim: rebound.Simulation, tau_a: float) -> None:
    """REBOUNDx's integrate_force operator (RK4) carrying modify_orbits_forces."""
    rebx = sim._extras_ref
    force = rebx.load_force("modify_orbits_forces")
    op = rebx.load_operator("integrate_force")
    op.params["force"] = force
    op.params["integrator"] = reboundx.integrators["rk4"]
    quiet_add_operator(rebx, op)
    sim.particles[1].params["tau_a"] = tau_a


def operator_run(integrator: str, dt: float, n: int, tau_a: float):
    """The test particle after n steps with the damping operator, with the matrix
    composition of the scheme, the same with the operator once after each step,
    and the exact solution."""
    sim = new_sim(X0)
    attach(sim, integrator, dt)
    damping_operator(sim, tau_a)
    dts = run(sim, n, dt_max=dt)
    A = hill_matrix(FREQS)
    y = X0.copy()
    once_after = X0.copy()
    for h in dts:
        K_half = velocity_scale(taylor4(np.array([[h / (4 * tau_a)]]))[0, 0])
        K_full = velocity_scale(taylor4(np.array([[h / (2 * tau_a)]]))[0, 0])
        step = taylor4(A * h) if integrator == "rk4" else expm(A * h)
        if integrator in ("ghill", "rk4"):
            y = K_half @ step @ K_half @ y
        else:
            y = K_full @ step @ y
        once_after = K_full @ step @ once_after
    exact = expm(hill_matrix(FREQS, tau_a=tau_a) * sum(dts)) @ X0
    return state(sim), y, once_after, exact, sum(dts)


@pytest.mark.parametrize("integrator", ALL)
def test_velocity_operator_runs_at_the_stated_place_in_the_step(integrator: str) -> None:
    # integrate_force + modify_orbits_forces (tau_a) multiplies the velocity by the
    # RK4 polynomial P(h/(2 tau_a)) over a step fraction h.  One step is then
    #   ghill: K(dt/2) F(dt) K(dt/2), F the exact Hill flow,
    #   rk4:   K(dt/2) RK4(dt) K(dt/2),
    #   ias15, bs: K(dt) F(dt) (REBOUNDx's placement for them),
    # with K the velocity scaling.  Particle 0 rests at the origin.
    tau_a = -3.0 * FREQS.period
    got, y, once_after, exact, t = operator_run(integrator, DT, 400, tau_a)   # two orbits
    got2, _, _, exact2, t2 = operator_run(integrator, DT / 2, 800, tau_a)
    assert t2 == pytest.approx(t, rel=1e-12)
    order = math.log2(rel(got, exact) / rel(got2, exact2))
    print(f"{integrator}: vs its step composition {rel(got, y):.2e}, vs the exact "
          f"solution {rel(got, exact):.2e} (order {order:.2f}), operator once after "
          f"{rel(once_after, y):.2e}")
    # Round-off of 400 steps (ghill, rk4: the same matrices in another order), and
    # the adaptive integrators' own error (IAS15 with dt = P/200 is at machine
    # precision, BS at its default 1e-9 tolerance per step).
    tol = 1e-11 if integrator in ("ghill", "rk4", "ias15") else 1e-8
    assert rel(got, y) < tol
    # The operator did act (the velocity decays as exp(t/(2 tau_a)) ...) ...
    assert rel(got, expm(hill_matrix(FREQS) * t) @ X0) > 0.1
    if integrator in ("ghill", "rk4"):
        # ... half before and half after: one application after each step is
        # another answer at this tolerance, and the splitting is symmetric, so
        # second order (halving dt divides the error by 4: exponent within 0.2).
        assert rel(once_after, y) > 100 * tol
        assert abs(order - 2.0) < 0.2
    else:
        # ... once after each step (REBOUNDx's choice for these): first order.
        assert abs(order - 1.0) < 0.2


def test_track_min_distance_records_the_closest_approach_under_ghill() -> None:
    # A recorder (REBOUNDx gives it a step after every step whatever the
    # integrator): the closest approach to the source particle over the step ends,
    # from the exact flow (ghill follows a free particle exactly).  The particle
    # starts 40 m ahead on an orbit 3 m further out, drifts back at Psi x < 0 and
    # passes the source.
    x0 = np.array([3.0, 40.0, 0.2, 1e-4, FREQS.Psi * 3.0, 0.0])
    sim = new_sim(x0)
    attach(sim, "ghill", DT)
    rebx = sim._extras_ref
    rebx.add_operator(rebx.load_operator("track_min_distance"))
    sim.particles[1].params["min_distance"] = 1e30
    n = 400
    sim.steps(n)
    F = expm(hill_matrix(FREQS) * DT)
    y, dist = x0.copy(), []
    for _ in range(n):
        y = F @ y
        dist.append(float(np.linalg.norm(y[:3])))
    k = int(np.argmin(dist))
    assert 0 < k < n - 1 and dist[k] < 10.0          # a closest approach mid-run
    assert sim.particles[1].params["min_distance"] == pytest.approx(dist[k], rel=1e-10)


# ------------------------------------------------------------- 2. forces ---
@pytest.mark.parametrize("integrator", ALL)
def test_position_and_velocity_dependent_reboundx_forces(integrator: str) -> None:
    # central_force (gamma = 1: a = A r toward the source) and modify_orbits_forces
    # (tau_a: a = v/(2 tau_a)) as REBOUNDx forces.  One step is
    #   ghill: F(dt/2) kick(dt) F(dt/2), the kick v += dt (A r + v/(2 tau_a)) at the
    #          drifted state (the force sees the velocity before the kick),
    #   rk4:   RK4 on the whole linear system,
    # and ias15/bs follow the exact solution exp(M t).
    A_c = -(0.4 * OMEGA) ** 2
    tau_a = -3.0 * FREQS.period
    sim = new_sim(X0)
    attach(sim, integrator, DT)
    rebx = sim._extras_ref
    central = rebx.load_force("central_force")
    rebx.add_force(central)
    sim.particles[0].params["Acentral"] = A_c
    sim.particles[0].params["gammacentral"] = 1.0
    damp = rebx.load_force("modify_orbits_forces")
    rebx.add_force(damp)
    sim.particles[1].params["tau_a"] = tau_a
    dts = run(sim, 400, dt_max=DT)
    M = hill_matrix(FREQS, A_central=A_c, tau_a=tau_a)
    exact = expm(M * sum(dts)) @ X0
    got = state(sim)
    if integrator in ("ghill", "rk4"):
        kick = np.eye(6)
        kick[3:6, 0:3] = DT * A_c * np.eye(3)
        kick[3:6, 3:6] += DT / (2 * tau_a) * np.eye(3)
        half = expm(hill_matrix(FREQS) * DT / 2)
        step = half @ kick @ half if integrator == "ghill" else taylor4(M * DT)
        y = np.linalg.matrix_power(step, 400) @ X0
        assert rel(got, y) < 1e-11                  # round-off of 400 steps
    without = expm(hill_matrix(FREQS) * sum(dts)) @ X0
    print(f"{integrator}: vs exact {rel(got, exact):.2e}; forces change the answer by "
          f"{rel(without, exact):.2e}")
    assert rel(without, exact) > 0.3                 # both forces matter
    # ghill is first order in the velocity-dependent force (its kick takes the
    # velocity before the kick): ~dt/(4|tau_a|) = 4e-4 relative; rk4 is fourth
    # order (1e-8 at P/200); ias15 machine precision, bs its 1e-9 tolerance.
    bound = {"ghill": 2e-3, "rk4": 1e-7, "ias15": 1e-11, "bs": 1e-7}[integrator]
    assert rel(got, exact) < bound


def test_no_copy_folding_with_another_reboundx_force() -> None:
    # A REBOUNDx force (central_force from particle 0) adds accelerations between
    # ghill's first drift and the exact contact operator, whose copy loop gives the
    # half kick with them: that loop must stay in the operator (csrc/contact_copy.h),
    # so Contacts.fold changes nothing, and the force does change the run.
    states = {}
    for fold, force in ((True, True), (False, True), (True, False)):
        p = ringplug.Patch(N=400, box_x=60.0, box_y=60.0, seed=2, progress=False)
        p.contacts.fold = fold
        if force:
            rebx = p.sim._extras_ref
            central = rebx.load_force("central_force")
            rebx.add_force(central)
            p.sim.particles[0].params["Acentral"] = -1e-9
            p.sim.particles[0].params["gammacentral"] = 1.0
        p.sim.steps(40)
        states[fold, force] = (all_states(p.sim), p.contacts.folded_copies)
    assert np.array_equal(states[True, True][0], states[False, True][0])
    assert states[True, True][1] == 0 and states[True, False][1] == 40
    assert not np.array_equal(states[True, True][0], states[True, False][0])


def test_ghill_is_second_order_for_a_position_dependent_force() -> None:
    # drift-kick-drift with the exact Hill flow as the drift is a symmetric
    # (Strang) splitting: for a position-dependent force (central_force, a = A r)
    # the global error falls as dt^2.  Against the matrix exponential of the whole
    # linear system; halving dt must divide the error by 4 (exponent 2 +- 0.05: at
    # P/50 .. P/200 the error is far above round-off and the asymptotic regime is
    # reached; measured 2.003, 2.001).
    A_c = -(0.4 * OMEGA) ** 2
    M = hill_matrix(FREQS, A_central=A_c)
    errors = []
    for n in (50, 100, 200):
        sim = new_sim(X0)
        attach(sim, "ghill", FREQS.period / n)
        rebx = sim._extras_ref
        central = rebx.load_force("central_force")
        rebx.add_force(central)
        sim.particles[0].params["Acentral"] = A_c
        sim.particles[0].params["gammacentral"] = 1.0
        sim.steps(2 * n)                                  # two orbits
        errors.append(rel(state(sim), expm(M * sim.t) @ X0))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    print(f"ghill with central_force: errors {errors}, orders {orders}")
    for p in orders:
        assert abs(p - 2.0) < 0.05


# ---------------------------------------------------------- 3. refusals ---
@pytest.mark.parametrize("integrator,words", [
    ("leapfrog", "start-of-step velocity"), ("whfast", "central body"),
    ("saba", "central body"), ("mercurius", "central body"), ("trace", "central body"),
    ("whfast512", "central body"), ("sei", "twice"), ("janus", "position-dependent"),
    ("eos", "position-dependent"), ("none", "does not integrate"),
    ("nonsense", "not known"),
])
def test_integrators_that_cannot_carry_the_hill_terms_are_refused(integrator, words) -> None:
    sim = new_sim(X0)
    before = str(sim.integrator)
    with pytest.raises(ValueError, match=words) as e:
        ringplug.attach(sim, FREQS, integrator)
    assert "'ghill', 'rk4', 'ias15', 'bs'" in str(e.value)
    assert "\n" not in str(e.value)
    assert str(sim.integrator) == before and not sim.extras    # nothing attached


def test_leapfrog_refusal_is_deserved() -> None:
    # REBOUND's leapfrog with the Coriolis term as a force at the start-of-step
    # velocity (a REBOUNDx force in Python, as a user would write it): a free
    # epicycle grows although the exact solution keeps its amplitude.
    sim = new_sim(X0)
    sim.integrator = "leapfrog"
    sim.dt = FREQS.period / 300
    rebx = reboundx.Extras(sim)
    hill = rebx.create_force("python_hill")
    hill.force_type = "vel"
    f = FREQS

    def accel(simp, force, particles, n):
        for i in range(n):
            p = particles[i]
            p.ax += 2 * f.Omega * p.vy - (f.kappa**2 - 4 * f.Omega**2) * p.x
            p.ay += -2 * f.Omega * p.vx
            p.az += -f.nu2 * p.z

    hill.update_accelerations = accel
    rebx.add_force(hill)
    sim.steps(3000)                                  # 10 orbits
    exact = expm(hill_matrix(f) * sim.t) @ X0
    print(f"leapfrog: x = {sim.particles[1].x:.4g} m, exact {exact[0]:.6g} m")
    assert abs(sim.particles[1].x) > 3 * abs(exact[0])


def test_operators_under_ias15_bs_ghill_rk4_with_attach_before_or_after() -> None:
    # An operator added before attach (REBOUNDx placed it for ias15, once after)
    # keeps its place under ghill: it is not given a second one.
    sim = new_sim(X0, mass=3400.0)
    rebx = reboundx.Extras(sim)
    quiet_add_operator(rebx, rebx.load_operator("modify_mass"))
    sim.particles[1].params["tau_mass"] = -1e5
    attach(sim, "ghill", 10.0)
    sim.steps(100)
    assert sim.particles[1].m == pytest.approx(3400.0 * (1 - 1e-4) ** 100, rel=1e-13)


# ------------------------------------------------------------ 4. the guard ---
@pytest.mark.parametrize("integrator,other", [("ghill", "leapfrog"), ("rk4", "ghill"),
                                              ("ghill", "ias15"), ("ias15", "leapfrog"),
                                              ("bs", "ghill")])
def test_changing_the_integrator_after_attach_stops_at_the_next_step(integrator, other):
    sim = new_sim(X0)
    hill = attach(sim, integrator, DT)
    sim.steps(10)
    before = all_states(sim)
    t, steps = sim.t, sim.steps_done
    sim.integrator = other
    for attempt in (lambda: sim.steps(5), lambda: sim.integrate(sim.t + 10 * DT)):
        with pytest.raises(RuntimeError, match="after ringplug.attach") as e:
            attempt()
        assert "\n" not in str(e.value)
        # the refused step was undone: particles, time and step count as before
        assert np.array_equal(all_states(sim), before)
        assert sim.t == t and sim.steps_done == steps
    with pytest.raises(RuntimeError, match="stale"):
        hill.frequencies                             # noqa: B018
    with pytest.raises(RuntimeError, match="stale"):
        hill.frequencies = FREQS
    assert "stale" in repr(hill)
    # Attaching anew to a fit integrator carries on with the Hill terms.
    new = ringplug.attach(sim, FREQS, "ias15" if other == "leapfrog" else other)
    sim.integrate(sim.t + FREQS.period)
    exact = expm(hill_matrix(FREQS) * sim.t) @ X0
    assert rel(state(sim), exact) < 1e-6             # ghill/rk4/bs/ias15 at P/200
    assert new.frequencies.kappa == FREQS.kappa


def _refusal(case: str) -> rebound.Simulation:
    """A simulation whose next step the guard refuses, for each reason it knows."""
    integrator = {"ghill->leapfrog": "ghill", "ghill again": "ghill",
                  "ghill->ghill_rk4": "ghill", "rk4->ghill": "rk4", "rk4 again": "rk4",
                  "ias15->leapfrog": "ias15", "no hill force": "ias15",
                  "second extras": "rk4", "additional_forces": "bs"}[case]
    sim = new_sim(X0)
    attach(sim, integrator, DT)
    if "->" in case:
        sim.integrator = case.split("->")[1]
    elif case == "rk4 again":
        sim.integrator = "ghill_rk4"
    elif case == "ghill again":
        sim.integrator = "ghill"
    elif case == "no hill force":
        sim._extras_ref.remove_force(sim._extras_ref.get_force("ringplug_hill"))
    elif case == "second extras":
        replace_extras_unchecked(sim)
    else:
        sim.additional_forces = lambda s: None
    return sim


@pytest.mark.parametrize(("case", "ending"), [
    ("ghill->leapfrog", "Set sim.integrator = 'ghill' again, or call "
                        "ringplug.attach(sim, freqs, integrator) anew."),
    ("ghill again", "Attach the Hill terms anew with ringplug.attach(sim, freqs, 'ghill')."),
    ("rk4 again", "Attach the Hill terms anew with ringplug.attach(sim, freqs, 'rk4')."),
    # the other Hill integrator has the Hill terms, but a new state without frequencies;
    # attach's name of ghill_rk4 is 'rk4' ('ghill_rk4' it refuses)
    ("ghill->ghill_rk4", "after ringplug.attach, which made a new 'ghill_rk4' state without "
                         "frequencies: step refused and undone. Set sim.integrator = 'ghill' "
                         "again, or ringplug.attach(sim, freqs, 'rk4') anew."),
    ("rk4->ghill", "after ringplug.attach, which made a new 'ghill' state without "
                   "frequencies: step refused and undone. Set sim.integrator = 'ghill_rk4' "
                   "again, or ringplug.attach(sim, freqs, 'ghill') anew."),
    ("ias15->leapfrog", "Set sim.integrator = 'ias15' again, or call "
                        "ringplug.attach(sim, freqs, integrator) anew."),
    ("no hill force", "Attach the Hill terms anew with ringplug.attach."),
    ("second extras", "to reach the extras ringplug attached."),
    ("additional_forces", "create_force, add_force; README, REBOUNDx)."),
])
def test_every_guard_refusal_reaches_python_whole(case: str, ending: str) -> None:
    # REBOUND keeps 255 characters of a message (REB_STRING_SIZE_MAX): a longer
    # one lost its advice, what to do, at the cut.
    sim = _refusal(case)
    with pytest.raises(RuntimeError) as e:
        sim.steps(1)
    assert str(e.value).endswith(ending), str(e.value)


@pytest.mark.parametrize(("case", "advice"), [("ghill->ghill_rk4", "rk4"),
                                               ("rk4->ghill", "ghill"),
                                               ("rk4 again", "rk4")])
def test_the_refusals_attach_advice_works_as_given(case: str, advice: str) -> None:
    sim = _refusal(case)
    with pytest.raises(RuntimeError, match=f"ringplug.attach\\(sim, freqs, '{advice}'\\)"):
        sim.steps(1)
    hill = ringplug.attach(sim, FREQS, advice)        # as the message says
    t0, x0 = sim.t, state(sim)
    sim.steps(200)
    assert hill.frequencies.Omega == OMEGA
    exact = expm(hill_matrix(FREQS) * (sim.t - t0)) @ x0
    assert rel(state(sim), exact) < 1e-6, rel(state(sim), exact)   # the Hill terms act


def test_selecting_ghill_again_after_attach_is_refused() -> None:
    sim = new_sim(X0)
    attach(sim, "ghill", DT)
    sim.integrator = "ghill"                         # fresh state: no frequencies
    with pytest.raises(RuntimeError, match="selected again"):
        sim.steps(1)


def test_ias15_to_bs_carries_the_hill_force() -> None:
    sim = new_sim(X0)
    hill = attach(sim, "ias15", DT)
    sim.integrate(FREQS.period)
    sim.integrator = "bs"                           # also fit for the Hill force
    sim.integrate(2 * FREQS.period)
    assert hill.frequencies.Omega == OMEGA
    exact = expm(hill_matrix(FREQS) * sim.t) @ X0
    assert rel(state(sim), exact) < 1e-7


def test_removing_the_hill_force_is_refused_at_the_next_step() -> None:
    sim = new_sim(X0)
    attach(sim, "ias15", DT)
    rebx = sim._extras_ref
    rebx.remove_force(rebx.get_force("ringplug_hill"))
    with pytest.raises(RuntimeError, match="Hill force was removed"):
        sim.steps(1)


@pytest.mark.parametrize("integrator", ALL)
def test_a_second_reboundx_extras_is_refused_before_it_drops_ringplugs(integrator) -> None:
    # The REBOUND habit rebx = reboundx.Extras(sim) after attach replaced the Extras
    # carrying the Hill force (ias15/bs), contacts, gravity and the guard: under
    # ias15/bs nothing of ringplug's ran any more, and a particle moved on a straight
    # line without an error (new-user trial).  Refused now, before REBOUNDx changes
    # anything: the run goes on bit for bit like one never asked.
    sim, ref = new_sim(X0), new_sim(X0)
    for s in (sim, ref):
        attach(s, integrator, DT)
        s.steps(2)
    with pytest.raises(ValueError, match=r"reboundx.Extras\(sim\): .*ringplug_hill_guard.*"
                                         r"ringplug.extras_for\(sim\)"):
        reboundx.Extras(sim)
    for s in (sim, ref):
        s.integrate(FREQS.period)
    assert np.array_equal(all_states(sim), all_states(ref)) and sim.t == ref.t
    exact = expm(hill_matrix(FREQS) * sim.t) @ X0   # and the Hill terms acted
    assert rel(state(sim), exact) < 1e-6, rel(state(sim), exact)


@pytest.mark.parametrize("integrator", ["ghill", "rk4"])
def test_extras_replaced_unchecked_are_refused_at_the_next_step(integrator: str) -> None:
    # Past ringplug's check (REBOUNDx's own __init__, or rebx_initialize from C) the
    # replacement still stops ghill/rk4 at their next step; under ias15/bs it is not
    # caught (README).
    sim = new_sim(X0)
    attach(sim, integrator, DT)
    sim.steps(2)
    before, t = all_states(sim), sim.t
    replace_extras_unchecked(sim)
    with pytest.raises(RuntimeError, match="extras were replaced"):
        sim.steps(1)
    assert sim.t == t and np.array_equal(all_states(sim), before)   # no step taken
    assert sim.steps_done == 2


def guarded_sim(integrator: str) -> rebound.Simulation:
    """ias15/bs: the Hill force alone; ghill/rk4: a patch with contacts and cut-off
    self-gravity (REBOUNDx forces under every integrator)."""
    if integrator in ("ghill", "rk4"):
        return patch_sim(integrator)
    sim = new_sim(X0)
    attach(sim, integrator, DT)
    return sim


def no_force(sim: object, force: object, particles: object, N: int) -> None:
    """A REBOUNDx force callback that adds nothing."""


@pytest.mark.parametrize("integrator", ALL)
def test_replacing_additional_forces_after_attach_is_refused(integrator: str) -> None:
    # REBOUNDx's forces (the Hill force under ias15/bs; contacts and self-gravity
    # under all four) act only through REBOUND's additional_forces pointer, which a
    # function of the user's own would replace: the trial's ias15 free particle then
    # ran without Coriolis and tidal terms, without a word.
    sim = guarded_sim(integrator)
    sim.steps(2)
    before, t, steps = all_states(sim), sim.t, sim.steps_done
    sim.additional_forces = lambda s: None           # the usual REBOUND habit
    names = "ringplug_hill" if integrator in ("ias15", "bs") else "ringplug_.*"
    with pytest.raises(RuntimeError, match=r"sim.additional_forces was replaced after "
                       rf"attach, dropping REBOUNDx's forces \({names}\): step refused\. "
                       r"Add your force as a REBOUNDx force instead \(ringplug.extras_for"
                       r"\(sim\): create_force, add_force; README, REBOUNDx\)\.$"):
        sim.steps(1)
    assert sim.t == t and sim.steps_done == steps    # no step taken
    assert np.array_equal(all_states(sim), before)


def _stopped(sim: rebound.Simulation, integrator: str, spoil: object, message: str) -> None:
    """Spoil sim after two steps; the next steps must stop with exactly ``message`` (a
    regex), within REBOUND's 255 characters: under ghill/rk4 before the step (nothing
    of it taken), under ias15/bs after it (REBOUND takes that one step)."""
    sim.steps(2)
    before, t, steps = all_states(sim), sim.t, sim.steps_done
    spoil(sim)
    with pytest.raises(RuntimeError) as e:
        sim.steps(3)
    assert re.fullmatch(message, str(e.value)), str(e.value)
    assert len(str(e.value)) <= 255
    if integrator in ("ghill", "rk4"):
        assert sim.t == t and sim.steps_done == steps
        assert np.array_equal(all_states(sim), before)
    else:
        assert sim.steps_done == steps + 1


@pytest.mark.parametrize("which", ["pre", "post"])
@pytest.mark.parametrize("integrator", ALL)
def test_replacing_a_step_walk_after_attach_stops_the_run(integrator: str, which: str) -> None:
    # REBOUNDx runs its operators (ringplug's guard and streaming sums, the user's
    # own) through REBOUND's pre-/post-timestep pointers; a function of the user's
    # set there dropped them all without a word.
    _stopped(guarded_sim(integrator), integrator,
             lambda sim: setattr(sim, f"{which}_timestep_modifications", lambda s: None),
             rf"ringplug: sim\.{which}_timestep_modifications was replaced after attach, "
             r"dropping REBOUNDx's operators \(ringplug_[^)]*\): stopped\. Add yours as a "
             r"REBOUNDx operator \(ringplug\.extras_for\(sim\): create_operator, "
             r"add_operator; README\)\.")


def _spoil_shear(how: str) -> object:
    def spoil(sim: rebound.Simulation) -> None:
        if how == "integrator.kappa":
            sim.integrator.kappa = 1.2 * sim.integrator.kappa
        else:
            sim.OMEGA = 1.1 * sim.OMEGA
    return spoil


@pytest.mark.parametrize("how", ["integrator.kappa", "sim.OMEGA"])
@pytest.mark.parametrize("integrator", ALL)
def test_a_shear_rate_apart_from_the_frequencies_stops_the_run(integrator: str,
                                                               how: str) -> None:
    # REBOUND's shear boundary moves a body crossing x = +-Lx/2 at 1.5 sim.OMEGA,
    # which attach sets to -2 Psi/3. kappa set on ghill's state alone (README
    # shows the fields), or sim.OMEGA = Omega (sei's habit), left the boundary's
    # velocity shift 17 % wrong in a new user's trial, without a word.
    if how == "integrator.kappa" and integrator in ("ias15", "bs"):
        pytest.skip("the frequencies of ias15/bs live in the Hill force, not sim.integrator")
    _stopped(patch_sim(integrator), integrator, _spoil_shear(how),   # a shear-periodic box
             r"ringplug: sim\.OMEGA = \S+ is not -2 Psi/3 = \S+ of the Hill frequencies, "
             r"so the shear boundary would shift wrongly: stopped\. Set them with "
             r"hill\.frequencies = ringplug\.Frequencies\(\.\.\.\), which sets both\.")


def _no_op(sim: object, op: object, dt: float) -> None:
    """A REBOUNDx operator step that changes nothing."""


def _add_no_op(rebx: reboundx.Extras, pointer: str) -> None:
    """Add a force (for ``additional_forces``) or an operator (for a step walk) that
    does nothing, the REBOUNDx way, as the refusal advises."""
    if pointer == "additional_forces":
        effect = rebx.create_force("my_force")
        effect.force_type = "vel"
        effect.update_accelerations = no_force
        add = rebx.add_force
    else:
        effect = rebx.create_operator("my_operator")
        effect.operator_type = "recorder"
        effect.step_function = _no_op

        def add(op: object) -> None:
            rebx.add_operator(op, dtfraction=1.0, timing="pre")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", f"REBOUNDx Warning: {pointer} was set")
        add(effect)


@pytest.mark.parametrize(("integrator", "pointer"), [
    ("ias15", "additional_forces"), ("ghill", "pre_timestep_modifications")])
def test_the_advice_for_a_replaced_pointer_works(integrator: str, pointer: str) -> None:
    # Adding the function through REBOUNDx (a force, an operator), as the refusal
    # says, sets REBOUNDx's walk again: the run then goes on bit for bit as one
    # that never replaced it (a force or operator that does nothing changes no bit).
    ref = guarded_sim(integrator)
    ref.steps(5)
    sim = guarded_sim(integrator)
    sim.steps(2)
    setattr(sim, pointer, lambda s: None)
    with pytest.raises(RuntimeError, match=f"sim.{pointer} was replaced"):
        sim.steps(1)
    _add_no_op(ringplug.extras_for(sim), pointer)
    sim.steps(3)
    assert np.array_equal(all_states(sim), all_states(ref)) and sim.t == ref.t


@pytest.mark.parametrize("add", ["contacts", "self-gravity", "body force", "ias15 attach"])
def test_adding_a_reboundx_force_over_own_additional_forces_is_refused(add: str) -> None:
    # Under ghill without REBOUNDx forces the user's sim.additional_forces acts (next
    # test); a ringplug REBOUNDx force added then replaced it without a word (REBOUNDx
    # only warned): a new user's trial.  Refused now, before anything changes.
    sim = new_sim(X0)
    if add == "ias15 attach":                        # REBOUNDx attached, no force yet
        reboundx.Extras(sim)
    else:
        attach(sim, "ghill", DT)
    calls = []
    sim.additional_forces = lambda s: calls.append(1)
    with pytest.raises(ValueError, match="sim.additional_forces is already set"):
        if add == "contacts":
            ringplug.add_contacts(sim, 0.5, t_contact=100.0)
        elif add == "self-gravity":
            ringplug.add_self_gravity(sim, "basic")
        elif add == "body force":
            ringplug.add_body_force(sim, ringplug.Spheroid(mass=5.68e26, a_r=6.0e7,
                                                         a_z=5.4e7))
        else:
            ringplug.attach(sim, FREQS, "ias15")
    if add != "ias15 attach":
        sim.steps(2)                                 # the user's force still acts
        assert len(calls) == 2


def test_own_additional_forces_without_reboundx_forces_is_allowed() -> None:
    # Under ghill without contacts or gravity REBOUNDx carries no force: a
    # function in additional_forces is then the only force and does act.
    sim = new_sim(X0)
    attach(sim, "ghill", DT)
    free = new_sim(X0)
    attach(free, "ghill", DT)

    def push(s: object) -> None:
        sim.particles[1].az += 1e-9                  # m/s^2

    sim.additional_forces = push
    sim.steps(10)
    free.steps(10)
    assert sim.particles[1].vz != free.particles[1].vz


@pytest.mark.parametrize("integrator", ALL)
def test_attach_twice_raises(integrator: str) -> None:
    sim = new_sim(X0)
    hill = ringplug.attach(sim, FREQS, integrator)
    with pytest.raises(ValueError, match="already attached"):
        ringplug.attach(sim, FREQS, integrator)
    with pytest.raises(ValueError, match="already attached"):
        ringplug.attach(sim, FREQS, "ghill" if integrator != "ghill" else "rk4")
    assert hill.frequencies.Omega == OMEGA           # the first attach still holds


# ------------------------------------------------------ 5. units, gravity ---
def test_g_not_si_with_gravity_on_is_refused() -> None:
    sim = rebound.Simulation()                       # REBOUND's G = 1, gravity 'basic'
    sim.add(m=1.0, x=1.0)
    with pytest.raises(ValueError, match=r"sim.G = 1 is not the SI value .* gravity = 'basic'"):
        ringplug.attach(sim, FREQS)
    assert not sim.extras and str(sim.integrator) == "ias15"


def test_contacts_and_self_gravity_refuse_g_not_si() -> None:
    # The 236 m/s case: contacts on a hand-built simulation, REBOUND's G = 1 and
    # gravity 'basic', without ringplug.attach.
    sim = rebound.Simulation()
    sim.add(m=3770.0, r=1.0)
    sim.add(m=3770.0, r=1.0, x=5.0)
    with pytest.raises(ValueError, match="add_contacts: sim.G = 1 is not the SI value"):
        ringplug.add_contacts(sim, 0.5, t_contact=10.0)
    with pytest.raises(ValueError, match="add_self_gravity: sim.G = 1 is not the SI value"):
        ringplug.add_self_gravity(sim, "basic")
    assert not sim.extras                            # nothing attached
    sim.gravity = "none"                             # no gravity: G is not used
    ringplug.add_contacts(sim, 0.5, t_contact=10.0)


def test_g_not_si_without_gravity_warns_once() -> None:
    sim = rebound.Simulation()
    sim.gravity = "none"
    with pytest.warns(RuntimeWarning, match="not the SI value") as rec:
        ringplug.attach(sim, FREQS)
    assert len(rec) == 1


def test_rebound_gravity_unasked_warns_and_asked_is_silent() -> None:
    sim = rebound.Simulation()
    sim.G = G                                        # gravity stays REBOUND's 'basic'
    with pytest.warns(RuntimeWarning, match="sim.gravity = 'basic'"):
        ringplug.attach(sim, FREQS)
    sim = rebound.Simulation()
    sim.G = G
    sim.gravity = "tree"
    sim.boundary = "shear"
    sim.root_size = 100.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ringplug.attach(sim, FREQS, rebound_gravity=True)


# ---------------------------------------------------------- 6. restore ---
def patch_sim(integrator: str, seed: int = 1, friction: float = 0.0) -> rebound.Simulation:
    """A small self-gravitating, colliding shear patch built by hand."""
    rng = np.random.default_rng(seed)
    sim = rebound.Simulation()
    sim.G = G
    sim.gravity = "none"
    sim.boundary = "shear"
    sim.root_size = 60.0
    sim.dt = 2.5
    ringplug.attach(sim, FREQS, integrator)
    for q in spread_spheres(rng, 150, 30.0):
        sim.add(m=3770.0, r=1.0, x=q[0], y=q[1], z=q[2], vx=rng.normal(0, 2e-3),
                vy=FREQS.Psi * q[0] + rng.normal(0, 2e-3), vz=rng.normal(0, 1e-3))
    ringplug.add_contacts(sim, 0.5, t_contact=40.0, friction=friction)
    ringplug.add_self_gravity(sim, "cutoff", every=5, cutoff=20.0)
    ringplug.add_streaming_flux(sim)
    return sim


def reload(sim: rebound.Simulation, path: str) -> rebound.Simulation:
    sim.save_to_file(path)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "You have to reset function pointers")
        return rebound.Simulation(path)


@pytest.mark.parametrize("integrator", ["ghill", "rk4"])
def test_restore_continues_bit_for_bit(integrator: str, tmp_path) -> None:
    a = patch_sim(integrator)
    a.steps(100)                                     # a gravity refresh (every 5)
    b = reload(a, str(tmp_path / "sim.bin"))
    restored = ringplug.restore(b)
    assert restored.contacts.eps_n == 0.5 and restored.contacts.t_contact == 40.0
    assert restored.gravity.module == "cutoff" and restored.gravity.every == 5
    assert restored.gravity.cutoff == 20.0 and restored.streaming is not None
    assert restored.hill.frequencies.kappa == FREQS.kappa
    a_contacts = a._extras_ref.get_force("ringplug_contacts")
    assert a_contacts is not None
    a.steps(300)
    b.steps(300)
    assert restored.contacts.impacts > 0             # the patch collides after restore
    assert np.array_equal(all_states(a), all_states(b))
    assert a.t == b.t


def test_restore_with_friction_warns_that_springs_and_spins_start_from_zero(tmp_path) -> None:
    # Friction's per-pair tangential springs and the particles' spins live in the
    # contact force's C state, which a REBOUND .bin file does not hold: restore
    # says so once, and the warning is deserved (the continuation differs).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")              # the friction accuracy warning
        a = patch_sim("ghill", friction=0.5)
    a.steps(100)                                     # a gravity refresh (every 5)
    b = reload(a, str(tmp_path / "sim.bin"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        restored = ringplug.restore(b)
    said = [w for w in caught if "tangential springs" in str(w.message)]
    assert len(said) == 1 and said[0].category is RuntimeWarning
    assert "\n" not in str(said[0].message)
    assert re.search(r"friction's tangential springs and the particles' spins are not in a "
                     r"REBOUND \.bin file: the run continues from zero springs and spins; "
                     r"resume from a ringplug run file's checkpoint", str(said[0].message))
    assert restored.contacts.friction == 0.5
    assert not np.any(restored.contacts.spins())     # what the warning says
    a.steps(300)
    b.steps(300)
    assert not np.array_equal(all_states(a), all_states(b))


def test_restore_from_a_simulationarchive_snapshot(tmp_path) -> None:
    # Later snapshots of an archive store only what changed; the record is in the
    # first and must reach the reconstructed snapshot.
    a = patch_sim("ghill")
    path = str(tmp_path / "archive.bin")
    a.save_to_file(path)
    a.steps(50)
    a.save_to_file(path)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "You have to reset function pointers")
        b = rebound.Simulationarchive(path)[1]
    restored = ringplug.restore(b)
    assert restored.contacts is not None and restored.gravity.every == 5
    a.steps(100)
    b.steps(100)
    assert np.array_equal(all_states(a), all_states(b))


def test_restore_warns_between_gravity_refreshes_and_refuses_the_rest(tmp_path) -> None:
    a = patch_sim("ghill")
    a.steps(7)
    b = reload(a, str(tmp_path / "sim.bin"))
    with pytest.warns(RuntimeWarning, match="2 steps after a gravity refresh"):
        ringplug.restore(b)
    with pytest.raises(ValueError, match="already attached"):
        ringplug.restore(b)
    c = new_sim(X0)
    ringplug.attach(c, FREQS, "ias15")
    d = reload(c, str(tmp_path / "ias15.bin"))
    with pytest.raises(ValueError, match="REBOUND does not save"):
        ringplug.restore(d)
    e = new_sim(X0)
    e.integrator = "ghill"                           # frequencies by hand, no attach
    e.integrator.Omega, e.integrator.kappa, e.integrator.nu2 = OMEGA, OMEGA, OMEGA**2
    f = reload(e, str(tmp_path / "hand.bin"))
    with pytest.raises(ValueError, match="no ringplug record"):
        ringplug.restore(f)


# -------------------------------------------------------- 7. README example ---
def test_readme_reboundx_example_runs() -> None:
    readme = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                          "README.md")
    with open(readme, encoding="utf-8") as fh:
        text = fh.read()
    section = text[text.index("## REBOUNDx"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    namespace: dict = {}
    exec(compile(code, "README.md (REBOUNDx)", "exec"), namespace)   # noqa: S102
    assert namespace["sim"].particles[1].m < 1000.0

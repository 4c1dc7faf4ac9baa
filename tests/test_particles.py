"""Ring physics beyond identical smooth spheres: size distributions, Bridges restitution.

Size distributions dN/dr ∝ r^-q (`ringplug.particles`), their placement and the Patch's
optical depth; the velocity-dependent restitution of Bridges et al. (1984) with the damping
of each contact chosen at its onset and kept in the contact history (both schemes), and
its checkpoint.
"""

from __future__ import annotations

import math
import os
import tempfile
import warnings

import numpy as np
import pytest
import rebound
from scipy.constants import G
from scipy.spatial import cKDTree

import ringplug
from ringplug import Frequencies, attach
from ringplug.contact import add_contacts, bridges_restitution
from ringplug.diagnostics import particle_state
from ringplug.particles import SizeDistribution, effective_radius, random_positions_mixed
from ringplug.patch import Patch, PatchConfig, config_from_mapping, load_config

SD = {"q": 3.0, "r_min": 0.5, "r_max": 2.0}


# -- size distributions -----------------------------------------------------------------


def test_power_law_radii_have_the_distributions_moments() -> None:
    sd = SizeDistribution(**SD)
    r = sd.sample(200_000, np.random.default_rng(1))
    assert r.min() >= 0.5 and r.max() <= 2.0
    for k in (1.0, 2.0, 3.0):
        # 5 standard errors of the sample mean of r^k
        err = np.std(r**k) / math.sqrt(len(r))
        assert abs(np.mean(r**k) - sd.moment(k)) < 5 * err, k
    # the CDF of r^-3 on [a, b]: F(r) = (a^-2 - r^-2)/(a^-2 - b^-2); KS distance of 200k
    # draws is ~1/sqrt(n) = 0.002
    rs = np.sort(r)
    F = (0.5**-2 - rs**-2) / (0.5**-2 - 2.0**-2)
    assert np.max(np.abs(F - np.arange(1, len(rs) + 1) / len(rs))) < 0.006
    # q = 1 is the logarithmic special case
    r1 = SizeDistribution(1.0, 1.0, 10.0).sample(100_000, np.random.default_rng(2))
    assert abs(np.mean(np.log10(r1)) - 0.5) < 5 * np.std(np.log10(r1)) / math.sqrt(len(r1))
    assert sd.effective_radius == pytest.approx(sd.moment(3) / sd.moment(2), rel=1e-15)
    assert effective_radius(np.full(7, 0.7)) == np.mean(np.full(7, 0.7))


@pytest.mark.parametrize("bad, match", [
    ({"q": 3.0, "r_min": 2.0, "r_max": 1.0}, "r_min < r_max"),
    ({"q": 3.0, "r_min": 0.0, "r_max": 1.0}, "r_min"),
    ({"q": float("nan"), "r_min": 0.5, "r_max": 1.0}, "q"),
    ({"q": 3.0, "r_min": 0.5}, "missing r_max"),
    ({"q": 3.0, "r_min": 0.5, "r_max": 1.0, "s": 1}, "unknown s"),
])
def test_bad_size_distributions_are_refused_by_name(bad, match) -> None:
    with pytest.raises(ValueError, match=match):
        PatchConfig(size_distribution=bad)


def test_mixed_sizes_are_placed_without_overlaps_across_periodic_faces() -> None:
    rng = np.random.default_rng(3)
    r = SizeDistribution(3.0, 0.5, 5.0).sample(3000, rng)
    pos = random_positions_mixed(r, 150.0, 150.0, 150.0, 8.0, rng)
    w = np.column_stack([pos[:, 0] % 150.0, pos[:, 1] % 150.0, pos[:, 2] + 100.0])
    pairs = cKDTree(w, boxsize=(150.0, 150.0, 400.0)).query_pairs(10.0, output_type="ndarray")
    d = w[pairs[:, 0]] - w[pairs[:, 1]]
    d[:, :2] -= 150.0 * np.round(d[:, :2] / 150.0)
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    assert np.all(dist >= r[pairs[:, 0]] + r[pairs[:, 1]])
    assert np.all(np.abs(pos[:, 2]) <= 8.0)


def test_patch_with_a_size_distribution_has_its_optical_depth_masses_and_config() -> None:
    p = Patch(box_x=200.0, box_y=200.0, tau0=0.1, size_distribution=SD, orbits=1.0,
              progress=False)
    s = particle_state(p.sim)
    sd = SizeDistribution(**SD)
    assert p.n_particles == round(0.1 * 200.0**2 / (math.pi * sd.moment(2)))
    tau = np.sum(math.pi * s.r**2) / 200.0**2
    # tau of N sampled radii scatters by tau0 * std(r^2)/(<r^2> sqrt(N)) ~ 0.004 here
    err = 0.1 * np.std(s.r**2) / (sd.moment(2) * math.sqrt(s.n))
    assert abs(tau - 0.1) < 4 * err
    assert np.allclose(s.m, 4.0 / 3.0 * math.pi * 900.0 * s.r**3, rtol=1e-15)
    assert s.rp == pytest.approx(np.sum(s.r**3) / np.sum(s.r**2), rel=1e-14)
    # the same seed gives the same radii and positions
    q = particle_state(Patch(p.config, progress=False).sim)
    assert np.array_equal(q.r, s.r) and np.array_equal(q.x, s.x)
    # TOML round trip, also as an inline table of [particles]
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "c.toml")
        with open(path, "w") as fh:
            fh.write(p.config.to_toml())
        assert load_config(path).size_distribution == SD
        with open(path, "w") as fh:
            fh.write("[particles]\nsize_distribution = {q = 3.0, r_min = 0.5, r_max = 2.0}\n"
                     "eps_n = \"bridges\"\n")
        c = load_config(path)
        assert c.size_distribution == SD and c.eps_n == "bridges"
    d = Patch(p.config, progress=False).measure()
    # both weightings reported; for mixed sizes they differ
    assert d["c_x_box_mw"] != d["c_x_box"] and d["r_mean"] == pytest.approx(s.r.mean())


def test_identical_particles_keep_their_diagnostics_and_draws() -> None:
    """Without a size distribution nothing is drawn for radii: the same bits as before."""
    p = Patch(box_x=100.0, box_y=100.0, tau0=0.1, orbits=1.0, progress=False, seed=4)
    s = particle_state(p.sim)
    assert np.all(s.r == 1.0) and s.rp == 1.0
    d = p.measure()
    # mass-weighted = number-weighted for equal masses (to round-off)
    assert d["c_x_box_mw"] == pytest.approx(d["c_x_box"], rel=1e-12)


# -- Bridges restitution ------------------------------------------------------------------


def head_on(v: float, eps_n: object, integrator: str = "ghill", scheme: str = "auto",
            dt: float = 0.5, t_contact: float = 10.0, history: dict | None = None,
            split: int | None = None) -> tuple[float, rebound.Simulation, object]:
    """An isolated head-on impact of two 1 m, 1 kg spheres at relative speed v (m/s)."""
    sim = rebound.Simulation()
    sim.G = G
    sim.gravity = "none"
    attach(sim, Frequencies(1e-9, 1e-9, 1e-9), integrator)   # no Hill terms to speak of
    sim.dt = dt
    gap = v * dt * 2.37   # a touch inside a step, not on its boundary
    sim.add(m=1.0, r=1.0, x=-1.0 - gap / 2, vx=v / 2)
    sim.add(m=1.0, r=1.0, x=1.0 + gap / 2, vx=-v / 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        c = add_contacts(sim, eps_n, t_contact=t_contact, scheme=scheme)
    sim.steps(int((3 * dt * v + 3 * t_contact) / dt) + 10)
    return (sim.particles[1].vx - sim.particles[0].vx) / v, sim, c


@pytest.mark.parametrize("v", [1e-4, 1e-3, 1e-2, 1e-1])
def test_exact_scheme_gives_the_bridges_restitution_of_each_impact_speed(v) -> None:
    # 1e-4 to 1e-1 m/s: four decades, eps from 0.94 to 0.19.  The exact operator is the
    # closed-form flow of the contact law chosen at onset: round-off, 1e-9 is generous.
    eps, _, c = head_on(v, "bridges")
    assert c.scheme == "exact"
    assert eps == pytest.approx(bridges_restitution(v), rel=1e-9)
    assert c.contact_time == pytest.approx(10.0, rel=1e-9)   # every contact lasts t_contact
    # slower than v_c: elastic
    assert head_on(5e-5, "bridges")[0] == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("integrator, scheme, dt", [("ghill", "force", 0.1), ("rk4", "auto", 0.5)])
def test_force_scheme_applies_the_bridges_law_chosen_at_onset(integrator, scheme, dt) -> None:
    # With the force scheme each contact must behave exactly like a constant-eps contact
    # of eps(v_onset): the same law, the same discretisation (bit-level agreement up to the
    # round-off of choosing the damping in C vs Python, 1e-12).
    for v in (1e-3, 1e-2, 1e-1):
        e_law = bridges_restitution(v)
        eb = head_on(v, "bridges", integrator, scheme, dt)[0]
        ec = head_on(v, e_law, integrator, scheme, dt)[0]
        assert eb == pytest.approx(ec, rel=1e-12)
        # and within the scheme's known discretisation error of the law (100 steps per
        # contact for ghill's force: -2.3 % at eps 0.19; rk4 at 20 steps: -3.4 %)
        assert eb == pytest.approx(e_law, rel=0.04)


def checkpoint_mid_contact(friction: float, steps_before: int) -> None:
    """Three spheres with Bridges contacts (and friction), checkpointed mid-contact: the
    continuation with the contact state restored is bit-identical to the uninterrupted run,
    the one without differs (so the comparison can fail)."""
    sim = rebound.Simulation()
    sim.G = G
    sim.gravity = "none"
    attach(sim, Frequencies(1e-9, 1e-9, 1e-9), "ghill")
    sim.dt = 0.5
    sim.add(m=1.0, r=1.0, x=-1.001, vx=5e-3, vy=2e-3)
    sim.add(m=2.0, r=1.3, x=1.301, vx=-5e-3, vz=1e-3)
    sim.add(m=1.0, r=0.7, x=0.3, y=4.0, vy=-6e-3)
    kw = {"friction": friction, "eps_t": 0.7} if friction else {}
    c = add_contacts(sim, "bridges", t_contact=10.0, **kw)
    sim.steps(steps_before)
    assert c.overlapping >= 1
    state = c.get_state()
    assert len(state["pair_flags"]) >= 1
    if friction:
        assert np.any(c.spins() != 0.0)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "s.bin")
        sim.save_to_file(path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            copies = [rebound.Simulation(path), rebound.Simulation(path)]
    sim.steps(60)

    def final(s: rebound.Simulation, contacts: object) -> np.ndarray:
        return np.concatenate([contacts.spins().ravel(),
                               [getattr(p, q) for p in s.particles
                                for q in ("x", "y", "vx", "vy", "vz")]])

    ref = final(sim, c)
    for reloaded, restore_history in zip(copies, (True, False), strict=True):
        r = ringplug.restore(reloaded)
        assert r.contacts.friction == friction and r.contacts.eps_law == "bridges"
        if restore_history:
            r.contacts.set_state(state)
        reloaded.steps(60)
        # with the history: bit for bit; without it each contact's law (and spring) is
        # chosen again mid-contact, from a slowed approach, and the run differs
        assert np.array_equal(final(reloaded, r.contacts), ref) == restore_history


def test_bridges_history_is_checkpointed_and_resumes_bit_identically() -> None:
    checkpoint_mid_contact(0.0, 3)


def test_bridges_keys_are_checked_and_refused_where_they_do_not_combine() -> None:
    with pytest.raises(TypeError, match="eps_n must be a real number in"):
        PatchConfig(eps_n="salo")
    with pytest.raises(ValueError, match="eps_v_c"):
        PatchConfig(eps_n="bridges", eps_v_c=0.0)
    with pytest.raises(ValueError, match="eps_p"):
        PatchConfig(eps_n="bridges", eps_p=-1.0)
    sim = rebound.Simulation()
    sim.G = G
    sim.gravity = "none"
    sim.add(m=1.0, r=1.0)
    with pytest.raises(ValueError, match="eps_n=None"):
        add_contacts(sim, "bridges", k=1.0, c=0.0)
    assert config_from_mapping({"eps_n": "bridges", "eps_p": 0.3}).eps_p == 0.3


# -- friction and spin --------------------------------------------------------------------


def oblique(vn: float, vt: float, mu: float, eps_t: float, eps_n: float = 0.5,
            dt: float = 0.05, t_contact: float = 10.0,
            phase: float = 0.37) -> dict[str, np.ndarray]:
    """Two 1 m, 1 kg spheres meeting along x at relative normal speed vn and tangential
    (y) speed vt, no spin, touching ``phase`` of a step into the third step; their state
    after the contact."""
    sim = rebound.Simulation()
    sim.G = G
    sim.gravity = "none"
    attach(sim, Frequencies(1e-9, 1e-9, 1e-9), "ghill")
    sim.dt = dt
    gap = vn * dt * (2.0 + phase)
    sim.add(m=1.0, r=1.0, x=-1.0 - gap / 2, vx=vn / 2, vy=vt / 2)
    sim.add(m=1.0, r=1.0, x=1.0 + gap / 2, vx=-vn / 2, vy=-vt / 2)
    c = add_contacts(sim, eps_n, t_contact=t_contact, friction=mu, eps_t=eps_t)
    sim.steps(int((3 * dt * vn + 2 * t_contact) / dt) + 10)
    p0, p1 = sim.particles[0], sim.particles[1]
    d = np.array([p0.x - p1.x, p0.y - p1.y, p0.z - p1.z])
    n = d / np.linalg.norm(d)
    v = np.array([p0.vx - p1.vx, p0.vy - p1.vy, p0.vz - p1.vz])
    w = c.spins()
    vc = v - np.cross(w[0] + w[1], n)
    return {"v": v, "w": w, "vt_contact": vc - np.dot(vc, n) * n, "contacts": c}


@pytest.mark.parametrize("eps_t", [0.5, 1.0])
def test_oblique_sticking_impact_has_the_tangential_restitution_and_spin_of_the_model(eps_t):
    """mu -> infinity: the contact point's tangential velocity comes out -eps_t times its
    incoming value; the tangential impulse J = (1 + eps_t) m_t v_t with 1/m_t = 1/m* +
    R^2/I_i + R^2/I_j = 7/m for identical homogeneous spheres gives each sphere
    |dw| = R J / I = (1 + eps_t) v_t / (2.8 R) and the centres dv_t = -(2/7)(1 + eps_t) v_t.
    Tolerance 1 %: ghill's force scheme at 200 steps per contact (measured 0.25 % on
    eps_t, 0.6 % on dv_t, 0.03 % on the spin; the normal restitution is 0.5 % low there)."""
    vn, vt = 1e-3, 5e-4
    o = oblique(vn, vt, 1e3, eps_t)
    assert o["vt_contact"][1] / vt == pytest.approx(-eps_t, rel=0.01)
    assert (o["v"][1] - vt) / vt == pytest.approx(-(2.0 / 7.0) * (1.0 + eps_t), rel=0.01)
    for k in (0, 1):
        assert abs(o["w"][k][2]) == pytest.approx((1.0 + eps_t) * vt / 2.8, rel=0.01)
        assert o["w"][k][0] == 0.0 and o["w"][k][1] == 0.0
    # angular momentum about the pair's centre of mass is conserved: spins and orbital
    # motion exchange it (L_orb = m* (d x v), spins I w each)
    assert o["w"][0][2] == o["w"][1][2]


def test_tangential_restitution_is_unbiased_at_the_rings_13_steps_per_contact() -> None:
    """The force scheme's tangential dashpot sees the velocity half a kick late; at the
    ring's 12.9 steps per contact (dt = 2.5 s, t_contact = 1e-3 orbit) an eps_n = 0.5
    sticking impact's eps_t scatters with the touch phase (+-0.028 measured) but its mean
    over phases is that of the resolved impact: measured 0.5019 against 0.5023 at 200
    steps (both 0.002 above eps_t: the line of centres turns during the finite contact,
    ~ (1 + eps_n) vn t_contact / (4 R)).  1 % on the mean over ten touch phases; the
    spread below 0.05 (0.028).  So the spin-ratio excess of eps_t = 0.5 rings is not
    the step's (docs/particles.md)."""
    steps = 12.9
    coarse = np.array([-oblique(1e-3, 5e-4, 1e3, 0.5, dt=10.0 / steps, phase=k / 10.0)
                       ["vt_contact"][1] / 5e-4 for k in range(10)])
    fine = np.mean([-oblique(1e-3, 5e-4, 1e3, 0.5, dt=0.05, phase=k / 2.0)["vt_contact"][1]
                    / 5e-4 for k in range(2)])
    assert coarse.mean() == pytest.approx(fine, rel=0.01)
    assert coarse.std() < 0.05


def test_oblique_sliding_impact_takes_the_coulomb_impulse() -> None:
    """mu small: the contact slides throughout, J_t = mu J_n = mu (1 + eps_n) m* vn, so
    each spin is R J_t / I and the centres' tangential speed drops by mu (1 + eps_n) vn.
    The spin measures the tangential impulse alone: 1 % (measured 5e-5; the measured
    eps_n, 0.497 at 200 steps, is used).  The centres' y-velocity also takes the normal
    impulse's y part as the normal turns by ~ vt t_contact / (2 R) = 2.5e-3 rad during
    the contact: ~2 % of the tangential change here, so 3 %."""
    vn, vt, mu = 1e-3, 5e-4, 0.05
    o = oblique(vn, vt, mu, 0.5)
    eps_n = -o["v"][0] / vn
    J = mu * (1.0 + eps_n) * 0.5 * vn
    assert abs(o["w"][0][2]) == pytest.approx(J / 0.4, rel=0.01)
    assert o["v"][1] - vt == pytest.approx(-mu * (1.0 + eps_n) * vn, rel=0.03)
    assert o["vt_contact"][1] > 0.0   # still sliding forwards


def test_friction_spins_are_checkpointed_and_resume_bit_identically() -> None:
    checkpoint_mid_contact(0.3, 5)


def test_friction_is_refused_where_spins_cannot_be_carried() -> None:
    def sim_with(integrator: str) -> rebound.Simulation:
        sim = rebound.Simulation()
        sim.G = G
        sim.gravity = "none"
        attach(sim, Frequencies(1e-9, 1e-9, 1e-9), integrator)
        sim.dt = 0.5
        sim.add(m=1.0, r=1.0)
        return sim

    with pytest.raises(ValueError, match="needs the ghill integrator"):
        add_contacts(sim_with("rk4"), 0.5, t_contact=10.0, friction=0.5)
    with pytest.raises(ValueError, match="scheme 'force'"):
        add_contacts(sim_with("ghill"), 0.5, t_contact=10.0, friction=0.5, scheme="exact")
    with pytest.raises(ValueError, match="calibrated law"):
        add_contacts(sim_with("ghill"), None, k=1.0, c=0.1, friction=0.5)
    with pytest.raises(ValueError, match="eps_t"):
        add_contacts(sim_with("ghill"), 0.5, t_contact=10.0, friction=0.5, eps_t=0.0)
    with pytest.raises(ValueError, match="integrator = 'ghill'"):
        PatchConfig(friction=0.5, integrator="rk4")
    with pytest.raises(ValueError, match="contact_scheme"):
        PatchConfig(friction=0.5, contact_scheme="exact")
    # friction off: no spins, no history arrays, the exact scheme as before
    c = add_contacts(sim_with("ghill"), 0.5, t_contact=10.0)
    assert c.scheme == "exact" and "spins" not in c.get_state()
    assert "pair_state" not in c.get_state()
    on = add_contacts(sim_with("ghill"), 0.5, t_contact=10.0, friction=0.5)
    assert on.scheme == "force"


def test_sheared_rough_ring_reaches_rotational_equipartition() -> None:
    """A non-gravitating sheared ring of perfectly rough spheres (eps_t = 1, sticking,
    mu = 1000) heats its spins until the random rotational energy equals the random
    translational one: the analytic prediction 2(1 + b)/(14 - 5(1 + b)) for the ratio
    (Morishima & Salo 2004 confirm it in optically thin N-body rings; the same as the
    rough-sphere kinetic theory of Luding et al. 1998) is 1 at b = 1.  tau = 0.05 (thin),
    40 orbits (~7 s), averaged over the second half.  Measured 1.005 +- 0.017; allowed
    3 block errors plus 2 % for the force scheme's 13 steps per contact (the oblique
    impact's eps_t is 0.25 % off at 200 steps).  The second and last quarters agree (an
    equilibrium, not a drift)."""
    from ringplug.diagnostics import block_average
    from ringplug.particles import luding_rotational_ratio

    p = Patch(box_x=150.0, box_y=150.0, tau0=0.05, eps_n=0.5, friction=1000.0, eps_t=1.0,
              orbits=40.0, seed=3, progress=False)
    p.run(progress=False)
    ts = p.history.timeseries
    t = np.asarray(ts["t"]) / p.period
    ratio = np.asarray(ts["rot_trans_ratio"])
    mean, err = block_average(ratio[t >= 20.0])
    expect = luding_rotational_ratio(1.0)
    assert expect == pytest.approx(2 * 2.0 / (14 - 5 * 2.0), rel=1e-12)
    assert abs(mean - expect) < 3 * err + 0.02 * expect, (mean, err)
    q3, e3 = block_average(ratio[(t >= 20.0) & (t < 30.0)])
    q4, e4 = block_average(ratio[t >= 30.0])
    assert abs(q3 - q4) < 3 * math.hypot(e3, e4), (q3, e3, q4, e4)
    # the rough spheres roll with the shear flow: a negative mean spin about z in the
    # rotating frame, prograde (> 0) in the inertial one (half the vorticity is -0.75 Omega)
    spin = np.asarray(ts["spin_z_per_Omega"])[t >= 20.0]
    assert -1.0 < spin.mean() < 0.0


@pytest.mark.slow
def test_sheared_ring_spin_ratio_follows_the_rotational_energy_balance_of_its_impacts():
    """At eps_t = 0.5 a cool non-gravitating ring (tau = 0.05, eps_n = 0.5, c ~ 1.8 R Omega)
    sits ~15 % above the rough-sphere ratio 2(1 + b)/(14 - 5(1 + b)): that formula is the
    balance of rotational energy over impacts for an isotropic Maxwellian gas, and the
    ring's impacts are not that gas's.  Every impact recorded (benchmarks/spin_balance.py,
    ~35 s): the ring is in equilibrium (mean dE_rot over impacts 0 within 3 bootstrap
    errors; measured -0.007 +- 0.009 of the tangential contact energy); the tangential
    restitution per impact is eps_t (0.495; 2 % allowed, the scheme's phase-averaged
    impact is within 0.5 %, test above); the impacts' translational tangential velocity
    exceeds the isotropic gas's 4 T_trans by more than 3 errors (a = 1.27 +- 0.035: the
    mean shear across a pair and the anisotropic velocity ellipsoid); and the balance
    evaluated with the measured impact statistics gives the measured ratio within 3
    combined errors (0.518 +- 0.019 against 0.536 +- 0.019), while the formula does not
    (0.459 at the measured beta, 4 errors below)."""
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "spin_balance.py"
    spec = importlib.util.spec_from_file_location("spin_balance", path)
    sb = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sb)
    r = sb.analyse(sb.record_impacts(sb.CASES["t05"], seed=3))
    assert abs(r["dE_rot/E_t"]) < 3 * r["dE_rot/E_t_err"], r
    assert r["beta_eff"] == pytest.approx(0.5, rel=0.02), r
    assert r["a"] > 1.0 + 3 * r["a_err"], r
    assert abs(r["implied"] - r["ratio"]) < 3 * math.hypot(r["implied_err"], r["ratio_err"]), r
    assert r["ratio"] > r["ratio_KT(beta_eff)"] + 3 * r["ratio_err"], r


def test_patch_with_sizes_bridges_and_friction_resumes_bit_identically(tmp_path) -> None:
    """A Patch run with all three features, stopped at half its length and resumed from
    the run file, ends bit for bit where the uninterrupted run ends (spins, each pair's
    law and spring, and the radii all come back from the checkpoint)."""
    from conftest import full_and_resumed

    cfg = {"box_x": 60.0, "box_y": 60.0, "tau0": 0.25, "orbits": 1.0, "seed": 2,
           "output_every": 8067.5, "checkpoint_every": 8067.5, "snapshot_every": 16135.0,
           "size_distribution": SD, "eps_n": "bridges", "friction": 0.5, "eps_t": 0.5}
    a, b = full_and_resumed(tmp_path, cfg)
    for q in ("x", "vx", "vz", "r"):
        assert np.array_equal(a.snapshots[q][-1], b.snapshots[q][-1]), q
    for k in ("T_g", "impacts", "rot_trans_ratio", "spin_z", "c_x_box_mw"):
        assert np.array_equal(a.timeseries[k], b.timeseries[k], equal_nan=True), k


def test_mixed_sizes_are_labelled_with_the_runs_rp_in_summary_and_plots(tmp_path) -> None:
    """With a size distribution r_p is sum r^3/sum r^2 (the rp series, t_v's unit), not
    the ``radius`` key: the scene line and the snapshot axes use that one r_p."""
    import matplotlib

    matplotlib.use("Agg")
    from ringplug import io, plots, report

    out = tmp_path / "mix.h5"
    Patch(box_x=60.0, box_y=60.0, tau0=0.1, size_distribution=SD, orbits=0.25,
          progress=False).run(out, progress=False)
    rec = io.read_run(out)
    rp = report.ring_units(rec).rp
    assert rp == pytest.approx(float(rec.timeseries["rp"][-1])) and rp > 1.05
    scene = report.summary_dict(rec, str(out))["scene"]["text"]
    assert f"r_p = {rp:g} m (sum r^3/sum r^2" in scene and "60 x 60 m" in scene
    fig = plots.snapshot_figure(rec)
    face = fig.axes[0]
    # the face-on panel spans the box in r_p: 60 m / rp, not 60 m / radius (= 60)
    assert face.get_xlim()[1] - face.get_xlim()[0] == pytest.approx(60.0 / rp, rel=1e-9)
    # 0.25 orbit < snapshot_every: the only snapshot is the start, and the title says so
    assert len(rec.snapshots["t"]) == 1 and "the initial state" in fig._suptitle.get_text()

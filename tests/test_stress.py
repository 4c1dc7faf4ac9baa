"""Numerical stress: where the numerics of a ring patch break, and that they break loudly.

Every run here either stays bounded -- finite state, centre-of-mass invariants u, w
at round-off, overlaps a small fraction of a radius -- or stops with a clear error
and a saved state; none may go on with silent NaNs.  Cases: steps near and beyond
the contact limit, very stiff and very soft springs, dense packing (tau ~ 1.5),
extreme bodies (theta = 0.1 and 10, kappa close to 2 Omega, nu^2 close to 0 and
negative), strong self-gravity (r_h > 1.2, where particles aggregate), injected
NaN/inf, and determinism (the same seed gives bit-identical run files).  The short
versions run in the default suite (a few seconds each); the long ones (1e6 steps
and more) are marked ``slow``.

What breaks bit-for-bit reproducibility (checked where it can be, documented where
it cannot): nothing within one machine and build -- no threads (ringplug's C code
has no OpenMP, and the REBOUND 5.2.2 wheel is built without it: no libgomp,
reb_omp_set_num_threads is a stub, so OMP_NUM_THREADS changes nothing; the
determinism test runs its second copy with OMP_NUM_THREADS=2), no dependence on
addresses or on the order of hash-table insertion (the Verlet list is sorted by
particle index), the initial conditions come from numpy's PCG64 and scipy's cKDTree,
both deterministic.  The raw bytes of a checkpoint do differ from run to run, in
REBOUND's particle pointers, its own random seed and its wall times only (tested
below).  A different machine or build can break it: libm's sin/cos
(the flow coefficients, once per step) and pow/exp/log in the set-up may differ in
the last bit between libm versions, a compiler or flags that contract a*b + c into
an FMA (GCC does so by default outside ISO C mode, or with -ffp-contract=fast; the
build uses -std=c99, which turns contraction off, and x86-64 without -march has no
FMA), -ffast-math (reassociation), or an OpenMP build of REBOUND with more than one
thread (tree gravity sums in a thread-dependent order).  The chaos of a colliding
ring turns any last-bit difference into a different trajectory within a few
orbits, although the statistics (T_g, t_v, omega_c) stay the same.
"""

from __future__ import annotations

import math
import os
import struct
import subprocess
import sys
import textwrap
import warnings

import h5py
import numpy as np
import pytest
import rebound

import ringplug
from ringplug import io
from ringplug.patch import Patch

G = 6.67430e-11
OMEGA = math.sqrt(G * 5.68e26 / 1e8**3)      # spherical Saturn at 100,000 km (rad/s)
PERIOD = 2.0 * math.pi / OMEGA                 # 32,270 s
T_CONTACT = 1e-3 * PERIOD                      # add_contacts' default, 32.3 s

# u, w start at exactly 0 (Patch subtracts the means); contacts and the cut-off gravity
# are equal and opposite pair by pair, so they stay at round-off of the velocities
# (~1e-3 m/s x 1e-16 x the number of steps' worth of accumulation): 1e-13 m/s is
# ~1e-10 of the velocity dispersion and far above what is seen (1e-17 .. 1e-15).
U_TOL = 1e-13          # m/s
# Overlaps of the calibrated law at ring impact speeds (mm/s .. cm/s) with
# t_contact = P/1000 are millimetres to centimetres on 1 m particles.
OVERLAP_TOL = 0.1      # of min(Ri, Rj)

# Quantities the driver measures at every output; all must stay finite (the
# streaming pressures and omega_c are NaN at the first output by design).
MEASURED = ("c_x", "c_y", "c_z", "T_g", "tau", "t_v", "w_r", "u", "w", "max_overlap",
            "p_z_coll", "p_x_coll", "omega_c", "p_z_str", "p_x_str")


def small(**kw) -> dict:
    """A small, quick patch: a 60 x 60 m shear box (fine for contacts, 3 x 3 m reach)."""
    cfg = {"box_x": 60.0, "box_y": 60.0, "tau0": 0.3, "seed": 3}
    cfg.update(kw)
    return cfg


def run(steps: int, output=None, **kw) -> Patch:
    """A Patch.run of ``steps`` steps with an output every steps/8 steps."""
    cfg = small(**kw)
    dt = cfg.get("dt", 2.5)
    cfg.setdefault("t_end", steps * dt)
    cfg.setdefault("output_every", steps * dt / 8)
    cfg.setdefault("checkpoint_every", steps * dt / 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # few steps per contact: intended
        p = Patch(**cfg)
        p.run(output, progress=False)
    return p


def state(sim: rebound.Simulation) -> np.ndarray:
    xyz = np.empty((sim.N, 3))
    v = np.empty((sim.N, 3))
    sim.serialize_particle_data(xyz=xyz, vxvyvz=v)
    return np.hstack([xyz, v])


def assert_bounded(p: Patch, overlap_tol: float = OVERLAP_TOL, u_tol: float = U_TOL) -> None:
    """Finite state and measurements, invariants at round-off, overlaps bounded."""
    assert np.isfinite(state(p.sim)).all()
    ts = p.history.timeseries
    for q in MEASURED:
        v = np.asarray(ts[q])[1:]       # the first output has NaN fluxes by design
        assert np.isfinite(v).all(), f"{q} has non-finite values: {v}"
    assert np.max(np.abs(ts["u"])) < u_tol
    assert np.max(np.abs(ts["w"])) < u_tol
    assert p.contacts.max_overlap < overlap_tol


# ------------------------------------------------------------ contact limit ---
def test_step_near_the_contact_limit_stays_bounded() -> None:
    # 3.2 steps per contact, just above the refusal at 3: restitution is off (see
    # benchmarks/BENCHMARKS.md) but the explicit spring-dashpot is still stable.
    p = run(3000, tau0=0.5, dt=T_CONTACT / 3.2)
    assert_bounded(p, overlap_tol=0.2)
    assert p.contacts.impacts > 100


def test_step_below_three_per_contact_is_refused_at_set_up() -> None:
    # the explicit force: 3 steps per contact at least; the exact operator: 1
    with pytest.raises(ValueError, match="at least 3 are needed"):
        Patch(**small(dt=T_CONTACT / 2.5, contact_scheme="force"))
    with pytest.raises(ValueError, match="at least 1 are needed"):
        Patch(**small(dt=T_CONTACT / 0.9))


@pytest.mark.parametrize(("scheme", "steps", "need"), [("force", 1.5, 3), ("exact", 0.8, 1)])
def test_step_beyond_the_contact_limit_stops_with_a_clear_error_and_a_saved_state(
        tmp_path, scheme, steps, need):
    # Raising dt after set-up beyond what add_contacts accepts: the C side refuses the
    # step (before it, 1.5 steps per contact with the explicit force only warned, and an
    # impact gained energy: restitution 3.8 for eps_n = 0.5).
    out = tmp_path / "beyond.h5"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p = Patch(**small(tau0=0.5, t_end=2e4 * T_CONTACT / steps,
                          output_every=500 * T_CONTACT / steps, contact_scheme=scheme))
        p.config.dt = p.sim.dt = T_CONTACT / steps
        with pytest.raises(RuntimeError, match=f"in {steps:g} steps; at least {need} are") as err:
            p.run(out, progress=False)
    msg = str(err.value)
    assert "resumes the run" in msg and ".failed.bin" in msg
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # function pointers not saved
        failed = rebound.Simulation(str(out) + ".failed.bin")
    assert failed.N == p.sim.N
    with h5py.File(out) as f:
        assert "shorten sim.dt" in f.attrs["error"]
        assert f.attrs["complete"] == 0
    # The last checkpoint is a finite state.  (Patch.resume would refuse it: the
    # saved simulation carries the raised dt, which add_contacts rejects.)
    ckpt = tmp_path / "ckpt.bin"
    ckpt.write_bytes(io.read_run(out).checkpoint["simulation"].tobytes())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # function pointers not saved
        assert np.isfinite(state(rebound.Simulation(str(ckpt)))).all()


# ------------------------------------------------------------------ springs ---
def test_very_stiff_springs_resolved_by_a_short_step_stay_bounded() -> None:
    # t_contact = P/10,000 (3.2 s), resolved by 13 steps of 0.25 s: overlaps ten
    # times smaller than with the default law.
    p = run(4000, tau0=0.5, t_contact=0.1 * T_CONTACT, dt=0.1 * T_CONTACT / 12.9)
    assert_bounded(p, overlap_tol=0.01)


def test_very_soft_springs_overlap_more_but_stay_bounded() -> None:
    # t_contact = P/100 (323 s, 129 steps): overlaps grow with t_contact (delta ~ v t_c)
    # but stay well below a radius at ring speeds.
    soft = run(3000, tau0=0.5, t_contact=10.0 * T_CONTACT)
    default = run(3000, tau0=0.5)
    assert_bounded(soft, overlap_tol=0.5)
    assert soft.contacts.max_overlap > 2.0 * default.contacts.max_overlap


def test_springs_too_soft_for_the_impact_speeds_stop_with_an_overlap_error() -> None:
    # t_contact = 3 orbits: the spring cannot stop 2 mm/s impacts within a radius.
    with pytest.raises(RuntimeError, match="passing through each other"):
        run(6000, tau0=0.5, t_contact=3.0 * PERIOD, v_disp0=2e-3)


# ------------------------------------------------------------ dense packing ---
def test_dense_packing_tau_1_5_stays_bounded() -> None:
    # tau0 = 1.5: a 10 m thick layer at 20 % volume filling, collapsing under the
    # vertical restoring force into a few touching layers.
    p = run(13_000, box_x=40.0, box_y=40.0, tau0=1.5)   # one orbit
    assert p.sim.N == round(1.5 * 1600 / math.pi)
    assert_bounded(p)
    # a dense, hot collisional layer: several impacts per particle and orbit, a tenth
    # of the particles in contact at any time
    assert p.contacts.impacts > 3 * p.sim.N
    assert p.contacts.overlapping > 0.05 * p.sim.N


@pytest.mark.slow
def test_dense_packing_tau_1_5_long() -> None:
    p = run(200_000, box_x=40.0, box_y=40.0, tau0=1.5)
    assert_bounded(p)


# ----------------------------------------------------------- extreme bodies ---
def test_flat_body_theta_0_1_where_kappa2_is_negative_is_refused_clearly() -> None:
    # theta = 0.1 (a_r = 125,400 km): kappa^2 < 0 at 130,000 km, no shearing sheet.
    with pytest.raises(ValueError, match="kappa"):
        Patch(**small(theta=0.1, r_gc=1.3e8))


@pytest.mark.parametrize("theta, r_gc", [(0.1, 1.5e8), (10.0, 1.0e8)])
def test_extreme_bodies_stay_bounded(theta, r_gc) -> None:
    # theta = 0.1 at 150,000 km: kappa/Omega = 0.12, shear Psi ~ -2 Omega (the
    # epicycles nearly vanish); theta = 10 at 100,000 km: kappa/2 Omega = 0.66,
    # nu^2 = 0.26 Omega^2.  Half an orbit each.
    f = ringplug.Spheroid(mass=5.68e26, density=687.0, theta=theta).frequencies(r_gc)
    p = run(round(0.5 * f.period / 2.5), theta=theta, r_gc=r_gc)
    assert p.frequencies.kappa == pytest.approx(f.kappa)
    assert_bounded(p)


@pytest.mark.parametrize("kappa_over_2Omega", [0.995, 1.0, 1.005])
def test_kappa_close_to_two_Omega_stays_bounded(kappa_over_2Omega) -> None:
    # Psi = (kappa^2 - 4 Omega^2)/(2 Omega) ~ -0.02, 0, +0.02 Omega: no shear (REBOUND's
    # shear box with OMEGA = 0 is a periodic box) or a reversed one (Psi > 0, where
    # REBOUND's ghost boxes are one box off: the cut-off gravity takes its own images).
    freqs = [OMEGA, 2.0 * kappa_over_2Omega * OMEGA, OMEGA]
    p = run(4000, frequencies=freqs, gravity="cutoff", gravity_every=10, gravity_cutoff=25.0)
    assert p.sim.OMEGA == pytest.approx(-2.0 * p.frequencies.Psi / 3.0)
    assert_bounded(p)


def test_vertical_frequency_near_zero_and_negative() -> None:
    # nu^2 ~ 0: no vertical restoring force, the layer spreads ballistically (0.4 mm/s
    # x 12,500 s = 5 m); nu^2 = -Omega^2: the plane is vertically unstable, evolved
    # with cosh/sinh (growth cosh(2.4) = 5.6 in 12,500 s), and the layer spreads much
    # faster.  All must stay bounded (z wraps through REBOUND's periodic z faces at
    # +-30 m rather than running away).
    spread = {}
    for nu2 in (1e-6, 0.0, -1.0):
        p = Patch(**small(t_end=5000 * 2.5, output_every=625 * 2.5))
        f = ringplug.Frequencies(OMEGA, OMEGA, nu2=nu2 * OMEGA**2)
        p.hill.frequencies = f
        p.frequencies = f
        p.run(progress=False)
        assert_bounded(p)
        spread[nu2] = np.std(state(p.sim)[:, 2])
    # nu^2 = 1e-6 Omega^2 and 0 differ by a pull of 1e-6 Omega^2 z over 0.4 orbits
    assert spread[1e-6] == pytest.approx(spread[0.0], rel=0.05)
    assert spread[-1.0] > 2.0 * spread[0.0]


# ------------------------------------------------------ strong self-gravity ---
def hill_omega(r_h: float, radius: float = 1.0, density: float = 900.0) -> float:
    """Omega (rad/s) of a spherical body at which identical particles have r_h.

    r_h = R_Hill / (2R), R_Hill = (2 G m / (3 Omega^2))^(1/3) the Hill radius of a
    pair (Salo et al. 2018); 0.82 for ice at Saturn's 100,000 km.
    """
    m = 4.0 / 3.0 * math.pi * radius**3 * density
    return math.sqrt(2.0 * G * m / (3.0 * (2.0 * radius * r_h) ** 3))


def test_hill_parameter_of_the_reference_patch() -> None:
    # r_h = 0.82 for ice at Saturn's 100,000 km: Omega^2 scales as r_h^-3
    r_h = (hill_omega(1.0) / OMEGA) ** (2.0 / 3.0)
    assert r_h == pytest.approx(0.82, abs=0.005)


def aggregates(r_h: float, orbits: float, every: int = 25) -> Patch:
    Om = hill_omega(r_h)
    P = 2.0 * math.pi / Om
    return run(round(orbits * P / 2.5), box_x=100.0, box_y=100.0, tau0=0.25,
               frequencies=[Om, Om, Om], gravity="cutoff", gravity_every=every,
               gravity_cutoff=50.0)


def test_strong_self_gravity_r_h_1_3_aggregates_and_stays_bounded() -> None:
    # Beyond r_h ~ 1.2 a touching pair is bound against the tide and particles
    # clump (Salo et al. 2018); below, they separate again.
    # a third of an orbit: 435 overlapping pairs among 796 particles against 62 at 0.8
    strong = aggregates(1.3, 0.3)
    weak = aggregates(0.8, 0.3)
    assert_bounded(strong)
    assert_bounded(weak)
    assert strong.contacts.overlapping > 3.0 * max(1, weak.contacts.overlapping)


@pytest.mark.slow
def test_strong_self_gravity_r_h_1_5_long() -> None:
    # 10 orbits at r_h = 1.5: the particles gather into aggregates (seen: 4.6 contacts
    # per particle) whose weight compresses the puffy default contacts (t_contact =
    # P/1000, k ~ 1 N/m) to about a fifth of a radius (seen: 0.23): bounded, but
    # stiffer springs (a shorter t_contact) are needed for small overlaps there.
    p = aggregates(1.5, 10.0, every=10)
    assert_bounded(p, overlap_tol=0.5)
    assert p.contacts.overlapping > 2 * p.sim.N


# --------------------------------------------------------------- NaN / inf ---
def test_nan_with_contacts_stops_naming_the_particle() -> None:
    p = Patch(**small())
    p.sim.particles[7].vz = float("nan")
    with pytest.raises(RuntimeError, match="particle 7 has a non-finite"):
        p.sim.steps(1)


@pytest.mark.parametrize("integrator", ["ghill", "rk4"])
def test_infinite_velocity_without_contacts_stops_instead_of_hanging(integrator) -> None:
    # Without contacts nothing else looks at the particles; an infinite x would make
    # REBOUND's shear wrap (a while loop) spin for ever.  In a subprocess with a
    # timeout, so that a regression fails instead of hanging the suite.
    code = textwrap.dedent(f"""
        import rebound, ringplug
        sim = rebound.Simulation()
        sim.gravity = "none"
        sim.root_size = 300.0
        sim.boundary = "shear"
        sim.add(m=1.0, r=1.0, x=1.0)
        sim.add(m=1.0, r=1.0, x=5.0, vx=float("inf"))
        ringplug.attach(sim, ringplug.Frequencies.keplerian({OMEGA!r}), {integrator!r})
        sim.dt = 2.5
        try:
            sim.steps(10)
        except RuntimeError as e:
            print("ERROR", e)
        print("STEPS", sim.steps_done)
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True)
    assert "particle 1 has a non-finite or runaway state" in res.stdout
    assert "STEPS 1" in res.stdout


def test_runaway_position_is_caught_by_the_integrator() -> None:
    sim = rebound.Simulation()
    sim.gravity = "none"
    sim.add(m=1.0, r=1.0, x=1.0, vx=1e15)   # 2.5e15 m after one step of 2.5 s
    ringplug.attach(sim, ringplug.Frequencies.keplerian(OMEGA))
    sim.dt = 2.5
    with pytest.raises(RuntimeError, match="runaway state"):
        sim.steps(3)
    assert sim.steps_done == 1


# ------------------------------------------------------------- long runs ---
@pytest.mark.slow
@pytest.mark.parametrize("gravity", ["none", "cutoff"])
def test_million_steps_of_the_t1_patch_stay_bounded(gravity, tmp_path) -> None:
    # 1e6 steps = 77 orbits of the paper's T1 patch (N = 1432).
    cfg = {"box": "T1", "tau0": 0.05, "gravity": gravity, "seed": 2, "t_end": 1e6 * 2.5,
           "output_every": 1e6 * 2.5 / 200, "checkpoint_every": 1e6 * 2.5 / 4}
    p = Patch(**cfg)
    p.run(tmp_path / "long.h5", progress=False)
    assert p.sim.steps_done == 1_000_000
    assert_bounded(p)
    ts = p.history.timeseries
    # the overlap statistics stay where they were after the first orbits
    assert np.max(ts["max_overlap"]) < OVERLAP_TOL
    assert np.max(ts["overlapping"][1:]) < 0.2 * p.sim.N


# ------------------------------------------------------------- determinism ---
DETERMINISM_CFG = {**small(), "t_end": 4000 * 2.5, "output_every": 500 * 2.5,
                   "checkpoint_every": 2000 * 2.5, "gravity": "cutoff",
                   "gravity_every": 10, "gravity_cutoff": 25.0}


def run_file_data(path) -> dict[str, np.ndarray]:
    """Every dataset of a run file (time series, snapshots, checkpoint), as arrays."""
    out = {}
    with h5py.File(path) as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = np.asarray(obj[()])  # text scalars come back as bytes
        f.visititems(visit)
    return out


def test_same_seed_gives_bit_identical_run_files_in_another_process(tmp_path) -> None:
    a, b, c = tmp_path / "a.h5", tmp_path / "b.h5", tmp_path / "c.h5"
    Patch(**DETERMINISM_CFG).run(a, progress=False)
    code = textwrap.dedent(f"""
        from ringplug import Patch
        Patch(**{DETERMINISM_CFG!r}).run({str(b)!r}, progress=False)
        Patch(**{{**{DETERMINISM_CFG!r}, "seed": 4}}).run({str(c)!r}, progress=False)
    """)
    subprocess.run([sys.executable, "-c", code], check=True, timeout=600,
                   env={**os.environ, "OMP_NUM_THREADS": "2"})
    da, db, dc = run_file_data(a), run_file_data(b), run_file_data(c)
    assert da.keys() == db.keys()
    for k in da:
        if k == "checkpoint/simulation":
            continue        # REBOUND's binary also holds wall-clock timings: see below
        # bit for bit: compare the bytes, so that NaN == NaN and -0.0 != 0.0
        assert da[k].tobytes() == db[k].tobytes(), k
    sa, sb = (checkpoint_sim(d, tmp_path / n) for d, n in ((da, "a.bin"), (db, "b.bin")))
    assert state(sa).tobytes() == state(sb).tobytes()
    assert (sa.t, sa.steps_done, sa.dt) == (sb.t, sb.steps_done, sb.dt)
    assert da["snapshots/x"].tobytes() != dc["snapshots/x"].tobytes()


def checkpoint_sim(data: dict[str, np.ndarray], path) -> rebound.Simulation:
    path.write_bytes(data["checkpoint/simulation"].tobytes())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # function pointers not saved
        return rebound.Simulation(str(path))


def binary_fields(data: bytes) -> dict[str, bytes]:
    """The named fields of a REBOUND 5 binary (64-byte header, then (size_name,
    size_data, name, data) records; binarydata.c)."""
    out, pos = {}, 64
    while pos + 16 <= len(data):
        size_name, size_data = struct.unpack_from("<QQ", data, pos)
        pos += 16
        name = data[pos:pos + size_name].rstrip(b"\0").decode()
        pos += size_name
        out[name] = data[pos:pos + size_data]
        pos += size_data
        if name == "end":
            break
    return out


def test_checkpoint_bytes_differ_only_in_pointers_seed_and_wall_clock(tmp_path) -> None:
    # What does differ between two identical runs: REBOUND's binary stores each
    # particle struct whole, with its pointers (sim, ap: addresses, which ASLR
    # changes from process to process), the seed REBOUND draws for its own random
    # numbers at creation (time and pid; ringplug never uses them) and the wall
    # times of the integration.  Positions, velocities, time and everything else
    # are bit-identical.
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    cfg = {**DETERMINISM_CFG, "gravity": "none", "t_end": 200 * 2.5, "output_every": 100 * 2.5}
    for path in (a, b):
        Patch(**cfg).run(path, progress=False)
    fa = binary_fields(run_file_data(a)["checkpoint/simulation"].tobytes())
    fb = binary_fields(run_file_data(b)["checkpoint/simulation"].tobytes())
    assert fa.keys() == fb.keys()
    differ = {k for k in fa if fa[k] != fb[k]}
    assert differ <= {"particles", "rand_seed", "walltime", "walltime_last_step",
                      "walltime_last_steps"}
    sa = checkpoint_sim(run_file_data(a), tmp_path / "a.bin")
    sb = checkpoint_sim(run_file_data(b), tmp_path / "b.bin")
    assert state(sa).tobytes() == state(sb).tobytes()
    fields = ("m", "r", "ax", "ay", "az")
    assert [[getattr(p, f) for f in fields] for p in sa.particles] == \
        [[getattr(p, f) for f in fields] for p in sb.particles]

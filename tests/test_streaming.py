"""Streaming pressures summed at every step (csrc/streaming.c, ringplug/streaming.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import rebound
from conftest import full_and_resumed

import ringplug
from ringplug import Frequencies, Patch
from ringplug.diagnostics import Box, block_average, particle_state, streaming_pressure
from ringplug.streaming import add_streaming_flux

SATURN = Frequencies(1.9470496655196e-4, 1.9470496655196e-4, nu=1.9470496655196e-4)
SMALL = {"box_x": 100.0, "box_y": 100.0, "tau0": 0.2, "orbits": 2.0, "output_every": 8067.5,
         "checkpoint_every": 16135.0, "snapshot_every": 16135.0, "seed": 5}


@pytest.mark.parametrize("integrator", ["ghill", "rk4"])
def test_one_step_sums_equal_the_two_state_estimator_exactly(integrator: str) -> None:
    # Over a single step both estimators see the same crossings with the same
    # m |mean v|: counts equal, pressures equal to round-off (one sum, two orders).
    p = Patch(box_x=100.0, box_y=100.0, tau0=0.2, seed=4, integrator=integrator)
    sim = p.sim
    box = Box.from_sim(sim)
    sim.steps(2000)
    p.streaming.read_accumulators()
    n_z = n_x = 0
    for _ in range(1500):
        before = particle_state(sim)
        sim.steps(1)
        after = particle_state(sim)
        s = p.streaming.read_accumulators()
        assert s.steps == 1 and s.time == sim.dt
        two = streaming_pressure(before, after, box)
        one = s.pressures(after, box)
        assert (s.n_cross_z, s.n_cross_x) == (two["n_cross_z"], two["n_cross_x"])
        for k in ("p_z_str", "p_x_str"):
            assert one[k] == pytest.approx(two[k], rel=1e-14, abs=0.0), k
        n_z += s.n_cross_z
        n_x += s.n_cross_x
    assert n_z > 100 and n_x > 5  # both planes were crossed
    # under ghill the two passes were folded into its loops (csrc/streaming.c)
    assert p.streaming.folded_steps == ((3500, 3500) if integrator == "ghill" else (0, 0))


def test_sums_above_one_block_are_block_sums_in_particle_order() -> None:
    # Above 8192 particles the C sums go block by block (8192 particles each, in
    # particle order, from 0.0), then over the blocks in order, whatever the threads:
    # recomputed here in exactly that order from the states before and after each step,
    # the sums must be equal bit for bit (a different order changes the last bits).
    n = 20000
    p = Patch(box="T1", N=n, box_x=1120.0, box_y=1120.0, dt=2.5, seed=2, threads=2)
    sim = p.sim
    half = 0.5 * sim.root_size * sim.N_root_x
    block = 8192
    p.streaming.read_accumulators()
    crossings, blocks = 0, set()
    for _ in range(24):
        b = particle_state(sim)
        sim.steps(1)
        a = particle_state(sim)
        s = p.streaming.read_accumulators()
        for coord, vel, got in (("z", "vz", s.q_z), ("x", "vx", s.q_x)):
            c0, c1 = getattr(b, coord), getattr(a, coord)
            # the crossing test of csrc/streaming.c, with the box read before the step
            hit = (np.signbit(c0) != np.signbit(c1)) & (np.abs(c1 - c0) < half)
            total = 0.0
            for start in range(0, n, block):
                part = 0.0
                for i in np.flatnonzero(hit[start:start + block]) + start:
                    part += a.m[i] * abs(0.5 * (getattr(b, vel)[i] + getattr(a, vel)[i]))
                total += part
            assert got == total, coord
            crossings += int(hit.sum())
            blocks |= set((np.flatnonzero(hit) // block).tolist())
    assert crossings > 20 and len(blocks) >= 2   # terms in several blocks
    assert p.streaming.folded_steps == (24, 24)     # the marks came from ghill's loop


@pytest.mark.parametrize("threads", [1, 2])
def test_folded_passes_give_the_operators_bits(threads: int) -> None:
    # The same patch with the streaming passes folded into ghill's loops and done by
    # the operators themselves (Streaming.fold): the same records, marks and block
    # sums, so the same sums and trajectories bit for bit (N above one block of 8192,
    # two threads splitting the particles as every loop of the step does).
    n = 9000
    runs = []
    for fold in (True, False):
        p = Patch(box="T1", N=n, box_x=750.0, box_y=750.0, dt=2.5, seed=6, threads=threads)
        p.streaming.fold = fold
        assert p.streaming.fold is fold
        sums = []
        for _ in range(4):
            p.sim.steps(15)
            sums.append(p.streaming.read_accumulators())
        runs.append((sums, particle_state(p.sim), p.streaming.folded_steps))
    (a, sa, fa), (b, sb, fb) = runs
    assert fa == (60, 60) and fb == (0, 0)
    assert a == b
    assert sum(s.n_cross_z for s in a) > 20   # crossings were summed
    for q in ("x", "y", "z", "vx", "vy", "vz"):
        assert np.array_equal(getattr(sa, q), getattr(sb, q)), q


def _mirror_z(simp, op, dt) -> None:
    # an updater operator that moves particles: z, vz -> -z, -vz (every particle
    # not crossing z = 0 in the step then looks as if it had, to a wrongly placed test)
    sim = simp.contents
    for p in sim.particles:
        p.z, p.vz = -p.z, -p.vz


@pytest.mark.parametrize("where", ["pre_after_start", "post_before_end", "adopted"])
def test_no_folding_across_an_operator_that_moves_particles(where: str) -> None:
    # An operator between the streaming start and ghill's first drift, or between
    # ghill's last loop and the streaming end, sees (or makes) a state the folded
    # passes would not: the operators then do those passes themselves.  Checked
    # against the two-state estimator over single steps (from the states the start
    # and end operators read) and against fold = False.
    rng = np.random.default_rng(1)
    n = 120
    sums = {}
    for fold in (True, False):
        sim = rebound.Simulation()
        sim.root_size = 100.0
        sim.boundary = "shear"
        sim.gravity = "none"
        sim.dt = 20.0
        for x, y, z, vz in rng.uniform(-40.0, 40.0, (n, 4)) * [1, 1, 0.05, 0.002]:
            sim.add(m=1000.0, r=0.5, x=x, y=y, z=z, vz=vz, vy=SATURN.Psi * x)
        rng = np.random.default_rng(1)   # the same particles for the second run
        ringplug.attach(sim, SATURN, "ghill")
        rebx = ringplug.extras_for(sim)
        op = rebx.create_operator("mirror_z")
        op.operator_type = "updater"
        op.step_function = _mirror_z
        if where == "pre_after_start":   # REBOUNDx runs the steps added last first
            rebx.add_operator(op, dtfraction=1.0, timing="pre")
        st = add_streaming_flux(sim)
        st.fold = fold
        if where == "post_before_end":
            rebx.add_operator(op, dtfraction=1.0, timing="post")
        elif where == "adopted":         # REBOUNDx gives it no step: ghill adopts it
            rebx.add_operator(op)
        box = Box.from_sim(sim)
        got = []
        for k in range(40):
            before = particle_state(sim)
            if where == "adopted" and k > 0:   # its first half now runs before the start
                before = dataclasses.replace(before, z=-before.z, vz=-before.vz)
            sim.steps(1)
            after = particle_state(sim)
            s = st.read_accumulators()
            two = streaming_pressure(before, after, box)
            assert (s.n_cross_z, s.n_cross_x) == (two["n_cross_z"], two["n_cross_x"])
            assert s.pressures(after, box)["p_z_str"] == pytest.approx(
                two["p_z_str"], rel=1e-14, abs=0.0)   # one sum, two orders
            got.append(s)
        sums[fold] = (got, st.folded_steps)
    assert sums[True][0] == sums[False][0]
    assert sum(s.n_cross_z for s in sums[True][0]) > 10
    # what ghill folded: nothing / the start record only / the start after the step
    # that adopted the operator (in later steps its pre half runs before the start)
    expected = {"pre_after_start": (0, 0), "post_before_end": (40, 0), "adopted": (39, 0)}
    assert sums[True][1] == expected[where] and sums[False][1] == (0, 0)


def test_refused_step_sums_as_the_operators_do() -> None:
    # A start left to ghill that ghill never records (the guard refused the step:
    # the integrator was selected again, without its frequencies): the particles
    # did not move, so the step is summed with no crossings, as the operators sum it.
    out = []
    for fold in (True, False):
        p = Patch(box_x=100.0, box_y=100.0, tau0=0.2, seed=4)
        p.streaming.fold = fold
        p.sim.steps(30)
        p.sim.integrator = "ghill"
        with pytest.raises(RuntimeError, match="selected again"):
            p.sim.steps(1)
        out.append((p.streaming.peek(), p.streaming.folded_steps))
    assert out[0][0] == out[1][0] and out[0][0].steps == 31
    assert out[0][1] == (30, 30) and out[1][1] == (0, 0)


def test_per_step_sums_agree_with_the_sampled_estimator_and_have_far_more_crossings() -> None:
    # A run sampled every 10 steps by the two-state estimator (what Patch.measure did
    # once per output) and summed at every step.  They estimate the same p_z,str;
    # the sample sees ~1/10 of the crossings, so its error dominates.  Measured
    # (seed 8, N = 955, 30,000 steps): 3,855 crossings summed; the sums give
    # p_z,str = 6.74e-6 Pa (+- 1.6 %, Poisson), the kinetic pressure at the plane
    # 6.72e-6 +- 0.55e-6 Pa (block average over the 3,000 sampled states).
    p = Patch(box_x=100.0, box_y=100.0, tau0=0.3, seed=8)
    sim = p.sim
    box = Box.from_sim(sim)
    sim.steps(5000)  # past the first cooling
    p.streaming.read_accumulators()
    q_samples, t_samples, n_samples, kinetic = [], 0.0, 0, []
    slab = 0.25                         # m: half-thickness of the slab at z = 0
    A_z = box.Lx * box.Ly
    for _ in range(3000):
        sim.steps(9)
        before = particle_state(sim)
        sim.steps(1)
        after = particle_state(sim)
        crossed = (np.signbit(before.z) != np.signbit(after.z)) \
            & (np.abs(after.z - before.z) < 0.5 * box.Lz)
        q_samples.extend(after.m[crossed] * np.abs(0.5 * (before.vz + after.vz))[crossed])
        t_samples += after.t - before.t
        n_samples += int(np.count_nonzero(crossed))
        # the momentum flux m n(0) <v_z^2>(0) through z = 0, from the particles in
        # the slab |z| < 0.25 m around it (its expectation as the slab thins)
        near = np.abs(after.z) < slab
        kinetic.append(np.sum(after.m[near] * after.vz[near] ** 2) / (A_z * 2.0 * slab))
    summed = p.streaming.read_accumulators()
    state = particle_state(sim)
    assert summed.steps == 30_000 and summed.time == pytest.approx(30_000 * sim.dt, rel=1e-15)
    p_sum = summed.pressures(state, box)["p_z_str"]
    q = np.array(q_samples)
    # the sampled steps are among the summed ones: the sums hold their crossings
    assert summed.n_cross_z >= n_samples and summed.q_z >= q.sum() * (1.0 - 1e-12)
    p_sampled = q.sum() / (t_samples * A_z)
    err_sampled = math.sqrt(np.sum(q**2)) / (t_samples * A_z)  # Poisson: sqrt(sum q^2)
    assert n_samples > 300 and summed.n_cross_z > 8 * n_samples
    assert abs(p_sum - p_sampled) < 3.0 * err_sampled
    # and the sums' own statistical error is ~3x smaller
    assert err_sampled / p_sampled > 2.5 / math.sqrt(summed.n_cross_z)
    # the expectation: the kinetic pressure at the plane, averaged over the sampled
    # states with its block-average error (correlated samples), within three
    # combined standard errors (the sums' own error is the Poisson one)
    kin = block_average(kinetic)
    err = math.hypot(kin.error, p_sum / math.sqrt(summed.n_cross_z))
    print(f"p_z,str summed {p_sum:.4g} Pa, kinetic {kin.mean:.4g} +- {kin.error:.2g} Pa")
    assert abs(p_sum - kin.mean) < 3.0 * err


def test_passages_through_periodic_faces_are_not_crossings() -> None:
    sim = rebound.Simulation()
    sim.root_size = 100.0
    sim.boundary = "shear"
    sim.gravity = "none"
    sim.dt = 2.0
    m = 3770.0
    # through the +x face (x > 0 before and, unwrapped, after: not x = 0), through
    # the +z face (REBOUND wraps z too), and across x = 0 and z = 0 for real
    sim.add(m=m, r=1.0, x=49.9, y=0.0, z=1.0, vx=0.3, vy=SATURN.Psi * 49.9)
    sim.add(m=m, r=1.0, x=10.0, y=0.0, z=49.9, vz=0.3, vy=SATURN.Psi * 10.0)
    sim.add(m=m, r=1.0, x=-0.1, y=20.0, z=2.0, vx=0.2, vy=SATURN.Psi * -0.1)
    sim.add(m=2 * m, r=1.0, x=20.0, y=20.0, z=0.1, vz=-0.2, vy=SATURN.Psi * 20.0)
    ringplug.attach(sim, SATURN, "ghill")
    st = add_streaming_flux(sim)
    before = particle_state(sim)
    sim.steps(1)
    after = particle_state(sim)
    assert after.x[0] < 0 and after.z[1] < 0  # wrapped by REBOUND
    s = st.read_accumulators()
    assert (s.n_cross_x, s.n_cross_z) == (1, 1)
    assert s.q_x == pytest.approx(m * abs(0.5 * (before.vx[2] + after.vx[2])), rel=1e-15)
    assert s.q_z == pytest.approx(2 * m * abs(0.5 * (before.vz[3] + after.vz[3])), rel=1e-15)
    assert st.read_accumulators().steps == 0  # read resets


def test_the_flux_does_not_change_trajectories() -> None:
    a = Patch(box_x=100.0, box_y=100.0, tau0=0.2, seed=2)  # the patch sums the flux
    # the same patch without the flux: a copy of the initial state, Hill terms and
    # contacts attached as Patch does
    with pytest.warns(RuntimeWarning, match="function pointers"):
        sim = a.sim.copy()
    ringplug.attach(sim, a.frequencies, "ghill")
    ringplug.add_contacts(sim, a.config.eps_n)
    a.sim.steps(3000)
    sim.steps(3000)
    assert a.streaming.peek().steps == 3000
    for q in ("x", "y", "z", "vx", "vy", "vz"):
        assert np.array_equal(getattr(particle_state(a.sim), q), getattr(particle_state(sim), q))


def test_removing_one_operator_leaves_the_other_harmless() -> None:
    p = Patch(box_x=50.0, box_y=50.0, N=30, seed=3)
    twin = Patch(box_x=50.0, box_y=50.0, N=30, seed=3)   # keeps both operators
    rebx = p.sim._extras_ref
    rebx.remove_operator(rebx.get_operator("ringplug_streaming"))
    p.sim.steps(10)  # the start operator still runs, on a live state
    assert p.streaming.peek().steps == 0   # nothing summed without the end operator
    rebx.remove_operator(rebx.get_operator("ringplug_streaming_start"))   # state freed
    with pytest.raises(ringplug.StaleHandleError):
        p.streaming.peek()
    p.sim.steps(10)
    twin.sim.steps(20)
    assert p.sim.steps_done == twin.sim.steps_done == 20
    # the operators only read the particles: removing them changes no trajectory
    for q in ("x", "y", "z", "vx", "vy", "vz"):
        assert np.array_equal(getattr(particle_state(p.sim), q),
                              getattr(particle_state(twin.sim), q)), q


def test_patch_measures_streaming_pressures_from_every_step() -> None:
    p = Patch(**{**SMALL, "orbits": 1.0})
    p.run(progress=False)
    ts = p.history.timeseries
    assert math.isnan(ts["p_z_str"][0]) and math.isnan(ts["n_cross_z"][0])  # t = 0
    # every output (a quarter orbit, 3,227 steps) sums ~300 crossings of z = 0 (the
    # two-state sample of the old Patch.measure saw ~0.1 per output here)
    assert np.all(ts["n_cross_z"][1:] > 150)
    assert np.all(ts["p_z_str"][1:] > 0)
    assert np.allclose(ts["p_z"][1:], ts["p_z_coll"][1:] + ts["p_z_str"][1:], rtol=0, atol=0)


def test_resumed_run_keeps_the_streaming_sums_bit_identical(tmp_path) -> None:
    a, b = full_and_resumed(tmp_path, SMALL)
    for k in ("p_z_str", "p_x_str", "n_cross_z", "n_cross_x", "p_z", "p_x"):
        assert np.array_equal(a.timeseries[k], b.timeseries[k], equal_nan=True), k


def test_unread_sums_survive_a_checkpoint(tmp_path) -> None:
    p = Patch(**SMALL)
    p.history.record(p.measure())  # the t = 0 output, as run() records it
    p.sim.steps(500)  # mid-interval: the sums are not zero
    before = p.streaming.peek()
    assert before.steps == 500 and before.n_cross_z > 0
    out = tmp_path / "ck.h5"
    p.save(out)
    q = Patch.resume(out)
    assert q.streaming.peek() == before


def test_streaming_flux_bad_input() -> None:
    with pytest.raises(TypeError, match="rebound.Simulation"):
        add_streaming_flux("sim")
    p = Patch(box_x=50.0, box_y=50.0, N=10)
    with pytest.raises(ValueError, match="already summed"):
        add_streaming_flux(p.sim)
    with pytest.raises(ValueError, match="lacks"):
        p.streaming.set_state({})
    with pytest.raises(ValueError, match="wrong shape"):
        p.streaming.set_state({"counters_u64": np.zeros(2), "sums_f64": np.zeros(3)})
    s = p.streaming.read_accumulators()
    assert math.isnan(s.pressures(particle_state(p.sim), Box.from_sim(p.sim))["p_z_str"])

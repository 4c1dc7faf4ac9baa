"""Threads of the C loops: the same bits for any thread count, settings, fork safety.

The patches have N = 3000 (> the 2048 items below which a loop stays on one
thread, csrc/threads.h), so 2 and 3 threads really split every threaded loop.
Equality is exact (np.array_equal): the loops are written so that the order of
every floating-point sum is fixed by the particles alone, not by the threads.
"""

from __future__ import annotations

import multiprocessing
import os
import warnings

import numpy as np
import pytest
from conftest import shear_box_sim

import ringplug
from ringplug import diagnostics
from ringplug.gravity import cutoff_accelerations
from ringplug.threads import (
    _hold_chunks,
    _split_after,
    openmp_info,
    set_threads,
    thread_chunks,
    threads_of,
)

N = 3000


def _state(sim) -> np.ndarray:
    xyz = np.empty((sim.N, 3))
    v = np.empty((sim.N, 3))
    sim.serialize_particle_data(xyz=xyz, vxvyvz=v)
    return np.concatenate([xyz, v], axis=1)


def _run(threads: int, steps: int = 60, **kw) -> tuple[np.ndarray, ringplug.Patch]:
    p = ringplug.Patch(N=N, seed=3, threads=threads, progress=False, **kw)
    p.sim.steps(steps)
    return _state(p.sim), p


@pytest.mark.parametrize("kw", [
    {"gravity": "cutoff"},                                  # ghill, exact contact operator
    {"gravity": "none", "contact_scheme": "force"},         # ghill, contact force
    {"gravity": "cutoff", "integrator": "rk4"},             # rk4, force, gravity
], ids=["ghill-exact-cutoff", "ghill-force", "rk4-cutoff"])
def test_same_bits_for_any_thread_count(kw):
    """A ring patch (contacts, cut-off self-gravity) after 60 steps: 1, 2 and 3 threads
    give bit-identical positions, velocities, contact counters and streaming sums."""
    one, p1 = _run(1, **kw)
    for nt in (2, 3):
        other, p = _run(nt, **kw)
        assert np.array_equal(one, other), f"{nt} threads differ from 1"
        assert p.contacts.impacts == p1.contacts.impacts
        assert p.contacts.builds == p1.contacts.builds
        for k, v in p1.streaming.get_state().items():   # the per-step crossing sums
            assert np.array_equal(v, p.streaming.get_state()[k]), k


@pytest.mark.parametrize("gravity", ["none", "cutoff"])
def test_same_bits_whatever_the_threads_chunks(gravity):
    """ghill's two loops give each thread a chunk sized by the threads' speeds
    (threads.thread_chunks): chunks held lopsided on 2 and 3 threads (one thread with
    64 particles, the other nearly all) and chunks left to follow the timings give the
    bits of one thread."""
    if not ringplug.threads.lib.rp_openmp_enabled():
        pytest.skip("built without OpenMP")
    one, p1 = _run(1, gravity=gravity)
    for bounds in ([0, 64, N], [0, N - 64, N], [0, 64, 128, N], None):
        nt = len(bounds) - 1 if bounds else 2
        p = ringplug.Patch(N=N, seed=3, threads=nt, progress=False, gravity=gravity)
        p.sim.steps(1)
        if bounds:
            _hold_chunks(p.sim, bounds)
        p.sim.steps(59)
        if bounds:
            assert thread_chunks(p.sim) == list(zip(bounds[:-1], bounds[1:], strict=True))
        assert np.array_equal(one, _state(p.sim)), f"chunks {bounds} differ from 1 thread"
        assert p.contacts.impacts == p1.contacts.impacts


def test_the_chunks_converge_to_the_threads_speeds():
    """The split's rule alone (csrc/threads.c, each step's work = chunk / speed): equal
    speeds keep the halves; a thread at 0.6 of the other's speed ends with 0.6 / 1.6 of
    the particles, three threads at 1 : 1 : 0.5 with 2 : 2 : 1, within two 64-blocks."""
    n = 14324
    assert _split_after(n, [1e8, 1e8], 0) == [0, 7162, n]          # libgomp's static split
    b = _split_after(n, [1e8, 1e8], 200)
    assert abs(b[1] - n / 2) <= 128 and b[1] % 64 == 0
    b = _split_after(n, [1e8, 0.6e8], 200)
    assert abs(b[1] - n / 1.6) <= 128
    b = _split_after(n, [0.6e8, 1e8], 200)
    assert abs(b[1] - 0.6 * n / 1.6) <= 128
    b = _split_after(n, [1e8, 1e8, 0.5e8], 300)
    assert abs(b[1] - 0.4 * n) <= 128 and abs(b[2] - 0.8 * n) <= 128
    # settled bounds stay put (no moves on one-block noise)
    assert _split_after(n, [1e8, 0.6e8], 400) == _split_after(n, [1e8, 0.6e8], 200)


def test_thread_chunks_cover_the_particles_on_whole_blocks():
    """The chunks ghill's loops use: none on one thread; on 2 and 3 threads contiguous
    ranges covering 0 .. N, inner bounds on multiples of 64 once they have moved, no
    chunk empty; refused for another integrator and for bounds out of order."""
    p = ringplug.Patch(N=N, seed=3, threads=1, progress=False)
    p.sim.steps(3)
    assert thread_chunks(p.sim) == []
    for nt in (2, 3):
        set_threads(p.sim, nt)
        p.sim.steps(40)
        chunks = thread_chunks(p.sim)
        if not ringplug.threads.lib.rp_openmp_enabled():
            assert chunks == []
            continue
        assert len(chunks) == nt and chunks[0][0] == 0 and chunks[-1][1] == N
        assert all(a[1] == b[0] for a, b in zip(chunks[:-1], chunks[1:], strict=True))
        assert all(hi - lo >= 64 for lo, hi in chunks)
        static = [round(N * t / nt) for t in range(1, nt)]   # before the first move
        assert all(hi % 64 == 0 or hi in static for _, hi in chunks[:-1])
    with pytest.raises(ValueError, match="not 0 <= ... <= N"):
        _hold_chunks(p.sim, [0, 2000, 1000, N])
    sim = shear_box_sim()
    with pytest.raises(ValueError, match="'ghill' integrator"):
        thread_chunks(sim)


@pytest.mark.parametrize("gravity", ["none", "cutoff"])
def test_same_bits_for_any_thread_count_above_the_prefetch_size(gravity):
    """From N = 32768 on ghill's two loops prefetch ahead of themselves, up to the end
    of each thread's share (csrc/hill.c): a prefetch moves no value, so 1 and 2
    threads still give the same bits, and the loops' split stays libgomp's static
    one (the contact counts, list builds and streaming sums agree too)."""
    runs = []
    for nt in (1, 2):
        p = ringplug.Patch(N=40000, seed=8, threads=nt, progress=False,
                           gravity=gravity, gravity_every=5)
        p.sim.steps(12)
        runs.append((_state(p.sim), p.contacts.impacts, p.contacts.builds,
                     p.contacts.folded_copies, p.streaming.peek()))
    assert np.array_equal(runs[0][0], runs[1][0])
    assert runs[0][1:] == runs[1][1:]
    assert runs[0][3] > 0   # the folded loops (with their prefetch) ran
    # the crossing sums: 5 blocks of 8192 particles, summed on the threads block by
    # block, then in block order (csrc/streaming.c)
    assert runs[0][4].n_cross_z > 0 and runs[0][4].q_z > 0.


@pytest.mark.parametrize("kw", [
    {"integrator": "ghill"},                                # exact operator (zero forces)
    {"integrator": "ghill", "contact_scheme": "force"},     # the contact force accumulates
    {"integrator": "rk4"},                                  # four updates per step
], ids=["ghill-exact", "ghill-force", "rk4"])
def test_own_acceleration_reset_same_bits_as_rebound(kw):
    """With REBOUND's gravity "none" the integrators zero the accelerations in their
    own threaded loop and call only the additional forces (csrc/hill.c); with any
    other gravity REBOUND's reb_simulation_update_acceleration runs.  Its "basic"
    module with G = 0 sets every acceleration to +0.0 (0 - 0*dx*m is +0.0 for finite
    separations), exactly what the own reset writes, so the two paths must give the
    same bits: contacts (exact operator or force) then act on the same zeros."""
    kw = {**kw, "gravity": "none", "N": N, "seed": 4, "threads": 2,
          "progress": False}
    own = ringplug.Patch(**kw)
    ref = ringplug.Patch(**kw)
    ref.sim.gravity = "basic"
    ref.sim.G = 0.0
    own.sim.steps(12)
    ref.sim.steps(12)
    assert ref.sim.gravity == "basic" and own.sim.gravity == "none"
    assert np.array_equal(_state(own.sim), _state(ref.sim))
    assert own.contacts.impacts == ref.contacts.impacts > 0


@pytest.mark.parametrize("gravity", ["none", "cutoff"])
@pytest.mark.parametrize("threads", [1, 2])
def test_folded_copy_loop_same_bits_as_the_operators(threads, gravity):
    """ghill runs the exact operator's copy loop (half kick, wrapped copy, list
    staleness), and between gravity refreshes the self-gravity's add of its cached
    accelerations, inside its first drift (csrc/contact_copy.h): the same bits,
    impacts and list builds as the operator's and the force's own loops
    (Contacts.fold = False).  Refresh steps (every 50: steps 0, 50, ...) need every
    drifted position before the update and are not folded."""
    runs = {}
    for fold in (True, False):
        p = ringplug.Patch(N=N, seed=5, threads=threads, progress=False,
                           gravity=gravity, gravity_every=50)
        p.contacts.fold = fold
        assert p.contacts.fold is fold
        p.sim.steps(400)
        runs[fold] = (_state(p.sim), p.contacts.impacts, p.contacts.builds,
                      p.contacts.folded_copies)
    assert np.array_equal(runs[True][0], runs[False][0])
    assert runs[True][1:3] == runs[False][1:3]
    assert runs[True][1] > 0 and runs[True][2] >= 2   # contacts and rebuilt lists
    assert runs[True][3] == (400 if gravity == "none" else 400 - 8) and runs[False][3] == 0


@pytest.mark.parametrize("gravity", ["none", "cutoff"])
@pytest.mark.parametrize("threads", [1, 2])
def test_folded_rejection_same_bits_as_the_operators_pass(threads, gravity):
    """ghill's first loop also runs the exact operator's free-flight rejection test,
    copying downwards and testing each block's rows right after it, rows with a
    partner in a later thread's chunk left to the operator (csrc/contact_copy.h):
    the same tests on the same bodies, so the same bits, impacts and builds as the
    operator's own pass.  N = 6000 (many blocks of 256): with 2 threads the rows
    at the top of the first chunk are pending."""
    runs = {}
    for from_n in (0, 10**9):
        p = ringplug.Patch(N=6000, seed=6, threads=threads, progress=False,
                           gravity=gravity, gravity_every=50)
        p.contacts.fold_rejection_from = from_n
        assert p.contacts.fold_rejection_from == from_n
        p.sort()
        p.sim.steps(300)
        runs[from_n] = (_state(p.sim), p.contacts.impacts, p.contacts.builds,
                        p.contacts.folded_rejections)
    assert np.array_equal(runs[0][0], runs[10**9][0])
    assert runs[0][1:3] == runs[10**9][1:3]
    assert runs[0][1] > 0 and runs[0][2] >= 2   # contacts and rebuilt lists
    # every step but the list builds (and, with gravity, the refreshes) was folded
    assert 0 < runs[0][3] < 300 and runs[10**9][3] == 0


def test_fold_rejection_from_refuses_bad_values():
    p = ringplug.Patch(N=200, seed=1, progress=False)
    assert p.contacts.fold_rejection_from == 0   # the default (contact_copy.h)
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="fold_rejection_from"):
            p.contacts.fold_rejection_from = bad


def _stirred(threads: int, blocks_from: int, sigma: float, gravity: str = "none",
             sort: bool = True, **kw) -> ringplug.Patch:
    """A ring patch in the cache order (unless not ``sort``), stirred by random
    velocities of ``sigma`` (m/s) per component, with the exact operator's sweeps in
    blocks from ``blocks_from`` particles on (Contacts.sweep_blocks_from)."""
    p = ringplug.Patch(N=N, seed=3, threads=threads, progress=False,
                       gravity=gravity, **kw)
    p.contacts.sweep_blocks_from = blocks_from
    assert p.contacts.sweep_blocks_from == blocks_from
    if sort:
        p.sort()
    v = np.empty((p.sim.N, 3))
    p.sim.serialize_particle_data(vxvyvz=v)
    v += sigma * np.random.default_rng(7).normal(size=v.shape)
    p.sim.set_serialized_particle_data(vxvyvz=v)
    return p


@pytest.mark.parametrize("gravity", ["none", "cutoff"])
def test_blocked_sweeps_same_bits_for_any_thread_count(gravity):
    """The exact operator's sweeps in blocks (csrc/contact.c, rp_sweep_plan): the even
    blocks, then the odd ones on the threads, then the pairs across the blocks on one.
    The order is fixed by N and the touching pairs: 1, 2 and 3 threads give the same bits,
    impacts, list builds and pressure sums.  Stirred at 3 cm/s, the patch has
    particles with two contacts in one step, so the order matters here (the list
    order gives other last bits: checked)."""
    runs = []
    for nt in (1, 2, 3):
        p = _stirred(nt, 0, 0.03, gravity, gravity_every=10)
        p.sim.steps(60)
        runs.append((_state(p.sim), p.contacts.impacts, p.contacts.builds,
                     p.contacts.blocked_sweeps, p.contacts.read_accumulators()))
        assert (p.contacts.threaded_sweeps > 0) == (nt > 1)   # the blocks on the threads
    for other in runs[1:]:
        assert np.array_equal(runs[0][0], other[0])
        assert runs[0][1:4] == other[1:4]
        assert np.array_equal(runs[0][4].virial, other[4].virial)
        assert runs[0][4].Fz_cross == other[4].Fz_cross
    assert runs[0][3] > 0 and runs[0][1] > 100
    p = _stirred(1, 10**9, 0.03, gravity, gravity_every=10)
    p.sim.steps(60)
    assert p.contacts.blocked_sweeps == 0
    assert not np.array_equal(_state(p.sim), runs[0][0])


def test_blocked_sweeps_give_the_list_orders_bits_for_isolated_contacts():
    """Two pair flows without a common particle commute bit for bit, so where no
    particle has two contacts within a step (stirred at 1 cm/s) the blocks' order and
    the list order must give the same bits: a pair swept twice or left out, in a
    block or among the pairs across blocks (the x faces: some of the 400 impacts),
    would change them."""
    runs = {}
    for blocks_from in (0, 10**9):
        p = _stirred(1, blocks_from, 0.01)
        p.sim.steps(200)
        runs[blocks_from] = (_state(p.sim), p.contacts.impacts, p.contacts.blocked_sweeps)
    assert np.array_equal(runs[0][0], runs[10**9][0])
    assert runs[0][1] == runs[10**9][1] > 300
    assert runs[0][2] == 200 and runs[10**9][2] == 0


def test_blocked_sweeps_of_an_array_out_of_order():
    """Particles not in the cache order (no sort: the placement's random order) have
    most partners far down the array, outside the blocks: those pairs run after the
    blocks, one row after the other, skipping rows none of whose far pairs can act
    (their own body or a far partner not moved, every pair rejected at the start).
    Stirred at 1 cm/s the run has the list order's impacts and largest overlap, and
    its particles lie within 1 mm of the list order's after 100 steps (a three-body
    contact at step 32, whose two pairs the orders take the other way round, moves
    three particles by 2 um, grown to 0.1 mm by chaos; a pair left out or swept twice
    moves its particles by centimetres in a step at these speeds).  1 and 2 threads
    give the same bits at 3 cm/s."""
    def run(threads: int, blocks_from: int, sigma: float) -> tuple:
        p = _stirred(threads, blocks_from, sigma, sort=False)
        p.sim.steps(100)
        c = p.contacts
        return _state(p.sim), c.impacts, c.max_overlap, c.blocked_sweeps, c.threaded_sweeps

    blocks, order = run(1, 0, 0.01), run(1, 10**9, 0.01)
    assert blocks[1:3] == order[1:3] and blocks[1] > 200
    assert np.abs(blocks[0][:, :3] - order[0][:, :3]).max() < 1e-3
    assert blocks[3] == 100 and order[3] == 0
    one, two = run(1, 0, 0.03), run(2, 0, 0.03)
    assert np.array_equal(one[0], two[0]) and one[1:4] == two[1:4]
    assert two[4] > 0 and one[4] == 0


def test_blocked_sweeps_report_a_pass_through():
    """A pair passing through each other inside a block (contacts of 1e5 s, far too
    soft for 1 cm/s) stops the step with the one-line error of the list order, the
    same on 1 and 2 threads."""
    messages = {}
    for threads, blocks_from in ((1, 0), (2, 0), (1, 10**9)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # a long contact: intended
            p = _stirred(threads, blocks_from, 0.01, t_contact=1e5)
        with pytest.raises(RuntimeError, match="passing through each other") as e:
            p.sim.steps(20)
        messages[threads, blocks_from] = str(e.value)
        assert (p.contacts.blocked_sweeps > 0) == (blocks_from == 0)
    assert messages[1, 0] == messages[2, 0]
    assert all(m.startswith("ringplug contacts: particles ") for m in messages.values())


def test_sweep_blocks_from_refuses_bad_values():
    p = ringplug.Patch(N=200, seed=1, progress=False)
    assert p.contacts.sweep_blocks_from == 8192   # the default (csrc/contact.c)
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="sweep_blocks_from"):
            p.contacts.sweep_blocks_from = bad


def _handovers(sim) -> int:
    import ctypes

    from ringplug._lib import lib
    lib.rp_integrator_handovers.restype = ctypes.c_uint64
    lib.rp_integrator_handovers.argtypes = [ctypes.c_void_p]
    return lib.rp_integrator_handovers(ctypes.addressof(sim))


def _wrap_jumps(ref, axis: int, steps: int) -> int:
    """Step ``ref`` with a heartbeat (which keeps REBOUND's own wrap on) and count the
    particles that jumped by more than half the box along ``axis`` (wrapped)."""
    L = ref.root_size * (ref.N_root_x if axis == 0 else ref.N_root_y)
    prev = [_state(ref)[:, axis]]
    jumps = [0]

    def beat(_sim_p):
        now = _state(ref)[:, axis]
        jumps[0] += int(np.sum(np.abs(now - prev[0]) > 0.5 * L))
        prev[0] = now

    ref.heartbeat = beat
    ref.steps(steps)
    return jumps[0]


def test_boundary_handover_same_bits_as_rebound_wrap():
    """ghill wraps the particles into the shear-periodic box in its own threaded loop
    and sets REBOUND's boundary to none until the step is over (csrc/hill.c), so that
    REBOUND's serial wrap does nothing.  A heartbeat (which could see the boundary
    between steps) turns that off: REBOUND then wraps as ever.  A ring patch with
    contacts (exact operator) and streaming sums on 2 threads must give the same bits
    both ways, with azimuthal wraps in the run, and the boundary must read "shear"
    after steps() and integrate()."""
    kw = {"N": N, "seed": 6, "threads": 2, "progress": False}
    own, ref = ringplug.Patch(**kw), ringplug.Patch(**kw)
    steps = 60
    own.sim.steps(steps)
    assert _wrap_jumps(ref.sim, 1, steps) > 0
    assert _handovers(own.sim) == steps and _handovers(ref.sim) == 0
    assert own.sim.boundary == "shear" == ref.sim.boundary
    assert np.array_equal(_state(own.sim), _state(ref.sim))
    assert own.contacts.impacts == ref.contacts.impacts
    for k, v in ref.streaming.get_state().items():
        assert np.array_equal(v, own.streaming.get_state()[k]), k
    own.sim.integrate(own.sim.t + 10 * own.sim.dt)
    assert own.sim.boundary == "shear" and _handovers(own.sim) == steps + 10


def test_boundary_handover_radial_wrap_same_bits():
    """Radial wraps (x through a face: y shifted by the shear slip, vy by the shear
    velocity across the box, both time dependent): free particles with radial speeds
    that carry them through the x faces several times, ghill's wrap against REBOUND's
    (the heartbeat run), bit for bit, and the streaming sums with them."""
    def sim_free():
        sim = shear_box_sim(200.0)
        rng = np.random.default_rng(8)
        for _ in range(40):
            sim.add(m=1.0, r=1.0, x=rng.uniform(-90, 90), y=rng.uniform(-90, 90),
                    z=rng.uniform(-1, 1), vx=rng.uniform(-3, 3), vy=rng.uniform(-1, 1))
        ringplug.attach(sim, ringplug.Frequencies(1.9470496655196e-4, 1.9e-4,
                                                  nu=2.0e-4), "ghill")
        sim.dt = 2.5
        return sim, ringplug.add_streaming_flux(sim)

    (own, own_flux), (ref, ref_flux) = sim_free(), sim_free()
    steps = 200
    own.steps(steps)
    assert _wrap_jumps(ref, 0, steps) > 20
    assert _handovers(own) == steps and _handovers(ref) == 0
    assert np.array_equal(_state(own), _state(ref))
    assert own.boundary == "shear"
    # the x = 0 crossings, not the wraps through the x faces (which the sums ignore
    # because they come after REBOUND's wrap, or as a jump of a box length)
    mine, theirs = own_flux.peek(), ref_flux.peek()
    assert mine.n_cross_x == theirs.n_cross_x > 0 and mine.steps == theirs.steps == steps
    assert mine.q_x == theirs.q_x and mine.q_z == theirs.q_z
    # a REBOUNDx post-step operator other than ringplug's may read the boundary: then
    # REBOUND keeps its own wrap
    other, _ = sim_free()
    rebx = ringplug.extras_for(other)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # REBOUNDx cannot place it under ghill; ghill does
        rebx.add_operator(rebx.load_operator("modify_mass"))
    other.steps(3)
    assert _handovers(other) == 0 and other.boundary == "shear"


def test_threads_setting_and_default(monkeypatch):
    """The setting reaches the simulation; 0 is OMP_NUM_THREADS if set, else 1."""
    p = ringplug.Patch(N=200, seed=1, progress=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert set_threads(p.sim, 0) == 1
    enabled = "without OpenMP" not in openmp_info()
    assert set_threads(p.sim, 3) == (3 if enabled else 1)
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    assert set_threads(p.sim, None) == (2 if enabled else 1)
    assert threads_of(p.sim) == (2 if enabled else 1)
    with pytest.raises(ValueError, match="threads"):
        set_threads(p.sim, -1)
    with pytest.raises(TypeError, match="threads"):
        set_threads(p.sim, 1.5)
    with pytest.raises(ValueError, match="threads"):
        ringplug.PatchConfig(threads=-2)


def test_diagnostics_kernels_same_bits(monkeypatch):
    """The local dispersion and the gravitational stress: the same bits with
    OMP_NUM_THREADS = 1 and 3 (their default thread count)."""
    _, p = _run(1, steps=5)
    state = diagnostics.particle_state(p.sim)
    box = diagnostics.Box.from_sim(p.sim)
    xyz = _state(p.sim)[:, :3]
    m = np.full(p.sim.N, p.mass_particle)
    out = []
    for nt in ("1", "3"):
        monkeypatch.setenv("OMP_NUM_THREADS", nt)
        c = diagnostics.local_dispersion(state, box, p.frequencies.Psi)
        s = diagnostics.gravitational_stress(state, box, p.frequencies)
        a = cutoff_accelerations(xyz, m, 50.0, box=(p.lx, p.ly))
        out.append((c, s, a))
    (c1, s1, a1), (c3, s3, a3) = out
    assert all(np.array_equal(x, y) for x, y in zip(c1, c3, strict=True))
    assert s1 == s3
    assert np.array_equal(a1, a3)


def _child_steps(q) -> None:
    p = ringplug.Patch(N=N, seed=2, threads=2, progress=False)
    p.sim.steps(5)
    q.put(p.sim.steps_done)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_fork_after_threads_does_not_hang():
    """GNU libgomp's pool does not survive fork: a child forked after the parent ran
    threaded steps must still finish its own (it falls back to one thread)."""
    _run(2, steps=5)   # the parent's pool exists now
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    proc = ctx.Process(target=_child_steps, args=(q,))
    proc.start()
    proc.join(60)
    if proc.is_alive():
        proc.kill()
        pytest.fail("the forked child hung in its first threaded loop")
    assert proc.exitcode == 0
    assert q.get(timeout=5) == 5

"""Cache order: re-sorting the particles along the contact grid (`Patch.sort`).

A re-sort is a permutation: every particle keeps its position, velocity, mass,
radius and its contacts exactly (checked bit for bit through the ids); only the
order of later floating-point sums changes, so trajectories after a sort agree
with unsorted ones to round-off at first.  A run that sorts every few steps
and is resumed from a checkpoint gives the same bits as an uninterrupted one.
"""

from __future__ import annotations

import numpy as np
from conftest import full_and_resumed

from ringplug import Patch
from ringplug.diagnostics import particle_state

# A small, quick patch (as tests/test_patch.py), re-sorted every 20 steps.
SMALL = {"box_x": 100.0, "box_y": 100.0, "tau0": 0.2, "orbits": 2.0, "output_every": 8067.5,
         "snapshot_every": 8067.5, "checkpoint_every": 8067.5, "sort_every": 20}


def _by_id(p: Patch) -> np.ndarray:
    s = particle_state(p.sim)
    a = np.column_stack([s.x, s.y, s.z, s.vx, s.vy, s.vz, s.m, s.r])
    out = np.empty_like(a)
    out[p.ids] = a
    return out


def _contact_pairs_by_id(p: Patch) -> set[tuple[int, int]]:
    pairs = p.contacts.get_state()["pairs"].reshape(-1, 2)
    return {tuple(sorted((int(p.ids[i]), int(p.ids[j])))) for i, j in pairs}


def test_sort_is_a_permutation_keeping_identity_and_contacts() -> None:
    p = Patch(N=3000, seed=5, sort_every=0, progress=False)
    while len(_contact_pairs_by_id(p)) < 3 and p.sim.steps_done < 2000:
        p.steps(10)
    before, contacts = _by_id(p), _contact_pairs_by_id(p)
    assert len(contacts) >= 3   # touching pairs to carry over
    p.sort()
    assert not np.array_equal(p.ids, np.arange(p.sim.N))
    assert np.array_equal(np.sort(p.ids), np.arange(p.sim.N))
    assert np.array_equal(_by_id(p), before)
    assert _contact_pairs_by_id(p) == contacts
    # Sorted: x columns one contact range wide (2 R + skin, 2.5 m here, the window
    # margin may add to it: below 4 m) ascending through the array, so x never falls
    # by more than one 4 m strip from one particle to the next (unsorted: by up to 75)
    x = particle_state(p.sim).x
    assert np.all(np.diff(np.floor(x / 4.0)) >= -1)


def test_sorted_and_unsorted_runs_agree_to_round_off() -> None:
    """One step after a sort the states differ by round-off only (sums reordered):
    1e-9 m is ~1e6 ulp of a 100 m coordinate, far below any contact's 1e-3 m scale."""
    a = Patch(N=3000, seed=5, sort_every=0, progress=False)
    b = Patch(N=3000, seed=5, sort_every=10, progress=False)
    a.steps(11)
    b.steps(11)   # sorted at step 0 and 10
    assert np.abs(_by_id(a) - _by_id(b)).max() < 1e-9
    assert a.contacts.impacts == b.contacts.impacts


def test_resumed_sorting_run_is_bit_identical(tmp_path) -> None:
    a, b = full_and_resumed(tmp_path, SMALL)
    assert np.array_equal(a.snapshots["id"][-1], np.arange(a.snapshots["id"].shape[1]))
    for q in ("x", "y", "vz"):
        assert np.array_equal(a.snapshots[q][-1], b.snapshots[q][-1]), q
    for k in ("T_g", "impacts", "p_z_coll", "c_x"):
        assert np.array_equal(a.timeseries[k], b.timeseries[k], equal_nan=True), k
    assert np.array_equal(a.checkpoint["ids"], b.checkpoint["ids"])


def test_sort_moves_spins_with_their_particles() -> None:
    """With friction each particle has a spin (kept by the contact force, not by
    REBOUND): after a sort every spin is found again at its particle's new index."""
    import ctypes

    import rebound

    from ringplug import add_contacts, attach
    from ringplug._lib import lib

    base = Patch(N=3000, seed=5, sort_every=0, progress=False)
    sim = base.sim
    # A second simulation with the same particles, friction on.
    s2 = rebound.Simulation()
    s2.G = sim.G
    s2.gravity = "none"
    s2.root_size, s2.N_root_x, s2.N_root_y, s2.N_root_z = (sim.root_size, sim.N_root_x,
                                                          sim.N_root_y, sim.N_root_z)
    s2.boundary = "shear"
    for pt in sim.particles:
        s2.add(m=pt.m, r=pt.r, x=pt.x, y=pt.y, z=pt.z, vx=pt.vx, vy=pt.vy, vz=pt.vz)
    attach(s2, base.frequencies, "ghill")
    s2.dt = sim.dt
    c = add_contacts(s2, 0.5, t_contact=32.27, friction=0.5)
    s2.steps(200)
    spins = c.spins()
    assert np.abs(spins).max() > 0   # collisions have spun particles up
    order = np.empty(s2.N, dtype=np.int64)
    assert lib.rp_sim_sort(ctypes.addressof(s2),
                           order.ctypes.data_as(ctypes.POINTER(ctypes.c_int64))) == 0
    assert np.array_equal(c.spins(), spins[order])


def test_sort_same_order_for_any_thread_count_and_idempotent() -> None:
    """The re-sort's order is a total order of the particles (x column, y, old index),
    so the counting sort with its per-column sorts on 1 or 2 threads gives one answer;
    N = 4000 is above the 2048 items under which a loop stays on one thread
    (csrc/threads.h).  Sorting a sorted patch moves nothing."""
    ps = []
    for threads in (1, 2):
        p = Patch(N=4000, seed=8, sort_every=0, threads=threads, progress=False)
        p.steps(100)
        p.sort()
        ps.append(p)
    assert not np.array_equal(ps[0].ids, np.arange(4000))
    assert np.array_equal(ps[0].ids, ps[1].ids)
    assert np.array_equal(_by_id(ps[0]), _by_id(ps[1]))
    ids = ps[1].ids.copy()
    ps[1].sort()
    assert np.array_equal(ps[1].ids, ids)


def test_resumed_run_with_blocked_sweeps_is_bit_identical(tmp_path) -> None:
    """From N = 8192 on the exact operator sweeps its pairs in blocks (csrc/contact.c):
    the order is fixed by N and the pairs, not by the rest of the neighbour list, so
    the resumed run, whose list is built at the resume, has the uninterrupted run's
    bits.  N = 10186 (tau0 = 0.2 in 400 x 400 m), re-sorted every 20 steps."""
    cfg = {**SMALL, "box_x": 400.0, "box_y": 400.0, "orbits": 0.04,
           "output_every": 322.7, "snapshot_every": 322.7, "checkpoint_every": 322.7}
    a, b = full_and_resumed(tmp_path, cfg)
    assert a.snapshots["x"].shape[1] >= 8192
    for q in ("x", "y", "vz"):
        assert np.array_equal(a.snapshots[q][-1], b.snapshots[q][-1]), q
    for k in ("impacts", "p_z_coll"):
        assert np.array_equal(a.timeseries[k], b.timeseries[k], equal_nan=True), k

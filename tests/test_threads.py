"""Threads of the C loops: the same bits for any thread count, settings, fork safety.

The patches have N = 3000 (> the 2048 items below which a loop stays on one
thread, csrc/threads.h), so 2 and 3 threads really split every threaded loop.
Equality is exact (np.array_equal): the loops are written so that the order of
every floating-point sum is fixed by the particles alone, not by the threads.
"""

from __future__ import annotations

import multiprocessing
import os

import numpy as np
import pytest

import ringplug
from ringplug import diagnostics
from ringplug.gravity import cutoff_accelerations
from ringplug.threads import openmp_info, set_threads, threads_of

N = 3000


def _state(sim) -> np.ndarray:
    xyz = np.empty((sim.N, 3))
    v = np.empty((sim.N, 3))
    sim.serialize_particle_data(xyz=xyz, vxvyvz=v)
    return np.concatenate([xyz, v], axis=1)


def _run(threads: int, steps: int = 60, **kw) -> tuple[np.ndarray, ringplug.Patch]:
    p = ringplug.Patch(N=N, tau0=0.3, seed=3, threads=threads, progress=False, **kw)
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
    kw = {**kw, "gravity": "none", "N": N, "tau0": 0.3, "seed": 4, "threads": 2,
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


def test_threads_setting_and_default(monkeypatch):
    """The setting reaches the simulation; 0 is OMP_NUM_THREADS if set, else 1."""
    p = ringplug.Patch(N=200, tau0=0.1, seed=1, progress=False)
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
    p = ringplug.Patch(N=N, tau0=0.3, seed=2, threads=2, progress=False)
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

"""Ring-level accuracy of ghill's exact contact operator at the paper's step (slow).

Long branches of a ring from one start decorrelate within a few orbits, and their
means then differ by the ring's own wander (percent-level in the paper's T1 ring), so
they cannot resolve a small step bias.  Short branches from one state still follow
one trajectory: their box-RMS T_g differs only by what the step does to the ring's
energy budget (benchmarks/bench_ring_drift.py does this at full size).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import rebound

import ringplug

RING = {"box_x": 150.0, "box_y": 150.0, "tau0": 0.05, "eps_n": 0.1}   # T1 density, N = 358


def _box_rms_tg(sim: rebound.Simulation, psi: float) -> float:
    xyz, v = np.empty((sim.N, 3)), np.empty((sim.N, 3))
    sim.serialize_particle_data(xyz=xyz, vxvyvz=v)
    v[:, 1] -= psi * xyz[:, 0]
    return float((v.std(axis=0) ** 2).mean())


def _branch(path: str, dt: float, orbits: float, eps_n: float | None = None) -> float:
    """Mean box-RMS T_g (m^2/s^2) over ``orbits`` from the state saved at ``path``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # REBOUND's reload notice
        sim = rebound.Simulation(path)
        sim.dt = dt
        cfg = ringplug.PatchConfig(**{**RING, **({"eps_n": eps_n} if eps_n else {})},
                                   dt=dt, orbits=orbits, contact_scheme="exact")
        p = ringplug.Patch._from_checkpoint(cfg, sim)
    steps = round(p.period / 8 / dt)
    tg = []
    for _ in range(round(8 * orbits)):
        sim.steps(steps)
        tg.append(_box_rms_tg(sim, p.frequencies.Psi))
    return float(np.mean(tg))


@pytest.mark.slow
def test_papers_step_does_not_bias_the_t1_ring_energy_budget(tmp_path):
    p = ringplug.Patch(**RING, dt=2.5, integrator="ghill", seed=3, orbits=40)
    p.sim.integrate(30 * p.period, exact_finish_time=0)
    diff, control = [], []
    for k in range(4):
        path = str(tmp_path / f"start{k}.bin")
        p.sim.save_to_file(path)
        ref = _branch(path, 0.625, 2.0)
        diff.append(_branch(path, 2.5, 2.0) / ref - 1.0)
        control.append(_branch(path, 2.5, 2.0, eps_n=0.2) / ref - 1.0)
        p.sim.integrate(p.sim.t + 2 * p.period, exact_finish_time=0)
    # A steady-state T_g bias b shows in a 2-orbit window from a common start as
    # ~0.27 b (the part of a T_g perturbation the ring relaxes within 2 orbits,
    # bench_ring_drift.py at N = 1432).  Measured here, per start: 2.5 s against
    # 0.625 s between -0.011 % and +0.014 %, so 0.05 % on the mean of 4 is ~10 of its
    # standard errors and flags a steady bias above ~0.2 %; the +1.1 % long-branch
    # excess once reported for this ring would show as ~0.3 %.
    assert abs(np.mean(diff)) < 5e-4
    # the test sees a real bias: eps_n = 0.2 instead of 0.1 (a hotter ring) gives
    # +1.1 % to +6.1 % per start here (+4.3 % on average at N = 1432)
    assert np.mean(control) > 1e-2

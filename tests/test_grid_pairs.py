"""The neighbour grid's candidate pairs (csrc/grid.c): the right set, the same order for
any thread count.

The grid sorts the bodies into columns (a radix sort threaded over contiguous ranges of
bodies), sorts each column by z and sweeps a half stencil over the columns (threaded
over ranges of columns).  Checked here through the test entry point
``rp_grid_pairs_sim``: the pairs found are exactly the pairs whose nearest periodic
images are closer than r_i + r_j + skin (brute force over all pairs, the box's images
taken as REBOUND's shear boundary places them), each once, and the list -- pairs and
their order -- is the same for 1, 2 and 3 threads, for N below and above the 2048 items
under which a loop stays on one thread (RP_OMP_MIN, csrc/threads.h).
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
import rebound
from conftest import shear_box_sim

from ringplug._lib import lib

lib.rp_grid_pairs_sim.restype = ctypes.c_longlong
lib.rp_grid_pairs_sim.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_int,
                                  ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]

OMP_MIN = 2048   # csrc/threads.h: below this many bodies the build runs on one thread
SKIN = 0.4       # m


def _grid_pairs(sim: rebound.Simulation, threads: int) -> np.ndarray:
    """The (i, j) pairs of the grid, in its order."""
    cap = 64 * sim.N
    out = np.zeros(2 * cap, np.uint32)
    n = lib.rp_grid_pairs_sim(ctypes.addressof(sim), SKIN, threads, out.ctypes.data, cap, 1)
    assert 0 <= n <= cap, n
    return out[:2 * n].reshape(-1, 2).astype(np.int64)


def _brute_pairs(sim: rebound.Simulation) -> tuple[set, set]:
    """Pairs i < j whose nearest images are within r_i + r_j + SKIN, by testing every
    pair; and the pairs within 1e-9 (relative, in the squared distance) of that reach,
    which rounding may put on either side (none in practice: random doubles)."""
    n = sim.N
    xyz = np.empty((n, 3))
    sim.serialize_particle_data(xyz=xyz)
    r = np.array([p.r for p in sim.particles])
    periodic = sim.boundary in ("periodic", "shear")
    L = sim.root_size * np.array([sim.N_root_x, sim.N_root_y, sim.N_root_z], float)
    slip = 0.0
    if sim.boundary == "shear":   # csrc/grid.c rp_box_of_simulation
        slip = np.fmod(-1.5 * sim.OMEGA * L[0] * sim.t, L[1])
        slip = slip - L[1] if slip >= 0.5 * L[1] else (slip + L[1] if slip < -0.5 * L[1] else slip)
    inside, edge = set(), set()
    for a in range(0, n, 512):
        i = np.arange(a, min(a + 512, n))[:, None]
        d = xyz[None, :, :] - xyz[i[:, 0], None, :]
        if periodic:
            dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
            hi_x, lo_x = dx > 0.5 * L[0], dx < -0.5 * L[0]
            dx = np.where(hi_x, dx - L[0], np.where(lo_x, dx + L[0], dx))
            dy = np.where(hi_x, dy - slip, np.where(lo_x, dy + slip, dy))
            dy = np.where(dy >= 0.5 * L[1], dy - L[1], np.where(dy < -0.5 * L[1], dy + L[1], dy))
            dz = np.where(dz >= 0.5 * L[2], dz - L[2], np.where(dz < -0.5 * L[2], dz + L[2], dz))
            d2 = dx * dx + dy * dy + dz * dz
        else:
            d2 = (d * d).sum(axis=-1)
        reach2 = (r[i[:, 0], None] + r[None, :] + SKIN) ** 2
        upper = np.arange(n)[None, :] > i
        for ii, jj in zip(*np.nonzero(upper & (d2 < reach2)), strict=True):
            inside.add((int(i[ii, 0]), int(jj)))
        for ii, jj in zip(*np.nonzero(upper & (np.abs(d2 - reach2) <= 1e-9 * reach2)), strict=True):
            edge.add((int(i[ii, 0]), int(jj)))
    return inside, edge


def _layer(sim: rebound.Simulation, n: int, half_z: float, seed: int, r=(0.5, 1.0)) -> None:
    rng = np.random.default_rng(seed)
    L = sim.root_size
    for _ in range(n):
        sim.add(m=1.0, r=float(rng.uniform(*r)), x=float(rng.uniform(-0.499, 0.499) * L),
                y=float(rng.uniform(-0.499, 0.499) * L), z=float(rng.uniform(-half_z, half_z)))


def _sheared(n: int, size: float, half_z: float, seed: int) -> rebound.Simulation:
    sim = shear_box_sim(size)
    sim.OMEGA = 1.9e-4
    sim.t = 3.7e4   # a slip of a non-whole number of columns: the x face meets 4 columns
    _layer(sim, n, half_z, seed)
    return sim


def _periodic_thick(n: int, size: float, seed: int) -> rebound.Simulation:
    sim = shear_box_sim(size)
    sim.boundary = "periodic"
    _layer(sim, n, 0.499 * size, seed)   # dense columns (> 24 bodies: the heap sort)
    return sim


def _open_with_far_body(n: int, seed: int) -> rebound.Simulation:
    sim = shear_box_sim(400.0)
    sim.boundary = "none"
    _layer(sim, n, 3.0, seed)
    # 1e15 m away: 4e14 columns, beyond the sort's 32-bit column coordinates, so the
    # grid widens that side's columns and takes the coordinates again
    sim.add(m=1.0, r=0.7, x=1e15, y=-3e14, z=0.0)
    sim.add(m=1.0, r=0.7, x=1e15 + 1.0, y=-3e14 + 0.5, z=0.3)   # one pair out there
    return sim


CASES = {
    "shear-500": lambda: _sheared(500, 50.0, 3.0, 1),
    f"shear-{OMP_MIN - 1}": lambda: _sheared(OMP_MIN - 1, 100.0, 3.0, 2),
    f"shear-{OMP_MIN}": lambda: _sheared(OMP_MIN, 100.0, 3.0, 3),
    "shear-6000": lambda: _sheared(6000, 150.0, 4.0, 4),
    "periodic-thick-5000": lambda: _periodic_thick(5000, 32.0, 5),
    "open-far-3000": lambda: _open_with_far_body(3000, 6),
}


@pytest.mark.parametrize("case", list(CASES))
def test_grid_finds_every_pair_within_reach_once(case):
    sim = CASES[case]()
    pairs = _grid_pairs(sim, 1)
    found = {(int(i), int(j)) for i, j in pairs}
    assert len(found) == len(pairs), "a pair found twice"
    assert (pairs[:, 0] < pairs[:, 1]).all()
    inside, edge = _brute_pairs(sim)
    assert len(inside) > 0
    # exact agreement away from the reach itself (rounding there is not the grid's)
    assert found - edge == inside - edge


@pytest.mark.parametrize("case", list(CASES))
def test_grid_pairs_same_order_for_any_thread_count(case):
    sim = CASES[case]()
    one = _grid_pairs(sim, 1)
    for threads in (2, 3):
        assert np.array_equal(_grid_pairs(sim, threads), one), threads

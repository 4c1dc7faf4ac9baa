"""Initial particle positions: random non-overlapping spheres in a shear-periodic box."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["random_positions"]


def random_positions(n: int, radius: float, lx: float, ly: float, x_range: float, z0: float,
                     rng: np.random.Generator, max_rounds: int = 10_000,
                     progress: bool = False) -> np.ndarray:
    """Random non-overlapping sphere centres, periodic in x and y (m).

    Random sequential addition in batches on a cell grid: the cells are smaller
    than d/√3 (d = 2 ``radius``), so a cell holds at most one centre and a
    candidate is compared with the centres of the few cells within d only.  A
    batch's candidates that overlap an accepted sphere (across the periodic faces),
    or an earlier candidate of the batch, are redrawn.  The work is O(n) (3e5
    spheres in about a second); when the grid would be far larger than n (a very
    thick or sparse layer) a k-d tree does the same job.

    Parameters
    ----------
    n : int
        Number of spheres.
    radius : float
        Sphere radius (m).
    lx, ly : float
        Periodic box lengths (m).
    x_range : float
        Width of the central strip in x to fill (m), ≤ lx.
    z0 : float
        Half-thickness of the layer (m).
    rng : numpy.random.Generator
        Random generator (the run's seed).
    max_rounds : int
        Batches drawn before giving up.
    progress : bool
        Show a progress bar when placing takes longer than a second.

    Raises
    ------
    ValueError
        The spheres could not be placed (the layer is too full).
    """
    from .runner import progress_bar

    d = 2.0 * radius
    side = d / math.sqrt(3.0) * (1.0 - 1e-9)
    nx, ny = max(1, math.ceil(lx / side)), max(1, math.ceil(ly / side))
    nz = max(1, math.ceil(2.0 * z0 / side))
    reach = (math.ceil(d / (lx / nx)), math.ceil(d / (ly / ny)), math.ceil(d / (2.0 * z0 / nz)))
    if nx * ny * (nz + 2 * reach[2]) > max(64 * n, 1 << 22):
        return _random_positions_kdtree(n, radius, lx, ly, x_range, z0, rng, max_rounds)
    sx, sy, sz = lx / nx, ly / ny, 2.0 * z0 / nz
    pad = reach[2]
    grid = np.full((nx, ny, nz + 2 * pad), -1, dtype=np.int64)
    # cell offsets whose cells can hold a centre closer than d to one in the middle cell
    def gap2(o: tuple[int, int, int]) -> float:  # squared distance between the cells
        return ((max(abs(o[0]) - 1, 0) * sx) ** 2 + (max(abs(o[1]) - 1, 0) * sy) ** 2
                + (max(abs(o[2]) - 1, 0) * sz) ** 2)

    # offsets of the cells that can hold a centre closer than d to one in the middle
    # cell, nearest first (where a rejected candidate is most likely rejected)
    offsets = sorted(((i, j, k) for i in range(-reach[0], reach[0] + 1)
                      for j in range(-reach[1], reach[1] + 1)
                      for k in range(-reach[2], reach[2] + 1)
                      if (i, j, k) != (0, 0, 0)), key=lambda o: (gap2(o), o))
    offsets = [o for o in offsets if gap2(o) < d * d]
    acc = np.empty((n, 3))
    n_acc = 0
    rate = 1.0  # acceptance fraction of the last batch
    bar = progress_bar(total=n, desc="placing particles", unit="particle", delay=1.0,
               disable=not progress, leave=False)
    try:
        for _ in range(max_rounds):
            need = n - n_acc
            if need == 0:
                return acc
            m = int(min(max(need / max(rate, 1e-3), 1024), 4 * n + 1024))
            c = np.column_stack([rng.uniform(-x_range / 2, x_range / 2, m),
                                 rng.uniform(-ly / 2, ly / 2, m),
                                 rng.uniform(-z0, z0, m)])
            ix = np.minimum((np.mod(c[:, 0], lx) / sx).astype(np.int64), nx - 1)
            iy = np.minimum((np.mod(c[:, 1], ly) / sy).astype(np.int64), ny - 1)
            iz = np.minimum(((c[:, 2] + z0) / sz).astype(np.int64), nz - 1) + pad
            # a cell holds one centre: drop candidates in occupied cells, and all but the
            # first candidate of a cell
            flat = (ix * ny + iy) * grid.shape[2] + iz
            free = grid.ravel()[flat] < 0
            _, first = np.unique(flat[free], return_index=True)
            keep = np.flatnonzero(free)[np.sort(first)]
            c, ix, iy, iz = c[keep], ix[keep], iy[keep], iz[keep]
            ids = n_acc + np.arange(len(c))
            grid[ix, iy, iz] = ids
            allp = np.concatenate([acc[:n_acc], c])
            ok = np.ones(len(c), dtype=bool)
            live = np.arange(len(c))  # candidates not yet rejected (compacted now and then)
            lx_, ly_, lz_, lid = ix, iy, iz, ids
            for i, j, k in offsets:
                nb = grid[(lx_ + i) % nx, (ly_ + j) % ny, lz_ + k]
                # accepted spheres and earlier candidates of this batch win
                hit = (nb >= 0) & (nb < lid)
                if not hit.any():
                    continue
                h = live[hit]
                delta = c[h] - allp[nb[hit]]
                delta[:, 0] -= lx * np.round(delta[:, 0] / lx)
                delta[:, 1] -= ly * np.round(delta[:, 1] / ly)
                ok[h[np.einsum("ij,ij->i", delta, delta) < d * d]] = False
                still = ok[live]
                if 4 * np.count_nonzero(~still) > len(live):
                    live = live[still]
                    if len(live) == 0:
                        break
                    lx_, ly_, lz_, lid = ix[live], iy[live], iz[live], ids[live]
            good = np.flatnonzero(ok)[:need]
            grid[ix, iy, iz] = -1
            new = n_acc + np.arange(len(good))
            grid[ix[good], iy[good], iz[good]] = new
            acc[n_acc:n_acc + len(good)] = c[good]
            n_acc += len(good)
            rate = max(len(good) / m, 1e-6)
            bar.update(len(good))
    finally:
        bar.close()
    if n_acc == n:
        return acc
    raise ValueError(f"could not place {n} non-overlapping particles of radius {radius} m in "
                     f"a {x_range} x {ly} x {2 * z0} m layer ({n_acc} placed): lower tau0/N "
                     "or raise z0")


def _random_positions_kdtree(n: int, radius: float, lx: float, ly: float, x_range: float,
                             z0: float, rng: np.random.Generator,
                             max_rounds: int) -> np.ndarray:
    """`random_positions` for sparse layers, where a cell grid would be too large."""
    d = 2.0 * radius
    accepted = np.empty((0, 3))
    big = 4.0 * (z0 + d) + 1.0  # z is not periodic: a box far larger than the layer
    for _ in range(max_rounds):
        need = n - len(accepted)
        if need == 0:
            return accepted
        c = np.column_stack([rng.uniform(-x_range / 2, x_range / 2, need),
                             rng.uniform(-ly / 2, ly / 2, need),
                             rng.uniform(-z0, z0, need)])
        wrapped = np.column_stack([c[:, 0] % lx, c[:, 1] % ly, c[:, 2] + big / 2])
        ok = np.ones(need, dtype=bool)
        if len(accepted):
            acc_w = np.column_stack([accepted[:, 0] % lx, accepted[:, 1] % ly,
                                     accepted[:, 2] + big / 2])
            tree = cKDTree(acc_w, boxsize=(lx, ly, big))
            dist, _ = tree.query(wrapped, k=1, distance_upper_bound=d)
            ok &= ~np.isfinite(dist)
        pairs = cKDTree(wrapped, boxsize=(lx, ly, big)).query_pairs(d, output_type="ndarray")
        if len(pairs):
            ok[pairs.max(axis=1)] = False
        accepted = np.vstack([accepted, c[ok]])
    raise ValueError(f"could not place {n} non-overlapping particles of radius {radius} m in "
                     f"a {x_range} x {ly} x {2 * z0} m layer: lower tau0/N or raise z0")

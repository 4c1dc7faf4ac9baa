r"""Particle sizes and spins of a ring patch: size distributions, placement, spin diagnostics.

A size distribution :math:`dN/dr \propto r^{-q}` between ``r_min`` and ``r_max`` (m) is
sampled by inverting its cumulative distribution with a seeded numpy generator, and the
particles are placed without overlaps, largest first (`random_positions_mixed`).

Which radius normalises the diagnostics (docs/particles.md): the *effective radius*
:math:`R_\mathrm{eff} = \langle r^3\rangle/\langle r^2\rangle`, the radius of identical
particles with the same optical depth and surface density (for one size it is that size).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from . import checks

__all__ = ["SizeDistribution", "effective_radius", "luding_rotational_ratio",
           "random_positions_mixed", "spin_diagnostics"]

_KEYS = ("q", "r_min", "r_max")


class SizeDistribution:
    r"""A power law :math:`dN/dr \propto r^{-q}` on [r_min, r_max].

    Parameters
    ----------
    q : float
        Power-law index (dimensionless, finite; 3 is the usual ring value; any sign).
    r_min, r_max : float
        Smallest and largest radius (m), 0 < r_min < r_max.
    """

    def __init__(self, q: float, r_min: float, r_max: float) -> None:
        self.q = checks.real("size_distribution.q", q, "dimensionless")
        if not math.isfinite(self.q):
            raise ValueError(f"size_distribution.q must be finite, got {q!r}")
        self.r_min = checks.positive("size_distribution.r_min", r_min, "m")
        self.r_max = checks.positive("size_distribution.r_max", r_max, "m")
        if not self.r_min < self.r_max:
            raise ValueError(f"size_distribution needs r_min < r_max, got r_min = "
                             f"{self.r_min:g} m, r_max = {self.r_max:g} m")

    @classmethod
    def from_mapping(cls, value: Any) -> SizeDistribution:
        """Build one from ``{q = ..., r_min = ..., r_max = ...}`` (a dict, or an instance)."""
        if isinstance(value, SizeDistribution):
            return value
        if not isinstance(value, dict):
            raise TypeError("size_distribution must be a table {q, r_min, r_max} (radii in "
                            f"m), got {checks.describe(value)}")
        missing = [k for k in _KEYS if k not in value]
        extra = sorted(set(value) - set(_KEYS))
        if missing or extra:
            raise ValueError("size_distribution takes exactly q, r_min, r_max (m); "
                             + (f"missing {', '.join(missing)}" if missing else "")
                             + ("; " if missing and extra else "")
                             + (f"unknown {', '.join(extra)}" if extra else ""))
        return cls(value["q"], value["r_min"], value["r_max"])

    def to_dict(self) -> dict[str, float]:
        """``{"q": q, "r_min": r_min, "r_max": r_max}``."""
        return {"q": self.q, "r_min": self.r_min, "r_max": self.r_max}

    def _integral(self, s: float) -> float:
        # int_a^b r^s dr
        a, b = self.r_min, self.r_max
        if abs(s + 1.0) < 1e-12:
            return math.log(b / a)
        return (b ** (s + 1.0) - a ** (s + 1.0)) / (s + 1.0)

    def moment(self, k: float) -> float:
        r"""The expectation :math:`\langle r^k\rangle` (m^k) of the distribution."""
        return self._integral(k - self.q) / self._integral(-self.q)

    @property
    def effective_radius(self) -> float:
        r""":math:`\langle r^3\rangle/\langle r^2\rangle` of the distribution (m)."""
        return self.moment(3.0) / self.moment(2.0)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` radii (m) drawn by inverting the cumulative distribution."""
        u = rng.random(n)
        a, b, q = self.r_min, self.r_max, self.q
        if abs(q - 1.0) < 1e-12:
            r = a * (b / a) ** u
        else:
            s = 1.0 - q
            r = (a**s + u * (b**s - a**s)) ** (1.0 / s)
        return np.clip(r, a, b)

    def __repr__(self) -> str:
        return (f"SizeDistribution(q={self.q:g}, r_min={self.r_min:g} m, "
                f"r_max={self.r_max:g} m)")


def effective_radius(r: np.ndarray) -> float:
    r"""Effective radius of a set of radii (m): :math:`\sum r^3/\sum r^2`; for one size, that size.

    The radius of identical particles with the same number-weighted optical depth
    (∝ Σ r²) and mass (∝ Σ r³) per particle cross-section.  When every radius is the
    same the plain mean is returned (bit for bit what ringplug reported before size
    distributions existed).
    """
    r = np.asarray(r, dtype=float)
    if r.size == 0 or r.min() == r.max():
        return float(r.mean())
    return float(np.sum(r**3) / np.sum(r**2))


def random_positions_mixed(radii: np.ndarray, lx: float, ly: float, x_range: float,
                           z0: float, rng: np.random.Generator,
                           max_rounds: int = 10_000) -> np.ndarray:
    """Random non-overlapping centres for spheres of the given radii, periodic in x and y (m).

    Random sequential addition, largest spheres first, in batches of similar size: a
    batch's candidates are checked against every accepted sphere within r_i + r_j
    (k-d trees, across the periodic faces) and against each other, and the rejected
    ones are redrawn.

    Parameters
    ----------
    radii : ndarray
        Sphere radii (m), > 0.
    lx, ly : float
        Periodic box lengths (m).
    x_range : float
        Width of the central strip in x to fill (m), <= lx.
    z0 : float
        Half-thickness of the layer the centres are drawn in (m).
    rng : numpy.random.Generator
        Random generator (the run's seed).
    max_rounds : int
        Batches drawn before giving up.

    Returns
    -------
    ndarray, shape (N, 3)
        Centres, in the order of ``radii``.

    Raises
    ------
    ValueError
        The spheres could not be placed (the layer is too full).
    """
    radii = np.asarray(radii, dtype=float)
    n = len(radii)
    order = np.argsort(-radii, kind="stable")
    out = np.empty((n, 3))
    big = 4.0 * (z0 + 2.0 * float(radii.max(initial=0.0))) + 1.0  # z is not periodic
    acc_w = np.empty((0, 3))   # accepted centres, wrapped into the trees' box
    acc_r = np.empty(0)
    tree = None
    pending = order
    batch = 4096
    rounds = 0
    while len(pending):
        todo = pending[:batch]
        while len(todo):
            rounds += 1
            if rounds > max_rounds:
                raise ValueError(f"could not place {n} non-overlapping particles of radii "
                                 f"{radii.min():g}-{radii.max():g} m in a {x_range} x {ly} x "
                                 f"{2 * z0} m layer ({n - len(pending)} placed): lower "
                                 "tau0/N or raise z0")
            rc = radii[todo]
            c = np.column_stack([rng.uniform(-x_range / 2, x_range / 2, len(todo)),
                                 rng.uniform(-ly / 2, ly / 2, len(todo)),
                                 rng.uniform(-z0, z0, len(todo))])
            w = np.column_stack([c[:, 0] % lx, c[:, 1] % ly, c[:, 2] + big / 2])
            ok = np.ones(len(todo), dtype=bool)
            ct = cKDTree(w, boxsize=(lx, ly, big))
            if tree is not None:
                reach = float(rc.max() + acc_r.max())
                dm = ct.sparse_distance_matrix(tree, reach, output_type="ndarray")
                if len(dm):
                    hit = dm["v"] < rc[dm["i"]] + acc_r[dm["j"]]
                    ok[dm["i"][hit]] = False
            pairs = ct.query_pairs(2.0 * float(rc.max()), output_type="ndarray")
            if len(pairs):
                d = w[pairs[:, 0]] - w[pairs[:, 1]]
                d[:, 0] -= lx * np.round(d[:, 0] / lx)
                d[:, 1] -= ly * np.round(d[:, 1] / ly)
                hit = np.einsum("ij,ij->i", d, d) < (rc[pairs[:, 0]] + rc[pairs[:, 1]]) ** 2
                # the later (smaller or equal) candidate of an overlapping pair is redrawn
                ok[pairs[hit].max(axis=1)] = False
            good = todo[ok]
            out[good] = c[ok]
            acc_w = np.vstack([acc_w, w[ok]])
            acc_r = np.concatenate([acc_r, rc[ok]])
            tree = cKDTree(acc_w, boxsize=(lx, ly, big))
            todo = todo[~ok]
        pending = pending[batch:]
    return out


def spin_diagnostics(m: np.ndarray, r: np.ndarray, v: np.ndarray, spins: np.ndarray,
                     Omega: float) -> dict[str, float]:
    r"""Rotational against translational random energy of homogeneous spheres.

    Parameters
    ----------
    m, r : ndarray, shape (N,)
        Masses (kg) and radii (m).
    v : ndarray, shape (N, 3)
        Velocities relative to the shear flow (x', y' − Ψx, z') (m/s).
    spins : ndarray, shape (N, 3)
        Spins in the rotating frame (rad/s).
    Omega : float
        Orbital frequency (rad/s), for ``spin_z_per_Omega``.

    Returns
    -------
    dict
        ``spin_z`` (rad/s): mass-weighted mean ω_z in the rotating frame (half the
        shear flow's vorticity, Ψ/2, for particles rolling with the flow);
        ``spin_z_per_Omega``: the same over Ω; ``T_rot`` (m²/s²): Σ I |ω − ω̄|² / (3M),
        the spin temperature per unit mass (I = 2/5 m r²); ``T_trans`` (m²/s²):
        Σ m |v − v̄|² / (3M), mass-weighted; ``rot_trans_ratio``: T_rot/T_trans, the
        ratio of random rotational to random translational kinetic energy;
        ``rot_trans_ratio_total``: the same with the mean spin's energy included.
    """
    m = np.asarray(m, dtype=float)
    inertia = 0.4 * m * np.asarray(r, dtype=float) ** 2
    M = float(m.sum())
    wbar = (inertia[:, None] * spins).sum(axis=0) / inertia.sum()
    vbar = (m[:, None] * v).sum(axis=0) / M
    T_rot = float(np.sum(inertia * np.sum((spins - wbar) ** 2, axis=1)) / (3.0 * M))
    T_rot_all = float(np.sum(inertia * np.sum(spins**2, axis=1)) / (3.0 * M))
    T_tr = float(np.sum(m * np.sum((v - vbar) ** 2, axis=1)) / (3.0 * M))
    spin_z = float(np.sum(m * spins[:, 2]) / M)
    return {"spin_z": spin_z, "spin_z_per_Omega": spin_z / Omega, "T_rot": T_rot,
            "T_trans": T_tr, "rot_trans_ratio": T_rot / T_tr if T_tr > 0 else math.nan,
            "rot_trans_ratio_total": T_rot_all / T_tr if T_tr > 0 else math.nan}


def luding_rotational_ratio(eps_t: float, inertia: float = 0.4) -> float:
    r"""Steady T_rot/T_trans of rough spheres of constant tangential restitution β = eps_t.

    Kinetic theory of rough inelastic spheres (Luding, Huthmann, McNamara & Zippelius
    1998, Phys. Rev. E 58, 3416): with q = I/(m r²) and η = q(1 + β)/(2(1 + q)) the
    rotational temperature of a homogeneous, isotropic (Maxwellian) gas relaxes to
    T_rot/T_trans = η/(1 − η/q), whatever the normal restitution and whatever heats the
    translation: 1 for β = 1 (equipartition), 0.4615 for β = 0.5 (q = 2/5).  A cool
    sheared ring (velocity dispersion of a few R Ω) is not such a gas: the mean shear
    across a pair and its anisotropic velocity ellipsoid give its impacts more tangential
    velocity, and its ratio is higher (docs/particles.md, "Why: the formula's isotropic
    gas is not a sheared ring").
    """
    eta = inertia * (1.0 + eps_t) / (2.0 * (1.0 + inertia))
    return eta / (1.0 - eta / inertia)

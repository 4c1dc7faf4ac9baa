r"""Diagnostics of a ring patch: the quantities of the paper's Appendix C, and more.

Everything here reads a `ParticleState` (positions, velocities, masses, radii
and the time, copied out of a ``rebound.Simulation`` by `particle_state`), the
`Box` and the central body's `Frequencies`, and returns plain floats in SI
units.  Loops over particles and pairs run in C (``csrc/diagnostics.c``).

What is computed, and where it is defined
-----------------------------------------
`snapshot`
    c_x, c_y, c_z (eq. C.1, local, per-particle RVE), T_g (C.2), tau (C.3),
    t_v (C.4), w_r (C.5), n_s, the streaming pressures p_z,str and p_x,str
    (C.6), Toomre Q (C.8), the centre-of-mass invariants u and w (Sec. 2.3.2)
    and the translational viscosity; with accumulators from the contact force
    also the collisional parts (`collisional`), with ``self_gravity=True`` the
    gravitational stress (`gravitational_stress`).  Where other codes define a
    quantity differently, both are given, labelled (`DEFINITIONS`): the box-RMS
    dispersions ``c_x_box`` ... ``T_g_box``, ``Q_box`` (`box_dispersion`) and the
    thickness about the mean height ``t_v_centred`` (`vertical_thickness`).
`collisional`
    p_z,coll and p_x,coll (C.6) and the collisional viscosity, from the sums
    the contact force accumulates (`ContactSums`).
`impact_frequency`
    omega_c (item 6 of Appendix C: each impact counted once) and the rate at
    which one particle is hit (each impact counted for both partners, 2x).
`spreading_rate`
    s_wr (item 5 of Appendix C) and d(w_r^2)/dt of a T2 ring.
`block_average`, `steady_state`
    time averages with honest error bars, and where a time series becomes
    stationary.

Conventions
-----------
* Frame of the guiding centre: x radial outward, y along the orbit, z normal.
  The shear flow is y' = Psi x, Psi = (kappa^2 - 4 Omega^2)/(2 Omega) (`Frequencies.Psi`).
* Shear-periodic images (paper Sec. 2.3.1, REBOUND's shear boundary): the copy of
  the box displaced by +Lx in x is displaced by the slip Psi Lx t (mod Ly) in y
  and moves faster by Psi Lx in y.  y' - Psi x is the same for a particle and all
  its images, so velocities in y are always taken as y' - Psi x.
* Pressures (Pa) are the force per unit area that the lower half (z < 0), or the
  radially inner half (x < 0), exerts on the other half across the plane:
  positive pushes the halves apart.  A particle at exactly 0 belongs to the
  upper (outer) half.
* Stress tensors ``Pi_*`` are vertically integrated (N/m): momentum flux per unit
  length, sum over the particles or pairs divided by the ring's area.
* Viscosities (m^2/s) follow Wisdom & Tremaine (1988) and Salo (1995):
  nu = Pi_xy / (sigma (-Psi)), so that nu > 0 transports angular momentum
  outwards (Pi_xy > 0 for Psi < 0).  sigma cancels: nu = sum_xy / (M (-Psi)).
* Area: the ring's surface A = W Ly with W the radial extent given by
  ``ring_width``: ``"box"`` (W = Lx, a T1 patch whose particles fill the box:
  then tau is exactly eq. C.3), ``"w_r"`` (W = w_r rp, the paper's A_z = w_r y_TS,
  for T2) or a number in m.  tau, sigma, n_s, Q and A_z use it; A_x = t_v rp Ly.
* rp is the particle radius; t_v and w_r are in units of rp, as the paper.  With mixed
  sizes rp is the effective radius sum r^3/sum r^2 (docs/particles.md), ``r_mean`` the
  plain mean; number-weighted (``c_x_box``, ...) and mass-weighted (``c_x_box_mw``, ...)
  box dispersions are both given.
"""

from __future__ import annotations

import ctypes
import math
import statistics
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import rebound
from numpy.typing import ArrayLike, NDArray
from scipy.constants import G as G_CODATA

from . import checks
from ._lib import lib
from .body import Frequencies
from .gravity import CUTOFF_RP, check_cutoff

__all__ = [
    "DEFINITIONS",
    "BlockAverage",
    "Box",
    "ContactSums",
    "ParticleState",
    "SteadyState",
    "block_average",
    "box_dispersion",
    "collisional",
    "gravitational_stress",
    "impact_frequency",
    "linear_trend",
    "local_dispersion",
    "particle_state",
    "snapshot",
    "spreading_rate",
    "steady_state",
    "streaming_pressure",
    "summarize",
    "vertical_thickness",
]

_dp = ctypes.POINTER(ctypes.c_double)
_ip = ctypes.POINTER(ctypes.c_int)
lib.rp_diag_rve_dispersion.restype = ctypes.c_int
lib.rp_diag_rve_dispersion.argtypes = [
    ctypes.c_int, _dp, _dp, _dp, _dp, _dp, _dp,
    ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double, _dp, _ip,
]
lib.rp_diag_gravity_stress.restype = ctypes.c_int
lib.rp_diag_gravity_stress.argtypes = [
    ctypes.c_int, _dp, _dp, _dp, _dp,
    ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double,
    _dp, _dp, _dp,
]
lib.rp_diag_box_moments.restype = ctypes.c_int
lib.rp_diag_box_moments.argtypes = [ctypes.c_int, _dp, _dp, _dp, _dp, _dp]
_C_ERRORS = {-1: "out of memory", -2: "argument out of range"}

RVE_DIAMETER_RP = 20.0
"""The paper's RVE diameter, in particle radii (Appendix C, item 1)."""
TOOMRE_CONSTANT = 3.36
"""Toomre's constant for a particle disk (eq. C.8)."""


DEFINITIONS: dict[str, str] = {
    "c_x": "paper (Appendix C, eq. C.1): per-particle dispersion about the mean of its "
           "20-rp RVE (1/n), averaged over particles",
    "c_y": "paper (eq. C.1), of y' - Psi x: local RVE dispersion averaged over particles",
    "c_z": "paper (eq. C.1): local RVE dispersion averaged over particles",
    "T_g": "paper (eq. C.2): (c_x^2 + c_y^2 + c_z^2)/3 of the local (RVE) dispersions",
    "Q": "paper (eq. C.8): c_x kappa/(3.36 G sigma) with the local (RVE) c_x",
    "c_x_box": "box RMS of x' about its box mean (hard-sphere codes: REBOUND, Salo)",
    "c_y_box": "box RMS of y' - Psi x (about the mean shear flow) about its box mean",
    "c_z_box": "box RMS of z' about its box mean",
    "T_g_box": "(c_x_box^2 + c_y_box^2 + c_z_box^2)/3",
    "Q_box": "c_x_box kappa/(3.36 G sigma)",
    "c_x_box_mw": "mass-weighted box RMS of x' about the mass-weighted mean: "
                  "sqrt(sum m (x' - u)^2 / M)",
    "c_y_box_mw": "mass-weighted box RMS of y' - Psi x about its mass-weighted mean",
    "c_z_box_mw": "mass-weighted box RMS of z' about its mass-weighted mean",
    "T_g_box_mw": "(c_x_box_mw^2 + c_y_box_mw^2 + c_z_box_mw^2)/3 (mass-weighted)",
    "rp": "radius normalising t_v, w_r and the RVE: the particle radius, or for mixed "
          "sizes the effective radius sum r^3 / sum r^2",
    "t_v": "paper (eq. C.4): sqrt(12 <z^2>)/rp, about z = 0",
    "t_v_centred": "sqrt(12 <(z - <z>)^2>)/rp, about the mean height",
    "omega_c": "paper (Appendix C, item 6): impacts per second per particle, each "
               "impact counted once",
    "omega_c_both": "impacts per second per particle, each impact counted for both "
                    "partners (2 omega_c): the rate at which one particle is hit",
    "omega_c_onset": "omega_c counting a pair only when it comes into contact (in a "
                     "hard-sphere code: not when it is resolved again while it still "
                     "overlaps from an earlier step); ringplug's omega_c is this",
}
"""How each quantity with more than one accepted definition is defined, by key."""


def _c(a: NDArray[np.float64]) -> Any:
    return a.ctypes.data_as(_dp)


_positive = checks.positive


# --------------------------------------------------------------------------- state


@dataclass(frozen=True)
class ParticleState:
    """The particles of a patch at one time, as contiguous float64 arrays.

    Parameters
    ----------
    x, y, z : ndarray, shape (N,)
        Positions relative to the guiding centre (m).
    vx, vy, vz : ndarray, shape (N,)
        Velocities in the rotating frame (m/s); vy includes the shear flow Psi x.
    m : ndarray, shape (N,)
        Masses (kg), > 0.
    r : ndarray, shape (N,)
        Radii (m), > 0.
    t : float
        Time (s) since the images of the box were aligned (REBOUND's ``sim.t``);
        sets the slip Psi Lx t of the x images.
    """

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    z: NDArray[np.float64]
    vx: NDArray[np.float64]
    vy: NDArray[np.float64]
    vz: NDArray[np.float64]
    m: NDArray[np.float64]
    r: NDArray[np.float64]
    t: float = 0.0

    def __post_init__(self) -> None:
        n = None
        for name in ("x", "y", "z", "vx", "vy", "vz", "m", "r"):
            a = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            if a.ndim != 1:
                raise ValueError(f"ParticleState.{name} must be 1-D, got shape {a.shape}")
            if n is None:
                n = a.size
            elif a.size != n:
                raise ValueError(f"ParticleState.{name} has {a.size} entries, x has {n}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"ParticleState.{name} has non-finite values")
            object.__setattr__(self, name, a)
        if n == 0:
            raise ValueError("ParticleState needs at least one particle")
        if not (np.all(self.m > 0) and np.all(self.r > 0)):
            raise ValueError("ParticleState masses m (kg) and radii r (m) must all be > 0")
        t = float(self.t)
        if not math.isfinite(t):
            raise ValueError(f"ParticleState.t must be finite (s), got {t}")
        object.__setattr__(self, "t", t)

    @property
    def n(self) -> int:
        """Number of particles N."""
        return int(self.x.size)

    @property
    def M(self) -> float:
        """Total mass (kg)."""
        return float(self.m.sum())

    @property
    def rp(self) -> float:
        """Particle radius rp (m) that normalises t_v, w_r, the RVE and the cut-offs.

        Identical particles: their radius (the mean).  Mixed sizes: the effective
        radius sum r^3 / sum r^2 (`ringplug.particles.effective_radius`; docs/particles.md).
        """
        from .particles import effective_radius

        return effective_radius(self.r)


def particle_state(sim: rebound.Simulation) -> ParticleState:
    """Copy the particles of ``sim`` (all ``sim.N``) and ``sim.t`` into a `ParticleState`.

    Uses ``sim.serialize_particle_data`` (one C copy, C-contiguous buffers).
    """
    checks.instance("sim", sim, rebound.Simulation, "a rebound.Simulation")
    n = sim.N
    xyz = np.empty((n, 3), dtype=np.float64)
    v = np.empty((n, 3), dtype=np.float64)
    m = np.empty(n, dtype=np.float64)
    r = np.empty(n, dtype=np.float64)
    sim.serialize_particle_data(xyz=xyz, vxvyvz=v, m=m, r=r)
    p, q = xyz.T, v.T
    return ParticleState(p[0], p[1], p[2], q[0], q[1], q[2], m, r, t=sim.t)


@dataclass(frozen=True)
class Box:
    """The shear-periodic box, centred on the guiding centre.

    Parameters
    ----------
    Lx, Ly : float
        Radial and azimuthal sides (m), > 0.
    Lz : float
        Vertical side (m), > 0, may be ``math.inf``; REBOUND wraps z at +-Lz/2.
    """

    Lx: float
    Ly: float
    Lz: float = math.inf

    def __post_init__(self) -> None:
        for name in ("Lx", "Ly"):
            object.__setattr__(self, name, _positive(f"Box.{name}", getattr(self, name), "m"))
        Lz = float(self.Lz)
        if not Lz > 0.0:
            raise ValueError(f"Box.Lz must be > 0 m (or inf), got {Lz}")
        object.__setattr__(self, "Lz", Lz)

    @classmethod
    def from_sim(cls, sim: rebound.Simulation) -> Box:
        """The box of ``sim``: ``root_size`` times ``N_root_x``, ``N_root_y``, ``N_root_z``."""
        s = sim.root_size
        return cls(s * sim.N_root_x, s * sim.N_root_y, s * sim.N_root_z)

    def slip(self, Psi: float, t: float) -> float:
        """y offset (m) of the +Lx image at time t (s): Psi Lx t wrapped into [-Ly/2, Ly/2)."""
        s = math.fmod(Psi * self.Lx * t, self.Ly)
        if s >= 0.5 * self.Ly:
            s -= self.Ly
        elif s < -0.5 * self.Ly:
            s += self.Ly
        return s


def _slab(mean_square: float) -> float:
    """sqrt(12 <q²>) (m) from <q²> (m²): the side of the uniform slab with that <q²>."""
    return math.sqrt(12.0 * mean_square)


def _slab_side(q: NDArray[np.float64]) -> float:
    """sqrt(12 <q²>) (m) of the coordinates q (m), about q = 0.

    With q = z the ring's thickness t_v rp (the paper's eq. C.4, heights from z = 0),
    with q = x its radial width w_r rp (eq. C.5).  NaN for no particles.
    """
    return _slab(np.mean(q**2))


def _width(ring_width: str | float, state: ParticleState, box: Box) -> float:
    """Radial extent W (m) of the ring, see the module docstring."""
    if isinstance(ring_width, str):
        if ring_width == "box":
            return box.Lx
        if ring_width == "w_r":
            return _slab_side(state.x)
        raise ValueError(f"ring_width must be 'box', 'w_r' or a width in m, got {ring_width!r}")
    return _positive("ring_width", ring_width, "m")


def _check_inputs(state: ParticleState, box: Box, freqs: Frequencies) -> None:
    checks.instance("state", state, ParticleState, "a ParticleState")
    checks.instance("box", box, Box, "a ringplug.diagnostics.Box")
    checks.instance("freqs", freqs, Frequencies, "a ringplug.Frequencies")


def _check_radius(name: str, radius: float, box: Box) -> None:
    if not (box.Lx >= 2 * radius and box.Ly >= 2 * radius):
        raise ValueError(
            f"{name} = {2 * radius:g} m (diameter) does not fit the box "
            f"{box.Lx:g} x {box.Ly:g} m: each side must be at least the diameter"
        )


# ------------------------------------------------------------------ snapshot parts


def local_dispersion(state: ParticleState, box: Box, Psi: float, *,
                     rve_diameter: float | None = None) -> tuple[NDArray[np.float64],
                                                                 NDArray[np.intc]]:
    r"""Per-particle local velocity dispersion over its RVE (paper eq. C.1, inner part).

    For each particle k, over the n_k particles i whose centres lie in the sphere of
    diameter ``rve_diameter`` centred on k (k included; neighbours taken from the
    nearest shear-periodic image),

    .. math:: c_{j,k} = \sqrt{\langle (v^{(i)}_j - \langle v_j\rangle_k)^2\rangle_k},

    with :math:`\langle\cdot\rangle_k` the plain mean over the sphere and the effective
    velocities v_1 = x', v_2 = y' - Psi x, v_3 = z'.

    Parameters
    ----------
    state : ParticleState
    box : Box
    Psi : float
        Shear rate (1/s).
    rve_diameter : float, optional
        Diameter of the RVE (m); default 20 rp.  Must not exceed Lx or Ly.

    Returns
    -------
    c : ndarray, shape (N, 3)
        c_x, c_y, c_z of each particle's RVE (m/s).
    n_rve : ndarray of int, shape (N,)
        Number of particles in each RVE.

    Notes
    -----
    The mean inside the sum is the RVE's own mean and the variance is divided by
    n_k, as in the paper; with few particles per RVE (tau = 0.05 gives ~5) this
    underestimates the dispersion of the velocity distribution (for Gaussian
    velocities by the factor sqrt(2/n) Gamma(n/2)/Gamma((n-1)/2), 0.84 at n = 5).
    """
    D = rve_diameter if rve_diameter is not None else RVE_DIAMETER_RP * state.rp
    D = _positive("rve_diameter", D, "m")
    _check_radius("rve_diameter", 0.5 * D, box)
    n = state.n
    v2 = np.ascontiguousarray(state.vy - Psi * state.x)
    c = np.empty((n, 3), dtype=np.float64)
    count = np.empty(n, dtype=np.intc)
    err = lib.rp_diag_rve_dispersion(
        n, _c(state.x), _c(state.y), _c(state.z), _c(state.vx), _c(v2), _c(state.vz),
        box.Lx, box.Ly, box.slip(Psi, state.t), 0.5 * D, _c(c), count.ctypes.data_as(_ip),
    )
    if err:
        raise RuntimeError(f"rp_diag_rve_dispersion failed: {_C_ERRORS.get(err, err)}")
    return c, count


def _box_moments(state: ParticleState, Psi: float) -> NDArray[np.float64]:
    out = np.empty(9, dtype=np.float64)
    v2 = np.ascontiguousarray(state.vy - Psi * state.x)
    err = lib.rp_diag_box_moments(state.n, _c(state.vx), _c(v2), _c(state.vz), _c(state.z),
                                  _c(out))
    if err:
        raise RuntimeError(f"rp_diag_box_moments failed: {_C_ERRORS.get(err, err)}")
    return out


def box_dispersion(state: ParticleState, Psi: float) -> tuple[NDArray[np.float64],
                                                              NDArray[np.float64]]:
    r"""Box-RMS velocity dispersion about the mean shear flow (hard-sphere codes' definition).

    .. math:: c_{j,box} = \sqrt{\frac{1}{N}\sum_{i=1}^N (v^{(i)}_j - \bar v_j)^2},
              \qquad \bar v_j = \frac{1}{N}\sum_i v^{(i)}_j,

    over all N particles of the box, with the effective velocities v_1 = x',
    v_2 = y' - Psi x, v_3 = z' of eq. C.1.  This is what REBOUND's shearing-sheet
    examples and Salo's codes report; the paper's `local_dispersion` averages
    dispersions about the mean of each 20-rp RVE instead, which is smaller when an
    RVE holds few particles (0.82x c_x at tau = 0.05).  Plain means (equal weight
    per particle, as eq. C.1); 1/N, not 1/(N - 1).

    Parameters
    ----------
    state : ParticleState
    Psi : float
        Shear rate (1/s).

    Returns
    -------
    c : ndarray, shape (3,)
        c_x, c_y, c_z (m/s).
    mean : ndarray, shape (3,)
        The box means of x', y' - Psi x, z' (m/s) the dispersions are taken about.
    """
    checks.instance("state", state, ParticleState, "a ParticleState")
    o = _box_moments(state, float(Psi))
    return np.sqrt(o[3:6]), o[0:3].copy()


def vertical_thickness(state: ParticleState) -> tuple[float, float]:
    r"""Effective vertical thickness in particle radii, about z = 0 and about the mean z.

    The paper's eq. C.4, t_v = sqrt(12 <z^2>)/rp, measures heights from the plane
    z = 0 (the ring's mid-plane when the centre of mass does not oscillate
    vertically); codes that measure the thickness of the particle distribution use
    its mean height, t_v' = sqrt(12 <(z - <z>)^2>)/rp.  They differ by the
    centre of mass's vertical excursion: t_v^2 = t_v'^2 + 12 <z>^2/rp^2.
    Plain means over the N particles; rp the mean radius.

    Returns
    -------
    t_v, t_v_centred : float
        Both in rp.
    """
    checks.instance("state", state, ParticleState, "a ParticleState")
    o = _box_moments(state, 0.0)
    rp = state.rp
    return _slab(o[7]) / rp, _slab(o[8]) / rp


def streaming_pressure(previous: ParticleState, state: ParticleState, box: Box, *,
                       ring_width: str | float = "box") -> dict[str, float]:
    r"""Streaming pressures on the z = 0 and x = 0 planes between two states (eq. C.6).

    .. math::
        p_{z,str} = \frac{1}{A_z\,\delta t}\sum_{z_i(t) z_i(t+\delta t) < 0} \delta q^i_z,
        \qquad \delta q^i_z = m_i\,|\bar v_{z,i}|,

    over the particles that crossed the plane between ``previous`` (time t) and
    ``state`` (t + dt).  A particle crossing upwards brings +m|v_z| into the upper
    half, one crossing downwards takes m v_z < 0 out of it: both add m|v_z|.  As the
    paper, forces are taken constant over dt, so v̄_z is the mean of the two
    velocities.  A_z = W Ly (W from ``ring_width``; the paper's A_z = w_r y_TS
    read with w_r in metres, w_r rp); p_x,str likewise with
    A_x = t_v rp Ly (t_v of ``state``).  Sign changes of z (x) through REBOUND's
    periodic faces (a jump of more than half the box) are not crossings.

    The expectation is the kinetic pressure rho(0) c_z^2 = m n_s(0) c_z^2 at the
    plane.  (The scaling model of the paper's Sec. 5.1 writes 2 m n_s c_z^2: its
    integral of m v_z^2 f over v_z > 0 is m n_s c_z^2/2, not m n_s c_z^2; the factor
    does not affect the scaling t_v ~ c_z/nu.)  The rule
    misses a particle that crosses twice within dt: keep dt << 1/nu (1/kappa for
    p_x).  With dt a few steps there are few crossings per call: average over time.

    Parameters
    ----------
    previous, state : ParticleState
        The same particles in the same order (REBOUND keeps the order unless
        particles are removed) at two times, ``state.t > previous.t``.
    box : Box
    ring_width : {"box", "w_r"} or float
        Radial extent for A_z (see module docstring).

    Returns
    -------
    dict
        ``p_z_str``, ``p_x_str`` (Pa), ``n_cross_z``, ``n_cross_x`` (crossings counted).
    """
    if not (isinstance(previous, ParticleState) and isinstance(state, ParticleState)):
        raise TypeError("previous and state must be ParticleState")
    if previous.n != state.n:
        raise ValueError(f"previous has {previous.n} particles, state has {state.n}")
    dt = state.t - previous.t
    if not dt > 0.0:
        raise ValueError(f"state.t - previous.t must be > 0 s, got {dt}")
    m = state.m
    out: dict[str, float] = {}
    W = _width(ring_width, state, box)
    t_v_m = _slab_side(state.z)
    for axis, pos0, pos1, v0, v1, L, area in (
        ("z", previous.z, state.z, previous.vz, state.vz, box.Lz, W * box.Ly),
        ("x", previous.x, state.x, previous.vx, state.vx, box.Lx, t_v_m * box.Ly),
    ):
        crossed = (np.signbit(pos0) != np.signbit(pos1)) & (np.abs(pos1 - pos0) < 0.5 * L)
        dq = np.sum(m[crossed] * np.abs(0.5 * (v0[crossed] + v1[crossed])))
        out[f"p_{axis}_str"] = float(dq / (dt * area)) if area > 0 else math.nan
        out[f"n_cross_{axis}"] = float(np.count_nonzero(crossed))
    return out


@dataclass(frozen=True)
class ContactSums:
    """Contact-force sums over the sampled force evaluations since the last read.

    What ``Contacts.read_accumulators()`` returns and `collisional` needs.  One
    evaluation per step is sampled (the first of each step; see
    `ringplug.contact.Contacts`); every sum is over the sampled evaluations, each
    pair once per evaluation, with the relative position through the image the
    force used.  Divide by ``samples`` for time averages.

    Attributes
    ----------
    samples : int
        Number of sampled evaluations summed (>= 0; `collisional` needs > 0).
    Fz_cross : float
        Sum over overlapping pairs whose centres lie on opposite sides of the
        z = 0 plane of the z-component of the contact force on the upper particle
        (N), positive when they push apart.  ``Fz_cross / samples / A_z`` is the
        collisional pressure on z = 0 of the paper's eq. (C.6) (A_z the plane's
        area, m²).
    Fx_cross : float
        The same for the x = 0 plane: x-force on the particle at x > 0 from its
        partner at x < 0 (N).  Pairs touching across an x face of the periodic box
        are not across x = 0.
    virial : numpy.ndarray, shape (3, 3)
        Sum over overlapping pairs of (r_i − r_j)_a (F on i)_b (N m), with r_j
        the partner's nearest image (symmetric: the forces are central).  The
        collisional part of the pressure tensor is ``virial / samples / V`` (Pa for a
        volume V in m³; positive for repulsive contacts, the stress is its negative);
        vertically integrated over the box area A = Lx Ly it is
        ``virial / samples / A`` (N/m), and the collisional (local) kinematic
        viscosity of a sheet of surface density Σ (kg/m²) and shear rate Ψ is
        ``ν_c = -virial[0, 1] / (samples · A · Σ · Ψ)`` (m²/s; Wisdom & Tremaine's
        ``2 P_xy / (3 Ω Σ)`` for Ψ = −3Ω/2).

    Raises
    ------
    ValueError
        ``samples`` not an integer >= 0, a force sum not finite, ``virial`` not a
        finite 3x3 array.
    """

    samples: int
    Fz_cross: float
    Fx_cross: float
    virial: NDArray[np.float64]

    def __post_init__(self) -> None:
        n = self.samples
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"samples must be an int >= 0, got {n!r}")
        for name in ("Fz_cross", "Fx_cross"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite (N), got {v}")
            object.__setattr__(self, name, v)
        W = np.array(self.virial, dtype=np.float64)
        if W.shape != (3, 3) or not np.all(np.isfinite(W)):
            raise ValueError(f"virial must be a finite 3x3 array (N m), got shape {W.shape}")
        object.__setattr__(self, "samples", int(n))
        object.__setattr__(self, "virial", W)

    @classmethod
    def of(cls, sums: ContactSums | Mapping[str, Any]) -> ContactSums:
        """``sums`` itself, or the sums of a mapping with the four keys above."""
        if isinstance(sums, cls):
            return sums
        if isinstance(sums, Mapping):
            missing = [k for k in ("samples", "Fz_cross", "Fx_cross", "virial")
                       if k not in sums]
            if missing:
                raise ValueError(f"contact sums lack {', '.join(missing)}")
            return cls(sums["samples"], sums["Fz_cross"], sums["Fx_cross"], sums["virial"])
        raise TypeError(f"contact sums must be a ContactSums or a mapping, got "
                        f"{type(sums).__name__}")


def collisional(acc: ContactSums | Mapping[str, Any], state: ParticleState,
                box: Box, freqs: Frequencies, *,
                ring_width: str | float = "box") -> dict[str, float]:
    r"""Collisional pressures and viscosity from the contact force's sums (eq. C.6).

    .. math::
        p_{z,coll} = \frac{\overline{\sum_{z_i z_j<0} F^{ij}_{z}}}{A_z},\quad
        \Pi^{coll}_{ab} = \frac{\overline{\sum_{pairs} (r_i-r_j)_a F_{ij,b}}}{A},\quad
        \nu_{coll} = \frac{\Pi^{coll}_{xy}}{\sigma(-\Psi)}
                   = \frac{\overline{\sum (x_i-x_j) F_{ij,y}}}{M(-\Psi)},

    the bar being the mean over the accumulated force evaluations.  A = A_z = W Ly,
    A_x = t_v rp Ly (module docstring).

    Parameters
    ----------
    acc : ContactSums or mapping
        Sums since the last read (see `ContactSums`), for instance
        ``Contacts.read_accumulators()``; ``samples`` must be > 0.
    state : ParticleState
        The particles (for M, t_v, w_r) at the end of the accumulation.
    box : Box
    freqs : Frequencies
        For Psi (1/s).
    ring_width : {"box", "w_r"} or float

    Returns
    -------
    dict
        ``p_z_coll``, ``p_x_coll`` (Pa); ``nu_coll`` (m^2/s, NaN if Psi = 0);
        ``Pi_coll_xx``, ``Pi_coll_yy``, ``Pi_coll_zz``, ``Pi_coll_xy`` (N/m).
    """
    _check_inputs(state, box, freqs)
    a = ContactSums.of(acc)
    n = a.samples
    if n == 0:
        raise ValueError("collisional needs contact sums over samples > 0 evaluations, got 0")
    W = _width(ring_width, state, box)
    t_v_m = _slab_side(state.z)
    A = W * box.Ly
    Psi = freqs.Psi
    V = a.virial / n
    return {
        "p_z_coll": a.Fz_cross / n / A,
        "p_x_coll": a.Fx_cross / n / (t_v_m * box.Ly) if t_v_m > 0 else math.nan,
        "nu_coll": float(V[0, 1] / (state.M * -Psi)) if Psi != 0 else math.nan,
        "Pi_coll_xx": float(V[0, 0] / A),
        "Pi_coll_yy": float(V[1, 1] / A),
        "Pi_coll_zz": float(V[2, 2] / A),
        "Pi_coll_xy": float(V[0, 1] / A),
    }


def gravitational_stress(state: ParticleState, box: Box, freqs: Frequencies, *,
                         G: float = G_CODATA, cutoff: float | None = None,
                         ring_width: str | float = "box") -> dict[str, float]:
    r"""Gravitational stress, viscosity and pressures of point masses within a cut-off.

    Beyond the paper.  Over the pairs closer than ``cutoff`` (nearest shear-periodic
    image), with F_ij = -G m_i m_j (r_i - r_j)/|r_i - r_j|^3 the force on i by j,

    .. math::
        \Pi^{grav}_{ab} = \frac{1}{A}\sum_{pairs}(r_i - r_j)_a F_{ij,b},\qquad
        \nu_{grav} = \frac{\sum (x_i - x_j) F_{ij,y}}{M(-\Psi)},

    and p_z,grav, p_x,grav as the collisional parts of eq. C.6 with gravity in place
    of the contact force (negative: the halves attract).  This is the stress of the
    paper's cut-off gravity (Appendix A); tree gravity without a cut-off adds the
    (small, for a cut-off of tens of rp) stress of farther pairs.

    Parameters
    ----------
    state : ParticleState
    box : Box
    freqs : Frequencies
    G : float
        Gravitational constant (m^3 kg^-1 s^-2), CODATA 2018 by default.
    cutoff : float, optional
        Cut-off radius (m); default 50 rp.  2 cutoff must not exceed Lx or Ly.
    ring_width : {"box", "w_r"} or float

    Returns
    -------
    dict
        ``nu_grav`` (m^2/s), ``p_z_grav``, ``p_x_grav`` (Pa),
        ``Pi_grav_xx``, ``Pi_grav_yy``, ``Pi_grav_zz``, ``Pi_grav_xy`` (N/m).
    """
    _check_inputs(state, box, freqs)
    R = cutoff if cutoff is not None else CUTOFF_RP * state.rp
    R = _positive("cutoff", R, "m")
    G = _positive("G", G, "m^3 kg^-1 s^-2")
    check_cutoff(R, (box.Lx, box.Ly))
    Psi = freqs.Psi
    V = np.zeros(9)
    fz = ctypes.c_double()
    fx = ctypes.c_double()
    err = lib.rp_diag_gravity_stress(
        state.n, _c(state.x), _c(state.y), _c(state.z), _c(state.m),
        box.Lx, box.Ly, box.slip(Psi, state.t), R, G, _c(V), ctypes.byref(fz), ctypes.byref(fx),
    )
    if err:
        raise RuntimeError(f"rp_diag_gravity_stress failed: {_C_ERRORS.get(err, err)}")
    V = V.reshape(3, 3)
    A = _width(ring_width, state, box) * box.Ly
    t_v_m = _slab_side(state.z)
    return {
        "nu_grav": float(V[0, 1] / (state.M * -Psi)) if Psi != 0 else math.nan,
        "p_z_grav": fz.value / A,
        "p_x_grav": fx.value / (t_v_m * box.Ly) if t_v_m > 0 else math.nan,
        "Pi_grav_xx": float(V[0, 0] / A),
        "Pi_grav_yy": float(V[1, 1] / A),
        "Pi_grav_zz": float(V[2, 2] / A),
        "Pi_grav_xy": float(V[0, 1] / A),
    }


SNAPSHOT_KEYS = (
    "t", "N", "M", "rp", "c_x", "c_y", "c_z", "T_g", "n_rve", "tau", "sigma", "t_v", "w_r",
    "n_s", "Q", "u", "w", "nu_trans", "Pi_str_xy", "p_z_str", "p_x_str",
    "p_z_coll", "p_x_coll", "nu_coll", "p_z", "p_x", "nu_grav", "p_z_grav", "p_x_grav",
    "c_x_box", "c_y_box", "c_z_box", "T_g_box", "Q_box", "t_v_centred",
    "c_x_box_mw", "c_y_box_mw", "c_z_box_mw", "T_g_box_mw", "r_mean",
)
"""The keys of every `snapshot` result, in a fixed order (NaN where not computed)."""


def snapshot(state: ParticleState, box: Box, freqs: Frequencies, *, G: float = G_CODATA,
             rve_diameter: float | None = None, ring_width: str | float = "box",
             previous: ParticleState | None = None,
             contacts: ContactSums | Mapping[str, Any] | None = None,
             self_gravity: bool = False,
             gravity_cutoff: float | None = None,
             streaming: Any | None = None) -> dict[str, float]:
    r"""The ring's state at one time: every diagnostic of Appendix C that one state gives.

    Parameters
    ----------
    state : ParticleState
        The particles at time ``state.t`` (s).
    box : Box
    freqs : Frequencies
        Omega, kappa (rad/s) and the shear rate Psi.
    G : float
        Gravitational constant (m^3 kg^-1 s^-2), for Q and the gravitational stress.
    rve_diameter : float, optional
        RVE diameter (m) for c_x, c_y, c_z; default 20 rp (the paper).
    ring_width : {"box", "w_r"} or float
        Radial extent W of the ring for the areas (module docstring): ``"box"`` for T1,
        ``"w_r"`` for T2.
    previous : ParticleState, optional
        The same particles a short time earlier: gives the streaming pressures
        (`streaming_pressure`); NaN without it.
    contacts : ContactSums or mapping, optional
        The contact force's sums since ``previous`` (or the last read), e.g.
        ``Contacts.read_accumulators()``: gives the
        collisional parts (`collisional`) and the totals p_z, p_x; NaN without them.
    self_gravity : bool
        Also compute the gravitational stress (`gravitational_stress`) within
        ``gravity_cutoff`` (m, default 50 rp); NaN otherwise.
    streaming : StreamingSums, optional
        The streaming flux summed at every step since the last read
        (``Streaming.read_accumulators()``, `ringplug.streaming`): gives ``p_z_str``,
        ``p_x_str`` (its time averages, in place of ``previous``'s two-state estimate)
        and the keys ``n_cross_z``, ``n_cross_x`` (crossings it counted).

    Returns
    -------
    dict[str, float]
        The keys `SNAPSHOT_KEYS` (and ``n_cross_z``, ``n_cross_x`` with ``streaming``):

        ``t`` (s), ``N``, ``M`` (kg), ``rp`` (m, mean radius);
        ``c_x``, ``c_y``, ``c_z`` (m/s): eq. C.1, the mean over particles of the
        RVE dispersions of `local_dispersion`; ``n_rve``: mean particles per RVE;
        ``T_g`` (m^2/s^2): (c_x^2 + c_y^2 + c_z^2)/3, eq. C.2;
        ``tau``: sum(pi r^2)/(W Ly), eq. C.3 (N pi rp^2/(x_TS y_TS) for ``"box"``);
        ``sigma`` (kg/m^2): M/(W Ly);
        ``t_v``: sqrt(12 <z^2>)/rp, eq. C.4 (in rp; the side of a uniform slab);
        ``w_r``: sqrt(12 <x^2>)/rp, eq. C.5 (in rp);
        ``n_s`` (1/m^3): N/(W Ly t_v rp), particles per volume of the ring;
        ``Q``: c_x kappa/(3.36 G sigma), eq. C.8;
        ``c_x_box``, ``c_y_box``, ``c_z_box`` (m/s), ``T_g_box`` (m^2/s^2),
        ``Q_box``: the same with the box-RMS dispersions of `box_dispersion` (the
        definition of hard-sphere codes); ``t_v_centred`` (rp): the thickness about
        the mean height (`vertical_thickness`); ``c_x_box_mw`` ... ``T_g_box_mw``:
        the box dispersions mass-weighted (about the mass-weighted means u, w; equal
        to the number-weighted ones for identical particles, to round-off);
        ``r_mean`` (m): the plain mean radius;
        ``u``, ``w`` (m/s): sum m x'/M and sum m (y' - Psi x)/M (Sec. 2.3.2);
        ``Pi_str_xy`` (N/m): sum m (x' - u)(y' - Psi x - w)/(W Ly), the streaming
        (kinetic) xy stress; ``nu_trans`` (m^2/s): Pi_str_xy/(sigma (-Psi)), the
        translational viscosity (Wisdom & Tremaine 1988), NaN if Psi = 0;
        ``p_z_str``, ``p_x_str`` (Pa): eq. C.6 streaming parts (needs ``previous``);
        ``p_z_coll``, ``p_x_coll`` (Pa), ``nu_coll`` (m^2/s): collisional parts
        (needs ``contacts``); ``p_z``, ``p_x`` (Pa): their sums, eq. C.6;
        ``nu_grav`` (m^2/s), ``p_z_grav``, ``p_x_grav`` (Pa): gravitational stress
        (needs ``self_gravity``), not included in p_z, p_x (the paper's pressures
        are collisional plus streaming).
    """
    _check_inputs(state, box, freqs)
    Psi, kappa = freqs.Psi, freqs.kappa
    G = _positive("G", G, "m^3 kg^-1 s^-2")
    rp = state.rp
    m, M = state.m, state.M
    c, count = local_dispersion(state, box, Psi, rve_diameter=rve_diameter)
    c_x, c_y, c_z = (float(v) for v in c.mean(axis=0))
    cb = _box_moments(state, Psi)
    cbx, cby, cbz = (math.sqrt(v) for v in cb[3:6])
    W = _width(ring_width, state, box)
    A = W * box.Ly
    sigma = M / A
    t_v_m = _slab_side(state.z)
    u = float(np.sum(m * state.vx) / M)
    vy_rel = state.vy - Psi * state.x
    w = float(np.sum(m * vy_rel) / M)
    Pi_xy = float(np.sum(m * (state.vx - u) * (vy_rel - w)) / A)
    wz = float(np.sum(m * state.vz) / M)
    mw = [math.sqrt(float(np.sum(m * dv**2)) / M)
          for dv in (state.vx - u, vy_rel - w, state.vz - wz)]
    out = dict.fromkeys(SNAPSHOT_KEYS, math.nan)
    out.update({
        "t": state.t,
        "N": float(state.n),
        "M": M,
        "rp": rp,
        "c_x": c_x,
        "c_y": c_y,
        "c_z": c_z,
        "T_g": (c_x**2 + c_y**2 + c_z**2) / 3.0,
        "n_rve": float(count.mean()),
        "tau": float(np.sum(math.pi * state.r**2) / A),
        "sigma": sigma,
        "t_v": t_v_m / rp,
        "w_r": _slab_side(state.x) / rp,
        "n_s": state.n / (A * t_v_m) if t_v_m > 0 else math.inf,
        "Q": c_x * kappa / (TOOMRE_CONSTANT * G * sigma),
        "u": u,
        "w": w,
        "Pi_str_xy": Pi_xy,
        "nu_trans": Pi_xy / (sigma * -Psi) if Psi != 0 else math.nan,
        "c_x_box": cbx,
        "c_y_box": cby,
        "c_z_box": cbz,
        "T_g_box": (cbx**2 + cby**2 + cbz**2) / 3.0,
        "Q_box": cbx * kappa / (TOOMRE_CONSTANT * G * sigma),
        "t_v_centred": _slab(cb[8]) / rp,
        "c_x_box_mw": mw[0],
        "c_y_box_mw": mw[1],
        "c_z_box_mw": mw[2],
        "T_g_box_mw": (mw[0]**2 + mw[1]**2 + mw[2]**2) / 3.0,
        "r_mean": float(state.r.mean()),
    })
    if previous is not None:
        dt = state.t - previous.t
        nu_max = max(kappa, math.sqrt(abs(freqs.nu2)))
        if dt * nu_max > 0.3:
            warnings.warn(
                f"streaming pressure over dt = {dt:g} s = {dt * nu_max:.2f}/max(kappa, |nu|): "
                "particles crossing twice are missed; sample the previous state closer "
                "(dt << 1/nu)", stacklevel=2)
        sp = streaming_pressure(previous, state, box, ring_width=ring_width)
        out["p_z_str"], out["p_x_str"] = sp["p_z_str"], sp["p_x_str"]
    if streaming is not None:
        out.update(streaming.pressures(state, box, ring_width=ring_width))
    if contacts is not None:
        col = collisional(contacts, state, box, freqs, ring_width=ring_width)
        for k in ("p_z_coll", "p_x_coll", "nu_coll"):
            out[k] = col[k]
        out["p_z"] = out["p_z_coll"] + out["p_z_str"]
        out["p_x"] = out["p_x_coll"] + out["p_x_str"]
    if self_gravity:
        gs = gravitational_stress(state, box, freqs, G=G, cutoff=gravity_cutoff,
                                  ring_width=ring_width)
        for k in ("nu_grav", "p_z_grav", "p_x_grav"):
            out[k] = gs[k]
    return out


def impact_frequency(impacts_delta: int, n_particles: int, dt_elapsed: float, *,
                     count: str = "once") -> float:
    """Impact frequency (1/s): impacts per particle per second (Appendix C, item 6).

    ``count="once"``: omega_c = impacts_delta / (n_particles dt_elapsed), the paper's
    "total number of impacts in the TS per second per particle", each impact
    counted once.  ``count="both"``: each impact counted for both partners,
    2 omega_c, the rate at which one given particle is hit (what many codes call
    the collision frequency).

    Counting rule (the contact force's): a pair counts once, when it starts to
    overlap (optionally only if it then approaches faster than a minimum speed, to
    ignore chattering soft contacts that break and re-form at tiny speeds).
    Hard-sphere codes count differently: REBOUND's ``collisions_log_n`` counts every
    resolved approaching overlap, re-detecting persistent contacts every step,
    which in self-gravitating runs changes the count by more than an order of
    magnitude: compare only counts made with the same rule and speed threshold
    (``ringplug.crosscheck`` does; docs/physics.md, docs/diagnostics.md).

    Parameters
    ----------
    impacts_delta : int
        New contacts counted during the interval (>= 0).
    n_particles : int
        Number of particles N (> 0).
    dt_elapsed : float
        Length of the interval (s), > 0.
    count : {"once", "both"}
        Each impact counted once (the paper) or for both partners (2x).
    """
    if count not in ("once", "both"):
        raise ValueError(f"count must be 'once' or 'both', got {count!r}")
    if isinstance(impacts_delta, bool) or not isinstance(impacts_delta, (int, np.integer)) \
            or impacts_delta < 0:
        raise ValueError(f"impacts_delta must be an int >= 0, got {impacts_delta!r}")
    if isinstance(n_particles, bool) or not isinstance(n_particles, (int, np.integer)) \
            or n_particles <= 0:
        raise ValueError(f"n_particles must be an int > 0, got {n_particles!r}")
    dt = _positive("dt_elapsed", dt_elapsed, "s")
    per = 2.0 if count == "both" else 1.0
    return per * int(impacts_delta) / (int(n_particles) * dt)


# ---------------------------------------------------------------- time series


@dataclass(frozen=True)
class BlockAverage:
    """Mean of a time series with its blocking error; unpacks as ``mean, error``.

    Attributes
    ----------
    mean : float
        Mean of the whole series.
    error : float
        Standard error of the mean (same unit as the series).
    n_blocks : int
        Number of blocks at the chosen blocking level: blocks long enough to be
        nearly independent.
    block_size : int
        Samples per block at that level.
    n_eff : float
        Effective number of independent samples, var(series)/error^2.
    g : float
        Statistical inefficiency (error / naive error)^2 = 1 + 2 (integrated
        autocorrelation time in samples); N/g = n_eff.
    converged : bool
        Whether a blocking level met the optimal-block criterion; if not the
        series is too short for its correlation time and ``error`` is a lower bound.
    """

    mean: float
    error: float
    n_blocks: int
    block_size: int
    n_eff: float
    g: float
    converged: bool

    def __iter__(self) -> Iterator[float]:
        return iter((self.mean, self.error))


def block_average(series: ArrayLike) -> BlockAverage:
    r"""Mean and honest standard error of a correlated, stationary series.

    Flyvbjerg & Petersen (1989) blocking: the series is repeatedly halved by
    averaging neighbouring pairs; at level l (blocks of B = 2^l samples, n_l of them)
    the naive error of the block means, sqrt(var_l/n_l), rises with B until the
    blocks are longer than the correlation time and then stays on a plateau.  The
    level used is the smallest B with B^3 > 2 N g_B^2, g_B = (err_B/err_1)^2 (the
    criterion of Wolff 2004 as used by Lee, Needs & Drummond 2011 and pyblock),
    which puts B well past the correlation time while keeping many blocks.  An odd
    sample left over at a level is dropped at that level only; the mean is always
    that of the whole series.

    Parameters
    ----------
    series : array_like, shape (N,)
        Samples at a fixed cadence, N >= 4, finite.

    Returns
    -------
    BlockAverage
        ``mean, error = block_average(x)`` works; the other fields say how reliable.
    """
    x = np.asarray(series, dtype=np.float64).ravel()
    n = x.size
    if n < 4:
        raise ValueError(f"block_average needs at least 4 samples, got {n}")
    if not np.all(np.isfinite(x)):
        raise ValueError("block_average: the series has non-finite values")
    mean = float(x.mean())
    var = float(x.var(ddof=1))
    if var == 0.0:
        return BlockAverage(mean, 0.0, n, 1, math.inf, 1.0, True)
    errs, sizes, counts = [], [], []
    data, B = x, 1
    while data.size >= 4:  # fewer than 4 blocks give no usable variance
        errs.append(math.sqrt(data.var(ddof=1) / data.size))
        sizes.append(B)
        counts.append(data.size)
        k = data.size // 2
        data = 0.5 * (data[0:2 * k:2] + data[1:2 * k:2])
        B *= 2
    chosen = None
    for i, (e, b) in enumerate(zip(errs, sizes, strict=True)):
        if b**3 > 2.0 * n * (e / errs[0]) ** 4:
            chosen = i
            break
    converged = chosen is not None
    if chosen is None:
        chosen = int(np.argmax(errs))
    e = errs[chosen]
    g = (e / errs[0]) ** 2
    n_eff = var / e**2 if e > 0 else math.inf  # e = 0: the blocked series is constant
    return BlockAverage(mean, e, counts[chosen], sizes[chosen], n_eff, g, converged)


def linear_trend(t: ArrayLike, series: ArrayLike) -> tuple[float, float]:
    """Least-squares slope of ``series`` against ``t`` and its standard error.

    The ordinary least-squares error assumes independent residuals; it is scaled by
    sqrt(g), g the statistical inefficiency of the residuals (`block_average`), so
    that correlated noise does not pass for a significant trend.

    Returns
    -------
    slope, error : float
        In units of the series per unit of t.
    """
    tt = np.asarray(t, dtype=np.float64).ravel()
    y = np.asarray(series, dtype=np.float64).ravel()
    if tt.size != y.size:
        raise ValueError(f"t has {tt.size} samples, series has {y.size}")
    if y.size < 4:
        raise ValueError(f"linear_trend needs at least 4 samples, got {y.size}")
    tc = tt - tt.mean()
    stt = float(np.sum(tc * tc))
    if not stt > 0:
        raise ValueError("linear_trend: t must not be constant")
    b = float(np.sum(tc * (y - y.mean())) / stt)
    resid = y - y.mean() - b * tc
    s2 = float(np.sum(resid**2) / (y.size - 2))
    g = block_average(resid).g if s2 > 0 else 1.0
    return b, math.sqrt(s2 / stt * g)


def spreading_rate(t: ArrayLike, w_r: ArrayLike, freqs: Frequencies | None = None,
                   rp: float | None = None) -> dict[str, float]:
    r"""Radial spreading of a T2 ring from a time series of w_r (Appendix C, item 5).

    The paper's s_wr is the change of w_r over the averaging period divided by its
    length; here it is the least-squares slope over the series (same quantity, less
    noisy), with `linear_trend`'s error.  Viscous spreading makes w_r^2, not w_r,
    grow linearly, so d(w_r^2)/dt is returned too, and with ``freqs`` and ``rp`` the
    mass-weighted mean viscosity it implies.  From the mean y-momentum equation of the
    sheet, sigma v_x (kappa^2/2 Omega) = -d Pi_xy/dx with Pi_xy = -sigma nu Psi, and
    continuity, d<x^2>/dt = -4 Omega Psi <nu>/kappa^2, so with <x^2> = w_r^2 rp^2/12

    .. math:: \langle\nu\rangle_\sigma = \frac{r_p^2}{12}\frac{d w_r^2}{dt}
              \frac{\kappa^2}{-4\Omega\Psi}\quad(= \tfrac{1}{6}\,d\langle x^2\rangle/dt
              \text{ for a Keplerian disk}).

    Parameters
    ----------
    t : array_like
        Times (s), increasing, fixed cadence.
    w_r : array_like
        Effective radial width (in rp) at those times.
    freqs : Frequencies, optional
    rp : float, optional
        Particle radius (m).

    Returns
    -------
    dict
        ``s_wr``, ``s_wr_err`` (rp/s); ``dwr2_dt``, ``dwr2_dt_err`` (rp^2/s);
        ``nu_spread``, ``nu_spread_err`` (m^2/s; NaN without freqs and rp or for Psi = 0).
    """
    tt = np.asarray(t, dtype=np.float64).ravel()
    wr = np.asarray(w_r, dtype=np.float64).ravel()
    s, se = linear_trend(tt, wr)
    s2, s2e = linear_trend(tt, wr**2)
    out = {"s_wr": s, "s_wr_err": se, "dwr2_dt": s2, "dwr2_dt_err": s2e,
           "nu_spread": math.nan, "nu_spread_err": math.nan}
    if freqs is not None and rp is not None and freqs.Psi != 0:
        rp = _positive("rp", rp, "m")
        f = rp**2 / 12.0 * freqs.kappa**2 / (-4.0 * freqs.Omega * freqs.Psi)
        out["nu_spread"], out["nu_spread_err"] = s2 * f, s2e * abs(f)
    return out


@dataclass(frozen=True)
class SteadyState:
    """Where a time series is stationary, and its mean there.

    Attributes
    ----------
    steady : bool
        Whether a stationary window was found.
    t_start : float
        Start of the averaging window (s); NaN if not steady.
    i_start : int
        Index of its first sample; -1 if not steady.
    mean, error : float
        Block average over the window (the last ``1 - max_discard`` of the series if
        not steady, for information only).
    n_blocks : int
        Independent blocks in the window (`BlockAverage.n_blocks`).
    slope, slope_error : float
        Linear trend over the window (series unit per s).
    reason : str
        Why the series is (not) steady.
    """

    steady: bool
    t_start: float
    i_start: int
    mean: float
    error: float
    n_blocks: int
    slope: float
    slope_error: float
    reason: str


_HEAD_FRACTIONS = (0.125, 0.25)


def _head_differs(y: NDArray[np.float64], q: int, g: float, var: float) -> tuple[float, float]:
    """Mean of the first ``q`` samples minus that of the rest, and its error."""
    # Errors from the window's statistical inefficiency g: the head alone may be too
    # short for blocking of its own.
    e = math.sqrt(g * var * (1.0 / q + 1.0 / (y.size - q)))
    return float(y[:q].mean() - y[q:].mean()), e


def _transient_at_start(y: NDArray[np.float64], g: float, n_sigma: float) -> str:
    """Why the head of ``y`` differs from the rest beyond ``n_sigma`` errors, or ''.

    The first eighth and quarter are tested at ``n_sigma``.  In a long window a
    transient can be far shorter than an eighth (a few orbits of a 775-orbit run) and
    move the mean by about its error, so shorter heads are tested too, halving down to
    ``max(16, 2 g)`` samples (shorter heads have no independent samples to speak of).
    They are tested at the threshold that gives the whole family of short heads the
    false-alarm probability of a single ``n_sigma`` test (Sidak), so that a stationary
    long series is not refused more often than a short one.
    """
    var = float(y.var(ddof=1))
    for h in _HEAD_FRACTIONS:
        q = int(h * y.size)
        if q < 2:
            continue
        d, e = _head_differs(y, q, g, var)
        if abs(d) > n_sigma * e:
            return f"its first {h:g} differs from the rest by {d:.3g} +- {e:.3g}"
    shorter = []
    h = _HEAD_FRACTIONS[0] / 2
    while int(h * y.size) >= max(16, math.ceil(2.0 * g)):
        shorter.append(h)
        h /= 2
    if not shorter:
        return ""
    # the standard library's normal distribution: scipy.stats costs ~25 MB on import
    gauss = statistics.NormalDist()
    p_one = 2.0 * (1.0 - gauss.cdf(n_sigma))
    threshold = gauss.inv_cdf(1.0 + math.expm1(math.log1p(-p_one) / len(shorter)) / 2)
    for h in shorter:
        d, e = _head_differs(y, int(h * y.size), g, var)
        if abs(d) > threshold * e:
            return (f"its first {h:g} differs from the rest by {d:.3g} +- {e:.3g} "
                    f"({abs(d) / e:.2f} > {threshold:.2f} sigma, the threshold for "
                    f"{len(shorter)} short heads)")
    return ""


def steady_state(t: ArrayLike, series: ArrayLike, *, n_sigma: float = 2.0,
                 max_discard: float = 0.5, n_candidates: int = 9,
                 min_blocks: int = 8) -> SteadyState:
    r"""Detect when a time series has reached a steady state, and average it from there.

    Candidate windows run from t_s to the end of the series, t_s at
    ``n_candidates`` evenly spaced fractions 0 ... ``max_discard`` of the series (at
    least half is averaged by default).  The earliest window that passes all of

    1. no trend: the window's least-squares slope b is within ``n_sigma`` of zero,
       |b| <= n_sigma sigma_b, sigma_b from `linear_trend` (correlation-corrected);
    2. `block_average` of the window converges with at least ``min_blocks``
       independent blocks (the window is long compared with the correlation time,
       so its error bar can be trusted);
    3. no transient left at its start: the means of its first eighth and of its
       first quarter each agree with the mean of the rest within ``n_sigma``
       combined errors (errors from the window's statistical inefficiency), which
       catches a decay that has flattened but not finished; in a long window the
       shorter heads (halving down to 16 samples or two correlation times) are
       tested too, together at the false-alarm probability of one ``n_sigma``
       test, which catches a transient of a few orbits in a run of hundreds;

    is the steady state; the time average is that window's block average.  A series
    that still trends by more than its error (for instance a dilute non-gravitating
    ring still cooling towards a monolayer, e-folding in ~9 orbits, sampled for a few
    orbits) fails 1, 2 or 3 for every window and is reported not steady: run longer.
    The remaining bias of an accepted window is then of the order of its error.
    Several windows are tried, so a truly stationary series is occasionally
    accepted later than its start (a false alarm costs data, not bias).

    Parameters
    ----------
    t : array_like
        Sample times (s), strictly increasing, fixed cadence (block averaging
        assumes it).
    series : array_like
        The quantity (any unit), finite.
    n_sigma : float
        Significance of the trend tests.
    max_discard : float
        Largest fraction of the series that may be discarded as transient, in [0, 1).
    n_candidates : int
        Number of window starts tried (>= 1).
    min_blocks : int
        Independent blocks a window needs (>= 4).

    Returns
    -------
    SteadyState
    """
    tt = np.asarray(t, dtype=np.float64).ravel()
    y = np.asarray(series, dtype=np.float64).ravel()
    if tt.size != y.size:
        raise ValueError(f"t has {tt.size} samples, series has {y.size}")
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(y))):
        raise ValueError("steady_state: t and series must be finite")
    if tt.size < 16:
        raise ValueError(f"steady_state needs at least 16 samples, got {tt.size}")
    if not np.all(np.diff(tt) > 0):
        raise ValueError("steady_state: t must be strictly increasing")
    if not 0.0 <= max_discard < 1.0:
        raise ValueError(f"max_discard must be in [0, 1), got {max_discard}")
    if not (isinstance(n_candidates, int) and n_candidates >= 1):
        raise ValueError(f"n_candidates must be an int >= 1, got {n_candidates!r}")
    if not (isinstance(min_blocks, int) and min_blocks >= 4):
        raise ValueError(f"min_blocks must be an int >= 4, got {min_blocks!r}")
    n = y.size
    fracs = np.linspace(0.0, max_discard, n_candidates) if n_candidates > 1 else [0.0]
    reason = ""
    last = None
    for f in fracs:
        i0 = int(round(f * n))
        tw, yw = tt[i0:], y[i0:]
        if yw.size < 16:
            reason = "window shorter than 16 samples"
            continue
        ba = block_average(yw)
        b, be = linear_trend(tw, yw)
        last = (i0, ba, b, be)
        if abs(b) > n_sigma * be:
            reason = (f"trend {b:.3g} +- {be:.3g} per s over the window from t = {tw[0]:g} s "
                      f"(drift {b * (tw[-1] - tw[0]):.3g} vs error of the mean {ba.error:.3g})")
            continue
        if not ba.converged or ba.n_blocks < min_blocks:
            reason = (f"window from t = {tw[0]:g} s too short for its correlation time "
                      f"({ba.n_blocks} blocks, blocking {'' if ba.converged else 'not '}converged)")
            continue
        head = _transient_at_start(yw, ba.g, n_sigma)
        if head:
            reason = f"the window from t = {tw[0]:g} s starts with a transient: {head}"
            continue
        return SteadyState(True, float(tw[0]), i0, ba.mean, ba.error, ba.n_blocks, b, be,
                           f"stationary from t = {tw[0]:g} s: slope {b:.3g} +- {be:.3g} per s, "
                           f"{ba.n_blocks} blocks")
    if last is None:
        i0 = int(round(max_discard * n))
        ba = block_average(y[i0:])
        last = (i0, ba, *linear_trend(tt[i0:], y[i0:]))
    _, ba, b, be = last
    return SteadyState(False, math.nan, -1, ba.mean, ba.error, ba.n_blocks, b, be,
                       "not steady: " + reason)


# ------------------------------------------------------------------ summary ---
NOT_AVERAGED = frozenset({"t", "N", "M", "rp", "r_mean", "Omega", "impacts"})
"""Time-series keys without a meaningful time average (bookkeeping)."""

STEADY_MIN_OUTPUTS = 16
"""Outputs `steady_state` needs to test a series for trends."""


def summarize(timeseries: Mapping[str, ArrayLike], *, tested: str = "T_g") -> dict[str, Any]:
    """Steady-state means and errors of a run's time series.

    The steady window is `steady_state` of the ``tested`` series.  Without a steady
    state (or with fewer than `STEADY_MIN_OUTPUTS` outputs) the means are of the last
    half of the outputs, and ``steady`` is False, ``t_steady`` NaN and
    ``steady_reason`` says why.  Every series except the bookkeeping ones
    (`NOT_AVERAGED`) gets ``<name>_mean`` and ``<name>_err`` (`block_average` of its
    finite values in the window: 1-sigma, correlation-corrected; NaN with fewer than
    4 finite values), and those of `DEFINITIONS` ``<name>_definition``.

    Parameters
    ----------
    timeseries : mapping of str to array_like
        Equal-length series, ``"t"`` (s) and ``tested`` among them.
    tested : str
        The series whose stationarity defines the window (default T_g).

    Returns
    -------
    dict
        ``t_steady`` (s), ``steady`` (bool), ``steady_reason`` (str),
        ``steady_tested`` (the key tested), ``steady_window_outputs`` (outputs
        averaged) and the means, errors and definitions above.
    """
    t = np.asarray(timeseries["t"], dtype=np.float64)
    if len(t) >= STEADY_MIN_OUTPUTS:
        ss = steady_state(t, timeseries[tested])
        steady, t0, reason = bool(ss.steady), ss.t_start, ss.reason
    else:
        steady, t0 = False, math.nan
        reason = f"only {len(t)} outputs, {STEADY_MIN_OUTPUTS} needed"
    t0 = t0 if steady else math.nan
    sel = t >= t0 if steady else np.arange(len(t)) >= len(t) // 2
    summary: dict[str, Any] = {"t_steady": t0, "steady": steady, "steady_reason": reason,
                               "steady_tested": tested,
                               "steady_window_outputs": int(np.count_nonzero(sel))}
    for k, v in timeseries.items():
        if k in NOT_AVERAGED:
            continue
        x = np.asarray(v)[sel]
        x = x[np.isfinite(x)]
        if len(x) >= 4:
            mean, err = block_average(x)
        else:
            mean, err = math.nan, math.nan
        summary[f"{k}_mean"] = mean
        summary[f"{k}_err"] = err
    summary.update({f"{k}_definition": v for k, v in DEFINITIONS.items() if k in timeseries})
    return summary

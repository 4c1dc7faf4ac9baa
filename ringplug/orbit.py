r"""A global orbit in REBOUND that checks a body's local frequencies.

A test particle on a near-circular, slightly inclined orbit around the body (fixed at
the origin, symmetry axis z) oscillates radially at κ and vertically at ν, and its
azimuth advances on average at Ω, all evaluated at the guiding-centre radius r_g of
its angular momentum, r_g² Ω(r_g) = L_z.  `measure_orbit_frequencies` integrates such
an orbit with IAS15 and measures the three from the orbit itself:

* the body's gravity is either ringplug's C force (`add_body_force`, csrc/body_force.c:
  any `Multipole`, or a `Spheroid`'s exact field) or REBOUNDx's
  ``gravitational_harmonics`` (a `Multipole` with J₂ and J₄ only) on a central particle;
* the radial distance √(x² + y²) and z are sampled on a uniform grid; each upward
  crossing of their mean is located by the degree-7 polynomial through the 8 nearest
  samples; a straight-line fit of crossing time against crossing number gives the
  radial and vertical periods 2π/κ, 2π/ν (exact for a periodic signal whatever its
  harmonics); the unwrapped azimuth between the first and last radial crossings gives Ω.

What limits the agreement: the frequencies of a finite oscillation differ from the
linear κ, ν by terms of order (amplitude/r)² (the orbit feels κ², ν² averaged over its
excursion), and the crossing times carry IAS15's round-off.  With ``amplitude`` = 1e-5
(radial and vertical excursions of 1e-5 r) the first is ~1e-10, well below the 1e-6 the
check asks for.

SI units throughout.
"""

from __future__ import annotations

import ctypes
import math
from typing import NamedTuple

import numpy as np
import rebound
from scipy import optimize
from scipy.constants import G

from . import checks
from ._cstruct import StateRef
from ._lib import lib
from .body import Spheroid, _positive
from .hill import extras_for, refuse_own_additional_forces
from .multipole import Multipole

__all__ = ["BodyForce", "OrbitFrequencies", "add_body_force", "measure_orbit_frequencies"]

_FORCE_NAME = "ringplug_body"

lib.rp_body_force_setup_multipole.restype = ctypes.c_void_p
lib.rp_body_force_setup_multipole.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double,
                                              ctypes.c_double, ctypes.c_int,
                                              ctypes.POINTER(ctypes.c_double)]
lib.rp_body_force_setup_spheroid.restype = ctypes.c_void_p
lib.rp_body_force_setup_spheroid.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double,
                                             ctypes.c_double, ctypes.c_double]
lib.rp_body_force_acceleration.restype = ctypes.c_int
lib.rp_body_force_acceleration.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                           ctypes.c_double, ctypes.POINTER(ctypes.c_double)]


class BodyForce:
    """Handle on a body's gravity attached to a simulation by `add_body_force`.

    `acceleration` raises `ringplug.StaleHandleError` (a RuntimeError) once the
    force is removed from REBOUNDx, which frees its C state.
    """

    def __init__(self, sim: rebound.Simulation, body: Multipole | Spheroid, force: object,
                 state: StateRef) -> None:
        self.sim = sim
        self.body = body
        self._force = force
        self._state = state

    def acceleration(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """The C force's acceleration (m/s²) at (x, y, z) (m), as the integrator sees it."""
        a = (ctypes.c_double * 3)()
        if lib.rp_body_force_acceleration(self._state.get(), x, y, z, a) != 0:
            raise ValueError(f"({x}, {y}, {z}) m is inside the body's reference sphere")
        return a[0], a[1], a[2]


def add_body_force(sim: rebound.Simulation, body: Multipole | Spheroid) -> BodyForce:
    """Add the exterior gravity of `body` (fixed at the origin, axis z) as a C REBOUNDx force.

    Every particle of `sim` feels it; nothing acts back on the body, so use it with
    test particles and ``sim.gravity = "none"``.  A `Multipole` gives its series
    (any number of J's), a `Spheroid` its exact closed-form field.

    Raises
    ------
    TypeError
        If `body` is neither.
    """
    checks.instance("sim", sim, rebound.Simulation, "a rebound.Simulation")
    refuse_own_additional_forces(sim)
    rebx = extras_for(sim)
    force = rebx.create_force(_FORCE_NAME)
    if isinstance(body, Multipole):
        J = np.ascontiguousarray(body.J, dtype=float)
        state = lib.rp_body_force_setup_multipole(
            ctypes.addressof(rebx), ctypes.addressof(force), body.GM, body.R, len(J),
            J.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
    elif isinstance(body, Spheroid):
        state = lib.rp_body_force_setup_spheroid(
            ctypes.addressof(rebx), ctypes.addressof(force), body.beta, body.a_r, body.theta)
    else:
        raise TypeError(f"body must be a ringplug.Multipole or Spheroid, got {type(body).__name__}")
    if not state:
        raise MemoryError("ringplug could not set up the body force")
    rebx.add_force(force)
    return BodyForce(sim, body, force, StateRef(rebx, state, "body force"))


class OrbitFrequencies(NamedTuple):
    """Frequencies measured on a global orbit and the local ones at its guiding centre.

    Attributes (rad/s unless stated): ``r0`` initial radius and ``r_g`` guiding-centre
    radius (m); ``Omega``, ``kappa``, ``nu`` measured; ``Omega_local``, ``kappa_local``,
    ``nu_local`` the body's at r_g; ``*_rel`` = measured/local − 1 (dimensionless);
    ``kappa_err``, ``nu_err`` the standard errors of the period fits (rad/s);
    ``periods`` radial periods measured; ``amplitude`` the excursion / r0.
    """

    r0: float
    r_g: float
    Omega: float
    kappa: float
    nu: float
    Omega_local: float
    kappa_local: float
    nu_local: float
    kappa_err: float
    nu_err: float
    periods: int
    amplitude: float

    @property
    def Omega_rel(self) -> float:
        return self.Omega / self.Omega_local - 1.0

    @property
    def kappa_rel(self) -> float:
        return self.kappa / self.kappa_local - 1.0

    @property
    def nu_rel(self) -> float:
        return self.nu / self.nu_local - 1.0


def _orbit_simulation(body: Multipole | Spheroid, via: str) -> rebound.Simulation:
    sim = rebound.Simulation()
    sim.G = G
    sim.integrator = "ias15"
    if via == "ringplug":
        sim.gravity = "none"
        add_body_force(sim, body)
        return sim
    if not isinstance(body, Multipole) or len(body.J) > 2:
        raise ValueError("via='reboundx' uses REBOUNDx's gravitational_harmonics, which has "
                         "J2 and J4 only: give a Multipole with at most two J's, or use "
                         "via='ringplug'")
    sim.add(m=body.mass)
    sim.N_active = 1
    rebx = extras_for(sim)
    gh = rebx.load_force("gravitational_harmonics")
    rebx.add_force(gh)
    J = body.J + (0.0,) * (2 - len(body.J))
    sim.particles[0].params["J2"] = J[0]
    sim.particles[0].params["J4"] = J[1]
    sim.particles[0].params["R_eq"] = body.R
    return sim


def _sample_orbit(body: Multipole | Spheroid, via: str, t: np.ndarray,
                  state: tuple[float, ...]) -> np.ndarray:
    """Positions (m) at times t (s) of a test particle started at `state` (x, y, z, vx,
    vy, vz) around `body`, integrated by IAS15 to each sample time exactly."""
    sim = _orbit_simulation(body, via)
    x, y, z, vx, vy, vz = state
    sim.add(m=0.0, x=x, y=y, z=z, vx=vx, vy=vy, vz=vz)
    p = sim.particles[sim.N - 1]
    sim.exact_finish_time = 1
    out = np.empty((len(t), 3))
    for i, ti in enumerate(t):
        sim.integrate(ti)
        out[i] = (p.x, p.y, p.z)
    return out


def _upward_crossings(t: np.ndarray, y: np.ndarray, level: float) -> np.ndarray:
    """Times where y crosses `level` upwards, each from the degree-7 interpolant through
    the 8 samples around it (error ~ (ω dt)⁸/8! of the amplitude)."""
    out = []
    dt = t[1] - t[0]
    for k in np.flatnonzero((y[:-1] < level) & (y[1:] >= level)):
        lo = k - 3
        if lo < 0 or k + 5 > len(t):
            continue
        tau = (t[lo:k + 5] - t[k]) / dt
        c = np.polyfit(tau, y[lo:k + 5] - level, 7)
        root = optimize.brentq(lambda s, c=c: np.polyval(c, s), 0.0, 1.0, xtol=1e-15)
        out.append(t[k] + root * dt)
    return np.asarray(out)


def _period(crossings: np.ndarray) -> tuple[float, float]:
    """Period and its standard error from crossing time vs crossing number."""
    j = np.arange(len(crossings), dtype=float)
    (P, _), cov = np.polyfit(j, crossings, 1, cov=True)
    return float(P), float(math.sqrt(max(cov[0, 0], 0.0)))


def measure_orbit_frequencies(
    body: Multipole | Spheroid,
    r0: float,
    *,
    amplitude: float = 1e-5,
    periods: int = 20,
    samples_per_period: int = 48,
    via: str = "ringplug",
) -> OrbitFrequencies:
    """Integrate a near-circular orbit around `body` and measure its Ω, κ, ν.

    The particle starts at (r0, 0, 0) with the circular speed r0 Ω(r0) lowered by the
    fraction `amplitude`, a radial velocity amplitude·r0κ(r0) and a vertical one
    amplitude·r0ν(r0): radial and vertical excursions of ~amplitude·r0, and a guiding
    centre r_g (from L_z = r0 v_y) that differs from r0 at first order.

    Parameters
    ----------
    body : Multipole or Spheroid
    r0 : float
        Initial radius (m), outside the body.
    amplitude : float
        Relative size of the excursions, in (0, 0.01] (dimensionless).
    periods : int
        Radial periods to integrate, ≥ 4.
    samples_per_period : int
        Samples per period of the faster of κ, ν, ≥ 16.
    via : {"ringplug", "reboundx"}
        The body's gravity: ringplug's C force, or REBOUNDx's gravitational_harmonics
        (J₂, J₄ only) on a central particle of mass GM/G.

    Returns
    -------
    OrbitFrequencies
    """
    r0 = _positive("r0", r0, "m")
    amp = _positive("amplitude", amplitude, "(dimensionless)")
    if amp > 0.01:
        raise ValueError(f"amplitude must be in (0, 0.01], got {amp}: the measured "
                         "frequencies then differ from the linear ones at second order")
    for name, v, least in (("periods", periods, 4), ("samples_per_period", samples_per_period, 16)):
        if isinstance(v, bool) or not isinstance(v, int) or v < least:
            raise ValueError(f"{name} must be an integer >= {least}, got {v!r}")
    if via not in ("ringplug", "reboundx"):
        raise ValueError(f"via must be 'ringplug' or 'reboundx', got {via!r}")
    f0 = body.frequencies(r0)
    # Two orbits: an eccentric one in the plane (κ, Ω) and a circular inclined one (ν).
    # In one orbit with both excursions, ν(r) along the epicycle modulates the
    # vertical phase at first order in the amplitude, and near κ ≈ ν that beat is
    # too slow to average out over the run.
    vy = r0 * f0.Omega * (1.0 - amp)
    r_g = body.guiding_centre_radius(r0 * vy)
    local = body.frequencies(r_g)
    dt = 2.0 * math.pi / max(local.kappa, local.nu) / samples_per_period
    t = np.arange(0.0, (periods + 1) * 2.0 * math.pi / min(local.kappa, local.nu), dt)
    planar = _sample_orbit(body, via, t, (r0, 0.0, 0.0, amp * r0 * f0.kappa, vy, 0.0))
    inclined = _sample_orbit(body, via, t, (r0, 0.0, 0.0, 0.0, r0 * f0.Omega,
                                            amp * r0 * f0.nu))
    s = np.hypot(planar[:, 0], planar[:, 1])
    t_s = _upward_crossings(t, s, float(np.mean(s)))
    t_z = _upward_crossings(t, inclined[:, 2], 0.0)
    P_s, dP_s = _period(t_s)
    P_z, dP_z = _period(t_z)
    kappa, nu = 2.0 * math.pi / P_s, 2.0 * math.pi / P_z
    nu_local = body.frequencies(body.guiding_centre_radius(r0 * r0 * f0.Omega)).nu

    # Ω: azimuth advanced over whole radial periods (first to last radial crossing).
    phi = np.unwrap(np.arctan2(planar[:, 1], planar[:, 0]))
    drift = phi - local.Omega * t  # smooth, small: interpolates to round-off
    ends = []
    for tc in (t_s[0], t_s[-1]):
        k = int(tc // dt)
        sl = slice(k - 3, k + 5)
        c = np.polyfit((t[sl] - t[k]) / dt, drift[sl], 7)
        ends.append(np.polyval(c, (tc - t[k]) / dt) + local.Omega * tc)
    Omega = (ends[1] - ends[0]) / (t_s[-1] - t_s[0])
    return OrbitFrequencies(
        r0=r0, r_g=r_g, Omega=float(Omega), kappa=kappa, nu=nu,
        Omega_local=local.Omega, kappa_local=local.kappa, nu_local=nu_local,
        kappa_err=kappa * dP_s / P_s, nu_err=nu * dP_z / P_z,
        periods=len(t_s) - 1, amplitude=amp,
    )

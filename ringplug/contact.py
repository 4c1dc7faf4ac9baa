r"""Spring-dashpot contacts between ring particles (the C side is ``csrc/contact.c``).

Two particles i, j of radii :math:`R_i, R_j` touch when their centres are closer
than :math:`R_i + R_j`.  With the overlap :math:`\delta = R_i + R_j - |r_i - r_j|`,
the unit normal :math:`n = (r_i - r_j)/|r_i - r_j|` and the normal relative
velocity :math:`v_n = (v_i - v_j)\cdot n` (negative while approaching), particle i
feels

.. math::
    F_i = \max(0,\; k\,\delta - c\,v_n)\, n, \qquad F_j = -F_i ,

a linear spring and dashpot (Cundall & Strack 1979) whose attractive tail at the
end of a contact is clipped: a contact ends when its force reaches zero.  Across
an x face of a shear-periodic box the partner is its image, shifted in y by the
accumulated slip and in :math:`v_y` by :math:`\Psi L_x`.

Calibration.  For a pair of reduced mass :math:`m^* = m_i m_j/(m_i + m_j)` write
:math:`k = m^*\omega_0^2`, :math:`c = 2\zeta m^*\omega_0`.  The head-on impact of
the clipped law then has a restitution :math:`\varepsilon(\zeta)` and a duration
:math:`\tau(\zeta)/\omega_0` that depend on the damping ratio ζ alone and not on
the impact speed (the law is linear).  `add_contacts` solves
:math:`\varepsilon(\zeta) = \varepsilon_n` once for ζ and sets
:math:`\omega_0 = \tau(\zeta)/t_\mathrm{contact}`, so every pair, of any masses,
has restitution ε_n and contact duration t_contact.  Clipping matters: without
it ε = exp(−πζ/√(1−ζ²)); with it ε cannot fall below e⁻² ≈ 0.135 while
underdamped, and the paper's ε = 0.1 needs an overdamped dashpot, ζ ≈ 1.243.
"""

from __future__ import annotations

import ctypes
import math
import warnings
from typing import NamedTuple

import numpy as np
import rebound
from scipy.optimize import brentq

from . import checks
from ._cstruct import CForceHead, StateRef, check_mirror
from ._lib import lib
from .body import Frequencies
from .diagnostics import ContactSums
from .hill import (
    _write_record,
    attach,
    attached_omega,
    extras_for,
    record_effect,
    refuse_non_si_gravity,
    refuse_own_additional_forces,
)

__all__ = [
    "Contacts",
    "ContactSums",
    "EffectiveLaw",
    "PairLaw",
    "add_contacts",
    "clipped_dashpot_impact",
    "contacts_step",
    "damping_ratio_for_restitution",
    "measure_effective_law",
]

_FORCE_NAME = "ringplug_contacts"
#: default contact duration as a fraction of the orbital period 2π/Ω
T_CONTACT_PER_ORBIT = 1.0e-3
#: a contact should span at least this many steps (warning below)
MIN_STEPS_PER_CONTACT = 10.0
#: below this many steps per contact the explicit dashpot is near instability (refused,
#: with the "force" scheme)
HARD_MIN_STEPS_PER_CONTACT = 3.0
#: the "exact" scheme (ghill's pair operator) refuses steps longer than a contact: it is
#: exact for isolated impacts at any step, but several contacts of one particle within a
#: step are only composed pairwise, which was measured down to ~3 steps per contact
EXACT_MIN_STEPS_PER_CONTACT = 1.0
#: add_contacts warns when the measured restitution or duration of an isolated impact
#: at the chosen step is off by more than this (relative): in a tau = 0.25, eps = 0.5
#: ring a 1 % error in eps is a ~6 % error in T_g
EFFECTIVE_LAW_TOLERANCE = 0.01
#: add_contacts measures the effective law only up to this many steps per contact (the
#: probe's cost grows with it; the force scheme's error there is below 0.1 %: ghill -0.5 %
#: and rk4 +0.05 % at 300 steps, first order in dt for ghill)
EFFECTIVE_LAW_MAX_STEPS = 2000.0
#: default tangential restitution of a sticking contact (friction > 0)
DEFAULT_EPS_T = 0.5
#: how contacts enter a step (see add_contacts)
SCHEMES = ("auto", "exact", "force")
_SCHEME_CODE = {"force": 0, "exact": 1}
#: default Verlet skin, as a fraction of the largest particle radius, in a dense ring
#: (optical depth >= SKIN_DENSE_TAU) and in a sparse one (<= SKIN_SPARSE_TAU), linear in
#: between; outside periodic and shear boxes the dense one.  Measured with ghill and the
#: exact operator (benchmarks/BENCHMARKS.md, "a sixth session"): in a settled dense box
#: (T1, N = 14324, tau0 = 0.5) 0.5 radius is 13 % faster than 1 (each step tests every
#: list entry; a thicker skin adds more entries than builds it saves), at tau0 = 0.2 0.8 %,
#: at tau0 = 0.05 1-2 % slower (0.75 to 1.25 radius within 0.5 % of each other there).
SKIN_PER_RADIUS = 0.5
SKIN_PER_RADIUS_SPARSE = 1.0
SKIN_SPARSE_TAU, SKIN_DENSE_TAU = 0.1, 0.2
_ADAPTIVE_INTEGRATORS = ("ias15", "bs")
#: Hill frequencies of the probe impacts of measure_effective_law (no Hill terms to speak of)
_TINY_FREQUENCY = 1e-9
#: IAS15's minimum step, as a fraction of t_contact, set by add_contacts if unset
IAS15_MIN_DT_PER_CONTACT = 1.0e-3


# --------------------------------------------------------------- the C state ---
class _CParams(ctypes.Structure):
    _fields_ = [("omega0", ctypes.c_double), ("zeta", ctypes.c_double),
                ("k", ctypes.c_double), ("c", ctypes.c_double),
                ("t_contact", ctypes.c_double), ("min_impact_speed", ctypes.c_double),
                ("skin", ctypes.c_double), ("check_dt", ctypes.c_int32),
                ("dt_warned", ctypes.c_int32), ("min_steps", ctypes.c_double),
                ("scheme", ctypes.c_int32), ("eps_law", ctypes.c_int32),
                ("eps_v_c", ctypes.c_double), ("eps_p", ctypes.c_double),
                ("mu", ctypes.c_double), ("eps_t", ctypes.c_double)]


class _CPairState(ctypes.Structure):
    """``struct rp_pair_state`` of csrc/contact.h."""

    _fields_ = [("w", ctypes.c_double), ("a", ctypes.c_double), ("xi", ctypes.c_double * 3)]


check_mirror(_CPairState, "rp_pair_state")
_PAIR_STATE_DOUBLES = ctypes.sizeof(_CPairState) // 8
lib.rp_contacts_history.restype = ctypes.c_size_t
lib.rp_contacts_history.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                    ctypes.c_size_t]
lib.rp_contacts_set_history.restype = ctypes.c_int
lib.rp_contacts_set_history.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                        ctypes.c_size_t]
lib.rp_contacts_spins.restype = ctypes.c_size_t
lib.rp_contacts_spins.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
lib.rp_contacts_set_spins.restype = ctypes.c_int
lib.rp_contacts_set_spins.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
lib.rp_clipped_impact.restype = None
lib.rp_clipped_impact.argtypes = [ctypes.c_double, ctypes.POINTER(ctypes.c_double),
                                  ctypes.POINTER(ctypes.c_double)]
lib.rp_contacts_set_fold.restype = ctypes.c_int
lib.rp_contacts_set_fold.argtypes = [ctypes.c_void_p, ctypes.c_int]
lib.rp_contacts_folded.restype = ctypes.c_uint64
lib.rp_contacts_folded.argtypes = [ctypes.c_void_p]
lib.rp_contacts_set_reject_from.restype = ctypes.c_uint64
lib.rp_contacts_set_reject_from.argtypes = [ctypes.c_void_p, ctypes.c_int64]
lib.rp_contacts_folded_rejections.restype = ctypes.c_uint64
lib.rp_contacts_folded_rejections.argtypes = [ctypes.c_void_p]
lib.rp_contacts_set_block_from.restype = ctypes.c_uint64
lib.rp_contacts_set_block_from.argtypes = [ctypes.c_void_p, ctypes.c_int64]
lib.rp_contacts_blocked_sweeps.restype = ctypes.c_uint64
lib.rp_contacts_blocked_sweeps.argtypes = [ctypes.c_void_p]
lib.rp_contacts_threaded_sweeps.restype = ctypes.c_uint64
lib.rp_contacts_threaded_sweeps.argtypes = [ctypes.c_void_p]
lib.rp_zeta_for_eps.restype = ctypes.c_double
lib.rp_zeta_for_eps.argtypes = [ctypes.c_double]

#: Bridges, Hatzes & Lin (1984): eps(v) = min(1, (v/v_c)^-p) for frost-covered ice at
#: ~200 K; v_c = 0.0077 cm/s
BRIDGES_V_C = 7.7e-5
BRIDGES_P = 0.234
_EPS_LAW = {"constant": 0, "bridges": 1}


class _CCounters(ctypes.Structure):
    _fields_ = [("impacts", ctypes.c_uint64), ("overlapping", ctypes.c_uint64),
                ("max_overlap", ctypes.c_double), ("evaluations", ctypes.c_uint64),
                ("samples", ctypes.c_uint64), ("builds", ctypes.c_uint64),
                ("last_step", ctypes.c_uint64), ("have_sampled", ctypes.c_int32),
                ("memory_valid", ctypes.c_int32), ("contact_time", ctypes.c_double)]


class _CSums(ctypes.Structure):
    _fields_ = [("samples", ctypes.c_uint64), ("Fz_cross", ctypes.c_double),
                ("Fx_cross", ctypes.c_double), ("virial", ctypes.c_double * 9)]


class _CPublic(ctypes.Structure):
    """``struct rp_contacts_public`` of csrc/contact.h."""

    _fields_ = [("head", CForceHead), ("params", _CParams),
                ("counters", _CCounters), ("sums", _CSums)]


for _mirror, _c_name in ((_CParams, "rp_contact_params"), (_CCounters, "rp_contact_counters"),
                         (_CSums, "rp_contact_sums"), (_CPublic, "rp_contacts_public")):
    check_mirror(_mirror, _c_name)


# ------------------------------------------------------------ the impact law ---
def clipped_dashpot_impact(zeta: float) -> tuple[float, float]:
    r"""Restitution and duration of a head-on impact under the clipped linear law.

    Solves :math:`\ddot\delta + 2\zeta\omega_0\dot\delta + \omega_0^2\delta = 0` from
    :math:`\delta = 0` until the contact force :math:`\propto \delta + 2\zeta\dot\delta/\omega_0`
    reaches zero (after maximum compression), in closed form.

    Parameters
    ----------
    zeta : float
        Damping ratio ζ = c/(2√(k m*)) (dimensionless), finite and ≥ 0.

    Returns
    -------
    eps : float
        Restitution: outgoing over incoming normal speed.
    tau : float
        Contact duration times ω₀ = √(k/m*) (dimensionless; π for ζ = 0).
    """
    z = float(zeta)
    if not (math.isfinite(z) and z >= 0.0):
        raise ValueError(f"zeta must be finite and >= 0, got {zeta!r}")
    if z == 0.0:
        return 1.0, math.pi
    if z < 1.0:
        wd = math.sqrt(1.0 - z * z)

        def delta(t: float) -> float:
            return math.exp(-z * t) * math.sin(wd * t) / wd

        def ddelta(t: float) -> float:
            return math.exp(-z * t) * (math.cos(wd * t) - z * math.sin(wd * t) / wd)

        t_max = math.atan2(wd, z) / wd          # maximum compression
        t_hi = math.pi / wd                     # delta back to 0: the force is < 0 there
    elif z == 1.0:
        def delta(t: float) -> float:
            return t * math.exp(-t)

        def ddelta(t: float) -> float:
            return (1.0 - t) * math.exp(-t)

        t_max, t_hi = 1.0, None
    else:
        b = math.sqrt(z * z - 1.0)
        l1, l2 = 1.0 / (z + b), z + b            # l1 = z - b without cancellation

        def delta(t: float) -> float:
            return (math.exp(-l1 * t) - math.exp(-l2 * t)) / (2.0 * b)

        def ddelta(t: float) -> float:
            return ((1.0 - z / b) * math.exp(-l1 * t) + (1.0 + z / b) * math.exp(-l2 * t)) / 2.0

        t_max, t_hi = math.log(l2 / l1) / (2.0 * b), None

    def force(t: float) -> float:
        return delta(t) + 2.0 * z * ddelta(t)

    if t_hi is None:
        # Overdamped: the slow mode e^{-l1 t} makes the force negative for any
        # finite zeta (2 zeta l1 > 1), so doubling finds a bracket.
        t_hi = 2.0 * t_max
        while force(t_hi) > 0.0:
            t_hi *= 2.0
    t_end = brentq(force, t_max, t_hi, xtol=1e-15, rtol=1e-15, maxiter=500)
    return -ddelta(t_end), t_end


def damping_ratio_for_restitution(eps_n: float) -> float:
    """The damping ratio ζ whose clipped head-on impact has restitution ``eps_n``.

    Parameters
    ----------
    eps_n : float
        Normal restitution in (0, 1].

    Returns
    -------
    float
        ζ ≥ 0 (0 for ε = 1; ≈ 0.2553 for 0.5; ≈ 1.2432 for 0.1).
    """
    e = float(eps_n)
    if not (0.0 < e <= 1.0):
        raise ValueError(f"eps_n must be in (0, 1], got {eps_n!r}")
    if e == 1.0:
        return 0.0
    hi = 1.0
    while clipped_dashpot_impact(hi)[0] > e:
        hi *= 2.0
        if hi > 1e12:
            raise ValueError(f"eps_n = {e!r} is too small to calibrate (damping ratio > 1e12)")
    return brentq(lambda z: clipped_dashpot_impact(z)[0] - e, 0.0, hi, xtol=1e-15,
                  rtol=1e-15, maxiter=500)


class PairLaw(NamedTuple):
    """The contact law of one pair of particles.

    Attributes
    ----------
    k : float
        Spring constant (N/m).
    c : float
        Dashpot constant (kg/s).
    eps_n : float
        Restitution of a head-on impact.
    t_contact : float
        Duration of a head-on contact (s), from touch to the end of the force.
    """

    k: float
    c: float
    eps_n: float
    t_contact: float


# ------------------------------------------------------------------ checks ---
_real = checks.real
_positive_finite = checks.positive


def _particle_masses_radii(sim: rebound.Simulation) -> tuple[np.ndarray, np.ndarray]:
    N = sim.N
    m = np.empty(N)
    r = np.empty(N)
    if N:
        sim.serialize_particle_data(m=m, r=r)
    return m, r


# ---------------------------------------------------------- effective law ---
class EffectiveLaw(NamedTuple):
    """Restitution and duration of isolated head-on impacts as a step really gives them.

    Measured by `measure_effective_law` on pairs whose touches fall at evenly spread
    phases within a step (a finite step's error depends on that phase).

    Attributes
    ----------
    integrator : str
        REBOUND integrator name the impacts were integrated with.
    scheme : str
        ``"exact"`` (ghill's pair operator) or ``"force"``.
    dt : float
        Step (s).
    phases : int
        Number of touch phases (pairs) measured.
    eps_mean, eps_spread : float
        Mean and standard deviation over the phases of the restitution (outgoing
        over incoming normal speed).
    duration_mean, duration_spread : float
        Mean and standard deviation of the contact duration (s): the time during
        which the force acts (``"exact"``: from the closed-form flow; ``"force"``:
        steps whose sampled force is non-zero times dt, unbiased over the phases).
    eps_nominal, t_contact_nominal : float
        The law's restitution and duration for a resolved contact (dt -> 0).
    """

    integrator: str
    scheme: str
    dt: float
    phases: int
    eps_mean: float
    eps_spread: float
    duration_mean: float
    duration_spread: float
    eps_nominal: float
    t_contact_nominal: float

    @property
    def eps_error(self) -> float:
        """Relative error of the mean restitution, eps_mean / eps_nominal - 1."""
        return self.eps_mean / self.eps_nominal - 1.0

    @property
    def duration_error(self) -> float:
        """Relative error of the mean duration, duration_mean / t_contact_nominal - 1."""
        return self.duration_mean / self.t_contact_nominal - 1.0


def measure_effective_law(integrator: str, dt: float, eps_n: float | None,
                          t_contact: float | None, *, k: float | None = None,
                          c: float | None = None, masses: tuple[float, float] = (1.0, 1.0),
                          scheme: str = "auto", phases: int = 16) -> EffectiveLaw:
    """Integrate isolated head-on impacts with a given integrator and step.

    ``phases`` pairs (R = 1 m) approach head-on, far from each other, their touches
    spread evenly over a step; no Hill terms (frequencies of 1e-9 rad/s for ghill
    and ghill_rk4), no gravity.  The law is linear, so the result does not depend
    on the impact speed.

    Parameters
    ----------
    integrator : str
        ``"ghill"``, ``"ghill_rk4"`` or a fixed-step REBOUND integrator (leapfrog, ...).
    dt : float
        Step (s), > 0.
    eps_n, t_contact : float or None
        The calibrated law (restitution, duration in s), as for `add_contacts`.
    k, c : float, optional
        A fixed law instead (N/m, kg/s), with ``masses`` (kg) the pair's masses.
    scheme : str
        ``"auto"``, ``"exact"`` or ``"force"``, as for `add_contacts`.
    phases : int
        Number of touch phases, >= 1.

    Returns
    -------
    EffectiveLaw
    """
    dt = _positive_finite("dt", dt, "s")
    if not isinstance(phases, int) or isinstance(phases, bool) or phases < 1:
        raise ValueError(f"phases must be an integer >= 1, got {phases!r}")
    m1, m2 = (float(x) for x in masses)
    if k is not None:
        ms = m1 * m2 / (m1 + m2)
        zeta = float(c) / (2.0 * math.sqrt(float(k) * ms))
        eps_nom, tau = clipped_dashpot_impact(zeta)
        tc_nom = tau / math.sqrt(float(k) / ms)
    else:
        eps_nom, tc_nom = float(eps_n), float(t_contact)
    # the law is linear: any speed; overlaps of ~1e-3 R (delta_max ~ v / omega0)
    speed = 1e-3 / tc_nom
    # touch within 3 steps; a lagged dashpot may stretch a contact: run 4 t_contact on
    n_steps = int(math.ceil((3.0 * speed * dt + 4.0 * tc_nom) / dt)) + 2
    eps = np.empty(phases)
    duration = np.empty(phases)
    used = scheme
    for j in range(phases):
        sim = rebound.Simulation()
        sim.G = 6.67430e-11
        sim.gravity = "none"
        if integrator in ("ghill", "ghill_rk4"):
            f = _TINY_FREQUENCY
            attach(sim, Frequencies(f, f, f), "ghill" if integrator == "ghill" else "rk4")
        else:
            sim.integrator = integrator
        sim.dt = dt
        gap = speed * dt * (2.0 + j / phases)   # touches at evenly spread phases
        sim.add(m=m1, r=1.0, x=-1.0 - gap / 2, vx=speed * m2 / (m1 + m2))
        sim.add(m=m2, r=1.0, x=1.0 + gap / 2, vx=-speed * m1 / (m1 + m2))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # few steps: what is measured
            if k is not None:
                contacts = add_contacts(sim, None, k=k, c=c, scheme=scheme, _measure=False)
            else:
                contacts = add_contacts(sim, eps_n, t_contact=t_contact, scheme=scheme,
                                        _measure=False)
        used = contacts.scheme
        sim.steps(n_steps)
        if sim._status > 0:   # REBOUND's Python layer does not raise from steps()
            raise RuntimeError(f"the probe impact failed at dt = {dt:g} s")
        eps[j] = (sim.particles[1].vx - sim.particles[0].vx) / speed
        duration[j] = contacts.contact_time
    return EffectiveLaw(str(integrator), used, dt, phases, float(eps.mean()),
                        float(eps.std()), float(duration.mean()), float(duration.std()),
                        float(eps_nom), float(tc_nom))


def _particle_count(name: str, n: object) -> int:
    """A particle count setting (an integer in [0, 2**63)), or ValueError naming it."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= n < 2**63:
        raise ValueError(f"{name} must be an integer >= 0, got {n!r}")
    return int(n)


# ---------------------------------------------------------------- Contacts ---

class Contacts:
    """Handle on the spring-dashpot contact force of a simulation.

    Created by `add_contacts`.  Counters and sums are taken at one *sampled*
    force evaluation per step: the first evaluation of each step (the only one of
    ``ghill``, leapfrog, sei, ...; the first, unperturbed stage of ``rk4`` and
    ias15).  Overlaps are checked at every evaluation.

    Impact rule: a pair is counted as an impact at a sample if it overlaps then,
    did not overlap at the previous sample, and approaches with a normal speed of
    at least ``min_impact_speed`` (m/s) then.  Contacts already present at the
    first sample, or when REBOUND has added or removed particles since the last
    sample, are ongoing contacts, not impacts.  A soft contact that breaks and
    re-forms between samples ("chatter") counts again; ``min_impact_speed``
    excludes such slow re-contacts.

    Attributes
    ----------
    sim : rebound.Simulation
        The simulation.
    eps_n : float
        Restitution of head-on impacts (for the fixed k, c law: that of the
        lightest pair at set-up).
    t_contact : float
        Contact duration (s) (fixed law: that of the lightest pair at set-up).
    damping_ratio : float
        ζ of the calibrated law (fixed law: of the lightest pair).
    omega0 : float
        ω₀ of the calibrated law (rad/s); 0 for the fixed law.
    calibrated : bool
        True for the calibrated law (same ε and t_contact for every pair), False
        for a fixed k and c.
    effective : EffectiveLaw or None
        Restitution and duration of isolated impacts at the step of set-up, as
        measured by `add_contacts` (`effective_law` measures again).

    Once the force is removed from REBOUNDx (``rebx.remove_force``), which frees
    its C state, every use of the handle that reads the state raises
    `ringplug.StaleHandleError` (a RuntimeError).
    """

    def __init__(self, sim: rebound.Simulation, rebx: object, force: object, address: int,
                 eps_n: float, t_contact: float, zeta: float, calibrated: bool,
                 mean_mass: float, light_pair: tuple[float, float] = (1.0, 1.0)) -> None:
        self.sim = sim
        self._rebx = rebx
        self._force = force
        self._ref = StateRef(rebx, address, "contact force")
        self.eps_n = eps_n
        self.t_contact = t_contact
        self.damping_ratio = zeta
        self.calibrated = calibrated
        self._mean_mass = mean_mass
        self._light_pair = light_pair
        self._record: dict | None = None
        #: the `EffectiveLaw` measured by add_contacts at the step of set-up (None if
        #: not measured: ias15, bs, dt = 0)
        self.effective: EffectiveLaw | None = None

    @property
    def _address(self) -> int:
        # raises StaleHandleError once the force is removed (its state freed)
        return self._ref.get()

    @property
    def _c(self) -> _CPublic:
        return _CPublic.from_address(self._address)

    # -- the law -------------------------------------------------------------
    @property
    def omega0(self) -> float:
        """ω₀ = τ(ζ)/t_contact of the calibrated law (rad/s); 0 for the fixed law."""
        return self._c.params.omega0

    def pair_law(self, m_i: float, m_j: float) -> PairLaw:
        """k, c, restitution and duration for a pair of masses ``m_i``, ``m_j`` (kg)."""
        mi = _positive_finite("m_i", m_i, "kg")
        mj = _positive_finite("m_j", m_j, "kg")
        ms = mi * mj / (mi + mj)
        p = self._c.params
        if self.calibrated:
            k = ms * p.omega0**2
            c = 2.0 * p.zeta * ms * p.omega0
        else:
            k, c = p.k, p.c
        w0 = math.sqrt(k / ms)
        eps, tau = clipped_dashpot_impact(c / (2.0 * math.sqrt(k * ms)))
        return PairLaw(k, c, eps, tau / w0)

    def _mean_particle_mass(self) -> float:
        m = _particle_masses_radii(self.sim)[0]
        return float(m.mean()) if m.size else self._mean_mass

    @property
    def k(self) -> float:
        """Spring constant (N/m): the fixed law's, or the calibrated law's for two
        particles of the simulation's mean particle mass (per pair it scales with
        the reduced mass, see `pair_law`)."""
        m = self._mean_particle_mass()
        return self.pair_law(m, m).k

    @property
    def c(self) -> float:
        """Dashpot constant (kg/s), as for `k`."""
        m = self._mean_particle_mass()
        return self.pair_law(m, m).c

    @property
    def min_impact_speed(self) -> float:
        """Impacts approaching slower than this are not counted (m/s)."""
        return self._c.params.min_impact_speed

    @min_impact_speed.setter
    def min_impact_speed(self, value: float) -> None:
        v = _real("min_impact_speed", value, "m/s")
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"min_impact_speed must be finite and >= 0 m/s, got {v!r}")
        self._c.params.min_impact_speed = v

    @property
    def skin(self) -> float:
        """Verlet skin of the neighbour list (m); 0 rebuilds the grid every evaluation.

        Results do not depend on it (only on round-off-free pair geometry); speed does.
        """
        return self._c.params.skin

    @skin.setter
    def skin(self, value: float) -> None:
        v = _real("skin", value, "m")
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"skin must be finite and >= 0 m, got {v!r}")
        self._c.params.skin = v

    # -- restitution law, friction and spins ---------------------------------
    @property
    def eps_law(self) -> str:
        """``"constant"`` (``eps_n`` for every contact) or ``"bridges"`` (ε(v_n) per contact)."""
        return "bridges" if self._c.params.eps_law == _EPS_LAW["bridges"] else "constant"

    @property
    def eps_v_c(self) -> float:
        """Scale speed of the Bridges law (m/s); NaN for a constant restitution."""
        return self._c.params.eps_v_c if self.eps_law == "bridges" else math.nan

    @property
    def eps_p(self) -> float:
        """Exponent of the Bridges law; NaN for a constant restitution."""
        return self._c.params.eps_p if self.eps_law == "bridges" else math.nan

    def restitution(self, v_n: float | np.ndarray) -> float | np.ndarray:
        """The law's restitution for normal approach speeds ``v_n`` (m/s)."""
        if self.eps_law == "bridges":
            return bridges_restitution(v_n, self.eps_v_c, self.eps_p)
        e = np.full(np.shape(v_n), float(self.eps_n))
        return float(e) if e.ndim == 0 else e

    @property
    def friction(self) -> float:
        """Coulomb friction coefficient μ (0: no friction, no spins)."""
        return float(self._c.params.mu)

    @property
    def eps_t(self) -> float:
        """Tangential restitution of a sticking contact (NaN without friction)."""
        return float(self._c.params.eps_t) if self.friction > 0.0 else math.nan

    def spins(self) -> np.ndarray:
        """Particle spins, shape (N, 3) (rad/s, in the rotating frame of the patch:
        0 is synchronous rotation); zeros without friction."""
        n = lib.rp_contacts_spins(self._address, None, 0)
        out = np.zeros((n if n else self.sim.N, 3))
        if n:
            lib.rp_contacts_spins(self._address, out.ctypes.data, n)
        return out

    def set_spins(self, spins: np.ndarray) -> None:
        """Set the spins (rad/s, shape (N, 3)); only with friction."""
        if not self.friction > 0.0:
            raise ValueError("spins need friction > 0 (add_contacts(..., friction=mu))")
        w = np.ascontiguousarray(spins, dtype=float)
        if w.shape != (self.sim.N, 3) or not np.all(np.isfinite(w)):
            raise ValueError(f"spins must be finite, of shape ({self.sim.N}, 3), got shape "
                             f"{w.shape}")
        if lib.rp_contacts_set_spins(self._address, w.ctypes.data, self.sim.N) != 0:
            raise MemoryError("ringplug could not set the spins")

    # -- the scheme and what the step does ----------------------------------
    @property
    def scheme(self) -> str:
        """How the law enters a step: ``"exact"`` (ghill's pair operator) or ``"force"``.

        Settable (``"auto"``: exact under ghill, force otherwise).  The exact scheme
        acts only under ``ghill``; with any other integrator the force is used.
        """
        return "exact" if self._c.params.scheme == _SCHEME_CODE["exact"] else "force"

    @scheme.setter
    def scheme(self, value: str) -> None:
        name = _resolve_scheme(self.sim, value, self.friction > 0.0)
        p = self._c.params
        p.scheme = _SCHEME_CODE[name]
        p.min_steps = _min_steps(name)
        if self._record is not None:   # what ringplug.restore re-creates
            self._record["scheme"] = name
            _write_record(self.sim)

    def effective_law(self, dt: float | None = None, phases: int = 16) -> EffectiveLaw | None:
        """Measure isolated head-on impacts with this simulation's integrator and step.

        Parameters
        ----------
        dt : float, optional
            Step (s); default ``sim.dt``.
        phases : int
            Touch phases measured (>= 1).

        Returns
        -------
        EffectiveLaw or None
            None for ias15 and bs (not measured: adaptive integrators, even when
            `contacts_step` fixes or caps their step at sim.dt), and for
            the Bridges law (not one restitution; `measure_restitution` measures it).
        """
        name = str(self.sim.integrator)
        if name in _ADAPTIVE_INTEGRATORS or self.eps_law == "bridges":
            return None
        step = abs(self.sim.dt) if dt is None else _positive_finite("dt", dt, "s")
        if self.calibrated:
            return measure_effective_law(name, step, self.eps_n, self.t_contact,
                                         scheme=self.scheme, phases=phases)
        p = self._c.params
        return measure_effective_law(name, step, None, None, k=p.k, c=p.c,
                                     masses=self._light_pair, scheme=self.scheme,
                                     phases=phases)

    @property
    def contact_time(self) -> float:
        """Sum over pairs and steps of the time spent in contact (s).

        ``"exact"`` scheme: from the closed-form flow; ``"force"``: dt for every
        sampled evaluation at which a pair's force is non-zero.  Its rate over
        the number of impacts is the mean contact duration.
        """
        return float(self._c.counters.contact_time)

    # -- counters ------------------------------------------------------------
    @property
    def impacts(self) -> int:
        """Total impacts counted so far (see the impact rule above)."""
        return int(self._c.counters.impacts)

    @property
    def overlapping(self) -> int:
        """Overlapping pairs at the last sampled evaluation."""
        return int(self._c.counters.overlapping)

    @property
    def max_overlap(self) -> float:
        """Largest overlap δ/min(R_i, R_j) seen at any force evaluation (dimensionless)."""
        return float(self._c.counters.max_overlap)

    @property
    def evaluations(self) -> int:
        """Force evaluations so far."""
        return int(self._c.counters.evaluations)

    @property
    def samples(self) -> int:
        """Sampled force evaluations so far (one per step)."""
        return int(self._c.counters.samples)

    @property
    def builds(self) -> int:
        """Neighbour-list builds so far."""
        return int(self._c.counters.builds)

    @property
    def fold(self) -> bool:
        """Whether ghill may run the exact operator's copy loop inside its first drift.

        True by default: when the acceleration update between ghill's first drift
        and the exact operator does nothing (gravity "none", no other REBOUNDx force),
        ghill gives each particle the operator's half kick and takes its wrapped copy
        right after drifting it (csrc/contact_copy.h): one pass over the particles
        fewer per step, the same bits.  False keeps the copy in the operator (for
        comparisons and benchmarks).
        """
        return bool(lib.rp_contacts_set_fold(self._address, -1))

    @fold.setter
    def fold(self, on: bool) -> None:
        lib.rp_contacts_set_fold(self._address, 1 if on else 0)

    @property
    def folded_copies(self) -> int:
        """Evaluations so far whose copy loop ghill's first drift ran."""
        return int(lib.rp_contacts_folded(self._address))

    @property
    def fold_rejection_from(self) -> int:
        """From how many particles on ghill's folded copy loop also runs the exact
        operator's free-flight rejection test of the list's pairs.

        With the copy folded (`fold`) and the list of the step known, ghill's first
        loop, which copies downwards, tests each block's rows right after copying
        them, while the bodies are still in the core's caches, instead of the
        operator's separate pass over them (csrc/contact_copy.h): the same tests,
        the same bits.  Default 0 (at any N): it costs no more instructions at
        N = 1432 and halves the test's time in the dense T1 patch (N = 14324,
        tau0 = 0.5).  A larger N than the simulation's: never.
        """
        return int(lib.rp_contacts_set_reject_from(self._address, -1))

    @fold_rejection_from.setter
    def fold_rejection_from(self, n: int) -> None:
        lib.rp_contacts_set_reject_from(self._address, _particle_count("fold_rejection_from", n))

    @property
    def folded_rejections(self) -> int:
        """Evaluations so far whose rejection test ghill's first loop ran."""
        return int(lib.rp_contacts_folded_rejections(self._address))

    @property
    def sweep_blocks_from(self) -> int:
        """From how many particles on the exact operator sweeps its pairs in blocks.

        The operator applies each pair's flow in turn, in list order and back
        (csrc/contact.c); a flow moves its two particles only, so the order matters
        only between pairs that share a particle.  From this N on the rows are cut
        into 32 blocks: each block's pairs whose partner lies within the next block
        move particles of these two blocks only, so the even blocks, then the odd
        ones run on all threads, and the remaining pairs (across the box's x faces
        in the cache order) after them on one; the backward sweep runs the same
        sequence in reverse.  The order is fixed by N and the touching pairs, never
        by the thread count or the rest of the neighbour list: 1, 2 or more threads,
        and a resumed run, give the same bits.  It differs from the list order, so
        the last bits differ from a run with a larger value wherever a particle has
        two contacts in a step.  Particles out of the cache order (``Patch.sort``)
        have most pairs outside the blocks: the sweeps are then about as serial as
        in the list order.  Default 8192.
        """
        return int(lib.rp_contacts_set_block_from(self._address, -1))

    @sweep_blocks_from.setter
    def sweep_blocks_from(self, n: int) -> None:
        lib.rp_contacts_set_block_from(self._address, _particle_count("sweep_blocks_from", n))

    @property
    def blocked_sweeps(self) -> int:
        """Steps so far whose exact-operator sweeps ran in blocks (`sweep_blocks_from`)."""
        return int(lib.rp_contacts_blocked_sweeps(self._address))

    @property
    def threaded_sweeps(self) -> int:
        """Of `blocked_sweeps`, the steps whose blocks ran on more than one thread.

        The blocks run on the threads when the previous step's sweeps went through
        256 list entries or more (a dense ring: ~1,500 per step at N = 14324,
        tau0 = 0.5), else on the calling thread, where a sparse ring's dozen entries
        cost less than the threads' barriers; the same bits either way.
        """
        return int(lib.rp_contacts_threaded_sweeps(self._address))

    def read_accumulators(self) -> ContactSums:
        """Return the sums since the last read and reset them to zero."""
        s = self._c.sums
        out = ContactSums(int(s.samples), float(s.Fz_cross), float(s.Fx_cross),
                          np.array(s.virial[:], dtype=float).reshape(3, 3))
        ctypes.memset(ctypes.addressof(s), 0, ctypes.sizeof(s))
        return out

    # -- checkpoints ----------------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        """Contact memory, counters and unread sums as arrays (for a checkpoint)."""
        n = lib.rp_contacts_memory(self._address, None, 0)
        pairs = np.zeros((n, 2), dtype=np.uint32)
        if n:
            lib.rp_contacts_memory(self._address, pairs.ctypes.data, n)
        c, s = self._c.counters, self._c.sums
        out = {}
        if self._c.params.eps_law or self.friction > 0.0:
            # the history entries' flags and per-pair states, in the order of pairs
            flags = np.zeros(n, dtype=np.uint8)
            st = np.zeros((n, _PAIR_STATE_DOUBLES))
            lib.rp_contacts_history(self._address, flags.ctypes.data, st.ctypes.data, n)
            out = {"pair_flags": flags, "pair_state": st}
        if self.friction > 0.0:
            out["spins"] = self.spins()
        return out | {
            "pairs": pairs,
            "counters_u64": np.array([c.impacts, c.overlapping, c.evaluations, c.samples,
                                      c.builds, c.last_step, c.have_sampled, c.memory_valid,
                                      s.samples], dtype=np.uint64),
            "counters_f64": np.array([c.max_overlap, s.Fz_cross, s.Fx_cross, *s.virial[:],
                                      c.contact_time], dtype=float),
        }

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore what `get_state` returned (after reloading the simulation).

        Raises
        ------
        ValueError
            A key missing, an array of the wrong shape or type, pairs that are not
            distinct index pairs i < j of this simulation's particles, or a history
            or spins that do not fit them.  Everything is checked before anything
            is written, so a refused state leaves the handle as it was.
        """
        try:
            raw_pairs = np.asarray(state["pairs"])
            u = np.asarray(state["counters_u64"])
            f = np.asarray(state["counters_f64"], dtype=float)
        except KeyError as e:
            raise ValueError(f"contact state lacks {e.args[0]!r}") from None
        except (TypeError, ValueError):
            raise ValueError("contact state arrays must be numeric") from None
        # 12 entries: a checkpoint written before contact_time existed
        if u.shape != (9,) or f.shape not in ((12,), (13,)):
            raise ValueError(f"contact state arrays have the wrong shape: counters_u64 "
                             f"{u.shape} (needs (9,)), counters_f64 {f.shape} (needs (13,))")
        if not (np.issubdtype(u.dtype, np.integer) and np.all(u >= 0)):
            raise ValueError("contact state counters_u64 must be integers >= 0")
        N = self.sim.N
        if raw_pairs.size == 0:
            pairs = np.zeros((0, 2), dtype=np.uint32)
        elif (raw_pairs.ndim != 2 or raw_pairs.shape[1] != 2
              or not np.issubdtype(raw_pairs.dtype, np.integer)):
            raise ValueError(f"contact state pairs must be integer index pairs of shape (n, 2), "
                             f"got {raw_pairs.dtype} of shape {raw_pairs.shape}")
        else:
            i, j = raw_pairs[:, 0].astype(np.int64), raw_pairs[:, 1].astype(np.int64)
            bad = np.flatnonzero(~((i >= 0) & (i < j) & (j < N)))
            if bad.size:
                k = int(bad[0])
                raise ValueError(f"contact state pair {k} is ({int(i[k])}, {int(j[k])}): "
                                 f"pairs must be i < j in 0..{N - 1}")
            if len(np.unique(i * N + j)) != len(i):
                raise ValueError("contact state has the same pair twice")
            pairs = np.ascontiguousarray(raw_pairs, dtype=np.uint32)
        memory_valid = bool(u[7])
        history = self._c.params.eps_law or self.friction > 0.0
        if history:
            try:
                flags = np.ascontiguousarray(state["pair_flags"], dtype=np.uint8)
                st = np.ascontiguousarray(state["pair_state"], dtype=float)
            except KeyError as e:
                raise ValueError(f"contact state lacks {e.args[0]!r} (Bridges restitution "
                                 "or friction)") from None
            if flags.shape != (len(pairs),) or st.shape != (len(pairs), _PAIR_STATE_DOUBLES):
                raise ValueError("contact history arrays have the wrong shape")
            if len(pairs) and not memory_valid:
                raise ValueError("contact history does not match its pairs")
        if self.friction > 0.0:
            if "spins" not in state:
                raise ValueError("contact state lacks 'spins' (friction)")
            spins = np.asarray(state["spins"], dtype=float)
            if spins.shape != (N, 3) or not np.all(np.isfinite(spins)):
                raise ValueError(f"spins must be finite, of shape ({N}, 3), got shape "
                                 f"{spins.shape}")
        c, s = self._c.counters, self._c.sums
        (c.impacts, c.overlapping, c.evaluations, c.samples, c.builds, c.last_step,
         c.have_sampled, c.memory_valid, s.samples) = (int(x) for x in u)
        c.max_overlap, s.Fz_cross, s.Fx_cross = float(f[0]), float(f[1]), float(f[2])
        s.virial[:] = [float(x) for x in f[3:12]]
        c.contact_time = float(f[12]) if f.shape == (13,) else 0.0
        if c.memory_valid:
            if lib.rp_contacts_set_memory(self._address, pairs.ctypes.data, len(pairs), N) != 0:
                raise MemoryError("ringplug could not restore the contact memory")
        if history and len(pairs) and lib.rp_contacts_set_history(
                self._address, flags.ctypes.data, st.ctypes.data, len(pairs)) != 0:
            raise ValueError("contact history does not match its pairs")
        if self.friction > 0.0:
            self.set_spins(spins)

    def __repr__(self) -> str:
        if not self._ref.alive():
            return "<ringplug.Contacts (stale: the contact force was removed)>"
        eps = self.eps_n if isinstance(self.eps_n, str) else f"{self.eps_n:.4g}"
        return (f"<ringplug.Contacts eps_n={eps} t_contact={self.t_contact:.4g} s "
                f"scheme={self.scheme!r} "
                f"zeta={self.damping_ratio:.4g} impacts={self.impacts} "
                f"overlapping={self.overlapping} max_overlap={self.max_overlap:.3g}>")


def _resolve_scheme(sim: rebound.Simulation, scheme: object, friction: bool = False) -> str:
    if not isinstance(scheme, str):
        raise TypeError(f"scheme must be a str ({', '.join(SCHEMES)}), got "
                        f"{type(scheme).__name__}")
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    ghill = str(sim.integrator) == "ghill"
    if friction:
        if scheme == "exact":
            raise ValueError("friction > 0 needs scheme 'force' (or 'auto'): the exact pair "
                             "operator is exact for the normal motion only, and a tangential "
                             "spring with spins inside it would not be")
        return "force"
    if scheme == "auto":
        return "exact" if ghill else "force"
    if scheme == "exact" and not ghill:
        raise ValueError(f"scheme 'exact' needs the ghill integrator, not {str(sim.integrator)!r}; "
                         "use scheme='force' (or 'auto')")
    return scheme


def check_restitution_law(eps_n: object, eps_v_c: object = BRIDGES_V_C,
                          eps_p: object = BRIDGES_P) -> tuple[float | str, float, float]:
    """Check a restitution law: a number in (0, 1] or ``"bridges"`` with its v_c and p.

    Parameters
    ----------
    eps_n : float or "bridges"
        Constant normal restitution in (0, 1], or the velocity-dependent law
        ε(v_n) = min(1, (v_n/eps_v_c)^(−eps_p)) of Bridges et al. (1984).
    eps_v_c : float
        Scale speed of the law (m/s), finite and > 0 (Bridges: 7.7e-5 m/s = 0.0077 cm/s).
    eps_p : float
        Exponent of the law, finite and >= 0 (Bridges: 0.234).

    Returns
    -------
    (eps_n, eps_v_c, eps_p)
        Normalised: a float or ``"bridges"``, and two floats.
    """
    if isinstance(eps_n, str):
        if eps_n != "bridges":
            raise TypeError(f"eps_n must be a real number in (0, 1] or the string 'bridges', "
                            f"got {checks.describe(eps_n)}")
        e: float | str = "bridges"
    else:
        e = checks.in_range("eps_n", eps_n, 0.0, 1.0, lo_open=True)
    v_c = checks.positive("eps_v_c", eps_v_c, "m/s")
    p = checks.nonnegative("eps_p", eps_p)
    if not math.isfinite(p):
        raise ValueError(f"eps_p must be finite and >= 0, got {eps_p!r}")
    return e, v_c, p


def bridges_restitution(v_n: float | np.ndarray, eps_v_c: float = BRIDGES_V_C,
                        eps_p: float = BRIDGES_P) -> float | np.ndarray:
    """Bridges et al. (1984): ε(v_n) = min(1, (v_n/eps_v_c)^(−eps_p)), v_n in m/s."""
    v = np.abs(np.asarray(v_n, dtype=float))
    with np.errstate(divide="ignore"):
        out = np.minimum(1.0, (np.maximum(v, 1e-300) / eps_v_c) ** (-eps_p))
    return float(out) if out.ndim == 0 else out


def contacts_step(sim: rebound.Simulation, t_contact: float) -> None:
    """Give REBOUND's adaptive integrators a step that contacts can live with.

    IAS15 and BS choose their step from the smoothness of the forces: between
    impacts it grows past a contact's duration (the Hill terms alone allow a good
    fraction of an orbit), and the next touching pair passes through each other
    (measured: a 40 m box of 60 particles under either, within 1600 s).  So IAS15
    gets its fixed-step mode (``epsilon = 0``: every step is ``sim.dt``, which
    REBOUNDx's operators also need) and BS its largest step ``max_dt = |sim.dt|``
    (it still shortens the step, near impacts to ~1e-3 s; it cannot be held at a fixed
    one: with ``min_dt = max_dt`` it rejects the step over and over and ``sim.t`` stops,
    so ``Patch.steps`` steps BS to each step's time instead).  IAS15's ``min_dt``, if 0, becomes
    ``t_contact``/1000 for the case that adaptive mode is switched on again: the
    dashpot force jumps from 0 to -c v_n at touch, which IAS15's error estimate sees
    at any step size, and it would shrink the step to ~1e-30 s.  Other integrators
    are left alone.  Called by `add_contacts` (and so by every `ringplug.Patch`).

    Parameters
    ----------
    sim : rebound.Simulation
    t_contact : float
        The contact duration (s).
    """
    name = str(sim.integrator)
    if name == "ias15":
        sim.integrator.epsilon = 0.0
        if sim.integrator.min_dt == 0.0:
            sim.integrator.min_dt = IAS15_MIN_DT_PER_CONTACT * t_contact
    elif name == "bs":
        sim.integrator.max_dt = abs(sim.dt)


def _min_steps(scheme: str) -> float:
    return EXACT_MIN_STEPS_PER_CONTACT if scheme == "exact" else HARD_MIN_STEPS_PER_CONTACT


def default_skin_per_radius(sim: rebound.Simulation, r: np.ndarray) -> float:
    """The Verlet skin `add_contacts` gives, per largest radius.

    Parameters
    ----------
    sim : rebound.Simulation
        The simulation (its boundary and box).
    r : numpy.ndarray
        The particles' radii (m).

    Returns
    -------
    float
        `SKIN_PER_RADIUS_SPARSE` (1.0) where the particles cover at most
        `SKIN_SPARSE_TAU` (0.1) of a periodic or shear box's x-y area (the optical depth
        sum(pi r^2) / (Lx Ly)), `SKIN_PER_RADIUS` (0.5) from `SKIN_DENSE_TAU` (0.2) on
        and outside such boxes, linear in between.
    """
    if sim.boundary not in ("periodic", "shear") or not r.size:
        return SKIN_PER_RADIUS
    area = sim.root_size**2 * sim.N_root_x * sim.N_root_y
    tau = float(np.sum(np.pi * np.asarray(r, dtype=float) ** 2)) / area if area > 0 else 0.0
    if not tau > SKIN_SPARSE_TAU:
        return SKIN_PER_RADIUS_SPARSE
    if tau >= SKIN_DENSE_TAU:
        return SKIN_PER_RADIUS
    w = (tau - SKIN_SPARSE_TAU) / (SKIN_DENSE_TAU - SKIN_SPARSE_TAU)
    return SKIN_PER_RADIUS_SPARSE + w * (SKIN_PER_RADIUS - SKIN_PER_RADIUS_SPARSE)


def add_contacts(sim: rebound.Simulation, eps_n: float | str | None,
                 t_contact: float | None = None,
                 k: float | None = None, c: float | None = None,
                 min_impact_speed: float = 0.0, scheme: str = "auto",
                 eps_v_c: float = BRIDGES_V_C, eps_p: float = BRIDGES_P,
                 friction: float = 0.0, eps_t: float = DEFAULT_EPS_T,
                 _measure: bool = True) -> Contacts:
    """Add linear spring-dashpot contacts between all particles of ``sim``.

    The force is a velocity-dependent REBOUNDx force in C: it works with
    ringplug's ``ghill`` and ``rk4`` integrators and with REBOUND's own, with
    boundary ``"none"``, ``"open"``, ``"periodic"`` and ``"shear"`` (any shear rate
    Ψ, read from ``sim.OMEGA`` as ringplug.attach sets it), with or without
    REBOUND self-gravity, and composes with other REBOUNDx effects.  It replaces
    REBOUND's collision search, which must be off.

    Parameters
    ----------
    sim : rebound.Simulation
        The simulation, SI units (m, kg, s).  Every particle needs a radius > 0 (m)
        and a mass > 0 (kg); ``sim.collision`` must be ``"none"``.
    eps_n : float, "bridges" or None
        Normal coefficient of restitution of a head-on impact, in (0, 1].  The
        damping is calibrated so that the *measured* restitution of the clipped law
        equals it for every pair, whatever the masses.  None only with ``k`` and ``c``.
        ``"bridges"``: the velocity-dependent ε(v_n) = min(1, (v_n/eps_v_c)^(−eps_p))
        of Bridges et al. (1984); each contact's damping is chosen at its onset from
        its normal approach speed v_n and kept, with the pair, in the contact
        history (checkpointed), and every contact still lasts ``t_contact``
        (docs/particles.md).
    eps_v_c, eps_p : float
        The law's scale speed (m/s, > 0; default 7.7e-5 = 0.0077 cm/s) and exponent
        (>= 0; default 0.234), with ``eps_n="bridges"`` only.
    friction : float
        Coulomb friction coefficient μ >= 0 of a tangential spring-dashpot; 0 (the
        default) turns friction and spins off.  With μ > 0 ringplug integrates each
        particle's spin (`Contacts.spins`, rad/s in the rotating frame, checkpointed);
        needs the calibrated law, the ``ghill`` integrator and the ``"force"`` scheme
        (``"auto"`` chooses it).
    eps_t : float
        Tangential restitution in (0, 1] of a sticking contact: the contact point's
        tangential velocity comes out reversed and multiplied by ``eps_t`` (default
        0.5); with ``friction`` only.
    t_contact : float, optional
        Duration of a head-on contact (s), from touch to the end of the force; the
        same for every pair.  Default: 1/1000 of the orbital period 2π/Ω of the Hill
        terms attached by `ringplug.attach` (32.3 s for Saturn at 100,000 km, 12.9
        steps of the paper's 2.5 s).  The paper takes its spring constant "following
        Salo (1995)", with "puffy" particles whose contacts last much longer than
        real ones, and gives no number; Salo's soft-sphere runs fix the impact
        duration as a small fraction of the orbital period instead of using the
        stiffness of ice.  A thousandth of an orbit keeps contacts short compared
        with the orbital and the collisional time scales (the ring sees near-
        instantaneous impacts), keeps overlaps at typical impact speeds (mm/s to
        cm/s) at millimetres to centimetres on metre-sized particles, and spans
        ≳ 10 steps at the paper's step.  Without Hill terms give it explicitly.
    k, c : float, optional
        A fixed spring constant (N/m, > 0) and dashpot constant (kg/s, ≥ 0) for
        every pair, instead of ``t_contact`` and the calibration; give both, with
        ``eps_n=None``.  Restitution and duration then depend on each pair's
        reduced mass (see `Contacts.pair_law`).
    min_impact_speed : float
        Impacts with a smaller normal approach speed (m/s) are not counted (they
        still exert forces); 0 counts every new contact.
    scheme : str
        How the law enters a step.  ``"exact"``: under ``ghill``, an exact
        pair-contact operator between its two half kicks (the closed-form flow of
        each touching pair's normal motion under the clipped law, conjugated by free
        flight), so an isolated impact has the calibrated restitution and duration
        at any step and touch phase; pairs are composed in a symmetric order.
        ``"force"``: the law as an acceleration, like any other force (the only
        choice for other integrators; ghill's behaviour before the exact scheme).
        ``"auto"`` (default): exact under ghill, force otherwise.  Settable later
        (`Contacts.scheme`).

    Returns
    -------
    Contacts
        Counters, the law, and the pressure/stress sums.

    Raises
    ------
    TypeError
        Arguments of the wrong type.
    ValueError
        ``scheme`` unknown, or ``"exact"`` without ghill.
    ValueError
        ``eps_n`` outside (0, 1]; ``t_contact`` negative, zero or not finite;
        ``k``/``c`` given with ``t_contact`` or ``eps_n``, or one without the other;
        particles with radius or mass ≤ 0 or not finite; ``sim.collision`` not
        ``"none"``; contacts already added; no default ``t_contact`` (no Hill
        terms); a step longer than t_contact/3 (force scheme) or than t_contact
        (exact scheme); a periodic box smaller than three contact ranges (four
        along y in a shear box).  Raising ``sim.dt`` beyond these limits later
        stops the integration with a REBOUND error instead.

    Notes
    -----
    Effective law: with a fixed-step integrator, `add_contacts` integrates 16
    isolated head-on impacts (touches spread over a step) with the simulation's
    integrator, scheme and ``sim.dt`` and stores the measured restitution and
    duration as `Contacts.effective`; it warns if either is off by more than
    `EFFECTIVE_LAW_TOLERANCE` (1 %), naming a shorter step at which the same
    impacts were measured within it (for the default contact with ε_n = 0.1 under
    ghill's force scheme, the one friction has: 0.15 s); not measured (``effective`` None) above
    2000 steps per contact, where every scheme is within 0.1 %.  The exact scheme
    is exact there (to round-off).  For the force scheme the calibration is exact for a resolved
    contact only; a finite step adds an error that depends on the integrator and
    on where in a step the touch falls (the dashpot force jumps at touch).
    Measured for isolated head-on impacts with the force scheme at dt = 2.5 s,
    averaged over 16 touch phases (mean ± scatter of ε/ε_n − 1):

    ==================  =============  =============  =============
    steps per contact   13 (default)   40             100
    ==================  =============  =============  =============
    ghill, ε_n = 0.1    −0.14 ± 0.11   −0.045 ± 0.03  −0.018 ± 0.01
    ghill, ε_n = 0.5    −0.018 ± 0.03  −0.006 ± 0.01  −0.002 ± 0.004
    rk4, ε_n = 0.1      +0.011 ± 0.06  +0.004 ± 0.02  +0.001 ± 0.008
    rk4, ε_n = 0.5      +0.003 ± 0.02  +0.001 ± 0.006 +0.000 ± 0.002
    ==================  =============  =============  =============

    (ghill and leapfrog alike: their one force evaluation per step sees the
    velocity before the kick, a first-order lag of the dashpot).  Lengthen
    ``t_contact`` or use ``rk4`` when the restitution of individual impacts
    matters at that level.

    Under ``sim.integrator = "ias15"`` or ``"bs"`` the step is set up for contacts
    (`contacts_step`): IAS15 steps at ``sim.dt`` (``epsilon = 0``), BS at most at
    ``sim.dt`` (``max_dt``); left adaptive, their step grew past a contact between
    impacts and particles passed through each other.  ``sim.dt`` is then checked
    against t_contact as for the other integrators.

    Warns
    -----
    RuntimeWarning
        If the measured restitution or duration at the step of set-up is off by
        more than 1 %; with the force scheme, if a step resolves a contact in fewer
        than 10 steps (also warned by the C side, once, if ``sim.dt`` is later
        raised so).
    """
    checks.instance("sim", sim, rebound.Simulation, "a rebound.Simulation")
    refuse_non_si_gravity(sim, "add_contacts", sim.gravity != "none")
    refuse_own_additional_forces(sim)
    bridges = isinstance(eps_n, str)
    if bridges or eps_v_c != BRIDGES_V_C or eps_p != BRIDGES_P:
        eps_n, eps_v_c, eps_p = check_restitution_law(eps_n, eps_v_c, eps_p)
    mu = checks.nonnegative("friction", friction)
    if not math.isfinite(mu):
        raise ValueError(f"friction must be finite and >= 0, got {friction!r}")
    e_t = checks.in_range("eps_t", eps_t, 0.0, 1.0, lo_open=True)
    if mu > 0.0 and str(sim.integrator) != "ghill":
        raise ValueError(f"friction > 0 needs the ghill integrator, not "
                         f"{str(sim.integrator)!r}: spins are integrated in ghill's kick, and "
                         "other integrators evaluate the force several times per step")
    if sim.collision != "none":
        raise ValueError(
            f"sim.collision is {sim.collision!r}; ringplug's contacts replace REBOUND's "
            "collision search: set sim.collision = 'none'"
        )
    fixed = k is not None or c is not None
    if fixed:
        if k is None or c is None:
            raise ValueError(f"give k (N/m) and c (kg/s) together, got k={k!r}, c={c!r}")
        if t_contact is not None:
            raise ValueError(
                f"give either t_contact (with the calibration) or k and c, not both: "
                f"t_contact={t_contact!r}, k={k!r}, c={c!r}"
            )
        if eps_n is not None:
            raise ValueError(
                f"with fixed k and c the restitution follows from them: pass eps_n=None, "
                f"got eps_n={eps_n!r}"
            )
        if mu > 0.0:
            raise ValueError("friction > 0 needs the calibrated law (eps_n and t_contact), "
                             "not fixed k and c")
        k_v = _positive_finite("k", k, "N/m")
        c_v = _real("c", c, "kg/s")
        if not (math.isfinite(c_v) and c_v >= 0.0):
            raise ValueError(f"c must be finite and >= 0 kg/s, got {c_v!r}")
    else:
        if eps_n is None:
            raise ValueError("eps_n is required (in (0, 1] or 'bridges') unless k and c "
                             "are given")
        e = 1.0 if bridges else _real("eps_n", eps_n, "dimensionless")
        if not (0.0 < e <= 1.0):
            raise ValueError(f"eps_n must be in (0, 1] or 'bridges', got {e!r}")
        if t_contact is not None:
            tc = _real("t_contact", t_contact, "s")
            if not (math.isfinite(tc) and tc > 0.0):
                raise ValueError(f"t_contact must be finite and > 0 s, got {tc!r}")
    scheme_name = _resolve_scheme(sim, scheme, mu > 0.0)
    vmin = _real("min_impact_speed", min_impact_speed, "m/s")
    if not (math.isfinite(vmin) and vmin >= 0.0):
        raise ValueError(f"min_impact_speed must be finite and >= 0 m/s, got {vmin!r}")

    m, r = _particle_masses_radii(sim)
    for name, arr, unit in (("radius", r, "m"), ("mass", m, "kg")):
        bad = np.flatnonzero(~(np.isfinite(arr) & (arr > 0.0)))
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"particle {i} has {name} {float(arr[i])!r} {unit}; contacts "
                             f"need every particle's {name} finite and > 0")
    rebx = getattr(sim, "_extras_ref", None)
    if rebx is not None:
        try:
            rebx.get_force(_FORCE_NAME)
        except AttributeError:
            pass
        else:
            raise ValueError("contacts are already attached to this simulation")

    # The law.
    mean_mass = float(m.mean()) if m.size else 1.0
    if fixed:
        # ε and duration of the lightest pair: the shortest contact for the dt check
        light = np.sort(m)[:2] if m.size >= 2 else np.array([mean_mass, mean_mass])
        ms = light[0] * light[1] / (light[0] + light[1])
        light_pair = (float(light[0]), float(light[1]))
        zeta = c_v / (2.0 * math.sqrt(k_v * ms))
        eps_v, tau = clipped_dashpot_impact(zeta)
        tc = tau / math.sqrt(k_v / ms)
        params = _CParams(omega0=0.0, zeta=zeta, k=k_v, c=c_v, t_contact=tc)
    else:
        light_pair = (1.0, 1.0)
        eps_v = e
        if t_contact is None:
            Omega = attached_omega(sim)
            if Omega is None or not (Omega > 0.0):
                raise ValueError(
                    "t_contact has no default without Hill terms (ringplug.attach): give "
                    "t_contact (s) or k and c"
                )
            tc = T_CONTACT_PER_ORBIT * 2.0 * math.pi / Omega
        zeta = damping_ratio_for_restitution(eps_v)
        tau = clipped_dashpot_impact(zeta)[1]
        params = _CParams(omega0=tau / tc, zeta=zeta, k=0.0, c=0.0, t_contact=tc)
        if bridges:   # the calibration is per contact; omega0, zeta: an elastic one
            params.eps_law = _EPS_LAW["bridges"]
            params.eps_v_c, params.eps_p = eps_v_c, eps_p
        params.mu, params.eps_t = mu, e_t
    params.min_impact_speed = vmin
    rmax = float(r.max()) if r.size else 0.0
    params.skin = default_skin_per_radius(sim, r) * rmax

    # The step: ias15 and bs step at most sim.dt once contacts_step below sets them up,
    # so sim.dt is checked against the contact as for the fixed-step integrators.
    adaptive = str(sim.integrator) in _ADAPTIVE_INTEGRATORS
    params.check_dt = 1
    params.scheme = _SCHEME_CODE[scheme_name]
    params.min_steps = _min_steps(scheme_name)
    dt = abs(sim.dt)
    if dt > 0.0:
        steps = tc / dt
        if steps < params.min_steps:
            raise ValueError(
                f"sim.dt = {dt:g} s resolves a contact of t_contact = {tc:g} s in {steps:.3g} "
                f"steps; at least {params.min_steps:g} are needed with the {scheme_name!r} "
                "scheme: shorten the step or lengthen t_contact"
            )
        if scheme_name == "force" and steps < MIN_STEPS_PER_CONTACT:
            warnings.warn(
                f"sim.dt = {dt:g} s resolves a contact of t_contact = {tc:g} s in only "
                f"{steps:.3g} steps (fewer than {MIN_STEPS_PER_CONTACT:g}): restitution and "
                "overlaps will be off", RuntimeWarning, stacklevel=2)
            params.dt_warned = 1

    # The box.
    if sim.boundary in ("periodic", "shear") and rmax > 0.0:
        L = sim.root_size * np.array([sim.N_root_x, sim.N_root_y, sim.N_root_z], dtype=float)
        reach = 2.0 * rmax + params.skin
        need = np.array([3.0, 4.0 if sim.boundary == "shear" else 3.0, 3.0]) * reach
        if np.any(L < need):
            raise ValueError(
                f"the periodic box ({L[0]:g} x {L[1]:g} x {L[2]:g} m) is too small for "
                f"contacts of range {reach:g} m (2 x largest radius + skin): sides of at "
                f"least {need[0]:g} x {need[1]:g} x {need[2]:g} m are needed"
            )

    contacts_step(sim, tc)
    rebx = extras_for(sim)
    force = rebx.create_force(_FORCE_NAME)
    address = lib.rp_contacts_setup(ctypes.addressof(rebx), ctypes.addressof(force),
                                    ctypes.byref(params))
    if not address:
        raise MemoryError("ringplug could not set up the contact force")
    rebx.add_force(force)
    record = {  # for ringplug.restore
        "eps_n": None if fixed else ("bridges" if bridges else eps_v),
        "t_contact": None if fixed else tc,
        "k": k_v if fixed else None, "c": c_v if fixed else None,
        "min_impact_speed": vmin, "skin": params.skin, "scheme": scheme_name}
    if bridges:
        record.update(eps_v_c=eps_v_c, eps_p=eps_p)
    if mu > 0.0:
        record.update(friction=mu, eps_t=e_t)
    if _measure:   # not for the probe impacts of measure_effective_law
        record_effect(sim, "contacts", record)
    contacts = Contacts(sim, rebx, force, address, "bridges" if bridges else eps_v, tc, zeta,
                        not fixed, mean_mass, light_pair)
    contacts._record = record if _measure else None
    if mu > 0.0:   # zero spins (synchronous rotation), before the first step
        zeros = np.zeros((max(sim.N, 1), 3))   # kept alive across the call (.ctypes.data
        if lib.rp_contacts_set_spins(address, zeros.ctypes.data, sim.N) != 0:   # is a bare int)
            raise MemoryError("ringplug could not set up the spins")
    if (_measure and not bridges and not adaptive and dt > 0.0
            and tc / dt <= EFFECTIVE_LAW_MAX_STEPS):
        contacts.effective = eff = contacts.effective_law()
        if eff is not None and (abs(eff.eps_error) > EFFECTIVE_LAW_TOLERANCE
                                or abs(eff.duration_error) > EFFECTIVE_LAW_TOLERANCE):
            found = _step_within_tolerance(contacts, dt, eff)
            options = ["shorten the step"]
            if found is not None:
                shorter, there = found
                options[0] += (f": at sim.dt = {shorter:g} s these impacts are within it "
                               f"(restitution {there.eps_error:+.2%}, duration "
                               f"{there.duration_error:+.2%})")
            options.append("lengthen t_contact")
            if mu == 0.0 and eff.scheme == "force":
                options.append("use ghill's exact scheme")
            advice = ", ".join(options[:-1]) + " or " + options[-1]
            if mu > 0.0:   # friction has the force scheme only (_resolve_scheme)
                advice += " (friction needs the 'force' scheme)"
            warnings.warn(
                f"at sim.dt = {dt:g} s the {eff.integrator!r} integrator ({eff.scheme!r} "
                f"scheme) gives isolated impacts a restitution of {eff.eps_mean:.4g} "
                f"(+-{eff.eps_spread:.2g} over touch phases; {eff.eps_error:+.1%}) and a "
                f"duration of {eff.duration_mean:.4g} s ({eff.duration_error:+.1%}) instead "
                f"of {eff.eps_nominal:.4g} and {eff.t_contact_nominal:.4g} s (tolerance "
                f"{EFFECTIVE_LAW_TOLERANCE:.0%}): {advice}", RuntimeWarning,
                stacklevel=2)
    return contacts


def _step_within_tolerance(contacts: Contacts, dt: float,
                           eff: EffectiveLaw) -> tuple[float, EffectiveLaw] | None:
    """A step (s, two significant digits) at which isolated impacts meet
    `EFFECTIVE_LAW_TOLERANCE`, and what was measured there; None if none was found
    within `EFFECTIVE_LAW_MAX_STEPS` steps per contact.

    The force scheme's errors fall about in proportion to the step (first order:
    -14 %, -5.9 %, -2.9 %, -1.5 % at 2.5, 1.25, 0.625, 0.3125 s for the default
    contact), so each try aims at 0.9 of the tolerance from the last measurement,
    and the step is taken only once measured.
    """
    def worst(e: EffectiveLaw) -> float:
        return max(abs(e.eps_error), abs(e.duration_error))

    h, e = dt, eff
    for _ in range(8):
        h *= min(0.9, 0.9 * EFFECTIVE_LAW_TOLERANCE / max(worst(e), 1e-300))
        digit = 10.0 ** (math.floor(math.log10(h)) - 1)
        h = round(math.floor(h / digit) * digit, -int(math.floor(math.log10(digit))))
        if h <= 0.0 or eff.t_contact_nominal / h > EFFECTIVE_LAW_MAX_STEPS:
            return None
        e = contacts.effective_law(h)
        if e is None:
            return None
        if worst(e) <= EFFECTIVE_LAW_TOLERANCE:
            return h, e
    return None

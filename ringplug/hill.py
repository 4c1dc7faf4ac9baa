"""Attach the generalised Hill equations to a REBOUND simulation.

Three ways to evolve a patch (the C side is ``csrc/hill.c``):

``"ghill"``
    ringplug's REBOUND integrator: drift–kick–drift whose drift is the exact flow
    of the unforced Hill equations, one force evaluation per step.
``"rk4"``
    classical RK4 on the full equations (REBOUND integrator ``"ghill_rk4"``), the
    reference study's scheme, four force evaluations per step.
any REBOUND integrator name (``"ias15"``, ``"leapfrog"``, ...)
    that integrator, with the Hill terms added as a velocity-dependent REBOUNDx
    force written in C, so it composes with every other REBOUNDx effect.

In every case ``sim.OMEGA`` is set to −2Ψ/3 so that REBOUND's shear-periodic
boundary and ghost boxes (which assume the Keplerian rate 1.5·OMEGA) shift
re-entering particles by the generalised shear rate Ψ.
"""

from __future__ import annotations

import ctypes

import rebound

from ._lib import (
    lib,
    reboundx,  # loaded after ringplug's C library (see _lib.py)
)
from .body import Frequencies

__all__ = ["attach", "HillTerms", "extras_for"]

_HILL_FORCE_NAME = "ringplug_hill"
_ALLOWED_BOUNDARIES = ("none", "open", "shear")
_OWN_INTEGRATORS = {"ghill": "ghill", "rk4": "ghill_rk4"}


class _CHill(ctypes.Structure):
    _fields_ = [("Omega", ctypes.c_double), ("kappa", ctypes.c_double), ("nu2", ctypes.c_double)]


def extras_for(sim: rebound.Simulation) -> reboundx.Extras:
    """The REBOUNDx `Extras` of ``sim``, attaching one if there is none yet.

    ringplug's C forces are REBOUNDx forces, so they compose with whatever other
    REBOUNDx effects the user adds (before or after).

    Raises
    ------
    ValueError
        If ``sim.additional_forces`` is set by something other than REBOUNDx:
        REBOUNDx would silently replace it.
    """
    rebx = getattr(sim, "_extras_ref", None)
    if rebx is not None:
        return rebx
    if sim.extras:
        raise ValueError(
            "sim has REBOUNDx extras attached from C that ringplug cannot reach; "
            "attach REBOUNDx from Python (reboundx.Extras(sim)) before ringplug"
        )
    if ctypes.cast(sim._additional_forces, ctypes.c_void_p).value:
        raise ValueError(
            "sim.additional_forces is already set; REBOUNDx (which carries ringplug's "
            "forces) would replace it: add that force through REBOUNDx instead"
        )
    return reboundx.Extras(sim)


class HillTerms:
    """Handle on the Hill equations attached to a simulation.

    Attributes
    ----------
    sim : rebound.Simulation
        The simulation.
    integrator : str
        The REBOUND integrator name in use (``"ghill"``, ``"ghill_rk4"``, ...).
    """

    def __init__(self, sim: rebound.Simulation, integrator: str, force: object | None,
                 c_hill: _CHill) -> None:
        self.sim = sim
        self.integrator = integrator
        self._force = force
        self._c = c_hill

    @property
    def frequencies(self) -> Frequencies:
        """The Ω, κ, ν² the equations use now (rad/s, rad²/s²)."""
        return Frequencies(self._c.Omega, self._c.kappa, nu2=self._c.nu2)

    @frequencies.setter
    def frequencies(self, freqs: Frequencies) -> None:
        if not isinstance(freqs, Frequencies):
            raise TypeError(f"freqs must be a ringplug.Frequencies, got {type(freqs).__name__}")
        self._c.Omega, self._c.kappa, self._c.nu2 = freqs.Omega, freqs.kappa, freqs.nu2
        self.sim.OMEGA = -2.0 * freqs.Psi / 3.0

    def __repr__(self) -> str:
        f = self.frequencies
        return (f"<ringplug.HillTerms integrator={self.integrator!r} Omega={f.Omega:.6g} "
                f"kappa={f.kappa:.6g} nu2={f.nu2:.6g} Psi={f.Psi:.6g}>")


def _hill_force(rebx: reboundx.Extras) -> object | None:
    try:
        return rebx.get_force(_HILL_FORCE_NAME)
    except AttributeError:
        return None


def attach(sim: rebound.Simulation, freqs: Frequencies, integrator: str = "ghill") -> HillTerms:
    """Make ``sim`` evolve under the generalised Hill equations.

    Parameters
    ----------
    sim : rebound.Simulation
        The patch.  Its boundary must be ``"shear"`` (the shearing sheet),
        ``"none"`` or ``"open"``.  Positions in m, velocities in m/s, time in s.
    freqs : Frequencies
        Ω, κ, ν of the central body at the guiding centre (rad/s).
    integrator : str
        ``"ghill"`` (default), ``"rk4"``, or any REBOUND integrator name, which
        then gets the Hill terms as a REBOUNDx force.

    Returns
    -------
    HillTerms
        Handle whose ``frequencies`` can be read and changed later.

    Raises
    ------
    TypeError
        Wrong argument types.
    ValueError
        An unsupported boundary, an unknown integrator, or Hill terms already
        attached; nothing on ``sim`` is changed in that case.
    """
    if not isinstance(sim, rebound.Simulation):
        raise TypeError(f"sim must be a rebound.Simulation, got {type(sim).__name__}")
    if not isinstance(freqs, Frequencies):
        raise TypeError(f"freqs must be a ringplug.Frequencies, got {type(freqs).__name__}")
    if not isinstance(integrator, str):
        raise TypeError(f"integrator must be a str, got {type(integrator).__name__}")
    if sim.boundary not in _ALLOWED_BOUNDARIES:
        raise ValueError(
            f"sim.boundary is {sim.boundary!r}; the Hill equations need one of "
            f"{', '.join(_ALLOWED_BOUNDARIES)} (a plain periodic box has no shear)"
        )
    name = _OWN_INTEGRATORS.get(integrator, integrator)
    if name.startswith("ghill") and integrator not in _OWN_INTEGRATORS:
        raise ValueError(f"use integrator='ghill' or 'rk4', not {integrator!r}")
    known = _registered_integrators()
    if name not in known:
        raise ValueError(f"integrator {integrator!r} is not known; use 'ghill', 'rk4' or one of "
                         f"{', '.join(n for n in known if not n.startswith('ghill'))}")
    # Selecting ringplug's integrator again (e.g. on a simulation reloaded from a
    # file) only resets its state; a second Hill force would count the terms twice.
    rebx = getattr(sim, "_extras_ref", None)
    if rebx is not None and _hill_force(rebx) is not None:
        raise ValueError("the Hill equations are already attached to this simulation "
                         "(as a REBOUNDx force)")

    if name in _OWN_INTEGRATORS.values():
        sim.integrator = name
        state = sim.integrator.state
        c_hill = _CHill.from_address(state)  # rp_hill is the first member of the state
        force = None
    else:
        rebx = extras_for(sim)
        force = rebx.create_force(_HILL_FORCE_NAME)
        addr = lib.rp_hill_force_setup(ctypes.addressof(rebx), ctypes.addressof(force),
                                       freqs.Omega, freqs.kappa, freqs.nu2)
        if not addr:
            raise MemoryError("ringplug could not set up the Hill force")
        rebx.add_force(force)
        if str(sim.integrator) != name:
            sim.integrator = name
        c_hill = _CHill.from_address(addr)
    terms = HillTerms(sim, name, force, c_hill)
    terms.frequencies = freqs
    return terms


def _registered_integrators() -> list[str]:
    from ._lib import rebound_lib

    rebound_lib.reb_integrators_registered.restype = ctypes.POINTER(ctypes.c_char_p)
    names = rebound_lib.reb_integrators_registered()
    out = []
    i = 0
    while names[i]:
        out.append(names[i].decode())
        i += 1
    rebound_lib.reb_free(names)
    return out

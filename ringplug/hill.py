"""Attach the generalised Hill equations to a REBOUND simulation.

Four integrators can evolve a patch (the C side is ``csrc/hill.c``):

``"ghill"``
    ringplug's REBOUND integrator: drift–kick–drift whose drift is the exact flow
    of the unforced Hill equations, one force evaluation per step.
``"rk4"``
    classical RK4 on the full equations (REBOUND integrator ``"ghill_rk4"``), the
    reference study's scheme, four force evaluations per step.
``"ias15"``, ``"bs"``
    REBOUND's IAS15 or Gragg–Bulirsch–Stoer, with the Hill terms added as a
    velocity-dependent REBOUNDx force written in C.  Both take the force at the
    velocity of each of their stages, so they integrate it correctly.

Every other REBOUND integrator is refused (see `attach`): leapfrog, janus and eos
take a velocity-dependent force at a stale velocity (leapfrog's epicycles grow
exponentially), whfast, saba, mercurius and trace split around a central body the
patch does not have, sei already integrates Keplerian Hill equations (the force
would count them twice).

REBOUNDx effects compose with all four.  Forces are summed into every force
evaluation.  Operators run where REBOUNDx puts them for ias15 and bs (once after
each step); under ghill and rk4 each updater operator runs half a step before and
half a step after every step (``csrc/compose.c``; REBOUNDx itself gives operators
no step under integrators it does not know).

`attach` also installs a guard that stops the integration, with a REBOUND error
and the step undone, if the Hill terms stop acting: ``sim.integrator`` changed
(or selected again, which resets ghill's frequencies), or the Hill force removed.

In every case ``sim.OMEGA`` is set to −2Ψ/3 so that REBOUND's shear-periodic
boundary and ghost boxes (which assume the Keplerian rate 1.5·OMEGA) shift
re-entering particles by the generalised shear rate Ψ.
"""

from __future__ import annotations

import ctypes
import functools
import json
import math
import warnings
from typing import Any

import rebound
import scipy.constants

from . import checks, effects
from ._cstruct import CHill, StaleHandleError, StateRef
from ._lib import (
    lib,
    rebound_lib,
    reboundx,  # loaded after ringplug's C library (see _lib.py)
)
from .body import Frequencies

__all__ = ["attach", "HillTerms", "extras_for", "FIT_INTEGRATORS"]

_HILL_FORCE_NAME = "ringplug_hill"
_GUARD_START = "ringplug_hill_guard_start"
_GUARD_END = "ringplug_hill_guard"
_ALLOWED_BOUNDARIES = ("none", "open", "shear")
_OWN_INTEGRATORS = {"ghill": "ghill", "rk4": "ghill_rk4"}
_FORCE_INTEGRATORS = ("ias15", "bs")
FIT_INTEGRATORS = ("ghill", "rk4", "ias15", "bs")
"""The integrators `attach` accepts: those that integrate the Hill terms correctly."""
_RECORD_VERSION = 1
_G_SI = scipy.constants.G

_UNFIT = {
    "leapfrog": "takes the velocity-dependent Coriolis term at the start-of-step velocity, "
                "so epicycles grow exponentially (x 4.5 after 10 orbits at dt = P/300)",
    "janus": "is symplectic for position-dependent forces only; the Coriolis term is "
             "velocity-dependent",
    "eos": "is a splitting for position-dependent forces only; the Coriolis term is "
           "velocity-dependent",
    "whfast": "splits the motion into Kepler orbits around particle 0, a central body that "
              "a ring patch does not have",
    "whfast512": "splits the motion into Kepler orbits around a central body that a ring "
                 "patch does not have, and REBOUNDx refuses it",
    "saba": "splits the motion into Kepler orbits around particle 0, a central body that a "
            "ring patch does not have",
    "mercurius": "splits the motion into Kepler orbits around particle 0, a central body "
                 "that a ring patch does not have",
    "trace": "splits the motion into Kepler orbits around particle 0, a central body that a "
             "ring patch does not have",
    "sei": "already integrates the Keplerian Hill equations (kappa = nu = Omega); the Hill "
           "force on top would count them twice (ghill is sei for any Omega, kappa, nu)",
    "none": "does not integrate",
}

lib.rp_guard_setup.restype = ctypes.c_void_p
lib.rp_guard_setup.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                               ctypes.c_char_p, ctypes.c_void_p]
lib.rp_guard_problem.restype = ctypes.c_int
lib.rp_guard_problem.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_char_p,
                                 ctypes.c_size_t]
lib.rp_integrator_hill.restype = ctypes.c_void_p
lib.rp_integrator_hill.argtypes = [ctypes.c_void_p]
lib.rp_hill_force_setup.restype = ctypes.c_void_p
lib.rp_hill_force_setup.argtypes = [ctypes.c_void_p, ctypes.c_void_p,
                                    ctypes.c_double, ctypes.c_double, ctypes.c_double]
lib.rp_hill_force_hill.restype = ctypes.c_void_p
lib.rp_hill_force_hill.argtypes = [ctypes.c_void_p]
lib.rp_hill_force_of.restype = ctypes.c_void_p
lib.rp_hill_force_of.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
lib.rp_integrator_record.restype = ctypes.c_char_p
lib.rp_integrator_record.argtypes = [ctypes.c_void_p]
lib.rp_integrator_set_record.restype = ctypes.c_int
lib.rp_integrator_set_record.argtypes = [ctypes.c_void_p, ctypes.c_char_p]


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
    refuse_own_additional_forces(sim)
    return reboundx.Extras(sim)


# REBOUNDx's force walk, which it sets as sim.additional_forces when a force is added.
_REBX_FORCE_WALK = ctypes.cast(reboundx.clibreboundx.rebx_additional_forces,
                               ctypes.c_void_p).value


def refuse_own_additional_forces(sim: rebound.Simulation) -> None:
    """Raise ValueError while ``sim.additional_forces`` holds a function other than
    REBOUNDx's walk: adding a REBOUNDx force (ringplug's Hill force, contacts,
    self-gravity, body force) would replace it without a word.  Called before
    anything is changed."""
    address = ctypes.cast(sim._additional_forces, ctypes.c_void_p).value
    if address and address != _REBX_FORCE_WALK:
        raise ValueError(
            "sim.additional_forces is already set; REBOUNDx (which carries ringplug's "
            "forces) would replace it: add that force through REBOUNDx instead"
        )


def refuse_second_extras(sim: Any) -> None:
    """Raise ValueError if ``sim``'s REBOUNDx extras carry ringplug's effects.

    A second ``reboundx.Extras(sim)`` replaces ``sim.extras`` and with it every force
    and operator of the first: ringplug's Hill force under ias15/bs (then nothing
    of ringplug's runs, so nothing could report it), contacts, self-gravity,
    streaming sums, the guard.  Called by ``reboundx.Extras.__init__`` (wrapped
    below) before REBOUNDx changes anything.
    """
    rebx = getattr(sim, "_extras_ref", None)
    if rebx is None or not isinstance(sim, rebound.Simulation):
        return
    if not sim.extras or sim.extras != ctypes.addressof(rebx):
        return   # that Extras was detached already: REBOUNDx's own business
    own = effects.own_effects(rebx)
    if own:
        names = ", ".join(dict.fromkeys(own))
        raise ValueError(
            f"reboundx.Extras(sim): sim already has REBOUNDx extras carrying ringplug's "
            f"effects ({names}); a second Extras would replace them and drop those effects "
            "(under ias15/bs without any error): use rebx = ringplug.extras_for(sim), the "
            "existing Extras, to add your own REBOUNDx effects")


_EXTRAS_INIT = getattr(reboundx.Extras.__init__, "__wrapped__", reboundx.Extras.__init__)


@functools.wraps(_EXTRAS_INIT)
def _extras_init(self: reboundx.Extras, sim: Any, *args: Any, **kwargs: Any) -> None:
    refuse_second_extras(sim)
    _EXTRAS_INIT(self, sim, *args, **kwargs)


reboundx.Extras.__init__ = _extras_init


def _guard_message(sim: rebound.Simulation, guard: StateRef) -> str | None:
    """Why the Hill terms attached with ``guard`` no longer act, or None if they do."""
    if not guard.alive():
        return ("ringplug: the guard operators of ringplug.attach were removed from REBOUNDx "
                "(or the Hill terms attached anew); attach the Hill terms anew with "
                "ringplug.attach(sim, freqs)")
    buf = ctypes.create_string_buffer(1024)
    if lib.rp_guard_problem(guard.address, ctypes.addressof(sim), buf, len(buf)):
        return buf.value.decode()
    return None


class HillTerms:
    """Handle on the Hill equations attached to a simulation.

    Attributes
    ----------
    sim : rebound.Simulation
        The simulation.
    integrator : str
        The REBOUND integrator name chosen by `attach` (``"ghill"``,
        ``"ghill_rk4"``, ``"ias15"`` or ``"bs"``).

    Reading or setting `frequencies` raises `ringplug.StaleHandleError` (a
    RuntimeError) once the terms no longer act (``sim.integrator`` changed or
    selected again, which frees or resets the integrator's state; the Hill force
    or the guard removed; the terms attached anew): the handle then points at
    nothing valid, and it never reads it.
    """

    def __init__(self, sim: rebound.Simulation, integrator: str, force: StateRef | None,
                 guard: StateRef) -> None:
        self.sim = sim
        self.integrator = integrator
        self._force = force
        self._guard = guard

    def _c(self) -> CHill:
        msg = _guard_message(self.sim, self._guard)
        if msg is None and self._force is not None and not self._force.alive():
            msg = "the Hill force was removed from REBOUNDx"
        if msg is not None:
            raise StaleHandleError(f"this HillTerms handle is stale: {msg}")
        if self._force is None:
            address = lib.rp_integrator_hill(ctypes.addressof(self.sim))
        else:
            address = lib.rp_hill_force_hill(self._force.address)
        return CHill.from_address(address)

    @property
    def frequencies(self) -> Frequencies:
        """The Ω, κ, ν² the equations use now (rad/s, rad²/s²)."""
        c = self._c()
        return Frequencies(c.Omega, c.kappa, nu2=c.nu2)

    @frequencies.setter
    def frequencies(self, freqs: Frequencies) -> None:
        checks.instance("freqs", freqs, Frequencies, "a ringplug.Frequencies")
        c = self._c()
        c.Omega, c.kappa, c.nu2 = freqs.Omega, freqs.kappa, freqs.nu2
        self.sim.OMEGA = -2.0 * freqs.Psi / 3.0

    def __repr__(self) -> str:
        try:
            f = self.frequencies
        except RuntimeError:
            return f"<ringplug.HillTerms integrator={self.integrator!r} (stale)>"
        return (f"<ringplug.HillTerms integrator={self.integrator!r} Omega={f.Omega:.6g} "
                f"kappa={f.kappa:.6g} nu2={f.nu2:.6g} Psi={f.Psi:.6g}>")


def _hill_force(rebx: reboundx.Extras) -> object | None:
    try:
        return rebx.get_force(_HILL_FORCE_NAME)
    except AttributeError:
        return None


def _operator(rebx: reboundx.Extras, name: str) -> object | None:
    try:
        return rebx.get_operator(name)
    except AttributeError:
        return None


def attached_omega(sim: rebound.Simulation) -> float | None:
    """Ω of the Hill terms attached by `attach` (rad/s), None without them.

    Read through C (the integrator's state under ghill/rk4, the Hill force's
    otherwise), so it is what the equations use.
    """
    hill = lib.rp_integrator_hill(ctypes.addressof(sim))
    if not hill:
        rebx = getattr(sim, "_extras_ref", None)
        force = _hill_force(rebx) if rebx is not None else None
        if force is None:
            return None
        hill = lib.rp_hill_force_of(ctypes.addressof(rebx), ctypes.addressof(force))
        if not hill:
            return None
    return float(CHill.from_address(hill).Omega)


def _live_guard(sim: rebound.Simulation) -> StateRef | None:
    """The guard of Hill terms attached earlier and still acting."""
    rebx = getattr(sim, "_extras_ref", None)
    if rebx is None or _operator(rebx, _GUARD_END) is None:
        return None
    guard = getattr(rebx, "_ringplug_guard", None)
    if guard is None or _guard_message(sim, guard) is not None:
        return None
    return guard


def _detach_stale(rebx: reboundx.Extras) -> None:
    """Remove the guard and Hill force of an earlier attach that no longer acts."""
    for name in (_GUARD_START, _GUARD_END):
        op = _operator(rebx, name)
        if op is not None:
            rebx.remove_operator(op)
    force = _hill_force(rebx)
    if force is not None:
        rebx.remove_force(force)


def g_is_si(sim: rebound.Simulation) -> bool:
    """True if ``sim.G`` is scipy.constants.G (to 1e-9), the value ringplug works with."""
    G = sim.G
    return math.isfinite(G) and abs(G / _G_SI - 1.0) < 1e-9


def refuse_non_si_gravity(sim: rebound.Simulation, what: str, gravity_on: bool) -> None:
    """Raise ValueError if gravity will act (``gravity_on``) while ``sim.G`` is not SI.

    ``what`` names the caller in the message (e.g. ``"add_contacts"``).
    """
    if gravity_on and not g_is_si(sim):
        raise ValueError(
            f"{what}: sim.G = {sim.G:g} is not the SI value {_G_SI:g} m^3 kg^-1 s^-2 that "
            "ringplug works in, and self-gravity would use it (REBOUND's defaults are G = 1, "
            "gravity = 'basic'): set sim.G = scipy.constants.G, or sim.gravity = 'none'")


def _check_units_and_gravity(sim: rebound.Simulation, rebound_gravity: bool) -> None:
    G = sim.G
    si = g_is_si(sim)
    if sim.gravity != "none":
        if not si:
            raise ValueError(
                f"sim.G = {G:g} is not the SI value {_G_SI:g} m^3 kg^-1 s^-2 while "
                f"sim.gravity = {sim.gravity!r} adds the particles' self-gravity with it "
                "(REBOUND's defaults G = 1, gravity = 'basic'); ringplug works in SI: set "
                "sim.G = scipy.constants.G, or sim.gravity = 'none' for no self-gravity")
        if not rebound_gravity:
            warnings.warn(
                f"sim.gravity = {sim.gravity!r} (REBOUND's default is 'basic'): REBOUND adds "
                "the self-gravity of every particle at every force evaluation; set "
                "sim.gravity = 'none' for none (or ringplug.add_self_gravity, refreshed every "
                "few steps), or pass rebound_gravity=True to keep it without this warning",
                RuntimeWarning, stacklevel=3)
    elif not si:
        warnings.warn(
            f"sim.G = {G:g} is not the SI value {_G_SI:g} m^3 kg^-1 s^-2 that ringplug works "
            "in; it is unused while there is no self-gravity, but set sim.G = "
            "scipy.constants.G before adding any", RuntimeWarning, stacklevel=3)


def attach(sim: rebound.Simulation, freqs: Frequencies, integrator: str = "ghill", *,
           rebound_gravity: bool = False) -> HillTerms:
    """Make ``sim`` evolve under the generalised Hill equations.

    Parameters
    ----------
    sim : rebound.Simulation
        The patch, in SI units (positions in m, velocities in m/s, time in s,
        ``sim.G`` = scipy.constants.G).  Its boundary must be ``"shear"`` (the
        shearing sheet), ``"none"`` or ``"open"``.
    freqs : Frequencies
        Ω, κ, ν of the central body at the guiding centre (rad/s).
    integrator : {"ghill", "rk4", "ias15", "bs"}
        ``"ghill"`` (default) and ``"rk4"`` carry the Hill terms themselves;
        ``"ias15"`` and ``"bs"`` get them as a velocity-dependent REBOUNDx force.
        Every other integrator is refused (module docstring).  Case does not matter,
        as in REBOUND (``"BS"`` is ``"bs"``).
    rebound_gravity : bool
        Say that REBOUND's own self-gravity (``sim.gravity`` other than ``"none"``,
        at every force evaluation) is wanted.  Without it such a ``sim.gravity``
        is warned about: a hand-built ``rebound.Simulation`` has
        ``gravity = "basic"`` unasked.

    Returns
    -------
    HillTerms
        Handle whose ``frequencies`` can be read and changed later.

    Raises
    ------
    TypeError
        Wrong argument types.
    ValueError
        An unsupported boundary; an unknown integrator or one that cannot integrate
        the Hill terms; Hill terms already attached to ``sim`` and still acting
        (change them through `HillTerms.frequencies`); ``sim.gravity`` on while
        ``sim.G`` is not SI (REBOUND's default G = 1).  Nothing on ``sim`` is
        changed in that case.

    Warns
    -----
    RuntimeWarning
        ``sim.G`` is not SI (harmless while there is no self-gravity);
        ``sim.gravity`` on without ``rebound_gravity=True``.

    Notes
    -----
    Attaching again after the terms stopped acting (``sim.integrator`` changed,
    which stops the integration with an error) removes the old guard and Hill
    force and attaches anew.  On a simulation reloaded from a file, prefer
    `ringplug.restore`, which also re-attaches contacts and gravity.
    """
    checks.instance("sim", sim, rebound.Simulation, "a rebound.Simulation")
    checks.instance("freqs", freqs, Frequencies, "a ringplug.Frequencies")
    checks.instance("integrator", integrator, str, "a str")
    checks.instance("rebound_gravity", rebound_gravity, bool, "a bool")
    integrator = integrator.lower()   # as REBOUND reads its names ("BS" = "bs")
    if _OWN_INTEGRATORS.get(integrator, integrator) in _FORCE_INTEGRATORS:
        refuse_own_additional_forces(sim)   # the Hill force would replace it
    if sim.boundary not in _ALLOWED_BOUNDARIES:
        raise ValueError(
            f"sim.boundary is {sim.boundary!r}; the Hill equations need one of "
            f"{', '.join(_ALLOWED_BOUNDARIES)} (a plain periodic box has no shear)"
        )
    name = _OWN_INTEGRATORS.get(integrator, integrator)
    if name.startswith("ghill") and integrator not in _OWN_INTEGRATORS:
        raise ValueError(f"use integrator='ghill' or 'rk4', not {integrator!r}")
    if name not in _OWN_INTEGRATORS.values() and name not in _FORCE_INTEGRATORS:
        fit = ", ".join(repr(n) for n in FIT_INTEGRATORS)
        if name in _UNFIT:
            raise ValueError(f"integrator {integrator!r} cannot carry the Hill terms: it "
                             f"{_UNFIT[name]}; use one of {fit}")
        raise ValueError(f"integrator {integrator!r} is not known or cannot carry the Hill "
                         f"terms; use one of {fit}")
    if name not in _registered_integrators():
        raise ValueError(f"integrator {integrator!r} is not registered with REBOUND")
    if _live_guard(sim) is not None:
        raise ValueError("the Hill equations are already attached to this simulation; "
                         "change them through the HillTerms handle's frequencies")
    _check_units_and_gravity(sim, rebound_gravity)

    rebx = extras_for(sim)
    _detach_stale(rebx)
    if name in _OWN_INTEGRATORS.values():
        # Selecting the integrator (again, e.g. on a simulation reloaded from a
        # file) gives it a fresh state; its frequencies are set below.
        sim.integrator = name
        force = force_ref = None
    else:
        force = rebx.create_force(_HILL_FORCE_NAME)
        address = lib.rp_hill_force_setup(ctypes.addressof(rebx), ctypes.addressof(force),
                                          freqs.Omega, freqs.kappa, freqs.nu2)
        if not address:
            raise MemoryError("ringplug could not set up the Hill force")
        rebx.add_force(force)
        force_ref = StateRef(rebx, address, "Hill force")
        if str(sim.integrator) != name:
            sim.integrator = name
    start = rebx.create_operator(_GUARD_START)
    end = rebx.create_operator(_GUARD_END)
    guard = lib.rp_guard_setup(ctypes.addressof(rebx), ctypes.addressof(start),
                               ctypes.addressof(end), name.encode(),
                               ctypes.addressof(force) if force is not None else None)
    rebx.process_messages()
    if not guard:
        raise MemoryError("ringplug could not set up the guard of the Hill terms")
    # Python-side notes live on the Extras: a rebound.Simulation takes no new attributes.
    guard = rebx._ringplug_guard = StateRef(rebx, guard, "guard of the Hill terms")
    rebx._ringplug_effects = [e for e in getattr(rebx, "_ringplug_effects", [])
                              if e[0] != "hill"]
    rebx._ringplug_effects.insert(0, ("hill", {"integrator": integrator,
                                               "rebound_gravity": rebound_gravity}))
    terms = HillTerms(sim, name, force_ref, guard)
    terms.frequencies = freqs
    _write_record(sim)
    return terms


def record_effect(sim: rebound.Simulation, kind: str, params: dict[str, Any]) -> None:
    """Note a ringplug effect and the parameters to re-create it (for `ringplug.restore`).

    Called by `add_contacts`, `add_self_gravity` and `add_streaming_flux`.  The
    record is saved with the simulation by ``sim.save_to_file`` when the Hill
    terms are carried by ``ghill`` or ``rk4`` (a string field of the integrator).
    """
    rebx = extras_for(sim)
    effects = getattr(rebx, "_ringplug_effects", None)
    if effects is None:
        effects = rebx._ringplug_effects = []
    effects.append((kind, params))
    _write_record(sim)


def _write_record(sim: rebound.Simulation) -> None:
    if not lib.rp_integrator_hill(ctypes.addressof(sim)):
        return  # ias15/bs/none yet: nothing of ringplug's is saved with the simulation
    text = json.dumps({"ringplug_record": _RECORD_VERSION,
                       "effects": [[k, p] for k, p in
                                   getattr(getattr(sim, "_extras_ref", None),
                                           "_ringplug_effects", [])]})
    if lib.rp_integrator_set_record(ctypes.addressof(sim), text.encode()) != 0:
        raise MemoryError("ringplug could not store its record in the simulation")


def read_record(sim: rebound.Simulation) -> list[tuple[str, dict[str, Any]]] | None:
    """The effects recorded in ``sim``'s integrator state, None if there is no record."""
    raw = lib.rp_integrator_record(ctypes.addressof(sim))
    if not raw:
        return None
    try:
        data = json.loads(raw.decode())
        if data.get("ringplug_record") != _RECORD_VERSION:
            raise ValueError
        return [(str(k), dict(p)) for k, p in data["effects"]]
    except (ValueError, KeyError, TypeError, AttributeError):
        raise ValueError("the simulation's ringplug record is damaged or of another "
                         "ringplug version") from None


def _registered_integrators() -> list[str]:
    rebound_lib.reb_integrators_registered.restype = ctypes.POINTER(ctypes.c_char_p)
    names = rebound_lib.reb_integrators_registered()
    out = []
    i = 0
    while names[i]:
        out.append(names[i].decode())
        i += 1
    rebound_lib.reb_free(names)
    return out

"""Re-attach every ringplug effect of a simulation reloaded from a REBOUND file.

REBOUND saves particles, box, time and the fields of the integrator, but no
function pointers: REBOUNDx forces and operators (ringplug's contacts,
self-gravity and streaming sums among them) are gone after
``rebound.Simulation(path)``.  ringplug therefore keeps a record of its effects
and their parameters in a string field of its integrators (``ghill`` and
``ghill_rk4``), which ``sim.save_to_file`` and the Simulationarchive save with
the simulation; `restore` reads it and attaches everything again, in the order
it was first attached (REBOUNDx sums forces in list order, so the order matters
for bit-identical accelerations).
"""

from __future__ import annotations

import ctypes
import warnings
from dataclasses import dataclass

import rebound

from . import checks
from ._lib import lib
from .body import Frequencies
from .hill import HillTerms, _live_guard, attach, read_record

__all__ = ["Restored", "restore"]


@dataclass
class Restored:
    """The handles `restore` re-created (None for an effect the simulation had not).

    Attributes
    ----------
    hill : HillTerms
    contacts : Contacts or None
    gravity : SelfGravity or None
    streaming : Streaming or None
    """

    hill: HillTerms
    contacts: object | None = None
    gravity: object | None = None
    streaming: object | None = None


def restore(sim: rebound.Simulation) -> Restored:
    """Attach again the Hill terms and every ringplug effect recorded in ``sim``.

    Use it on a simulation reloaded with ``rebound.Simulation(path)`` (or from a
    Simulationarchive) that was saved while ringplug's ``ghill`` or ``rk4``
    carried the Hill terms.  The frequencies come from the integrator's fields,
    contacts (law, ``min_impact_speed``, skin), self-gravity (module, refresh
    interval, cut-off, softening, opening angle, ghost boxes) and the streaming
    sums from the record.  Continuing then gives the same trajectory, bit for
    bit, as a run that was never saved, provided the save fell on a gravity
    refresh (``steps_done % every == 0``; otherwise gravity is refreshed at the
    first step and a warning says so) and the contacts have no friction (the
    file holds neither the tangential springs nor the spins: they start from
    zero, and a warning says so; a run file's checkpoint holds them).  Counters
    and sums (impacts, pressures, streaming flux) start again from zero; other
    REBOUNDx effects (not ringplug's) must be added again by hand.

    Parameters
    ----------
    sim : rebound.Simulation
        The reloaded simulation.

    Returns
    -------
    Restored
        The new handles.

    Raises
    ------
    TypeError
        ``sim`` is not a rebound.Simulation.
    ValueError
        The integrator is not ``ghill``/``ghill_rk4`` (ias15 and bs carry the Hill
        terms as a REBOUNDx force, which REBOUND does not save: attach again by
        hand), the simulation has no ringplug record or a damaged one, or
        ringplug's effects are already attached.
    """
    checks.instance("sim", sim, rebound.Simulation, "a rebound.Simulation")
    name = str(sim.integrator)
    if not lib.rp_integrator_hill(ctypes.addressof(sim)):
        raise ValueError(
            f"sim.integrator is {name!r}: ringplug.restore needs a simulation saved with "
            "ringplug's 'ghill' or 'rk4' integrator, whose state carries the record of "
            "ringplug's effects; with ias15 or bs the Hill terms are a REBOUNDx force, "
            "which REBOUND does not save: call ringplug.attach and the add_* functions again")
    if _live_guard(sim) is not None:
        raise ValueError("ringplug's effects are already attached to this simulation")
    effects = read_record(sim)
    if effects is None:
        raise ValueError("the simulation has no ringplug record (its Hill terms were set by "
                         "hand, not with ringplug.attach): attach its effects by hand")
    freqs = Frequencies(sim.integrator.Omega, sim.integrator.kappa, nu2=sim.integrator.nu2)
    hill_params = dict(effects[0][1]) if effects and effects[0][0] == "hill" else {}
    integrator = "rk4" if name == "ghill_rk4" else "ghill"
    out = Restored(hill=attach(sim, freqs, integrator,
                               rebound_gravity=bool(hill_params.get("rebound_gravity", False))))
    for kind, params in effects:
        if kind == "hill":
            continue
        if kind == "contacts":
            from .contact import add_contacts

            p = dict(params)
            skin = p.pop("skin", None)
            out.contacts = add_contacts(sim, p.pop("eps_n"), **p)
            if skin is not None:
                out.contacts.skin = skin
            if out.contacts.friction > 0.0:
                warnings.warn(
                    "friction's tangential springs and the particles' spins are not in a "
                    "REBOUND .bin file: the run continues from zero springs and spins; resume "
                    "from a ringplug run file's checkpoint (ringplug run --resume, "
                    "Patch.resume) to continue bit for bit", RuntimeWarning, stacklevel=2)
        elif kind == "gravity":
            from .gravity import add_self_gravity

            p = dict(params)
            if "ghost_boxes" in p:
                p["ghost_boxes"] = tuple(p["ghost_boxes"])
            out.gravity = add_self_gravity(sim, p.pop("module"), **p)
            every = int(p["every"])
            if sim.steps_done % every:
                warnings.warn(
                    f"the simulation was saved {sim.steps_done % every} steps after a gravity "
                    f"refresh (every = {every}); the refreshed gravity is not saved, so it is "
                    "evaluated again at the first step and the continuation differs from an "
                    "uninterrupted run", RuntimeWarning, stacklevel=2)
        elif kind == "streaming":
            from .streaming import add_streaming_flux

            out.streaming = add_streaming_flux(sim)
        else:
            raise ValueError(f"the simulation's ringplug record names an unknown effect "
                             f"{kind!r} (saved by a newer ringplug?)")
    return out

"""The REBOUNDx effects of a simulation that are not ringplug's own (the user's).

REBOUND's binary (the run file's checkpoint) saves no REBOUNDx force or operator, and
ringplug re-attaches only its own on resume.  So that a user's effect (a
``stochastic_forces`` force, a ``modify_mass`` operator, ...) is not dropped silently,
every save records the user's effects (`user_effects`, the run file's root attribute
``reboundx_user_effects``) and a resumed patch refuses to continue without them
(`missing_message`).

What is recorded is what REBOUNDx's Python exposes without reading its C structs by
hand: each effect's name, kind, type and its number of parameters.  REBOUNDx 5.1.0
cannot list parameter names or values from Python, nor the particle parameters an
effect reads (``kappa`` of ``stochastic_forces``): those have to be set again by the
user, who knows them.
"""

from __future__ import annotations

import ctypes
import json
from collections import Counter
from collections.abc import Iterator
from typing import Any

import rebound

from ._lib import reboundx

__all__ = ["ATTRIBUTE", "OWN_PREFIX", "decode", "encode", "missing_message", "own_effects",
           "user_effects"]

#: Root attribute of the run file holding the record (JSON text).
ATTRIBUTE = "reboundx_user_effects"
#: Every force and operator ringplug adds is named with this prefix.
OWN_PREFIX = "ringplug_"

_FORCE_TYPES = {0: "none", 1: "pos", 2: "vel"}
_OPERATOR_TYPES = {0: "none", 1: "updater", 2: "recorder"}


def _nodes(head: Any) -> Iterator[int]:
    while head:
        if head.contents.object:
            yield head.contents.object
        head = head.contents.next


def _params(obj: Any) -> int:
    try:
        return int(len(obj.params))
    except (AttributeError, ValueError):  # no extras / no parameters
        return 0


def user_effects(sim: rebound.Simulation) -> list[dict[str, Any]]:
    """The REBOUNDx forces and operators of ``sim`` that are not ringplug's.

    Forces are those REBOUNDx sums (its list of additional forces); operators every
    one loaded on the extras (ringplug's integrators give an updater that REBOUNDx
    left without a step its steps, `ringplug.attach`).

    Parameters
    ----------
    sim : rebound.Simulation

    Returns
    -------
    list of dict
        In REBOUNDx's order, forces first: ``kind`` ("force" or "operator"),
        ``name``, ``type`` (a force's "pos"/"vel"/"none" dependence, an operator's
        "updater"/"recorder") and ``n_params`` (parameters set on the effect itself).
        Empty without REBOUNDx extras.
    """
    rebx = getattr(sim, "_extras_ref", None)
    if rebx is None:
        return []
    out: list[dict[str, Any]] = []
    for kind, name, e in _effects(rebx):
        if name.startswith(OWN_PREFIX):
            continue
        code = e._force_type if kind == "force" else e._operator_type
        types = _FORCE_TYPES if kind == "force" else _OPERATOR_TYPES
        out.append({"kind": kind, "name": name, "type": types.get(code, str(code)),
                    "n_params": _params(e)})
    return out


def _effects(rebx: reboundx.Extras) -> Iterator[tuple[str, str, Any]]:
    """(kind, name, struct) of every force REBOUNDx sums and every operator loaded."""
    for kind, head, ctype in (
            ("force", rebx._additional_forces, reboundx.extras.Force),
            ("operator", rebx._allocated_operators, reboundx.extras.Operator)):
        for addr in _nodes(head):
            e = ctypes.cast(addr, ctypes.POINTER(ctype)).contents
            yield kind, (e.name or b"").decode(errors="replace"), e


def own_effects(rebx: reboundx.Extras) -> list[str]:
    """The names of ringplug's own forces and operators on ``rebx``, in REBOUNDx's order."""
    return [name for _, name, _ in _effects(rebx) if name.startswith(OWN_PREFIX)]


def encode(effects: list[dict[str, Any]]) -> str:
    """The record as stored in the run file (JSON text; ``[]`` for none)."""
    return json.dumps(effects, separators=(",", ":"))


def decode(text: Any) -> list[dict[str, Any]]:
    """The record read back; a file written before it existed (None) records none.

    Raises
    ------
    ValueError
        Text that is not such a record.
    """
    if text is None:
        return []
    data = json.loads(text)
    if not isinstance(data, list) or not all(
            isinstance(e, dict) and isinstance(e.get("name"), str)
            and e.get("kind") in ("force", "operator") for e in data):
        raise ValueError(f"{ATTRIBUTE} is not a list of REBOUNDx effects")
    return data


def missing_message(recorded: list[dict[str, Any]], sim: rebound.Simulation,
                    path: str) -> str | None:
    """Why a patch resumed from ``path`` must not continue, or None if it may.

    It may when ``sim`` has every effect the file recorded (by kind and name, counted).
    """
    have = Counter((e["kind"], e["name"]) for e in user_effects(sim))
    need = Counter((e["kind"], e["name"]) for e in recorded)
    missing = need - have
    if not missing:
        return None
    what = ", ".join(f"{kind} {name!r}" + (f" (x{n})" if n > 1 else "")
                     for (kind, name), n in missing.items())
    how = "; ".join(f"rebx.add_force(rebx.load_force({name!r}))" if kind == "force"
                    else f"rebx.add_operator(rebx.load_operator({name!r}))"
                    for (kind, name) in missing)
    return (f"{path!r} was run with REBOUNDx effects that the resumed simulation does not "
            f"have ({what}; REBOUNDx effects are not saved in the checkpoint): continuing "
            f"without them would change the run.  Re-add them in Python before continuing: "
            f"p = ringplug.Patch.resume({path!r}); rebx = ringplug.extras_for(p.sim); "
            f"{how}; set their parameters and particle parameters as before; "
            f"p.run({path!r})")

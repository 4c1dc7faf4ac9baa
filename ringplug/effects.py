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
import functools
import json
import re
from collections import Counter
from collections.abc import Iterator
from typing import Any

import rebound

from ._lib import reboundx

__all__ = ["ATTRIBUTE", "OWN_PREFIX", "decode", "encode", "missing_message",
           "missing_recorders_message", "own_effects",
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


@functools.lru_cache(maxsize=256)
def _in_reboundx(kind: str, name: str) -> bool:
    """Whether REBOUNDx's library has a force or operator of that name (``load_force`` /
    ``load_operator`` know it), asked once per name on a scratch simulation."""
    scratch = rebound.Simulation()
    rebx = reboundx.Extras(scratch)
    try:
        (rebx.load_force if kind == "force" else rebx.load_operator)(name)
    except RuntimeError:   # "... not found in REBOUNDx library"
        return False
    return True


def _identifier(name: str) -> str:
    ident = re.sub(r"\W", "_", name)
    return ident if ident[:1].isalpha() else "f_" + ident


def _readd(effect: dict[str, Any]) -> str:
    """The Python statements that add ``effect`` (a record entry) to ``rebx`` again."""
    kind, name = effect["kind"], effect["name"]
    if _in_reboundx(kind, name):
        return (f"rebx.add_force(rebx.load_force({name!r}))" if kind == "force"
                else f"rebx.add_operator(rebx.load_operator({name!r}))")
    # Created by the user (create_force / create_operator): REBOUNDx cannot load it by
    # name, and its function is the user's.
    fn = _identifier(name) + "_function"
    if kind == "force":
        return (f"f = rebx.create_force({name!r}); f.force_type = {effect['type']!r}; "
                f"f.update_accelerations = {fn}; rebx.add_force(f)")
    return (f"op = rebx.create_operator({name!r}); op.operator_type = {effect['type']!r}; "
            f"op.step_function = {fn}; rebx.add_operator(op)")


def _missing(recorded: list[dict[str, Any]], sim: rebound.Simulation
             ) -> list[tuple[dict[str, Any], int]]:
    """The recorded effects ``sim`` lacks (by kind and name, counted): (first record
    entry, how many), in the record's order."""
    def key(e: dict[str, Any]) -> tuple[str, str]:
        return e["kind"], e["name"]
    missing = Counter(key(e) for e in recorded) - Counter(key(e) for e in user_effects(sim))
    first: dict[tuple[str, str], dict[str, Any]] = {}
    for e in recorded:
        first.setdefault(key(e), e)
    return [(first[k], n) for k, n in missing.items()]


def _is_recorder(effect: dict[str, Any]) -> bool:
    return effect["kind"] == "operator" and effect.get("type") == "recorder"


def _advice(missing: list[tuple[dict[str, Any], int]], path: str, *, before: str) -> str:
    what = ", ".join(f"{e['kind']} {e['name']!r}" + (f" (x{n})" if n > 1 else "")
                     for e, n in missing)
    how = "; ".join(_readd(e) for e, _ in missing)
    own = [_identifier(e["name"]) + "_function" for e, _ in missing
           if not _in_reboundx(e["kind"], e["name"])]
    functions = (f" ({', '.join(own)}: the function{'s' if len(own) > 1 else ''} you gave "
                 f"{'them' if len(own) > 1 else 'it'} before)") if own else ""
    return (f"{what}; REBOUNDx effects are not saved in the checkpoint){before} them in "
            f"Python before continuing{functions}: p = ringplug.Patch.resume({path!r}); rebx = "
            f"ringplug.extras_for(p.sim); {how}; set their parameters and "
            f"particle parameters as before (and the dtfraction and timing of "
            f"add_operator, if you gave them); p.run({path!r})")


def missing_message(recorded: list[dict[str, Any]], sim: rebound.Simulation,
                    path: str) -> str | None:
    """Why a patch resumed from ``path`` must not continue, or None if it may.

    It may when ``sim`` has every force and updater operator the file recorded (by
    kind and name, counted).  Recorder operators only read the simulation (their
    absence leaves the run's bits unchanged: tests/test_user_effects.py), so they are
    not required; `missing_recorders_message` names them.
    """
    missing = [(e, n) for e, n in _missing(recorded, sim) if not _is_recorder(e)]
    if not missing:
        return None
    return (f"{path!r} was run with REBOUNDx effects that the resumed simulation does not "
            f"have (" + _advice(missing, path, before=": continuing without them would "
                                "change the run.  Re-add"))


def missing_recorders_message(recorded: list[dict[str, Any]], sim: rebound.Simulation,
                              path: str) -> str | None:
    """A warning naming the recorder operators of ``path`` that ``sim`` lacks (the run
    goes on unchanged without them, but they record nothing), or None."""
    missing = [(e, n) for e, n in _missing(recorded, sim) if _is_recorder(e)]
    if not missing:
        return None
    return (f"{path!r} was run with REBOUNDx recorder operators that the resumed simulation "
            f"does not have (" + _advice(missing, path, before=": the run continues "
                                         "unchanged without them (recorders only read), but "
                                         "they record nothing.  To keep recording, re-add"))

"""The C/Python boundary: ctypes mirrors checked against C, and handles that refuse stale states.

C is the one source of every struct layout: ``csrc/layout.c`` exports, for each
struct Python maps, its size and each field's name, offset and size.  Every
ctypes mirror is checked against that table when its module is imported
(`check_mirror`); a mismatch (a field added, moved or resized on one side only)
fails the import with the struct and the field named, instead of corrupting
memory.

A ringplug handle (`Contacts`, `Streaming`, `SelfGravity`, `HillTerms`,
`BodyForce`) points into a state that REBOUNDx frees when its force or operators
are removed.  `StateRef` stamps the state with a token when the handle is made
and asks C before every use whether the state is still that of a live force or
operator (``rp_state_alive``, which compares pointers before it reads anything),
so a handle whose target is gone raises `StaleHandleError` instead of reading
freed memory.
"""

from __future__ import annotations

import ctypes
import itertools
import weakref

from ._lib import lib

__all__ = ["LayoutError", "StaleHandleError", "StateRef", "c_layout", "check_mirror"]


class LayoutError(ImportError):
    """A ctypes mirror does not match the C struct it maps."""


class StaleHandleError(RuntimeError):
    """A handle whose C state was freed (its force or operators were removed)."""


lib.rp_layout_rows.restype = ctypes.c_size_t
lib.rp_layout_rows.argtypes = []
lib.rp_layout_row.restype = ctypes.c_int
lib.rp_layout_row.argtypes = [ctypes.c_size_t, ctypes.POINTER(ctypes.c_char_p),
                              ctypes.POINTER(ctypes.c_char_p),
                              ctypes.POINTER(ctypes.c_size_t), ctypes.POINTER(ctypes.c_size_t)]
lib.rp_state_alive.restype = ctypes.c_int
lib.rp_state_alive.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint64]
lib.rp_state_set_token.restype = None
lib.rp_state_set_token.argtypes = [ctypes.c_void_p, ctypes.c_uint64]

#: struct name -> (sizeof, {field: (offset, size)}), bytes
Layout = dict[str, tuple[int, dict[str, tuple[int, int]]]]


def c_layout() -> Layout:
    """The layout table the C library was compiled with (``csrc/layout.c``)."""
    out: dict[str, list] = {}
    t, f = ctypes.c_char_p(), ctypes.c_char_p()
    off, size = ctypes.c_size_t(), ctypes.c_size_t()
    for i in range(lib.rp_layout_rows()):
        if lib.rp_layout_row(i, ctypes.byref(t), ctypes.byref(f), ctypes.byref(off),
                             ctypes.byref(size)) != 0:
            raise LayoutError(f"ringplug's C layout table has no row {i}")
        entry = out.setdefault(t.value.decode(), [None, {}])
        if f.value:
            entry[1][f.value.decode()] = (off.value, size.value)
        else:
            entry[0] = size.value
    return {name: (size, fields) for name, (size, fields) in out.items()}


_LAYOUT = c_layout()
#: the C structs whose mirrors have passed `check_mirror` against the library's table
CHECKED: set[str] = set()


def check_mirror(mirror: type[ctypes.Structure], c_name: str,
                 layout: Layout | None = None) -> None:
    """Check that a ctypes Structure maps the C struct ``c_name`` field for field.

    Parameters
    ----------
    mirror : ctypes.Structure subclass
        The Python mirror.
    c_name : str
        The C struct's name without ``struct`` (e.g. ``"rp_contact_sums"``).
    layout : dict, optional
        The C table; default the one of the loaded library (`c_layout`).

    Raises
    ------
    LayoutError
        The struct is not in the table, its size differs, a field is missing on
        either side, in another order, or at another offset or of another size.
    """
    table = _LAYOUT if layout is None else layout
    what = f"ringplug's ctypes mirror {mirror.__name__} of struct {c_name}"
    if c_name not in table:
        raise LayoutError(f"{what}: the C library exports no layout for struct {c_name}")
    c_size, c_fields = table[c_name]
    names = [f[0] for f in mirror._fields_]
    for name in names:
        if name not in c_fields:
            raise LayoutError(f"{what}: field {name!r} is not in the C struct "
                              f"(C has {', '.join(c_fields)})")
    for name, (c_off, c_fsize) in c_fields.items():
        if name not in names:
            raise LayoutError(f"{what}: the C field {name!r} (offset {c_off}, {c_fsize} bytes) "
                              "has no Python counterpart")
        desc = getattr(mirror, name)
        if (desc.offset, desc.size) != (c_off, c_fsize):
            raise LayoutError(f"{what}: field {name!r} is at offset {desc.offset} with "
                              f"{desc.size} bytes in Python but at offset {c_off} with "
                              f"{c_fsize} bytes in C")
    if ctypes.sizeof(mirror) != c_size:
        raise LayoutError(f"{what}: {ctypes.sizeof(mirror)} bytes in Python, {c_size} in C")
    if layout is None:
        CHECKED.add(c_name)


class CForceHead(ctypes.Structure):
    """``struct rp_force_head`` of csrc/ringplug.h: the first member of every state."""

    _fields_ = [("free_state", ctypes.c_void_p), ("token", ctypes.c_uint64)]


class CHill(ctypes.Structure):
    """``struct rp_hill`` of csrc/ringplug.h (rad/s, rad/s, rad²/s²)."""

    _fields_ = [("Omega", ctypes.c_double), ("kappa", ctypes.c_double), ("nu2", ctypes.c_double)]


check_mirror(CForceHead, "rp_force_head")
check_mirror(CHill, "rp_hill")

_tokens = itertools.count(1)


class StateRef:
    """A handle's reference to a C state owned by a REBOUNDx force or operators.

    Parameters
    ----------
    rebx : reboundx.Extras
        The extras the force or operators belong to, held weakly (the handle's
        simulation holds it; extras that are gone have freed every state).
    address : int
        The state's address (a struct starting with ``struct rp_force_head``).
    what : str
        What the state is, for the error message (e.g. ``"contact force"``).
    """

    def __init__(self, rebx: object, address: int, what: str) -> None:
        self._rebx = weakref.ref(rebx)
        self.address = int(address)
        self.what = what
        self._token = next(_tokens)
        lib.rp_state_set_token(self.address, self._token)

    def alive(self) -> bool:
        """True while the state is that of a force or operator still in ``rebx``."""
        rebx = self._rebx()
        return rebx is not None and bool(lib.rp_state_alive(ctypes.addressof(rebx),
                                                            self.address, self._token))

    def get(self) -> int:
        """The state's address; raises `StaleHandleError` once it is gone."""
        if not self.alive():
            raise StaleHandleError(
                f"this handle is stale: the simulation's REBOUNDx extras no longer hold its "
                f"{self.what} (removed, which freed its C state); add it anew"
            )
        return self.address

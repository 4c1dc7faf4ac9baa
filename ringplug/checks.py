"""Argument checks shared by the whole package: one place, one wording.

Every checker either returns the value normalised (a Python ``float``, ``int`` or
``str``) or raises an exception whose message is one line naming the parameter,
what it got and what is allowed:

* ``TypeError`` for a value of the wrong kind (a string or ``True`` where a number
  is expected, a float where an integer is expected);
* ``ValueError`` for a value of the right kind outside the allowed range;
* ``FileNotFoundError``, ``IsADirectoryError``, ``NotADirectoryError`` or
  ``PermissionError`` (all ``OSError``) for paths that cannot be read or written.

``bool`` is refused wherever a number is expected (``True`` is an ``int`` to Python,
never a time step to a user); numpy scalars are accepted (``np.int64`` as an
integer, ``np.float32`` as a real).
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import sys
from collections.abc import Iterable, Sequence
from numbers import Integral, Real
from typing import Any

import numpy as np

__all__ = [
    "real", "finite", "positive", "nonnegative", "in_range", "integer", "one_of",
    "finite_vector", "input_file", "output_file", "output_dir", "creatable_dir", "load_toml",
    "describe", "short", "unknown_names",
]


def unknown_names(names: Iterable[str], known: Iterable[str]) -> str:
    """``names`` (sorted, comma-separated) each with the closest known name, if any
    is close (`difflib.get_close_matches`): ``tua0 (did you mean tau0?)``."""
    import difflib

    known = sorted(known)
    out = []
    for name in sorted(names):
        close = difflib.get_close_matches(str(name), known, n=1)
        out.append(f"{name} (did you mean {close[0]}?)" if close else str(name))
    return ", ".join(out)


def short(x: float) -> str:
    """A number for a message: 4 significant digits, ``5.822e7`` rather than
    ``58223860.33151405`` or ``5.822e+07``."""
    text = f"{float(x):.4g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}e{int(exponent)}"
    return text


def describe(value: object) -> str:
    """``repr`` of a value plus its type where the repr hides it (``True (bool)``)."""
    r = repr(value)
    if len(r) > 60:
        r = r[:57] + "..."
    if isinstance(value, (bool, np.bool_, str, bytes)) or value is None:
        return f"{r} ({type(value).__name__})"
    return r


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


def _is_bool(value: object) -> bool:
    return isinstance(value, (bool, np.bool_))


def instance(name: str, value: object, cls: type | tuple[type, ...], what: str) -> None:
    """Raise TypeError ``<name> must be <what>, got <type>`` unless ``value`` is a ``cls``."""
    if not isinstance(value, cls):
        raise TypeError(f"{name} must be {what}, got {type(value).__name__}")


def real(name: str, value: object, unit: str = "") -> float:
    """A real number (not a bool) as a float; may be infinite or NaN."""
    if _is_bool(value) or not isinstance(value, Real):
        what = f" ({unit})" if unit else ""
        raise TypeError(f"{name} must be a real number{what}, got {describe(value)}")
    return float(value)


def finite(name: str, value: object, unit: str = "") -> float:
    """A finite real number as a float."""
    v = real(name, value, unit)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def positive(name: str, value: object, unit: str = "") -> float:
    """A finite real number > 0 as a float."""
    v = real(name, value, unit)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be finite and > 0{_unit(unit)}, got {v!r}")
    return v


def nonnegative(name: str, value: object, unit: str = "") -> float:
    """A finite real number >= 0 as a float."""
    v = real(name, value, unit)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name} must be finite and >= 0{_unit(unit)}, got {v!r}")
    return v


def in_range(name: str, value: object, lo: float | None = None, hi: float | None = None, *,
             lo_open: bool = False, hi_open: bool = False, unit: str = "") -> float:
    """A finite real in the interval from ``lo`` to ``hi`` (closed unless ``*_open``)."""
    v = real(name, value, unit)
    ok = math.isfinite(v)
    if lo is not None:
        ok = ok and (v > lo if lo_open else v >= lo)
    if hi is not None:
        ok = ok and (v < hi if hi_open else v <= hi)
    if not ok:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        a = "-inf" if lo is None else f"{lo:g}"
        b = "inf" if hi is None else f"{hi:g}"
        raise ValueError(f"{name} must be in {left}{a}, {b}{right}{_unit(unit)}, got {v!r}")
    return v


def integer(name: str, value: object, minimum: int | None = None,
            maximum: int | None = None) -> int:
    """An integer (Python or numpy, not a bool, not a float) in [minimum, maximum]."""
    if _is_bool(value) or not isinstance(value, Integral):
        raise TypeError(f"{name} must be an integer, got {describe(value)}")
    v = int(value)
    if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
        if maximum is None:
            allowed = f">= {minimum}"
        elif minimum is None:
            allowed = f"<= {maximum}"
        else:
            allowed = f"in [{minimum}, {maximum}]"
        raise ValueError(f"{name} must be an integer {allowed}, got {v}")
    return v


def one_of(name: str, value: object, choices: Iterable[str]) -> str:
    """One of the strings in ``choices``."""
    choices = tuple(choices)
    if not isinstance(value, str) or value not in choices:
        allowed = ", ".join(repr(c) for c in choices)
        raise ValueError(f"{name} must be one of {allowed}, got {describe(value)}")
    return value


def finite_vector(name: str, value: object, n: int, unit: str = "") -> list[float]:
    """A sequence of exactly ``n`` finite real numbers, as a list of floats."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) \
            or len(value) != n:
        raise ValueError(f"{name} must be a list of {n} finite numbers{_unit(unit)}, "
                         f"got {describe(value)}")
    out = []
    for i, x in enumerate(value):
        out.append(finite(f"{name}[{i}]", x, unit))
    return out


# ------------------------------------------------------------------- paths ---
def input_file(path: str | os.PathLike, what: str = "file") -> str:
    """A path to an existing, readable regular file; returned as ``str``."""
    p = os.fspath(path)
    if not isinstance(p, str) or not p:
        raise FileNotFoundError(errno.ENOENT, f"{what}: empty path")
    if not os.path.exists(p):
        raise FileNotFoundError(errno.ENOENT, f"{what} {p!r} does not exist")
    if os.path.isdir(p):
        raise IsADirectoryError(errno.EISDIR, f"{what} {p!r} is a directory, not a file")
    if not os.path.isfile(p):  # a FIFO or a device would block or never end
        raise OSError(errno.EINVAL, f"{what} {p!r} is not a regular file")
    if not os.access(p, os.R_OK):
        raise PermissionError(errno.EACCES, f"{what} {p!r} is not readable")
    return p


def output_dir(path: str | os.PathLike, what: str = "output directory",
               create: bool = False, quote: bool = True) -> str:
    """A directory files can be created in (made, with its parents, if ``create``)."""
    d = os.fspath(path) or "."
    if quote:
        what = f"{what} {d!r}"
    if create and not os.path.exists(d):
        try:
            os.makedirs(d, exist_ok=True)
        except OSError as exc:
            raise type(exc)(exc.errno, f"{what} cannot be created: {exc.strerror}") from None
    if not os.path.exists(d):
        raise FileNotFoundError(errno.ENOENT, f"{what} does not exist")
    if not os.path.isdir(d):
        raise NotADirectoryError(errno.ENOTDIR, f"{what} is not a directory")
    if not os.access(d, os.W_OK | os.X_OK):
        raise PermissionError(errno.EACCES, f"{what} is not writable")
    return d


def creatable_dir(path: str | os.PathLike, what: str = "output directory") -> str:
    """A directory that exists and is writable, or could be made (its nearest existing
    ancestor is a writable directory); nothing is created."""
    d = os.path.abspath(os.fspath(path) or ".")
    if os.path.exists(d):
        return output_dir(d, what=f"{what} {os.fspath(path)!r}", quote=False)
    parent = d
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise NotADirectoryError(errno.ENOTDIR, f"{what} {os.fspath(path)!r} cannot be made: "
                                 f"{parent!r} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PermissionError(errno.EACCES, f"{what} {os.fspath(path)!r} cannot be made: "
                              f"{parent!r} is not writable")
    # access() does not see read-only file systems (or /proc) for root: try it, undo it
    made = []
    try:
        p = d
        while not os.path.exists(p):
            made.append(p)
            p = os.path.dirname(p)
        os.makedirs(d)
    except OSError as exc:
        raise type(exc)(exc.errno, f"{what} {os.fspath(path)!r} cannot be made: "
                        f"{exc.strerror}") from None
    finally:
        for p in made:
            with contextlib.suppress(OSError):
                os.rmdir(p)
    return os.fspath(path)


def output_file(path: str | os.PathLike, *, overwrite: bool = False,
                what: str = "output file") -> str:
    """A path a new file can be written to: its directory exists and is writable, and
    it is not a directory; an existing file only with ``overwrite``."""
    p = os.fspath(path)
    if not isinstance(p, str) or not p:
        raise FileNotFoundError(errno.ENOENT, f"{what}: empty path")
    if os.path.isdir(p):
        raise IsADirectoryError(errno.EISDIR, f"{what} {p!r} is a directory")
    d = os.path.dirname(p) or "."
    output_dir(d, what=f"the directory {d!r} of {what} {p!r}", quote=False)
    if os.path.exists(p):
        if not overwrite:
            raise FileExistsError(errno.EEXIST, f"{what} {p!r} exists (pass --overwrite, "
                                  "overwrite=True, to replace it)")
        if not os.access(p, os.W_OK) and not os.access(os.path.dirname(p) or ".", os.W_OK):
            raise PermissionError(errno.EACCES, f"{what} {p!r} is not writable")
    return p


def load_toml(path: str | os.PathLike, what: str = "configuration file") -> dict[str, Any]:
    """Read a TOML file; every failure is one line naming the file and the problem."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    p = input_file(path, what)
    try:
        with open(p, "rb") as fh:
            raw = fh.read()
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what} {p!r} is not UTF-8 text (byte {exc.start}): is it a "
                         "TOML file?") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{what} {p!r} is not valid TOML: {exc}") from None

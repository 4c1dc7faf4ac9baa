"""HDF5 output of a ring-patch run; the same file is the run's checkpoint.

Layout (readable with plain h5py or xarray, no ringplug needed)::

    /                     attrs: format = "ringplug-run", format_version = 2,
                                 ringplug_version, rebound_version, reboundx_version,
                                 seed, config_toml (the full configuration as TOML),
                                 complete (1 once the run reached t_end), written (UTC),
                                 error (why the run stopped, if it did), sha256,
                                 sha256_config, sha256_checkpoint (see Integrity)
    /config               attrs: every configuration key (SI units)
    /timeseries/<name>    1-D float64, one entry per output time; /timeseries/t (s)
                          first.  Each dataset has a "units" attribute; those with
                          more than one accepted definition (c_x and c_x_box, t_v
                          and t_v_centred, omega_c and omega_c_both, ...) also a
                          "definition" (ringplug.diagnostics.DEFINITIONS).
    /snapshots/t          (n_snapshots,) s
    /snapshots/<q>        (n_snapshots, N) for q in x, y, z (m), vx, vy, vz (m/s)
    /summary              attrs: t_steady (s, start of the averaging window, NaN if
                          no steady state was found), and for each time-series
                          quantity <name>_mean, <name>_err (1-sigma, block averaging),
                          <name>_definition where the definition is labelled
    /checkpoint/simulation   uint8: REBOUND's binary of the simulation at the last
                             checkpoint (load with rebound.Simulation after writing
                             the bytes to a file; ringplug must be imported first so
                             its integrators are registered)
    /checkpoint/<name>       arrays of ringplug's own state (contact history, ...)

Resume (`ringplug.Patch.resume`) continues from /checkpoint with the stored
configuration; only the run length (orbits or t_end) may change, to extend the run.

Integrity (format_version 2).  Every dataset carries HDF5's Fletcher-32 checksum
filter, so plain h5py reading a damaged chunk fails instead of returning wrong
numbers.  Attributes have no filter, so the root also holds three SHA-256 digests
(hex strings), each over a canonical serialisation (name, dtype, shape, bytes) of
what it covers, computed from the file as written:

    sha256_config       /config attributes and the root config_toml
    sha256_checkpoint   every dataset of /checkpoint
    sha256              everything in the file except these three digests

`read_run` recomputes all three and refuses a file whose digest differs
(`RunFileError`, naming the part: configuration, checkpoint or data), so a stored
configuration edited after the run was written, or bytes overwritten anywhere in
the file, are reported instead of resumed or summarised.  Files of format_version 1
(no digests) are read without this check.

A file is never half-written: every write goes to ``<path>.tmp`` and is then
renamed over ``<path>`` (atomic on POSIX), so an interrupted run, a full disk or a
killed process leaves the last complete checkpoint in place.  One process writes a
given run file at a time: a writer holds an exclusive ``flock`` on ``<path>.lock``
(`writer_lock`) for as long as it runs, a second writer is refused with
`RunFileBusy`, and only the lock holder touches ``<path>.tmp``.  The lock dies with
its process, so a kill -9 never leaves a file locked.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import time
from collections.abc import Iterator, Mapping
from typing import Any

import h5py
import numpy as np

from . import checks

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no locking
    fcntl = None

__all__ = ["FORMAT", "FORMAT_VERSION", "RunFileBusy", "RunFileError", "RunRecord", "read_run",
           "write_run", "writer_lock"]

FORMAT = "ringplug-run"
FORMAT_VERSION = 2
_DIGESTS = ("sha256", "sha256_config", "sha256_checkpoint")


class RunFileError(ValueError):
    """A file that is not a readable ringplug run file: not HDF5, truncated, of another
    format, or damaged (a checksum does not match)."""


class RunFileBusy(RuntimeError):
    """The run file is being written by another process (it holds the writer lock)."""


class RunRecord:
    """Everything one run file holds, in memory.

    Attributes
    ----------
    attrs : dict
        Root attributes (provenance, ``config_toml``, ``complete``).
    config : dict
        Configuration keys and values (SI).
    timeseries : dict[str, numpy.ndarray]
        One array per quantity, ``"t"`` (s) included.
    units : dict[str, str]
        Units of each time-series quantity.
    snapshots : dict[str, numpy.ndarray]
        ``"t"`` and the (n_snapshots, N) arrays x, y, z, vx, vy, vz.
    summary : dict
        Steady-state means and errors.
    checkpoint : dict[str, numpy.ndarray]
        ``"simulation"`` (REBOUND binary as uint8) and ringplug's own state arrays.
    """

    def __init__(self) -> None:
        self.attrs: dict[str, Any] = {}
        self.config: dict[str, Any] = {}
        self.timeseries: dict[str, np.ndarray] = {}
        self.units: dict[str, str] = {}
        self.snapshots: dict[str, np.ndarray] = {}
        self.summary: dict[str, Any] = {}
        self.checkpoint: dict[str, np.ndarray] = {}


_JSON_PREFIX = "json:"  # an attribute holding a table, as JSON


def _attr_value(v: Any) -> Any:
    if v is None:
        return "None"
    if isinstance(v, (list, tuple)):
        return np.asarray(v)
    if isinstance(v, dict):  # a table-valued configuration key (size_distribution)
        return _JSON_PREFIX + json.dumps(v, sort_keys=True)
    return v


# ------------------------------------------------------------------ locking ---
_HELD: dict[str, list] = {}  # realpath -> [fd, depth] of the locks this process holds


def _lock_path(path: str) -> str:
    return path + ".lock"


@contextlib.contextmanager
def writer_lock(path: str | os.PathLike) -> Iterator[None]:
    """Hold the one-writer lock of run file ``path`` (re-entrant within a process).

    Raises
    ------
    RunFileBusy
        Another process holds it.
    OSError
        The lock file cannot be created (directory missing or not writable).
    """
    p = os.fspath(path)
    key = os.path.realpath(p)
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield
        finally:
            _HELD[key][1] -= 1
        return
    if fcntl is None:  # pragma: no cover
        yield
        return
    lock = _lock_path(p)
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                os.close(fd)
                raise
            other = os.read(fd, 32).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise RunFileBusy(f"{p!r} is being written by another process (pid {other}); "
                              "wait for it to finish or write elsewhere") from None
        # The previous holder unlinks the lock file on release: if ours was unlinked
        # after we opened it, a third process may lock a new one, so start again.
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    os.write(fd, str(os.getpid()).encode())
    _HELD[key] = [fd, 1]
    try:
        tmp = p + ".tmp"
        if os.path.exists(tmp):  # left by a killed writer: nobody else can be writing it
            os.remove(tmp)
        yield
    finally:
        del _HELD[key]
        with contextlib.suppress(OSError):
            os.remove(lock)
        os.close(fd)


# ------------------------------------------------------------------ digests ---
def _feed_attrs(h: Any, obj: Any, skip: tuple[str, ...] = ()) -> None:
    for k in sorted(obj.attrs):
        if k in skip:
            continue
        v = obj.attrs[k]
        h.update(b"A" + k.encode() + b"\0")
        if isinstance(v, str):
            h.update(b"s" + v.encode("utf-8", "surrogatepass"))
        elif isinstance(v, bytes):
            h.update(b"b" + v)
        else:
            a = np.asarray(v)
            if a.dtype.kind in "OUS":
                h.update(b"o" + repr(a.tolist()).encode())
            else:
                h.update(a.dtype.str.encode() + repr(a.shape).encode()
                         + np.ascontiguousarray(a).tobytes())
        h.update(b"\0")


def _feed_tree(h: Any, group: Any, prefix: str) -> None:
    _feed_attrs(h, group, skip=_DIGESTS if prefix == "/" else ())
    for name in sorted(group):
        obj = group[name]
        path = prefix + name
        if isinstance(obj, h5py.Group):
            h.update(b"G" + path.encode() + b"\0")
            _feed_tree(h, obj, path + "/")
        else:
            a = obj[()]
            a = np.asarray(a)
            h.update(b"D" + path.encode() + b"\0" + a.dtype.str.encode()
                     + repr(a.shape).encode() + b"\0")
            h.update(np.ascontiguousarray(a).tobytes())
            _feed_attrs(h, obj)


def _digests(f: h5py.File) -> dict[str, str]:
    whole = hashlib.sha256()
    _feed_tree(whole, f, "/")
    config = hashlib.sha256()
    config.update(str(f.attrs.get("config_toml", "")).encode())
    if "config" in f:
        _feed_attrs(config, f["config"])
    ckpt = hashlib.sha256()
    if "checkpoint" in f:
        _feed_tree(ckpt, f["checkpoint"], "/checkpoint/")
    return {"sha256": whole.hexdigest(), "sha256_config": config.hexdigest(),
            "sha256_checkpoint": ckpt.hexdigest()}


# ------------------------------------------------------------------ writing ---
def write_run(path: str | os.PathLike, rec: RunRecord) -> None:
    """Write ``rec`` to ``path`` atomically (temporary file, then rename), with a
    Fletcher-32 checksum on every dataset and the SHA-256 digests of the module doc.

    Parameters
    ----------
    path : str or PathLike
        Destination HDF5 file.
    rec : RunRecord
        What to write.

    Raises
    ------
    RunFileBusy
        Another process is writing ``path``.
    OSError
        The file cannot be written (directory missing or not writable, disk full);
        an existing ``path`` is then left as it was.
    """
    from .diagnostics import DEFINITIONS

    path = checks.output_file(path, overwrite=True, what="run file")
    tmp = path + ".tmp"
    with writer_lock(path):
        try:
            with h5py.File(tmp, "w") as f:
                f.attrs["format"] = FORMAT
                f.attrs["format_version"] = FORMAT_VERSION
                f.attrs["written"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
                for k, v in rec.attrs.items():
                    if k not in _DIGESTS:
                        f.attrs[k] = _attr_value(v)
                g = f.create_group("config")
                for k, v in rec.config.items():
                    g.attrs[k] = _attr_value(v)
                g = f.create_group("timeseries")
                for k, v in rec.timeseries.items():
                    d = g.create_dataset(k, data=np.asarray(v, dtype=float), fletcher32=True)
                    d.attrs["units"] = rec.units.get(k, "")
                    if k in DEFINITIONS:  # a quantity other codes define differently
                        d.attrs["definition"] = DEFINITIONS[k]
                g = f.create_group("snapshots")
                for k, v in rec.snapshots.items():
                    g.create_dataset(k, data=np.asarray(v), compression="gzip", shuffle=True,
                                     fletcher32=True)
                g = f.create_group("summary")
                for k, v in rec.summary.items():
                    g.attrs[k] = _attr_value(v)
                g = f.create_group("checkpoint")
                for k, v in rec.checkpoint.items():
                    g.create_dataset(k, data=np.asarray(v), fletcher32=True)
                f.flush()
                for k, v in _digests(f).items():
                    f.attrs[k] = v
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)


# ------------------------------------------------------------------ reading ---
def _decode(v: Any) -> Any:
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, str) and v == "None":
        return None
    if isinstance(v, str) and v.startswith(_JSON_PREFIX):
        return json.loads(v[len(_JSON_PREFIX):])
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _attrs(obj: Mapping) -> dict[str, Any]:
    return {k: _decode(v) for k, v in obj.items()}


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


_PARTS = {"sha256_config": "its stored configuration (/config, config_toml)",
          "sha256_checkpoint": "its checkpoint (/checkpoint)",
          "sha256": "its data"}


def _verify(f: h5py.File, where: str) -> None:
    stored = {k: _decode(f.attrs.get(k)) for k in _DIGESTS}
    if any(v is None for v in stored.values()):
        raise RunFileError(f"{where} has no checksums (format_version 2 files always do): "
                           "damaged or edited")
    got = _digests(f)
    for k in ("sha256_config", "sha256_checkpoint", "sha256"):
        if got[k] != stored[k]:
            raise RunFileError(f"{where} is damaged or was edited after it was written: "
                               f"{_PARTS[k]} does not match its SHA-256 checksum")


def read_run(path: str | os.PathLike, *, verify: bool = True) -> RunRecord:
    """Read a run file written by `write_run`, checking its checksums.

    Parameters
    ----------
    path : str or PathLike
        The run file.
    verify : bool
        Recompute the SHA-256 digests and compare (default).  Fletcher-32 is checked
        by HDF5 on every read regardless.

    Raises
    ------
    FileNotFoundError, IsADirectoryError, PermissionError
        ``path`` missing, a directory, or unreadable.
    RunFileError
        Not HDF5, truncated, not a ringplug run file, of a newer format version,
        or damaged (a Fletcher-32 or SHA-256 checksum does not match).
    """
    p = checks.input_file(path, "run file")
    where = repr(p)
    try:
        is_hdf5 = h5py.is_hdf5(p)
    except OSError as exc:
        raise RunFileError(f"{where} cannot be read: {_one_line(exc)}") from None
    if not is_hdf5:
        raise RunFileError(f"{where} is not an HDF5 file, so not a ringplug run file")
    rec = RunRecord()
    try:
        with h5py.File(p, "r") as f:
            if _decode(f.attrs.get("format")) != FORMAT:
                raise RunFileError(f"{where} is not a ringplug run file (no format = "
                                   f"{FORMAT!r} attribute)")
            version = f.attrs.get("format_version")
            if not isinstance(version, (int, np.integer)) or not 1 <= int(version):
                raise RunFileError(f"{where} has an unreadable format_version {version!r}")
            if int(version) > FORMAT_VERSION:
                raise RunFileError(f"{where} has format_version {int(version)}; this "
                                   f"ringplug reads <= {FORMAT_VERSION}")
            if verify and int(version) >= 2:
                _verify(f, where)
            rec.attrs = {k: v for k, v in _attrs(f.attrs).items() if k not in _DIGESTS}
            rec.config = _attrs(f["config"].attrs)
            for k, d in f["timeseries"].items():
                rec.timeseries[k] = d[()]
                rec.units[k] = _decode(d.attrs.get("units", ""))
            rec.snapshots = {k: d[()] for k, d in f["snapshots"].items()}
            rec.summary = _attrs(f["summary"].attrs)
            rec.checkpoint = {k: d[()] for k, d in f["checkpoint"].items()}
    except RunFileError:
        raise
    except KeyError as exc:
        raise RunFileError(f"{where} is damaged: {_one_line(exc)}") from None
    except (OSError, ValueError, TypeError, RuntimeError, UnicodeError, AttributeError) as exc:
        raise RunFileError(f"{where} is damaged or truncated: {_one_line(exc)}") from None
    return rec

"""HDF5 output of a ring-patch run; the same file is the run's checkpoint.

Layout (format_version 3; readable with plain h5py, and with xarray:
``xarray.open_dataset(path, group="timeseries", engine="h5netcdf")`` gives every
series against its time coordinate ``t``, ``group="snapshots"`` the particles against
``(t, particle)``, ``group="summary"`` the summary values)::

    /                     attrs: format = "ringplug-run", format_version = 3 (int),
                                 ringplug_version, rebound_version, reboundx_version,
                                 seed (int), config_toml (the full configuration as
                                 TOML), complete (bool: the run reached t_end),
                                 written (UTC), error (why the run stopped, only if it
                                 did), cpu_seconds and wall_seconds (s: what the run
                                 cost up to its last save, summed over resumed
                                 segments; cpu counts every thread), worker
                                 (host/name of the Dask worker of the last segment,
                                 sweeps only), reboundx_user_effects (JSON text:
                                 the REBOUNDx forces and operators present at the
                                 save that are not ringplug's, a list of {"kind":
                                 "force"|"operator", "name", "type": a force's
                                 "pos"/"vel"/"none", an operator's "updater"/
                                 "recorder", "n_params": parameters set on the
                                 effect}; "[]" for none; `ringplug.effects`), sha256,
                                 sha256_config, sha256_checkpoint (see Integrity)
    /config               attrs: every configuration key that is set, typed (numbers,
                          strings, float arrays; unset keys are absent), SI units
    /timeseries/t         (n_outputs,) s: an HDF5 dimension scale
    /timeseries/<name>    (n_outputs,) float64, its dimension attached to t
    /snapshots/t          (n_snapshots,) s: dimension scale
    /snapshots/particle   (N,) particle index: dimension scale
    /snapshots/<q>        (n_snapshots, N): x, y, z (m), vx, vy, vz (m/s), r (m),
                          m (kg) float64 and id (int64, the particle's index)
    /integrity/timeseries (n_blocks,) SHA-256 (hex) of the time series' rows, in blocks
                          of 256 outputs
    /integrity/snapshots  (n_snapshots,) SHA-256 (hex) of each snapshot
    /body/<name>          scalars: the frequencies at the guiding centre the run used
                          (Omega, kappa in rad/s; nu2 in rad^2/s^2, which may be < 0;
                          Psi, the shear rate, in rad/s; period = 2 pi/Omega in s),
                          with units and long_name (absent in files written before)
    /summary/<name>       scalars: t_steady (s), steady (bool), steady_reason,
                          steady_tested, steady_window_outputs, and for each averaged
                          series <name>_mean, <name>_err (1-sigma, block averaging),
                          <name>_definition where it has more than one definition,
                          the contact scheme and its measured restitution and
                          duration; empty until the run is complete
    /checkpoint/simulation   uint8: REBOUND's binary of the simulation at the last
                             checkpoint (load with rebound.Simulation after writing
                             the bytes to a file; ringplug must be imported first so
                             its integrators are registered)
    /checkpoint/<name>       arrays of ringplug's own state (contact history,
                             streaming sums, the last measurement's time and impacts)

Every dataset has ``units`` and ``long_name`` attributes
(`ringplug.recorder.QUANTITIES`: UDUNITS strings, ``"1"`` for a dimensionless
number, also for t_v and w_r, which are in particle radii (the ``rp`` series) as their
long names say; text values have a long_name only); a series
with more than one accepted definition (c_x and c_x_box, t_v and t_v_centred,
omega_c and omega_c_both, ...) also a ``definition``
(`ringplug.diagnostics.DEFINITIONS`).

Resume (`ringplug.Patch.resume`) continues from /checkpoint with the stored
configuration; only the run length (orbits or t_end) may change, to extend the run.
REBOUND's checkpoint does not hold REBOUNDx effects: a run whose reboundx_user_effects
lists forces or updater operators continues only once the resumed simulation has them
again (added in Python; `ringplug run --resume` refuses such a file); missing recorder
operators are only warned about (they do not change the run).

Appending.  A run writes its file once (`write_run`) and then, at each checkpoint,
appends (`append_run`): the new outputs and snapshots go to the end of resizable
datasets, and only the checkpoint, the attributes and the summary are rewritten, so a
checkpoint costs the same after 10 outputs as after 10,000.

Crash safety.  An append changes the file in place under a rollback journal,
``<path>.journal``: before any byte of the file as it was is overwritten, the old
bytes go to the journal (with their offset and a CRC), and the journal is removed
when the append is complete.  A run killed mid-append (Ctrl-C, SIGTERM, kill -9, a
full disk) leaves the journal; the next writer (`writer_lock`) or reader
(`read_run`) restores the old bytes and the old length from it, which gives back
the file of the previous checkpoint exactly.  (This covers the death of the
process; like the rename of a new file it does not fsync, so it does not promise
the same across a power failure.)  Readers and an append exclude each other with
``flock`` on the run file: an append needs the exclusive lock, `read_run` (and
HDF5's own file locking in any h5py or xarray reader) takes a shared one; when a
reader holds the file open, the checkpoint is written as a new file renamed over
the old one instead, which readers do not notice.

Integrity.  Every chunked dataset carries HDF5's Fletcher-32 checksum filter, so
plain h5py reading a damaged chunk fails instead of returning wrong numbers.
Attributes and scalars have no filter, so the root also holds three SHA-256
digests (hex strings), each over a canonical serialisation (name, dtype, shape,
bytes) of what it covers, computed from the file as written:

    sha256_config       /config attributes and the root config_toml
    sha256_checkpoint   every dataset of /checkpoint
    sha256              everything in the file except these three digests and the
                        rows of the time series and the snapshots, which /integrity
                        covers block by block and snapshot by snapshot (so a
                        checkpoint hashes only what it appends)

`read_run` recomputes them all and refuses a file whose digest differs
(`RunFileError`, naming the part: configuration, checkpoint or data), so a stored
configuration edited after the run was written, or bytes overwritten anywhere in
the file, are reported instead of resumed or summarised.  Files of format_version
2 (the whole file rewritten at each checkpoint, summary as attributes) are read and
checked as they were written, and a resumed one is written anew in version 3;
version 1 files (no digests) are read without the check.

One process writes a given run file at a time: a writer holds an exclusive
``flock`` on ``<path>.lock`` (`writer_lock`) for as long as it runs, a second
writer is refused with `RunFileBusy`, and only the lock holder touches
``<path>.tmp`` and ``<path>.journal``.  The lock dies with its process, so a kill -9
never leaves a file locked.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import struct
import time
import zlib
from collections.abc import Iterator, Mapping
from typing import Any

import h5py
import numpy as np

from . import checks

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no locking
    fcntl = None

__all__ = ["FORMAT", "FORMAT_VERSION", "RunFileBusy", "RunFileError", "RunRecord", "append_run",
           "read_run", "roll_back", "save_run", "write_run", "writer_lock"]

FORMAT = "ringplug-run"
FORMAT_VERSION = 3
_DIGESTS = ("sha256", "sha256_config", "sha256_checkpoint")

#: /body: the run's frequencies, name -> (units, long_name).
BODY = {
    "Omega": ("rad/s", "circular (orbital) frequency at the guiding centre"),
    "kappa": ("rad/s", "epicyclic frequency at the guiding centre"),
    "nu2": ("rad^2/s^2", "square of the vertical frequency at the guiding centre "
                         "(negative: vertically unstable)"),
    "Psi": ("rad/s", "shear rate (kappa^2 - 4 Omega^2)/(2 Omega); -1.5 Omega for a "
                     "Keplerian disk"),
    "period": ("s", "orbital period 2 pi/Omega"),
}
# Snapshot datasets of one row per snapshot, covered by /snapshots/sha256.
_SNAP_ROWS = ("x", "y", "z", "vx", "vy", "vz", "r", "m", "id")
_TS_CHUNK = 256
_CKPT_CHUNK_BYTES = 1 << 18
# Checkpoint datasets: name -> (units, long_name).
_CKPT_NAMES = {
    "simulation": ("1", "REBOUND binary of the simulation at the checkpoint (bytes)"),
    "measure_t": ("s", "time of the last measurement before the checkpoint"),
    "measure_impacts": ("1", "impacts counted at the last measurement before the checkpoint"),
    "ids": ("1", "particle id (initial index) of each particle in the simulation's order"),
}


class RunFileError(ValueError):
    """A file that is not a readable ringplug run file: not HDF5, truncated, of another
    format, or damaged (a checksum does not match)."""


class RunFileBusy(RuntimeError):
    """The run file is being written by another process (it holds the writer lock)."""


class RunRecord:
    """Everything one run file holds, in memory (what `read_run` returns).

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
        ``"t"`` and the (n_snapshots, N) arrays x, y, z, vx, vy, vz, r, m, id (files
        before version 3: x ... vz only).
    summary : dict
        Steady-state means and errors.
    body : dict[str, float]
        The run's frequencies (`BODY`: Omega, kappa, nu2, Psi, period; SI); empty for
        files written before ringplug stored them.
    checkpoint : dict[str, numpy.ndarray]
        ``"simulation"`` (REBOUND binary as uint8) and ringplug's own state arrays.
    format_version : int
        Of the file read (`FORMAT_VERSION` for one built in memory).
    """

    def __init__(self) -> None:
        self.attrs: dict[str, Any] = {}
        self.config: dict[str, Any] = {}
        self.timeseries: dict[str, np.ndarray] = {}
        self.units: dict[str, str] = {}
        self.snapshots: dict[str, np.ndarray] = {}
        self.summary: dict[str, Any] = {}
        self.body: dict[str, float] = {}
        self.checkpoint: dict[str, np.ndarray] = {}
        self.format_version = FORMAT_VERSION


_JSON_PREFIX = "json:"  # an attribute holding a table, as JSON


def _attr_value(v: Any) -> Any:
    """A Python value as a typed HDF5 attribute value (None is not stored)."""
    if isinstance(v, dict):  # a table-valued configuration key (size_distribution)
        return _JSON_PREFIX + json.dumps(v, sort_keys=True)
    if isinstance(v, (bool, np.bool_)):
        return np.bool_(v)
    if isinstance(v, (int, np.integer)):
        return np.int64(v)
    if isinstance(v, (float, np.floating)):
        return np.float64(v)
    if isinstance(v, (list, tuple)):
        return np.asarray(v, dtype=np.float64)
    return v


# ------------------------------------------------------------------ locking ---
_HELD: dict[str, list] = {}  # realpath -> [fd, depth] of the locks this process holds


def _lock_path(path: str) -> str:
    return path + ".lock"


def _journal_path(path: str) -> str:
    return path + ".journal"


@contextlib.contextmanager
def writer_lock(path: str | os.PathLike) -> Iterator[None]:
    """Hold the one-writer lock of run file ``path`` (re-entrant within a process).

    Taking it restores a file left mid-append by a killed writer (`roll_back`).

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
        roll_back(p)
        yield
    finally:
        del _HELD[key]
        with contextlib.suppress(OSError):
            os.remove(lock)
        os.close(fd)


def _flock(fd: int, kind: int, wait: float) -> bool:
    """flock ``fd`` (LOCK_SH or LOCK_EX), retrying for up to ``wait`` seconds."""
    if fcntl is None:  # pragma: no cover
        return True
    deadline = time.monotonic() + wait
    while True:
        try:
            fcntl.flock(fd, kind | fcntl.LOCK_NB)
            return True
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.02)


# ------------------------------------------------------------------ journal ---
_J_MAGIC = b"RPJRNL1\n"
_J_HEAD = struct.Struct("<QI")      # original size, CRC32 of it
_J_REC = struct.Struct("<QQI")      # offset, length, CRC32 of the old bytes


class _Journal:
    """The run file opened for an in-place append, as a file object for h5py, keeping
    a rollback journal of every byte of the original file it overwrites."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.fd = os.open(path, os.O_RDWR)
        self.jfd = -1
        try:
            self.size0 = os.fstat(self.fd).st_size
            self.jfd = os.open(_journal_path(path), os.O_WRONLY | os.O_CREAT | os.O_TRUNC,
                               0o644)
            size = struct.pack("<Q", self.size0)
            _write_all(self.jfd, _J_MAGIC + _J_HEAD.pack(self.size0, zlib.crc32(size)))
        except BaseException:
            self.close()
            raise
        self.pos = 0
        self._saved: list[tuple[int, int]] = []  # sorted, disjoint saved intervals
        self.failed: OSError | None = None

    # what h5py's fileobj driver calls
    def seek(self, offset: int, whence: int = 0) -> int:
        if whence == 0:
            self.pos = offset
        elif whence == 1:
            self.pos += offset
        else:
            self.pos = os.fstat(self.fd).st_size + offset
        return self.pos

    def tell(self) -> int:
        return self.pos

    def readinto(self, b: Any) -> int:
        n = os.preadv(self.fd, [b], self.pos)
        self.pos += n
        return n

    def read(self, n: int = -1) -> bytes:
        if n < 0:
            n = max(0, os.fstat(self.fd).st_size - self.pos)
        data = os.pread(self.fd, n, self.pos)
        self.pos += len(data)
        return data

    # A failed write (disk full) is not raised into HDF5, whose file-object driver
    # cannot pass it on: it is kept in ``failed``, later writes are skipped, and the
    # append raises it and rolls back once HDF5 returns.
    def write(self, b: Any) -> int:
        mv = memoryview(b).cast("B")
        n = len(mv)
        if self.failed is None:
            try:
                if self.pos < self.size0:
                    self._save(self.pos, min(self.pos + n, self.size0))
                done = 0
                while done < n:
                    done += os.pwrite(self.fd, mv[done:], self.pos + done)
            except OSError as exc:
                self.failed = exc
        self.pos += n
        return n

    def truncate(self, size: int | None = None) -> int:
        size = self.pos if size is None else size
        if self.failed is None:
            try:
                if size < self.size0:
                    self._save(size, self.size0)
                os.ftruncate(self.fd, size)
            except OSError as exc:
                self.failed = exc
        return size

    def flush(self) -> None:
        pass

    def _save(self, a: int, b: int) -> None:
        """Journal the original bytes of [a, b) not journaled yet."""
        gaps, cur = [], a
        for s, e in self._saved:
            if e <= cur:
                continue
            if s >= b:
                break
            if s > cur:
                gaps.append((cur, s))
            cur = max(cur, e)
        if cur < b:
            gaps.append((cur, b))
        for s, e in gaps:
            old = os.pread(self.fd, e - s, s)
            _write_all(self.jfd, _J_REC.pack(s, len(old), zlib.crc32(old)) + old)
        if gaps:
            self._saved = _merge(self._saved + gaps)

    def commit(self) -> None:
        """The append is complete: drop the journal."""
        os.close(self.jfd)
        self.jfd = -1
        os.remove(_journal_path(self.path))

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1
        if self.jfd >= 0:
            os.close(self.jfd)
            self.jfd = -1


def _write_all(fd: int, data: bytes) -> None:
    mv = memoryview(data)
    while mv:
        mv = mv[os.write(fd, mv):]


def _merge(iv: list[tuple[int, int]]) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for s, e in sorted(iv):
        if out and s <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], e))
        else:
            out.append((s, e))
    return out


def roll_back(path: str | os.PathLike) -> bool:
    """Restore a run file that an append left half-written (its ``.journal`` exists):
    the original bytes back in place, the original length; then remove the journal.

    Only the writer-lock holder may call it (`writer_lock` and `read_run` do).
    Returns True if there was something to undo.
    """
    p = os.fspath(path)
    jp = _journal_path(p)
    try:
        with open(jp, "rb") as fh:
            data = fh.read()
    except FileNotFoundError:
        return False
    head = len(_J_MAGIC) + _J_HEAD.size
    if len(data) >= head and data.startswith(_J_MAGIC) and os.path.exists(p):
        size0, crc = _J_HEAD.unpack_from(data, len(_J_MAGIC))
        if zlib.crc32(struct.pack("<Q", size0)) == crc:
            fd = os.open(p, os.O_RDWR)
            try:
                i = head
                while i + _J_REC.size <= len(data):
                    off, n, c = _J_REC.unpack_from(data, i)
                    old = data[i + _J_REC.size:i + _J_REC.size + n]
                    if len(old) != n or zlib.crc32(old) != c:
                        break  # torn last record: its overwrite never started
                    os.pwrite(fd, old, off)
                    i += _J_REC.size + n
                os.ftruncate(fd, size0)
                os.fsync(fd)
            finally:
                os.close(fd)
    # a journal without a complete header: the file was not touched yet
    os.remove(jp)
    return True


# ------------------------------------------------------------------ digests ---
def _feed_attrs(h: Any, obj: Any, skip: tuple[str, ...] = ()) -> None:
    for k in sorted(obj.attrs):
        if k in skip or k in ("DIMENSION_LIST", "REFERENCE_LIST"):
            continue  # object references: the dimension scales are fed as datasets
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


def _feed_tree(h: Any, group: Any, prefix: str, rows: Any = ()) -> None:
    """Feed ``group`` and everything below it; of the datasets named in ``rows`` (or
    whose group is) only the name, dtype, shape and attributes: their rows have
    digests of their own in /integrity."""
    _feed_attrs(h, group, skip=_DIGESTS if prefix == "/" else ())
    for name in sorted(group):
        obj = group[name]
        path = prefix + name
        if isinstance(obj, h5py.Group):
            h.update(b"G" + path.encode() + b"\0")
            _feed_tree(h, obj, path + "/", rows)
        elif path in rows or prefix in rows:
            h.update(b"R" + path.encode() + b"\0" + obj.dtype.str.encode()
                     + repr(obj.shape).encode() + b"\0")
            _feed_attrs(h, obj)
        else:
            a = obj[()]
            a = np.asarray(a)
            h.update(b"D" + path.encode() + b"\0" + a.dtype.str.encode()
                     + repr(a.shape).encode() + b"\0")
            if a.dtype.kind == "O":
                h.update(repr(a.tolist()).encode())
            else:
                h.update(np.ascontiguousarray(a).tobytes())
            _feed_attrs(h, obj)


def _row_digest(t: float, rows: Mapping[str, np.ndarray]) -> bytes:
    """SHA-256 (hex) of one snapshot: its time and every row dataset's row."""
    h = hashlib.sha256(np.float64(t).tobytes())
    for q in sorted(rows):
        a = np.ascontiguousarray(rows[q])
        h.update(q.encode() + b"\0" + a.dtype.str.encode() + b"\0" + a.tobytes())
    return h.hexdigest().encode()


def _block_digests(ts: Mapping[str, np.ndarray], b0: int, n: int) -> list[bytes]:
    """SHA-256 (hex) of the time series' rows in blocks of _TS_CHUNK, from block b0."""
    out = []
    keys = sorted(ts)
    for b in range(b0, -(-n // _TS_CHUNK)):
        h = hashlib.sha256()
        for k in keys:
            a = np.ascontiguousarray(ts[k][b * _TS_CHUNK:min(n, (b + 1) * _TS_CHUNK)],
                                     dtype=np.float64)
            h.update(k.encode() + b"\0" + a.tobytes())
        out.append(h.hexdigest().encode())
    return out


# Datasets whose rows /integrity covers (format_version 3): all of /timeseries, and the
# per-snapshot datasets of /snapshots.
_ROWS = frozenset({"/timeseries/", "/snapshots/t", *(f"/snapshots/{q}" for q in _SNAP_ROWS)})


def _digests(f: h5py.File, version: int = FORMAT_VERSION) -> dict[str, str]:
    whole = hashlib.sha256()
    _feed_tree(whole, f, "/", _ROWS if version >= 3 else ())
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
def _describe(d: Any, name: str, units: str | None = None) -> None:
    from .diagnostics import DEFINITIONS
    from .recorder import quantity

    q = quantity(name)
    u = q.units if units is None else units
    if d.dtype.kind not in "OSU":  # text has no units
        d.attrs["units"] = u if u else "1"
    d.attrs["long_name"] = q.long_name or name
    if name in DEFINITIONS:  # a quantity other codes define differently
        d.attrs["definition"] = DEFINITIONS[name]


def _series(g: h5py.Group, name: str, dtype: Any, row: tuple[int, ...], chunk: int,
            **filters: Any) -> h5py.Dataset:
    if name in g:
        return g[name]
    return g.create_dataset(name, shape=(0, *row), maxshape=(None, *row), dtype=dtype,
                            chunks=(chunk, *row), fletcher32=True, **filters)


def _append_rows(f: h5py.File, rec: Any, n_out0: int, n_snap0: int) -> None:
    """Write time-series rows from ``n_out0`` and snapshots from ``n_snap0`` on."""
    from .recorder import SNAPSHOT_QUANTITIES, quantity

    ts = rec.timeseries
    g = f.require_group("timeseries")
    integrity = f.require_group("integrity")
    if ts:
        n = len(ts["t"])
        tscale = _series(g, "t", np.float64, (), _TS_CHUNK)
        if not tscale.is_scale:
            tscale.make_scale("t")
            _describe(tscale, "t", "s")
        for k in ("t", *[k for k in ts if k != "t"]):
            d = _series(g, k, np.float64, (), _TS_CHUNK)
            if k != "t" and not d.attrs.get("long_name"):
                _describe(d, k, quantity(k).units or getattr(rec, "units", {}).get(k))
                d.dims[0].attach_scale(tscale)
            if d.shape != (n,):
                d.resize((n,))
            if n > n_out0:
                d[n_out0:n] = np.asarray(ts[k], dtype=np.float64)[n_out0:n]
        blocks = _series(integrity, "timeseries", "S64", (), 64)
        if not blocks.attrs.get("long_name"):
            blocks.attrs["long_name"] = (f"SHA-256 of the time series' rows in blocks of "
                                         f"{_TS_CHUNK} outputs")
        b0 = min(n_out0 // _TS_CHUNK, len(blocks))
        new = _block_digests(ts, b0, n)
        blocks.resize((b0 + len(new),))
        if new:
            blocks[b0:] = new
    sn = rec.snapshots
    g = f.require_group("snapshots")
    if sn and len(sn.get("t", ())):
        ns = len(sn["t"])
        rows = [q for q in _SNAP_ROWS if q in sn]
        npart = sn[rows[0]].shape[1]
        tscale = _series(g, "t", np.float64, (), 64)
        if not tscale.is_scale:
            tscale.make_scale("t")
            _describe(tscale, "t", "s")
            tscale.attrs["long_name"] = SNAPSHOT_QUANTITIES["t"].long_name
            pscale = g.create_dataset("particle", data=np.arange(npart, dtype=np.int64))
            pscale.make_scale("particle")
            pscale.attrs["units"] = "1"
            pscale.attrs["long_name"] = "particle index"
        pscale = g["particle"]
        digest = _series(integrity, "snapshots", "S64", (), 64)
        if not digest.attrs.get("long_name"):
            digest.attrs["long_name"] = "SHA-256 of each snapshot (its time and rows)"
        if tscale.shape != (ns,):
            tscale.resize((ns,))
            digest.resize((ns,))
        for q in rows:
            a = np.asarray(sn[q])
            d = _series(g, q, a.dtype, (npart,), 1, compression="gzip",
                        compression_opts=1, shuffle=True)
            if not d.attrs.get("long_name"):
                q_ = SNAPSHOT_QUANTITIES.get(q)
                d.attrs["units"] = q_.units if q_ else "1"
                d.attrs["long_name"] = q_.long_name if q_ else q
                d.dims[0].attach_scale(tscale)
                d.dims[1].attach_scale(pscale)
            if d.shape != (ns, npart):
                d.resize((ns, npart))
            if ns > n_snap0:
                d[n_snap0:ns] = a[n_snap0:ns]
        if ns > n_snap0:
            tscale[n_snap0:ns] = np.asarray(sn["t"], dtype=np.float64)[n_snap0:ns]
            digest[n_snap0:ns] = [_row_digest(sn["t"][i], {q: sn[q][i] for q in rows})
                                  for i in range(n_snap0, ns)]


def _write_state(f: h5py.File, rec: Any) -> None:
    """Rewrite what changes at every checkpoint: attributes, config, summary, checkpoint."""
    keep = {"format", "format_version", "written", *_DIGESTS}
    attrs = {k: v for k, v in rec.attrs.items() if k not in keep and v is not None}
    for k in [k for k in f.attrs if k not in keep and k not in attrs]:
        del f.attrs[k]
    f.attrs["format"] = FORMAT
    f.attrs["format_version"] = np.int64(FORMAT_VERSION)
    f.attrs["written"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    for k, v in attrs.items():
        f.attrs[k] = _attr_value(v)
    g = f.require_group("config")
    for k in list(g.attrs):
        if rec.config.get(k) is None:
            del g.attrs[k]
    for k, v in rec.config.items():
        if v is not None:
            g.attrs[k] = _attr_value(v)
    if rec.body:
        g = f.require_group("body")
        for k, v in rec.body.items():
            if k in g:
                g[k][()] = float(v)
                continue
            d = g.create_dataset(k, data=np.float64(v))
            d.attrs["units"], d.attrs["long_name"] = BODY[k]
    g = f.require_group("summary")
    for k in [k for k in g if k not in rec.summary]:
        del g[k]
    for k, v in rec.summary.items():
        val = np.asarray(_attr_value(v)) if not isinstance(v, str) else v
        if k in g:
            old = g[k]
            if isinstance(v, str) == (old.dtype.kind == "O") and (
                    isinstance(v, str) or old.dtype == val.dtype):
                old[()] = val
                continue
            del g[k]
        d = g.create_dataset(k, data=val, dtype=h5py.string_dtype() if isinstance(v, str)
                             else None)
        _describe(d, k)
    g = f.require_group("checkpoint")
    for k in [k for k in g if k not in rec.checkpoint]:
        del g[k]
    for k, v in rec.checkpoint.items():
        a = np.ascontiguousarray(v)
        if a.ndim == 0:
            a = a.reshape(1)
        if k in g and (g[k].dtype != a.dtype or g[k].shape[1:] != a.shape[1:]
                       or g[k].chunks is None):
            del g[k]
        if k not in g:
            # chunks of at most _CKPT_CHUNK_BYTES, and room to grow for small arrays
            cap = max(1, _CKPT_CHUNK_BYTES // max(1, a.itemsize * int(np.prod(a.shape[1:]))))
            chunk = max(min(1024, cap), min(len(a), cap))
            d = g.create_dataset(k, shape=(0, *a.shape[1:]), maxshape=(None, *a.shape[1:]),
                                 dtype=a.dtype, chunks=(chunk, *a.shape[1:]), fletcher32=True)
            units, name = _CKPT_NAMES.get(k, ("1", f"checkpoint state {k} (ringplug "
                                                   "internal, for resume)"))
            d.attrs["units"], d.attrs["long_name"] = units, name
        d = g[k]
        d.resize(a.shape)
        if a.size:
            d[...] = a
    f.flush()
    for k, v in _digests(f).items():
        f.attrs[k] = v


def write_run(path: str | os.PathLike, rec: Any) -> None:
    """Write ``rec`` to ``path`` as a new file, atomically (temporary file, then rename),
    with a Fletcher-32 checksum on every chunked dataset and the SHA-256 digests of the
    module doc.

    Parameters
    ----------
    path : str or PathLike
        Destination HDF5 file.
    rec : RunRecord or ringplug.recorder.Recorder
        What to write.

    Raises
    ------
    RunFileBusy
        Another process is writing ``path``.
    OSError
        The file cannot be written (directory missing or not writable, disk full);
        an existing ``path`` is then left as it was.
    """
    path = checks.output_file(path, overwrite=True, what="run file")
    tmp = path + ".tmp"
    with writer_lock(path):
        try:
            with h5py.File(tmp, "w") as f:
                _append_rows(f, rec, 0, 0)
                _write_state(f, rec)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
    _mark_synced(rec, path)


def _mark_synced(rec: Any, path: str) -> None:
    if hasattr(rec, "synced_outputs"):
        rec.synced_outputs = len(rec.timeseries.get("t", ()))
        rec.synced_snapshots = len(rec.snapshots.get("t", ()))
        rec.file = os.path.realpath(path)


class _CannotAppend(Exception):
    """The file on disk is not the one the record was synced with: write it anew."""


def append_run(path: str | os.PathLike, rec: Any) -> None:
    """Bring the run file ``path`` up to date with ``rec`` in place: append the outputs
    and snapshots after ``rec.synced_outputs``/``rec.synced_snapshots`` and rewrite the
    checkpoint, attributes and summary, under a rollback journal (module doc).

    Raises
    ------
    RunFileBusy
        Another process is writing ``path``.
    OSError
        The append failed (disk full ...): the file is rolled back to its previous
        state before the error is raised.
    """
    p = os.fspath(path)
    with writer_lock(p):
        try:
            _append_journaled(p, rec)
        except _CannotAppend:
            write_run(p, rec)
            return
    _mark_synced(rec, p)


def _append_journaled(p: str, rec: Any) -> None:
    if not os.path.isfile(p) or getattr(rec, "file", None) != os.path.realpath(p):
        raise _CannotAppend
    j = _Journal(p)
    try:
        if not _flock(j.fd, fcntl.LOCK_EX if fcntl else 0, 1.0):
            raise _CannotAppend  # a reader has it open: replace it instead
        try:
            with h5py.File(j, "r+") as f:
                if int(f.attrs.get("format_version", 0)) != FORMAT_VERSION:
                    raise _CannotAppend
                n_out = min(rec.synced_outputs, len(f["timeseries/t"])
                            if "timeseries/t" in f else 0)
                n_snap = min(rec.synced_snapshots, len(f["snapshots/t"])
                             if "snapshots/t" in f else 0)
                if "timeseries" in f and set(f["timeseries"]) - set(rec.timeseries):
                    raise _CannotAppend
                _append_rows(f, rec, n_out, n_snap)
                _write_state(f, rec)
            if j.failed is not None:
                raise j.failed
        except BaseException as exc:
            roll_back(p)  # still holding the exclusive lock: no reader sees the damage
            if j.failed is not None and exc is not j.failed:
                raise j.failed from exc  # what HDF5 made of a failed write: the cause
            raise
        j.commit()
    finally:
        j.close()


def save_run(path: str | os.PathLike, rec: Any) -> None:
    """Write the checkpoint of ``rec`` to ``path``: an append to the file it was last
    saved to (`append_run`), or a new file (`write_run`)."""
    p = checks.output_file(path, overwrite=True, what="run file")
    if getattr(rec, "file", None) == os.path.realpath(p) and os.path.isfile(p):
        append_run(p, rec)
    else:
        write_run(p, rec)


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


def _verify(f: h5py.File, where: str, version: int) -> None:
    stored = {k: _decode(f.attrs.get(k)) for k in _DIGESTS}
    if any(v is None for v in stored.values()):
        raise RunFileError(f"{where} has no checksums (format_version {version} files "
                           "always do): damaged or edited")
    got = _digests(f, version)
    for k in ("sha256_config", "sha256_checkpoint", "sha256"):
        if got[k] != stored[k]:
            raise RunFileError(f"{where} is damaged or was edited after it was written: "
                               f"{_PARTS[k]} does not match its SHA-256 checksum")


def _verify_blocks(ts: dict[str, np.ndarray], digests: np.ndarray, where: str) -> None:
    n = len(ts.get("t", ()))
    got = _block_digests(ts, 0, n) if ts else []
    if len(got) != len(digests):
        raise RunFileError(f"{where} is damaged: {len(digests)} time-series checksums for "
                           f"{n} outputs")
    for i, (a, b) in enumerate(zip(got, digests, strict=True)):
        if a != bytes(b):
            raise RunFileError(f"{where} is damaged or was edited after it was written: "
                               f"its outputs {i * _TS_CHUNK} to {(i + 1) * _TS_CHUNK - 1} "
                               "do not match their SHA-256 checksum")


def _verify_rows(snaps: dict[str, np.ndarray], digests: np.ndarray, where: str) -> None:
    rows = [q for q in _SNAP_ROWS if q in snaps]
    if len(digests) != len(snaps.get("t", ())):
        raise RunFileError(f"{where} is damaged: {len(digests)} snapshot checksums for "
                           f"{len(snaps.get('t', ()))} snapshots")
    for i, d in enumerate(digests):
        if _row_digest(snaps["t"][i], {q: snaps[q][i] for q in rows}) != bytes(d):
            raise RunFileError(f"{where} is damaged or was edited after it was written: "
                               f"its snapshot {i} does not match its SHA-256 checksum")


def _recover(p: str, where: str) -> None:
    """Undo an append a killed writer left half-done, before reading."""
    if not os.path.exists(_journal_path(p)):
        return
    try:
        if os.path.realpath(p) in _HELD:  # this process writes it, and is not appending
            roll_back(p)
            return
        with writer_lock(p):  # rolls back
            pass
    except RunFileBusy:
        return  # a live writer is appending: the shared lock below waits for it
    except OSError as exc:
        raise RunFileError(f"{where} was left mid-write by a stopped run and cannot be "
                           f"restored here ({_one_line(exc)}): open it once with write "
                           "permission (ringplug run --resume)") from None


def read_run(path: str | os.PathLike, *, verify: bool = True) -> RunRecord:
    """Read a run file written by `write_run`/`append_run`, checking its checksums.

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
        Not HDF5, truncated, not a ringplug run file, of a format version this
        ringplug does not read, or damaged (a Fletcher-32 or SHA-256 checksum does not
        match).
    RunFileBusy
        A writer held the file mid-append for more than half a minute.
    """
    p = checks.input_file(path, "run file")
    where = repr(p)
    _recover(p, where)
    fd = os.open(p, os.O_RDONLY)
    try:
        if not _flock(fd, fcntl.LOCK_SH if fcntl else 0, 30.0):
            raise RunFileBusy(f"{where} is being appended to by another process; try again")
        return _read(p, where, verify)
    finally:
        os.close(fd)  # releases the shared lock


def _read(p: str, where: str, verify: bool) -> RunRecord:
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
            version = int(version)
            if version > FORMAT_VERSION:
                raise RunFileError(f"{where} has format_version {version}; this ringplug "
                                   f"reads format_version 1 to {FORMAT_VERSION}: upgrade "
                                   "ringplug to read it")
            if verify and version >= 2:
                _verify(f, where, version)
            rec.format_version = version
            rec.attrs = {k: v for k, v in _attrs(f.attrs).items() if k not in _DIGESTS}
            rec.config = {k: v for k, v in _attrs(f["config"].attrs).items() if v is not None}
            for k, d in f["timeseries"].items():
                rec.timeseries[k] = d[()]
                rec.units[k] = _decode(d.attrs.get("units", ""))
            rec.snapshots = {k: d[()] for k, d in f["snapshots"].items() if k != "particle"}
            if version >= 3:
                rec.summary = {k: _decode(d[()]) for k, d in f["summary"].items()}
                if verify:
                    _verify_blocks(rec.timeseries, f["integrity/timeseries"][()]
                                   if "integrity/timeseries" in f else np.empty(0), where)
                    _verify_rows(rec.snapshots, f["integrity/snapshots"][()]
                                 if "integrity/snapshots" in f else np.empty(0), where)
            else:
                rec.summary = _attrs(f["summary"].attrs)
            rec.checkpoint = {k: d[()] for k, d in f["checkpoint"].items()}
            if "body" in f:
                rec.body = {k: float(d[()]) for k, d in f["body"].items()}
    except (RunFileError, RunFileBusy):
        raise
    except KeyError as exc:
        raise RunFileError(f"{where} is damaged: {_one_line(exc)}") from None
    except (OSError, ValueError, TypeError, RuntimeError, UnicodeError, AttributeError) as exc:
        raise RunFileError(f"{where} is damaged or truncated: {_one_line(exc)}") from None
    return rec

"""HDF5 output of a ring-patch run; the same file is the run's checkpoint.

Layout (readable with plain h5py or xarray, no ringplug needed)::

    /                     attrs: format = "ringplug-run", format_version = 1,
                                 ringplug_version, rebound_version, reboundx_version,
                                 seed, config_toml (the full configuration as TOML),
                                 complete (1 once the run reached t_end), written (UTC)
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

A file is never half-written: every write goes to ``<path>.tmp`` and is then
renamed over ``<path>`` (atomic on POSIX), so an interrupted run leaves the last
complete checkpoint in place.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from typing import Any

import h5py
import numpy as np

__all__ = ["FORMAT", "FORMAT_VERSION", "RunRecord", "read_run", "write_run"]

FORMAT = "ringplug-run"
FORMAT_VERSION = 1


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


def _attr_value(v: Any) -> Any:
    if v is None:
        return "None"
    if isinstance(v, (list, tuple)):
        return np.asarray(v)
    return v


def write_run(path: str | os.PathLike, rec: RunRecord) -> None:
    """Write ``rec`` to ``path`` atomically (temporary file, then rename).

    Parameters
    ----------
    path : str or PathLike
        Destination HDF5 file.
    rec : RunRecord
        What to write.
    """
    from .diagnostics import DEFINITIONS

    path = os.fspath(path)
    tmp = path + ".tmp"
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["written"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
            for k, v in rec.attrs.items():
                f.attrs[k] = _attr_value(v)
            g = f.create_group("config")
            for k, v in rec.config.items():
                g.attrs[k] = _attr_value(v)
            g = f.create_group("timeseries")
            for k, v in rec.timeseries.items():
                d = g.create_dataset(k, data=np.asarray(v, dtype=float))
                d.attrs["units"] = rec.units.get(k, "")
                if k in DEFINITIONS:  # a quantity other codes define differently
                    d.attrs["definition"] = DEFINITIONS[k]
            g = f.create_group("snapshots")
            for k, v in rec.snapshots.items():
                g.create_dataset(k, data=np.asarray(v), compression="gzip", shuffle=True)
            g = f.create_group("summary")
            for k, v in rec.summary.items():
                g.attrs[k] = _attr_value(v)
            g = f.create_group("checkpoint")
            for k, v in rec.checkpoint.items():
                g.create_dataset(k, data=np.asarray(v))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _decode(v: Any) -> Any:
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, str) and v == "None":
        return None
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _attrs(obj: Mapping) -> dict[str, Any]:
    return {k: _decode(v) for k, v in obj.items()}


def read_run(path: str | os.PathLike) -> RunRecord:
    """Read a run file written by `write_run`.

    Raises
    ------
    ValueError
        If the file is not a ringplug run file of a known format version.
    """
    rec = RunRecord()
    with h5py.File(os.fspath(path), "r") as f:
        if _decode(f.attrs.get("format")) != FORMAT:
            raise ValueError(f"{os.fspath(path)!r} is not a ringplug run file")
        if int(f.attrs["format_version"]) > FORMAT_VERSION:
            raise ValueError(f"{os.fspath(path)!r} has format_version "
                             f"{int(f.attrs['format_version'])}; this ringplug reads <= "
                             f"{FORMAT_VERSION}")
        rec.attrs = _attrs(f.attrs)
        rec.config = _attrs(f["config"].attrs)
        for k, d in f["timeseries"].items():
            rec.timeseries[k] = d[()]
            rec.units[k] = _decode(d.attrs.get("units", ""))
        rec.snapshots = {k: d[()] for k, d in f["snapshots"].items()}
        rec.summary = _attrs(f["summary"].attrs)
        rec.checkpoint = {k: d[()] for k, d in f["checkpoint"].items()}
    return rec

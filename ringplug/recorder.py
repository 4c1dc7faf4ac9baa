"""What a run records: one schema of every recorded quantity, and growable arrays.

`QUANTITIES` names every time-series, snapshot and summary quantity with its units
and a long name; the run file (`ringplug.io`) writes them as the ``units`` and
``long_name`` attributes of its datasets.  Units are SI, written as UDUNITS strings
("m/s", "kg/m^2"); dimensionless quantities are ``"1"``, among them the lengths kept
in particle radii (t_v and w_r in rp, the ``rp`` series; overlaps in the smaller radius
of the pair), whose long names say so.

`Recorder` collects a run's outputs (one row of `QUANTITIES` per output time) and
snapshots (the particles at some output times) in arrays that grow by doubling, so
recording an output costs O(1) instead of copying the whole series.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .diagnostics import DEFINITIONS, ParticleState

__all__ = ["QUANTITIES", "SNAPSHOT_QUANTITIES", "Quantity", "Recorder", "quantity"]


@dataclass(frozen=True)
class Quantity:
    """Units (UDUNITS string, ``"1"`` if dimensionless) and long name of a quantity."""

    units: str
    long_name: str


def _q(units: str, long_name: str) -> Quantity:
    return Quantity(units, long_name)


QUANTITIES: dict[str, Quantity] = {
    "t": _q("s", "time since the start of the run"),
    "N": _q("1", "number of particles"),
    "M": _q("kg", "total particle mass"),
    "rp": _q("m", "particle radius r_p, the unit of t_v and w_r: sum r^3 / sum r^2 "
                  "(the radius for equal spheres)"),
    "c_x": _q("m/s", "radial velocity dispersion (local, 20-rp RVE; eq. C.1)"),
    "c_y": _q("m/s", "azimuthal velocity dispersion (local, 20-rp RVE; eq. C.1)"),
    "c_z": _q("m/s", "vertical velocity dispersion (local, 20-rp RVE; eq. C.1)"),
    "T_g": _q("m^2/s^2", "granular temperature (c_x^2 + c_y^2 + c_z^2)/3 (eq. C.2)"),
    "n_rve": _q("1", "mean number of particles per RVE"),
    "tau": _q("1", "optical depth (eq. C.3)"),
    "sigma": _q("kg/m^2", "surface mass density"),
    "t_v": _q("1", "vertical thickness sqrt(12 <z^2>) in particle radii rp (eq. C.4)"),
    "w_r": _q("1", "radial width sqrt(12 <x^2>) in particle radii rp (eq. C.5)"),
    "n_s": _q("1/m^3", "number density of the ring"),
    "Q": _q("1", "Toomre parameter c_x kappa/(3.36 G sigma) (eq. C.8)"),
    "u": _q("m/s", "mean radial velocity"),
    "w": _q("m/s", "mean azimuthal velocity relative to the shear flow"),
    "nu_trans": _q("m^2/s", "translational (streaming) viscosity"),
    "Pi_str_xy": _q("N/m", "streaming xy stress, vertically integrated"),
    "p_z_str": _q("Pa", "streaming part of the vertical pressure (eq. C.6)"),
    "p_x_str": _q("Pa", "streaming part of the radial pressure (eq. C.6)"),
    "p_z_coll": _q("Pa", "collisional part of the vertical pressure (eq. C.6)"),
    "p_x_coll": _q("Pa", "collisional part of the radial pressure (eq. C.6)"),
    "nu_coll": _q("m^2/s", "collisional viscosity"),
    "p_z": _q("Pa", "vertical pressure, collisional plus streaming (eq. C.6)"),
    "p_x": _q("Pa", "radial pressure, collisional plus streaming (eq. C.6)"),
    "nu_grav": _q("m^2/s", "gravitational viscosity"),
    "p_z_grav": _q("Pa", "gravitational part of the vertical pressure"),
    "p_x_grav": _q("Pa", "gravitational part of the radial pressure"),
    "c_x_box": _q("m/s", "radial velocity dispersion (box RMS)"),
    "c_y_box": _q("m/s", "azimuthal velocity dispersion (box RMS)"),
    "c_z_box": _q("m/s", "vertical velocity dispersion (box RMS)"),
    "T_g_box": _q("m^2/s^2", "granular temperature of the box-RMS dispersions"),
    "Q_box": _q("1", "Toomre parameter of the box-RMS c_x"),
    "t_v_centred": _q("1", "vertical thickness about the mean height, in particle radii rp"),
    "c_x_box_mw": _q("m/s", "radial velocity dispersion, mass-weighted (box RMS)"),
    "c_y_box_mw": _q("m/s", "azimuthal velocity dispersion, mass-weighted (box RMS)"),
    "c_z_box_mw": _q("m/s", "vertical velocity dispersion, mass-weighted (box RMS)"),
    "T_g_box_mw": _q("m^2/s^2", "granular temperature of the mass-weighted dispersions"),
    "r_mean": _q("m", "mean particle radius, by number (r_p, the rp series, differs for "
                      "mixed sizes)"),
    "spin_z": _q("rad/s", "mass-weighted mean spin about z, rotating frame (friction)"),
    "spin_z_per_Omega": _q("1", "mean spin about z over Omega (friction)"),
    "T_rot": _q("m^2/s^2", "spin temperature: sum I |w - <w>|^2 / (3 M) (friction)"),
    "T_trans": _q("m^2/s^2", "mass-weighted translational temperature, as T_rot"),
    "rot_trans_ratio": _q("1", "random rotational over random translational energy"),
    "rot_trans_ratio_total": _q("1", "rotational (mean spin included) over random "
                                     "translational energy"),
    "n_cross_z": _q("1", "particle crossings of z = 0 summed for the streaming pressure"),
    "n_cross_x": _q("1", "particle crossings of x = 0 summed for the streaming pressure"),
    "omega_c": _q("1/s", "impact frequency per particle, each impact counted once"),
    "omega_c_both": _q("1/s", "impact frequency per particle, each impact counted twice"),
    "impacts": _q("1", "impacts since the start of the run"),
    "overlapping": _q("1", "overlapping pairs at the output time"),
    "max_overlap": _q("1", "largest overlap since the start of the run (a "
                                     "running maximum), in the smaller radius of the "
                                     "pair"),
    "Omega": _q("rad/s", "orbital frequency at the guiding centre"),
}
"""Units and long name of every time-series quantity, by key."""

SNAPSHOT_QUANTITIES: dict[str, Quantity] = {
    "t": _q("s", "time of the snapshot"),
    "x": _q("m", "radial position relative to the guiding centre"),
    "y": _q("m", "azimuthal position relative to the guiding centre"),
    "z": _q("m", "vertical position"),
    "vx": _q("m/s", "radial velocity"),
    "vy": _q("m/s", "azimuthal velocity, shear flow included"),
    "vz": _q("m/s", "vertical velocity"),
    "r": _q("m", "particle radius"),
    "m": _q("kg", "particle mass"),
    "id": _q("1", "particle id: its index at the start of the run (particles are never "
                  "added or removed; rows are in id order, whatever the simulation's order)"),
}
"""Units and long name of every snapshot dataset; all but t are (n_snapshots, N)."""

_SNAP_FLOAT = ("x", "y", "z", "vx", "vy", "vz", "r", "m")

_SUMMARY_FIXED: dict[str, Quantity] = {
    "t_steady": _q("s", "start of the steady window (NaN without a steady state)"),
    "steady": _q("1", "a steady state was found"),
    "steady_reason": _q("", "why the window is or is not steady"),
    "steady_tested": _q("", "the series tested for a steady state"),
    "steady_window_outputs": _q("1", "outputs averaged for the means"),
    "contact_scheme": _q("", "how contacts enter a step"),
    "eps_effective": _q("1", "normal restitution of an isolated impact, as measured"),
    "eps_effective_spread": _q("1", "spread of the measured restitution"),
    "t_contact_effective": _q("s", "duration of an isolated impact, as measured"),
}


def quantity(name: str) -> Quantity:
    """Units and long name of a time-series or summary key (``<q>_mean``, ``<q>_err``,
    ``<q>_definition`` included); an unknown key gets empty ones."""
    if name in QUANTITIES:
        return QUANTITIES[name]
    if name in _SUMMARY_FIXED:
        return _SUMMARY_FIXED[name]
    base, _, kind = name.rpartition("_")
    if base in QUANTITIES:
        q = QUANTITIES[base]
        if kind == "mean":
            return Quantity(q.units, f"mean over the steady window of: {q.long_name}")
        if kind == "err":
            return Quantity(q.units, f"1-sigma error (block averaging) of the mean of: "
                                     f"{q.long_name}")
        if kind == "definition" and base in DEFINITIONS:
            return Quantity("", f"definition of {base}")
    return Quantity("", "")


class _Grow:
    """An array that grows along its first axis by doubling its capacity."""

    def __init__(self, row_shape: tuple[int, ...] = (), dtype: Any = np.float64,
                 data: np.ndarray | None = None) -> None:
        if data is not None:
            data = np.asarray(data, dtype=dtype)
            row_shape = data.shape[1:]
        self._buf = np.empty((max(16, 0 if data is None else len(data)), *row_shape),
                             dtype=dtype)
        self.n = 0
        if data is not None:
            self._buf[:len(data)] = data
            self.n = len(data)

    def append(self, row: Any) -> None:
        if self.n == len(self._buf):
            new = np.empty((2 * len(self._buf), *self._buf.shape[1:]), dtype=self._buf.dtype)
            new[:self.n] = self._buf[:self.n]
            self._buf = new
        self._buf[self.n] = row
        self.n += 1

    def truncate(self, n: int) -> None:
        self.n = min(self.n, n)

    @property
    def view(self) -> np.ndarray:
        return self._buf[:self.n]


class Recorder:
    """A run's time series, snapshots, summary and provenance, in memory.

    Attributes
    ----------
    attrs : dict
        Root attributes of the run file (provenance, ``complete``, ``error``).
    config : dict
        The configuration (`PatchConfig.to_dict`).
    summary : dict
        The steady-state summary, once computed.
    body : dict[str, float]
        The frequencies the Hill terms used (`ringplug.io.BODY`: Omega, kappa, nu2,
        Psi, period; SI).
    checkpoint : dict[str, numpy.ndarray]
        The state of the last checkpoint (see `ringplug.io`).
    synced_outputs, synced_snapshots : int
        Rows of the time series and of the snapshots already in the run file ``file``
        (`ringplug.io.append_run` appends the rest).
    """

    def __init__(self) -> None:
        self.attrs: dict[str, Any] = {}
        self.config: dict[str, Any] = {}
        self.summary: dict[str, Any] = {}
        self.body: dict[str, float] = {}
        self.checkpoint: dict[str, np.ndarray] = {}
        self._series: dict[str, _Grow] = {}
        self._snaps: dict[str, _Grow] = {}
        self.synced_outputs = 0
        self.synced_snapshots = 0
        self.file: str | None = None  # the run file the synced rows are in (realpath)

    # -- time series --------------------------------------------------------
    def record(self, m: dict[str, float]) -> None:
        """Append one output row (every output has the same keys)."""
        if self._series and m.keys() != self._series.keys():
            missing = sorted(set(self._series) ^ set(m))
            raise ValueError(f"an output with other keys than the earlier ones: {missing}")
        if not self._series:
            self._series = {k: _Grow() for k in m}
        for k, v in m.items():
            self._series[k].append(v)

    @property
    def n_outputs(self) -> int:
        """Outputs recorded."""
        return next(iter(self._series.values())).n if self._series else 0

    @property
    def timeseries(self) -> dict[str, np.ndarray]:
        """One float64 array per quantity (views: copy before changing a run)."""
        return {k: g.view for k, g in self._series.items()}

    @property
    def units(self) -> dict[str, str]:
        """Units of each recorded time-series quantity."""
        return {k: quantity(k).units for k in self._series}

    def last(self, key: str) -> float:
        """The last recorded value of ``key`` (NaN before the first output)."""
        g = self._series.get(key)
        return float(g.view[-1]) if g is not None and g.n else math.nan

    # -- snapshots ----------------------------------------------------------
    def snapshot(self, state: ParticleState, ids: NDArray[np.int64] | None = None) -> None:
        """Append the particles of ``state`` (positions, velocities, radii, masses) and
        their ids, in the order of the ids (``ids[k]``: id of the particle at index k
        of ``state``; None: the index), so a row is the same particle in every
        snapshot whatever the simulation's order (`ringplug.Patch.sort`)."""
        if ids is None:
            rows = {q: getattr(state, q) for q in _SNAP_FLOAT}
            rows["id"] = np.arange(state.n, dtype=np.int64)
        else:
            order = np.argsort(ids, kind="stable")
            rows = {q: getattr(state, q)[order] for q in _SNAP_FLOAT}
            rows["id"] = np.asarray(ids, dtype=np.int64)[order]
        if not self._snaps:
            n = state.n
            self._snaps = {"t": _Grow()}
            self._snaps.update({q: _Grow((n,)) for q in _SNAP_FLOAT})
            self._snaps["id"] = _Grow((n,), np.int64)
        self._snaps["t"].append(state.t)
        for q, v in rows.items():
            self._snaps[q].append(v)

    @property
    def n_snapshots(self) -> int:
        """Snapshots recorded."""
        return self._snaps["t"].n if self._snaps else 0

    @property
    def snapshots(self) -> dict[str, np.ndarray]:
        """``"t"`` (n_snapshots,) and the (n_snapshots, N) arrays of `SNAPSHOT_QUANTITIES`."""
        return {k: g.view for k, g in self._snaps.items()}

    # -- resume ---------------------------------------------------------------
    @classmethod
    def from_arrays(cls, timeseries: dict[str, np.ndarray], snapshots: dict[str, np.ndarray],
                    t: float, fill: dict[str, np.ndarray] | None = None) -> Recorder:
        """A recorder holding what a run file recorded up to time ``t`` (s).

        ``fill`` gives per-particle rows (``r``, ``m``, ``id``) for snapshot
        quantities a file from before they were recorded lacks (they do not change
        during a run)."""
        rec = cls()
        n = int(np.searchsorted(timeseries["t"], t, side="right"))
        rec._series = {k: _Grow(data=np.asarray(v, dtype=np.float64)[:n])
                       for k, v in timeseries.items()}
        if "t" in snapshots and len(snapshots["t"]):
            ns = int(np.searchsorted(snapshots["t"], t, side="right"))
            rec._snaps = {k: _Grow(data=np.asarray(v)[:ns],
                                   dtype=np.int64 if k == "id" else np.float64)
                          for k, v in snapshots.items() if k in SNAPSHOT_QUANTITIES}
            for k, row in (fill or {}).items():
                if k not in rec._snaps:
                    rec._snaps[k] = _Grow(data=np.tile(row, (ns, 1)),
                                          dtype=np.int64 if k == "id" else np.float64)
        return rec

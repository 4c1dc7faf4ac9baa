"""Figures of a run file: a snapshot view and the diagnostics' time series.

Analogues of the reference study's Figure B.20/12 (face-on and side-on view of
the patch) and Figure B.19 (time series), drawn with matplotlib's Agg backend
from an HDF5 run file (`ringplug.io`).
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import io  # noqa: E402

__all__ = ["plot_snapshot", "plot_timeseries", "plot_run"]

_TIMESERIES = [("c_x", "c_x (m/s)"), ("c_z", "c_z (m/s)"), ("T_g", "T_g (m²/s²)"),
               ("t_v", "t_v (r_p)"), ("w_r", "w_r (r_p)"), ("omega_c", "ω_c (1/s)"),
               ("Q", "Toomre Q"), ("tau", "τ")]


def _save(fig: plt.Figure, path: str) -> None:
    tmp = path + ".tmp" + os.path.splitext(path)[1]
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    finally:  # a failed write (full disk) leaves no partial image
        plt.close(fig)
        if os.path.exists(tmp):
            os.remove(tmp)


def plot_snapshot(rec: io.RunRecord, path: str, index: int = -1) -> None:
    """Face-on (x–y) and side-on (x–z) view of one snapshot (m), written to ``path``.

    Parameters
    ----------
    rec : RunRecord
        A run file's contents.
    path : str
        Output image (PNG, PDF, ...).
    index : int
        Which snapshot (default: the last).
    """
    s = rec.snapshots
    if "x" not in s or len(s["t"]) == 0:
        raise ValueError("the run file has no snapshots")
    x, y, z = s["x"][index], s["y"][index], s["z"][index]
    radius = float(rec.config.get("radius", 1.0))
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 8), height_ratios=[3, 1], sharex=True)
    a.scatter(x / radius, y / radius, s=1.0, c="k", lw=0)
    a.set_aspect("equal")
    a.set_ylabel("y (r_p)")
    a.set_title(f"t = {s['t'][index]:.4g} s  (N = {len(x)})")
    b.scatter(x / radius, z / radius, s=1.0, c="k", lw=0)
    b.set_xlabel("x (r_p, radial)")
    b.set_ylabel("z (r_p)")
    fig.tight_layout()
    _save(fig, path)


def plot_timeseries(rec: io.RunRecord, path: str) -> None:
    """Time series of the main diagnostics against orbits, with the steady-state window."""
    ts = rec.timeseries
    omega = None
    if "Omega" in ts:
        omega = float(np.asarray(ts["Omega"])[0])
    t = np.asarray(ts["t"])
    period = 2 * np.pi / omega if omega else 1.0
    names = [(k, lab) for k, lab in _TIMESERIES if k in ts]
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.6 * len(names) + 1), sharex=True)
    axes = np.atleast_1d(axes)
    t0 = rec.summary.get("t_steady")
    for ax, (k, lab) in zip(axes, names, strict=True):
        ax.plot(t / period, ts[k], lw=1)
        ax.set_ylabel(lab)
        if t0 is not None and np.isfinite(t0):
            ax.axvspan(t0 / period, t[-1] / period, color="0.9", zorder=0)
    axes[-1].set_xlabel("t (orbits)" if omega else "t (s)")
    fig.tight_layout()
    _save(fig, path)


def plot_run(run_file: str, prefix: str | None = None) -> list[str]:
    """Write ``<prefix>-snapshot.png`` and ``<prefix>-timeseries.png``; return their paths."""
    rec = io.read_run(run_file)
    prefix = prefix or os.path.splitext(run_file)[0]
    out = [prefix + "-snapshot.png", prefix + "-timeseries.png"]
    plot_snapshot(rec, out[0])
    plot_timeseries(rec, out[1])
    return out

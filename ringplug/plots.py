"""Figures of run files and of a body's frequencies.

* `snapshot_figure`: face-on (x-y) and side-on (x-z) views of one snapshot, each particle
  a circle of its radius (to scale), time in orbits, the scene in the title (analogues of
  the paper's Figures 12 and B.20).
* `timeseries_figure`: c_x, c_y, c_z, T_g, t_v, omega_c (and Q with self-gravity, w_r and
  tau for a T2 ring) against orbits, with the averaging window shaded and its mean ± error
  drawn (Figure B.19).
* `compare_figure`, `scan_figure`: several runs overlaid, or a quantity against a
  configuration key with error bars (the paper's Figures 5-10 are theta scans).
* `frequency_figure`: analogues of the paper's Figures 14-16.
* `write_movie`: an animation of a run's snapshots (GIF through Pillow, MP4 through ffmpeg).

Figures are made with pyplot in whatever backend the caller uses (nothing is forced at
import); `use_file_backend` selects the non-interactive Agg backend, which the command
line does before it writes files.  The paper: Gupta, Nadkarni-Ghosh & Sharma (2018),
Icarus 299, 97-116.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import report

__all__ = ["TIMESERIES_PANELS", "compare_figure", "frequency_figure", "plot_run",
           "save_figure", "scan_figure", "snapshot_figure", "timeseries_figure",
           "use_file_backend", "write_movie"]


def use_file_backend() -> None:
    """Select matplotlib's non-interactive Agg backend unless pyplot already runs with
    another one or ``MPLBACKEND`` names one (for writing files from scripts and CLIs)."""
    import sys

    import matplotlib

    if "matplotlib.pyplot" not in sys.modules and not os.environ.get("MPLBACKEND"):
        matplotlib.use("Agg")


def _figure(**kw: Any) -> Any:
    import matplotlib.pyplot as plt

    return plt.figure(**kw)


def save_figure(fig: Any, path: str | os.PathLike, *, close: bool = True, **kw: Any) -> str:
    """``fig.savefig`` to a temporary name, then rename: a failed write (a full disk)
    leaves no partial image.  The format comes from the extension.  Returns the path."""
    import matplotlib.pyplot as plt

    path = os.fspath(path)
    ext = os.path.splitext(path)[1]
    tmp = f"{path}.{os.getpid()}.tmp{ext}"
    try:
        fig.savefig(tmp, format=ext.lstrip(".").lower() or None, **kw)
        os.replace(tmp, path)
    finally:
        if close:
            plt.close(fig)
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


# ------------------------------------------------------------------- snapshots ---

def _radii(rec: Any, index: int, n: int) -> np.ndarray:
    s = rec.snapshots
    for key in ("r", "radius", "radii"):
        if key in s:
            r = np.asarray(s[key])
            return (r[index] if r.ndim == 2 else r).astype(float)
    return np.full(n, float(rec.config.get("radius", 1.0)))


def _box(rec: Any) -> tuple[float, float]:
    return report.box_size(rec.config)


def _title(rec: Any) -> str:
    c = rec.config
    if c.get("preset"):
        body = f"{c['preset']}"
    elif c.get("GM") is not None:
        body = "multipole body"
    elif c.get("frequencies") is not None:
        body = "given Omega, kappa, nu"
    else:
        saturn = abs(float(c.get("mass", 0)) - 5.68e26) < 1e21
        body = f"{'Saturn-mass ' if saturn else ''}spheroid, theta = {c.get('theta'):g}"
    grav = c.get("gravity", "none")
    eps = report.eps_text(c.get("eps_n"), short=True)
    return (f"{body}, tau0 = {c.get('tau0', math.nan):g}, eps = {eps}, "
            + ("no self-gravity" if grav == "none" else f"gravity {grav}"))


def _circles(ax: Any, x: np.ndarray, y: np.ndarray, r: np.ndarray, **kw: Any) -> Any:
    """Circles of radius r (data units) centred on (x, y): to scale at any zoom."""
    from matplotlib.collections import EllipseCollection

    col = EllipseCollection(2 * r, 2 * r, np.zeros_like(r), units="xy",
                            offsets=np.column_stack([x, y]), offset_transform=ax.transData,
                            **{"facecolors": "0.15", "edgecolors": "none", **kw})
    ax.add_collection(col)
    return col


def _z_exaggeration(width: float, z_extent: float) -> int:
    """A whole factor that makes a side-on panel at least 1/8 as tall as it is wide."""
    return max(1, math.ceil(width / (8.0 * 2.0 * z_extent)))


def _snapshot_canvas(rec: Any, width_in: float, head_in: float) -> tuple[Any, tuple]:
    """A figure with the face-on and side-on axes of a run's snapshots, its circles for
    the first snapshot, and what `_show_snapshot` needs to redraw them.

    The x range is the box when the particles fill it (T1), else the extent the ring
    reaches in any snapshot with a margin (a T2 ring fills a tenth of its box), so
    that the face-on panel is not a thin strip.  The side-on panel shares it, with z
    stretched by a whole factor k (stated on the panel) when it would be thinner than
    1/8 of its width.
    """
    s = rec.snapshots
    lx, ly = _box(rec)
    rp = report.ring_units(rec).rp  # sum r^3/sum r^2 for a size distribution, as t_v
    x_all = np.asarray(s["x"], dtype=float)
    z_all = np.asarray(s["z"], dtype=float)
    zmax = float(np.nanmax(np.abs(z_all))) + 2 * rp if z_all.size else 5 * rp
    if rec.config.get("box", "T1") == "T1":
        x0, x1 = -lx / 2, lx / 2
    else:
        pad = 0.05 * ly
        x0 = max(-lx / 2, float(np.nanmin(x_all)) - pad)
        x1 = min(lx / 2, float(np.nanmax(x_all)) + pad)
    w = x1 - x0
    k = _z_exaggeration(w, zmax)
    face_h, side_h = ly / w, max(2 * zmax * k / w, 0.08)
    fig = _figure(figsize=(width_in, width_in * (face_h + side_h) + head_in),
                  layout="constrained")
    a, b = fig.subplots(2, 1, height_ratios=[face_h, side_h], sharex=True)
    fa = _circles(a, np.zeros(0), np.zeros(0), np.zeros(0))
    fb = _circles(b, np.zeros(0), np.zeros(0), np.zeros(0), alpha=0.25)
    shown = "" if w >= 0.999 * lx else f" (box {lx / rp:g} r_p wide: the ring's part)"
    a.set(xlim=(x0 / rp, x1 / rp), ylim=(-ly / 2 / rp, ly / 2 / rp), aspect="equal",
          ylabel="y (r_p, azimuthal)", title="face-on" + shown)
    b.set(xlim=(x0 / rp, x1 / rp), ylim=(-zmax / rp * k, zmax / rp * k), aspect="equal",
          xlabel="x (r_p, radial)", ylabel="z (r_p)",
          title="side-on" + (f" (z stretched x{k})" if k > 1 else ""))
    if k > 1:  # ticks at round values of the true z
        from matplotlib.ticker import MaxNLocator

        ticks = MaxNLocator(nbins=4, steps=[1, 2, 5, 10]).tick_values(-zmax / rp, zmax / rp)
        ticks = ticks[np.abs(ticks) <= zmax / rp]
        b.set_yticks(ticks * k, [f"{v:g}" for v in ticks])
    head = fig.suptitle("", fontsize=9)
    return fig, (fa, fb, head, k, rp)


def _show_snapshot(rec: Any, index: int, parts: tuple) -> None:
    """Put snapshot ``index`` into the circles of `_snapshot_canvas`, and its time and
    N into the title."""
    fa, fb, head, k, rp = parts
    s = rec.snapshots
    x, y, z = (np.asarray(s[q][index], dtype=float) for q in ("x", "y", "z"))
    r = _radii(rec, index, x.size)
    for col in (fa, fb):
        col.set_angles(np.zeros_like(r))
    fa.set_offsets(np.column_stack([x / rp, y / rp]))
    fa.set_widths(2 * r / rp)
    fa.set_heights(2 * r / rp)
    fb.set_offsets(np.column_stack([x / rp, z / rp * k]))
    fb.set_widths(2 * r / rp)
    fb.set_heights(2 * r / rp * k)  # the true radius in z, on the stretched axis
    t = float(s["t"][index])
    note = ""
    if t == 0.0 and len(s["t"]) == 1:  # a run shorter than snapshot_every has only this one
        note = " (the initial state: the run is shorter than snapshot_every)"
    head.set_text(f"{_title(rec)}\n{_time_text(rec, t)}, N = {x.size}{note}")


def _time_text(rec: Any, t: float) -> str:
    om = report.ring_units(rec).Omega
    if math.isfinite(om):
        return f"t = {t * om / (2 * math.pi):.2f} orbits"
    return f"t = {t:.4g} s"


def snapshot_figure(rec: Any, index: int = -1) -> Any:
    """Face-on and side-on views of one snapshot, particles drawn to scale.

    Parameters
    ----------
    rec : ringplug.io.RunRecord
        A run file's contents.
    index : int
        Which snapshot (default: the last).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes, titled "face-on" and "side-on"; lengths in particle radii.  A
        side-on view much wider than tall is stretched in z by a whole factor that
        its axis label states (the circles stay circles of the true radius in data
        units, drawn as ellipses).
    """
    s = rec.snapshots
    if "x" not in s or len(s["t"]) == 0:
        raise ValueError("the run file has no snapshots")
    fig, parts = _snapshot_canvas(rec, 7.0, 1.0)
    _show_snapshot(rec, index, parts)
    return fig


def write_movie(rec: Any, path: str | os.PathLike, *, fps: float = 8.0, dpi: float = 100.0) -> int:
    """An animation of every snapshot of a run, face-on and side-on, time in orbits.

    The format comes from the extension: ``.gif`` through Pillow (a matplotlib
    dependency, always there), ``.mp4`` through ffmpeg (refused, with the reason, if
    ffmpeg is not installed).  Written to a temporary name and renamed.

    Parameters
    ----------
    rec : ringplug.io.RunRecord
        A run file's contents.
    path : str or PathLike
        Output file, ``.gif`` or ``.mp4``.
    fps : float
        Frames (snapshots) per second.
    dpi : float
        Dots per inch.

    Returns
    -------
    int
        The number of frames written (the number of snapshots).
    """
    from matplotlib import animation

    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".gif", ".mp4"):
        raise ValueError(f"movie {path!r}: the extension gives the format, .gif or .mp4")
    if ext == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise ValueError(f"movie {path!r}: MP4 needs ffmpeg, which is not installed here; "
                         "write a .gif (Pillow) or install ffmpeg")
    s = rec.snapshots
    n_frames = len(s.get("t", ()))
    if "x" not in s or n_frames == 0:
        raise ValueError("the run file has no snapshots")
    fig, parts = _snapshot_canvas(rec, 6.0, 0.9)
    writer = (animation.PillowWriter(fps=fps) if ext == ".gif"
              else animation.FFMpegWriter(fps=fps, codec="h264",
                                          extra_args=["-pix_fmt", "yuv420p"]))
    tmp = f"{path}.{os.getpid()}.tmp{ext}"
    try:
        with writer.saving(fig, tmp, dpi):
            for i in range(n_frames):
                _show_snapshot(rec, i, parts)
                writer.grab_frame()
        os.replace(tmp, path)
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
        if os.path.exists(tmp):
            os.remove(tmp)
    return n_frames


# ----------------------------------------------------------------- time series ---

#: The time-series panels: (key, title, box-RMS companion drawn dashed, or '').
TIMESERIES_PANELS = (("c_x", "c_x radial dispersion", "c_x_box"),
                     ("c_y", "c_y azimuthal dispersion", "c_y_box"),
                     ("c_z", "c_z vertical dispersion", "c_z_box"),
                     ("T_g", "T_g granular temperature", "T_g_box"),
                     ("t_v", "t_v vertical thickness", ""),
                     ("omega_c", "omega_c impact frequency", ""),
                     ("Q", "Toomre Q", ""),
                     ("w_r", "w_r radial width", ""),
                     ("tau", "tau optical depth", ""))


def _panels(rec: Any) -> list[tuple[str, str, str]]:
    c, ts = rec.config, rec.timeseries
    out = []
    for key, title, comp in TIMESERIES_PANELS:
        if key not in ts:
            continue
        # constant by construction in a T1 box: tau (N and the box are fixed) and w_r
        if key in ("tau", "w_r") and c.get("box", "T1") == "T1":
            continue
        if key == "Q" and c.get("gravity", "none") == "none":
            continue
        out.append((key, title, comp if comp in ts else ""))
    return out


def _ring_scale(key: str, units: report.RingUnits) -> tuple[float, str, str]:
    """(factor to ring units, ring unit, SI unit) of a time-series key."""
    q = next((q for q in report.QUANTITIES if q.key == key), None)
    if q is None:
        return 1.0, "", ""
    if q.ring_unit:
        return units.factor(q.scale), q.ring_unit, q.si_unit
    return 1.0, "" if q.si_unit == "1" else q.si_unit, ""


def _window(rec: Any) -> tuple[float, bool]:
    """Start of the averaging window (s) and whether it is a steady one."""
    s, t = rec.summary, np.asarray(rec.timeseries["t"], dtype=float)
    if s.get("steady") and math.isfinite(float(s.get("t_steady", math.nan))):
        return float(s["t_steady"]), True
    return float(t[t.size // 2]), False


def _draw_series(ax: Any, rec: Any, key: str, comp: str, *, color: str = "C0",
                 label: str | None = None, shade: bool = True) -> None:
    ts, s = rec.timeseries, rec.summary
    units = report.ring_units(rec)
    f, _, _ = _ring_scale(key, units)
    x = np.asarray(ts["t"], dtype=float) / units.period
    ax.plot(x, np.asarray(ts[key]) * f, lw=0.9, color=color,
            label=label if label is not None else "local RVE (paper)" if comp else None)
    if comp:
        ax.plot(x, np.asarray(ts[comp]) * f, lw=0.8, ls="--", color=color, alpha=0.7,
                label=None if label is not None else "box RMS")
    if not s or not len(x):
        return
    t0, steady = _window(rec)
    x0 = t0 / units.period
    if shade:
        ax.axvspan(x0, x[-1], color="0.88" if steady else "#f6d5d5", zorder=0, lw=0)
    mean, err = s.get(f"{key}_mean"), s.get(f"{key}_err")
    if isinstance(mean, (int, float)) and math.isfinite(mean):
        line = "k" if shade else color  # on one run's data, black stands out
        ax.hlines(mean * f, x0, x[-1], color=line, lw=1.2)
        if isinstance(err, (int, float)) and math.isfinite(err):
            ax.fill_between([x0, x[-1]], (mean - err) * f, (mean + err) * f, color=line,
                            alpha=0.3, lw=0)


def timeseries_figure(rec: Any) -> Any:
    """The main diagnostics against orbits, in ring units (SI on the right axis).

    Panels (axes titles): c_x, c_y, c_z, T_g (local RVE solid, box RMS dashed), t_v,
    omega_c; Q with self-gravity; w_r and tau for a T2 ring (in a T1 box both are
    constant by construction).  The averaging window is shaded, grey when steady,
    red when the run is not steady (then the last half), and its mean ± error drawn.

    Returns
    -------
    matplotlib.figure.Figure
    """
    panels = _panels(rec)
    units = report.ring_units(rec)
    n = len(panels)
    ncol = 2 if n > 4 else 1
    nrow = math.ceil(n / ncol)
    fig = _figure(figsize=(6.0 * ncol, 1.9 * nrow + 1.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, sharex=True, squeeze=False)).ravel()
    for ax, (key, title, comp) in zip(axes, panels, strict=False):
        f, ring_unit, si_unit = _ring_scale(key, units)
        _draw_series(ax, rec, key, comp)
        ax.set_title(title, fontsize=9, loc="left")
        ax.set_ylabel(ring_unit)
        if si_unit and f != 1.0:
            sec = ax.secondary_yaxis("right", functions=(lambda v, f=f: v / f,
                                                         lambda v, f=f: v * f))
            sec.set_ylabel(si_unit, fontsize=8)
        if comp:
            ax.legend(fontsize=7, loc="upper right")
        ax.grid(alpha=0.3)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    for ax in axes[max(0, len(panels) - ncol):len(panels)]:
        ax.set_xlabel("t (orbits)")
        ax.tick_params(labelbottom=True)
    _, steady = _window(rec) if rec.summary else (0.0, False)
    shade = "grey: steady window" if steady else "red: last half, NOT steady"
    fig.suptitle(f"{_title(rec)}; {shade}; line and band: mean +- error", fontsize=9)
    return fig


def plot_run(run_file: str | os.PathLike, prefix: str | None = None, *,
             dpi: float = 120.0) -> list[str]:
    """Write ``<prefix>-snapshot.png`` and ``<prefix>-timeseries.png`` (at ``dpi`` dots
    per inch); return their paths."""
    from . import io

    rec = io.read_run(run_file)
    prefix = prefix or os.path.splitext(os.fspath(run_file))[0]
    out = [prefix + "-snapshot.png", prefix + "-timeseries.png"]
    save_figure(snapshot_figure(rec), out[0], dpi=dpi)
    save_figure(timeseries_figure(rec), out[1], dpi=dpi)
    return out


# ------------------------------------------------------------------ comparing ---

def compare_figure(records: Sequence[Any], names: Sequence[str],
                   keys: Sequence[str] | None = None) -> Any:
    """Time series of several runs overlaid, one panel per quantity, each run's
    averaging window mean ± error drawn.  ``keys`` default: the panels every run has
    (`timeseries_figure`'s)."""
    if keys is None:
        common = None
        for r in records:
            ks = [k for k, _, _ in _panels(r)]
            common = ks if common is None else [k for k in common if k in ks]
        keys = common or []
    titles = {k: t for k, t, _ in TIMESERIES_PANELS}
    n = len(keys)
    if n == 0:
        raise ValueError("the runs have no time-series quantity in common")
    ncol = 2 if n > 3 else 1
    nrow = math.ceil(n / ncol)
    fig = _figure(figsize=(6.0 * ncol, 2.0 * nrow + 1.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, sharex=True, squeeze=False)).ravel()
    for ax, key in zip(axes, keys, strict=False):
        for i, (rec, name) in enumerate(zip(records, names, strict=True)):
            if key not in rec.timeseries:
                continue
            _draw_series(ax, rec, key, "", color=f"C{i % 10}", label=os.path.basename(name),
                         shade=False)
        f, ring_unit, _ = _ring_scale(key, report.ring_units(records[0]))
        ax.set_title(titles.get(key, key), fontsize=9, loc="left")
        ax.set_ylabel(ring_unit)
        ax.grid(alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[max(0, n - ncol):n]:
        ax.set_xlabel("t (orbits)")
        ax.tick_params(labelbottom=True)
    axes[0].legend(fontsize=7)
    fig.suptitle("runs overlaid (ring units); lines: mean +- error over each run's "
                 "averaging window", fontsize=9)
    return fig


def scan_figure(records: Sequence[Any], x_key: str, keys: Sequence[str], *,
                group_by: str | None = None, si: bool = False) -> Any:
    """Quantities against a configuration key, one point per run with its error bar.

    Parameters
    ----------
    records : sequence of RunRecord
        The runs.
    x_key : str
        A configuration key with a number in every run (``theta``, ``tau0`` ...).
    keys : sequence of str
        Summary quantities, one panel each (ring units where there are some).
    group_by : str, optional
        A configuration key whose values give separate series (``gravity``); default:
        the one non-numeric key that differs between the runs, if any.
    si : bool
        Plot in SI units.  In ring units each run is scaled by its own Ω (and r_p):
        when those differ between the runs (a θ scan at fixed mass changes Ω) the axis
        says so, and ratios between runs differ from the SI ones.

    Returns
    -------
    matplotlib.figure.Figure
        A log abscissa when x spans more than a factor 3 (the paper's θ scans are
        semi-log).  A run that is not steady is drawn with an open symbol.
    """
    xs = []
    for r in records:
        v = r.config.get(x_key)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise ValueError(f"--x {x_key}: every run needs a number for this configuration "
                             f"key; one has {v!r}")
        xs.append(float(v))
    if group_by is None:
        differ = [k for k in sorted({k for r in records for k in r.config})
                  if k != x_key and len({repr(r.config.get(k)) for r in records}) > 1]
        text = [k for k in differ if all(isinstance(r.config.get(k), str) for r in records)]
        group_by = text[0] if len(text) == 1 else None
    groups: dict[str, list[int]] = {}
    for i, r in enumerate(records):
        groups.setdefault(str(r.config.get(group_by)) if group_by else "", []).append(i)
    n = len(keys)
    ncol = 2 if n > 2 else 1
    nrow = math.ceil(n / ncol)
    fig = _figure(figsize=(5.5 * ncol, 2.8 * nrow + 0.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    by_key = {q.key: q for q in report.QUANTITIES}
    for ax, key in zip(axes, keys, strict=False):
        if key not in by_key:
            raise ValueError(f"unknown quantity {key!r}; one of "
                             f"{', '.join(q.key for q in report.QUANTITIES)}")
        q = by_key[key]
        any_open = False
        for j, (g, idx) in enumerate(groups.items()):
            idx = sorted(idx, key=lambda i: xs[i])
            x, y, e, steady = [], [], [], []
            for i in idx:
                rec = records[i]
                f = report.ring_units(rec).factor(q.scale) if q.ring_unit and not si else 1.0
                if q.scale == "rp" and not q.ring_unit:
                    f = 1.0
                m, er = rec.summary.get(f"{key}_mean"), rec.summary.get(f"{key}_err")
                x.append(xs[i])
                y.append(float(m) * f if isinstance(m, (int, float)) else math.nan)
                e.append(float(er) * f if isinstance(er, (int, float)) else math.nan)
                steady.append(bool(rec.summary.get("steady")))
            color = f"C{j % 10}"
            lab = f"{group_by} = {g}" if group_by else None
            ax.errorbar(x, y, yerr=e, color=color, marker="o", ms=4, capsize=2, lw=1,
                        label=lab)
            open_ = [k for k, s_ in enumerate(steady) if not s_]
            if open_:
                # a hollow ring with a thick edge over the filled point: at the default
                # size a thin-edged open marker was hard to tell from a filled one
                any_open = True
                ax.plot([x[k] for k in open_], [y[k] for k in open_], "o", ms=9, mfc="white",
                        mec=color, mew=1.8, label=None, zorder=3)
        if any_open:
            ax.plot([], [], "o", ms=9, mfc="white", mec="0.3", mew=1.8, label="not steady")
        ax.set_title(q.label, fontsize=9, loc="left")
        si_label = "" if q.si_unit == "1" else q.si_unit
        if si or not q.ring_unit:
            ax.set_ylabel(si_label)
        else:
            # the scales this quantity's ring unit is made of, where they differ by run
            units = [report.ring_units(r) for r in records]
            own = [name for name, vals, used in (
                ("r_p", [u.rp for u in units], q.scale in ("v", "v2", "visc")),
                ("Omega", [u.Omega for u in units], q.scale in ("v", "v2", "visc", "rate")))
                if used and max(vals) - min(vals) > 1e-9 * max(vals)]
            ax.set_ylabel(q.ring_unit + (f", each run's own {' and '.join(own)}" if own else ""))
        ax.set_xlabel(x_key)
        if min(xs) > 0 and max(xs) / min(xs) > 3:
            from matplotlib.ticker import FuncFormatter, NullFormatter

            ax.set_xscale("log")
            if len(set(xs)) <= 8:  # a tick at every value, written plainly
                ax.set_xticks(sorted(set(xs)))
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _p: f"{v:g}"))
            ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(alpha=0.3)
        if group_by or any_open:
            ax.legend(fontsize=7)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle(f"against {x_key}: mean +- error over each run's averaging window "
                 "(open: not steady)", fontsize=9)
    return fig


# ----------------------------------------------------------------- frequencies ---

def frequency_figure(body: Any, thetas: np.ndarray, radii: np.ndarray, *,
                     method: str = "closed", particle_density: float = 900.0,
                     theta_marks: Sequence[float] = ()) -> Any:
    """Analogues of the paper's Figures 14-16 for ``body``'s family of equal mass and
    volume (a `ringplug.Spheroid`).

    Squares of the frequencies are drawn relative to the point mass's GM/r³ at each
    radius, so that every requested radius reads on one scale and the values near the
    ring are not flattened by the steep rise towards the surface.  Panels: (a)
    Ω², κ², ν², ξ relative to GM/r³ against θ at every ring radius (Fig. 14a);
    (b) dΩ/dθ, dκ/dθ, dν/dθ relative to the point mass's Ω (Fig. 14b); (c) the Roche
    radius against θ with every ring radius (Fig. 14c); (d) κ*, Ω*, ν* (scaled by
    the equal-volume sphere) against θ at every radius (Fig. 15); (e) the squares
    relative to GM/r³ against ζ at the smallest, unit and largest θ, each ring's ζ
    marked (Fig. 16).  The requested θ (``theta_marks``) is a vertical line in
    (a)-(d).  NaN (κ² ≤ 0: no epicycles) leaves gaps.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from scipy.constants import G

    thetas = np.asarray(thetas, dtype=float)
    radii = np.asarray(radii, dtype=float)
    family = [body.with_theta(float(t)) for t in thetas]
    sphere = body.equivalent_sphere()
    gm = G * body.mass
    styles = ("-", "--", ":", "-.")
    fig = _figure(figsize=(15, 9), layout="constrained")
    ax = fig.subplots(2, 3).ravel()
    for j, r in enumerate(radii):
        ls = styles[j % len(styles)]
        kep = gm / r**3
        sq = np.array([b.frequency_squares(r, method=method) for b in family])
        O2, k2, n2 = sq[:, 0] / kep, sq[:, 1] / kep, sq[:, 2] / kep
        z = body.zeta(r)
        tag = rf"$\zeta$={z:.3g}"
        ax[0].plot(thetas, k2, ls=ls, color="C0", label=rf"$\kappa^2$, {tag}")
        ax[0].plot(thetas, O2, ls=ls, color="C1", label=rf"$\Omega^2$, {tag}")
        ax[0].plot(thetas, n2, ls=ls, color="C2", label=rf"$\nu^2$, {tag}")
        ax[0].plot(thetas, k2 - 3.0 * O2, ls=ls, color="C3", label=rf"$\xi$, {tag}")
        if len(thetas) >= 3:
            with np.errstate(invalid="ignore"):
                Om = np.sqrt(O2)
                kap = np.sqrt(np.where(k2 > 0, k2, np.nan))
                nu = np.sqrt(np.where(n2 >= 0, n2, np.nan))
            for y, c, lab in ((kap, "C0", r"d$\kappa$/d$\theta$"),
                              (Om, "C1", r"d$\Omega$/d$\theta$"),
                              (nu, "C2", r"d$\nu$/d$\theta$")):
                ax[1].plot(thetas, np.gradient(y, thetas), ls=ls, color=c, label=f"{lab}, {tag}")
        ref = sphere.frequency_squares(r, method=method)
        with np.errstate(invalid="ignore"):
            kstar = np.sqrt(np.where(sq[:, 1] > 0, sq[:, 1], np.nan) / ref.kappa2)
        ax[3].plot(thetas, kstar, ls=ls, color="C0", label=rf"$\kappa^*$, {tag}")
        ax[3].plot(thetas, np.sqrt(sq[:, 0] / ref.Omega2), ls=ls, color="C1",
                   label=rf"$\Omega^*$, {tag}")
        ax[3].plot(thetas, np.sqrt(sq[:, 2] / ref.nu2), ls=ls, color="C2",
                   label=rf"$\nu^*$, {tag}")
        ax[2].axhline(r, color="0.4", ls=ls, lw=0.8, label=f"ring r = {r:.4g} m")
    ax[0].set(xlabel=r"$\theta$", ylabel=r"relative to $GM/r^3$",
              title=r"(a) $\Omega^2, \kappa^2, \nu^2, \xi$ (Fig. 14a)")
    ax[1].set(xlabel=r"$\theta$", ylabel=r"relative to $\sqrt{GM/r^3}$",
              title="(b) derivatives (numerical; Fig. 14b)")
    roche = [b.roche_radius(particle_density) for b in family]
    ax[2].plot(thetas, roche, color="k", label="Roche radius")
    ax[2].set(xlabel=r"$\theta$", ylabel="m",
              title=rf"(c) Roche radius, $\rho_p$ = {particle_density:g} kg/m$^3$ (Fig. 14c)")
    ax[3].set(xlabel=r"$\theta$", ylabel="scaled frequency",
              title="(d) scaled by the equal-volume sphere (Fig. 15)")
    picks = sorted({float(thetas.min()), 1.0, float(thetas.max())})
    zeta_ring = [body.zeta(r) for r in radii]
    for t, ls in zip(picks, styles, strict=False):
        b = body.with_theta(t)
        z_surface = b.zeta(b.a_r)
        lo = z_surface * 1.02
        hi = max(3.0 * max(zeta_ring), 4.0 * z_surface)
        zetas = np.geomspace(lo, hi, 300)
        rr = b.effective_radius * np.sqrt(zetas)
        s = b.frequency_squares(rr, method=method)
        kep = gm / rr**3
        ax[4].plot(zetas, s.Omega2 / kep, ls=ls, color="C1", label=rf"$\Omega^2$, $\theta$={t:.3g}")
        ax[4].plot(zetas, s.kappa2 / kep, ls=ls, color="C0", label=rf"$\kappa^2$, $\theta$={t:.3g}")
        ax[4].plot(zetas, s.nu2 / kep, ls=ls, color="C2", label=rf"$\nu^2$, $\theta$={t:.3g}")
    for z in zeta_ring:
        ax[4].axvline(z, color="k", lw=0.8, ls=":")
    ax[4].set(xscale="log", xlabel=r"$\zeta = r^2/(a_r^2 a_z)^{2/3}$",
              ylabel=r"relative to $GM/r^3$",
              title=r"(e) squares vs ring distance; dotted: the ring's $\zeta$ (Fig. 16)")
    for t in theta_marks:
        for a in ax[:4]:
            a.axvline(float(t), color="m", lw=1.0, alpha=0.7)
    ax[5].axis("off")
    info = (f"family of equal mass and volume\nmass = {body.mass:.6g} kg\n"
            f"density = {body.density:.6g} kg/m^3\n"
            f"effective radius = {body.effective_radius:.6g} m\n"
            f"ring radii = {', '.join(f'{x:.6g}' for x in radii)} m\n"
            f"ring zeta = {', '.join(f'{z:.4g}' for z in zeta_ring)}\n"
            + (f"requested theta (magenta) = {', '.join(f'{t:g}' for t in theta_marks)}\n"
               if len(theta_marks) else "") + f"method = {method}")
    ax[5].text(0.0, 0.95, info, va="top", family="monospace", fontsize=9,
               transform=ax[5].transAxes)
    for a in ax[:5]:
        a.grid(alpha=0.3)
        if a.get_legend_handles_labels()[1]:
            a.legend(fontsize=6, ncol=2 if len(radii) > 1 else 1)
    return fig

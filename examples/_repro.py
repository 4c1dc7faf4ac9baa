"""Shared plumbing of the reproduction scripts in this directory (not a public API).

Each reproduction script builds one or more `ringplug.sweep.SweepSpec` grids, runs
them on Dask with `ringplug.sweep.run_sweep` (a `LocalCluster` by default, or an
existing scheduler with ``--scheduler``), reads back the gathered ``summary.csv``
and the per-run HDF5 files, and writes its figures (PNG) and tables (CSV and
Markdown) into an output directory.  This module holds what they share: the
command line, running a grid, reading its table, trend signs, tables and plots.
All quantities are SI (t_v, w_r in particle radii, as the paper plots them).

Part of a reproduction (`select_sweeps`): ``--only KEY=V1,V2`` (repeatable) chooses
the runs that are *run*.  KEY is a grid key of a script's sweep (``theta``,
``gravity``, ...: the sweep runs those values, `ringplug.sweep.SweepSpec.only`, with
the run names and files of the whole sweep) or a key of its base configuration
(``box=T2`` in section5_wakes.py, whose sweeps T1 and T2 differ in their base: a
sweep whose base value is not listed is not run, and neither is a sweep that does not
set KEY at all).  A KEY or value that none of the script's sweeps has is refused
before anything runs.  The tables, figures and claims always cover every sweep
whole, gathered from every run file present (`ringplug.sweep.gather_sweep`): the runs
just made, those of earlier calls, and those of the sweeps ``--only`` did not run.
``--analyse-only`` runs nothing and gathers the same way; with ``--only`` it is
refused (there is nothing to choose).  Runs that are missing, incomplete or failed
are NaN in the tables (their ``status`` column says which, `status_of`) and absent
from the figures, and a claim that needs them says "not evaluated: runs missing".
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ringplug import checks, io  # noqa: E402
from ringplug.sweep import (  # noqa: E402
    STATUSES,
    SweepSpec,
    gather_sweep,
    matches_value,
    no_run_files_text,
    parse_selection,
    run_sweep,
)

#: The paper's Section 5 axis ratios.
THETAS = [0.4, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0]
#: Orbital period of a ring at 100,000 km around the spherical Saturn-like body (s).
PERIOD_SPHERE = 32270.287802354644


def parser(doc: str) -> argparse.ArgumentParser:
    """The common command line: ``--full``, ``--out``, ``--scheduler``, ``--workers``,
    ``--t-end``, ``--only``, ``--analyse-only``."""
    p = argparse.ArgumentParser(description=doc.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="\n".join(doc.splitlines()[1:]))
    p.add_argument("--full", action="store_true",
                   help="the paper's Table 2 sizes and run lengths (hours to days)")
    p.add_argument("--out", default=None, help="output directory (default: a name per script)")
    p.add_argument("--scheduler", default=None,
                   help="address of an existing Dask scheduler (default: a LocalCluster)")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster workers (default: the number of cores)")
    p.add_argument("--t-end", type=float, default=None,
                   help="override every run's t_end (s), e.g. for a quick smoke test; a run "
                        "ends at its first output at or after it (outputs every 1/4 orbit "
                        "unless a script sets output_every).  It is part of the run file "
                        "names: give it to --analyse-only too")
    add_selection_options(p)
    return p


def add_selection_options(p: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--only KEY=V1,V2`` (repeatable) and ``--analyse-only`` (module docstring)."""
    p.add_argument("--only", action="append", default=[], metavar="KEY=V1,V2",
                   help="run these runs only (repeatable: other keys narrow the runs "
                        "further, the same key again adds values): KEY a grid key (runs "
                        "those values, in the order listed) or a base key (runs only the "
                        "sweeps whose value is listed); numbers compare numerically.  The "
                        "figures and tables still cover every run whose file is present")
    p.add_argument("--analyse-only", action="store_true",
                   help="run nothing: the figures and tables from the run files present "
                        "(missing runs NaN in the tables with their status, absent from "
                        "the figures, their claims not evaluated); not with --only")


def _refuse(message: str) -> None:
    """Bad ``--only``: one line on stderr and exit status 2, before anything runs."""
    print(f"{os.path.basename(sys.argv[0])}: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def _text(values: Iterable[Any]) -> str:
    out: list[str] = []
    for v in values:
        t = json.dumps(v) if isinstance(v, (list, tuple)) else str(v)
        if t not in out:
            out.append(t)
    return ", ".join(out)


def select_sweeps(specs: Mapping[str, SweepSpec],
                  args: argparse.Namespace) -> dict[str, SweepSpec | None]:
    """Apply ``--only`` to a script's sweeps: each kept (restricted) or None (left out).

    Every key and value of ``--only`` must belong to at least one of ``specs`` (as a
    grid key's value or a base value); otherwise the script stops with one line
    naming the key and the values its sweeps have, exit status 2.  Per sweep, a grid
    key keeps the listed values it has (`SweepSpec.only`; none of them: left out);
    a base key, or a key the sweep does not set, leaves the sweep out unless its
    value is listed.
    """
    only = getattr(args, "only", None) or []
    if only and getattr(args, "analyse_only", False):
        _refuse("--analyse-only runs nothing and reads every run present; --only chooses "
                "runs to run: give one of them")
    if not only:
        return dict(specs)
    try:
        sel = parse_selection(only)
    except ValueError as exc:
        _refuse(f"--only: {exc}")
    for key, wanted in sel.items():
        values = [v for s in specs.values() for v in
                  (s.grid[key] if key in s.grid else [s.base[key]] if key in s.base else [])]
        if not any(key in s.grid or key in s.base for s in specs.values()):
            grid_keys = sorted({k for s in specs.values() for k in s.grid})
            base_keys = sorted({k for s in specs.values() for k in s.base} - set(grid_keys))
            _refuse(f"--only: {checks.unknown_names([key], grid_keys + base_keys)} is not a "
                    f"parameter of this script's runs (grid keys: {', '.join(grid_keys)}; "
                    f"base keys: {', '.join(base_keys)})")
        for w in wanted:
            if not any(matches_value(w, v) for v in values):
                _refuse(f"--only: {key} = {w} is not a value of this script's runs (their "
                        f"values: {_text(values)})")
    out: dict[str, SweepSpec | None] = {}
    for name, spec in specs.items():
        keep: dict[str, list[str]] = {}
        left_out = None
        for key, wanted in sel.items():
            if key in spec.grid:
                hit = [w for w in wanted if any(matches_value(w, v) for v in spec.grid[key])]
                if not hit:
                    left_out = f"its {key} values are {_text(spec.grid[key])}"
                keep[key] = hit
            elif key in spec.base:
                if not any(matches_value(w, spec.base[key]) for w in wanted):
                    left_out = f"its {key} is {_text([spec.base[key]])}"
            else:
                left_out = f"it does not set {key}"
            if left_out:
                break
        if left_out:
            print(f"{name}: not run by --only ({left_out}); its files present are read")
            out[name] = None
        else:
            out[name] = spec.only(keep)
    return out


def runs_text(n: int) -> str:
    """'1 run', '3 runs'."""
    return f"{n} run" + ("" if n == 1 else "s")


def status_of(row: Mapping[str, Any]) -> str:
    """A run's status for a script's table: ok, incomplete (with how far it got),
    failed or not run (also for a run absent from its sweep's table)."""
    status = str(row.get("status") or "not run")
    done = row.get("done_fraction")
    if status == "incomplete" and isinstance(done, float) and math.isfinite(done):
        return f"incomplete ({100 * done:.0f}%)"
    return status


def status_text(rows: Sequence[dict[str, Any]]) -> str:
    """'3 ok, 1 incomplete, 28 not run' of a table's rows."""
    counts = {s: 0 for s in STATUSES}  # in the order of the sweep's statuses
    for r in rows:
        counts[str(r.get("status"))] = counts.get(str(r.get("status")), 0) + 1
    return ", ".join(f"{n} {s}" for s, n in counts.items() if n) or "no runs"


def with_t_end(base: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    """``base`` with ``t_end`` replaced by ``--t-end`` when it was given."""
    return base if args.t_end is None else {**base, "t_end": args.t_end}


def run_grid(name: str, base: dict[str, Any], grid: dict[str, list[Any]], out: str,
             args: argparse.Namespace) -> list[dict[str, Any]]:
    """Run one grid with `run_sweep` into ``out/name`` and return its rows (every run's).

    `run_grids` for one grid: the same ``--only`` and ``--analyse-only``.
    """
    return run_grids({name: (base, grid)}, out, args)[name]


def run_grids(grids: Mapping[str, tuple[dict[str, Any], dict[str, list[Any]]]], out: str,
              args: argparse.Namespace) -> dict[str, list[dict[str, Any]]]:
    """Run each grid (name → (base, grid)) with `run_sweep` into ``out/name``, one after
    the other; return each one's rows.

    Finished runs are not repeated (the sweep skips complete files), so a script
    that was stopped can simply be started again.  ``--only`` restricts what is run
    (`select_sweeps`: all checked before any runs); the rows are still every run of
    every grid, those not run now gathered from their files (`gather_sweep`; a grid
    ``--only`` leaves out is gathered whole).  ``--analyse-only`` gathers every
    table instead of running.  When a grid has no run file at all, one line says so
    and how many files of other configurations its directory holds.

    Returns
    -------
    dict of str to list of dict
        Per grid, one row per run: the grid keys, ``status`` (ok, failed, and for runs
        not made by this call also incomplete and not run), ``file`` (absolute path),
        ``done_fraction`` of an incomplete run, and every summary
        ``<q>_mean``/``<q>_err`` as floats.
    """
    specs = {name: SweepSpec(base=base, grid=grid, output_dir=os.path.join(out, name),
                             retries=1) for name, (base, grid) in grids.items()}
    chosen = select_sweeps(specs, args)
    os.makedirs(out, exist_ok=True)  # once --only is known to be good: bad input writes nothing
    result: dict[str, list[dict[str, Any]]] = {}
    for name, whole in specs.items():
        part = chosen[name]
        t0 = time.time()
        if getattr(args, "analyse_only", False) or part is None:
            table = gather_sweep(whole)
            rows = read_table(table)
            print(f"{name}: {runs_text(len(whole.runs()))} gathered, none run "
                  f"({status_text(rows)}) -> {table}")
            line = no_run_files_text(whole, table, "other options, e.g. --t-end, --full?")
            if line and getattr(args, "analyse_only", False):
                print(f"{os.path.basename(sys.argv[0])}: {name}: {line}", file=sys.stderr)
        else:
            table = run_sweep(part, scheduler=args.scheduler, n_workers=args.workers,
                              progress=True)
            n = len(part.runs())
            if n != len(whole.runs()):  # --only: the table is the whole sweep's
                table = gather_sweep(whole, ran=table)
            rows = read_table(table)
            print(f"{name}: {runs_text(n)} in {time.time() - t0:.0f} s; of its "
                  f"{runs_text(len(rows))}: {status_text(rows)} -> {table}")
        result[name] = rows
    return result


def read_table(path: str) -> list[dict[str, Any]]:
    """Read a sweep's ``summary.csv``; numbers become floats, JSON lists lists, and the
    blank means and errors of runs not finished NaN."""
    rows = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row: dict[str, Any] = {}
            for k, v in r.items():
                if v.startswith("["):
                    row[k] = json.loads(v)
                    continue
                try:
                    row[k] = float(v)
                except ValueError:
                    # a run not finished has no summary: its means and errors are NaN
                    row[k] = math.nan if v == "" and k.endswith(("_mean", "_err")) else v
            row["file"] = os.path.join(os.path.dirname(path), r["file"])
            rows.append(row)
    return rows


def pick(rows: Iterable[dict[str, Any]], **where: Any) -> list[dict[str, Any]]:
    """The rows whose keys equal ``where``'s values (None matches '' too)."""
    def ok(r: dict[str, Any]) -> bool:
        return all(r.get(k) == v or (v is None and r.get(k) == "") for k, v in where.items())
    return [r for r in rows if ok(r)]


def column(rows: Sequence[dict[str, Any]], q: str) -> tuple[np.ndarray, np.ndarray]:
    """Means and 1-sigma errors of quantity ``q`` over ``rows`` (NaN where missing)."""
    def num(v: Any) -> float:
        return float(v) if isinstance(v, (int, float)) else math.nan

    m = np.array([num(r.get(f"{q}_mean")) for r in rows])
    e = np.array([num(r.get(f"{q}_err")) for r in rows])
    return m, e


def add_spreading_rate(rows: list[dict[str, Any]]) -> None:
    """Add ``s_wr_mean``/``s_wr_err`` (rp/s, paper App. C item 5) from each run's w_r series.

    The slope of w_r over the averaging window (the steady part, or the second half
    of the run when no steady state was found), by `ringplug.diagnostics.spreading_rate`.
    """
    from ringplug.diagnostics import spreading_rate

    for r in rows:
        if r.get("status") != "ok":
            continue
        ts = io.read_run(r["file"]).timeseries
        t, w = np.asarray(ts["t"]), np.asarray(ts["w_r"])
        t0 = r.get("t_steady", math.nan)
        sel = t >= t0 if isinstance(t0, float) and math.isfinite(t0) else t >= t[len(t) // 2]
        if sel.sum() < 4:
            r["s_wr_mean"] = r["s_wr_err"] = math.nan
            continue
        s = spreading_rate(t[sel], w[sel])
        r["s_wr_mean"], r["s_wr_err"] = s["s_wr"], s["s_wr_err"]


def trend(x: Sequence[float], y: Sequence[float], err: Sequence[float],
          n_sigma: float = 2.0) -> tuple[str, float]:
    """Classify how y varies with x in the arrows of the paper's Table D.4.

    Non-monotonic ('l'): the largest or the smallest value lies inside the range and
    differs from both end values by more than ``n_sigma`` combined errors.
    Otherwise the straight-line fit of y against ln x decides: a slope more than
    ``n_sigma`` standard errors from zero gives '↑' or '↓', else '∼' (no change
    within the errors).  The slope's error is the larger of the one propagated from
    the points' errors and the one from the scatter about the line.  The number of
    arrows follows the elasticity s = d ln|y| / d ln x of a fit of ln|y| on ln x: one
    for |s| < 0.5, two up to 2, three above (one if y changes sign).

    Returns
    -------
    (str, float)
        The arrow string and the elasticity s (NaN if y changes sign).
    """
    xa, ya, ea = (np.asarray(v, dtype=float) for v in (x, y, err))
    ok = np.isfinite(xa) & np.isfinite(ya) & (xa > 0)
    xa, ya, ea = xa[ok], ya[ok], np.where(np.isfinite(ea[ok]), ea[ok], 0.0)
    if len(xa) < 3:
        return "?", math.nan
    o = np.argsort(xa)
    xa, ya, ea = xa[o], ya[o], ea[o]
    lx = np.log(xa)
    s = float(np.polyfit(lx, np.log(np.abs(ya)), 1)[0]) \
        if np.all(ya > 0) or np.all(ya < 0) else math.nan
    for i in (int(np.argmax(ya)), int(np.argmin(ya))):
        if 0 < i < len(ya) - 1 and all(
                abs(ya[i] - ya[j]) > n_sigma * math.hypot(ea[i], ea[j]) for j in (0, -1)):
            return "l", s
    A = np.column_stack([lx - lx.mean(), np.ones_like(lx)])
    coef, *_ = np.linalg.lstsq(A, ya, rcond=None)
    sxx = float(np.sum((lx - lx.mean()) ** 2))
    resid = ya - A @ coef
    err_scatter = math.sqrt(float(np.sum(resid**2)) / (len(ya) - 2) / sxx)
    err_points = math.sqrt(float(np.sum((lx - lx.mean()) ** 2 * ea**2))) / sxx
    slope_err = max(err_scatter, err_points)
    if not abs(coef[0]) > n_sigma * slope_err:
        return "∼", s
    n = 1 if not abs(s) >= 0.5 else 2 if abs(s) < 2.0 else 3
    # The arrow follows y itself; pass |y| for a negative quantity such as xi.
    return ("↑" if coef[0] > 0 else "↓") * n, s


def write_table(path_stem: str, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    """Write ``<stem>.csv`` and ``<stem>.md`` (a Markdown table) with the same content."""
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return "nan" if not math.isfinite(v) else f"{v:.4g}"
        return str(v)

    with open(path_stem + ".csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows([[fmt(v) for v in r] for r in rows])
    with open(path_stem + ".md", "w") as fh:
        fh.write("| " + " | ".join(header) + " |\n")
        fh.write("|" + "---|" * len(header) + "\n")
        for r in rows:
            fh.write("| " + " | ".join(fmt(v) for v in r) + " |\n")
    print(f"wrote {path_stem}.csv and .md")


def errorbar(ax: plt.Axes, x: Sequence[float], rows: Sequence[dict[str, Any]], q: str,
             label: str, fmt: str = "-o", scale: float = 1.0) -> None:
    """Plot quantity ``q`` of ``rows`` against ``x`` with its 1-sigma error bars."""
    m, e = column(rows, q)
    ax.errorbar(x, m * scale, yerr=e * scale, fmt=fmt, ms=4, capsize=2, label=label)


def save(fig: plt.Figure, path: str) -> None:
    """Write a figure (PNG) and close it.

    A log axis with no positive data (e.g. a quantity that a very short run leaves
    NaN or zero) falls back to a linear one instead of failing.
    """
    for ax in fig.axes:
        for name in ("x", "y"):
            if getattr(ax, f"get_{name}scale")() != "log":
                continue
            data = [np.asarray(getattr(ln, f"get_{name}data")(), dtype=float)
                    for ln in ax.get_lines()]
            if not any(np.any(np.isfinite(d) & (d > 0)) for d in data):
                getattr(ax, f"set_{name}scale")("linear")
        if ax.get_xscale() == "log":
            # Label the scanned values themselves (theta, scaled frequencies).
            xs = sorted({float(v) for ln in ax.get_lines() for v in ln.get_xdata()
                         if np.isfinite(v) and v > 0})
            if 0 < len(xs) <= 12:
                ax.set_xticks(xs)
                ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
                ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"wrote {path}")


def clumping(x: np.ndarray, y: np.ndarray, lx: float, ly: float, cell: float) -> float:
    """Wake strength of a face-on snapshot: var(n)/mean(n) − 1 of the counts per cell.

    Counts of particles in square cells of side ``cell`` (m) over the region the
    ring occupies (its radial extent for T2); 0 for a Poisson (uniform random)
    distribution, positive when particles gather into wakes or clumps, slightly
    negative for a packed, repulsive layer.
    """
    xlo, xhi = (-lx / 2, lx / 2) if np.ptp(x) > 0.9 * lx else (np.percentile(x, 2),
                                                                 np.percentile(x, 98))
    nx = max(1, int((xhi - xlo) // cell))
    ny = max(1, int(ly // cell))
    h, _, _ = np.histogram2d(x, y, bins=[nx, ny], range=[[xlo, xlo + nx * cell],
                                                          [-ly / 2, -ly / 2 + ny * cell]])
    mean = h.mean()
    return float(h.var() / mean - 1.0) if mean > 0 else math.nan


def snapshot_panel(ax_xy: plt.Axes, ax_xz: plt.Axes | None, file: str, title: str,
                   index: int = -1) -> dict[str, np.ndarray]:
    """Draw one snapshot of a run file face-on (and side-on); return its positions (m)."""
    rec = io.read_run(file)
    s = rec.snapshots
    x, y, z = s["x"][index], s["y"][index], s["z"][index]
    rp = float(rec.config.get("radius", 1.0))
    ax_xy.scatter(x / rp, y / rp, s=0.6, c="k", lw=0)
    ax_xy.set_aspect("equal")
    ax_xy.set_title(title, fontsize=9)
    ax_xy.set_ylabel("y (r_p)")
    if ax_xz is not None:
        ax_xz.scatter(x / rp, z / rp, s=0.6, c="k", lw=0)
        ax_xz.set_ylabel("z (r_p)")
        ax_xz.set_xlabel("x (r_p)")
    return {"x": x, "y": y, "z": z, "t": np.asarray(s["t"])[index]}

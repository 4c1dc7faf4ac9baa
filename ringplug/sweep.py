"""Sweeps of ring-patch runs over a grid of configuration keys, on Dask.

A sweep is a base configuration plus a grid: every combination of the grid's
values is one run, written to its own HDF5 file (``ringplug.io``), and the
steady-state summaries are gathered into one CSV table.  Runs are Dask tasks
(``dask.distributed``): a `LocalCluster` on this machine by default, any existing
scheduler (``scheduler="tcp://host:8786"``, e.g. one started with the ``dask
scheduler`` and ``dask worker`` commands), or batch jobs that dask-jobqueue submits
for the sweep file's ``[cluster]`` table (``ringplug.cluster``; docs/cluster.md).

Resumable and idempotent: a run whose file is complete is not run again, a run
whose file holds a checkpoint continues from it, every file is written to a
temporary name and renamed, so a killed worker loses at most the run it was
doing (Dask reschedules it) and never a finished result.  A failing run is
retried ``retries`` times, then reported in the table with its error.

Part of a sweep: `SweepSpec.only` keeps chosen values of grid keys (the runs keep
the names and files they have in the whole sweep, so a subset run now and the
whole sweep later share their files), and `gather_sweep` writes ``summary.csv``
from the run files that exist, running nothing (status ``ok``, ``incomplete``,
``failed`` or ``not run`` per run).  The command line's ``ringplug sweep FILE --only
...`` runs the part, then writes the whole sweep's table (``gather_sweep(spec,
ran=...)``), so its ``summary.csv`` and figure always cover every run present;
`other_run_files` counts the files of the directory that are no run of the sweep
(e.g. made with other options: file names hash the whole configuration).

Sweep file (TOML)::

    output_dir = "sweep-theta"     # relative to the sweep file
    retries = 2
    [base]                         # any PatchConfig keys
    orbits = 5
    [grid]                         # key = list of values; all combinations
    theta = [0.5, 1.0, 2.0]
    gravity = ["none", "tree"]
    [cluster]                      # optional: batch jobs (ringplug.cluster)
    kind = "slurm"
    jobs = 6
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import logging
import math
import os
import socket
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from . import checks
from .cluster import ClusterSpec, cluster_spec, start_cluster

__all__ = ["SweepSpec", "cost_text", "failed_runs", "gather_sweep", "load_sweep",
           "matches_value", "no_run_files_text", "other_run_files", "parse_selection",
           "run_one", "run_sweep", "run_sweeps", "summary_figure"]

_MAX_RUNS = 100_000


@dataclass
class SweepSpec:
    """A grid of runs.

    Attributes
    ----------
    base : dict
        Configuration keys shared by every run (`ringplug.PatchConfig`).
    grid : dict[str, list]
        Key → values; the sweep is their Cartesian product.
    output_dir : str
        Directory of the run files and of ``summary.csv``.
    retries : int
        How often a failed run is retried before it is reported as failed (≥ 0).
    cluster : ringplug.cluster.ClusterSpec, optional
        A batch-queue cluster to run on (the sweep file's ``[cluster]`` table).
    """

    base: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    output_dir: str = "sweep"
    retries: int = 2
    cluster: ClusterSpec | None = None

    def __post_init__(self) -> None:
        from .patch import config_from_mapping

        self.retries = checks.integer("retries", self.retries, 0, 100)
        if not isinstance(self.base, dict):
            raise TypeError(f"base must be a table of configuration keys, got "
                            f"{checks.describe(self.base)}")
        if not isinstance(self.grid, dict):
            raise TypeError(f"grid must be a table of key = [values], got "
                            f"{checks.describe(self.grid)}")
        if not isinstance(self.output_dir, (str, os.PathLike)) or not os.fspath(self.output_dir):
            raise TypeError(f"output_dir must be a directory name, got "
                            f"{checks.describe(self.output_dir)}")
        self.output_dir = os.fspath(self.output_dir)
        n = 1
        for k, v in self.grid.items():
            if not isinstance(v, list) or not v:
                raise ValueError(f"grid.{k} must be a non-empty list, got {checks.describe(v)}")
            n *= len(v)
        if n > _MAX_RUNS:
            raise ValueError(f"the grid has {n} combinations; at most {_MAX_RUNS} runs per "
                             "sweep: split it")
        for run in self.runs():  # every combination must be a valid configuration
            try:
                config_from_mapping(run)
            except (TypeError, ValueError) as exc:
                point = ", ".join(f"{k} = {run[k]!r}" for k in self.grid)
                raise type(exc)(f"{exc}" + (f" (grid point {point})" if point else "")) \
                    from None

    def runs(self) -> list[dict[str, Any]]:
        """The configuration of every run (base updated by one grid point)."""
        keys = list(self.grid)
        return [{**self.base, **dict(zip(keys, values, strict=True))}
                for values in itertools.product(*(self.grid[k] for k in keys))]

    def run_name(self, config: dict[str, Any]) -> str:
        """A file-name-safe name: the grid values plus a hash of the whole configuration."""
        parts = [f"{k}={config[k]}" for k in self.grid]
        digest = hashlib.sha1(json.dumps(config, sort_keys=True, default=str).encode()
                              ).hexdigest()[:8]
        safe = "".join(ch if ch.isalnum() or ch in "=.-_" else "_" for ch in "_".join(parts))
        return f"{safe}_{digest}" if safe else digest

    def only(self, selection: Mapping[str, Sequence[Any]]) -> SweepSpec:
        """A copy whose grid keeps only the listed values of the named grid keys.

        Parameters
        ----------
        selection : mapping of str to sequence
            Grid key → the values to keep.  A value matches a grid value by
            `matches_value`: numbers numerically (``"1"`` and ``1`` match ``1.0``),
            strings exactly, lists element by element (``"[0.6, 1, 1]"`` matches
            ``[0.6, 1.0, 1.0]``).  Keys not named keep all their values.

        Returns
        -------
        SweepSpec
            The same base, output directory, retries and cluster; the grid keeps the
            grid's own value objects, so `run_name` and the run files are exactly
            those of this sweep (a subset run, then the whole sweep, reuse the
            files).  Within a named key the values follow the order of
            ``selection`` (listed twice, or matched twice, counts once): the order
            in which `run_sweep` submits the runs, and so which ones a scheduler
            starts first.  The order of the keys is the grid's.

        Raises
        ------
        ValueError
            A key that is not a grid key, no value for a key, or a value that is not
            among the key's values (the message names the key and its values).
        TypeError
            ``selection`` not a mapping, or a key's values not a list.
        """
        if not isinstance(selection, Mapping):
            raise TypeError(f"only: selection must be a mapping of grid key to values, got "
                            f"{checks.describe(selection)}")
        grid = {k: list(v) for k, v in self.grid.items()}
        for key, wanted in selection.items():
            if key not in self.grid:
                keys = ", ".join(self.grid) or "none"
                if key in self.base:
                    raise ValueError(f"only: {key} is a [base] key (the same in every run), "
                                     f"not a grid key (grid keys: {keys})")
                raise ValueError(f"only: {checks.unknown_names([key], self.grid)} is not a "
                                 f"grid key (grid keys: {keys})")
            if isinstance(wanted, (str, bytes)) or not isinstance(wanted, Sequence):
                raise TypeError(f"only: the values of {key} must be a list, got "
                                f"{checks.describe(wanted)}")
            if not wanted:
                raise ValueError(f"only: no value given for grid key {key} (its values: "
                                 f"{_values_text(self.grid[key])})")
            kept: list[int] = []
            for w in wanted:
                hit = [i for i, v in enumerate(self.grid[key]) if matches_value(w, v)]
                if not hit:
                    shown = w if isinstance(w, str) else _value_text(w)  # as typed
                    raise ValueError(f"only: {key} = {shown} is not a value of grid "
                                     f"key {key} (its values: {_values_text(self.grid[key])})")
                kept += [i for i in hit if i not in kept]
            grid[key] = [self.grid[key][i] for i in kept]
        return replace(self, base=dict(self.base), grid=grid)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def matches_value(given: Any, value: Any) -> bool:
    """Whether ``given`` (a value typed by a user, often a string) names ``value``.

    The rules of `SweepSpec.only`: a number matches a number or a string that parses
    as the same number (``"1"``, ``"1.0"`` and ``1`` match ``1.0``; NaN matches
    nothing); a string matches the same string only; a bool matches the same bool or
    ``"true"``/``"false"``; None matches None or ``"none"``/``"null"``; a list matches
    a list of the same length whose elements match, or a string that is such a list
    in JSON (``"[0.6, 1, 1]"``).
    """
    if isinstance(value, bool):
        if isinstance(given, str):
            return given.strip().lower() == str(value).lower()
        return isinstance(given, bool) and given is value
    if _is_number(value):
        if isinstance(given, str):
            try:
                given = float(given)
            except ValueError:
                return False
        return _is_number(given) and float(given) == float(value)
    if isinstance(value, str):
        return isinstance(given, str) and given == value
    if value is None:
        return given is None or (isinstance(given, str)
                                 and given.strip().lower() in ("none", "null"))
    if isinstance(value, (list, tuple)):
        if isinstance(given, str):
            try:
                given = json.loads(given)
            except ValueError:
                return False
        return (isinstance(given, (list, tuple)) and len(given) == len(value)
                and all(matches_value(g, v) for g, v in zip(given, value, strict=True)))
    return given == value


def parse_selection(texts: Sequence[str]) -> dict[str, list[str]]:
    """A `SweepSpec.only` selection from ``KEY=V1,V2`` texts (the command line's ``--only``).

    The values are split at commas outside brackets, so a list value stays whole
    (``scaled_frequencies=[0.6,1,1],[1,1,0.6]``); they stay strings, which
    `matches_value` compares with the grid's values.  A key given twice gets the
    values of both, in order (``["theta=0.5", "theta=2"]`` is ``theta=0.5,2``).

    Raises
    ------
    ValueError
        A text without ``=``, with no key, with no value, or with an empty value
        (``theta=1,,2``, ``theta=1,``: a value left out by mistake is refused, not
        dropped).
    """
    out: dict[str, list[str]] = {}
    for text in texts:
        key, eq, values = str(text).partition("=")
        key = key.strip()
        parts, depth, cur = [], 0, ""
        for ch in values:
            depth += (ch == "[") - (ch == "]")
            if ch == "," and depth == 0:
                parts.append(cur.strip())
                cur = ""
            else:
                cur += ch
        parts.append(cur.strip())
        if not eq or not key or not any(parts):
            raise ValueError(f"a selection is KEY=V1,V2 (a grid key and its values, e.g. "
                             f"theta=0.5,2.0), got {text!r}")
        if not all(parts):
            raise ValueError(f"{text!r} has an empty value (two commas in a row, or one at "
                             f"an end): a selection is KEY=V1,V2 without empty values")
        out.setdefault(key, []).extend(parts)
    return out


def _value_text(v: Any) -> str:
    return json.dumps(v) if isinstance(v, (list, tuple, str)) or v is None else str(v)


def _values_text(values: Sequence[Any]) -> str:
    return ", ".join(_value_text(v) for v in values)


def load_sweep(path: str | os.PathLike) -> SweepSpec:
    """Read a sweep TOML file; ``output_dir`` is taken relative to the file.

    Raises
    ------
    FileNotFoundError, IsADirectoryError, PermissionError
        ``path`` missing, a directory or unreadable.
    ValueError, TypeError
        Not TOML, unknown keys, a key in both [base] and [grid], both keys of a pair of
        alternatives (t_end and orbits, N and tau0), or a grid point that is not a valid
        configuration.
    """
    data = checks.load_toml(path, "sweep file")
    allowed = {"base", "grid", "output_dir", "retries", "cluster"}
    unknown = set(data) - allowed
    if unknown:
        raise ValueError(f"unknown sweep keys: {checks.unknown_names(unknown, allowed)} "
                         "(allowed: base, grid, output_dir, retries, cluster)")
    cluster = data.get("cluster")
    if cluster is not None and not isinstance(cluster, dict):
        raise TypeError(f"cluster must be a table, got {checks.describe(cluster)}")
    out = data.get("output_dir", os.path.splitext(os.path.basename(path))[0])
    if not isinstance(out, str) or not out:
        raise TypeError(f"output_dir must be a directory name, got {checks.describe(out)}")
    out = os.path.join(os.path.dirname(os.path.abspath(path)), out)
    base, grid = data.get("base", {}), data.get("grid", {})
    spec = SweepSpec(base=base, grid=grid, output_dir=out, retries=data.get("retries", 2),
                     cluster=cluster_spec(cluster) if cluster is not None else None)
    # in a file a key in both, or both keys of a pair, would silently lose one value
    from .config import given_keys, refuse_alternatives

    both = sorted(given_keys(base) & set(grid))
    if both:
        raise ValueError(f"{', '.join(both)} in both [base] and [grid]: give each key "
                         "in one of them")
    refuse_alternatives(given_keys(base) | set(grid), "the sweep file")
    return spec


def run_one(config: dict[str, Any], path: str) -> dict[str, Any]:
    """Run (or finish, or just read) one configuration into ``path``; return its summary.

    Executed on a Dask worker.  A complete file is read, not rerun; a file with a
    checkpoint is resumed.
    """
    from . import io
    from .patch import Patch, config_from_mapping

    if os.path.exists(path):
        rec = io.read_run(path)
        if rec.attrs.get("complete"):
            return {**rec.summary, **_cost(rec.attrs)}
        patch = Patch.resume(path, config=config_from_mapping(config))
    else:
        patch = Patch(config_from_mapping(config), progress=False)
    try:
        from distributed import get_worker

        w = get_worker()
        # host and worker name: stable across restarts, where the address's port is not
        patch.history.attrs["worker"] = f"{socket.gethostname()}/{w.name}"
    except ValueError:  # called outside a worker
        pass
    summary = patch.run(path, progress=False, overwrite=True)
    return {**summary, **_cost(patch.history.attrs)}


def _cost(attrs: dict[str, Any]) -> dict[str, Any]:
    """The table's cost columns from a run file's attributes: CPU and wall seconds over
    all its segments (NaN for files written before ringplug recorded them) and the
    worker of its last segment ("" if not run by a sweep)."""
    return {"cpu_seconds": float(attrs.get("cpu_seconds", math.nan)),
            "wall_seconds": float(attrs.get("wall_seconds", math.nan)),
            "worker": str(attrs.get("worker", ""))}


# The summary's columns in the order a fresh run's summary has them
# (`ringplug.diagnostics.summarize`, then `ringplug.runner.patch_summary`'s contact
# keys), then the cost; a finished run read back from its file has them alphabetical
# (HDF5's order), so the table orders every row's columns this way.
_STEADY_COLUMNS = ("t_steady", "steady", "steady_reason", "steady_tested",
                   "steady_window_outputs")
_CONTACT_COLUMNS = ("contact_scheme", "eps_effective", "eps_effective_spread",
                    "t_contact_effective")
_COST_COLUMNS = ("cpu_seconds", "wall_seconds", "worker")


def _column_rank(key: str, lead: list[str], seen: list[str]) -> tuple[int, int, int]:
    from .diagnostics import DEFINITIONS
    from .recorder import QUANTITIES

    series = list(QUANTITIES)
    if key in lead:
        return (0, lead.index(key), 0)
    if key in _STEADY_COLUMNS:
        return (1, _STEADY_COLUMNS.index(key), 0)
    base, _, suffix = key.rpartition("_")
    if suffix in ("mean", "err") and base in series:
        return (2, series.index(base), suffix == "err")
    if suffix == "definition" and base in DEFINITIONS:
        return (3, list(DEFINITIONS).index(base), 0)
    if key in _CONTACT_COLUMNS:
        return (4, _CONTACT_COLUMNS.index(key), 0)
    if key in _COST_COLUMNS:
        return (6, _COST_COLUMNS.index(key), 0)
    return (5, seen.index(key), 0)


def _write_table(path: str, rows: list[dict[str, Any]], lead: list[str]) -> None:
    """``rows`` as CSV: the ``lead`` columns (grid keys, file, status, error) first,
    then the summary's in a fresh run's order (`_column_rank`)."""
    seen: list[str] = []
    for row in rows:
        seen += [k for k in row if k not in seen]
    keys = sorted(seen, key=lambda k: _column_rank(k, lead, seen))
    tmp = f"{path}.{os.getpid()}.tmp"  # two sweeps gathering at once do not share it
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, restval="")
        w.writeheader()
        for row in rows:
            w.writerow({k: (json.dumps(v) if isinstance(v, (list, dict)) else v)
                        for k, v in row.items()})
    os.replace(tmp, path)


def run_sweep(spec: SweepSpec, *, scheduler: str | None = None, n_workers: int | None = None,
              progress: bool = True) -> str:
    """Run every configuration of ``spec`` on Dask and gather ``summary.csv``.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    scheduler : str, optional
        Address of an existing Dask scheduler; without it the batch-queue cluster of
        ``spec.cluster`` is started, or else a `LocalCluster` with one
        single-threaded worker process per core (or ``n_workers``).
    n_workers : int, optional
        Workers of the local cluster (default: the number of cores).
    progress : bool
        Show a progress bar: runs done, running (on a worker now), failed, and the
        time left at the rate runs have finished so far.

    Returns
    -------
    str
        Path of the gathered table (CSV: the grid keys, ``status``, ``error``,
        ``file``, and every summary mean/error).  It has a row for each run of
        ``spec`` only: for a part of a sweep (`SweepSpec.only`) that is the part's
        rows.  The command line (``ringplug sweep FILE --only ...``) then rewrites it
        for the whole sweep with ``gather_sweep(whole, ran=table)``.
    """
    return run_sweeps([spec], scheduler=scheduler, n_workers=n_workers, progress=progress)[0]


def run_sweeps(specs: Sequence[SweepSpec], *, scheduler: str | None = None,
               n_workers: int | None = None, progress: bool = True) -> list[str]:
    """Run several sweeps at once on one Dask cluster; one ``summary.csv`` each.

    Every run of every sweep is submitted before any is waited for, so a worker
    whose run ends takes the next run of any sweep (sweeps that cannot share one
    grid, e.g. bodies with their own step, still fill the cluster).  The cluster
    is that of `run_sweep`: ``scheduler``, else the first sweep's ``cluster``
    table, else a `LocalCluster`.

    Parameters
    ----------
    specs : sequence of SweepSpec
        The sweeps, each with its own ``output_dir``.
    scheduler, n_workers, progress
        As for `run_sweep`; the progress bar counts the runs of all sweeps.

    Returns
    -------
    list of str
        The path of each sweep's table, in the order of ``specs``.
    """
    import asyncio

    from dask.distributed import Client, LocalCluster, wait

    from . import runner

    specs = list(specs)
    if not specs:
        raise ValueError("run_sweeps needs at least one sweep")
    dirs = [os.path.abspath(s.output_dir) for s in specs]
    if len(set(dirs)) != len(dirs):
        raise ValueError("the sweeps' output_dir must differ (each gets its own summary.csv)")
    for spec in specs:
        checks.creatable_dir(spec.output_dir, what="sweep output_dir")
    if n_workers is not None:
        n_workers = checks.integer("n_workers", n_workers, 1, 4096)
    cluster = None
    if scheduler is None and specs[0].cluster is not None:
        cluster = start_cluster(specs[0].cluster)
        client = Client(cluster)
    elif scheduler is None:
        # silence_logs: a failed run is reported once, in one line and in the table,
        # not again as a worker's logged traceback
        cluster = LocalCluster(n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    rows: list[dict[int, dict[str, Any]]] = [{} for _ in specs]
    try:
        # made once a scheduler answers: a sweep that cannot start leaves nothing behind
        for spec in specs:
            checks.output_dir(spec.output_dir, what="sweep output_dir", create=True)
        futures = {}
        keys: set[str] = set()
        for j, spec in enumerate(specs):
            for i, config in enumerate(spec.runs()):
                name = spec.run_name(config)
                path = os.path.join(spec.output_dir, name + ".h5")
                # a Dask key names one task: the same run name in two sweeps is two runs
                key = f"ringplug-{name}"
                key = key if key not in keys else f"ringplug-{j}-{name}"
                keys.add(key)
                fut = client.submit(run_one, config, path, key=key, retries=spec.retries,
                                    pure=False)
                futures[fut] = (j, i, config, path)
        progress_bar = runner.progress_bar(
            total=len(futures), disable=not progress, unit="run",
            bar_format="{l_bar}{bar}| {n}/{total} runs [{elapsed}{postfix}]")
        tracker = _Progress(len(futures))
        tty = runner.stderr_is_tty()
        pending = set(futures)
        shown = time.monotonic()
        try:
            while pending:
                try:
                    done, pending = wait(pending, timeout=2.0, return_when="FIRST_COMPLETED")
                except (TimeoutError, asyncio.TimeoutError):  # none finished: refresh
                    done = set()
                for fut in done:
                    j, i, config, path = futures[fut]
                    rows[j][i] = _row(specs[j], fut, config, path)
                    tracker.finished(rows[j][i]["status"] == "ok")
                tracker.running = _running(client, {f.key for f in pending})
                # The count and the text together, then one line: every 2 s on a
                # terminal; in a log when a run ends or a minute has passed.
                progress_bar.n += len(done)
                progress_bar.set_postfix_str(tracker.text(), refresh=False)
                now = time.monotonic()
                if tty or done or now - shown >= runner.LOG_PROGRESS_INTERVAL:
                    progress_bar.refresh()
                    shown = now
        finally:
            progress_bar.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    tables = []
    for spec, got in zip(specs, rows, strict=True):
        table = os.path.join(spec.output_dir, "summary.csv")
        _write_table(table, [got[i] for i in sorted(got)], [*spec.grid, "file", "status", "error"])
        failed = sum(r["status"] != "ok" for r in got.values())
        if failed:
            print(f"ringplug sweep: {failed} of {len(got)} runs failed (see {table})",
                  file=sys.stderr)
        tables.append(table)
    return tables


class _Progress:
    """Runs done, running and failed, and the time left at the rate runs finish."""

    def __init__(self, total: int) -> None:
        self.total, self.done, self.failed, self.running = total, 0, 0, 0
        self.start = time.monotonic()

    def finished(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1

    def text(self) -> str:
        elapsed = time.monotonic() - self.start
        left = self.total - self.done
        eta = "?" if self.done == 0 else _duration(elapsed / self.done * left)
        return (f"done {self.done - self.failed}, running {self.running}, failed "
                f"{self.failed}, left {left}, ~{eta} to go")


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _running(client: Any, keys: set[str]) -> int:
    """How many of ``keys`` the workers are executing now (the scheduler's view).

    The scheduler's ``processing`` lists the tasks assigned to a worker, queued ones
    included; a worker executes at most its thread count of them at once.
    """
    try:
        busy = client.processing()
        threads = client.nthreads()
    except Exception:  # the scheduler went away: the next wait says so
        return 0
    return sum(min(threads.get(w, 1), sum(1 for k in ks if k in keys))
               for w, ks in busy.items())


def cost_text(table: str | os.PathLike) -> str:
    """One line from a sweep's ``summary.csv``: the CPU hours of its finished (``ok``)
    runs (each run's whole cost, over all its segments), how the runs computed by
    this sweep were spread over the workers, and how many rows were not counted
    (``incomplete``, ``failed``, ``not run``)."""
    with open(table, newline="") as fh:
        every = list(csv.DictReader(fh))
    rows = [r for r in every if r.get("status") == "ok"]

    def num(v: Any) -> float:
        try:
            return float(v)
        except (TypeError, ValueError):
            return math.nan

    cpu = [num(r.get("cpu_seconds")) for r in rows]
    known = [c for c in cpu if math.isfinite(c)]
    by: dict[str, list[float]] = {}
    for r in rows:
        if r.get("worker"):
            by.setdefault(str(r["worker"]), []).append(num(r.get("cpu_seconds")))
    def runs(n: int) -> str:
        return f"{n} run" + ("" if n == 1 else "s")

    text = (f"ringplug sweep: {runs(len(cpu))}, {sum(known) / 3600:.3g} CPU-h in all"
            + (f" ({len(cpu) - len(known)} files without a recorded cost)"
               if len(known) < len(cpu) else ""))
    if by:
        text += "; by the worker that finished each: " + ", ".join(
            f"{w}: {runs(len(c))}, {sum(c) / 3600:.3g} CPU-h" for w, c in sorted(by.items()))
    others = [(s, sum(r.get("status") == s for r in every)) for s in STATUSES[1:]]
    if any(n for _, n in others):
        text += (f"; of the table's {runs(len(every))}, " + ", ".join(
            f"{n} {s}" for s, n in others if n) + " (not counted)")
    return text


def _row(spec: SweepSpec, fut: Any, config: dict[str, Any], path: str) -> dict[str, Any]:
    row = _row_head(spec, config, path)
    try:
        summary = fut.result()
        row.update(status="ok", error="")
        row.update(_table_values(summary))
    except Exception as exc:  # reported in the table, the sweep goes on
        text = " ".join(str(exc).split())
        row.update(status="failed", error=f"{type(exc).__name__}: {text}")
        print(f"ringplug sweep: run {row['file']} failed: {row['error']}", file=sys.stderr)
    return row


def _row_head(spec: SweepSpec, config: dict[str, Any], path: str) -> dict[str, Any]:
    """A table row's grid values and file name."""
    row: dict[str, Any] = {k: config.get(k) for k in spec.grid}
    row["file"] = os.path.basename(path)
    return row


def _table_values(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The scalar entries of a run's summary (and cost), as the table holds them."""
    return {k: v for k, v in summary.items()
            if isinstance(v, (int, float, str, bool)) or v is None}


#: The statuses of a sweep's table: `run_sweep` writes ok and failed; `gather_sweep`
#: also incomplete (a checkpoint short of t_end) and not run (no file).
STATUSES = ("ok", "incomplete", "failed", "not run")


def gather_sweep(spec: SweepSpec, ran: str | os.PathLike | None = None) -> str:
    """Write ``summary.csv`` from the run files in ``spec.output_dir``, running nothing.

    No cluster is started and no run is started or continued: each run of ``spec``
    is looked up by its file name (`SweepSpec.run_name`) and reported as

    * ``ok``: the file is complete; its summary and cost, as `run_sweep` gives them;
    * ``incomplete``: the file holds a checkpoint short of the run's end (a run
      stopped, killed, or still going); ``error`` says how far it got, and the
      columns ``t_checkpoint`` (s, the simulated time of its checkpoint) and
      ``done_fraction`` (``t_checkpoint`` / ``t_end``) give it as numbers; its cost
      columns are those of the segments run so far;
    * ``failed``: the file cannot be read (damaged, foreign, unreadable, without a
      checkpoint; ``error`` says why), or its run stopped with an error (``error``
      is the one the file records; resuming it meets the same error, as a run is
      deterministic), with ``t_checkpoint``/``done_fraction`` when it has a
      checkpoint;
    * ``not run``: there is no file.  A run that failed before it wrote its first
      checkpoint (e.g. refused at its start) left no file, so it is reported so too.

    The columns are those of `run_sweep`'s table (same order and format, `cost_text`,
    `summary_figure` and `failed_runs` read it alike) plus ``t_checkpoint`` and
    ``done_fraction``, blank for ``ok`` and ``not run`` rows.

    Parameters
    ----------
    spec : SweepSpec
        The sweep (or a part of it, `SweepSpec.only`); ``output_dir`` is created if it
        does not exist.
    ran : str or path-like, optional
        A table that `run_sweep` has just written for a part of ``spec`` (typically
        ``spec.only(...)``, into the same ``summary.csv``: it is read before it is
        replaced).  Its rows stand for their runs as the runs reported them (``ok``,
        or ``failed`` with the run's error, also for a run that failed before it
        wrote a file); the other runs are gathered from their files.  This is what
        ``ringplug sweep FILE --only ...`` does after running the part.

    Returns
    -------
    str
        Path of the table.

    See Also
    --------
    other_run_files : the files of ``output_dir`` that are no run of ``spec``.
    """
    known: dict[str, dict[str, Any]] = {}
    if ran is not None:
        with open(ran, newline="") as fh:
            known = {r["file"]: r for r in csv.DictReader(fh) if r.get("file")}
    checks.output_dir(spec.output_dir, what="sweep output_dir", create=True)
    rows = []
    for config in spec.runs():
        path = os.path.join(spec.output_dir, spec.run_name(config) + ".h5")
        row = _row_head(spec, config, path)
        if row["file"] in known:
            # the CSV's text, blank cells dropped: a run's own row has no gather columns
            row.update({k: v for k, v in known[row["file"]].items()
                        if k not in row and v != ""})
        elif not os.path.lexists(path):
            row.update(status="not run", error="")
        else:
            row.update(_gathered(config, path))
        rows.append(row)
    table = os.path.join(spec.output_dir, "summary.csv")
    _write_table(table, rows, [*spec.grid, "file", "status", "error"])
    return table


def other_run_files(spec: SweepSpec) -> list[str]:
    """The ``.h5`` files in ``spec.output_dir`` that are no run of ``spec``.

    A run's file name is its grid values and a hash of its whole configuration
    (`SweepSpec.run_name`), so the runs of the same grid made with another base
    (another ``t_end``, size or seed: in the reproduction scripts other options such
    as ``--t-end`` or ``--full``) are files of the directory that `gather_sweep`
    does not read.  This lists them, so that a table of ``not run`` rows can say why.

    Returns
    -------
    list of str
        Their names (not paths), sorted; empty when the directory does not exist.
    """
    if not os.path.isdir(spec.output_dir):
        return []
    mine = {spec.run_name(c) + ".h5" for c in spec.runs()}
    return sorted(f for f in os.listdir(spec.output_dir)
                  if f.endswith(".h5") and f not in mine)


def no_run_files_text(spec: SweepSpec, table: str | os.PathLike, why: str) -> str | None:
    """What to tell a user whose gathered table (`gather_sweep`) has no run file.

    Parameters
    ----------
    spec : SweepSpec
        The sweep gathered.
    table : str or path-like
        Its ``summary.csv``.
    why : str
        The likely cause of files of other configurations, as the caller knows it
        (for the reproduction scripts: other options, e.g. ``--t-end``, ``--full``).

    Returns
    -------
    str or None
        None when some run of the table has a file; else "no run files of this
        sweep in DIR", and, when `other_run_files` finds any, "; DIR holds K run
        files of other configurations (WHY)".
    """
    with open(table, newline="") as fh:
        if any(r.get("status") != "not run" for r in csv.DictReader(fh)):
            return None
    out = spec.output_dir
    text = f"no run files of this sweep in {out}"
    others = len(other_run_files(spec))
    if others:
        text += (f"; {out} holds {others} run file" + ("s of other configurations"
                 if others > 1 else " of another configuration") + f" ({why})")
    return text


def _gathered(config: dict[str, Any], path: str) -> dict[str, Any]:
    """Status, error and values of one existing run file (`gather_sweep`)."""
    from . import io

    try:
        rec = io.read_run(path)
    except Exception as exc:  # a damaged or foreign file is a row, not the end of the table
        text = " ".join(str(getattr(exc, "strerror", None) or exc).split())
        return {"status": "failed", "error": f"{type(exc).__name__}: {text}"}
    if rec.attrs.get("complete"):
        return {"status": "ok", "error": "", **_table_values({**rec.summary,
                                                              **_cost(rec.attrs)})}
    blob = rec.checkpoint.get("simulation")
    if blob is None or getattr(blob, "size", 0) == 0:
        return {"status": "failed", "error": "RunFileError: not complete and without a "
                "checkpoint (/checkpoint/simulation missing or empty)", **_cost(rec.attrs)}
    t_ckpt = _checkpoint_time(rec)
    t_end = _run_end(config, rec)
    fraction = t_ckpt / t_end if t_end > 0 else math.nan
    progress = {"t_checkpoint": t_ckpt, "done_fraction": fraction, **_cost(rec.attrs)}
    if rec.attrs.get("error"):
        text = " ".join(str(rec.attrs["error"]).split())
        return {"status": "failed", "error": f"stopped with an error at {text}", **progress}
    return {"status": "incomplete",
            "error": (f"checkpoint at t = {t_ckpt:.6g} s of t_end = {t_end:.6g} s "
                      f"({100 * fraction:.3g}%)"), **progress}


def _checkpoint_time(rec: Any) -> float:
    """Simulated time of a run file's checkpoint (s).

    Checkpoints fall on outputs, so the last measurement before the checkpoint
    (``/checkpoint/measure_t``) is at its time; files written before that was stored
    end their time series at it.  (A run stopped by an error saves the series past
    its checkpoint: the checkpoint's own time is what a resume starts from.)
    """
    t = rec.checkpoint.get("measure_t")
    if t is not None and getattr(t, "size", 0) and math.isfinite(float(t[0])):
        return float(t[0])
    series = rec.timeseries.get("t")
    return float(series[-1]) if series is not None and len(series) else 0.0


def _run_end(config: dict[str, Any], rec: Any) -> float:
    """The run's end t_end (s): its configuration's, or its orbits times its period."""
    from .patch import config_from_mapping

    c = config_from_mapping(config)
    if c.t_end is not None:
        return float(c.t_end)
    return float(c.orbits) * float(rec.body.get("period", math.nan))


def summary_figure(table: str | os.PathLike, spec: SweepSpec,
                   path: str | os.PathLike | None = None) -> str | None:
    """A `ringplug compare`-style figure of a finished sweep, next to its table.

    The quantities (T_g, t_v, omega_c, and Q with self-gravity) against the first grid
    key whose values are numbers, one series per value of the other keys, error bars
    from each run's averaging window; without a numeric grid key, the runs' time
    series overlaid.  Written to ``path`` (default: ``summary.png`` beside the table).

    Returns
    -------
    str or None
        The figure's path; None when no run finished.
    """
    from . import io
    from .plots import compare_figure, save_figure, scan_figure

    with open(table, newline="") as fh:
        ok = [r for r in csv.DictReader(fh) if r.get("status") == "ok"]
    if not ok:
        return None
    out_dir = os.path.dirname(os.fspath(table))
    files = [os.path.join(out_dir, r["file"]) for r in ok]
    recs = [io.read_run(f) for f in files]
    numeric = [k for k in spec.grid
               if all(isinstance(v, (int, float)) and not isinstance(v, bool)
                      for v in spec.grid[k])]
    path = os.fspath(path) if path is not None else os.path.join(out_dir, "summary.png")
    if numeric and len(recs) > 1:
        gravity = any(r.config.get("gravity", "none") != "none" for r in recs)
        others = [k for k in spec.grid if k != numeric[0]]
        fig = scan_figure(recs, numeric[0], ["T_g", "t_v", "omega_c"] + (["Q"] if gravity
                                                                       else []),
                          group_by=others[0] if len(others) == 1 else None)
    else:
        fig = compare_figure(recs, files)
    return save_figure(fig, path, dpi=110)


def failed_runs(table: str | os.PathLike) -> list[str]:
    """The files of the runs a sweep's ``summary.csv`` reports as ``failed``.

    Runs that are ``incomplete`` or ``not run`` (`gather_sweep`) are not failures.
    """
    with open(table, newline="") as fh:
        return [r.get("file", "") for r in csv.DictReader(fh) if r.get("status") == "failed"]

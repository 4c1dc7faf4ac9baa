"""The run loop of a `ringplug.Patch`: outputs, snapshots, checkpoints, errors, signals.

`run_patch` advances a set-up patch to its end in whole output intervals, records an
output after each (`Patch.measure`), a snapshot and a checkpoint on their cadences,
and stops cleanly on SIGINT/SIGTERM (after a checkpoint) or on an error of the C code
(after saving what the error leaves).  `save_patch` writes the checkpoint.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import tempfile
import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np
import rebound

from . import effects, io
from ._lib import reboundx
from .diagnostics import summarize

if TYPE_CHECKING:
    from .patch import Patch

__all__ = ["Interrupted", "RunStopped", "run_patch", "save_patch"]


class Interrupted(KeyboardInterrupt):
    """A run stopped by SIGINT or SIGTERM after writing its checkpoint.

    Attributes
    ----------
    signum : int
        The signal (``signal.SIGINT`` or ``signal.SIGTERM``).
    output : str or None
        The run file holding the checkpoint.
    """

    def __init__(self, signum: int, output: str | os.PathLike | None,
                 t: float | None = None) -> None:
        try:
            name = signal.Signals(signum).name
        except ValueError:
            name = f"signal {signum}"
        at = f" at t = {t:.9g} s" if t is not None else ""
        if output is None:
            why = f"stopped by {name}{at}; nothing was saved (no output file)"
        else:
            f = os.fspath(output)
            why = (f"stopped by {name} after writing a checkpoint{at} to {f!r}: "
                   f"continue with ringplug.Patch.resume({f!r}).run({f!r})")
        super().__init__(why)
        self.signum = signum
        self.output = output
        self._t = t

    def __reduce__(self) -> tuple[Any, ...]:
        # picklable (a Dask worker sends a run's exception to the client)
        return (type(self), (self.signum, self.output, self._t))


class _StopSignals:
    """While active (main thread only), SIGINT and SIGTERM set ``signum`` instead of
    raising at an arbitrary point, so the run stops where its state is consistent.  A
    second signal of the same kind falls back to the previous handler."""

    def __init__(self) -> None:
        self.signum = 0
        self._old: dict[int, Any] = {}

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signum:
            old = self._old.get(signum)
            signal.signal(signum, old if old is not None else signal.SIG_DFL)
            signal.raise_signal(signum)
            return
        self.signum = signum

    def __enter__(self) -> _StopSignals:
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, old in self._old.items():
            signal.signal(s, old if old is not None else signal.SIG_DFL)
        self._old.clear()


#: Seconds between progress-bar refreshes when stderr is not a terminal (a batch log).
LOG_PROGRESS_INTERVAL = 60.0


def progress_bar(**kwargs: Any) -> Any:
    """A tqdm bar that refreshes as usual on a terminal but only every
    `LOG_PROGRESS_INTERVAL` seconds when stderr goes to a file or pipe, so that a
    batch job's log gets a line a minute instead of ten a second."""
    from tqdm.auto import tqdm

    if not stderr_is_tty():
        kwargs.setdefault("mininterval", LOG_PROGRESS_INTERVAL)
    return tqdm(**kwargs)


def stderr_is_tty() -> bool:
    """Whether stderr is a terminal (progress bars then refresh freely)."""
    try:
        return os.isatty(sys.stderr.fileno())
    except (AttributeError, OSError, ValueError):  # a captured or replaced stderr
        return False


def cadences(patch: Patch) -> tuple[int, int, int]:
    """Steps between outputs, snapshots and checkpoints; snapshots and checkpoints fall
    on output times."""
    c = patch.config
    n_out = patch._steps(c.output_every, 0.25)
    n_snap = n_out * max(1, round(patch._steps(c.snapshot_every, 5.0) / n_out))
    n_ckpt = n_out * max(1, round(patch._steps(c.checkpoint_every, 5.0) / n_out))
    return n_out, n_snap, n_ckpt


def run_patch(patch: Patch, output: str | None, progress: bool) -> dict[str, Any]:
    """The loop of `Patch.run` (``output`` already checked and locked)."""
    sim = patch.sim
    n_out, n_snap, n_ckpt = cadences(patch)
    n_total = patch._n_total()
    if n_total < sim.steps_done:
        raise ValueError(f"the run ends at t_end = {patch.t_end:.9g} s, before its "
                         f"checkpoint at t = {sim.t:.9g} s: resume may only extend a run")
    rec = patch.history
    rec.attrs.pop("error", None)  # of an earlier, resumed attempt
    cost = _Cost(rec.attrs)
    # The handlers go in before the first file exists: a signal from whoever waits for
    # the file (a batch system, a test) then stops the run at a checkpoint, never by
    # the default action halfway through setting up.
    stop = _StopSignals()
    with stop:
        if not rec.n_outputs:
            rec.record(patch.measure())
            patch._take_snapshot()
            if output is not None:
                # A resumable file from the first step on: an error or a kill before the
                # first checkpoint still leaves a state to resume from.
                cost.book(rec.attrs)
                save_patch(patch, output)
        _run_loop(patch, output, progress, stop, cost, n_total, (n_out, n_snap, n_ckpt))
    summary = patch_summary(patch)
    cost.book(rec.attrs)
    if output is not None:
        save_patch(patch, output, complete=True)
    return summary


def _run_loop(patch: Patch, output: str | None, progress: bool, stop: _StopSignals,
              cost: _Cost, n_total: int, every: tuple[int, int, int]) -> None:
    """The steps of `run_patch` from the first output on, under its signal handlers."""
    sim, rec = patch.sim, patch.history
    n_out, n_snap, n_ckpt = every
    orbits = patch.config.dt / patch.period  # per step
    # A resumed run's bar starts where its checkpoint left off (``initial``), so that its
    # first line in a log and its rate and time left count only this segment's orbits.
    bar = progress_bar(total=n_total * orbits, initial=sim.steps_done * orbits,
                       unit="orbit", disable=not progress, dynamic_ncols=True,
                       bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} orbits "
                                  "[{elapsed}<{remaining}, {rate_fmt}{postfix}]")
    try:
        while sim.steps_done < n_total:
            n = min(n_out - sim.steps_done % n_out, n_total - sim.steps_done)
            try:
                patch.steps(n)
            except Exception as e:  # an error reported by the C code (RuntimeError)
                raise stopped_by_error(patch, output, e) from e
            if sim._status > 0:  # an error REBOUND's Python layer did not raise
                raise stopped_by_error(
                    patch, output, RuntimeError(f"REBOUND stopped with status {sim._status}"))
            m = patch.measure()
            rec.record(m)
            if sim.steps_done % n_snap == 0:
                patch._take_snapshot()
            # the float sum of the increments may pass the total by an ulp
            bar.update(min(n * orbits, bar.total - bar.n))
            bar.set_postfix(T_g=f"{m['T_g']:.3g}", impacts=int(patch.contacts.impacts),
                            refresh=False)  # the bar refreshes at its own interval
            if output is not None and (sim.steps_done % n_ckpt == 0 or stop.signum):
                cost.book(rec.attrs)
                save_patch(patch, output)
            if stop.signum:
                raise Interrupted(stop.signum, output, sim.t)
    finally:
        bar.close()


class _Cost:
    """What a run has cost so far, summed over its resumed segments: the root attributes
    ``cpu_seconds`` (CPU time of the process, every thread, s) and ``wall_seconds`` (s),
    booked at every save.  Time spent after the last checkpoint of an interrupted
    segment is lost with that segment's steps."""

    def __init__(self, attrs: dict[str, Any]) -> None:
        self.cpu0, self.wall0 = time.process_time(), time.monotonic()
        self.cpu_before = float(attrs.get("cpu_seconds", 0.0) or 0.0)
        self.wall_before = float(attrs.get("wall_seconds", 0.0) or 0.0)

    def book(self, attrs: dict[str, Any]) -> None:
        attrs["cpu_seconds"] = self.cpu_before + time.process_time() - self.cpu0
        attrs["wall_seconds"] = self.wall_before + time.monotonic() - self.wall0


def patch_summary(patch: Patch) -> dict[str, Any]:
    """The run's steady-state summary (`ringplug.diagnostics.summarize`) and what the
    step does to isolated impacts (measured by `ringplug.add_contacts`)."""
    summary = summarize(patch.history.timeseries)
    eff = patch.contacts.effective
    summary["contact_scheme"] = patch.contacts.scheme
    summary["eps_effective"] = eff.eps_mean if eff else math.nan
    summary["eps_effective_spread"] = eff.eps_spread if eff else math.nan
    summary["t_contact_effective"] = eff.duration_mean if eff else math.nan
    patch.history.summary = summary
    return summary


class RunStopped(RuntimeError):
    """A run stopped by an error (`stopped_by_error`).  ``str()`` says how to continue
    in Python; ``cli_message`` is the same text with the command line's way."""

    def __init__(self, message: str, cli_message: str) -> None:
        super().__init__(message)
        self.cli_message = cli_message

    def __reduce__(self) -> tuple[Any, ...]:
        # picklable (a Dask worker sends a run's exception to the client)
        return (type(self), (str(self), self.cli_message))


def stopped_by_error(patch: Patch, output: str | os.PathLike | None,
                     err: Exception) -> RunStopped:
    """Save what an error leaves and say where it is.

    The C code stops the integration at a non-finite or runaway particle, an overlap
    larger than a radius, an unusable box, ... (`ringplug.attach`, `add_contacts`).
    The run file keeps its last checkpoint (resumable with `Patch.resume`) and gets
    the time series measured so far and the error (root attribute ``error``); the
    simulation as the error left it goes to ``<output>.failed.bin`` (load it with
    ``rebound.Simulation(path)`` after importing ringplug) for a post-mortem.
    """
    sim = patch.sim
    where = f"t = {sim.t:.9g} s (step {sim.steps_done})"
    if output is None:
        text = (f"the run stopped with an error at {where}: {err} "
                "(no output file: nothing was saved)")
        return RunStopped(text, text)
    failed = os.fspath(output) + ".failed.bin"
    notes = []
    try:
        sim.save_to_file(failed)
        notes.append(f"the state at the error is in {failed!r}")
    except Exception as e2:  # the state may be beyond saving
        notes.append(f"the state at the error could not be saved ({e2})")
    rec = patch.history
    rec.attrs["error"] = f"{where}: {err}"
    how = {"python": "", "cli": ""}
    if rec.checkpoint:
        # time series so far, with the checkpoint of the last save (resume truncates
        # the series to its time)
        io.save_run(output, rec)
        from .report import resume_command

        out = os.fspath(output)
        last = (f"; the last checkpoint (t = {patch._checkpoint_t:.9g} s) in {out!r} resumes "
                "the run (")
        # A resume keeps the configuration, and a run its bits: the error comes again.
        again = "; with the same configuration it meets the same error)"
        how = {"python": f"{last}ringplug.Patch.resume({out!r}).run({out!r}){again}",
               "cli": f"{last}{resume_command(out)}{again}"}
    head = (f"the run stopped with an error at {where}: {str(err).rstrip('.')}; "
            + "; ".join(notes))
    return RunStopped(head + how["python"], head + how["cli"])


def provenance(patch: Patch) -> dict[str, Any]:
    """Versions, seed and configuration of the run (root attributes of its file)."""
    from . import __version__

    return {"ringplug_version": __version__, "rebound_version": rebound.__version__,
            "reboundx_version": reboundx.__version__, "seed": patch.config.seed,
            "config_toml": patch.config.to_toml()}


def save_patch(patch: Patch, path: str | os.PathLike, complete: bool = False) -> None:
    """`Patch.save`: write the run file with the checkpoint of the current state."""
    rec = patch.history
    rec.attrs.update(provenance(patch))
    rec.attrs["complete"] = bool(complete)
    rec.attrs[effects.ATTRIBUTE] = effects.encode(effects.user_effects(patch.sim))
    rec.config = patch.config.to_dict()
    f = patch.frequencies
    rec.body = {"Omega": f.Omega, "kappa": f.kappa, "nu2": f.nu2, "Psi": f.Psi,
                "period": f.period}
    with tempfile.TemporaryDirectory() as d:
        p = os.path.join(d, "sim.bin")
        patch.sim.save_to_file(p)
        with open(p, "rb") as fh:
            rec.checkpoint["simulation"] = np.frombuffer(fh.read(), dtype=np.uint8)
    rec.checkpoint.update({f"contacts_{k}": v for k, v in patch.contacts.get_state().items()})
    rec.checkpoint.update({f"streaming_{k}": v for k, v in patch.streaming.get_state().items()})
    rec.checkpoint.update(patch._measure_state())
    rec.checkpoint["ids"] = np.asarray(patch.ids, dtype=np.int64)
    try:
        io.save_run(path, rec)
    except (OSError, RuntimeError) as exc:  # h5py raises either for a failed write
        if isinstance(exc, io.RunFileBusy):
            raise
        before = (f"the previous checkpoint (t = {patch._checkpoint_t:.9g} s) in "
                  f"{os.fspath(path)!r} is intact and resumes the run"
                  if math.isfinite(patch._checkpoint_t) else "nothing was written")
        reason = getattr(exc, "strerror", None) or " ".join(str(exc).split())
        raise OSError(getattr(exc, "errno", None),
                      f"cannot write the checkpoint at t = {patch.sim.t:.9g} s to "
                      f"{os.fspath(path)!r}: {reason}; {before}") from exc
    patch._checkpoint_t = patch.sim.t

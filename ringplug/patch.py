"""A ring patch: the simulation and its handles, set up from a `PatchConfig`.

`Patch` holds a real ``rebound.Simulation`` (``patch.sim``) evolving under the
generalised Hill equations with spring-dashpot contacts and optional self-gravity,
with handles on each (``hill``, ``contacts``, ``gravity``, ``streaming``).  The
pieces around it live in their own modules:

`ringplug.config`
    `PatchConfig` and its TOML loader.
`ringplug.placement`
    the T1/T2 initial positions.
`ringplug.recorder`
    the schema of every recorded quantity (units, long names) and the growable
    arrays of the time series and snapshots (``patch.history``).
`ringplug.runner`
    the run loop (`Patch.run`): outputs, snapshots, checkpoints, Ctrl-C/SIGTERM,
    errors of the C code.
`ringplug.diagnostics.summarize`
    the steady-state summary.
`ringplug.io`
    the HDF5 run file, which is also the checkpoint.
"""

from __future__ import annotations

import ctypes
import math
import os
import tempfile
import warnings
from typing import Any

import numpy as np
import rebound
import scipy.constants

from . import checks, effects, io
from ._lib import lib, reboundx  # noqa: F401  (loaded after ringplug's C library: see _lib.py)
from .body import Frequencies
from .config import (
    PatchConfig,
    config_body,
    config_frequencies,
    config_from_mapping,
    given_keys,
    load_config,
    merge_overrides,
    refuse_body_clash,
    refuse_pairs,
    warn_if_far,
    whole_config,
)
from .diagnostics import Box, impact_frequency, particle_state, snapshot
from .gravity import CUTOFF_RP, check_cutoff
from .hill import attach
from .placement import random_positions
from .recorder import QUANTITIES, Recorder
from .runner import Interrupted, run_patch, save_patch

# The automatic cache-order re-sort (config sort_every = -1): from this N on, every
# this many steps (a sort of 1e6 particles costs ~10 of their steps).
_SORT_FROM_N = 10_000
_SORT_EVERY = 500

lib.rp_sim_sort.restype = ctypes.c_int
lib.rp_sim_sort.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int64)]

__all__ = ["Interrupted", "Patch", "PatchConfig", "SizeWarning", "UNITS", "config_from_mapping",
           "load_config", "random_positions"]

UNITS = {k: q.units for k, q in QUANTITIES.items()}
"""Units of the time-series quantities (`ringplug.recorder.QUANTITIES` has long names too)."""

# Resource guards (Patch._check_size).  Random sequential addition of spheres jams
# at a volume fraction of ~0.38; close to it placing slows without bound.
_MAX_FILL = 0.25
_MAX_ROOT_BOXES = 10_000
# Measured: RSS of a set-up patch per particle (REBOUND particle, contact grid and
# memory, diagnostics work arrays), and the CPU time per particle-step of a
# non-gravitating T1 run (benchmarks/BENCHMARKS.md: 1432 particles, 1e7 steps in
# 8.8 minutes = 3.7e-8 s, rounded up for slower machines).
# Peak resident memory of a run, measured (ru_maxrss) on Linux/CPython 3.11 for
# tau0 = 0.5 patches of N = 1592 to 2e5 without gravity: ~105 MB for the interpreter with
# numpy, h5py, REBOUND and ringplug loaded, ~960 B per particle (REBOUND's particles,
# the contact grid and lists, the recorder's buffers) and 72 B per particle per snapshot
# kept (8 floats and an id).  The per-particle figure is doubled to cover contact-dense
# patches and the gravity tree; the estimate came out 1.1-1.3x the measured peak.
_BYTES_BASE = 1.2e8
_BYTES_PER_PARTICLE = 2000.0
_BYTES_PER_SNAPSHOT_PARTICLE = 72.0
_SECONDS_PER_PARTICLE_STEP = 5.0e-8
_WARN_CPU_SECONDS = 24 * 3600.0
_MAX_CPU_SECONDS = 10 * 3.15e7


class SizeWarning(UserWarning):
    """A run estimated to need more than a CPU day or half the available memory.

    (Not a ResourceWarning: Python hides those by default.)"""


# REBOUND's BS notice that a step was held at its largest step, max_dt (integrator_bs.c)
_BS_AT_MAX_DT = "Maximum stepsize reached during ODE integration"


def _available_memory() -> float:
    """Memory available to a new process (bytes): MemAvailable, else physical memory."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return math.inf


def _gb(x: float) -> str:
    return f"{x / 1e9:.3g} GB"


# What Patch.resume lets a resumed run change: its length, and the thread count (which
# does not change results).
_RESUME_MAY_CHANGE = {"orbits", "t_end", "threads"}


def _as_config(config: Any, overrides: dict[str, Any]) -> PatchConfig:
    where = "Patch(...)"
    if isinstance(config, dict) and not whole_config(config):
        # as a configuration file: both keys of a pair set (not None), refused; a whole
        # PatchConfig.to_dict() holds both (its N, if set, replaces its tau0)
        refuse_pairs(given_keys(config, set_only=True), "Patch's config")
    refuse_body_clash(set(overrides) | (given_keys(config) if isinstance(config, dict)
                                        else set()), where)
    if config is None:
        return config_from_mapping(merge_overrides({}, overrides, where))
    if isinstance(config, dict):
        return config_from_mapping(merge_overrides(config, overrides, where))
    if not isinstance(config, PatchConfig):
        raise TypeError(f"config must be a PatchConfig or a dict, got "
                        f"{checks.describe(config)}")
    if overrides:
        return config_from_mapping(merge_overrides(config.to_dict(), overrides, where))
    config.validate()
    return config


class Patch:
    """A local ring patch around a (possibly non-spherical) body.

    Parameters
    ----------
    config : PatchConfig or dict, optional
        The configuration; keyword arguments override its fields (or build one).
    progress : bool
        Show a progress bar while placing many particles.
    **overrides
        Any `PatchConfig` field.

    Attributes
    ----------
    config : PatchConfig
    frequencies : Frequencies
        Ω, κ, ν at the guiding centre, read from the Hill terms (``hill``).
    body : Spheroid, Multipole or None
        The central body (None when ``frequencies`` are given directly).
    sim : rebound.Simulation
        The REBOUND simulation (SI units).
    hill, contacts, gravity, streaming
        Handles on the Hill terms, the contact force, the self-gravity (or None) and
        the per-step streaming-flux sums.
    history : ringplug.recorder.Recorder
        What the run recorded (time series, snapshots, summary).
    """

    def __init__(self, config: PatchConfig | dict | None = None, *, progress: bool = True,
                 **overrides: Any) -> None:
        self._setup(_as_config(config, overrides), None, progress)

    def __repr__(self) -> str:
        c, sim = self.config, self.sim
        body = (f"preset={c.preset!r}" if c.preset is not None else
                "frequencies" if c.frequencies is not None else f"theta={c.theta:g}")
        return (f"<ringplug.Patch N={sim.N}, box {self.lx:g} x {self.ly:g} m, {body}, "
                f"r_gc={c.r_gc:g} m, t={sim.t:.6g} s ({sim.t / self.period:.4g} of "
                f"{self.t_end / self.period:.4g} orbits), integrator={c.integrator!r}, "
                f"gravity={c.gravity!r}>")

    @classmethod
    def _from_checkpoint(cls, config: PatchConfig, sim: rebound.Simulation) -> Patch:
        """A patch around a simulation restored from a checkpoint (`resume`)."""
        patch = cls.__new__(cls)
        patch._setup(config, sim, False)
        return patch

    def _setup(self, config: PatchConfig, sim: rebound.Simulation | None,
               progress: bool) -> None:
        self.config = config
        self._progress = progress
        self._freqs0 = self._body_frequencies()
        try:
            self.mass_particle = (4.0 / 3.0 * math.pi * config.radius**3
                                  * config.particle_density)
        except OverflowError:
            self.mass_particle = math.inf
        if not (math.isfinite(self.mass_particle) and self.mass_particle > 0.0):
            raise ValueError(f"radius = {config.radius:g} m and particle_density = "
                             f"{config.particle_density:g} kg/m^3 give a particle mass of "
                             f"{self.mass_particle:g} kg: not a finite number > 0")
        self.lx, self.ly = self._box_size()
        if self.strip > self.lx:
            raise ValueError(f"strip = {self.strip:g} m is wider than the box "
                             f"(box_x = {self.lx:g} m): at most box_x")
        if config.gravity != "none":
            check_cutoff(self.gravity_cutoff, (self.lx, self.ly), "gravity_cutoff")
        if config.dt > self.t_end:
            raise ValueError(f"dt = {config.dt:g} s is longer than the run (t_end = "
                             f"{self.t_end:.6g} s): at most t_end")
        if config.output_every is not None and config.output_every > 2.0 * self.t_end:
            # the run is t_end rounded to whole output intervals: beyond 2 t_end the
            # rounding would silently lengthen it by more than half an interval
            raise ValueError(f"output_every = {config.output_every:g} s is much longer than "
                             f"the run (t_end = {self.t_end:.6g} s): at most 2 t_end")
        self.n_particles = self._n_particles()
        self.estimate = self._estimate()
        if sim is None:
            self._check_size()
            sim = self._initial_simulation()
        self.sim = sim
        self._attach_physics()
        del self._freqs0  # from now on the Hill terms hold the frequencies
        self.history = Recorder()
        # ids[k]: the identity (initial index) of the particle now at sim.particles[k]
        self.ids = np.arange(self.sim.N, dtype=np.int64)
        self._sorted_at = -1  # steps_done of the last sort
        self._checkpoint_t = math.nan  # time of the checkpoint last written (s)
        # time (s) and impact count of the last measurement: omega_c is measured from it
        self._last_measure: tuple[float, int] | None = None
        # the user's REBOUNDx effects its run file recorded (a resumed patch): `run`
        # refuses to continue until the simulation has them again
        self._recorded_effects: list[dict[str, Any]] = []
        self._resumed_from = ""

    # -- set-up -----------------------------------------------------------
    def _body_frequencies(self) -> Frequencies:
        """Ω, κ, ν of the configuration (before the Hill terms hold them)."""
        c = self.config
        self.body = config_body(c)  # None when frequencies are given directly
        f = config_frequencies(c, self.body)
        if self.body is not None:
            warn_if_far(self.body, c.r_gc, c.preset, f.period / c.dt)
        return f

    def _box_size(self) -> tuple[float, float]:
        c = self.config
        lx = c.box_x if c.box_x is not None else (3000.0 if c.box == "T2" else 300.0) * c.radius
        ly = c.box_y if c.box_y is not None else 300.0 * c.radius
        if lx < ly or abs(lx / ly - round(lx / ly)) > 1e-9:
            raise ValueError(f"box_x ({lx} m) must be a whole multiple of box_y ({ly} m): "
                             "REBOUND's box is N_root_x square root boxes")
        if lx / ly > _MAX_ROOT_BOXES:
            raise ValueError(f"box_x / box_y = {lx / ly:.3g} root boxes; at most "
                             f"{_MAX_ROOT_BOXES}")
        return lx, ly

    @property
    def gravity_cutoff(self) -> float:
        """Cut-off radius of the cut-off gravity and of the gravitational stress (m)."""
        c = self.config
        return c.gravity_cutoff if c.gravity_cutoff is not None else CUTOFF_RP * c.radius

    @property
    def strip(self) -> float:
        """Width in x of the initially filled region (m)."""
        c = self.config
        if c.box == "T1":
            return self.lx
        return c.strip if c.strip is not None else 300.0 * c.radius

    def _n_particles(self) -> int:
        c = self.config
        if c.N is not None:
            return c.N
        r2 = self._sizes.moment(2.0) if self._sizes is not None else c.radius**2
        return max(1, round(c.tau0 * self.strip * self.ly / (math.pi * r2)))

    @property
    def _sizes(self) -> Any:
        """The `ringplug.particles.SizeDistribution` of the config, or None."""
        from .particles import SizeDistribution

        sd = self.config.size_distribution
        return SizeDistribution.from_mapping(sd) if sd is not None else None

    def _estimate(self) -> dict[str, float]:
        """Rough resources of the run: memory (bytes), CPU time (s), steps, layer fill."""
        c = self.config
        n = self.n_particles
        z0 = c.z0 if c.z0 is not None else 5.0 * c.radius
        r3 = self._sizes.moment(3.0) if self._sizes is not None else c.radius**3
        fill = n * (4.0 / 3.0) * math.pi * r3 / (self.strip * self.ly * 2.0 * (z0 + c.radius))
        steps = self.t_end / c.dt
        out_every = c.output_every if c.output_every is not None else 0.25 * self.period
        snap_every = c.snapshot_every if c.snapshot_every is not None else 5.0 * self.period
        n_out = self.t_end / max(out_every, c.dt) + 2
        n_snap = self.t_end / max(snap_every, out_every, c.dt) + 2
        memory = (n * (_BYTES_PER_PARTICLE + _BYTES_PER_SNAPSHOT_PARTICLE * n_snap)
                  + n_out * 8.0 * len(UNITS) * 2 + _BYTES_BASE)
        cost = _SECONDS_PER_PARTICLE_STEP * (3.0 if c.gravity != "none" else 1.0)
        return {"memory": memory, "cpu_seconds": n * steps * cost, "steps": steps,
                "fill": fill, "output_every": max(out_every, c.dt)}

    def _check_size(self) -> None:
        """Refuse, with numbers, what cannot be placed, stored or finished."""
        c, e, n = self.config, self.estimate, self.n_particles
        z0 = c.z0 if c.z0 is not None else 5.0 * c.radius
        if e["fill"] > _MAX_FILL:
            raise ValueError(
                f"N = {n} particles of radius {c.radius:g} m would fill "
                f"{100 * e['fill']:.3g} % of the {self.strip:g} x {self.ly:g} x "
                f"{2 * (z0 + c.radius):g} m initial layer; random placement jams near 38 % "
                f"and ringplug places at most {100 * _MAX_FILL:g} %: lower N or tau0, or "
                "raise z0 or the box")
        avail = _available_memory()
        if e["memory"] > avail:
            raise ValueError(
                f"N = {n} particles for t_end = {self.t_end:.4g} s ({e['steps']:.3g} steps, "
                f"one output every {e['output_every']:.4g} s) need about "
                f"{_gb(e['memory'])} of memory (particles, contacts, snapshots, time "
                f"series), more than the {_gb(avail)} available: lower N, tau0 or the "
                "box, or raise snapshot_every/output_every")
        if e["cpu_seconds"] > _MAX_CPU_SECONDS:
            raise ValueError(
                f"N = {n} particles for {e['steps']:.3g} steps (dt = {c.dt:g} s, t_end = "
                f"{self.t_end:.4g} s) would take about {e['cpu_seconds'] / 3.15e7:.3g} "
                "CPU years: lower N, orbits or t_end, or raise dt")
        if e["cpu_seconds"] > _WARN_CPU_SECONDS or e["memory"] > 0.5 * avail:
            warnings.warn(
                f"this run is large: N = {n}, {e['steps']:.3g} steps, about "
                f"{e['cpu_seconds'] / 3600:.3g} CPU hours and {_gb(e['memory'])} of memory "
                f"({_gb(avail)} available)", SizeWarning, stacklevel=3)

    @property
    def period(self) -> float:
        """Orbital period 2π/Ω (s)."""
        hill = self.__dict__.get("hill")
        return hill.frequencies.period if hill is not None else self._freqs0.period

    @property
    def frequencies(self) -> Frequencies:
        """Ω, κ, ν at the guiding centre: those the Hill terms use (`HillTerms.frequencies`;
        setting it sets theirs)."""
        return self.hill.frequencies

    @frequencies.setter
    def frequencies(self, freqs: Frequencies) -> None:
        self.hill.frequencies = freqs

    def _initial_simulation(self) -> rebound.Simulation:
        c = self.config
        f = self._freqs0
        rng = np.random.default_rng(c.seed)
        z0 = c.z0 if c.z0 is not None else 5.0 * c.radius
        sizes = self._sizes
        if sizes is not None:
            from .particles import random_positions_mixed

            # a stream of its own, so the size draw does not shift the other draws
            radii = sizes.sample(self.n_particles, np.random.default_rng([c.seed, 16]))
            pos = random_positions_mixed(radii, self.lx, self.ly, self.strip, z0, rng)
        else:
            radii = np.full(self.n_particles, float(c.radius))
            pos = random_positions(self.n_particles, c.radius, self.lx, self.ly, self.strip,
                                   z0, rng, progress=self._progress)
        sigma = c.v_disp0 if c.v_disp0 is not None else 2.0 * f.Omega * c.radius
        vel = rng.normal(0.0, sigma, pos.shape)
        # Centre of mass at the guiding centre: in z always; in x and y only where
        # the particles do not fill the periodic box (T2's strip) -- a box they fill
        # has no preferred origin, and shifting would push particles through a face.
        pos[:, 2] -= pos[:, 2].mean()
        if self.strip < self.lx:
            pos[:, 0] -= pos[:, 0].mean()
        vel[:, 0] -= vel[:, 0].mean()  # u = 0
        vel[:, 1] -= vel[:, 1].mean()  # w = mean(vy - Psi x) = 0 once the shear is added
        vel[:, 1] += f.Psi * pos[:, 0]
        sim = rebound.Simulation()
        sim.G = scipy.constants.G
        sim.root_size = self.ly
        sim.N_root_x = round(self.lx / self.ly)
        sim.N_root_y = 1
        sim.N_root_z = 1
        sim.boundary = "shear"
        sim.gravity = "none"
        sim.dt = c.dt
        # Add blank particles, then set every field from arrays: sim.add per particle
        # costs ~9 us in Python (9 s for a million), this ~1 us.
        blank = rebound.Particle()
        add = rebound.clibrebound.reb_simulation_add
        for _ in range(len(pos)):
            add(ctypes.byref(sim), blank)
        n = len(pos)
        sim.set_serialized_particle_data(
            xyz=np.ascontiguousarray(pos), vxvyvz=np.ascontiguousarray(vel),
            m=(np.full(n, self.mass_particle) if sizes is None
               else 4.0 / 3.0 * math.pi * c.particle_density * radii**3), r=radii)
        return sim

    def _attach_physics(self) -> None:
        c = self.config
        sim = self.sim
        sim.exact_finish_time = 0
        self.hill = attach(sim, self._freqs0, c.integrator)
        # add_contacts gives ias15 and bs the configured dt (contacts_step).
        from .contact import add_contacts

        self.contacts = add_contacts(sim, c.eps_n, t_contact=c.t_contact,
                                     scheme=c.contact_scheme, eps_v_c=c.eps_v_c,
                                     eps_p=c.eps_p, friction=c.friction, eps_t=c.eps_t)
        from .streaming import add_streaming_flux

        self.streaming = add_streaming_flux(sim)
        self.gravity = None
        if c.gravity != "none":
            from .gravity import add_self_gravity

            if c.gravity == "cutoff":
                self.gravity = add_self_gravity(sim, "cutoff", every=c.gravity_every,
                                                cutoff=self.gravity_cutoff)
            else:
                g = c.ghost_boxes
                self.gravity = add_self_gravity(sim, c.gravity, every=c.gravity_every,
                                                opening_angle=c.opening_angle,
                                                ghost_boxes=(g, g))
        from .threads import set_threads

        set_threads(sim, c.threads)

    # -- cadences ---------------------------------------------------------
    def _steps(self, seconds: float | None, default_orbits: float) -> int:
        """A cadence in steps, a whole multiple of the gravity refresh interval."""
        c = self.config
        s = seconds if seconds is not None else default_orbits * self.period
        k = c.gravity_every if c.gravity != "none" else 1
        return max(k, k * round(s / c.dt / k))

    def _n_total(self) -> int:
        """Steps of the whole run: t_end rounded to whole output intervals."""
        n_out = self._steps(self.config.output_every, 0.25)
        return n_out * max(1, round(self.t_end / self.config.dt / n_out))

    @property
    def t_run(self) -> float:
        """The length a run actually covers (s): `t_end` rounded to whole output intervals.

        Outputs are evenly spaced (`output_every`, itself a whole number of steps and of
        gravity refreshes), so a run stops at the output nearest `t_end`; the command line
        says so when the two differ.
        """
        return self._n_total() * self.config.dt

    def length_note(self) -> str | None:
        """Why a run covers `t_run` and not `t_end`, or None if they differ only by the
        rounding of its outputs to whole steps (up to half a step each)."""
        c = self.config
        n_out = self._steps(c.output_every, 0.25)
        intervals = self._n_total() // n_out
        if abs(self.t_run - self.t_end) <= (0.5 * intervals + 1.0) * c.dt:
            return None
        why = ("the shortest run is one output interval"
               if round(self.t_end / c.dt / n_out) < 1 else
               "a run ends at the output nearest the asked length")
        return (f"runs {self.t_run / self.period:.4g} orbits ({self.t_run:.9g} s), not the "
                f"asked {self.t_end / self.period:.4g} ({self.t_end:.9g} s): outputs come "
                f"every {self.output_interval:.6g} s (output_every"
                + (", whole gravity refreshes" if c.gravity != "none" else "")
                + f") and {why}; set output_every to end elsewhere")

    @property
    def output_interval(self) -> float:
        """The time between two outputs (s): `output_every` in whole steps (gravity refreshes)."""
        return self._steps(self.config.output_every, 0.25) * self.config.dt

    @property
    def t_end(self) -> float:
        """Run length (s)."""
        c = self.config
        return c.t_end if c.t_end is not None else c.orbits * self.period

    # -- run --------------------------------------------------------------
    def run(self, output: str | os.PathLike | None = None, *, progress: bool = True,
            overwrite: bool = False) -> dict[str, Any]:
        """Run to ``t_end``, measuring, snapshotting and checkpointing on the way.

        SIGINT (Ctrl-C) and SIGTERM (what batch schedulers send before a kill) stop
        the run at the end of the current output interval, after a checkpoint is
        written; the run then raises `Interrupted` (a KeyboardInterrupt).  Signals
        are caught this way only when ``run`` is called from the main thread.

        Parameters
        ----------
        output : str or PathLike, optional
            HDF5 file of the run (see `ringplug.io`).  Without it nothing is written.
            Its directory must exist; the file is locked against other writers for
            the whole run.
        progress : bool
            Show a tqdm progress bar (orbits done, rate, ETA, T_g, impacts).
        overwrite : bool
            Replace an existing ``output`` (otherwise an existing file is refused;
            use `Patch.resume` to continue it).

        Returns
        -------
        dict
            The steady-state summary (`ringplug.diagnostics.summarize`: means and
            errors of every time-series quantity, the steady window and why).

        Raises
        ------
        FileExistsError, IsADirectoryError, FileNotFoundError, PermissionError
            ``output`` exists (without ``overwrite``), is a directory, or its directory
            is missing or not writable; checked before anything runs.
        ringplug.io.RunFileBusy
            Another process is writing ``output``.
        OSError
            A checkpoint could not be written (disk full ...); the previous one is intact.
        Interrupted
            SIGINT or SIGTERM arrived; the last checkpoint is in ``output``.
        RuntimeError
            The C code stopped the integration (`ringplug.runner.stopped_by_error`).
        ValueError
            A resumed patch without the user's REBOUNDx effects its file recorded
            (`check_effects`); nothing is written.
        """
        self.config.validate()  # fields may have been changed since construction
        self.check_effects()
        if output is None:
            return run_patch(self, None, progress)
        resuming = bool(self.history.n_outputs)
        out = checks.output_file(output, overwrite=overwrite or resuming, what="run file")
        with io.writer_lock(out):
            if os.path.exists(out) and not (overwrite or resuming):  # raced into existence
                raise FileExistsError(f"{out!r} exists; pass overwrite=True (--overwrite) "
                                      "or resume it (--resume)")
            return run_patch(self, out, progress)

    def measure(self) -> dict[str, float]:
        """The diagnostics of the current state (`ringplug.diagnostics.snapshot`) plus
        the contact counters and the impact frequency since the last measurement.

        The collisional (``p_z_coll``, ``p_x_coll``) and streaming (``p_z_str``,
        ``p_x_str``, eq. C.6) pressures are time averages over every step since the
        last measurement: the contact force's sums and the streaming flux summed
        at every step in C (`ringplug.streaming`), with ``n_cross_z``/``n_cross_x`` the
        crossings they saw; ``omega_c`` counts the impacts since then.  All are NaN at
        the first measurement (nothing summed; and ``omega_c`` with no time elapsed).
        Each call starts a new interval.
        """
        sim = self.sim
        state = particle_state(sim)
        box = Box.from_sim(sim)
        ring_width = "box" if self.config.box == "T1" else "w_r"
        acc = self.contacts.read_accumulators()
        flux = self.streaming.read_accumulators()
        d = snapshot(state, box, self.frequencies, G=sim.G,
                     contacts=acc if acc.samples else None, ring_width=ring_width,
                     self_gravity=self.gravity is not None,
                     gravity_cutoff=self.gravity_cutoff,
                     streaming=flux if flux.steps else None)
        if not flux.steps:
            d.update({"n_cross_z": math.nan, "n_cross_x": math.nan})
        impacts = self.contacts.impacts
        if self._last_measure is not None and sim.t > self._last_measure[0]:
            t0, n0 = self._last_measure
            d["omega_c"] = impact_frequency(impacts - n0, sim.N, sim.t - t0)
            d["omega_c_both"] = impact_frequency(impacts - n0, sim.N, sim.t - t0,
                                                 count="both")
        else:
            d["omega_c"] = d["omega_c_both"] = float("nan")
        self._last_measure = (sim.t, int(impacts))
        d["impacts"] = float(impacts)
        d["overlapping"] = float(self.contacts.overlapping)
        d["max_overlap"] = float(self.contacts.max_overlap)
        d["Omega"] = self.frequencies.Omega
        if self.contacts.friction > 0.0:   # spins exist only with friction
            from .particles import spin_diagnostics

            v = np.column_stack([state.vx, state.vy - self.frequencies.Psi * state.x, state.vz])
            d.update(spin_diagnostics(state.m, state.r, v, self.contacts.spins(),
                                      self.frequencies.Omega))
        return d

    def _measure_state(self) -> dict[str, np.ndarray]:
        """The baseline of the next measurement, for the checkpoint."""
        t0, n0 = self._last_measure if self._last_measure is not None else (math.nan, 0)
        return {"measure_t": np.array([t0]), "measure_impacts": np.array([n0], dtype=np.int64)}

    def _take_snapshot(self) -> None:
        self.history.snapshot(particle_state(self.sim), self.ids)

    # -- cache order ------------------------------------------------------
    def sort(self) -> None:
        """Re-sort the particles along the contact grid now (cache order, C side
        ``csrc/order.c``); ``ids`` follows them.  Between steps only."""
        order = np.empty(self.sim.N, dtype=np.int64)
        if lib.rp_sim_sort(ctypes.addressof(self.sim),
                                   order.ctypes.data_as(ctypes.POINTER(ctypes.c_int64))) != 0:
            raise RuntimeError("ringplug: the particle re-sort failed (no memory or a "
                               "particle outside any box)")
        self.ids = self.ids[order]
        self._sorted_at = self.sim.steps_done

    @property
    def sort_every(self) -> int:
        """Steps between re-sorts (``config.sort_every``, -1 resolved; 0: never)."""
        k = self.config.sort_every
        return k if k >= 0 else (_SORT_EVERY if self.sim.N >= _SORT_FROM_N else 0)

    def steps(self, n: int) -> None:
        """Advance ``n`` steps, re-sorting the particles every ``sort_every`` steps
        (at step counts that are multiples of it, before the next step: a resumed run
        sorts where an uninterrupted one does)."""
        n = checks.integer("n", n, 0)
        sim, k = self.sim, self.sort_every
        end = sim.steps_done + n
        while sim.steps_done < end:
            if k and sim.steps_done % k == 0 and self._sorted_at != sim.steps_done:
                self.sort()
            chunk = end - sim.steps_done
            if k:
                chunk = min(chunk, k - sim.steps_done % k)
            if self._bs:
                self._bs_steps(chunk)
            else:
                sim.steps(chunk)
            if sim._status > 0:
                return

    @property
    def _bs(self) -> bool:
        return str(self.sim.integrator) == "bs"

    def _bs_steps(self, n: int) -> None:
        """``n`` steps' worth of time under BS, ending exactly at step ``steps_done + n``.

        BS adapts its step below ``max_dt = dt`` (near impacts to ~1e-3 s) and cannot be
        held at a fixed one (with ``min_dt = max_dt = dt`` it rejects the step again and
        again and never moves on), so ``sim.steps(n)`` covered less than ``n dt`` (903 s
        for 400 steps of 2.5 s).  Here it steps until ``t = (steps_done + n) dt``, the
        last step shortened to land there, and ``steps_done`` then counts steps of ``dt``
        (the cadences of outputs, snapshots, checkpoints and sorts), not BS's own.
        """
        sim, dt = self.sim, self.config.dt
        end = sim.steps_done + n
        target = end * dt
        with warnings.catch_warnings():
            # REBOUND's BS says so each time it holds a step at max_dt, which is dt here
            # on purpose (between impacts): one RuntimeWarning per step, not a problem
            warnings.filterwarnings("ignore", message=_BS_AT_MAX_DT, category=RuntimeWarning)
            while sim.t < target:
                full = sim.dt
                last = sim.t + full >= target
                if last:
                    sim.dt = target - sim.t
                before = sim.t
                sim.steps(1)
                if sim._status > 0:
                    return
                if last and sim.t != before:  # the shortened step was taken
                    sim.t, sim.dt = target, full
                    break
        sim.steps_done = end

    def check_effects(self) -> None:
        """Refuse to continue a resumed run without the user's REBOUNDx effects.

        Its run file records the REBOUNDx forces and operators that were not
        ringplug's (`ringplug.effects`); REBOUND's checkpoint does not save them.

        Raises
        ------
        ValueError
            The simulation lacks one of its forces or updater operators (the message
            names it and how to add it).

        Warns
        -----
        RuntimeWarning
            It lacks only recorder operators: they only read the simulation, so the
            run goes on unchanged, but they record nothing (the warning says how to
            add them).
        """
        why = effects.missing_message(self._recorded_effects, self.sim, self._resumed_from)
        if why is not None:
            raise ValueError(why)
        lost = effects.missing_recorders_message(self._recorded_effects, self.sim,
                                                 self._resumed_from)
        if lost is not None:
            warnings.warn(lost, RuntimeWarning, stacklevel=3)

    # -- files ------------------------------------------------------------
    def save(self, path: str | os.PathLike, complete: bool = False) -> None:
        """Write the run file (time series, snapshots, summary, checkpoint); see
        `ringplug.io` for what survives an interrupted write."""
        save_patch(self, path, complete)

    @classmethod
    def resume(cls, path: str | os.PathLike, *, orbits: float | None = None,
               t_end: float | None = None, config: PatchConfig | None = None) -> Patch:
        """Rebuild a patch from its run file's last checkpoint.

        Continuing it with ``run(path)`` gives the same result, bit for bit on the
        same machine, as a run that was never stopped.

        What a resumed run may change: only its length.  ``orbits`` or ``t_end``
        (one of them) sets a new end, which must not lie before the checkpoint; a
        complete run extended this way continues from its final state, bit for bit
        like a run that was asked for the longer length from the start (the output,
        snapshot and checkpoint cadences do not depend on the length).  Everything
        else is the stored configuration: a ``config`` that differs from it in any
        other key is refused, as is a file whose stored configuration or checkpoint
        no longer matches its checksum (`ringplug.io`).  REBOUNDx forces and
        operators of the user's that the file records (``reboundx_user_effects``) are
        not in REBOUND's checkpoint: add them again to ``ringplug.extras_for(p.sim)``
        (with their parameters) before ``run``, which refuses otherwise, or only
        warns if what is missing are recorder operators (`check_effects`).

        Parameters
        ----------
        path : str or PathLike
            The run file.
        orbits, t_end : float, optional
            New run length (orbital periods, or s); at most one of them.
        config : PatchConfig, optional
            The configuration the caller believes the run has (e.g. the CLI's CONFIG
            file); checked against the stored one.

        Raises
        ------
        FileNotFoundError, IsADirectoryError, PermissionError
            ``path`` missing, a directory, or unreadable.
        ringplug.io.RunFileError
            Not a run file, truncated, damaged, edited, or without a usable checkpoint.
        ValueError, TypeError
            A ``config`` that differs from the stored one in other keys than the run
            length, a bad ``orbits``/``t_end``, or an end before the checkpoint.
        """
        if orbits is not None and t_end is not None:
            raise ValueError("give orbits or t_end to extend a run, not both")
        if orbits is not None:
            orbits = checks.positive("orbits", orbits)
        if t_end is not None:
            t_end = checks.positive("t_end", t_end, "s")
        rec = io.read_run(path)
        where = repr(os.fspath(path))
        stored_keys = {k: v for k, v in rec.config.items() if v is not None}
        # Files written before contact schemes existed ran the force scheme; "auto" now
        # means the exact pair operator under ghill, so keep what the run was doing.
        legacy_scheme = "contact_scheme" not in stored_keys
        if legacy_scheme:
            stored_keys["contact_scheme"] = "force"
        # Files written before the cache-order re-sort existed never sorted.
        stored_keys.setdefault("sort_every", 0)
        try:
            stored = config_from_mapping(stored_keys)
        except (TypeError, ValueError) as exc:
            raise io.RunFileError(f"{where} holds an unusable configuration: {exc}") from None
        if config is not None:
            if not isinstance(config, PatchConfig):
                raise TypeError(f"config must be a PatchConfig, got {checks.describe(config)}")
            a, b = stored.to_dict(), config.to_dict()
            diff = [k for k in a if k not in _RESUME_MAY_CHANGE and a[k] != b[k]
                    and not (legacy_scheme and k == "contact_scheme")]
            if diff:
                what = ", ".join(f"{k} = {b[k]!r} (stored {a[k]!r})" for k in diff[:4])
                raise ValueError(f"the configuration given differs from the one stored in "
                                 f"{where}: {what}; a resumed run keeps its configuration, "
                                 "only orbits or t_end may change")
            if orbits is None and t_end is None:
                stored.orbits, stored.t_end = config.orbits, config.t_end
            stored.threads = config.threads
        if orbits is not None:
            stored.orbits, stored.t_end = orbits, None
        elif t_end is not None:
            stored.t_end = t_end
        blob = rec.checkpoint.get("simulation")
        if blob is None or not isinstance(blob, np.ndarray) or blob.dtype != np.uint8 \
                or blob.size == 0:
            raise io.RunFileError(f"{where} has no checkpoint (/checkpoint/simulation "
                                  "missing or empty): it cannot be resumed")
        if "t" not in rec.timeseries or "impacts" not in rec.timeseries:
            raise io.RunFileError(f"{where} has no time series (/timeseries/t): it cannot "
                                  "be resumed")
        with tempfile.TemporaryDirectory() as d:
            p = os.path.join(d, "sim.bin")
            with open(p, "wb") as fh:
                fh.write(blob.tobytes())
            with warnings.catch_warnings():
                # REBOUND reminds that function pointers are not saved: the Patch
                # attaches the Hill terms, contacts and gravity again just below.
                warnings.filterwarnings("ignore", "You have to reset function pointers")
                try:
                    sim = rebound.Simulation(p)
                except Exception as exc:
                    raise io.RunFileError(f"{where}: REBOUND cannot load its checkpoint "
                                          f"({' '.join(str(exc).split())})") from None
        if sim.N != (stored.N if stored.N is not None else sim.N):
            raise io.RunFileError(f"{where}: its checkpoint holds {sim.N} particles, its "
                                  f"configuration N = {stored.N}")
        patch = cls._from_checkpoint(stored, sim)
        try:
            patch.contacts.set_state({k[len("contacts_"):]: v for k, v in rec.checkpoint.items()
                                      if k.startswith("contacts_")})
            streaming = {k[len("streaming_"):]: v for k, v in rec.checkpoint.items()
                         if k.startswith("streaming_")}
            if streaming:  # run files written before the flux was summed have none
                patch.streaming.set_state(streaming)
        except (KeyError, ValueError, TypeError) as exc:
            raise io.RunFileError(f"{where}: its checkpoint's contact or flux state is "
                                  f"unusable ({' '.join(str(exc).split())})") from None
        ids = rec.checkpoint.get("ids")
        if ids is not None:
            ids = np.asarray(ids, dtype=np.int64)
            if ids.shape != (sim.N,) or not np.array_equal(np.sort(ids), np.arange(sim.N)):
                raise io.RunFileError(f"{where}: its checkpoint's particle ids are not a "
                                      f"permutation of 0 .. {sim.N - 1}")
            patch.ids = ids
        st = particle_state(sim)  # legacy snapshots lack radii, masses and ids
        fill = {"r": st.r, "m": st.m, "id": np.arange(st.n, dtype=np.int64)}
        history = Recorder.from_arrays(rec.timeseries, rec.snapshots, sim.t, fill=fill)
        history.attrs, history.config = rec.attrs, rec.config
        history.checkpoint = rec.checkpoint
        if rec.format_version == io.FORMAT_VERSION:  # appended to from here on
            history.file = os.path.realpath(path)
            history.synced_outputs = min(len(rec.timeseries["t"]), history.n_outputs)
            history.synced_snapshots = min(len(rec.snapshots.get("t", ())),
                                           history.n_snapshots)
        patch.history = history
        patch._checkpoint_t = sim.t
        try:
            patch._recorded_effects = effects.decode(rec.attrs.get(effects.ATTRIBUTE))
        except ValueError as exc:
            raise io.RunFileError(f"{where}: {exc}") from None
        patch._resumed_from = os.fspath(path)
        # the baseline of the impact frequency: the last measurement before the checkpoint
        if "measure_t" in rec.checkpoint:
            patch._last_measure = (float(rec.checkpoint["measure_t"][0]),
                                   int(rec.checkpoint["measure_impacts"][0]))
        else:  # files written before it was stored: the last output is that measurement
            patch._last_measure = (history.last("t"), int(history.last("impacts")))
        if patch._n_total() < sim.steps_done:
            raise ValueError(f"the run would end at t_end = {patch.t_end:.9g} s "
                             f"({patch.t_end / patch.period:.6g} orbits), before its "
                             f"checkpoint at t = {sim.t:.9g} s "
                             f"({sim.t / patch.period:.6g} orbits): a resumed run can only "
                             "be extended")
        return patch

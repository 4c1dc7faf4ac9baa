"""A ring patch: configuration, T1/T2 initial conditions, and the run driver.

`Patch` holds a real ``rebound.Simulation`` (``patch.sim``) evolving under the
generalised Hill equations with spring-dashpot contacts and optional
self-gravity, and runs it with a progress bar, a time series of the paper's
Appendix C diagnostics, snapshots, checkpoints and one HDF5 file per run.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import tempfile
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rebound
import scipy.constants
from scipy.spatial import cKDTree

from . import io
from ._lib import reboundx  # loaded after ringplug's C library (see _lib.py)
from .body import Frequencies
from .hill import attach

__all__ = ["Patch", "PatchConfig", "UNITS", "load_config"]

UNITS = {  # of the time-series quantities (SI; t_v and w_r in particle radii)
    "t": "s", "M": "kg", "rp": "m", "c_x": "m/s", "c_y": "m/s", "c_z": "m/s",
    "T_g": "m^2/s^2", "sigma": "kg/m^2", "t_v": "rp", "w_r": "rp", "n_s": "1/m^3",
    "u": "m/s", "w": "m/s", "nu_trans": "m^2/s", "nu_coll": "m^2/s", "nu_grav": "m^2/s",
    "Pi_str_xy": "N/m", "p_z_str": "Pa", "p_x_str": "Pa", "p_z_coll": "Pa", "p_x_coll": "Pa",
    "p_z": "Pa", "p_x": "Pa", "p_z_grav": "Pa", "p_x_grav": "Pa", "omega_c": "1/s",
    "n_cross_z": "1", "n_cross_x": "1",
    "max_overlap": "min(Ri,Rj)", "Omega": "rad/s",
    "c_x_box": "m/s", "c_y_box": "m/s", "c_z_box": "m/s", "T_g_box": "m^2/s^2",
    "t_v_centred": "rp", "omega_c_both": "1/s",
}

G = scipy.constants.G

SATURN_MASS = 5.68e26  # kg, reference study Table 1
SATURN_DENSITY = 687.0  # kg/m^3


@dataclass
class PatchConfig:
    """Everything that defines a ring-patch run (SI units; defaults: the paper's Tables 1–2).

    Central body (one of three ways):
        ``mass``, ``density``, ``theta`` — a homogeneous spheroid of fixed volume whose
        axis ratio θ = a_z/a_r varies (the paper's Saturn family); or
        ``frequencies`` = [Ω, κ, ν] in rad/s given directly; or
        ``scaled_frequencies`` = [κ*, Ω*, ν*] relative to the spherical body of the
        same mass at ``r_gc`` (paper eq. 13); or
        ``preset`` = a named body of `ringplug.PRESETS` ("saturn": Cassini's zonal
        harmonics); or ``GM``, ``R``, ``J`` = [J2, J4, ...] (a `ringplug.Multipole`).
        ``scaled_frequencies`` may go with a preset or a multipole (then relative to
        its point mass).
    Attributes
    ----------
    mass, density : float
        Body mass (kg) and density (kg/m³).
    theta : float
        Axis ratio a_z/a_r (> 0; < 1 oblate, > 1 prolate).
    r_gc : float
        Distance of the patch's guiding centre from the body's centre (m).
    frequencies, scaled_frequencies : list of 3 floats or None
        See above.
    preset : str or None
        Name of a body in `ringplug.PRESETS`.
    GM, R, J : float, float, list of float, or None
        Gravitational parameter (m³/s²), reference radius (m) and even zonal harmonics
        J2, J4, ... (dimensionless) of a `ringplug.Multipole` body.
    radius, particle_density : float
        Particle radius (m) and internal density (kg/m³).
    N, tau0 : int or None, float
        Number of particles, or the initial optical depth of the filled region
        (used when ``N`` is None): N = τ0 · area / (π r²).
    box : {"T1", "T2"}
        T1: a 300 × 300 r box filled with particles; T2: a 3000 × 300 r box whose
        particles start in the central 300 r strip.
    box_x, box_y, strip : float or None
        Overrides of the box size and the T2 strip width (m).
    z0 : float or None
        Half-thickness of the initial layer (m); default 5 r.
    v_disp0 : float or None
        Initial velocity dispersion per component (m/s); default 2 Ω r.
    gravity : {"none", "tree", "basic", "cutoff"}
        Self-gravity: none, REBOUND's tree with shear ghost boxes, direct sums, or the
        paper's pairwise cut-off gravity (`ringplug.gravity`; also for Ψ > 0, where
        REBOUND's tree ghost boxes are wrong).
    gravity_every : int
        Steps between self-gravity refreshes (paper: 50).
    gravity_cutoff : float or None
        Cut-off radius (m) of ``gravity = "cutoff"``, and of the gravitational stress
        measured with any self-gravity; default 50 ``radius`` (the paper).  At most half
        of either box side.
    opening_angle, ghost_boxes : float, int
        Tree opening angle (rad) and ghost boxes per side.
    eps_n, t_contact : float, float or None
        Normal restitution coefficient and contact duration (s; None: the contact
        module's default).
    integrator : str
        "ghill" (default), "rk4", or a REBOUND integrator name.
    dt : float
        Time step (s).
    t_end : float or None
        Run length (s); default ``orbits`` orbital periods.
    orbits : float
        Run length in orbital periods when ``t_end`` is None.
    output_every, snapshot_every, checkpoint_every : float or None
        Cadences (s) of the time series, snapshots and checkpoints; defaults: 1/4 orbit,
        5 orbits, 5 orbits.  Rounded to whole multiples of the gravity refresh interval.
    seed : int
        Seed of the initial conditions.
    """

    mass: float = SATURN_MASS
    density: float = SATURN_DENSITY
    theta: float = 1.0
    r_gc: float = 1.0e8
    frequencies: list[float] | None = None
    scaled_frequencies: list[float] | None = None
    preset: str | None = None
    GM: float | None = None
    R: float | None = None
    J: list[float] | None = None
    radius: float = 1.0
    particle_density: float = 900.0
    N: int | None = None
    tau0: float = 0.05
    box: str = "T1"
    box_x: float | None = None
    box_y: float | None = None
    strip: float | None = None
    z0: float | None = None
    v_disp0: float | None = None
    gravity: str = "none"
    gravity_every: int = 50
    gravity_cutoff: float | None = None
    opening_angle: float = 0.5
    ghost_boxes: int = 2
    eps_n: float = 0.1
    t_contact: float | None = None
    integrator: str = "ghill"
    dt: float = 2.5
    t_end: float | None = None
    orbits: float = 20.0
    output_every: float | None = None
    snapshot_every: float | None = None
    checkpoint_every: float | None = None
    seed: int = 0
    extra: dict[str, Any] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the parameter, its value and the allowed range."""
        def positive(name: str) -> None:
            v = getattr(self, name)
            if v is not None and (not isinstance(v, (int, float)) or not math.isfinite(v)
                                  or v <= 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")

        for name in ("mass", "density", "theta", "r_gc", "radius", "particle_density", "tau0",
                     "dt", "box_x", "box_y", "strip", "z0", "t_end", "orbits", "output_every",
                     "snapshot_every", "checkpoint_every", "opening_angle", "gravity_cutoff"):
            positive(name)
        if self.v_disp0 is not None and not (math.isfinite(self.v_disp0) and self.v_disp0 >= 0):
            raise ValueError(f"v_disp0 must be finite and >= 0 m/s, got {self.v_disp0!r}")
        if self.t_contact is not None:
            positive("t_contact")
        if self.N is not None and (not isinstance(self.N, int) or self.N < 1):
            raise ValueError(f"N must be an integer >= 1, got {self.N!r}")
        if self.box not in ("T1", "T2"):
            raise ValueError(f"box must be 'T1' or 'T2', got {self.box!r}")
        if self.gravity not in ("none", "tree", "basic", "cutoff"):
            raise ValueError("gravity must be 'none', 'tree', 'basic' or 'cutoff', "
                             f"got {self.gravity!r}")
        if not isinstance(self.gravity_every, int) or self.gravity_every < 1:
            raise ValueError(f"gravity_every must be an integer >= 1, got {self.gravity_every!r}")
        if not isinstance(self.ghost_boxes, int) or self.ghost_boxes < 0:
            raise ValueError(f"ghost_boxes must be an integer >= 0, got {self.ghost_boxes!r}")
        if not (isinstance(self.eps_n, (int, float)) and 0 < self.eps_n <= 1):
            raise ValueError(f"eps_n must be in (0, 1], got {self.eps_n!r}")
        for name in ("frequencies", "scaled_frequencies"):
            v = getattr(self, name)
            if v is not None and (len(v) != 3 or not all(math.isfinite(float(x)) for x in v)):
                raise ValueError(f"{name} must be three finite numbers, got {v!r}")
        if self.frequencies is not None and self.scaled_frequencies is not None:
            raise ValueError("give frequencies or scaled_frequencies, not both")
        _config_body(self)  # the body keys: refused here, with their names, if unusable
        if not isinstance(self.seed, int):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")
        if self.extra:
            raise ValueError(f"unknown configuration keys: {', '.join(sorted(self.extra))}")

    def to_dict(self) -> dict[str, Any]:
        """The configuration as a plain dict (None for unset optional keys)."""
        d = dataclasses.asdict(self)
        d.pop("extra")
        return d

    def to_toml(self) -> str:
        """The configuration as TOML text (unset optional keys are omitted)."""
        lines = []
        for k, v in self.to_dict().items():
            if v is None:
                continue
            if isinstance(v, str):
                lines.append(f'{k} = "{v}"')
            elif isinstance(v, bool):
                lines.append(f"{k} = {'true' if v else 'false'}")
            elif isinstance(v, list):
                lines.append(f"{k} = [{', '.join(repr(float(x)) for x in v)}]")
            else:
                lines.append(f"{k} = {v!r}")
        return "\n".join(lines) + "\n"


_FIELDS = {f.name for f in dataclasses.fields(PatchConfig)} - {"extra"}


def config_from_mapping(data: dict[str, Any]) -> PatchConfig:
    """Build a `PatchConfig` from a (possibly sectioned) mapping.

    Tables such as ``[body]``, ``[particles]``, ``[run]`` only group keys: their
    contents are merged into one flat set of keys.  Unknown keys are an error.
    """
    flat: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, dict):
            for k2, v2 in v.items():
                if k2 in flat:
                    raise ValueError(f"configuration key {k2!r} given twice")
                flat[k2] = v2
        else:
            if k in flat:
                raise ValueError(f"configuration key {k!r} given twice")
            flat[k] = v
    known = {k: v for k, v in flat.items() if k in _FIELDS}
    extra = {k: v for k, v in flat.items() if k not in _FIELDS}
    return PatchConfig(**known, extra=extra)


def load_config(path: str | os.PathLike) -> PatchConfig:
    """Read a TOML configuration file into a `PatchConfig`."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    with open(path, "rb") as fh:
        return config_from_mapping(tomllib.load(fh))


def _config_body(c: PatchConfig) -> Any:
    """The central body the config's keys describe (None for ``frequencies``)."""
    from .body import Spheroid
    from .multipole import Multipole, preset

    multipole = {k: getattr(c, k) for k in ("GM", "R", "J") if getattr(c, k) is not None}
    if c.preset is None and not multipole:
        return None if c.frequencies is not None else Spheroid(
            mass=c.mass, density=c.density, theta=c.theta)
    what = f"preset = {c.preset!r}" if c.preset is not None else "GM, R, J"
    clash = [k for k in ("mass", "density", "theta")
             if getattr(c, k) != PatchConfig.__dataclass_fields__[k].default]
    clash += ["frequencies"] if c.frequencies is not None else []
    clash += list(multipole) if c.preset is not None else []
    if clash:
        raise ValueError(f"{what} defines the central body: drop {', '.join(clash)}")
    if c.preset is None and ("GM" not in multipole or "R" not in multipole):
        raise ValueError("a multipole body needs GM (m^3/s^2) and R (m), and optionally "
                         f"J = [J2, J4, ...]; got only {', '.join(multipole)}")
    try:
        if c.preset is not None:
            return preset(c.preset)
        return Multipole(GM=c.GM, R=c.R, J=c.J if c.J is not None else ())
    except TypeError as exc:  # a configuration file's wrong type is a bad value
        raise ValueError(str(exc)) from None


def random_positions(n: int, radius: float, lx: float, ly: float, x_range: float, z0: float,
                     rng: np.random.Generator, max_rounds: int = 200) -> np.ndarray:
    """Random non-overlapping sphere centres, periodic in x and y (m).

    Random sequential addition in batches: candidates that overlap an accepted
    sphere (across the periodic faces) or each other are redrawn.

    Parameters
    ----------
    n : int
        Number of spheres.
    radius : float
        Sphere radius (m).
    lx, ly : float
        Periodic box lengths (m).
    x_range : float
        Width of the central strip in x to fill (m), ≤ lx.
    z0 : float
        Half-thickness of the layer (m).
    rng : numpy.random.Generator
        Random generator (the run's seed).
    """
    d = 2.0 * radius
    accepted = np.empty((0, 3))
    big = 4.0 * (z0 + d) + 1.0  # z is not periodic: a box far larger than the layer
    for _ in range(max_rounds):
        need = n - len(accepted)
        if need == 0:
            return accepted
        c = np.column_stack([rng.uniform(-x_range / 2, x_range / 2, need),
                             rng.uniform(-ly / 2, ly / 2, need),
                             rng.uniform(-z0, z0, need)])
        wrapped = np.column_stack([c[:, 0] % lx, c[:, 1] % ly, c[:, 2] + big / 2])
        ok = np.ones(need, dtype=bool)
        if len(accepted):
            acc_w = np.column_stack([accepted[:, 0] % lx, accepted[:, 1] % ly,
                                     accepted[:, 2] + big / 2])
            tree = cKDTree(acc_w, boxsize=(lx, ly, big))
            dist, _ = tree.query(wrapped, k=1, distance_upper_bound=d)
            ok &= ~np.isfinite(dist)
        pairs = cKDTree(wrapped, boxsize=(lx, ly, big)).query_pairs(d, output_type="ndarray")
        if len(pairs):
            ok[pairs.max(axis=1)] = False
        accepted = np.vstack([accepted, c[ok]])
    raise ValueError(f"could not place {n} non-overlapping particles of radius {radius} m in "
                     f"a {x_range} x {ly} x {2 * z0} m layer: lower tau0/N or raise z0")


# Bookkeeping series that have no meaningful time average.
_NOT_AVERAGED = {"t", "N", "M", "rp", "Omega", "impacts"}


class Patch:
    """A local ring patch around a (possibly non-spherical) body.

    Parameters
    ----------
    config : PatchConfig, optional
        The configuration; keyword arguments override its fields (or build one).
    **overrides
        Any `PatchConfig` field.

    Attributes
    ----------
    config : PatchConfig
    frequencies : Frequencies
        Ω, κ, ν at the guiding centre.
    body : Spheroid, Multipole or None
        The central body (None when ``frequencies`` are given directly).
    sim : rebound.Simulation
        The REBOUND simulation (SI units).
    hill, contacts, gravity, streaming
        Handles on the Hill terms, the contact force, the self-gravity (or None) and
        the per-step streaming-flux sums.
    """

    def __init__(self, config: PatchConfig | None = None, *, _sim: rebound.Simulation | None = None,
                 **overrides: Any) -> None:
        if config is None:
            config = config_from_mapping(overrides)
        elif overrides:
            config = config_from_mapping({**config.to_dict(), **overrides})
        self.config = config
        self.frequencies = self._frequencies()
        self.mass_particle = 4.0 / 3.0 * math.pi * config.radius**3 * config.particle_density
        self.lx, self.ly = self._box_size()
        if config.gravity != "none" and 2.0 * self.gravity_cutoff > min(self.lx, self.ly):
            raise ValueError(
                f"gravity_cutoff = {self.gravity_cutoff:g} m is larger than half the box "
                f"({self.lx:g} x {self.ly:g} m): the cut-off gravity and the gravitational "
                "stress take each pair through its nearest periodic image only, so "
                f"gravity_cutoff must be <= {0.5 * min(self.lx, self.ly):g} m")
        self.n_particles = self._n_particles()
        self.sim = _sim if _sim is not None else self._initial_simulation()
        self._attach_physics()
        self.history = io.RunRecord()
        self._checkpoint_t = math.nan  # time of the checkpoint last written (s)

    # -- set-up -----------------------------------------------------------
    def _frequencies(self) -> Frequencies:
        c = self.config
        self.body = _config_body(c)  # None when frequencies are given directly
        if c.frequencies is not None:
            return Frequencies(*map(float, c.frequencies))
        body = self.body
        if c.scaled_frequencies is not None:
            ref = body.equivalent_sphere().frequencies(c.r_gc)
            ks, os_, ns = map(float, c.scaled_frequencies)
            return Frequencies.from_scaled(ks, os_, ns, ref)
        return body.frequencies(c.r_gc)

    def _box_size(self) -> tuple[float, float]:
        c = self.config
        lx = c.box_x if c.box_x is not None else (3000.0 if c.box == "T2" else 300.0) * c.radius
        ly = c.box_y if c.box_y is not None else 300.0 * c.radius
        if lx < ly or abs(lx / ly - round(lx / ly)) > 1e-9:
            raise ValueError(f"box_x ({lx} m) must be a whole multiple of box_y ({ly} m): "
                             "REBOUND's box is N_root_x square root boxes")
        return lx, ly

    @property
    def gravity_cutoff(self) -> float:
        """Cut-off radius of the cut-off gravity and of the gravitational stress (m)."""
        c = self.config
        return c.gravity_cutoff if c.gravity_cutoff is not None else 50.0 * c.radius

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
        return max(1, round(c.tau0 * self.strip * self.ly / (math.pi * c.radius**2)))

    @property
    def period(self) -> float:
        """Orbital period 2π/Ω (s)."""
        return self.frequencies.period

    def _initial_simulation(self) -> rebound.Simulation:
        c = self.config
        f = self.frequencies
        rng = np.random.default_rng(c.seed)
        z0 = c.z0 if c.z0 is not None else 5.0 * c.radius
        pos = random_positions(self.n_particles, c.radius, self.lx, self.ly, self.strip, z0, rng)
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
        sim.G = G
        sim.root_size = self.ly
        sim.N_root_x = round(self.lx / self.ly)
        sim.N_root_y = 1
        sim.N_root_z = 1
        sim.boundary = "shear"
        sim.gravity = "none"
        sim.dt = c.dt
        for p, v in zip(pos, vel, strict=True):
            sim.add(m=self.mass_particle, r=c.radius, x=p[0], y=p[1], z=p[2],
                    vx=v[0], vy=v[1], vz=v[2])
        return sim

    def _attach_physics(self) -> None:
        c = self.config
        sim = self.sim
        sim.exact_finish_time = 0
        self.hill = attach(sim, self.frequencies, c.integrator)
        from .contact import add_contacts

        self.contacts = add_contacts(sim, c.eps_n, t_contact=c.t_contact)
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

    # -- cadences ---------------------------------------------------------
    def _steps(self, seconds: float | None, default_orbits: float) -> int:
        """A cadence in steps, a whole multiple of the gravity refresh interval."""
        c = self.config
        s = seconds if seconds is not None else default_orbits * self.period
        k = c.gravity_every if c.gravity != "none" else 1
        return max(k, k * round(s / c.dt / k))

    @property
    def t_end(self) -> float:
        """Run length (s)."""
        c = self.config
        return c.t_end if c.t_end is not None else c.orbits * self.period

    # -- run --------------------------------------------------------------
    def run(self, output: str | os.PathLike | None = None, *, progress: bool = True,
            overwrite: bool = False) -> dict[str, Any]:
        """Run to ``t_end``, measuring, snapshotting and checkpointing on the way.

        Parameters
        ----------
        output : str or PathLike, optional
            HDF5 file of the run (see `ringplug.io`).  Without it nothing is written.
        progress : bool
            Show a tqdm progress bar (orbits done, rate, ETA, T_g, impacts).
        overwrite : bool
            Replace an existing ``output`` (otherwise an existing file is refused;
            use `Patch.resume` to continue it).

        Returns
        -------
        dict
            The steady-state summary (means and errors of every time-series quantity).
        """
        from tqdm.auto import tqdm

        from .diagnostics import block_average, steady_state

        if output is not None and os.path.exists(output) and not overwrite \
                and not self.history.timeseries:
            raise FileExistsError(f"{os.fspath(output)!r} exists; pass overwrite=True "
                                  "(--overwrite) or resume it (--resume)")
        c = self.config
        sim = self.sim
        n_out = self._steps(c.output_every, 0.25)
        # Snapshots and checkpoints fall on output times.
        n_snap = n_out * max(1, round(self._steps(c.snapshot_every, 5.0) / n_out))
        n_ckpt = n_out * max(1, round(self._steps(c.checkpoint_every, 5.0) / n_out))
        n_total = n_out * max(1, round(self.t_end / c.dt / n_out))  # whole output intervals
        ts = self.history.timeseries
        self.history.attrs.pop("error", None)  # of an earlier, resumed attempt
        if not ts:
            self._record(self.measure())
            self._snapshot()
            if output is not None:
                # A resumable file from the first step on: an error or a kill before the
                # first checkpoint still leaves a state to resume from.
                self.save(output)
        orbits = c.dt / self.period  # per step
        bar = tqdm(total=n_total * orbits, unit="orbit", disable=not progress, dynamic_ncols=True,
                   bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} orbits "
                              "[{elapsed}<{remaining}, {rate_fmt}{postfix}]")
        bar.update(sim.steps_done * orbits)
        try:
            while sim.steps_done < n_total:
                n = min(n_out - sim.steps_done % n_out, n_total - sim.steps_done)
                try:
                    sim.steps(n)
                except Exception as e:  # an error reported by the C code (RuntimeError)
                    raise self._stopped_by_error(output, e) from e
                if sim._status > 0:  # an error REBOUND's Python layer did not raise
                    raise self._stopped_by_error(
                        output, RuntimeError(f"REBOUND stopped with status {sim._status}"))
                m = self.measure()
                self._record(m)
                if sim.steps_done % n_snap == 0:
                    self._snapshot()
                bar.update(n * orbits)
                bar.set_postfix(T_g=f"{m['T_g']:.3g}", impacts=int(self.contacts.impacts))
                if output is not None and sim.steps_done % n_ckpt == 0:
                    self.save(output)
        except KeyboardInterrupt:
            # Between two steps calls the state is consistent: save it, then stop.
            if output is not None and sim.steps_done % self._gravity_k() == 0:
                self.save(output)
            raise
        finally:
            bar.close()
        summary = self._summary(steady_state, block_average)
        if output is not None:
            self.save(output, complete=True)
        return summary

    def _stopped_by_error(self, output: str | os.PathLike | None,
                          err: Exception) -> RuntimeError:
        """Save what an error leaves and say where it is.

        The C code stops the integration at a non-finite or runaway particle, an overlap
        larger than a radius, an unusable box, ... (`ringplug.attach`, `add_contacts`).
        The run file keeps its last checkpoint (resumable with `Patch.resume`) and gets
        the time series measured so far and the error (root attribute ``error``); the
        simulation as the error left it goes to ``<output>.failed.bin`` (load it with
        ``rebound.Simulation(path)`` after importing ringplug) for a post-mortem.
        """
        sim = self.sim
        where = f"t = {sim.t:.9g} s (step {sim.steps_done})"
        if output is None:
            return RuntimeError(f"the run stopped with an error at {where}: {err} "
                                "(no output file: nothing was saved)")
        failed = os.fspath(output) + ".failed.bin"
        notes = []
        try:
            sim.save_to_file(failed)
            notes.append(f"the state at the error is in {failed!r}")
        except Exception as e2:  # the state may be beyond saving
            notes.append(f"the state at the error could not be saved ({e2})")
        rec = self.history
        rec.attrs["error"] = f"{where}: {err}"
        if rec.checkpoint:
            # time series so far, with the checkpoint of the last save (resume truncates
            # the series to its time)
            io.write_run(output, rec)
            notes.append(f"the last checkpoint (t = {self._checkpoint_t:.9g} s) in "
                         f"{os.fspath(output)!r} resumes the run (Patch.resume)")
        return RuntimeError(f"the run stopped with an error at {where}: {err}; "
                            + "; ".join(notes))

    def _gravity_k(self) -> int:
        return self.config.gravity_every if self.config.gravity != "none" else 1

    def measure(self) -> dict[str, float]:
        """The diagnostics of the current state (`ringplug.diagnostics.snapshot`) plus
        the contact counters and the impact frequency since the last measurement.

        The collisional (``p_z_coll``, ``p_x_coll``) and streaming (``p_z_str``,
        ``p_x_str``, eq. C.6) pressures are time averages over every step since the
        last measurement: the contact force's sums and the streaming flux summed
        at every step in C (`ringplug.streaming`), with ``n_cross_z``/``n_cross_x`` the
        crossings they saw.  All are NaN at the first measurement (nothing summed).
        """
        from .diagnostics import Box, impact_frequency, particle_state, snapshot

        sim = self.sim
        state = particle_state(sim)
        box = Box.from_sim(sim)
        ring_width = "box" if self.config.box == "T1" else "w_r"
        acc = self.contacts.read_accumulators()
        d = snapshot(state, box, self.frequencies, G=sim.G,
                     contacts=acc if acc.samples else None, ring_width=ring_width,
                     self_gravity=self.gravity is not None,
                     gravity_cutoff=self.gravity_cutoff)
        flux = self.streaming.read_accumulators()
        if flux.steps:
            d.update(flux.pressures(state, box, ring_width=ring_width))
        else:
            d.update({"n_cross_z": math.nan, "n_cross_x": math.nan})
        d["p_z"] = d["p_z_coll"] + d["p_z_str"]
        d["p_x"] = d["p_x_coll"] + d["p_x_str"]
        impacts = self.contacts.impacts
        ts = self.history.timeseries
        if len(ts.get("t", ())):
            dt = sim.t - ts["t"][-1]
            d["omega_c"] = impact_frequency(impacts - int(ts["impacts"][-1]), sim.N, dt)
            d["omega_c_both"] = impact_frequency(impacts - int(ts["impacts"][-1]), sim.N, dt,
                                                 count="both")
        else:
            d["omega_c"] = d["omega_c_both"] = float("nan")
        d["impacts"] = float(impacts)
        d["overlapping"] = float(self.contacts.overlapping)
        d["max_overlap"] = float(self.contacts.max_overlap)
        d["Omega"] = self.frequencies.Omega
        return d

    def _record(self, m: dict[str, float]) -> None:
        ts = self.history.timeseries
        for k, v in m.items():
            ts[k] = np.append(ts.get(k, np.empty(0)), v)
        self.history.units.update({k: UNITS.get(k, "") for k in m})

    def _snapshot(self) -> None:
        from .diagnostics import particle_state

        st = particle_state(self.sim)
        snaps = self.history.snapshots
        snaps["t"] = np.append(snaps.get("t", np.empty(0)), self.sim.t)
        for q in ("x", "y", "z", "vx", "vy", "vz"):
            row = np.asarray(getattr(st, q))[None, :]
            snaps[q] = row if q not in snaps else np.vstack([snaps[q], row])

    def _summary(self, steady_state, block_average) -> dict[str, Any]:
        ts = self.history.timeseries
        t = ts["t"]
        if len(t) >= 16:  # what steady_state needs to test for trends
            ss = steady_state(t, ts["T_g"])
            steady, t0, reason = bool(ss.steady), ss.t_start, ss.reason
        else:
            steady, t0, reason = False, math.nan, f"only {len(t)} outputs, 16 needed"
        t0 = t0 if steady else math.nan
        summary: dict[str, Any] = {"t_steady": t0, "steady": steady, "steady_reason": reason}
        # Without a steady state the last half is averaged, and the summary says so.
        sel = t >= t0 if steady else np.arange(len(t)) >= len(t) // 2
        for k, v in ts.items():
            if k in _NOT_AVERAGED:
                continue
            x = np.asarray(v)[sel]
            x = x[np.isfinite(x)]
            if len(x) >= 4:
                mean, err = block_average(x)
            else:
                mean, err = math.nan, math.nan
            summary[f"{k}_mean"] = mean
            summary[f"{k}_err"] = err
        # Quantities with two accepted definitions carry both, each labelled.
        from .diagnostics import DEFINITIONS

        summary.update({f"{k}_definition": v for k, v in DEFINITIONS.items() if k in ts})
        self.history.summary = summary
        return summary

    # -- files ------------------------------------------------------------
    def save(self, path: str | os.PathLike, complete: bool = False) -> None:
        """Write the run file (time series, snapshots, summary, checkpoint) atomically."""
        rec = self.history
        rec.attrs.update(self._provenance())
        rec.attrs["complete"] = int(complete)
        rec.config = self.config.to_dict()
        with tempfile.TemporaryDirectory() as d:
            p = os.path.join(d, "sim.bin")
            self.sim.save_to_file(p)
            with open(p, "rb") as fh:
                rec.checkpoint["simulation"] = np.frombuffer(fh.read(), dtype=np.uint8)
        rec.checkpoint.update({f"contacts_{k}": v for k, v in self.contacts.get_state().items()})
        rec.checkpoint.update({f"streaming_{k}": v for k, v in self.streaming.get_state().items()})
        self._checkpoint_t = self.sim.t
        io.write_run(path, rec)

    def _provenance(self) -> dict[str, Any]:
        from . import __version__

        return {"ringplug_version": __version__, "rebound_version": rebound.__version__,
                "reboundx_version": reboundx.__version__, "seed": self.config.seed,
                "config_toml": self.config.to_toml()}

    @classmethod
    def resume(cls, path: str | os.PathLike) -> Patch:
        """Rebuild a patch from its run file's last checkpoint.

        Continuing it with ``run(path)`` gives the same result, bit for bit on the
        same machine, as a run that was never stopped.
        """
        rec = io.read_run(path)
        config = config_from_mapping({k: v for k, v in rec.config.items() if v is not None})
        with tempfile.TemporaryDirectory() as d:
            p = os.path.join(d, "sim.bin")
            with open(p, "wb") as fh:
                fh.write(rec.checkpoint["simulation"].tobytes())
            with warnings.catch_warnings():
                # REBOUND reminds that function pointers are not saved: the Patch
                # attaches the Hill terms, contacts and gravity again just below.
                warnings.filterwarnings("ignore", "You have to reset function pointers")
                sim = rebound.Simulation(p)
        patch = cls(config, _sim=sim)
        patch.contacts.set_state({k[len("contacts_"):]: v for k, v in rec.checkpoint.items()
                                  if k.startswith("contacts_")})
        streaming = {k[len("streaming_"):]: v for k, v in rec.checkpoint.items()
                     if k.startswith("streaming_")}
        if streaming:  # run files written before the flux was summed have none
            patch.streaming.set_state(streaming)
        n = int(np.searchsorted(rec.timeseries["t"], sim.t, side="right"))
        rec.timeseries = {k: v[:n] for k, v in rec.timeseries.items()}
        if "t" in rec.snapshots:
            ns = int(np.searchsorted(rec.snapshots["t"], sim.t, side="right"))
            rec.snapshots = {k: v[:ns] for k, v in rec.snapshots.items()}
        patch.history = rec
        patch._checkpoint_t = sim.t
        return patch

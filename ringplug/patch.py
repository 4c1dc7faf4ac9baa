"""A ring patch: configuration, T1/T2 initial conditions, and the run driver.

`Patch` holds a real ``rebound.Simulation`` (``patch.sim``) evolving under the
generalised Hill equations with spring-dashpot contacts and optional
self-gravity, and runs it with a progress bar, a time series of the paper's
Appendix C diagnostics, snapshots, checkpoints and one HDF5 file per run.
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import math
import os
import signal
import tempfile
import threading
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rebound
import scipy.constants
from scipy.spatial import cKDTree

from . import checks, io
from ._lib import reboundx  # loaded after ringplug's C library (see _lib.py)
from .body import Frequencies
from .hill import attach

__all__ = ["Interrupted", "Patch", "PatchConfig", "SizeWarning", "UNITS", "load_config"]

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


# Fields that must be finite and > 0, with their units; those in _OPTIONAL may be None.
_POSITIVE = (("mass", "kg"), ("density", "kg/m^3"), ("theta", ""), ("r_gc", "m"),
             ("radius", "m"), ("particle_density", "kg/m^3"), ("tau0", ""), ("dt", "s"),
             ("box_x", "m"), ("box_y", "m"), ("strip", "m"), ("z0", "m"), ("t_end", "s"),
             ("orbits", ""), ("output_every", "s"), ("snapshot_every", "s"),
             ("checkpoint_every", "s"), ("gravity_cutoff", "m"), ("t_contact", "s"))
_OPTIONAL = {"box_x", "box_y", "strip", "z0", "t_end", "output_every", "snapshot_every",
             "checkpoint_every", "gravity_cutoff", "t_contact"}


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
    contact_scheme : str
        How contacts enter a step (`ringplug.add_contacts`): "auto" (default: the
        exact pair-contact operator under ghill, the force otherwise), "exact" or
        "force" (ghill's scheme before the exact operator existed).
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
    contact_scheme: str = "auto"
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
        """Check every field and normalise it (numpy scalars to Python numbers).

        Raises
        ------
        TypeError
            A field of the wrong kind (``True`` or a string for a number, a float for
            an integer), naming it.
        ValueError
            A field outside its allowed range, naming it, its value and the range.
        """
        for name, unit in _POSITIVE:
            v = getattr(self, name)
            if v is not None or name not in _OPTIONAL:
                setattr(self, name, checks.positive(name, v, unit))
        if self.v_disp0 is not None:
            self.v_disp0 = checks.nonnegative("v_disp0", self.v_disp0, "m/s")
        self.opening_angle = checks.in_range("opening_angle", self.opening_angle, 0.0, 1.5,
                                             lo_open=True, unit="rad")
        if self.N is not None:
            self.N = checks.integer("N", self.N, 1)
        self.box = checks.one_of("box", self.box, ("T1", "T2"))
        self.contact_scheme = checks.one_of("contact_scheme", self.contact_scheme,
                                            ("auto", "exact", "force"))
        self.gravity = checks.one_of("gravity", self.gravity, ("none", "tree", "basic", "cutoff"))
        self.gravity_every = checks.integer("gravity_every", self.gravity_every, 1, 10**9)
        self.ghost_boxes = checks.integer("ghost_boxes", self.ghost_boxes, 0, 100)
        self.eps_n = checks.in_range("eps_n", self.eps_n, 0.0, 1.0, lo_open=True)
        if not isinstance(self.integrator, str):
            raise TypeError(f"integrator must be a string, got {checks.describe(self.integrator)}")
        for name in ("frequencies", "scaled_frequencies"):
            v = getattr(self, name)
            if v is not None:
                setattr(self, name, checks.finite_vector(name, v, 3))
        if self.frequencies is not None and self.scaled_frequencies is not None:
            raise ValueError("give frequencies or scaled_frequencies, not both")
        _config_body(self)  # the body keys: refused here, with their names, if unusable
        self.seed = checks.integer("seed", self.seed, 0, 2**63 - 1)
        if self.extra:
            raise ValueError(f"unknown configuration keys: {', '.join(sorted(self.extra))} "
                             "(see ringplug.PatchConfig for the allowed ones)")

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
                lines.append(f"{k} = {json.dumps(v)}")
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
    if not isinstance(data, dict):
        raise TypeError(f"a configuration must be a mapping of keys, got {checks.describe(data)}")
    flat: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, dict) and k in _FIELDS:
            raise TypeError(f"{k} must be a value, not a table ({checks.describe(v)})")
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
    """Read a TOML configuration file into a `PatchConfig`.

    Raises
    ------
    FileNotFoundError, IsADirectoryError, PermissionError
        ``path`` is missing, a directory or unreadable.
    ValueError, TypeError
        Not TOML, or a key unknown, of the wrong kind or out of range.
    """
    return config_from_mapping(checks.load_toml(path, "configuration file"))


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
                     rng: np.random.Generator, max_rounds: int = 10_000,
                     progress: bool = False) -> np.ndarray:
    """Random non-overlapping sphere centres, periodic in x and y (m).

    Random sequential addition in batches on a cell grid: the cells are smaller
    than d/√3 (d = 2 ``radius``), so a cell holds at most one centre and a
    candidate is compared with the centres of the few cells within d only.  A
    batch's candidates that overlap an accepted sphere (across the periodic faces),
    or an earlier candidate of the batch, are redrawn.  The work is O(n) (3e5
    spheres in about a second); when the grid would be far larger than n (a very
    thick or sparse layer) a k-d tree does the same job.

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
    max_rounds : int
        Batches drawn before giving up.
    progress : bool
        Show a progress bar when placing takes longer than a second.

    Raises
    ------
    ValueError
        The spheres could not be placed (the layer is too full).
    """
    from tqdm.auto import tqdm

    d = 2.0 * radius
    side = d / math.sqrt(3.0) * (1.0 - 1e-9)
    nx, ny = max(1, math.ceil(lx / side)), max(1, math.ceil(ly / side))
    nz = max(1, math.ceil(2.0 * z0 / side))
    reach = (math.ceil(d / (lx / nx)), math.ceil(d / (ly / ny)), math.ceil(d / (2.0 * z0 / nz)))
    if nx * ny * (nz + 2 * reach[2]) > max(64 * n, 1 << 22):
        return _random_positions_kdtree(n, radius, lx, ly, x_range, z0, rng, max_rounds)
    sx, sy, sz = lx / nx, ly / ny, 2.0 * z0 / nz
    pad = reach[2]
    grid = np.full((nx, ny, nz + 2 * pad), -1, dtype=np.int64)
    # cell offsets whose cells can hold a centre closer than d to one in the middle cell
    def gap2(o: tuple[int, int, int]) -> float:  # squared distance between the cells
        return ((max(abs(o[0]) - 1, 0) * sx) ** 2 + (max(abs(o[1]) - 1, 0) * sy) ** 2
                + (max(abs(o[2]) - 1, 0) * sz) ** 2)

    # offsets of the cells that can hold a centre closer than d to one in the middle
    # cell, nearest first (where a rejected candidate is most likely rejected)
    offsets = sorted(((i, j, k) for i in range(-reach[0], reach[0] + 1)
                      for j in range(-reach[1], reach[1] + 1)
                      for k in range(-reach[2], reach[2] + 1)
                      if (i, j, k) != (0, 0, 0)), key=lambda o: (gap2(o), o))
    offsets = [o for o in offsets if gap2(o) < d * d]
    acc = np.empty((n, 3))
    n_acc = 0
    rate = 1.0  # acceptance fraction of the last batch
    bar = tqdm(total=n, desc="placing particles", unit="particle", delay=1.0,
               disable=not progress, leave=False)
    try:
        for _ in range(max_rounds):
            need = n - n_acc
            if need == 0:
                return acc
            m = int(min(max(need / max(rate, 1e-3), 1024), 4 * n + 1024))
            c = np.column_stack([rng.uniform(-x_range / 2, x_range / 2, m),
                                 rng.uniform(-ly / 2, ly / 2, m),
                                 rng.uniform(-z0, z0, m)])
            ix = np.minimum((np.mod(c[:, 0], lx) / sx).astype(np.int64), nx - 1)
            iy = np.minimum((np.mod(c[:, 1], ly) / sy).astype(np.int64), ny - 1)
            iz = np.minimum(((c[:, 2] + z0) / sz).astype(np.int64), nz - 1) + pad
            # a cell holds one centre: drop candidates in occupied cells, and all but the
            # first candidate of a cell
            flat = (ix * ny + iy) * grid.shape[2] + iz
            free = grid.ravel()[flat] < 0
            _, first = np.unique(flat[free], return_index=True)
            keep = np.flatnonzero(free)[np.sort(first)]
            c, ix, iy, iz = c[keep], ix[keep], iy[keep], iz[keep]
            ids = n_acc + np.arange(len(c))
            grid[ix, iy, iz] = ids
            allp = np.concatenate([acc[:n_acc], c])
            ok = np.ones(len(c), dtype=bool)
            live = np.arange(len(c))  # candidates not yet rejected (compacted now and then)
            lx_, ly_, lz_, lid = ix, iy, iz, ids
            for i, j, k in offsets:
                nb = grid[(lx_ + i) % nx, (ly_ + j) % ny, lz_ + k]
                # accepted spheres and earlier candidates of this batch win
                hit = (nb >= 0) & (nb < lid)
                if not hit.any():
                    continue
                h = live[hit]
                delta = c[h] - allp[nb[hit]]
                delta[:, 0] -= lx * np.round(delta[:, 0] / lx)
                delta[:, 1] -= ly * np.round(delta[:, 1] / ly)
                ok[h[np.einsum("ij,ij->i", delta, delta) < d * d]] = False
                still = ok[live]
                if 4 * np.count_nonzero(~still) > len(live):
                    live = live[still]
                    if len(live) == 0:
                        break
                    lx_, ly_, lz_, lid = ix[live], iy[live], iz[live], ids[live]
            good = np.flatnonzero(ok)[:need]
            grid[ix, iy, iz] = -1
            new = n_acc + np.arange(len(good))
            grid[ix[good], iy[good], iz[good]] = new
            acc[n_acc:n_acc + len(good)] = c[good]
            n_acc += len(good)
            rate = max(len(good) / m, 1e-6)
            bar.update(len(good))
    finally:
        bar.close()
    if n_acc == n:
        return acc
    raise ValueError(f"could not place {n} non-overlapping particles of radius {radius} m in "
                     f"a {x_range} x {ly} x {2 * z0} m layer ({n_acc} placed): lower tau0/N "
                     "or raise z0")


def _random_positions_kdtree(n: int, radius: float, lx: float, ly: float, x_range: float,
                             z0: float, rng: np.random.Generator,
                             max_rounds: int) -> np.ndarray:
    """`random_positions` for sparse layers, where a cell grid would be too large."""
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


class Interrupted(KeyboardInterrupt):
    """A run stopped by SIGINT or SIGTERM after writing its checkpoint.

    Attributes
    ----------
    signum : int
        The signal (``signal.SIGINT`` or ``signal.SIGTERM``).
    output : str or None
        The run file holding the checkpoint.
    """

    def __init__(self, signum: int, output: str | None) -> None:
        super().__init__(f"stopped by signal {signum}")
        self.signum = signum
        self.output = output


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


# Resource guards (Patch._check_size).  Random sequential addition of spheres jams
# at a volume fraction of ~0.38; close to it placing slows without bound.
_MAX_FILL = 0.25
_MAX_ROOT_BOXES = 10_000
# Measured: RSS of a set-up patch per particle (REBOUND particle, contact grid and
# memory, diagnostics work arrays), and the CPU time per particle-step of a
# non-gravitating T1 run (benchmarks/BENCHMARKS.md: 1432 particles, 1e7 steps in
# 8.8 minutes = 3.7e-8 s, rounded up for slower machines).
_BYTES_PER_PARTICLE = 2000.0
_SECONDS_PER_PARTICLE_STEP = 5.0e-8
_WARN_CPU_SECONDS = 24 * 3600.0
_MAX_CPU_SECONDS = 10 * 3.15e7


class SizeWarning(UserWarning):
    """A run estimated to need more than a CPU day or half the available memory.

    (Not a ResourceWarning: Python hides those by default.)"""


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


# What Patch.resume lets a resumed run change: its length only.
_RESUME_MAY_CHANGE = {"orbits", "t_end"}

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
                 progress: bool = True, **overrides: Any) -> None:
        if config is None:
            config = config_from_mapping(overrides)
        elif isinstance(config, dict):
            config = config_from_mapping({**config, **overrides})
        elif not isinstance(config, PatchConfig):
            raise TypeError(f"config must be a PatchConfig or a dict, got "
                            f"{checks.describe(config)}")
        elif overrides:
            config = config_from_mapping({**config.to_dict(), **overrides})
        else:
            config.validate()
        self.config = config
        self._progress = progress
        self.frequencies = self._frequencies()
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
        if config.gravity != "none" and 2.0 * self.gravity_cutoff > min(self.lx, self.ly):
            raise ValueError(
                f"gravity_cutoff = {self.gravity_cutoff:g} m is larger than half the box "
                f"({self.lx:g} x {self.ly:g} m): the cut-off gravity and the gravitational "
                "stress take each pair through its nearest periodic image only, so "
                f"gravity_cutoff must be <= {0.5 * min(self.lx, self.ly):g} m")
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
        if _sim is None:
            self._check_size()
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
        if lx / ly > _MAX_ROOT_BOXES:
            raise ValueError(f"box_x / box_y = {lx / ly:.3g} root boxes; at most "
                             f"{_MAX_ROOT_BOXES}")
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

    def _estimate(self) -> dict[str, float]:
        """Rough resources of the run: memory (bytes), CPU time (s), steps, layer fill."""
        c = self.config
        n = self.n_particles
        z0 = c.z0 if c.z0 is not None else 5.0 * c.radius
        fill = n * (4.0 / 3.0) * math.pi * c.radius**3 / (self.strip * self.ly
                                                            * 2.0 * (z0 + c.radius))
        steps = self.t_end / c.dt
        out_every = c.output_every if c.output_every is not None else 0.25 * self.period
        snap_every = c.snapshot_every if c.snapshot_every is not None else 5.0 * self.period
        n_out = self.t_end / max(out_every, c.dt) + 2
        n_snap = self.t_end / max(snap_every, out_every, c.dt) + 2
        memory = (n * (_BYTES_PER_PARTICLE + 48.0 * n_snap) + n_out * 8.0 * len(UNITS) * 2
                  + 3.0e8)  # + the interpreter, numpy, REBOUND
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
        return self.frequencies.period

    def _initial_simulation(self) -> rebound.Simulation:
        c = self.config
        f = self.frequencies
        rng = np.random.default_rng(c.seed)
        z0 = c.z0 if c.z0 is not None else 5.0 * c.radius
        pos = random_positions(self.n_particles, c.radius, self.lx, self.ly, self.strip, z0, rng,
                               progress=self._progress)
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
        # Add blank particles, then set every field from arrays: sim.add per particle
        # costs ~9 us in Python (9 s for a million), this ~1 us.
        blank = rebound.Particle()
        add = rebound.clibrebound.reb_simulation_add
        for _ in range(len(pos)):
            add(ctypes.byref(sim), blank)
        n = len(pos)
        sim.set_serialized_particle_data(
            xyz=np.ascontiguousarray(pos), vxvyvz=np.ascontiguousarray(vel),
            m=np.full(n, self.mass_particle), r=np.full(n, float(c.radius)))
        return sim

    def _attach_physics(self) -> None:
        c = self.config
        sim = self.sim
        sim.exact_finish_time = 0
        self.hill = attach(sim, self.frequencies, c.integrator)
        from .contact import add_contacts

        self.contacts = add_contacts(sim, c.eps_n, t_contact=c.t_contact,
                                     scheme=c.contact_scheme)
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

    def _n_total(self) -> int:
        """Steps of the whole run: t_end rounded to whole output intervals."""
        n_out = self._steps(self.config.output_every, 0.25)
        return n_out * max(1, round(self.t_end / self.config.dt / n_out))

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
            The steady-state summary (means and errors of every time-series quantity).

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
            The C code stopped the integration (see `_stopped_by_error`).
        """
        self.config.validate()  # fields may have been changed since construction
        if output is None:
            return self._run(None, progress)
        resuming = bool(self.history.timeseries)
        out = checks.output_file(output, overwrite=overwrite or resuming, what="run file")
        with io.writer_lock(out):
            if os.path.exists(out) and not (overwrite or resuming):  # raced into existence
                raise FileExistsError(f"{out!r} exists; pass overwrite=True (--overwrite) "
                                      "or resume it (--resume)")
            return self._run(out, progress)

    def _run(self, output: str | None, progress: bool) -> dict[str, Any]:
        from tqdm.auto import tqdm

        from .diagnostics import block_average, steady_state

        c = self.config
        sim = self.sim
        n_out = self._steps(c.output_every, 0.25)
        # Snapshots and checkpoints fall on output times.
        n_snap = n_out * max(1, round(self._steps(c.snapshot_every, 5.0) / n_out))
        n_ckpt = n_out * max(1, round(self._steps(c.checkpoint_every, 5.0) / n_out))
        n_total = self._n_total()
        if n_total < sim.steps_done:
            raise ValueError(f"the run ends at t_end = {self.t_end:.9g} s, before its "
                             f"checkpoint at t = {sim.t:.9g} s: resume may only extend a run")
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
        stop = _StopSignals()
        try:
            with stop:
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
                    if output is not None and (sim.steps_done % n_ckpt == 0 or stop.signum):
                        self.save(output)
                    if stop.signum:
                        raise Interrupted(stop.signum, output)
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
        # What the step does to isolated impacts (measured by add_contacts).
        eff = self.contacts.effective
        summary["contact_scheme"] = self.contacts.scheme
        summary["eps_effective"] = eff.eps_mean if eff else math.nan
        summary["eps_effective_spread"] = eff.eps_spread if eff else math.nan
        summary["t_contact_effective"] = eff.duration_mean if eff else math.nan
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
        try:
            io.write_run(path, rec)
        except (OSError, RuntimeError) as exc:  # h5py raises either for a failed write
            if isinstance(exc, io.RunFileBusy):
                raise
            before = (f"the previous checkpoint (t = {self._checkpoint_t:.9g} s) in "
                      f"{os.fspath(path)!r} is intact and resumes the run"
                      if math.isfinite(self._checkpoint_t) else "nothing was written")
            reason = getattr(exc, "strerror", None) or " ".join(str(exc).split())
            raise OSError(getattr(exc, "errno", None),
                          f"cannot write the checkpoint at t = {self.sim.t:.9g} s to "
                          f"{os.fspath(path)!r}: {reason}; {before}") from exc
        self._checkpoint_t = self.sim.t

    def _provenance(self) -> dict[str, Any]:
        from . import __version__

        return {"ringplug_version": __version__, "rebound_version": rebound.__version__,
                "reboundx_version": reboundx.__version__, "seed": self.config.seed,
                "config_toml": self.config.to_toml()}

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
        no longer matches its checksum (`ringplug.io`).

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
        patch = cls(stored, _sim=sim)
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
        n = int(np.searchsorted(rec.timeseries["t"], sim.t, side="right"))
        rec.timeseries = {k: v[:n] for k, v in rec.timeseries.items()}
        if "t" in rec.snapshots:
            ns = int(np.searchsorted(rec.snapshots["t"], sim.t, side="right"))
            rec.snapshots = {k: v[:ns] for k, v in rec.snapshots.items()}
        patch.history = rec
        patch._checkpoint_t = sim.t
        if patch._n_total() < sim.steps_done:
            raise ValueError(f"the run would end at t_end = {patch.t_end:.9g} s "
                             f"({patch.t_end / patch.period:.6g} orbits), before its "
                             f"checkpoint at t = {sim.t:.9g} s "
                             f"({sim.t / patch.period:.6g} orbits): a resumed run can only "
                             "be extended")
        return patch

"""The configuration of a ring-patch run: `PatchConfig`, its TOML loader and the body it names.

Every key is in SI units; `PatchConfig.validate` refuses a bad one with its name and
allowed range.  `ringplug.patch.Patch` builds the simulation from it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import checks

__all__ = ["PatchConfig", "config_body", "config_frequencies", "config_from_mapping",
           "load_config"]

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
        Distance of the patch's guiding centre from the body's centre (m); default
        1e8 m (Saturn's B ring), with a ``preset`` that preset's ring radius
        (``ringplug.PRESETS[name].ring_radius``: Chariklo's ring C1R at 390.6 km).
        Beyond `FAR_RADII` body radii a warning says it is far outside any ring.
    frequencies, scaled_frequencies : list of 3 floats or None
        See above.
    preset : str or None
        Name of a body in `ringplug.PRESETS`.
    GM, R, J : float, float, list of float, or None
        Gravitational parameter (m³/s²), reference radius (m) and even zonal harmonics
        J2, J4, ... (dimensionless) of a `ringplug.Multipole` body.
    radius, particle_density : float
        Particle radius (m) and internal density (kg/m³).  With ``size_distribution``
        ``radius`` is only the length unit of the defaults given in radii below (box,
        layer, initial dispersion, gravity cut-off).
    size_distribution : dict or None
        ``{q = 3.0, r_min = 0.5, r_max = 5.0}``: radii drawn from dN/dr ∝ r^(−q) between
        r_min and r_max (m) with the run's seed (`ringplug.particles`); None: every
        particle has ``radius``.  ``tau0`` then counts the distribution's mean
        cross-section, N = τ0 · area / (π ⟨r²⟩).  docs/particles.md.
    N, tau0 : int or None, float
        Number of particles, or the initial optical depth of the filled region
        (used when ``N`` is None): N = τ0 · area / (π r²).  Give one of them: a
        file, a dict or `ringplug.Patch`'s keywords with both are refused (so are
        ``t_end`` and ``orbits`` together); a keyword replaces the other of the
        config it overrides (``Patch({"N": 100}, tau0=0.2)`` fills to τ0 = 0.2).
        A `PatchConfig` always holds a tau0 (default 0.05), so in one built with
        N, and in its whole ``to_dict()``, N replaces it.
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
    eps_n, t_contact : float or "bridges", float or None
        Normal restitution coefficient and contact duration (s; None: the contact
        module's default).  ``eps_n = "bridges"``: the velocity-dependent law
        ε(v_n) = min(1, (v_n/eps_v_c)^(−eps_p)) of Bridges et al. (1984).
    eps_v_c, eps_p : float
        The law's scale speed (m/s, default 7.7e-5 = 0.0077 cm/s) and exponent (default
        0.234); used only with ``eps_n = "bridges"``.
    friction, eps_t : float
        Coulomb friction coefficient μ of a tangential spring-dashpot (0, the default:
        smooth spheres, no spins) and the tangential restitution of a sticking contact in
        (0, 1] (default 0.5).  With friction ringplug integrates particle spins; it needs
        the ghill integrator and the force contact scheme ("auto" chooses it).
    contact_scheme : str
        How contacts enter a step (`ringplug.add_contacts`): "auto" (default: the
        exact pair-contact operator under ghill, the force otherwise), "exact" or
        "force" (ghill's scheme before the exact operator existed).
    integrator : str
        "ghill" (default), "rk4", or a REBOUND integrator name; "ias15" and "bs"
        take the step ``dt`` too (IAS15 in its fixed-step mode, BS with ``dt`` as
        its largest step): an adaptive step grows past a contact between impacts.
        Read without regard to case, as REBOUND reads its names ("BS" is "bs").
    dt : float
        Time step (s).
    t_end : float or None
        Run length (s); default ``orbits`` orbital periods.
    orbits : float
        Run length in orbital periods when ``t_end`` is None.
    output_every, snapshot_every, checkpoint_every : float or None
        Cadences (s) of the time series, snapshots and checkpoints; defaults: 1/4 orbit,
        5 orbits, 5 orbits.  Rounded to whole multiples of the gravity refresh interval;
        snapshots and checkpoints then to whole output intervals (they fall on output
        times).  A snapshot is every particle's position, velocity, radius, mass and id
        (the frames of ``ringplug movie``: for a smooth movie of wakes forming, set
        ``snapshot_every`` to the output interval or a few of them, at 9 x 8 bytes per
        particle per frame before compression).
    seed : int
        Seed of the initial conditions.
    sort_every : int
        Steps between re-sorts of the particles along the contact grid (cache order,
        `ringplug.Patch.sort`); 0: never; -1 (default): 500 from N = 10,000 on (where the
        particles outgrow the caches), else never.  It changes the order of
        floating-point sums, so it is part of what fixes a run's bits; particle
        identities are kept (``Patch.ids``, the snapshots' ``id``).
    threads : int
        Threads of the C loops (`ringplug.set_threads`); 0: ``OMP_NUM_THREADS`` if set,
        else 1.  Results do not depend on it; a resumed run may change it.
    """

    mass: float = SATURN_MASS
    density: float = SATURN_DENSITY
    theta: float = 1.0
    r_gc: float = None  # type: ignore[assignment]  # set by validate: see r_gc above
    frequencies: list[float] | None = None
    scaled_frequencies: list[float] | None = None
    preset: str | None = None
    GM: float | None = None
    R: float | None = None
    J: list[float] | None = None
    radius: float = 1.0
    size_distribution: dict[str, float] | None = None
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
    eps_n: float | str = 0.1
    eps_v_c: float = 7.7e-5
    eps_p: float = 0.234
    friction: float = 0.0
    eps_t: float = 0.5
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
    sort_every: int = -1
    threads: int = 0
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
        if self.r_gc is None:
            self.r_gc = default_r_gc(self.preset)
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
        from .contact import check_restitution_law

        self.eps_n, self.eps_v_c, self.eps_p = check_restitution_law(self.eps_n, self.eps_v_c,
                                                                     self.eps_p)
        self.friction = checks.nonnegative("friction", self.friction)
        if not math.isfinite(self.friction):
            raise ValueError(f"friction must be finite and >= 0, got {self.friction!r}")
        self.eps_t = checks.in_range("eps_t", self.eps_t, 0.0, 1.0, lo_open=True)
        if not isinstance(self.integrator, str):
            raise TypeError(f"integrator must be a string, got {checks.describe(self.integrator)}")
        self.integrator = self.integrator.lower()   # as REBOUND reads its names ("BS" = "bs")
        if self.friction > 0.0:
            if self.integrator != "ghill":
                raise ValueError(f"friction > 0 needs integrator = 'ghill' (spins are "
                                 f"integrated in its kick), got {self.integrator!r}")
            if self.contact_scheme == "exact":
                raise ValueError("friction > 0 needs contact_scheme = 'force' or 'auto': the "
                                 "exact pair operator is exact for the normal motion only")
        if self.size_distribution is not None:
            from .particles import SizeDistribution

            self.size_distribution = SizeDistribution.from_mapping(
                self.size_distribution).to_dict()
        for name in ("frequencies", "scaled_frequencies"):
            v = getattr(self, name)
            if v is not None:
                setattr(self, name, checks.finite_vector(name, v, 3))
        if self.frequencies is not None and self.scaled_frequencies is not None:
            raise ValueError("give frequencies or scaled_frequencies, not both")
        config_body(self)  # the body keys: refused here, with their names, if unusable
        self.seed = checks.integer("seed", self.seed, 0, 2**63 - 1)
        self.threads = checks.integer("threads", self.threads, 0, 1024)
        self.sort_every = checks.integer("sort_every", self.sort_every, -1, 10**9)
        if self.extra:
            raise ValueError(f"unknown configuration keys: "
                             f"{checks.unknown_names(self.extra, _FIELDS)} "
                             "(see ringplug.PatchConfig for the allowed ones)")

    def to_dict(self) -> dict[str, Any]:
        """The configuration as a plain dict (None for unset optional keys)."""
        d = dataclasses.asdict(self)
        d.pop("extra")
        return d

    def to_toml(self) -> str:
        """The configuration as TOML text (unset optional keys are omitted)."""
        lines = []
        d = self.to_dict()
        for k, v in d.items():
            if v is None:
                continue
            if (k == "orbits" and d["t_end"] is not None) or (k == "tau0" and d["N"] is not None):
                continue  # replaced by t_end (N): a file gives one of the pair
            if k in _SPHEROID_KEYS and any(d[b] is not None for b in _BODY_KEYS):
                continue  # unused (at their defaults: config_body refuses others)
            if isinstance(v, str):
                lines.append(f"{k} = {json.dumps(v)}")
            elif isinstance(v, bool):
                lines.append(f"{k} = {'true' if v else 'false'}")
            elif isinstance(v, dict):
                lines.append(f"{k} = {{{', '.join(f'{a} = {float(b)!r}' for a, b in v.items())}}}")
            elif isinstance(v, list):
                lines.append(f"{k} = [{', '.join(repr(float(x)) for x in v)}]")
            else:
                lines.append(f"{k} = {v!r}")
        return "\n".join(lines) + "\n"


DEFAULT_R_GC = 1.0e8  # m: Saturn's B ring, the paper's distance
#: Body radii beyond which r_gc is far outside any ring region: the farthest dense ring
#: known, Quaoar's Q1R (Morgado et al. 2023, Nature 614, 239), lies at about 7.4 of
#: Quaoar's radii, more than twice its Roche limit; 20 radii leave a margin of almost three.
FAR_RADII = 20.0


def default_r_gc(preset: str | None) -> float:
    """The default ``r_gc`` (m): the preset's ring radius, or `DEFAULT_R_GC`."""
    if preset is None:
        return DEFAULT_R_GC
    from .multipole import PRESETS
    from .multipole import preset as build

    build(preset)  # an unknown name: refused, listing the known ones
    return PRESETS[preset.lower()].ring_radius


def warn_if_far(body: Any, r_gc: float, preset: str | None, steps_per_orbit: float) -> None:
    """Warn when ``r_gc`` (m) lies beyond `FAR_RADII` radii of ``body`` (its mean
    radius, or for a multipole without one its reference radius)."""
    radius = getattr(body, "effective_radius", None) or getattr(body, "mean_radius", None) \
        or getattr(body, "R", None)
    if radius is None or not r_gc > FAR_RADII * radius:
        return
    import warnings

    where = (f"; {preset}'s rings are at r_gc = {default_r_gc(preset):.4g} m, the default "
             "with this preset" if preset is not None else "")
    warnings.warn(f"r_gc = {r_gc:.4g} m is {r_gc / radius:.3g} body radii (of "
                  f"{radius:.4g} m) from the centre, far outside any ring region (known "
                  f"dense rings lie within 8 radii; warned beyond {FAR_RADII:g}): an orbit "
                  f"takes {steps_per_orbit:.3g} steps there{where}", stacklevel=5)


_FIELDS = {f.name for f in dataclasses.fields(PatchConfig)} - {"extra"}
_TABLE_FIELDS = {"size_distribution"}  # keys whose value is itself a table


def config_from_mapping(data: dict[str, Any]) -> PatchConfig:
    """Build a `PatchConfig` from a (possibly sectioned) mapping.

    Tables such as ``[body]``, ``[particles]``, ``[run]`` only group keys: their
    contents are merged into one flat set of keys.  Unknown keys are an error.
    """
    flat = _flatten(data)
    known = {k: v for k, v in flat.items() if k in _FIELDS}
    extra = {k: v for k, v in flat.items() if k not in _FIELDS}
    return PatchConfig(**known, extra=extra)


def _flatten(data: dict[str, Any]) -> dict[str, Any]:
    """The keys of a (possibly sectioned) mapping in one flat dict."""
    if not isinstance(data, dict):
        raise TypeError(f"a configuration must be a mapping of keys, got {checks.describe(data)}")
    flat: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, dict) and k in _FIELDS and k not in _TABLE_FIELDS:
            raise TypeError(f"{k} must be a value, not a table ({checks.describe(v)})")
        if isinstance(v, dict) and k not in _TABLE_FIELDS:
            for k2, v2 in v.items():
                if k2 in flat:
                    raise ValueError(f"configuration key {k2!r} given twice")
                flat[k2] = v2
        else:
            if k in flat:
                raise ValueError(f"configuration key {k!r} given twice")
            flat[k] = v
    return flat


# Keys of which a file may give one only: the second is a default the first replaces.
ALTERNATIVES = (("t_end", "orbits", "the run length"), ("N", "tau0", "the particle number"))


def refuse_alternatives(keys: Any, where: str) -> None:
    """Refuse a set of explicitly given keys holding both of an `ALTERNATIVES` pair
    (in a file one would silently win), or a body clash (`refuse_body_clash`)."""
    keys = set(keys)
    refuse_pairs(keys, where)
    refuse_body_clash(keys, where)


def refuse_pairs(keys: Any, where: str) -> None:
    """Refuse a set of explicitly given keys holding both of an `ALTERNATIVES` pair."""
    keys = set(keys)
    for a, b, what in ALTERNATIVES:
        if a in keys and b in keys:
            raise ValueError(f"{where} gives both {a} and {b}: give {what} one way "
                             f"({a} replaces {b})")


def merge_overrides(base: dict[str, Any], overrides: dict[str, Any],
                    where: str) -> dict[str, Any]:
    """The keys of ``base`` (possibly sectioned) with ``overrides`` on top.

    ``overrides`` giving both keys of an `ALTERNATIVES` pair is refused (one would be
    ignored); one key of a pair in ``overrides`` replaces the other of ``base``
    (``Patch(config, tau0=0.3)`` sets the particle number by tau0 even where the
    config gives N).
    """
    given = given_keys(overrides, set_only=True)   # None: not given
    refuse_pairs(given, where)   # the caller refuses body clashes
    merged = {**_flatten(base), **overrides}
    for a, b, _ in ALTERNATIVES:
        for key, other in ((a, b), (b, a)):
            if key in given and other not in overrides:
                merged.pop(other, None)
    return merged


def refuse_body_clash(keys: Any, where: str) -> None:
    """Refuse explicitly given spheroid keys (mass, density, theta) beside keys that
    define the body or the ring's frequencies otherwise (frequencies, preset, GM, R, J):
    they would be ignored.  `config_body` sees only values, so it refuses them only
    when they differ from the default.  Not refused in a whole configuration as ringplug
    wrote it before it left them out (`_written_whole`)."""
    keys = set(keys)
    spheroid = [k for k in _SPHEROID_KEYS if k in keys]
    others = [k for k in _BODY_KEYS if k in keys]
    if spheroid and others and not _written_whole(keys):
        raise ValueError(f"{where} gives {', '.join(others)}, which define"
                         f"{'s' if len(others) == 1 else ''} the central body or the ring's "
                         f"frequencies, so {', '.join(spheroid)} would be ignored: drop "
                         f"{'it' if len(spheroid) == 1 else 'them'}, or drop "
                         f"{', '.join(others)}")


_SPHEROID_KEYS = ("mass", "density", "theta")
_BODY_KEYS = ("frequencies", "preset", "GM", "R", "J")


def _written_whole(keys: set[str]) -> bool:
    """Whether ``keys`` are a whole configuration as `PatchConfig.to_toml` wrote it up to
    2026-12-17 (every key with a default, mass, density and theta among them, also
    beside frequencies or a preset): there those three are the defaults ringplug wrote,
    not a choice of the user's; `config_body` still refuses them off their defaults."""
    fields = PatchConfig.__dataclass_fields__
    always = {k for k, f in fields.items()
              if k not in ("extra", "orbits", "tau0") and f.default is not None
              and f.default is not dataclasses.MISSING}
    return (always <= keys and bool(keys & {"t_end", "orbits"})
            and bool(keys & {"N", "tau0"}))


def whole_config(data: dict[str, Any]) -> bool:
    """Whether ``data`` holds every field of `PatchConfig` (``PatchConfig.to_dict()``):
    there N and tau0, t_end and orbits are all present, the first of each pair, if set,
    replacing the second, as in `PatchConfig` itself."""
    return set(PatchConfig.__dataclass_fields__) - {"extra"} <= given_keys(data)


def given_keys(data: dict[str, Any], *, set_only: bool = False) -> set[str]:
    """The configuration keys a (possibly sectioned) mapping gives (``set_only``: those
    whose value is not None, as in ``PatchConfig.to_dict()``, which holds every key)."""
    return {k for k, v in _flatten(data).items() if not (set_only and v is None)}


def load_config(path: str | os.PathLike) -> PatchConfig:
    """Read a TOML configuration file into a `PatchConfig`.

    Raises
    ------
    FileNotFoundError, IsADirectoryError, PermissionError
        ``path`` is missing, a directory or unreadable.
    ValueError, TypeError
        Not TOML, or a key unknown, of the wrong kind or out of range, or both keys of
        an `ALTERNATIVES` pair (t_end and orbits, N and tau0).
    """
    data = checks.load_toml(path, "configuration file")
    config = config_from_mapping(data)  # each value's own error first
    refuse_alternatives(given_keys(data), "the configuration file")
    return config


def config_body(c: PatchConfig) -> Any:
    """The central body the config's keys describe (None for ``frequencies``)."""
    from .body import Spheroid
    from .multipole import Multipole, preset

    multipole = {k: getattr(c, k) for k in ("GM", "R", "J") if getattr(c, k) is not None}
    spheroid = [k for k in ("mass", "density", "theta")
                if getattr(c, k) != PatchConfig.__dataclass_fields__[k].default]
    if c.preset is None and not multipole:
        if c.frequencies is not None and spheroid:
            # a theta scan over runs that all use the given frequencies would be
            # identical runs under different names
            raise ValueError("frequencies = [Omega, kappa, nu] set the ring's frequencies "
                             f"directly, so {', '.join(spheroid)} would be ignored: drop "
                             f"{'it' if len(spheroid) == 1 else 'them'}, or drop frequencies")
        return None if c.frequencies is not None else Spheroid(
            mass=c.mass, density=c.density, theta=c.theta)
    what = f"preset = {c.preset!r}" if c.preset is not None else "GM, R, J"
    clash = list(spheroid)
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



def config_frequencies(c: PatchConfig, body: Any = None) -> Any:
    """Ω, κ, ν (a `ringplug.Frequencies`) at ``r_gc`` that the configuration describes.

    ``body`` is `config_body` of ``c``, if already built.
    """
    from .body import Frequencies

    if c.frequencies is not None:
        config_body(c)  # refuses spheroid keys given beside the frequencies
        f = Frequencies(*map(float, c.frequencies))
        # typed by hand, like scaled ones (Frequencies.from_scaled warns for those);
        # rtol 1e-2: frequencies typed with 3 significant digits pass
        f._warn_unless_laplace(1e-2, "frequencies = [Omega, kappa, nu]: ", stacklevel=5)
        return f
    body = body if body is not None else config_body(c)
    if c.scaled_frequencies is not None:
        sphere = body.equivalent_sphere()
        check_outside(sphere, c.r_gc, "r_gc")
        ref = sphere.frequencies(c.r_gc)
        ks, os_, ns = map(float, c.scaled_frequencies)
        return Frequencies.from_scaled(ks, os_, ns, ref)
    check_outside(body, c.r_gc, "r_gc")
    return body.frequencies(c.r_gc)


def check_outside(body: Any, r: Any, key: str) -> None:
    """Refuse ring radii ``r`` (m) on or inside ``body`` (a spheroid's equatorial
    radius a_r, a multipole's reference radius R), naming ``key``, the key or option
    the user gave them with.

    Raises
    ------
    ValueError
        One line: the key, the limit and the first offending radius, rounded.
    """
    from .body import Spheroid

    if isinstance(body, Spheroid):
        limit, what, why = body.a_r, "a_r", "the body's equatorial radius: a ring lies outside it"
    else:
        limit, what, why = body.R, "R", ("the reference radius: the harmonic series "
                                         "describes the field outside that sphere")
    inside = [float(x) for x in np.atleast_1d(np.asarray(r, dtype=float)) if not x > limit]
    if inside:
        raise ValueError(f"{key} must be > {what} = {checks.short(limit)} m ({why}), "
                         f"got {key} = {checks.short(inside[0])} m")

"""The ``ringplug`` command line: one subcommand per task.

Each subcommand is one ``_add_<name>(sub)`` function that registers its parser and
sets ``func`` to the function that runs it; `_SUBCOMMANDS` lists them.  To add one
(``run``, ``show``, ``plot``, ``sweep`` ...), write its ``_add_<name>`` and append
it to `_SUBCOMMANDS`.  Physics stays in the library modules; this file only turns
arguments into calls and results into tables, JSON and figures.

Units are SI throughout (m, kg, kg/m³, rad/s).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import re
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np

from . import __version__, checks
from .body import Spheroid, shear_rate, xi_of
from .config import check_outside
from .multipole import PRESETS, Multipole, preset

if TYPE_CHECKING:
    from .patch import Patch

# The paper's θ range (Tables 1-2), used for figures when no --theta-range is given.
_PAPER_THETA = (0.4, 5.0, 93)


# ---------------------------------------------------------------------------
# argument types and the one-line error convention
# ---------------------------------------------------------------------------

class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and negative numbers in every notation.

    argparse takes ``-5.68e26`` for an option (its negative-number pattern has no
    exponent) and prints its usage before an error; here an error is one line and
    any token that parses as a float is a value.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {_one_line(message)} (see {self.prog} --help)\n")


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _number(check: Callable[..., Any], name: str, unit: str = "",
            **kw: Any) -> Callable[[str], float]:
    """An argparse type: the string as a float, then ``check(name, value, unit)``."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        try:
            return check(name, v, **({"unit": unit} if unit else {}), **kw)
        except (TypeError, ValueError) as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = name
    return parse


def _count(name: str, minimum: int, maximum: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in [minimum, maximum]."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        try:
            return checks.integer(name, v, minimum, maximum)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = name
    return parse


_positive = functools.partial(_number, checks.positive)


# ---------------------------------------------------------------------------
# ringplug frequencies
# ---------------------------------------------------------------------------

_COLUMNS = (
    # key, header, format
    ("theta", "theta", "{:>9.5g}"),
    ("r", "r [m]", "{:>13.6e}"),
    ("zeta", "zeta", "{:>10.5g}"),
    ("Omega", "Omega [rad/s]", "{:>13.6e}"),
    ("kappa", "kappa [rad/s]", "{:>13.6e}"),
    ("nu", "nu [rad/s]", "{:>13.6e}"),
    ("xi", "xi [rad^2/s^2]", "{:>13.5e}"),
    ("Psi", "Psi [rad/s]", "{:>13.5e}"),
    ("laplace_residual", "Laplace res.", "{:>12.2e}"),
)


def _add_frequencies(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "frequencies",
        help="Omega, kappa, nu of a central body at ring radii",
        description=(
            "Circular (Omega), epicyclic (kappa) and vertical (nu) frequencies of a "
            "homogeneous oblate/prolate spheroid, or of a named body (--body), in its "
            "equatorial plane, with "
            "zeta = r^2/(a_r^2 a_z)^(2/3), xi = kappa^2 - 3 Omega^2, the shear rate "
            "Psi = (kappa^2 - 4 Omega^2)/(2 Omega) and the Laplace residual "
            "(kappa^2 + nu^2 - 2 Omega^2)/Omega^2.  Give the body as --mass, --density "
            "and --theta (volume fixed as theta varies), or as two of --a-r, --a-z, "
            "--theta with --density or --mass, or as --body NAME: "
            + "; ".join(f"{k}: {v.description} [{v.source}]" for k, v in PRESETS.items())
            + ".  SI units."
        ),
    )
    body = p.add_argument_group("central body")
    body.add_argument("--body", choices=tuple(PRESETS), metavar="NAME",
                      help=f"a named body instead of the spheroid options: {', '.join(PRESETS)}")
    body.add_argument("--mass", type=_positive("mass", "kg"), metavar="KG",
                      help="mass M (kg)")
    body.add_argument("--density", type=_positive("density", "kg/m^3"), metavar="KG/M3",
                      help="density (kg/m^3)")
    body.add_argument("--theta", type=_positive("theta"),
                      help="axis ratio a_z/a_r (dimensionless)")
    body.add_argument("--a-r", type=_positive("a_r", "m"), metavar="M",
                      help="equatorial semi-axis a_r (m)")
    body.add_argument("--a-z", type=_positive("a_z", "m"), metavar="M",
                      help="polar semi-axis a_z (m)")
    body.add_argument(
        "--theta-range", nargs=3, metavar=("START", "STOP", "N"),
        help="tabulate the family of equal mass and volume at N axis ratios from START "
             "to STOP (linear spacing); --theta is then optional",
    )
    ring = p.add_mutually_exclusive_group(required=True)
    ring.add_argument("--radius", type=_positive("r", "m"), nargs="+", metavar="M",
                      help="ring radius r, distance from the body's centre (m); several allowed")
    ring.add_argument("--zeta", type=_positive("zeta"), nargs="+",
                      help="ring position as zeta = r^2/(a_r^2 a_z)^(2/3) instead of --radius")
    p.add_argument("--method", choices=("closed", "quad"), default="closed",
                   help="closed forms (default) or QUADPACK quadrature (the check)")
    p.add_argument("--particle-density", type=_positive("particle_density", "kg/m^3"),
                   default=900.0, metavar="KG/M3",
                   help="ring particle density for the Roche radius, paper eq. C.7 "
                        "(kg/m^3, default 900)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--plot", metavar="FILE",
                   help="also draw analogues of the paper's Figures 14-16 into FILE "
                        "(format from the extension, e.g. .png, .pdf)")
    p.add_argument("--dpi", type=_positive("--dpi"), default=110.0,
                   help="dots per inch of --plot")
    p.set_defaults(func=_run_frequencies)


def _theta_grid(spec: Sequence[str]) -> np.ndarray:
    start, stop, n = spec
    try:
        a, b = float(start), float(stop)
        k = int(n)
    except ValueError as exc:
        raise ValueError(
            f"--theta-range takes START STOP N (two numbers > 0 and an integer >= 2), got "
            f"{' '.join(spec)}"
        ) from exc
    if k < 2 or not (math.isfinite(a) and math.isfinite(b) and a > 0.0 and b > 0.0):
        raise ValueError(
            f"--theta-range needs START, STOP finite and > 0 and N >= 2, got {a} {b} {k}"
        )
    if k > _MAX_ROWS:
        raise ValueError(f"--theta-range N = {k} is too many axis ratios: at most {_MAX_ROWS} "
                         f"rows are tabulated (about {_MAX_ROWS * _SECONDS_PER_ROW['closed']:.0f}"
                         " s with the closed forms)")
    return np.linspace(a, b, k)


# Cost of one table row (one body, one radius) measured on one core: ~0.6 ms with the
# closed forms, ~3 ms by quadrature; rounded up.  Tables are refused beyond _MAX_SECONDS.
_SECONDS_PER_ROW = {"closed": 1e-3, "quad": 5e-3}
_MAX_SECONDS = 60.0
_MAX_ROWS = 60_000


def _check_table_size(n_bodies: int, n_radii: int, method: str, plot: bool) -> None:
    rows = n_bodies * n_radii
    cost = rows * _SECONDS_PER_ROW[method] * (2 if plot else 1)
    if cost > _MAX_SECONDS:
        raise ValueError(
            f"{n_bodies} axis ratio(s) x {n_radii} radius/radii = {rows} rows would take "
            f"about {cost:.3g} s with --method {method} (~{_SECONDS_PER_ROW[method] * 1e3:g} ms "
            f"a row); at most {_MAX_SECONDS:g} s are allowed: use fewer points")


_SPHEROID_OPTIONS = ("mass", "density", "theta", "a_r", "a_z")


def _base_body(args: argparse.Namespace) -> Spheroid | Multipole:
    if args.body is not None:
        given = [f"--{k.replace('_', '-')}" for k in _SPHEROID_OPTIONS
                 if getattr(args, k) is not None]
        if given:
            raise ValueError(f"--body {args.body} is a complete body: drop {', '.join(given)}")
        body = preset(args.body)
        if isinstance(body, Multipole) and (args.theta_range is not None or args.plot):
            raise ValueError(f"--theta-range and --plot vary a homogeneous spheroid's axis "
                             f"ratio; --body {args.body} is given by its zonal harmonics")
        return body
    theta = args.theta
    if theta is None and args.theta_range is not None and args.a_r is None and args.a_z is None:
        theta = 1.0  # any member of the family will do; the rows use --theta-range
    return Spheroid(mass=args.mass, density=args.density, theta=theta,
                    a_r=args.a_r, a_z=args.a_z)


def _ring_radii(body: Spheroid | Multipole, args: argparse.Namespace) -> np.ndarray:
    if args.radius is not None:
        return np.asarray(args.radius, dtype=float)
    zeta = np.asarray(args.zeta, dtype=float)
    if np.any(~np.isfinite(zeta) | (zeta <= 0.0)):
        raise ValueError(f"--zeta must be finite and > 0, got {args.zeta}")
    if isinstance(body, Multipole):
        if body.mean_radius is None:
            raise ValueError("--zeta needs the body's mean radius; give --radius")
        return body.mean_radius * np.sqrt(zeta)
    return body.effective_radius * np.sqrt(zeta)


def _roche_or_nan(body: Spheroid | Multipole, particle_density: float) -> float:
    try:
        return body.roche_radius(particle_density)
    except ValueError:
        if isinstance(body, Multipole) and math.isfinite(particle_density) \
                and particle_density > 0.0:
            return math.nan  # inside the reference sphere, where the series fails
        raise


def _frequency_rows(bodies: Sequence[Spheroid | Multipole], args: argparse.Namespace,
                    particle_density: float) -> list[dict[str, Any]]:
    """One dict per (body, ring radius): the table's columns plus squares, the
    frequencies scaled by the equal-volume sphere's (paper eq. 13) and r_Roche."""
    rows = []
    for body in bodies:
        r = _ring_radii(body, args)
        check_outside(body, r, "--radius" if args.radius is not None else
                      "the radius from --zeta")
        with np.errstate(all="ignore"):  # under/overflow is refused below, by the values
            sq = body.frequency_squares(r, method=args.method)
            ref = body.equivalent_sphere().frequency_squares(r, method=args.method)
        roche = _roche_or_nan(body, particle_density)
        for i, ri in enumerate(r):
            O2, k2, n2 = float(sq.Omega2[i]), float(sq.kappa2[i]), float(sq.nu2[i])
            if not (math.isfinite(O2) and O2 > 0.0 and math.isfinite(k2) and math.isfinite(n2)):
                raise ValueError(
                    f"r = {float(ri):g} m is beyond what double precision resolves for this "
                    f"body (Omega^2 = {O2:g} s^-2): give a ring radius where Omega^2 > 0, "
                    f"e.g. r <= {1e6 * _body_scale(body):g} m")
            Om = math.sqrt(O2)
            kap = math.sqrt(k2) if k2 > 0.0 else math.nan
            nu = math.sqrt(n2) if n2 >= 0.0 else math.nan
            rows.append({
                "theta": getattr(body, "theta", math.nan),
                "r": float(ri),
                "zeta": float(body.zeta(float(ri))),
                "Omega": Om,
                "kappa": kap,
                "nu": nu,
                "xi": xi_of(O2, k2),
                "Psi": shear_rate(O2, k2, Om),
                "laplace_residual": (k2 + n2 - 2.0 * O2) / O2,
                "Omega2": O2,
                "kappa2": k2,
                "nu2": n2,
                "kappa_star": kap / math.sqrt(float(ref.kappa2[i])),
                "Omega_star": Om / math.sqrt(float(ref.Omega2[i])),
                "nu_star": nu / math.sqrt(float(ref.nu2[i])),
                "roche_radius": roche,
                "a_r": getattr(body, "a_r", None),
                "a_z": getattr(body, "a_z", None),
            })
    return rows


def _body_scale(body: Any) -> float:
    """A length of the body (m): a spheroid's effective radius, a multipole's R."""
    return body.effective_radius if isinstance(body, Spheroid) else body.R


def _format_table(rows: Sequence[dict[str, Any]], header: str) -> str:
    lines = [f"# {header}"]
    # theta exists for spheroids only: no column of NaN for a multipole
    columns = [c for c in _COLUMNS
               if c[0] != "theta" or any(math.isfinite(row["theta"]) for row in rows)]
    widths = [max(len(h), len(fmt.format(0.0))) for _, h, fmt in columns]
    lines.append(" ".join(h.rjust(w) for (_, h, _), w in zip(columns, widths, strict=True)))
    for row in rows:
        lines.append(" ".join(fmt.format(row[k]).rjust(w)
                              for (k, _, fmt), w in zip(columns, widths, strict=True)))
    if any(row["kappa2"] <= 0.0 for row in rows):
        lines.append("# kappa = nan: kappa^2 <= 0 there, circular orbits are radially "
                     "unstable (no shearing sheet)")
    return "\n".join(lines)


def _json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_safe(v) for v in x]
    return x


def _run_frequencies(args: argparse.Namespace) -> int:
    if args.plot:
        _check_figure_path(args.plot, "--plot")
    base = _base_body(args)
    thetas = _theta_grid(args.theta_range) if args.theta_range is not None else None
    n_radii = len(args.radius if args.radius is not None else args.zeta)
    _check_table_size(1 if thetas is None else len(thetas), n_radii, args.method, False)
    if args.plot:
        _check_table_size(len(thetas) if thetas is not None else _PAPER_THETA[2], n_radii,
                          args.method, True)
    bodies = [base] if thetas is None else [base.with_theta(float(t)) for t in thetas]
    rows = _frequency_rows(bodies, args, args.particle_density)
    if thetas is None:
        what = repr(base)
    else:
        what = (f"family of equal mass {base.mass:.6g} kg and density {base.density:.6g} kg/m^3 "
                f"(effective radius {base.effective_radius:.6g} m)")
    header = (f"{what}; method={args.method}; SI units; "
              f"Laplace res. = (kappa^2 + nu^2 - 2 Omega^2)/Omega^2")
    if args.json:
        if isinstance(base, Multipole):
            body_info = {"name": base.name, "GM": base.GM, "mass": base.mass, "R": base.R,
                         "J": list(base.J), "mean_radius": base.mean_radius}
        else:
            body_info = {"mass": base.mass, "density": base.density, "a_r": base.a_r,
                         "a_z": base.a_z, "theta": base.theta,
                         "effective_radius": base.effective_radius}
        if args.body is not None:
            body_info["preset"] = args.body
            body_info["source"] = PRESETS[args.body].source
        payload = {
            "body": body_info,
            "family": "equal mass and volume" if thetas is not None else None,
            "method": args.method,
            "particle_density": args.particle_density,
            "units": {"r": "m", "a_r": "m", "a_z": "m", "roche_radius": "m", "R": "m",
                      "GM": "m^3/s^2", "mean_radius": "m", "J": "1",
                      "Omega": "rad/s", "kappa": "rad/s", "nu": "rad/s", "Psi": "rad/s",
                      "Omega2": "rad^2/s^2", "kappa2": "rad^2/s^2", "nu2": "rad^2/s^2",
                      "xi": "rad^2/s^2", "theta": "1", "zeta": "1", "laplace_residual": "1",
                      "kappa_star": "1", "Omega_star": "1", "nu_star": "1"},
            "rows": rows,
        }
        _print(json.dumps(_json_safe(payload), indent=2, allow_nan=False))
    else:
        _print(_format_table(rows, header))
    if args.plot:
        from .plots import frequency_figure, save_figure, use_file_backend

        use_file_backend()
        grid = thetas if thetas is not None else np.linspace(*_PAPER_THETA)
        r = _ring_radii(base, args)
        marks = [args.theta] if args.theta is not None else []
        fig = frequency_figure(base, grid, r, method=args.method,
                               particle_density=args.particle_density, theta_marks=marks)
        save_figure(fig, args.plot, dpi=args.dpi)
        print(f"# wrote {args.plot}", file=sys.stderr)
    return 0


def _check_figure_path(path: str, flag: str) -> None:
    """Refuse, before any work, a figure path matplotlib cannot write."""
    from matplotlib.figure import Figure

    checks.output_file(path, overwrite=True, what=f"{flag} file")
    ext = os.path.splitext(path)[1].lstrip(".").lower()
    kinds = Figure().canvas.get_supported_filetypes()
    if ext not in kinds:
        raise ValueError(f"{flag} {path!r}: the extension gives the image format, one of "
                         f"{', '.join('.' + k for k in sorted(kinds))}")



# ---------------------------------------------------------------------------
# ringplug run / show / plot
# ---------------------------------------------------------------------------

# The built-in default scene: PatchConfig's defaults (the paper's Table 2: a homogeneous
# spheroid of Saturn's mass and density, theta = 1, r = 100,000 km, r_p = 1 m, eps_n = 0.1,
# dt = 2.5 s, no self-gravity) with these keys changed, so that it reaches a detected
# steady state within a minute: the paper's other optical depth (tau0 = 0.5) in a
# 100 x 100 r_p T1 box (N = 1592), 40 orbits.  Measured: T_g relaxes within 3-7 orbits;
# runs of 40 orbits were detected steady for 7 of seeds 0-7 (seed 7 from 45 orbits on; of
# 30 or 35 orbits for 3 of 8), at about 0.95 CPU s an orbit.  The paper's T1 box at
# tau0 = 0.05 (N = 1432) is not detected steady before ~130 orbits (T_g correlated over
# many orbits), even when started at its steady dispersion.
DEFAULT_SCENE: dict[str, Any] = {"tau0": 0.5, "box_x": 100.0, "box_y": 100.0, "orbits": 40.0}
DEFAULT_OUTPUT = "ringplug-run.h5"


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a ring patch (built-in default scene without CONFIG)",
        description=(
            "Run a ring patch described by a TOML file (keys of ringplug.PatchConfig, "
            "optionally grouped in tables) and write one HDF5 file: time series of the "
            "Appendix C diagnostics, snapshots, steady-state summary and a checkpoint.  "
            "Without CONFIG, runs the built-in default scene (PatchConfig's defaults with "
            "tau0 = 0.5, box_x = box_y = 100 m, orbits = 40: a non-gravitating Saturn T1 "
            "patch of 1592 particles that is steady within a minute).  Keys a CONFIG does "
            "not give take PatchConfig's defaults (README: Configuration).  With --resume, "
            "the run in OUTPUT continues from its last checkpoint with its stored "
            "configuration: a CONFIG given too "
            "must agree with it, and only the run length (--orbits, --t-end, or orbits/"
            "t_end in CONFIG) may change, to extend the run.  Ctrl-C or SIGTERM stop at "
            "the next output time after writing a checkpoint."
        ),
    )
    p.add_argument("config", nargs="?", help="TOML configuration file")
    p.add_argument("-o", "--output", default=None,
                   help=f"HDF5 output (default: CONFIG with .h5, or {DEFAULT_OUTPUT})")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in OUTPUT from its last checkpoint")
    length = p.add_mutually_exclusive_group()
    length.add_argument("--orbits", type=_positive("orbits"), default=None,
                        help="run length in orbital periods (overrides CONFIG; with "
                             "--resume: the new, longer length)")
    length.add_argument("--t-end", type=_positive("t_end", "s"), default=None, metavar="S",
                        help="run length in s (overrides CONFIG; with --resume: the new end)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--threads", type=_count("--threads", 0, 1024), default=None, metavar="N",
                   help="threads of the C loops (overrides CONFIG; 0: OMP_NUM_THREADS, else 1; "
                        "results do not depend on it)")
    p.set_defaults(func=_run_run)


def _run_run(args: argparse.Namespace) -> int:
    from . import io
    from .config import default_r_gc
    from .patch import Interrupted, Patch, config_from_mapping, load_config

    if args.resume and args.overwrite:
        raise ValueError("--resume continues OUTPUT and --overwrite replaces it: give one")
    out = args.output
    if out is None:
        out = (os.path.splitext(args.config)[0] + ".h5") if args.config else DEFAULT_OUTPUT
    config = None
    if args.config:
        config = load_config(args.config)
    elif not args.resume:
        config = config_from_mapping(DEFAULT_SCENE)
    if args.threads is not None and config is not None:
        config.threads = args.threads
    if args.resume:
        checks.input_file(out, "--resume: run file")
    else:
        checks.output_file(out, overwrite=args.overwrite, what="output")
    if args.config and os.path.exists(out) and os.path.samefile(args.config, out):
        raise ValueError(f"the output {out!r} is the configuration file: choose another -o")
    with io.writer_lock(out):  # held from the checks to the last write
        if args.resume:
            patch = Patch.resume(out, orbits=args.orbits, t_end=args.t_end, config=config)
            if args.threads is not None:
                from .threads import set_threads

                patch.config.threads = args.threads
                set_threads(patch.sim, args.threads)
            if patch.history.attrs.get("complete") and patch.sim.steps_done == patch._n_total():
                asked = args.orbits is not None or args.t_end is not None
                _print(f"ringplug run: {out} is complete"
                       + (f": the asked length ends at its last output "
                          f"({patch.t_run:.9g} s, whole output intervals of "
                          f"{patch.output_interval:.6g} s); ask for more to extend it"
                          if asked else " (extend it with --orbits or --t-end)"))
                _print(_summary_table(out))
                return 0  # nothing to do: the file is left as it is
            patch.check_effects()  # the CLI cannot add the user's REBOUNDx effects back
        else:
            if os.path.exists(out) and not args.overwrite:
                raise FileExistsError(f"{out!r} exists: pass --overwrite to replace it or "
                                      "--resume to continue it")
            if args.orbits is not None:
                config.orbits, config.t_end = args.orbits, None
            elif args.t_end is not None:
                config.t_end = args.t_end
            patch = Patch(config, progress=not args.no_progress)
        from .report import orbits_text, resume_command
        f = patch.frequencies
        e = patch.estimate
        if config is not None and not args.config:
            _print("ringplug run: the built-in default scene (ringplug.cli.DEFAULT_SCENE; "
                   "README: The default scene)")
        c = patch.config
        cost = _cost_text(patch, args.resume)
        r_note = (f" ({c.preset}'s rings: the preset's default)"
                  if c.preset is not None and c.r_gc == default_r_gc(c.preset) else "")
        _print(f"ringplug run: N = {patch.sim.N}, box {patch.lx:g} x {patch.ly:g} m, "
               f"r_gc = {c.r_gc:.6g} m{r_note}, "
               f"Omega = {f.Omega:.6g} rad/s, kappa = {f.kappa:.6g} rad/s, "
               f"nu^2 = {f.nu2:.6g} s^-2, {orbits_text(patch.t_run / patch.period)} "
               f"(~{cost}, ~{e['memory'] / 1e6:.0f} MB) -> {out}"
               + (f", resumed at t = {patch.sim.t:.6g} s" if args.resume else ""))
        note = patch.length_note()
        if note is not None:
            _print(f"ringplug run: {note}")
        try:
            patch.run(out, progress=not args.no_progress, overwrite=True)
        except Interrupted as exc:
            name = signal.Signals(exc.signum).name
            print(f"ringplug run: {name}: stopped after writing a checkpoint at "
                  f"t = {patch.sim.t:.9g} s to {out!r} (continue with "
                  f"{resume_command(out)})", file=sys.stderr)
            return 128 + exc.signum
        except KeyboardInterrupt:
            print(f"ringplug run: interrupted: the last checkpoint in {out!r} is usable "
                  f"({resume_command(out)})", file=sys.stderr)
            return 130
    _print(_summary_table(out))
    return 0


def _cost_text(patch: Patch, resumed: bool) -> str:
    """The run's CPU estimate for its start line; for a resumed run the share still to go
    beside the whole run's (the estimate covers the whole run)."""
    whole = patch.estimate["cpu_seconds"]
    if not resumed:
        return _duration(whole)
    left = max(0.0, patch.t_run - patch.sim.t) / patch.t_run
    return f"{_duration(whole * left)} to go of {_duration(whole)}"


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def _summary_table(path: str, as_json: bool = False) -> str:
    from . import io
    from .report import format_summary, summary_dict

    rec = io.read_run(path)
    if as_json:
        return json.dumps(_json_safe(summary_dict(rec, path)), indent=2, allow_nan=False,
                          default=_json_default)
    return format_summary(rec, path)


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return _json_safe(x.item())
    if isinstance(x, np.ndarray):
        return _json_safe(x.tolist())
    raise TypeError(f"not JSON: {type(x).__name__}")


def _add_show(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("show", help="print the steady-state summary of a run file",
                       description="Print the steady-state summary of a run file, after "
                                   "checking its checksums: grouped, in SI and in ring "
                                   "units (r_p, r_p Omega, per orbit), both definitions "
                                   "where two are in use.")
    p.add_argument("output", help="HDF5 run file")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=lambda a: _print(_summary_table(a.output, a.json)) or 0)


def _add_plot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="snapshot view and time-series plots of a run file",
                       description="Write PREFIX-snapshot.png (face-on and side-on, particles "
                                   "to scale, the last snapshot) and PREFIX-timeseries.png "
                                   "(c_x, c_y, c_z, T_g, t_v, omega_c, Q with self-gravity; "
                                   "the averaging window shaded, its mean +- error drawn).")
    p.add_argument("output", help="HDF5 run file")
    p.add_argument("--prefix", default=None, help="image file prefix (default: OUTPUT stem)")
    p.add_argument("--dpi", type=_positive("--dpi"), default=120.0, help="dots per inch")

    def run(a: argparse.Namespace) -> int:
        from . import io
        from .plots import plot_run, use_file_backend

        io.read_run(a.output)  # one-line errors for a missing, foreign or damaged file
        prefix = a.prefix or os.path.splitext(a.output)[0]
        for suffix in ("-snapshot.png", "-timeseries.png"):
            checks.output_file(prefix + suffix, overwrite=True, what="image")
        use_file_backend()
        for path in plot_run(a.output, prefix, dpi=a.dpi):
            _print(path)
        return 0

    p.set_defaults(func=run)


def _add_compare(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare", help="several run files side by side (table, figure)",
        description=(
            "Print the steady-state summaries of several run files side by side (ring units "
            "where there are some, --si for SI) and, with --plot FILE, draw their time "
            "series overlaid, or with --x KEY the chosen quantities (--quantity) against a "
            "configuration key, one point per run with its error bar (a theta scan: "
            "--x theta)."),
    )
    p.add_argument("runs", nargs="+", help="HDF5 run files")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--si", action="store_true", help="the table in SI units")
    p.add_argument("--plot", metavar="FILE", help="write a figure (format from the extension)")
    p.add_argument("--x", metavar="KEY", default=None,
                   help="with --plot: quantities against this configuration key (e.g. theta)")
    p.add_argument("--quantity", nargs="+", metavar="Q", default=None,
                   help="quantities to plot (default: T_g t_v omega_c, and Q with gravity)")
    p.add_argument("--dpi", type=_positive("--dpi"), default=110.0, help="dots per inch")

    def run(a: argparse.Namespace) -> int:
        from . import io
        from .report import QUANTITIES, compare_rows, format_compare

        if a.x is not None and not a.plot:
            raise ValueError("--x needs --plot FILE")
        if a.plot:
            _check_figure_path(a.plot, "--plot")
        known = {q.key for q in QUANTITIES}
        for q in a.quantity or ():
            if q not in known:
                raise ValueError(f"--quantity {q!r} is not a summary quantity; one of "
                                 f"{', '.join(sorted(known))}")
        if a.quantity is not None and not a.plot:
            # the table always shows every quantity: --quantity only chooses the figure's
            raise ValueError("--quantity needs --plot FILE (the table shows every quantity)")
        recs = [io.read_run(path) for path in a.runs]
        if a.json:
            _print(json.dumps(_json_safe(compare_rows(recs, a.runs)), indent=2,
                              allow_nan=False, default=_json_default))
        else:
            _print(format_compare(recs, a.runs, ring=not a.si))
        if a.plot:
            from .plots import compare_figure, save_figure, scan_figure, use_file_backend

            use_file_backend()
            if a.x is not None:
                keys = a.quantity or (["T_g", "t_v", "omega_c"] + (
                    ["Q"] if any(r.config.get("gravity", "none") != "none" for r in recs)
                    else []))
                fig = scan_figure(recs, a.x, keys, si=a.si)
            else:
                fig = compare_figure(recs, a.runs, a.quantity)
            save_figure(fig, a.plot, dpi=a.dpi)
            print(f"# wrote {a.plot}", file=sys.stderr)
        return 0

    p.set_defaults(func=run)


def _add_movie(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "movie", help="animate a run file's snapshots (GIF or MP4)",
        description=(
            "Animate the snapshots of a run file, face-on and side-on with the particles "
            "to scale and the time in orbits: .gif through Pillow (always available), "
            ".mp4 through ffmpeg (when installed).  Snapshots are taken every "
            "snapshot_every seconds of the run's configuration (default 5 orbits): set it "
            "shorter for a smoother movie."),
    )
    p.add_argument("output", help="HDF5 run file")
    p.add_argument("-o", "--movie", default=None, metavar="FILE",
                   help="the movie, .gif or .mp4 (default: OUTPUT stem + .gif)")
    p.add_argument("--fps", type=_positive("--fps"), default=8.0, help="frames a second")
    p.add_argument("--dpi", type=_positive("--dpi"), default=100.0, help="dots per inch")

    def run(a: argparse.Namespace) -> int:
        from . import io
        from .plots import use_file_backend, write_movie

        rec = io.read_run(a.output)
        path = a.movie or os.path.splitext(a.output)[0] + ".gif"
        checks.output_file(path, overwrite=True, what="movie")
        use_file_backend()
        n = write_movie(rec, path, fps=a.fps, dpi=a.dpi)
        _print(f"{path}: {n} frames")
        return 0

    p.set_defaults(func=run)


# A LocalCluster starts one process per worker: beyond a few per core that is a mistake.
_MAX_WORKERS = max(8, 4 * (os.cpu_count() or 1))


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a grid of patches on Dask (LocalCluster or --scheduler)",
        description=(
            "Run every combination of a sweep file's [grid] over its [base] configuration "
            "as Dask tasks, one HDF5 file per run, and gather summary.csv and "
            "summary.png (the quantities against the grid, ringplug compare's figure), "
            "showing runs done, running, failed and the time left.  Completed "
            "runs are skipped, interrupted ones resumed, failed ones retried.  --only "
            "runs part of the grid; the table, the cost line and the figure still cover "
            "the whole sweep, from every run file present.  --gather runs nothing and "
            "tabulates the files present.  Exits with status 1 when any run failed (the "
            "table says which and why).  Ctrl-C or SIGTERM stop the sweep (finished "
            "runs are kept; running it again continues)."
        ),
    )
    p.add_argument("sweep", help="sweep TOML file")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    p.add_argument("--workers", type=_count("--workers", 1, _MAX_WORKERS), default=None,
                   help=f"local workers (default: cores; at most {_MAX_WORKERS}, four per core)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--only", action="append", default=[], metavar="KEY=V1,V2",
                   help="run only these values of grid key KEY (repeatable: other keys "
                        "narrow the runs further, the same key again adds values; numbers "
                        "compare numerically); the runs keep the names and files they have "
                        "in the whole sweep and start in the order listed; summary.csv "
                        "and summary.png still cover the whole sweep")
    p.add_argument("--gather", action="store_true",
                   help="run nothing: write summary.csv, the cost line and summary.png "
                        "of the whole sweep from the run files present (status ok, "
                        "incomplete, failed or not run per run); not with --only")

    def run(a: argparse.Namespace) -> int:
        from .sweep import (
            gather_sweep,
            load_sweep,
            no_run_files_text,
            parse_selection,
            run_sweep,
        )

        if a.gather and a.only:
            raise ValueError("--gather runs nothing and tabulates the whole sweep; --only "
                             "chooses runs to run: give one of them")
        spec = load_sweep(a.sweep)
        part = None
        if a.only:
            try:
                part = spec.only(parse_selection(a.only))
            except ValueError as exc:  # named as the user typed it
                text = str(exc)
                raise ValueError("--only: " + text.removeprefix("only: ")) from None
        if a.gather:
            table = gather_sweep(spec)
            line = no_run_files_text(spec, table, "a sweep file changed since, e.g. its "
                                     "[base]?")
            if line:
                print(f"ringplug sweep: {line}", file=sys.stderr)
        else:
            checks.creatable_dir(spec.output_dir, what="sweep output_dir")
            table = run_sweep(part or spec, scheduler=a.scheduler, n_workers=a.workers,
                              progress=not a.no_progress)
            if part is not None:  # the table and figure are the whole sweep's
                table = gather_sweep(spec, ran=table)
        from .plots import use_file_backend
        from .sweep import summary_figure

        use_file_backend()
        figure = summary_figure(table, spec)
        if figure:
            print(f"ringplug sweep: the runs against their grid in {figure}", file=sys.stderr)
        else:
            old = os.path.join(os.path.dirname(table), "summary.png")
            print("ringplug sweep: no run is ok (finished): no figure drawn"
                  + (f" ({old} is from before)" if os.path.exists(old) else ""),
                  file=sys.stderr)
        from .sweep import cost_text, failed_runs

        print(cost_text(table), file=sys.stderr)
        _print(table)

        return 1 if failed_runs(table) else 0

    p.set_defaults(func=run)

# ---------------------------------------------------------------------------
# ringplug crosscheck (self-contained: the physics is in ringplug.crosscheck)
# ---------------------------------------------------------------------------


# Stock REBOUND's CPU time over ringplug's for the same scene, as `ringplug crosscheck`
# measured it (31.6-36.9x on the default and self-gravitating scenes, docs/crosscheck/).
_STOCK_SLOWDOWN = 35.0


def _add_crosscheck(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "crosscheck",
        help="run a scene in ringplug and in stock REBOUND and compare them",
        description=(
            "Build the stock-REBOUND equivalent of a configuration (sei, shear boundary, "
            "hard spheres with the same restitution, REBOUND's own gravity with ghost "
            "boxes) from the same initial particles, run both codes on Dask, and write "
            "a table of every quantity in both codes (both definitions where codes "
            "differ), their ratio and agreement, the CPU times and speed-up, and a "
            "figure of the time series overlaid.  Scenes stock REBOUND cannot "
            "represent (kappa != Omega, nu^2 <= 0) are refused.  Without CONFIG, the "
            "built-in default scene of 'ringplug run'.  Exit status: 0 when every "
            "quantity agrees, 1 when one or more do not (named on stderr; the table's "
            "'agree' column), 2 for a refused input."
        ),
    )
    p.add_argument("config", nargs="?", help="TOML configuration file")
    p.add_argument("-o", "--output", default=None, metavar="DIR",
                   help="output directory (default: CONFIG stem + '-crosscheck', or "
                        "ringplug-crosscheck)")
    p.add_argument("--seeds", type=_count("--seeds", 1, 1000), default=1, metavar="K",
                   help="seeds seed .. seed+K-1, each run in both codes (default 1)")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="address of an existing Dask scheduler (default: a LocalCluster)")
    p.add_argument("--workers", type=_count("--workers", 1, 4096), default=None,
                   help="workers of the local cluster (default: min(2K, cores))")
    p.add_argument("--impact-threshold", type=_number(checks.nonnegative, "--impact-threshold"),
                   default=0.1, metavar="V",
                   help="normal approach speed (units of Omega rp) from which an impact "
                        "counts, in both codes (default 0.1)")
    p.add_argument("--collision", choices=("tree", "line", "linetree"), default="tree",
                   help="REBOUND's collision search (default tree)")
    p.add_argument("--t-start", type=_number(checks.in_range, "--t-start", lo=0.0, hi=1.0,
                                                     hi_open=True), default=0.5, metavar="F",
                   help="averaging window: the run from this fraction on (default 0.5)")

    def run(a: argparse.Namespace) -> int:
        import os

        from .crosscheck import crosscheck
        from .patch import config_from_mapping, load_config

        out = a.output
        if out is None:
            out = (os.path.splitext(a.config)[0] + "-crosscheck") if a.config \
                else "ringplug-crosscheck"
        config = load_config(a.config) if a.config else config_from_mapping(DEFAULT_SCENE)
        checks.output_dir(os.path.dirname(os.path.abspath(out)), what="the directory of -o")
        if a.seeds < 1:
            raise ValueError(f"--seeds must be an integer >= 1, got {a.seeds}")
        if a.workers is not None and a.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {a.workers}")
        from .crosscheck import preflight

        est = preflight(config, a.t_start).estimate["cpu_seconds"]  # refusals come first
        print(f"ringplug crosscheck: {a.config or 'default scene'}, {a.seeds} seed(s) -> {out}"
              f" (about {_duration(est * a.seeds)} of CPU in ringplug and "
              f"{_duration(_STOCK_SLOWDOWN * est * a.seeds)} in stock REBOUND, which runs "
              f"~{_STOCK_SLOWDOWN:g}x slower)", file=sys.stderr)
        result = crosscheck(config, out, seeds=a.seeds, scheduler=a.scheduler,
                            n_workers=a.workers, impact_threshold=a.impact_threshold,
                            collision=a.collision, t_start=a.t_start)
        print(result.table)
        for path in result.files.values():
            print(f"# wrote {path}", file=sys.stderr)
        off = [r["quantity"] for r in result.rows if not r["within_allowance"]]
        if off:   # a script or CI job must see a disagreement, as with diff's status 1
            print(f"ringplug crosscheck: {', '.join(off)} "
                  f"disagree{'s' if len(off) == 1 else ''} beyond max(3 sigma, the "
                  "allowance): exit status 1", file=sys.stderr)
            return 1
        return 0

    p.set_defaults(func=run)


# ---------------------------------------------------------------------------
# entry point
# ---------------------------------------------------------------------------

_SUBCOMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_frequencies, _add_run, _add_show, _add_plot, _add_compare, _add_movie, _add_sweep]
_SUBCOMMANDS.append(_add_crosscheck)


class _Version(argparse.Action):
    """``--version``: the version on its own line, then the C core's threading (argparse's
    own version action re-wraps the text into one paragraph)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:
        from .threads import openmp_info

        _print(f"ringplug {__version__}\n{openmp_info()}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The ``ringplug`` parser with every subcommand of `_SUBCOMMANDS` registered."""
    parser = _Parser(
        prog="ringplug",
        description="Local planetary-ring patches around non-spherical bodies (SI units).",
    )
    parser.add_argument("--version", action=_Version, nargs=0,
                        help="show the version and the C core's threading, then exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


_STDOUT_CLOSED = False


def _print(text: str) -> None:
    """print to stdout, flushed; a reader that went away does not stop the work."""
    global _STDOUT_CLOSED
    if _STDOUT_CLOSED:
        return
    try:
        print(text, flush=True)
    except OSError as exc:
        # Python flushes stdout again at exit; point it at /dev/null so that is silent.
        _STDOUT_CLOSED = True
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        if not isinstance(exc, BrokenPipeError):  # /dev/full, a full disk: a real fault
            raise OSError(exc.errno, f"cannot write to standard output: "
                          f"{exc.strerror or exc}") from None


def _show_warning(message: Any, category: type, filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    print(f"ringplug: warning: {_one_line(message)} ({category.__name__})", file=sys.stderr)


def _error_text(exc: BaseException) -> str:
    from .runner import RunStopped

    if isinstance(exc, RunStopped):   # its command-line advice, not Patch.resume
        return _one_line(exc.cli_message)
    if isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror
        if exc.filename and str(exc.filename) not in text:
            text = f"{exc.filename}: {text}"
        return _one_line(text)
    return _one_line(exc) or type(exc).__name__


def _interrupt(signum: int, frame: Any) -> None:
    """SIGTERM outside a run: raise what a run raises, `ringplug.runner.Interrupted`
    (a KeyboardInterrupt with the signal), with nothing saved."""
    from .runner import Interrupted

    raise Interrupted(signum, None)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ringplug`` with `argv` (default ``sys.argv[1:]``); returns the exit status.

    Every failure is one line on stderr, ``ringplug COMMAND: error: ...``, and a
    non-zero status: 2 for bad input (argparse's and the library's ValueError and
    TypeError, files that are missing, foreign or damaged), 1 for faults while
    working (a full disk, an unwritable directory, a run stopped by an error, a
    sweep with a failed run), 128 + the signal for SIGINT/SIGTERM (after a
    checkpoint), 141 when the reader of stdout went away (the work itself is done).
    Set RINGPLUG_TRACEBACK=1 to get the Python traceback of an unexpected error.
    """
    from .io import RunFileBusy, RunFileError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse's errors (status 2), --help and --version (0)
        return exc.code if isinstance(exc.code, int) else 2
    if getattr(args, "func", None) is None:
        names = ", ".join(sub.__name__[len("_add_"):] for sub in _SUBCOMMANDS)
        print(f"ringplug: error: a command is needed, one of {names} (see ringplug --help)",
              file=sys.stderr)
        return 2
    warnings.showwarning = _show_warning
    prefix = f"ringplug {args.command}: error:"
    old_term = None
    if threading.current_thread() is threading.main_thread():
        # SIGTERM as Ctrl-C: the command unwinds (a sweep closes its cluster) and says so;
        # a run in progress replaces this with its own stop at the next checkpoint
        old_term = signal.signal(signal.SIGTERM, _interrupt)
    try:
        status = int(args.func(args))
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (`_interrupt`)
        signum = getattr(exc, "signum", signal.SIGINT)
        by = "" if signum == signal.SIGINT else f" by {signal.Signals(signum).name}"
        print(f"ringplug {args.command}: interrupted{by}", file=sys.stderr)
        return 128 + signum
    except (RunFileError, ValueError, TypeError, FileNotFoundError, IsADirectoryError,
            NotADirectoryError, FileExistsError) as exc:
        print(f"{prefix} {_error_text(exc)}", file=sys.stderr)
        return 2
    except (OSError, RunFileBusy, RuntimeError, MemoryError) as exc:
        what = "out of memory: " if isinstance(exc, MemoryError) else ""
        print(f"{prefix} {what}{_error_text(exc)}", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug: still one line, unless asked for the traceback
        if os.environ.get("RINGPLUG_TRACEBACK"):
            raise
        print(f"{prefix} unexpected {type(exc).__name__}: {_error_text(exc)} (a bug: please "
              "report it; RINGPLUG_TRACEBACK=1 shows where)", file=sys.stderr)
        return 1
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    return 141 if _STDOUT_CLOSED and status == 0 else status


if __name__ == "__main__":
    sys.exit(main())

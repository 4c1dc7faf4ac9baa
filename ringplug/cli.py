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
import json
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from . import __version__
from .body import Spheroid

# The paper's θ range (Tables 1-2), used for figures when no --theta-range is given.
_PAPER_THETA = (0.4, 5.0, 93)


# ---------------------------------------------------------------------------
# ringplug frequencies
# ---------------------------------------------------------------------------

_COLUMNS = (
    # key, header, format
    ("theta", "theta", "{:>9.5g}"),
    ("r", "r [m]", "{:>13.6e}"),
    ("zeta", "zeta", "{:>10.5g}"),
    ("Omega", "Omega [1/s]", "{:>13.6e}"),
    ("kappa", "kappa [1/s]", "{:>13.6e}"),
    ("nu", "nu [1/s]", "{:>13.6e}"),
    ("xi", "xi [1/s^2]", "{:>13.5e}"),
    ("Psi", "Psi [1/s]", "{:>13.5e}"),
    ("laplace_residual", "Laplace res.", "{:>12.2e}"),
)


def _add_frequencies(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "frequencies",
        help="Omega, kappa, nu of a homogeneous spheroid at ring radii",
        description=(
            "Circular (Omega), epicyclic (kappa) and vertical (nu) frequencies of a "
            "homogeneous oblate/prolate spheroid in its equatorial plane, with "
            "zeta = r^2/(a_r^2 a_z)^(2/3), xi = kappa^2 - 3 Omega^2, the shear rate "
            "Psi = (kappa^2 - 4 Omega^2)/(2 Omega) and the Laplace residual "
            "(kappa^2 + nu^2 - 2 Omega^2)/Omega^2.  Give the body as --mass, --density "
            "and --theta (volume fixed as theta varies), or as two of --a-r, --a-z, "
            "--theta with --density or --mass.  SI units."
        ),
    )
    body = p.add_argument_group("central body")
    body.add_argument("--mass", type=float, metavar="KG", help="mass M (kg)")
    body.add_argument("--density", type=float, metavar="KG/M3", help="density (kg/m^3)")
    body.add_argument("--theta", type=float, help="axis ratio a_z/a_r (dimensionless)")
    body.add_argument("--a-r", type=float, metavar="M", help="equatorial semi-axis a_r (m)")
    body.add_argument("--a-z", type=float, metavar="M", help="polar semi-axis a_z (m)")
    body.add_argument(
        "--theta-range", nargs=3, metavar=("START", "STOP", "N"),
        help="tabulate the family of equal mass and volume at N axis ratios from START "
             "to STOP (linear spacing); --theta is then optional",
    )
    ring = p.add_mutually_exclusive_group(required=True)
    ring.add_argument("--radius", type=float, nargs="+", metavar="M",
                      help="ring radius r, distance from the body's centre (m); several allowed")
    ring.add_argument("--zeta", type=float, nargs="+",
                      help="ring position as zeta = r^2/(a_r^2 a_z)^(2/3) instead of --radius")
    p.add_argument("--method", choices=("closed", "quad"), default="closed",
                   help="closed forms (default) or QUADPACK quadrature (the check)")
    p.add_argument("--particle-density", type=float, default=900.0, metavar="KG/M3",
                   help="ring particle density for the Roche radius, paper eq. C.7 "
                        "(kg/m^3, default 900)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--plot", metavar="FILE",
                   help="also draw analogues of the paper's Figures 14-16 into FILE "
                        "(format from the extension, e.g. .png, .pdf)")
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
    return np.linspace(a, b, k)


def _base_body(args: argparse.Namespace) -> Spheroid:
    theta = args.theta
    if theta is None and args.theta_range is not None and args.a_r is None and args.a_z is None:
        theta = 1.0  # any member of the family will do; the rows use --theta-range
    return Spheroid(mass=args.mass, density=args.density, theta=theta,
                    a_r=args.a_r, a_z=args.a_z)


def _ring_radii(body: Spheroid, args: argparse.Namespace) -> np.ndarray:
    if args.radius is not None:
        return np.asarray(args.radius, dtype=float)
    zeta = np.asarray(args.zeta, dtype=float)
    if np.any(~np.isfinite(zeta) | (zeta <= 0.0)):
        raise ValueError(f"--zeta must be finite and > 0, got {args.zeta}")
    return body.effective_radius * np.sqrt(zeta)


def _frequency_rows(bodies: Sequence[Spheroid], args: argparse.Namespace,
                    particle_density: float) -> list[dict[str, Any]]:
    """One dict per (body, ring radius): the table's columns plus squares, the
    frequencies scaled by the equal-volume sphere's (paper eq. 13) and r_Roche."""
    rows = []
    for body in bodies:
        r = _ring_radii(body, args)
        sq = body.frequency_squares(r, method=args.method)
        ref = body.equivalent_sphere().frequency_squares(r, method=args.method)
        roche = body.roche_radius(particle_density)
        for i, ri in enumerate(r):
            O2, k2, n2 = float(sq.Omega2[i]), float(sq.kappa2[i]), float(sq.nu2[i])
            Om = math.sqrt(O2)
            kap = math.sqrt(k2) if k2 > 0.0 else math.nan
            nu = math.sqrt(n2) if n2 >= 0.0 else math.nan
            rows.append({
                "theta": body.theta,
                "r": float(ri),
                "zeta": float(body.zeta(float(ri))),
                "Omega": Om,
                "kappa": kap,
                "nu": nu,
                "xi": k2 - 3.0 * O2,
                "Psi": (k2 - 4.0 * O2) / (2.0 * Om),
                "laplace_residual": (k2 + n2 - 2.0 * O2) / O2,
                "Omega2": O2,
                "kappa2": k2,
                "nu2": n2,
                "kappa_star": kap / math.sqrt(float(ref.kappa2[i])),
                "Omega_star": Om / math.sqrt(float(ref.Omega2[i])),
                "nu_star": nu / math.sqrt(float(ref.nu2[i])),
                "roche_radius": roche,
                "a_r": body.a_r,
                "a_z": body.a_z,
            })
    return rows


def _format_table(rows: Sequence[dict[str, Any]], header: str) -> str:
    lines = [f"# {header}"]
    lines.append(" ".join(f"{h:>{len(fmt.format(0.0))}}" for _, h, fmt in _COLUMNS))
    for row in rows:
        lines.append(" ".join(fmt.format(row[k]) for k, _, fmt in _COLUMNS))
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
    base = _base_body(args)
    thetas = _theta_grid(args.theta_range) if args.theta_range is not None else None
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
        payload = {
            "body": {"mass": base.mass, "density": base.density, "a_r": base.a_r,
                     "a_z": base.a_z, "theta": base.theta,
                     "effective_radius": base.effective_radius},
            "family": "equal mass and volume" if thetas is not None else None,
            "method": args.method,
            "particle_density": args.particle_density,
            "units": {"r": "m", "a_r": "m", "a_z": "m", "roche_radius": "m",
                      "Omega": "rad/s", "kappa": "rad/s", "nu": "rad/s", "Psi": "rad/s",
                      "Omega2": "rad^2/s^2", "kappa2": "rad^2/s^2", "nu2": "rad^2/s^2",
                      "xi": "rad^2/s^2", "theta": "1", "zeta": "1", "laplace_residual": "1",
                      "kappa_star": "1", "Omega_star": "1", "nu_star": "1"},
            "rows": rows,
        }
        print(json.dumps(_json_safe(payload), indent=2, allow_nan=False))
    else:
        print(_format_table(rows, header))
    if args.plot:
        grid = thetas if thetas is not None else np.linspace(*_PAPER_THETA)
        r = _ring_radii(base, args)
        plot_frequency_figures(base, grid, r, args.plot, method=args.method,
                               particle_density=args.particle_density)
        print(f"# wrote {args.plot}", file=sys.stderr)
    return 0


def plot_frequency_figures(
    body: Spheroid,
    thetas: np.ndarray,
    radii: np.ndarray,
    path: str,
    *,
    method: str = "closed",
    particle_density: float = 900.0,
) -> None:
    """Analogues of the paper's Figures 14-16 for `body`'s family of equal mass and
    volume, written to `path`.

    Panels: (a) Ω², κ², ν², ξ (s⁻²) vs θ at the first ring radius (Fig. 14a);
    (b) dΩ/dθ, dκ/dθ, dν/dθ (s⁻¹, centred differences on the θ grid; Fig. 14b);
    (c) Roche radius (m, eq. C.7) vs θ (Fig. 14c); (d) κ*, Ω*, ν* vs θ at every
    given ring radius, each a fixed ζ (Fig. 15); (e) Ω², κ², ν² vs ζ at the smallest,
    unit and largest θ (Fig. 16).  NaN (κ² ≤ 0, no epicycles) leaves gaps.
    """
    from matplotlib.figure import Figure  # no pyplot: no global backend is touched

    thetas = np.asarray(thetas, dtype=float)
    radii = np.asarray(radii, dtype=float)
    family = [body.with_theta(float(t)) for t in thetas]
    sphere = body.equivalent_sphere()
    r0 = radii[0]
    sq = np.array([b.frequency_squares(r0, method=method) for b in family])
    O2, k2, n2 = sq[:, 0], sq[:, 1], sq[:, 2]
    with np.errstate(invalid="ignore"):
        Om, kap, nu = np.sqrt(O2), np.sqrt(np.where(k2 > 0, k2, np.nan)), np.sqrt(n2)

    fig = Figure(figsize=(15, 8.5), layout="constrained")
    ax = fig.subplots(2, 3).ravel()
    zeta0 = body.zeta(r0)

    ax[0].plot(thetas, k2, label=r"$\kappa^2$")
    ax[0].plot(thetas, O2, label=r"$\Omega^2$")
    ax[0].plot(thetas, n2, label=r"$\nu^2$")
    ax[0].plot(thetas, k2 - 3.0 * O2, label=r"$\xi=\kappa^2-3\Omega^2$")
    ax[0].set(xlabel=r"$\theta$", ylabel=r"s$^{-2}$",
              title=rf"(a) squares at $r$ = {r0:.4g} m ($\zeta$ = {zeta0:.3g})")

    if len(thetas) >= 3:
        for y, lab in ((kap, r"d$\kappa$/d$\theta$"), (Om, r"d$\Omega$/d$\theta$"),
                       (nu, r"d$\nu$/d$\theta$")):
            ax[1].plot(thetas, np.gradient(y, thetas), label=lab)
    ax[1].axhline(0.0, color="0.7", lw=0.8)
    ax[1].set(xlabel=r"$\theta$", ylabel=r"s$^{-1}$", title="(b) derivatives (numerical)")

    roche = [b.roche_radius(particle_density) for b in family]
    ax[2].plot(thetas, roche, color="k")
    ax[2].set(xlabel=r"$\theta$", ylabel="m",
              title=rf"(c) Roche radius, $\rho_p$ = {particle_density:g} kg/m$^3$")

    for ri, ls in zip(radii, ("-", "--", ":", "-.") * len(radii), strict=False):
        s = np.array([b.frequency_squares(ri, method=method) for b in family])
        ref = sphere.frequency_squares(ri, method=method)
        with np.errstate(invalid="ignore"):
            kstar = np.sqrt(np.where(s[:, 1] > 0, s[:, 1], np.nan) / ref.kappa2)
        z = body.zeta(ri)
        ax[3].plot(thetas, kstar, ls=ls, color="C0", label=rf"$\kappa^*$, $\zeta$={z:.3g}")
        ax[3].plot(thetas, np.sqrt(s[:, 0] / ref.Omega2), ls=ls, color="C1",
                   label=rf"$\Omega^*$, $\zeta$={z:.3g}")
        ax[3].plot(thetas, np.sqrt(s[:, 2] / ref.nu2), ls=ls, color="C2",
                   label=rf"$\nu^*$, $\zeta$={z:.3g}")
    ax[3].set(xlabel=r"$\theta$", ylabel="scaled frequency",
              title="(d) scaled by the equal-volume sphere (Fig. 15)")

    picks = sorted({float(thetas.min()), 1.0, float(thetas.max())})
    for t, ls in zip(picks, ("-", "--", ":")[: len(picks)], strict=True):
        b = body.with_theta(t)
        z_surface = b.zeta(b.a_r)
        zetas = np.geomspace(z_surface * 1.02, max(10.0 * zeta0, 4.0 * z_surface), 200)
        s = b.frequency_squares(b.effective_radius * np.sqrt(zetas), method=method)
        ax[4].plot(zetas, s.Omega2, ls=ls, color="C1", label=rf"$\Omega^2$, $\theta$={t:.3g}")
        ax[4].plot(zetas, s.kappa2, ls=ls, color="C0", label=rf"$\kappa^2$, $\theta$={t:.3g}")
        ax[4].plot(zetas, s.nu2, ls=ls, color="C2", label=rf"$\nu^2$, $\theta$={t:.3g}")
    ax[4].set(xscale="log", xlabel=r"$\zeta = r^2/(a_r^2 a_z)^{2/3}$", ylabel=r"s$^{-2}$",
              title="(e) squares vs ring distance (Fig. 16)")
    ax[5].axis("off")
    info = (f"family of equal mass and volume\nmass = {body.mass:.6g} kg\n"
            f"density = {body.density:.6g} kg/m^3\n"
            f"effective radius = {body.effective_radius:.6g} m\n"
            f"ring radii = {', '.join(f'{x:.6g}' for x in radii)} m\nmethod = {method}")
    ax[5].text(0.0, 0.95, info, va="top", family="monospace", fontsize=9,
               transform=ax[5].transAxes)
    for a in ax[:5]:
        a.grid(alpha=0.3)
        if a.get_legend_handles_labels()[1]:
            a.legend(fontsize=7)
    fig.savefig(path, dpi=110)


# ---------------------------------------------------------------------------
# entry point
# ---------------------------------------------------------------------------

_SUBCOMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [_add_frequencies]


def build_parser() -> argparse.ArgumentParser:
    """The ``ringplug`` parser with every subcommand of `_SUBCOMMANDS` registered."""
    parser = argparse.ArgumentParser(
        prog="ringplug",
        description="Local planetary-ring patches around non-spherical bodies (SI units).",
    )
    parser.add_argument("--version", action="version", version=f"ringplug {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ringplug`` with `argv` (default ``sys.argv[1:]``); returns the exit status.

    Bad physical input (a ValueError from the library) is reported on stderr as
    ``ringplug COMMAND: error: ...`` with status 2, like argparse's own errors.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args))
    except ValueError as exc:
        print(f"ringplug {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

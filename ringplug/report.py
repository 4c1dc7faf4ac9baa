"""What a run file says, for people and for scripts: the summary of `ringplug run` and
`ringplug show`, the side-by-side table of `ringplug compare`, and the advice for a run
that did not reach a steady state.

Every quantity a summary can show is one row of `QUANTITIES`: its key in the run file,
its group, a label that says which definition it is, its SI unit and how it is turned
into ring units (lengths in particle radii r_p, velocities in r_p Ω, T_g in (r_p Ω)²,
impact frequencies per orbit, viscosities in r_p² Ω; Ω the orbital frequency at the
patch).  The paper (Gupta, Nadkarni-Ghosh & Sharma 2018, Icarus 299, 97-116) plots
T_g in m²/s² and ω_c in s⁻¹, which are the SI columns, and t_v, w_r in particle radii.
Where two definitions are in use (the local-RVE dispersions of the paper and the box
RMS of hard-sphere codes; each impact counted once, as the paper, or for both
partners) both rows are shown, and the label says which one the paper uses.
Quantities a scene does not compute (gravity terms without self-gravity, w_r of a T1
box, which is the box width by construction) are left out; internal counters are
hidden from the table and explained in the JSON form.
"""

from __future__ import annotations

import math
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .diagnostics import DEFINITIONS

__all__ = ["GROUPS", "NOT_SUMMARISED", "QUANTITIES", "Quantity", "RingUnits", "box_size",
           "compare_rows", "format_compare", "format_summary", "longer_run_advice",
           "ring_units", "scene_text", "summary_dict"]

GROUPS = ("velocity dispersion", "thickness and density", "impacts",
          "pressure tensor and viscosities", "gravity and Q", "health")
_HIDDEN = "internal"


@dataclass(frozen=True)
class Quantity:
    """One row of a summary.

    Attributes
    ----------
    key : str
        Name in the run file's time series (``<key>_mean``, ``<key>_err`` in the summary).
    group : str
        One of `GROUPS`, or "internal" (hidden from the table, explained in JSON).
    label : str
        What it is, with its definition where more than one is in use.
    si_unit : str
        Unit of the SI column.
    ring_unit : str
        Unit of the ring-unit column ('' for none).
    scale : str
        How a stored value becomes ring units: "v" (/ r_p Ω), "v2" (/ (r_p Ω)²),
        "rate" (x orbital period), "visc" (/ r_p² Ω), "rp" (stored in r_p already:
        x r_p for SI), or "" (no ring unit).
    needs : str
        "" (always computed), "gravity" (only with self-gravity), "T2" (only
        meaningful when the ring does not fill the box) or "sizes" (only with a size
        distribution; with one size it repeats another row).
    last : bool
        Show the last recorded value (a running maximum), not the window's mean.
    """

    key: str
    group: str
    label: str
    si_unit: str
    ring_unit: str = ""
    scale: str = ""
    needs: str = ""
    last: bool = False


_V, _TH, _I, _P, _G, _H = GROUPS

QUANTITIES: tuple[Quantity, ...] = (
    Quantity("c_x", _V, "c_x radial, local 20 r_p RVE (the paper's)", "m/s", "r_p Omega", "v"),
    Quantity("c_y", _V, "c_y azimuthal, local RVE (the paper's)", "m/s", "r_p Omega", "v"),
    Quantity("c_z", _V, "c_z vertical, local RVE (the paper's)", "m/s", "r_p Omega", "v"),
    Quantity("T_g", _V, "T_g granular temperature, local RVE (the paper's)", "m^2/s^2",
             "(r_p Omega)^2", "v2"),
    Quantity("c_x_box", _V, "c_x radial, box RMS (REBOUND, Salo)", "m/s", "r_p Omega", "v"),
    Quantity("c_y_box", _V, "c_y azimuthal, box RMS", "m/s", "r_p Omega", "v"),
    Quantity("c_z_box", _V, "c_z vertical, box RMS", "m/s", "r_p Omega", "v"),
    Quantity("T_g_box", _V, "T_g granular temperature, box RMS", "m^2/s^2", "(r_p Omega)^2", "v2"),
    Quantity("c_x_box_mw", _V, "c_x radial, box RMS, mass-weighted", "m/s", "r_p Omega", "v",
             needs="sizes"),
    Quantity("c_y_box_mw", _V, "c_y azimuthal, box RMS, mass-weighted", "m/s", "r_p Omega",
             "v", needs="sizes"),
    Quantity("c_z_box_mw", _V, "c_z vertical, box RMS, mass-weighted", "m/s", "r_p Omega", "v",
             needs="sizes"),
    Quantity("T_g_box_mw", _V, "T_g granular temperature, box RMS, mass-weighted", "m^2/s^2",
             "(r_p Omega)^2", "v2", needs="sizes"),
    Quantity("T_trans", _V, "T_trans translational temperature, mass-weighted (friction)",
             "m^2/s^2", "(r_p Omega)^2", "v2"),
    Quantity("T_rot", _V, "T_rot spin temperature (friction)", "m^2/s^2", "(r_p Omega)^2",
             "v2"),
    Quantity("rot_trans_ratio", _V, "random rotational / random translational energy", "1"),
    Quantity("rot_trans_ratio_total", _V, "rotational (mean spin too) / random translational "
             "energy", "1"),
    Quantity("spin_z_per_Omega", _V, "mean spin about z / Omega (rotating frame)", "1"),
    Quantity("t_v", _TH, "t_v thickness sqrt(12<z^2>), about z = 0 (the paper's)", "m", "r_p",
             "rp"),
    Quantity("t_v_centred", _TH, "t_v thickness, about the mean height", "m", "r_p", "rp"),
    Quantity("w_r", _TH, "w_r effective radial width", "m", "r_p", "rp", needs="T2"),
    Quantity("tau", _TH, "tau optical depth", "1"),
    Quantity("r_mean", _TH, "mean particle radius (r_p = sum r^3 / sum r^2)", "m",
             needs="sizes"),
    Quantity("sigma", _TH, "sigma surface density", "kg/m^2"),
    Quantity("n_s", _TH, "n_s number density", "1/m^3"),
    Quantity("omega_c", _I, "omega_c per particle, each impact once (the paper's)", "1/s",
             "per orbit", "rate"),
    Quantity("omega_c_both", _I, "omega_c per particle, each impact for both partners",
             "1/s", "per orbit", "rate"),
    Quantity("p_z", _P, "p_z vertical pressure across z = 0, total", "Pa"),
    Quantity("p_z_coll", _P, "p_z collisional part", "Pa"),
    Quantity("p_z_str", _P, "p_z streaming part", "Pa"),
    Quantity("p_z_grav", _P, "p_z gravitational part", "Pa", needs="gravity"),
    Quantity("p_x", _P, "p_x radial pressure across x = 0, total", "Pa"),
    Quantity("p_x_coll", _P, "p_x collisional part", "Pa"),
    Quantity("p_x_str", _P, "p_x streaming part", "Pa"),
    Quantity("p_x_grav", _P, "p_x gravitational part", "Pa", needs="gravity"),
    Quantity("Pi_str_xy", _P, "Pi_xy streaming stress (vertically integrated)", "N/m"),
    Quantity("nu_trans", _P, "nu translational viscosity", "m^2/s", "r_p^2 Omega", "visc"),
    Quantity("nu_coll", _P, "nu collisional viscosity", "m^2/s", "r_p^2 Omega", "visc"),
    Quantity("nu_grav", _P, "nu gravitational viscosity", "m^2/s", "r_p^2 Omega", "visc",
             needs="gravity"),
    Quantity("Q", _G, "Toomre Q, local c_x (the paper's)", "1"),
    Quantity("Q_box", _G, "Toomre Q, box-RMS c_x", "1"),
    Quantity("u", _H, "u centre-of-mass radial velocity (invariant, 0 at start)", "m/s",
             "r_p Omega", "v"),
    Quantity("w", _H, "w mean y' - Psi x (invariant, 0 at start)", "m/s", "r_p Omega", "v"),
    Quantity("overlapping", _H, "pairs in contact at an output", "1"),
    Quantity("max_overlap", _H, "largest overlap in the run / smaller radius", "1",
             last=True),
    Quantity("n_rve", _HIDDEN, "mean particles per 20 r_p RVE (sample of c_x, c_y, c_z, "
             "T_g)", "1"),
    Quantity("n_cross_z", _HIDDEN, "particle crossings of z = 0 between outputs (sample of "
             "p_z_str)", "1"),
    Quantity("n_cross_x", _HIDDEN, "particle crossings of x = 0 between outputs (sample of "
             "p_x_str)", "1"),
)
_BY_KEY = {q.key: q for q in QUANTITIES}
#: Recorded series a summary does not average (bookkeeping), or shows in other words:
#: spin_z is spin_z_per_Omega in SI.
NOT_SUMMARISED = frozenset({"t", "N", "M", "rp", "Omega", "impacts", "spin_z"})

# What the steady-state detector of a Patch run tests (ringplug.patch).
_TESTED = ("T_g", "the local granular temperature")


@dataclass(frozen=True)
class RingUnits:
    """The scales of the ring-unit columns.

    Attributes
    ----------
    rp : float
        Mean particle radius r_p (m).
    Omega : float
        Orbital frequency at the patch (rad/s); NaN when the file does not say.
    """

    rp: float
    Omega: float

    @property
    def period(self) -> float:
        """Orbital period 2π/Ω (s)."""
        return 2.0 * math.pi / self.Omega

    def factor(self, scale: str) -> float:
        """Multiplier from a stored value to ring units for a `Quantity.scale`."""
        rp, om = self.rp, self.Omega
        return {"v": 1.0 / (rp * om), "v2": 1.0 / (rp * om) ** 2, "rate": self.period,
                "visc": 1.0 / (rp * rp * om), "rp": 1.0}.get(scale, math.nan)


def ring_units(rec: Any) -> RingUnits:
    """r_p and Ω of a run record (`ringplug.io.RunRecord`)."""
    ts = rec.timeseries
    rp = float(np.asarray(ts["rp"])[-1]) if len(ts.get("rp", ())) else float(
        rec.config.get("radius", 1.0))
    om = float(np.asarray(ts["Omega"])[0]) if len(ts.get("Omega", ())) else math.nan
    return RingUnits(rp, om)


def _num(v: Any) -> float:
    return float(v) if isinstance(v, (int, float, np.integer, np.floating)) \
        and not isinstance(v, bool) else math.nan


def _computed(q: Quantity, config: Mapping[str, Any], summary: Mapping[str, Any]) -> bool:
    if q.needs == "gravity" and config.get("gravity", "none") == "none":
        return False
    if q.needs == "T2" and config.get("box", "T1") == "T1":
        return False
    if q.needs == "sizes" and not config.get("size_distribution"):
        return False
    return math.isfinite(_num(summary.get(f"{q.key}_mean")))


# ------------------------------------------------------------------ the scene ---

def box_size(config: Mapping[str, Any]) -> tuple[float, float]:
    """The patch's box (m) from a configuration: box_x, box_y or the T1/T2 defaults."""
    rp = float(config.get("radius", 1.0))
    lx = config.get("box_x") or (3000.0 if config.get("box") == "T2" else 300.0) * rp
    ly = config.get("box_y") or 300.0 * rp
    return float(lx), float(ly)


def _body_text(c: Mapping[str, Any]) -> str:
    if c.get("preset"):
        body = f"preset {c['preset']!r}"
    elif c.get("GM") is not None:
        body = f"multipole GM = {c['GM']:.6g} m^3/s^2, R = {c['R']:.6g} m, J = {c.get('J')}"
    elif c.get("frequencies") is not None:
        om, kap, nu = c["frequencies"]
        return f"frequencies Omega, kappa, nu = {om:.5g}, {kap:.5g}, {nu:.5g} rad/s"
    else:
        saturn = (abs(c.get("mass", 0) - 5.68e26) < 1e21 and abs(c.get("density", 0) - 687) < 1e-6)
        body = ("homogeneous spheroid of Saturn's mass and density" if saturn else
                f"homogeneous spheroid M = {c.get('mass'):.4g} kg, rho = "
                f"{c.get('density'):.4g} kg/m^3") + f", theta = {c.get('theta'):g}"
    if c.get("scaled_frequencies") is not None:
        body += f", scaled frequencies kappa*, Omega*, nu* = {c['scaled_frequencies']}"
    return f"{body}, r_gc = {c.get('r_gc', math.nan):.6g} m"


def scene_text(config: Mapping[str, Any], n_particles: int | None = None,
               orbits: float | None = None, *, short: bool = False,
               rp: float | None = None, asked: float | None = None) -> str:
    """One line naming a run's scene: body, θ, box, τ0, N, ε, gravity, length.

    Parameters
    ----------
    config : mapping
        A run's configuration (`PatchConfig.to_dict()` or a run file's /config).
    n_particles : int, optional
        N as run (else the configuration's N, if given).
    orbits : float, optional
        Run length in orbits (else the configuration's ``orbits``).
    short : bool
        A title-length version (θ, τ0, ε, gravity, N).
    rp : float, optional
        The run's r_p (m; the ``rp`` series): for a size distribution sum r³/sum r²,
        not the ``radius`` key.
    asked : float, optional
        The asked run length in orbits, for a run that has not reached it: the line
        then gives both ("1 orbit asked, 0.25 orbits reached").
    """
    c = config
    mixed = c.get("size_distribution") is not None
    rp = float(rp) if rp is not None else float(c.get("radius", 1.0))
    n = n_particles if n_particles is not None else c.get("N")
    grav = c.get("gravity", "none")
    grav_text = "no self-gravity" if grav == "none" else f"self-gravity {grav!r}"
    if short:
        theta = f"theta = {c['theta']:g}, " if c.get("frequencies") is None and not \
            c.get("preset") and c.get("GM") is None else ""
        eps = eps_text(c.get("eps_n"), short=True)
        fill = (f"tau0 = {c.get('tau0', math.nan):g}, " if c.get("N") is None
                else "")   # N given: tau0 was not used (N follows)
        return (f"{theta}{fill}eps = {eps}, "
                f"{grav_text}" + (f", N = {n}" if n is not None else ""))
    lx, ly = box_size(c)
    length = orbits if orbits is not None else c.get("orbits")
    box = (f"{lx:g} x {ly:g} m, r_p = {rp:g} m (sum r^3/sum r^2 of the sizes)" if mixed
           else f"{lx / rp:g} x {ly / rp:g} r_p, r_p = {rp:g} m")
    fill = (f"N = {c['N']} (given; tau0 not used)" if c.get("N") is not None else
            f"tau0 = {c.get('tau0', math.nan):g}" + (f" (N = {n})" if n is not None else ""))
    return (f"{_body_text(c)}; {c.get('box', 'T1')} box {box}, {fill}"
            + f", eps_n = {eps_text(c.get('eps_n'), c.get('eps_v_c'), c.get('eps_p'))}, "
              f"{grav_text}, dt = {c.get('dt'):g} s"
            + (f", {orbits_text(length)}" if length is not None and asked is None else "")
            + (f", {orbits_text(asked)} asked, {orbits_text(length)} reached"
               if length is not None and asked is not None else ""))


def orbits_text(n: float) -> str:
    """A run length in orbits, in words: "1 orbit", "0.5 orbits", "40 orbits"."""
    return f"{n:.4g} orbit" + ("" if f"{n:.4g}" == "1" else "s")


def eps_text(eps_n: float | str | None, v_c: float | None = None,
             p: float | None = None, *, short: bool = False) -> str:
    """The normal restitution as text: a number, or Bridges' law with its constants.

    Parameters
    ----------
    eps_n : float or "bridges"
        The configuration's ``eps_n``.
    v_c, p : float, optional
        ``eps_v_c`` (m/s) and ``eps_p`` of the Bridges law.
    short : bool
        A title-length version: "Bridges" for the law.
    """
    if isinstance(eps_n, str):
        if eps_n == "bridges" and short:
            return "Bridges"
        if eps_n == "bridges":
            law = "min(1, (v_n/v_c)^-p)" if v_c is None or p is None else \
                f"min(1, (v_n/{v_c:g} m/s)^-{p:g})"
            return f"{law} (Bridges)"
        return eps_n
    if eps_n is None:
        return "?"
    return f"{float(eps_n):g}"


# -------------------------------------------------------- not steady: how long ---

def longer_run_advice(t: Sequence[float], series: Sequence[float], period: float,
                      *, min_blocks: int = 8, name: str = "the series") -> dict[str, Any]:
    """How long a run whose ``series`` is not steady would have to be, from its relaxation.

    The series is fitted with ``a + b exp(-t/t_relax)`` (least squares).  A steady
    window needs (1) the transient to have decayed below half the error of the mean,
    at t_s = t_relax ln(|b| / (err/2)), and (2) at least ``min_blocks`` blocks as
    long as the series' correlation time (the blocking level of the fit residuals),
    and the detector averages at least the last half of a run: the total length is
    T = max(2 t_s, t_s + min_blocks B dt) (B samples per block, dt the cadence).

    Parameters
    ----------
    t : sequence of float
        Sample times (s), fixed cadence.
    series : sequence of float
        The quantity tested for a steady state.
    period : float
        Orbital period (s), for the answer in orbits.
    min_blocks : int
        Blocks a steady window needs (as `ringplug.diagnostics.steady_state`).
    name : str
        The series' name, for the ``how`` text.

    Returns
    -------
    dict
        ``t_relax`` (s; NaN if no decay was measured), ``t_relax_orbits``,
        ``total_orbits`` (the length estimated to reach a detected steady state;
        NaN if it could not be estimated), ``more_orbits`` (beyond the run's end),
        ``how`` (one line: what the estimate rests on).
    """
    from scipy.optimize import curve_fit

    from .diagnostics import block_average

    tt = np.asarray(t, dtype=float)
    y = np.asarray(series, dtype=float)
    ok = np.isfinite(tt) & np.isfinite(y)
    tt, y = tt[ok], y[ok]
    end = float(tt[-1]) if tt.size else math.nan
    out = {"t_relax": math.nan, "t_relax_orbits": math.nan, "total_orbits": math.nan,
           "more_orbits": math.nan, "how": ""}
    if tt.size < 16:
        out["how"] = f"only {tt.size} samples: too few to measure a relaxation"
        return out
    t0, span = float(tt[0]), float(tt[-1] - tt[0])
    dt = span / (tt.size - 1)
    tail = y[3 * y.size // 4:]
    guess = (float(tail.mean()), float(y[0] - tail.mean()), span / 4.0)
    try:
        (a, b, tr), _ = curve_fit(lambda x, a, b, tr: a + b * np.exp(-(x - t0) / tr), tt, y,
                                  p0=guess, bounds=([-np.inf, -np.inf, dt], [np.inf] * 3),
                                  maxfev=5000)
    except (RuntimeError, ValueError):
        tr = math.nan
    if not (math.isfinite(tr) and tr < 20.0 * span):
        ba = block_average(y[y.size // 2:])
        total = 2.0 * (end - t0) + 2.0 * min_blocks * ba.block_size * dt
        out.update(total_orbits=total / period, more_orbits=(total - end) / period,
                   how="no exponential relaxation found in the series; from its "
                       f"correlation time ({ba.block_size * dt / period:.3g} orbits a block)")
        return out
    resid = y - (a + b * np.exp(-(tt - t0) / tr))
    # statistical inefficiency of the noise: blocking underestimates it on a short series,
    # so also from the lag-1 autocorrelation phi (exact for AR(1) noise: (1+phi)/(1-phi))
    # (on the second half: the start of the fit's residual is the transient's misfit)
    late = resid[resid.size // 2:]
    rc = late - late.mean()
    phi = float(np.dot(rc[:-1], rc[1:]) / np.dot(rc, rc)) if np.any(rc) else 0.0
    phi = min(max(phi, 0.0), 0.99)
    g = max(1.0, block_average(late).g, (1.0 + phi) / (1.0 - phi))
    n_win = _samples_for_blocks(g, min_blocks)
    window = 1.25 * n_win * dt  # a margin: the blocking level is a power of two
    err = float(np.std(late, ddof=1)) * math.sqrt(g / n_win)
    settle = tr * max(0.0, math.log(abs(b) / (0.5 * err))) if err > 0 else 5.0 * tr
    total = t0 + max(2.0 * settle, settle + window)
    how = (f"{name} relaxes in {tr / period:.3g} orbits (fit a + b exp(-t/t_relax)) and stays "
           f"correlated over ~{g * dt / period:.2g} orbits; {min_blocks} blocks need "
           f"{window / period:.3g} steady orbits")
    if total <= 1.05 * end:
        total = 2.0 * end
        how += "; the run is that long already but was not found steady: twice as long"
    out.update(t_relax=float(tr), t_relax_orbits=float(tr) / period,
               total_orbits=total / period, more_orbits=max(0.0, total - end) / period,
               how=how)
    return out


def _samples_for_blocks(g: float, min_blocks: int) -> int:
    """Samples a window needs for `block_average` to give ``min_blocks`` blocks at a
    statistical inefficiency g: its level is the smallest power of two B with
    B^3 > 2 n g^2, and it gives n // B blocks."""
    n = 16
    while True:
        B = 1
        while B**3 <= 2.0 * n * g * g:
            B *= 2
        if n // B >= min_blocks:
            return n
        n = int(n * 1.05) + 1


# ----------------------------------------------------------------- summaries ---

def _pm(mean: float, err: float) -> str:
    """``mean ± err`` with the mean to the error's second significant digit."""
    if not math.isfinite(mean):
        return "nan"
    if not (math.isfinite(err) and err > 0):
        return f"{mean:.6g}" + ("" if err == 0 else " +- nan")
    mag = max(abs(mean), err)
    if mag >= 1e5 or mag < 1e-3:
        exp = int(math.floor(math.log10(mag)))
        m, e = mean / 10**exp, err / 10**exp
        d = max(0, min(8, 1 - int(math.floor(math.log10(e)))))
        return f"({m:.{d}f} +- {e:.{d}f})e{exp:+d}"
    d = max(0, min(8, 1 - int(math.floor(math.log10(err)))))
    return f"{mean:.{d}f} +- {err:.{d}f}"


def _steady_part(rec: Any, units: RingUnits) -> dict[str, Any]:
    s, ts = rec.summary, rec.timeseries
    steady = bool(s.get("steady"))
    t = np.asarray(ts.get("t", ()), dtype=float)
    end = float(t[-1]) if t.size else math.nan
    key, what = s.get("steady_quantity", _TESTED[0]), _TESTED[1]
    d: dict[str, Any] = {"steady": steady, "tested": key, "tested_label": what,
                         "reason": s.get("steady_reason", ""), "t_end": end,
                         "t_end_orbits": end / units.period}
    if steady:
        t0 = _num(s.get("t_steady"))
        d.update(window_start=t0, window_start_orbits=t0 / units.period)
    else:
        # Patch averages the last half of a run without a steady state
        t0 = float(t[t.size // 2]) if t.size else math.nan
        d.update(window_start=t0, window_start_orbits=t0 / units.period)
        if key in ts and t.size:
            d["advice"] = longer_run_advice(t, ts[key], units.period, name=key)
    return d


def summary_dict(rec: Any, path: str = "") -> dict[str, Any]:
    """A run record's summary as plain data (what ``ringplug show --json`` prints).

    Parameters
    ----------
    rec : ringplug.io.RunRecord
        The run file's contents (`ringplug.io.read_run`).
    path : str
        The file's name, for the record.

    Returns
    -------
    dict
        ``file``, ``provenance``, ``scene`` (text and configuration), ``ring_units``,
        ``steady`` (tested quantity, window, reason; for a run that is not steady the
        ``advice`` of `longer_run_advice`), ``groups`` (each a name and its
        quantities: key, label, definition, mean, error, unit, and ``ring`` = mean,
        error, unit in ring units where there is one), ``internal`` (hidden
        counters with what they are), ``contacts`` (what the step does to an
        isolated impact) and ``totals``.
    """
    s, c, ts = rec.summary, rec.config, rec.timeseries
    units = ring_units(rec)
    n = int(np.asarray(ts["N"])[-1]) if len(ts.get("N", ())) else c.get("N")
    t = np.asarray(ts.get("t", ()), dtype=float)
    orbits = float(t[-1]) / units.period if t.size else None
    # an unfinished run's scene gives the length asked beside the length reached
    asked = (None if rec.attrs.get("complete") else
             c["t_end"] / units.period if c.get("t_end") is not None else c.get("orbits"))
    out: dict[str, Any] = {
        "file": path,
        "provenance": {k: rec.attrs.get(k) for k in ("ringplug_version", "rebound_version",
                                                     "reboundx_version", "seed")},
        "complete": bool(rec.attrs.get("complete")),
        "error": rec.attrs.get("error") or None,
        "scene": {"text": scene_text(c, n, 0.0 if orbits is None and asked is not None
                                     else orbits, rp=units.rp, asked=asked), "N": n,
                  "orbits": orbits, "config": dict(c)},
        "ring_units": {"r_p": units.rp, "Omega": units.Omega, "period": units.period,
                       "velocity": units.rp * units.Omega},
    }
    if not s:
        out["steady"] = None
        out["groups"] = []
        return out
    out["steady"] = _steady_part(rec, units)
    groups: dict[str, list[dict[str, Any]]] = {g: [] for g in GROUPS}
    internal = []
    for q in QUANTITIES:
        if not _computed(q, c, s):
            continue
        mean, err = _num(s.get(f"{q.key}_mean")), _num(s.get(f"{q.key}_err"))
        if q.last and len(ts.get(q.key, ())):
            mean, err = float(np.asarray(ts[q.key])[-1]), 0.0
        si = units.rp if q.scale == "rp" else 1.0
        row: dict[str, Any] = {"key": q.key, "label": q.label, "mean": mean * si,
                               "error": err * si, "unit": q.si_unit}
        if q.key in DEFINITIONS:
            row["definition"] = DEFINITIONS[q.key]
        if q.ring_unit:
            f = units.factor(q.scale)
            row["ring"] = {"mean": mean * f, "error": err * f, "unit": q.ring_unit}
        (internal if q.group == _HIDDEN else groups[q.group]).append(row)
    out["groups"] = [{"name": g, "quantities": rows} for g, rows in groups.items() if rows]
    out["internal"] = internal
    if math.isfinite(_num(s.get("eps_effective"))):
        out["contacts"] = {"scheme": s.get("contact_scheme"),
                           "eps_effective": _num(s.get("eps_effective")),
                           "eps_effective_spread": _num(s.get("eps_effective_spread")),
                           "t_contact_effective": _num(s.get("t_contact_effective")),
                           "eps_n": c.get("eps_n")}
    if len(ts.get("impacts", ())):
        out["totals"] = {"impacts": int(np.asarray(ts["impacts"])[-1])}
    return out


def _steady_lines(st: dict[str, Any], path: str = "", has_means: bool = True) -> list[str]:
    what = f"{st['tested']} ({st['tested_label']})"
    if st["steady"]:
        return [f"steady state: reached in {what} from {st['window_start_orbits']:.3g} orbits "
                f"(t = {st['window_start']:.4g} s); means over {st['window_start_orbits']:.3g}"
                f"-{st['t_end_orbits']:.3g} orbits"]
    lines = [f"steady state: NOT reached in {what}: {st['reason'].removeprefix('not steady: ')}"]
    if has_means:
        lines.append(f"  the means below are over the last half of the run "
                     f"({st['window_start_orbits']:.3g}-{st['t_end_orbits']:.3g} orbits), "
                     "which is not steady: they still carry the transient")
    adv = st.get("advice") or {}
    more = adv.get("more_orbits", math.nan)
    if math.isfinite(more):
        total = _round_up(adv["total_orbits"])
        extra = max(0.0, float(total) - st["t_end_orbits"])
        lines.append(f"  run about {extra:.0f} orbits more ({total} in all; {adv['how']}): "
                     f"{resume_command(path)} --orbits {total}")
    elif adv.get("how"):
        lines.append(f"  how much longer: unknown ({adv['how']})")
    return lines


def resume_command(path: str = "") -> str:
    """The shell command that continues the run file ``path`` (``FILE`` if unknown)."""
    return f"ringplug run -o {shlex.quote(path) if path else 'FILE'} --resume"


def _round_up(x: float) -> str:
    """A generous round number of orbits (2 significant digits, up)."""
    if not (math.isfinite(x) and x > 0):
        return "0"
    mag = 10 ** max(0, int(math.floor(math.log10(x))) - 1)
    return f"{math.ceil(x / mag) * mag:g}"


def format_summary(rec: Any, path: str = "") -> str:
    """The summary table of ``ringplug run`` and ``ringplug show`` (text)."""
    d = summary_dict(rec, path)
    p = d["provenance"]
    lines = [f"{path}: ringplug {p['ringplug_version']}, REBOUND {p['rebound_version']}, "
             f"REBOUNDx {p['reboundx_version']}, seed {p['seed']}"
             + ("" if d["complete"] else " (not complete: stopped by the error below)"
                if d["error"] else f" (not complete: {resume_command(path)} continues it)"),
             f"scene: {d['scene']['text']}"]
    if d["error"]:
        lines.append(f"stopped by an error: {d['error']}")
    if d["steady"] is None:
        lines.append("no summary yet (the run stopped at the error above; resuming it with the "
                     "same configuration meets the error again)" if d["error"] else
                     f"no summary yet (the run has not finished: {resume_command(path)})")
        return "\n".join(lines)
    lines += _steady_lines(d["steady"], path, has_means=bool(d["groups"]))
    u = d["ring_units"]
    lines.append(f"ring units: r_p = {u['r_p']:g} m, Omega = {u['Omega']:.6g} rad/s, "
                 f"r_p Omega = {u['velocity']:.4g} m/s, one orbit = {u['period']:.6g} s")
    if "contacts" in d:
        k = d["contacts"]
        lines.append(f"contacts: {k['scheme']} scheme; an isolated impact at this dt has "
                     f"eps = {k['eps_effective']:.6g} (asked {eps_text(k['eps_n'])}), duration "
                     f"{k['t_contact_effective']:.4g} s")
    if not d["groups"]:
        lines.append("no means: the run is too short to average anything")
    width = max((len(q["label"]) for g in d["groups"] for q in g["quantities"]), default=0) + 2
    for g in d["groups"]:
        lines.append("")
        name = g["name"]
        if name == _G and d["scene"]["config"].get("gravity", "none") == "none":
            name = "Q (no self-gravity in this run: for reference)"
        lines.append(f"{name:<{width}}  {'SI':<32}{'ring units'}")
        for q in g["quantities"]:
            si = f"{_pm(q['mean'], q['error'])} {q['unit'] if q['unit'] != '1' else ''}"
            ring = q.get("ring")
            rt = f"{_pm(ring['mean'], ring['error'])} {ring['unit']}" if ring else ""
            lines.append(f"  {q['label']:<{width - 2}}  {si:<32}{rt}".rstrip())
    if d.get("totals"):
        lines.append(f"  impacts in the whole run: {d['totals']['impacts']}")
    lines.append("")
    lines.append("local RVE: each particle's velocity about the mean of its 20 r_p "
                 "neighbourhood (the paper's Appendix C); box RMS: about the box mean "
                 "(hard-sphere codes); errors: 1 sigma, block averaging")
    return "\n".join(lines)


# ----------------------------------------------------------------- comparing ---

def compare_rows(records: Sequence[Any], names: Sequence[str]) -> dict[str, Any]:
    """The summaries of several runs, quantity by quantity (``ringplug compare --json``).

    Returns
    -------
    dict
        ``runs`` (name, scene, steady, and the configuration keys that differ
        between the runs) and ``quantities`` (key, group, label, unit, ring unit,
        and per run mean, error, ring mean, ring error; NaN where a run does not
        compute the quantity).
    """
    dicts = [summary_dict(r, n) for r, n in zip(records, names, strict=True)]
    configs = [r.config for r in records]
    keys = sorted({k for c in configs for k in c})
    differ = [k for k in keys if len({repr(c.get(k)) for c in configs}) > 1]
    runs = [{"file": n, "scene": d["scene"]["text"],
             "steady": (d["steady"] or {}).get("steady"),
             "window_start_orbits": (d["steady"] or {}).get("window_start_orbits"),
             "differs": {k: c.get(k) for k in differ}}
            for n, d, c in zip(names, dicts, configs, strict=True)]
    table = []
    for q in QUANTITIES:
        if q.group == _HIDDEN:
            continue
        per = []
        for d in dicts:
            hit = next((x for g in d["groups"] for x in g["quantities"] if x["key"] == q.key),
                       None)
            ring = (hit or {}).get("ring") or {}
            per.append({"mean": hit["mean"] if hit else math.nan,
                        "error": hit["error"] if hit else math.nan,
                        "ring_mean": ring.get("mean", math.nan),
                        "ring_error": ring.get("error", math.nan)})
        if all(not math.isfinite(p["mean"]) for p in per):
            continue
        table.append({"key": q.key, "group": q.group, "label": q.label, "unit": q.si_unit,
                      "ring_unit": q.ring_unit, "runs": per})
    return {"runs": runs, "differ": differ, "quantities": table}


def format_compare(records: Sequence[Any], names: Sequence[str], *,
                   ring: bool = True) -> str:
    """Several runs side by side (``ringplug compare``): ring units where there are
    some (``ring=True``), else SI."""
    d = compare_rows(records, names)
    lines = []
    for i, r in enumerate(d["runs"]):
        steady = ("steady from {:.3g} orbits".format(r["window_start_orbits"])
                  if r["steady"] else "NOT steady (means of the last half)")
        diff = ", ".join(f"{k} = {v}" for k, v in r["differs"].items())
        lines.append(f"[{i + 1}] {r['file']}: {steady}" + (f"; {diff}" if diff else ""))
    lines.append(f"scene of [1]: {d['runs'][0]['scene']}")
    scales = {(ring_units(r).rp, ring_units(r).Omega) for r in records}
    if ring and len(scales) > 1:
        lines.append("ring units: each run's own r_p and Omega (they differ here; --si "
                     "compares in SI units)")
    labw = max((len(q["label"]) for q in d["quantities"]), default=0) + 4
    no_gravity = [i + 1 for i, r in enumerate(records)
                  if r.config.get("gravity", "none") == "none"]
    unitw = max((len(q["ring_unit"] if ring and q["ring_unit"] else q["unit"])
                 for q in d["quantities"]), default=0) + 2
    colw = 26
    group = None
    for q in d["quantities"]:
        if q["group"] != group:
            group = q["group"]
            title = group
            if group == _G and no_gravity:
                title = ("Q (no self-gravity in these runs: for reference)"
                         if len(no_gravity) == len(records) else
                         f"{group} (Q of {', '.join(f'[{i}]' for i in no_gravity)}, "
                         "runs without self-gravity: for reference)")
            lines.append("")
            head = f"{'unit':<{unitw}}" + "".join(
                f"{f'[{i + 1}]':<{colw}}" for i in range(len(d["runs"])))
            if len(title) > labw - 2:  # a long title gets its own line: columns stay put
                lines.extend([title, f"{'':<{labw}}{head}".rstrip()])
            else:
                lines.append(f"{title:<{labw}}{head}".rstrip())
        use_ring = ring and q["ring_unit"]
        unit = q["ring_unit"] if use_ring else (q["unit"] if q["unit"] != "1" else "")
        cells = [_pm(p["ring_mean"], p["ring_error"]) if use_ring else
                 _pm(p["mean"], p["error"]) for p in q["runs"]]
        lines.append(f"  {q['label']:<{labw - 2}}{unit:<{unitw}}"
                     + "".join(f"{c:<{colw}}" for c in cells).rstrip())
    return "\n".join(lines)

r"""Cross-check a ring patch against stock REBOUND: the same scene in both codes.

`crosscheck` builds, for a `PatchConfig`, the stock-REBOUND equivalent of the scene
from the **same initial particles** (`stock_rebound`): REBOUND's ``sei`` integrator
with ``OMEGA`` = Omega (and ``OMEGAZ`` = nu when nu != Omega), the ``shear``
boundary, hard spheres (``collision = "tree"``, ``collision_resolve =
"hardsphere"``) with the constant restitution eps_n as REBOUND's
``coefficient_of_restitution`` (a Python callback in stock REBOUND, called once
per resolved collision: that is stock REBOUND's own cost), and, when the scene has
self-gravity, REBOUND's own gravity with ghost boxes.  It runs ringplug and
REBOUND side by side as Dask tasks (several seeds if asked), measures both with
the same functions (`ringplug.diagnostics.snapshot`) at the same times, and
reports every quantity in both codes with its error, their ratio and whether
they agree, the CPU time of each code and the speed-up, and a figure of the two
time series overlaid.

Like with like
--------------
* Dispersions in both definitions, labelled (`ringplug.diagnostics.DEFINITIONS`):
  the box RMS about the mean shear flow (``c_x_box`` ..., what REBOUND and Salo's
  codes report) and the paper's local RVE estimator (``c_x`` ...); T_g and Q in
  both; t_v about z = 0 (the paper) and about the mean height.
* Impacts with one counting rule in both codes: a pair counts once per impact if
  its normal approach speed is at least ``impact_threshold`` Omega rp (default
  0.1 Omega rp).  ringplug: the contact force's ``min_impact_speed`` (a pair
  counts when it starts to overlap and approaches at least that fast);
  REBOUND: a resolved hard-sphere collision whose normal approach speed (the
  speed REBOUND passes to ``coefficient_of_restitution``) is at least that.
  The threshold keeps REBOUND's re-detections of slowly separating, still
  overlapping pairs (tidal and shear drifts ~3 Omega^2 rp dt) and soft-contact
  chatter out of both counts.  Reported as omega_c (each impact once, the paper)
  and omega_c_both (for both partners, 2x).  REBOUND also resolves, and so counts,
  a pair again when it is found approaching while it still overlaps from an earlier
  step (in aggregates: pushed back by a third particle or by gravity); ringplug
  counts a pair only when it comes into contact.  omega_c_onset counts in REBOUND
  only the pairs that did not overlap one step earlier (their relative motion over
  the step taken back in free flight): ringplug's rule in both codes (in ringplug
  it equals omega_c).
* Averages over the same window in both codes (the last ``1 - t_start`` of the
  run, second half by default) with blocking errors (`block_average`); with
  several seeds the mean over seeds, its error the larger of the propagated
  errors and the seeds' scatter.
* Agreement: within 3 combined standard errors ("3 sigma"), and within the
  larger of 3 sigma and a systematic allowance for soft vs hard spheres
  (`SYSTEMATIC`, measured: see `SYSTEMATIC`).

Scenes stock REBOUND cannot represent are refused (`unsupported`) with the reason.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rebound

from . import checks
from .body import Frequencies
from .config import config_frequencies
from .contact import bridges_restitution
from .diagnostics import (
    DEFINITIONS,
    Box,
    ParticleState,
    block_average,
    impact_frequency,
    particle_state,
    snapshot,
    steady_state,
)
from .patch import Patch, PatchConfig, config_from_mapping
from .report import eps_text

__all__ = [
    "QUANTITIES",
    "SYSTEMATIC",
    "CrosscheckResult",
    "StockRebound",
    "crosscheck",
    "preflight",
    "stock_rebound",
    "unsupported",
]

QUANTITIES = ("c_x_box", "c_y_box", "c_z_box", "T_g_box", "Q_box",
              "c_x_box_mw", "c_z_box_mw", "T_g_box_mw",
              "c_x", "c_y", "c_z", "T_g", "Q",
              "t_v", "t_v_centred", "omega_c", "omega_c_both", "omega_c_onset")
"""The quantities compared, in table order (definitions: `DEFINITIONS`)."""

SYSTEMATIC: dict[str, float] = {
    # Soft spheres (ringplug) and hard spheres (REBOUND) are different models of the
    # same ring: a soft contact lasts t_contact (1e-3 orbit), and ghill's single force
    # evaluation per step gives the dashpot a lagged velocity, so at dt = 2.5 s an
    # isolated impact restitutes 0.0883 for eps_n = 0.1 and 0.4944 for eps_n = 0.5.
    # Measured against stock REBOUND hard spheres from the same particles (box-RMS,
    # 80-110 orbits, two seeds): c_x ratio 0.966 +- 0.009 (tau = 0.25, eps 0.5 and
    # tau = 0.05, eps 0.1, ghill at 2.5 s), T_g 0.934 +- 0.013 and 0.941 +- 0.011;
    # with rk4 at 2.5 s 0.979-0.991 and 0.965-0.985.  So: 4 % on a dispersion (and on
    # Q and t_v, proportional to c_x and c_z / nu), 7 % on T_g (a square of c).
    "c_x_box": 0.04, "c_y_box": 0.04, "c_z_box": 0.04, "T_g_box": 0.07, "Q_box": 0.04,
    "c_x": 0.04, "c_y": 0.04, "c_z": 0.04, "T_g": 0.07, "Q": 0.04,
    "t_v": 0.04, "t_v_centred": 0.04,
    # The same dispersions mass-weighted (equal to the above for identical particles).
    "c_x_box_mw": 0.04, "c_z_box_mw": 0.04, "T_g_box_mw": 0.07,
    # The dashpot slows a pair between touch and the first sample of its overlap
    # (by up to ~30 % within one 2.5 s step), so ringplug sees lower approach speeds
    # and misses impacts just above the threshold: 15 %, measured 0.9-1.0 in
    # non-gravitating tau = 0.25 rings.  (Self-gravitating rings count 0.79 +- 0.03 of
    # REBOUND's impacts with this rule, mostly REBOUND's re-resolutions of pairs still
    # overlapping from an earlier step, 12-21 % of its count there; omega_c_onset
    # leaves them out, and ringplug was then 0.79-0.96 of REBOUND over 3-orbit
    # comparisons: reported, not hidden.)
    "omega_c": 0.15, "omega_c_both": 0.15, "omega_c_onset": 0.15,
}
"""Systematic allowance (fraction of the REBOUND value) for soft vs hard spheres, per quantity."""

_KAPPA_RTOL = 1e-6  # kappa = Omega of a sphere is exact up to the closed forms' round-off
_STOCK_GRAVITY = {"tree": "tree", "basic": "basic", "cutoff": "tree"}

# REBOUND's hard-sphere resolver, called from the cross-check's collision_resolve
# wrapper (stock_rebound) with the arguments REBOUND passed to the wrapper.
_HARDSPHERE = rebound.clibrebound.reb_collision_resolve_hardsphere
_HARDSPHERE.restype = ctypes.c_int
_HARDSPHERE.argtypes = [ctypes.POINTER(rebound.Simulation), rebound.simulation.CollisionS]


# ------------------------------------------------------------------ the scene


def _frequencies(cfg: PatchConfig) -> Frequencies:
    # The Patch's own rule for the body's frequencies, without placing particles.
    return config_frequencies(cfg)


def unsupported(config: PatchConfig | Mapping[str, Any]) -> list[str]:
    """Why stock REBOUND cannot run this scene (empty list: it can).

    Refused:

    * kappa != Omega (relative difference above 1e-6): REBOUND's ``sei`` has one
      in-plane frequency, OMEGA, for both the epicycles (kappa = OMEGA) and the
      shear (3/2 OMEGA) of its boundary; a non-spherical body's kappa != Omega
      has no stock equivalent.  (Psi > 0 needs kappa > 2 Omega, so it is refused
      with it.)
    * nu^2 <= 0: ``sei``'s vertical frequency OMEGAZ is a real, positive number.
    * ``friction`` > 0: REBOUND's ``hardsphere`` resolution is frictionless (a normal
      restitution only, no spins), so the two codes would not run the same physics.
    * ``integrator`` other than ringplug's: nothing to refuse; the REBOUND side is
      always ``sei``.

    Represented differently, and said so in the report (`CrosscheckResult.notes`):
    ``gravity = "cutoff"`` runs as REBOUND's tree (stock REBOUND has no cut-off
    gravity); REBOUND evaluates gravity every step, ringplug every
    ``gravity_every`` steps; nu != Omega uses OMEGAZ.
    """
    cfg = config if isinstance(config, PatchConfig) else config_from_mapping(dict(config))
    f = _frequencies(cfg)
    reasons = []
    if abs(f.kappa - f.Omega) > _KAPPA_RTOL * f.Omega:
        reasons.append(
            f"kappa = {f.kappa:.9g} rad/s differs from Omega = {f.Omega:.9g} rad/s "
            f"(by {f.kappa / f.Omega - 1:+.3g}): REBOUND's sei integrator and shear boundary "
            "have one in-plane frequency (kappa = Omega, shear 1.5 Omega), so only a "
            "Keplerian (spherical-body) scene has a stock REBOUND equivalent")
    if not f.nu2 > 0:
        reasons.append(f"nu^2 = {f.nu2:.6g} rad^2/s^2 <= 0: REBOUND's sei needs a real "
                       "vertical frequency OMEGAZ > 0")
    if cfg.friction > 0:
        reasons.append(f"friction = {cfg.friction:g}: REBOUND's hardsphere collisions are "
                       "frictionless (a normal restitution only, no spins), so the two codes "
                       "would not run the same physics; cross-check with friction = 0")
    return reasons


def _check_scene(config: PatchConfig) -> None:
    reasons = unsupported(config)
    if reasons:
        raise ValueError("stock REBOUND cannot represent this scene: " + "; ".join(reasons))


_MIN_WINDOW_OUTPUTS = 4  # fewer outputs give no block-averaged mean (_window_mean)


def preflight(config: PatchConfig, t_start: float = 0.5) -> Patch:
    """Refuse, before anything runs, a scene stock REBOUND cannot represent or a run too
    short to average; return the set-up patch (for its cost estimate).

    Raises
    ------
    ValueError
        With the reason: the scene (`unsupported`), or the averaging window t >= t_start
        t_end holding fewer than 4 outputs, with the length that would do.
    """
    if not 0.0 <= t_start < 1.0:
        raise ValueError(f"t_start must be in [0, 1), got {t_start!r}")
    _check_scene(config)
    probe = Patch(config)  # refuses a bad box/particle set-up here, before any worker starts
    interval = probe.output_interval
    k = round(probe.t_run / interval)  # outputs after the first
    in_window = k - math.ceil(t_start * k - 1e-9) + 1
    if in_window < _MIN_WINDOW_OUTPUTS:
        need = math.ceil((_MIN_WINDOW_OUTPUTS - 1) / (1.0 - t_start))
        orbits = need * interval / probe.period
        raise ValueError(f"the run is too short to compare: its averaging window (t >= "
                         f"{t_start:g} t_end) holds {in_window} outputs, at least "
                         f"{_MIN_WINDOW_OUTPUTS} are needed; run at least {orbits:.3g} orbits "
                         "or set a shorter output_every")
    return probe


def _eps_text(c: PatchConfig) -> str:
    if c.eps_n == "bridges":
        return eps_text(c.eps_n, c.eps_v_c, c.eps_p)
    return f"{c.eps_n:g} (constant)"


def _notes(config: PatchConfig, patch: Patch, threshold: float, collision: str) -> list[str]:
    f = patch.frequencies
    c = config
    notes = [f"REBOUND: sei, OMEGA = {f.Omega:.9g} rad/s"
             + (f", OMEGAZ = nu = {f.nu:.9g} rad/s" if abs(f.nu - f.Omega) > 1e-12 * f.Omega
                else " (OMEGAZ = OMEGA)")
             + f", shear boundary, collision = {collision!r}, hardsphere, "
               f"eps_n = {_eps_text(c)} (coefficient_of_restitution), dt = {c.dt:g} s",
             f"ringplug: integrator {c.integrator!r}, soft spheres (eps_n = {_eps_text(c)}, "
             f"t_contact = {patch.contacts.t_contact:.4g} s), dt = {c.dt:g} s",
             f"impacts: one per pair and impact with normal approach speed >= "
             f"{threshold:g} Omega rp = {threshold * f.Omega * c.radius:.3g} m/s in both codes"]
    if c.gravity != "none":
        g = max(1, c.ghost_boxes)
        what = {"tree": "REBOUND's tree", "basic": "REBOUND's direct sum",
                "cutoff": f"the paper's cut-off gravity (R = {patch.gravity_cutoff:g} m)"}
        notes.append(
            f"self-gravity: ringplug {what[c.gravity]}, refreshed every {c.gravity_every} "
            f"steps; REBOUND {_STOCK_GRAVITY[c.gravity]} gravity every step, "
            f"{g} ghost boxes per side, opening angle {c.opening_angle:g} rad"
            + ("; stock REBOUND has no cut-off gravity, so REBOUND includes every pair "
               "(tree), ringplug only those within the cut-off" if c.gravity == "cutoff"
               else ""))
    return notes


@dataclass
class StockRebound:
    """A stock-REBOUND simulation of a patch and its impact counter.

    Attributes
    ----------
    sim : rebound.Simulation
        ``sei``, shear boundary, hard spheres, REBOUND's own gravity if any.
    min_impact_speed : float
        Normal approach speed (m/s) from which a resolved collision counts as an impact.
    counts : list of int
        ``[impacts, onset_impacts]``: collisions resolved at or above
        ``min_impact_speed`` so far, all of them and those of pairs that did not
        overlap one step earlier (updated by the callbacks).
    """

    sim: rebound.Simulation
    min_impact_speed: float
    counts: list[int] = field(default_factory=lambda: [0, 0])

    @property
    def impacts(self) -> int:
        """Impacts counted so far (each once), every resolved approach: REBOUND's rule."""
        return self.counts[0]

    @property
    def onset_impacts(self) -> int:
        """Impacts of pairs that did not overlap at the previous step (each once):
        ringplug's rule, a pair counts when it comes into contact."""
        return self.counts[1]


def stock_rebound(patch: Patch, *, min_impact_speed: float = 0.0,
                  collision: str = "tree") -> StockRebound:
    """The stock-REBOUND equivalent of ``patch``, from its current particles.

    Parameters
    ----------
    patch : Patch
        The scene (use it before its first step for the same initial particles).
    min_impact_speed : float
        Normal approach speed (m/s) at or above which a resolved hard-sphere
        collision counts as an impact (>= 0).
    collision : {"tree", "line", "linetree"}
        REBOUND's collision search: overlaps at the end of a step (``tree``, the
        shearing-sheet standard) or swept along the step (``line``: O(N^2);
        ``linetree``).

    Raises
    ------
    ValueError
        If the scene is refused (`unsupported`) or an argument is out of range.
    """
    checks.instance("patch", patch, Patch, "a ringplug.Patch")
    _check_scene(patch.config)
    if collision not in ("tree", "line", "linetree"):
        raise ValueError(f"collision must be 'tree', 'line' or 'linetree', got {collision!r}")
    v_min = float(min_impact_speed)
    if not (math.isfinite(v_min) and v_min >= 0):
        raise ValueError(f"min_impact_speed must be finite and >= 0 m/s, got {min_impact_speed!r}")
    c = patch.config
    f = patch.frequencies
    src = particle_state(patch.sim)
    sim = rebound.Simulation()
    sim.G = patch.sim.G
    sim.integrator = "sei"
    sim.OMEGA = f.Omega  # epicycles at Omega and the boundary's Keplerian shear 1.5 Omega
    sim.OMEGAZ = f.nu
    sim.boundary = "shear"
    sim.root_size = patch.ly
    sim.N_root_x, sim.N_root_y, sim.N_root_z = round(patch.lx / patch.ly), 1, 1
    g = max(1, c.ghost_boxes) if c.gravity != "none" else 1  # collisions need one
    sim.N_ghost_x, sim.N_ghost_y, sim.N_ghost_z = g, g, 0
    if c.gravity != "none":
        sim.gravity = _STOCK_GRAVITY[c.gravity]
        sim.opening_angle2 = c.opening_angle**2
    else:
        sim.gravity = "none"
    sim.collision = collision
    sim.collision_resolve = "hardsphere"
    # REBOUND resolves each step's collisions in a random order drawn from rand_seed,
    # which it seeds from the clock and pid: seeded from the run's seed, the stock run
    # repeats bit for bit (unseeded, one 12-orbit run's c_y varied by 2-4 % between runs).
    sim.rand_seed = int(c.seed) & 0xFFFFFFFF
    # minimum_collision_velocity stays 0: it would add energy to the slowest impacts,
    # which the soft-sphere law does not.
    sim.dt = c.dt
    sim.t = patch.sim.t  # the slip of the shear boundary's images depends on t
    out = StockRebound(sim, v_min)
    counts = out.counts
    bridges = c.eps_n == "bridges"
    eps = 1.0 if bridges else float(c.eps_n)

    # REBOUND's search reports the pairs that overlap and approach at the end of a
    # step.  A reported pair is an onset if it did not overlap one step earlier,
    # taking back its relative motion in free flight over the step (gravity and Hill
    # terms change it by ~1e-6 m there, far below a step's approach v_n dt);
    # otherwise REBOUND is resolving, again, a pair it left overlapping.  REBOUND's
    # own resolver does the work (same calls, same order: the same bits).
    seen = {"onset": False}

    def restitution(_sim: Any, v_n: float) -> float:
        if abs(v_n) >= v_min:
            counts[0] += 1
            counts[1] += seen["onset"]
        if bridges:   # REBOUND passes the normal approach speed (m/s)
            return bridges_restitution(v_n, c.eps_v_c, c.eps_p)
        return eps

    def resolve(sim_p: Any, col: Any) -> int:
        s = sim_p.contents
        a, b, g, h = s._particles[col.p1], s._particles[col.p2], col.gb, s.dt
        x = a.x + g.x - b.x - (a.vx + g.vx - b.vx) * h
        y = a.y + g.y - b.y - (a.vy + g.vy - b.vy) * h
        z = a.z + g.z - b.z - (a.vz + g.vz - b.vz) * h
        seen["onset"] = x * x + y * y + z * z >= (a.r + b.r) ** 2
        return _HARDSPHERE(sim_p, col)

    sim.coefficient_of_restitution = restitution
    sim.collision_resolve = resolve
    # keep the ctypes callbacks alive with the simulation
    out._callbacks = (restitution, resolve)
    for i in range(src.n):
        sim.add(m=src.m[i], r=src.r[i], x=src.x[i], y=src.y[i], z=src.z[i],
                vx=src.vx[i], vy=src.vy[i], vz=src.vz[i])
    return out


def _state_digest(state: ParticleState) -> str:
    h = hashlib.sha1()
    for a in (state.x, state.y, state.z, state.vx, state.vy, state.vz, state.m, state.r):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


# ------------------------------------------------------------------ one run


def run_code(config: Mapping[str, Any], code: str, *, impact_threshold: float = 0.1,
             collision: str = "tree") -> dict[str, Any]:
    """Run one code on one configuration (a Dask task); return its time series and costs.

    Both codes start from the particles `Patch` places for ``config`` (its seed), are
    measured with `snapshot` at the Patch's output cadence, and count impacts with the
    same rule.  CPU time (``time.process_time`` of this process) is summed over the
    integration calls only (``sim.steps``), not the measurements.

    Returns
    -------
    dict
        ``code``, ``seed``, ``N``, ``steps``, ``cpu_s`` (integration), ``cpu_total_s``,
        ``initial_digest`` (SHA-1 of the initial particles), ``series`` (name -> list).
    """
    cpu0 = time.process_time()
    cfg = config_from_mapping(dict(config))
    patch = Patch(cfg)
    state0 = particle_state(patch.sim)
    f = patch.frequencies
    v_min = impact_threshold * f.Omega * cfg.radius
    ring_width = "box" if cfg.box == "T1" else "w_r"
    if code == "ringplug":
        patch.contacts.min_impact_speed = v_min
        sim = patch.sim

        def impacts() -> int:
            return patch.contacts.impacts

        onset_impacts = impacts   # ringplug counts a pair when it comes into contact

        def measure() -> dict[str, float]:
            return patch.measure()
    elif code == "rebound":
        stock = stock_rebound(patch, min_impact_speed=v_min, collision=collision)
        sim = stock.sim
        box = Box.from_sim(sim)

        def impacts() -> int:
            return stock.impacts

        def onset_impacts() -> int:
            return stock.onset_impacts

        def measure() -> dict[str, float]:
            d = snapshot(particle_state(sim), box, f, G=sim.G, ring_width=ring_width)
            # every resolved approaching overlap, re-detections included (information)
            d["collisions_log_n"] = float(sim.collisions_log_n)
            return d
    else:
        raise ValueError(f"code must be 'ringplug' or 'rebound', got {code!r}")
    n_out = patch._steps(cfg.output_every, 0.25)
    n_total = n_out * max(1, round(patch.t_end / cfg.dt / n_out))
    series: dict[str, list[float]] = {}
    cpu_steps = 0.0
    last_impacts, last_onsets, last_t = impacts(), onset_impacts(), sim.t

    def record() -> None:
        nonlocal last_impacts, last_onsets, last_t
        d = measure()
        n_imp, n_on = impacts(), onset_impacts()
        span = sim.t - last_t
        if span > 0:
            d["omega_c"] = impact_frequency(n_imp - last_impacts, sim.N, span)
            d["omega_c_both"] = impact_frequency(n_imp - last_impacts, sim.N, span,
                                                 count="both")
            d["omega_c_onset"] = impact_frequency(n_on - last_onsets, sim.N, span)
        else:
            d["omega_c"] = d["omega_c_both"] = d["omega_c_onset"] = math.nan
        last_impacts, last_onsets, last_t = n_imp, n_on, sim.t
        for k in ("t", *QUANTITIES, "collisions_log_n"):
            if k in d:
                series.setdefault(k, []).append(float(d[k]))

    record()
    done = 0
    while done < n_total:
        t0 = time.process_time()
        sim.steps(n_out)
        cpu_steps += time.process_time() - t0
        done += n_out
        if sim._status > 0:
            raise RuntimeError(f"{code} stopped with REBOUND status {sim._status} at "
                               f"t = {sim.t:.9g} s")
        record()
    return {"code": code, "seed": cfg.seed, "N": sim.N, "steps": done, "dt": cfg.dt,
            "period": patch.period, "cpu_s": cpu_steps,
            "cpu_total_s": time.process_time() - cpu0,
            "initial_digest": _state_digest(state0), "series": series}


# ------------------------------------------------------------------ comparison


def _window_mean(t: np.ndarray, y: np.ndarray, t0: float) -> tuple[float, float]:
    sel = (t >= t0) & np.isfinite(y)
    if np.count_nonzero(sel) < 4:
        return math.nan, math.nan
    b = block_average(y[sel])
    return float(b.mean), float(b.error)


def _combine(values: Sequence[tuple[float, float]]) -> tuple[float, float]:
    """Mean over seeds; error the larger of the propagated errors and the seeds' scatter."""
    m = np.array([v[0] for v in values])
    e = np.array([v[1] for v in values])
    k = len(m)
    mean = float(m.mean())
    err = float(math.sqrt(np.sum(e**2)) / k)
    if k >= 2:
        err = max(err, float(m.std(ddof=1) / math.sqrt(k)))
    return mean, err


@dataclass
class CrosscheckResult:
    """What `crosscheck` measured.

    Attributes
    ----------
    rows : list of dict
        One per quantity of `QUANTITIES`: ``quantity``, ``definition``, ``units``,
        ``ringplug``, ``ringplug_err``, ``rebound``, ``rebound_err``, ``ratio``,
        ``ratio_err``, ``n_sigma`` (|difference| / combined error), ``within_3sigma``,
        ``systematic`` (allowance, fraction), ``within_allowance`` (within the larger
        of 3 sigma and the allowance).
    cpu : dict
        ``ringplug_s``, ``rebound_s`` (integration CPU seconds summed over seeds),
        ``speedup`` (rebound / ringplug), and per-seed lists.
    notes : list of str
        How the scene is represented in each code.
    runs : list of dict
        The raw results of `run_code` (time series included).
    table : str
        The printed table.
    files : dict
        Paths written (``table``, ``json``, ``figure``, ``timeseries``), if any.
    """

    rows: list[dict[str, Any]]
    cpu: dict[str, Any]
    notes: list[str]
    runs: list[dict[str, Any]]
    table: str = ""
    files: dict[str, str] = field(default_factory=dict)
    window: dict[str, Any] = field(default_factory=dict)


_LABELS = {"c_x_box": "box RMS", "c_y_box": "box RMS", "c_z_box": "box RMS",
           "T_g_box": "box RMS", "Q_box": "box RMS c_x", "c_x_box_mw": "box RMS, by mass",
           "c_z_box_mw": "box RMS, by mass", "T_g_box_mw": "box RMS, by mass",
           "c_x": "paper: local RVE",
           "c_y": "paper: local RVE", "c_z": "paper: local RVE", "T_g": "paper: local RVE",
           "Q": "paper: local RVE c_x", "t_v": "paper: about z = 0",
           "t_v_centred": "about mean z", "omega_c": "paper: each impact once",
           "omega_c_both": "both partners (2x)",
           "omega_c_onset": "once, onsets only"}
_UNITS = {"c": "m/s", "T": "m^2/s^2", "Q": "", "t": "r_p", "o": "1/s"}


def compare(runs: Sequence[Mapping[str, Any]], *, t_start: float = 0.5,
            systematic: Mapping[str, float] | None = None,
            quantities: Sequence[str] = QUANTITIES) -> tuple[list[dict[str, Any]],
                                                             dict[str, Any]]:
    """Rows of the comparison from the runs of both codes (all seeds).

    The averaging window is the same for both codes: t >= t_start t_end.  `quantities`
    (default `QUANTITIES`) chooses the rows.
    """
    allow = dict(SYSTEMATIC)
    allow.update(systematic or {})
    by_code: dict[str, list[Mapping[str, Any]]] = {"ringplug": [], "rebound": []}
    for r in runs:
        by_code[r["code"]].append(r)
    t_end = float(np.asarray(runs[0]["series"]["t"])[-1])
    t0_win = float(np.asarray(runs[0]["series"]["t"])[0]) + t_start * (
        t_end - float(np.asarray(runs[0]["series"]["t"])[0]))
    rows = []
    for q in quantities:
        vals = {}
        for code, rs in by_code.items():
            vals[code] = _combine([_window_mean(np.asarray(r["series"]["t"]),
                                                np.asarray(r["series"][q]), t0_win) for r in rs])
        (a, ea), (b, eb) = vals["ringplug"], vals["rebound"]
        s = math.hypot(ea, eb)
        ratio = a / b if b != 0 else math.nan
        ratio_err = abs(ratio) * math.hypot(ea / a, eb / b) if a != 0 and b != 0 else math.nan
        diff = abs(a - b)
        n_sig = diff / s if s > 0 else (0.0 if diff == 0 else math.inf)
        tol = max(3.0 * s, allow.get(q, 0.0) * abs(b))
        rows.append({"quantity": q, "definition": DEFINITIONS.get(q, ""),
                     "units": "" if q.startswith("Q") else _UNITS[q[0]],
                     "ringplug": a, "ringplug_err": ea, "rebound": b, "rebound_err": eb,
                     "ratio": ratio, "ratio_err": ratio_err, "n_sigma": n_sig,
                     "within_3sigma": bool(diff <= 3.0 * s),
                     "systematic": allow.get(q, 0.0),
                     "within_allowance": bool(diff <= tol)})
    steady = {}
    for code, rs in by_code.items():
        flags = []
        for r in rs:
            t = np.asarray(r["series"]["t"])
            y = np.asarray(r["series"]["T_g_box"])
            flags.append(steady_state(t, y).steady if t.size >= 16 else False)
        steady[code] = flags
    window = {"t_start_s": t0_win, "t_end_s": t_end, "T_g_box_steady": steady}
    return rows, window


def _format_table(rows: Sequence[Mapping[str, Any]], cpu: Mapping[str, Any],
                  notes: Sequence[str], window: Mapping[str, Any], header: str) -> str:
    lines = [f"# {header}"]
    lines += [f"# {n}" for n in notes]
    lines.append(f"# averages over t = {window['t_start_s']:.6g} .. {window['t_end_s']:.6g} s "
                 f"(both codes); T_g_box steady (diagnostics.steady_state): "
                 f"ringplug {window['T_g_box_steady']['ringplug']}, "
                 f"REBOUND {window['T_g_box_steady']['rebound']}")
    lines.append(f"{'quantity':<13} {'ringplug':>23} {'REBOUND':>23} {'ratio':>15} "
                 f"{'n_sigma':>7} {'3sigma':>6} {'allow':>5} {'agree':>5}  definition")
    for r in rows:
        lines.append(
            f"{r['quantity']:<13} {r['ringplug']:>11.5g} +- {r['ringplug_err']:<8.2g} "
            f"{r['rebound']:>11.5g} +- {r['rebound_err']:<8.2g} "
            f"{r['ratio']:>6.3f} +- {r['ratio_err']:<5.3f} {r['n_sigma']:>7.2f} "
            f"{'yes' if r['within_3sigma'] else 'NO':>6} {r['systematic']:>5.0%} "
            f"{'yes' if r['within_allowance'] else 'NO':>5}  {_LABELS[r['quantity']]}")
    lines.append(f"# CPU time of the integration (sum over seeds): ringplug "
                 f"{cpu['ringplug_s']:.4g} s, REBOUND {cpu['rebound_s']:.4g} s, "
                 f"speed-up {cpu['speedup']:.3g}x")
    lines.append("# agree: |difference| <= max(3 sigma, allowance x REBOUND value); "
                 "allowance: soft vs hard spheres (ringplug.crosscheck.SYSTEMATIC); "
                 "definitions: ringplug.diagnostics.DEFINITIONS, docs/diagnostics.md")
    return "\n".join(lines)


# ------------------------------------------------------------------ outputs


def plot_crosscheck(result: CrosscheckResult, path: str, fmt: str | None = None) -> None:
    """The two codes' time series overlaid (every seed), one panel per quantity.

    ``fmt``: image format (default: from the extension of ``path``).
    """
    from matplotlib.figure import Figure  # no pyplot: no global backend is touched

    panels = [("c_x_box", "c_x", r"$c_x$ (m/s): box RMS / local RVE"),
              ("c_z_box", "c_z", r"$c_z$ (m/s): box RMS / local RVE"),
              ("T_g_box", "T_g", r"$T_g$ (m$^2$/s$^2$): box / local"),
              ("t_v", "t_v_centred", r"$t_v$ ($r_p$): about 0 / about mean z"),
              ("omega_c", None, r"$\omega_c$ (1/s), each impact once"),
              ("Q_box", "Q", "Q: box / local")]
    fig = Figure(figsize=(11, 8.5), layout="constrained")
    axes = fig.subplots(3, 2, sharex=True).ravel()
    colours = {"ringplug": "C0", "rebound": "C3"}
    labels = {"ringplug": "ringplug", "rebound": "stock REBOUND"}
    for ax, (q1, q2, title) in zip(axes, panels, strict=True):
        for r in result.runs:
            s = r["series"]
            t = np.asarray(s["t"]) / r["period"]
            first = r["seed"] == result.runs[0]["seed"]
            ax.plot(t, s[q1], color=colours[r["code"]], lw=1,
                    label=labels[r["code"]] if first else None)
            if q2 is not None:
                ax.plot(t, s[q2], color=colours[r["code"]], lw=0.8, ls="--")
        ax.axvspan(result.window["t_start_s"] / result.runs[0]["period"],
                   result.window["t_end_s"] / result.runs[0]["period"], color="0.92", zorder=0)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    for ax in axes[-2:]:
        ax.set_xlabel("t (orbits)")
    fig.suptitle("ringplug vs stock REBOUND (solid: first definition, dashed: second; "
                 "grey: averaging window)", fontsize=10)
    fig.savefig(path, dpi=110, format=fmt)


def _json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return _json_safe(x.item())
    return x


def _write_outputs(result: CrosscheckResult, config: PatchConfig, out_dir: str) -> None:
    import h5py

    os.makedirs(out_dir, exist_ok=True)
    files = {"table": os.path.join(out_dir, "crosscheck.txt"),
             "json": os.path.join(out_dir, "crosscheck.json"),
             "timeseries": os.path.join(out_dir, "crosscheck.h5"),
             "figure": os.path.join(out_dir, "crosscheck.png")}

    def atomic(path: str, write: Any) -> None:
        tmp = path + ".tmp"
        try:
            write(tmp)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)

    def text(path: str) -> None:
        with open(path, "w") as fh:
            fh.write(result.table + "\n")

    def js(path: str) -> None:
        with open(path, "w") as fh:
            json.dump(_json_safe({"config": config.to_dict(), "rows": result.rows,
                                  "cpu": result.cpu, "notes": result.notes,
                                  "window": result.window}), fh, indent=1, allow_nan=False)

    def h5(path: str) -> None:
        with h5py.File(path, "w") as f:
            f.attrs["config_toml"] = config.to_toml()
            f.attrs["notes"] = "\n".join(result.notes)
            for r in result.runs:
                g = f.create_group(f"{r['code']}/seed{r['seed']}")
                for k in ("N", "steps", "dt", "cpu_s", "cpu_total_s", "initial_digest"):
                    g.attrs[k] = r[k]
                for k, v in r["series"].items():
                    d = g.create_dataset(k, data=np.asarray(v, dtype=float))
                    if k in DEFINITIONS:
                        d.attrs["definition"] = DEFINITIONS[k]

    atomic(files["table"], text)
    atomic(files["json"], js)
    atomic(files["timeseries"], h5)
    atomic(files["figure"], lambda p: plot_crosscheck(result, p, fmt="png"))
    result.files = files


# ------------------------------------------------------------------ driver


def crosscheck(config: PatchConfig | Mapping[str, Any], output_dir: str | os.PathLike | None
               = None, *, seeds: int = 1, scheduler: str | None = None,
               n_workers: int | None = None, impact_threshold: float = 0.1,
               collision: str = "tree", t_start: float = 0.5,
               systematic: Mapping[str, float] | None = None) -> CrosscheckResult:
    """Run a scene in ringplug and in stock REBOUND from the same particles and compare.

    Parameters
    ----------
    config : PatchConfig or mapping
        The scene (`PatchConfig` keys).  Refused with the reason when stock REBOUND
        cannot represent it (`unsupported`).
    output_dir : str or PathLike, optional
        Directory for ``crosscheck.txt`` (the table), ``crosscheck.json``,
        ``crosscheck.h5`` (both codes' time series) and ``crosscheck.png`` (the
        figure); nothing is written without it.
    seeds : int
        Number of seeds, ``config.seed`` .. ``config.seed + seeds - 1`` (>= 1); each
        seed is one pair of runs from the same initial particles.
    scheduler : str, optional
        Address of a Dask scheduler; default a ``LocalCluster`` of single-threaded
        worker processes.
    n_workers : int, optional
        Workers of the local cluster (default: min(2 seeds, cores)).
    impact_threshold : float
        Normal approach speed, in units of Omega rp, from which an impact counts in
        both codes (> 0; default 0.1).
    collision : {"tree", "line", "linetree"}
        REBOUND's collision search.
    t_start : float
        Start of the averaging window as a fraction of the run, in [0, 1).
    systematic : mapping, optional
        Allowances overriding `SYSTEMATIC` (quantity -> fraction).

    Returns
    -------
    CrosscheckResult
    """
    cfg = config if isinstance(config, PatchConfig) else config_from_mapping(dict(config))
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"seeds must be an integer >= 1, got {seeds!r}")
    thr = float(impact_threshold)
    if not (math.isfinite(thr) and thr > 0):
        raise ValueError(f"impact_threshold must be finite and > 0 (units of Omega rp), "
                         f"got {impact_threshold!r}")
    if not 0.0 <= t_start < 1.0:
        raise ValueError(f"t_start must be in [0, 1), got {t_start!r}")
    if collision not in ("tree", "line", "linetree"):
        raise ValueError(f"collision must be 'tree', 'line' or 'linetree', got {collision!r}")
    for k, v in (systematic or {}).items():
        if k not in QUANTITIES or not (isinstance(v, (int, float)) and 0 <= v < 1):
            raise ValueError(f"systematic[{k!r}] must name one of {', '.join(QUANTITIES)} and "
                             f"be a fraction in [0, 1), got {v!r}")
    if n_workers is not None and (not isinstance(n_workers, int) or n_workers < 1):
        raise ValueError(f"n_workers must be an integer >= 1, got {n_workers!r}")
    probe = preflight(cfg, t_start)
    notes = _notes(cfg, probe, thr, collision)
    masses = np.empty(probe.sim.N)
    probe.sim.serialize_particle_data(m=masses)
    quantities = QUANTITIES
    if masses.min() == masses.max():  # identical particles: by mass is by number
        quantities = tuple(q for q in QUANTITIES if not q.endswith("_mw"))
        notes.append("mass-weighted box RMS rows left out: every particle has the same "
                     "mass, so they are the box RMS rows")
    configs = [{**cfg.to_dict(), "seed": cfg.seed + i} for i in range(seeds)]
    configs = [{k: v for k, v in c.items() if v is not None} for c in configs]
    from dask.distributed import Client, LocalCluster

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=n_workers or min(2 * seeds, os.cpu_count() or 1),
                               threads_per_worker=1, processes=True, dashboard_address=":0")
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = [client.submit(run_code, c, code, impact_threshold=thr, collision=collision,
                                 pure=False, key=f"crosscheck-{code}-seed{c['seed']}-"
                                 f"{time.time_ns()}")
                   for c in configs for code in ("ringplug", "rebound")]
        runs = client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    for i in range(0, len(runs), 2):
        a, b = runs[i], runs[i + 1]
        if a["initial_digest"] != b["initial_digest"]:  # pragma: no cover - a bug guard
            raise RuntimeError(f"seed {a['seed']}: the two codes did not start from the same "
                               "particles")
    rows, window = compare(runs, t_start=t_start, systematic=systematic, quantities=quantities)
    cpu = {"ringplug_s": float(sum(r["cpu_s"] for r in runs if r["code"] == "ringplug")),
           "rebound_s": float(sum(r["cpu_s"] for r in runs if r["code"] == "rebound")),
           "ringplug_per_seed_s": [r["cpu_s"] for r in runs if r["code"] == "ringplug"],
           "rebound_per_seed_s": [r["cpu_s"] for r in runs if r["code"] == "rebound"]}
    cpu["speedup"] = cpu["rebound_s"] / cpu["ringplug_s"] if cpu["ringplug_s"] > 0 else math.nan
    r0 = runs[0]
    header = (f"ringplug crosscheck: N = {r0['N']}, box {probe.lx:g} x {probe.ly:g} m, "
              + (f"tau0 = {cfg.tau0:g}, " if cfg.N is None else "N given (tau0 not used), ")
              + f"eps_n = {_eps_text(cfg)}, gravity = {cfg.gravity}, "
              f"{r0['steps']} steps of {cfg.dt:g} s ({r0['steps'] * cfg.dt / r0['period']:.3g} "
              f"orbits), seeds {cfg.seed}..{cfg.seed + seeds - 1}")
    result = CrosscheckResult(rows=rows, cpu=cpu, notes=notes, runs=list(runs), window=window)
    result.table = _format_table(rows, cpu, notes, window, header)
    if output_dir is not None:
        _write_outputs(result, cfg, os.fspath(output_dir))
    return result

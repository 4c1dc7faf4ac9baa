r"""Self-gravity of the patch, refreshed every few steps (C side: ``csrc/gravity.c``).

The reference study evaluates self-gravity every 50 steps and reuses the
accelerations in between.  `add_self_gravity` does that with one of three modules:

``"tree"``
    REBOUND's Barnes–Hut tree with shear-periodic ghost boxes (all pairs, far
    ones approximately; not pairwise symmetric, so u and w drift slightly).
``"basic"``
    REBOUND's direct summation over the box and its ghost boxes.
``"cutoff"``
    the reference study's pairwise cut-off gravity (its Appendix A): point masses
    closer than the cut-off R (default 50 particle radii) attract,

    .. math::
        a_i = \sum_{j:\,|r_j - r_i| < R} \frac{G m_j (r_j - r_i)}
              {(|r_j - r_i|^2 + \epsilon^2)^{3/2}},

    each pair once through the nearest shear-periodic image of the partner and
    the same force applied to both members with opposite signs, so the
    centre-of-mass invariants u, w stay at round-off.  ε is an optional Plummer
    softening (m; 0, Newton's force, by default); the cut-off compares the
    unsoftened distance.  The image of the box across an x face is shifted in y
    by the slip Ψ Lx t wrapped into [-Ly/2, Ly/2) (correct for either sign of Ψ,
    unlike REBOUND 5.2's ghost boxes for Ψ > 0), y is periodic, z is not.  The
    neighbour search is a cell grid in C over the particles' own radial extent,
    O(N) per evaluation whatever the box's empty fraction (T2); each particle
    tries only the cells that can hold a partner within R of it.  The sums are
    taken in an order fixed by the particles alone, so the result has the same
    bits for any thread count and with or without the AVX2 copy of the kernel
    that runs where the CPU has it.

The simulation's own ``sim.gravity`` is set to ``"none"`` so REBOUND does not
evaluate gravity a second time.
"""

from __future__ import annotations

import ctypes
import math
from numbers import Integral

import numpy as np
import rebound
from numpy.typing import ArrayLike, NDArray

from . import checks
from ._cstruct import StateRef
from ._lib import lib
from .hill import extras_for, record_effect, refuse_non_si_gravity, refuse_own_additional_forces
from .threads import MAX_THREADS

__all__ = ["CUTOFF_RP", "SelfGravity", "add_self_gravity", "check_cutoff", "cutoff_accelerations"]

lib.rp_gravity_module.restype = ctypes.c_int
lib.rp_gravity_module.argtypes = [ctypes.c_char_p]
# REBOUND's REB_GRAVITY_TREE and _BASIC as compiled in from rebound.h, ringplug's cut-off
_MODULES = {name: lib.rp_gravity_module(name.encode()) for name in ("tree", "basic", "cutoff")}
_FORCE_NAME = "ringplug_gravity"
CUTOFF_RP = 50.0
"""The paper's gravity cut-off ('sphere of influence'), in mean particle radii (its
Appendix A): the default of the ``"cutoff"`` module, of `ringplug.Patch` and of the
gravitational stress (`ringplug.diagnostics.gravitational_stress`)."""

_dp = ctypes.POINTER(ctypes.c_double)
lib.rp_gravity_setup.restype = ctypes.c_void_p
lib.rp_gravity_setup.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_uint64]
lib.rp_gravity_cutoff_setup.restype = ctypes.c_void_p
lib.rp_gravity_cutoff_setup.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint64,
                                        ctypes.c_double, ctypes.c_double]
lib.rp_gravity_refreshes.restype = ctypes.c_int64
lib.rp_gravity_refreshes.argtypes = [ctypes.c_void_p]
lib.rp_gravity_cutoff_accelerations_isa.restype = ctypes.c_int
lib.rp_gravity_cutoff_accelerations_isa.argtypes = [
    ctypes.c_int, _dp, _dp, _dp, _dp, ctypes.c_int, ctypes.c_double, ctypes.c_double,
    ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double, _dp, ctypes.c_int,
    ctypes.c_int,
]
lib.rp_gravity_cutoff_has_avx2.restype = ctypes.c_int
lib.rp_gravity_cutoff_has_avx2.argtypes = []
# The cut-off kernel's instruction sets (csrc/gravity.c's RP_CUTOFF_ISA_*): the best
# this CPU runs, the build's own (x86-64: SSE2), its AVX2 copy.  All give the same bits.
_KERNELS = {"best": 0, "base": 1, "avx2": 2}


def _cutoff_kernels() -> tuple[str, ...]:
    """The cut-off kernels that run on this machine (tests and benchmarks)."""
    return ("base", "avx2") if lib.rp_gravity_cutoff_has_avx2() else ("base",)


class SelfGravity:
    """Handle on the refreshed self-gravity of a simulation.

    Attributes
    ----------
    module : str
        ``"tree"``, ``"basic"`` or ``"cutoff"``.
    every : int
        Steps between refreshes.
    cutoff : float or None
        Cut-off radius (m) of the ``"cutoff"`` module, None for the others.
    softening : float
        Plummer softening length (m) of the ``"cutoff"`` module (0 for the others).

    `refreshes` raises `ringplug.StaleHandleError` (a RuntimeError) once the force
    is removed from REBOUNDx, which frees its C state.
    """

    def __init__(self, sim: rebound.Simulation, module: str, every: int, force: object,
                 state: StateRef, cutoff: float | None = None, softening: float = 0.0) -> None:
        self.sim = sim
        self.module = module
        self.every = every
        self.cutoff = cutoff
        self.softening = softening
        self._force = force
        self._state = state

    @property
    def refreshes(self) -> int:
        """Number of gravity evaluations so far."""
        return int(lib.rp_gravity_refreshes(self._state.get()))

    def __repr__(self) -> str:
        if not self._state.alive():
            return f"<ringplug.SelfGravity module={self.module!r} (stale: the force was removed)>"
        extra = f" cutoff={self.cutoff:g} m softening={self.softening:g} m" \
            if self.module == "cutoff" else ""
        return (f"<ringplug.SelfGravity module={self.module!r} every={self.every}{extra} "
                f"refreshes={self.refreshes}>")


def _box_sides(sim: rebound.Simulation) -> tuple[float, float] | None:
    """(Lx, Ly) of a periodic or shear-periodic ``sim`` (m), None without images."""
    if sim.boundary not in ("periodic", "shear"):
        return None
    return sim.root_size * sim.N_root_x, sim.root_size * sim.N_root_y


def _cutoff_and_softening(cutoff: object, softening: object) -> tuple[float, float]:
    """Check the cut-off radius (finite, > 0 m) and the softening (finite, >= 0 m)."""
    R = _real("cutoff", cutoff, "m")
    if not (math.isfinite(R) and R > 0.0):
        raise ValueError(f"cutoff must be finite and > 0 m, got {R!r}")
    eps = _real("softening", softening, "m")
    if not (math.isfinite(eps) and eps >= 0.0):
        raise ValueError(f"softening must be finite and >= 0 m, got {eps!r}")
    return R, eps


def check_cutoff(cutoff: float, sides: tuple[float, float] | None,
                 name: str = "cutoff") -> None:
    """Refuse a gravity cut-off larger than half the box (the minimum-image convention).

    The cut-off gravity and the gravitational stress take each pair through its
    nearest periodic image only, which is unique within half a box side.

    Parameters
    ----------
    cutoff : float
        Cut-off radius (m).
    sides : (float, float) or None
        The box sides (Lx, Ly) (m); None without periodic images (nothing to check).
    name : str
        The parameter's name in the message.

    Raises
    ------
    ValueError
        ``cutoff`` > Lx/2 or > Ly/2.
    """
    if sides is None:
        return
    Lx, Ly = sides
    if cutoff > 0.5 * Lx or cutoff > 0.5 * Ly:
        raise ValueError(
            f"{name} = {cutoff:g} m is larger than half the box ({Lx:g} x {Ly:g} m): the "
            "cut-off gravity and the gravitational stress take each pair through its "
            "nearest periodic image only (minimum-image convention), which needs "
            f"{name} <= {0.5 * min(Lx, Ly):g} m; use a smaller {name} or a larger box"
        )


_real = checks.real


def add_self_gravity(sim: rebound.Simulation, module: str = "tree", every: int = 50,
                     opening_angle: float = 0.5, ghost_boxes: tuple[int, int] = (2, 2), *,
                     cutoff: float | None = None, softening: float = 0.0) -> SelfGravity:
    """Add the particles' self-gravity, refreshed every ``every`` steps.

    Parameters
    ----------
    sim : rebound.Simulation
        The patch, with ``sim.G`` in SI (m³ kg⁻¹ s⁻²) and the Hill equations attached.
    module : {"tree", "basic", "cutoff"}
        REBOUND's Barnes–Hut tree (with ``ghost_boxes`` shear-periodic images),
        direct summation over the particles in the box (plus ghost boxes), or the
        pairwise cut-off gravity (module docstring).
    every : int
        Refresh interval in steps, ≥ 1 (the reference study uses 50).  The refresh
        happens at the first force evaluation of every step with
        ``sim.steps_done % every == 0``.
    opening_angle : float
        Tree opening angle θ (rad), in (0, 1.5]; REBOUND's ``opening_angle2`` is θ².
        Not used by ``"cutoff"``.
    ghost_boxes : (int, int)
        Number of ghost boxes on each side in x and y, each ≥ 0 (``"tree"`` and
        ``"basic"``; ``"cutoff"`` takes its images itself and leaves them alone).
    cutoff : float, optional
        Cut-off radius R (m) of ``"cutoff"``, > 0; default 50 times the mean radius
        of the particles in ``sim`` now.  In a periodic or shear box it must not
        exceed half of either side, Lx/2 and Ly/2 (the minimum-image convention).
    softening : float
        Plummer softening length ε (m), ≥ 0, of ``"cutoff"``: the force of a pair
        is G m_i m_j d/(d² + ε²)^{3/2}.  0 (default) is Newton's point-mass force.

    Returns
    -------
    SelfGravity

    Raises
    ------
    TypeError
        ``cutoff`` or ``softening`` not a real number.
    ValueError
        Unknown module, ``every`` < 1, a bad opening angle or ghost-box count, gravity
        already added, tree gravity with a shear rate Ψ > 0 (REBOUND 5.2's ghost
        boxes are then one box off in y; use ``"cutoff"``, ``"basic"`` or a body with
        Ψ < 0), a cut-off ≤ 0, not finite, larger than half the box, or without a
        default (no particles with radius > 0), a negative or non-finite softening,
        ``cutoff``/``softening`` given to another module, or a boundary other than
        none, open, periodic or shear for ``"cutoff"``.
    """
    if module not in _MODULES:
        raise ValueError(f"module must be one of {sorted(_MODULES)}, got {module!r}")
    refuse_non_si_gravity(sim, "add_self_gravity", True)
    refuse_own_additional_forces(sim)
    if isinstance(every, bool) or not isinstance(every, Integral) or every < 1:
        raise ValueError(f"every must be an integer >= 1 (steps), got {every!r}")
    every = int(every)
    if module != "cutoff":
        if cutoff is not None or softening != 0.0:
            raise ValueError(f"cutoff and softening belong to module='cutoff', not {module!r}")
        opening_angle = checks.in_range("opening_angle", opening_angle, 0.0, 1.5,
                                        lo_open=True, unit="rad")
        if not isinstance(ghost_boxes, (tuple, list)) or len(ghost_boxes) != 2:
            raise ValueError(f"ghost_boxes must be two integers >= 0, got {ghost_boxes!r}")
        ghost_boxes = tuple(checks.integer("ghost_boxes", g, 0) for g in ghost_boxes)
    if sim.boundary == "shear" and sim.OMEGA < 0 and module == "tree" and max(ghost_boxes) > 0:
        raise ValueError(
            "tree gravity with shear ghost boxes is wrong in REBOUND 5.2 when the shear "
            f"rate Psi > 0 (sim.OMEGA = {sim.OMEGA:.3g} < 0): use module='cutoff' or 'basic' "
            "(in a configuration: gravity = \"cutoff\"), or no ghost boxes"
        )
    if module == "cutoff":
        if sim.boundary not in ("none", "open", "periodic", "shear"):
            raise ValueError(f"the cut-off gravity needs boundary 'none', 'open', 'periodic' or "
                             f"'shear', got {sim.boundary!r}")
        if cutoff is None:
            r = np.empty(sim.N)
            if sim.N:
                sim.serialize_particle_data(r=r)
            if not (r.size and np.isfinite(r).all() and r.mean() > 0.0):
                raise ValueError("cutoff has no default without particles of radius > 0: "
                                 "give cutoff (m)")
            cutoff = CUTOFF_RP * float(r.mean())
        R, eps = _cutoff_and_softening(cutoff, softening)
        check_cutoff(R, _box_sides(sim))
    rebx = extras_for(sim)
    try:
        rebx.get_force(_FORCE_NAME)
    except AttributeError:
        pass
    else:
        raise ValueError("self-gravity is already added to this simulation")
    sim.gravity = "none"
    force = rebx.create_force(_FORCE_NAME)
    if module == "cutoff":
        state = lib.rp_gravity_cutoff_setup(ctypes.addressof(rebx), ctypes.addressof(force),
                                            every, R, eps)
    else:
        sim.opening_angle2 = opening_angle**2
        sim.N_ghost_x, sim.N_ghost_y = int(ghost_boxes[0]), int(ghost_boxes[1])
        state = lib.rp_gravity_setup(ctypes.addressof(rebx), ctypes.addressof(force),
                                     _MODULES[module], every)
    if not state:
        raise MemoryError("ringplug could not set up self-gravity")
    rebx.add_force(force)
    state = StateRef(rebx, state, "self-gravity force")
    if module == "cutoff":
        record_effect(sim, "gravity", {"module": module, "every": every, "cutoff": R,
                                       "softening": eps})  # for ringplug.restore
        return SelfGravity(sim, module, every, force, state, cutoff=R, softening=eps)
    record_effect(sim, "gravity", {"module": module, "every": every,
                                   "opening_angle": float(opening_angle),
                                   "ghost_boxes": [int(g) for g in ghost_boxes]})
    return SelfGravity(sim, module, every, force, state)


def cutoff_accelerations(positions: ArrayLike, masses: ArrayLike, cutoff: float, *,
                         G: float = 6.67430e-11, box: tuple[float, float] | None = None,
                         slip: float = 0.0, softening: float = 0.0,
                         threads: int = 0) -> NDArray[np.float64]:
    r"""The cut-off gravity of point masses (the ``"cutoff"`` module's kernel), once.

    Parameters
    ----------
    positions : array_like, shape (N, 3)
        Positions (m).  In a periodic box they may lie outside it: they are wrapped
        in (x into [-Lx/2, Lx/2) shifting y by the slip, y into [-Ly/2, Ly/2)).
    masses : array_like, shape (N,)
        Masses (kg).
    cutoff : float
        Cut-off radius R (m), > 0, ≤ Lx/2 and ≤ Ly/2 in a box.
    G : float
        Gravitational constant (m³ kg⁻¹ s⁻²), CODATA 2018 by default.
    box : (float, float), optional
        Sides (Lx, Ly) of a (shear-)periodic box centred on 0 (m); None: no images.
    slip : float
        y offset (m) of the box's +Lx image (Ψ Lx t wrapped into [-Ly/2, Ly/2)
        in a shear box; 0 in a plain periodic box).
    softening : float
        Plummer softening length (m), ≥ 0.
    threads : int
        Threads, 1 to `ringplug.threads.MAX_THREADS`; 0: ``OMP_NUM_THREADS`` if set,
        else 1.  The result is the same for any value.

    Returns
    -------
    ndarray, shape (N, 3)
        Accelerations (m/s²).
    """
    return _cutoff_accelerations(positions, masses, cutoff, G=G, box=box, slip=slip,
                                 softening=softening, threads=threads)


def _cutoff_accelerations(positions: ArrayLike, masses: ArrayLike, cutoff: float, *,
                          G: float = 6.67430e-11, box: tuple[float, float] | None = None,
                          slip: float = 0.0, softening: float = 0.0, threads: int = 0,
                          kernel: str = "best") -> NDArray[np.float64]:
    """`cutoff_accelerations` with a choice of kernel (``_KERNELS``; tests)."""
    nthreads = checks.integer("threads", threads, 0, MAX_THREADS)
    if kernel not in _KERNELS:
        raise ValueError(f"kernel must be one of {sorted(_KERNELS)}, got {kernel!r}")
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    m = np.ascontiguousarray(masses, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3 or m.shape != (pos.shape[0],):
        raise ValueError(f"positions must be (N, 3) and masses (N,), got {pos.shape} and {m.shape}")
    R, eps = _cutoff_and_softening(cutoff, softening)
    if box is not None:
        Lx, Ly = (_real("box side", v, "m") for v in box)
        if not (math.isfinite(Lx) and math.isfinite(Ly) and Lx > 0.0 and Ly > 0.0):
            raise ValueError(f"box sides must be finite and > 0 m, got {box!r}")
        check_cutoff(R, (Lx, Ly))
    else:
        Lx = Ly = 0.0
    x, y, z = (np.ascontiguousarray(pos[:, i]) for i in range(3))
    acc = np.empty((pos.shape[0], 3), dtype=np.float64)
    err = lib.rp_gravity_cutoff_accelerations_isa(
        pos.shape[0], x.ctypes.data_as(_dp), y.ctypes.data_as(_dp), z.ctypes.data_as(_dp),
        m.ctypes.data_as(_dp), int(box is not None), Lx, Ly, float(slip), R, eps, float(G),
        acc.ctypes.data_as(_dp), nthreads, _KERNELS[kernel])
    if err == -1:
        raise MemoryError("out of memory in the cut-off gravity")
    if err == -3:
        raise ValueError(f"the {kernel} cut-off kernel cannot run on this machine")
    if err:
        raise ValueError("cut-off gravity: non-finite positions, masses, G or slip")
    return acc

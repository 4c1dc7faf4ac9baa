"""Self-gravity of the patch, refreshed every few steps (C side: ``csrc/gravity.c``).

The reference study evaluates self-gravity every 50 steps and reuses the
accelerations in between.  `add_self_gravity` does that with REBOUND's own
gravity modules: the Barnes–Hut tree with shear-periodic ghost boxes, or direct
summation.  The simulation's own ``sim.gravity`` is set to ``"none"`` so REBOUND
does not evaluate gravity a second time.
"""

from __future__ import annotations

import ctypes

import rebound

from ._lib import lib
from .hill import extras_for

__all__ = ["SelfGravity", "add_self_gravity"]

_MODULES = {"tree": 3, "basic": 1}  # REB_GRAVITY_TREE, REB_GRAVITY_BASIC
_FORCE_NAME = "ringplug_gravity"

lib.rp_gravity_setup.restype = ctypes.c_void_p
lib.rp_gravity_setup.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_uint64]
lib.rp_gravity_refreshes.restype = ctypes.c_int64
lib.rp_gravity_refreshes.argtypes = [ctypes.c_void_p]


class SelfGravity:
    """Handle on the refreshed self-gravity of a simulation.

    Attributes
    ----------
    module : str
        ``"tree"`` or ``"basic"``.
    every : int
        Steps between refreshes.
    """

    def __init__(self, sim: rebound.Simulation, module: str, every: int, force: object,
                 state: int) -> None:
        self.sim = sim
        self.module = module
        self.every = every
        self._force = force
        self._state = state

    @property
    def refreshes(self) -> int:
        """Number of gravity evaluations so far."""
        return int(lib.rp_gravity_refreshes(self._state))


def add_self_gravity(sim: rebound.Simulation, module: str = "tree", every: int = 50,
                     opening_angle: float = 0.5, ghost_boxes: tuple[int, int] = (2, 2)
                     ) -> SelfGravity:
    """Add the particles' self-gravity, refreshed every ``every`` steps.

    Parameters
    ----------
    sim : rebound.Simulation
        The patch, with ``sim.G`` in SI (m³ kg⁻¹ s⁻²) and the Hill equations attached.
    module : {"tree", "basic"}
        REBOUND's Barnes–Hut tree (with ``ghost_boxes`` shear-periodic images) or
        direct summation over the particles in the box (plus ghost boxes).
    every : int
        Refresh interval in steps, ≥ 1 (the reference study uses 50).
    opening_angle : float
        Tree opening angle θ (rad), in (0, 1.5]; REBOUND's ``opening_angle2`` is θ².
    ghost_boxes : (int, int)
        Number of ghost boxes on each side in x and y, each ≥ 0.

    Raises
    ------
    ValueError
        Unknown module, ``every`` < 1, a bad opening angle or ghost-box count, gravity
        already added, or tree gravity with a shear rate Ψ > 0 (REBOUND 5.2's ghost
        boxes are then one box off in y; use ``"basic"`` or a body with Ψ < 0).
    """
    if module not in _MODULES:
        raise ValueError(f"module must be one of {sorted(_MODULES)}, got {module!r}")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be an integer >= 1 (steps), got {every!r}")
    if not (0.0 < opening_angle <= 1.5):
        raise ValueError(f"opening_angle must be in (0, 1.5] rad, got {opening_angle}")
    if len(ghost_boxes) != 2 or min(ghost_boxes) < 0:
        raise ValueError(f"ghost_boxes must be two integers >= 0, got {ghost_boxes}")
    if sim.boundary == "shear" and sim.OMEGA < 0 and module == "tree" and max(ghost_boxes) > 0:
        raise ValueError(
            "tree gravity with shear ghost boxes is wrong in REBOUND 5.2 when the shear "
            f"rate Psi > 0 (sim.OMEGA = {sim.OMEGA:.3g} < 0): use module='basic' or no ghost boxes"
        )
    rebx = extras_for(sim)
    try:
        rebx.get_force(_FORCE_NAME)
    except AttributeError:
        pass
    else:
        raise ValueError("self-gravity is already added to this simulation")
    sim.gravity = "none"
    sim.opening_angle2 = opening_angle**2
    sim.N_ghost_x, sim.N_ghost_y = int(ghost_boxes[0]), int(ghost_boxes[1])
    force = rebx.create_force(_FORCE_NAME)
    state = lib.rp_gravity_setup(ctypes.addressof(rebx), ctypes.addressof(force),
                                 _MODULES[module], every)
    if not state:
        raise MemoryError("ringplug could not set up self-gravity")
    rebx.add_force(force)
    return SelfGravity(sim, module, every, force, state)

r"""Streaming pressures summed over every step (the C side is ``csrc/streaming.c``).

The streaming part of the pressures on the planes z = 0 and x = 0 (paper eq. C.6) is
the momentum particles carry across the plane per unit time and area,

.. math::
    p_{z,str} = \frac{1}{A_z\,T}\sum_{\text{steps}}\;\sum_{z_i\,\text{changed sign}}
                m_i\,|\bar v_{z,i}|,

:math:`\bar v` the mean of the velocities before and after the step (the convention
of `ringplug.diagnostics.streaming_pressure`), T the summed time, A_z = W Ly, and
p_x,str likewise with x, v_x and A_x = t_v rp Ly.  `add_streaming_flux` attaches two
REBOUNDx operators that record every crossing of every step in C; a sample of two
states one step apart at output times, which is what
`ringplug.diagnostics.streaming_pressure` can do, sees only the crossings of that one
step (about 0.2 per output at τ = 0.05): useless as a time average.  Passages through
the periodic faces are not crossings.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

import numpy as np
import rebound

from . import checks
from ._cstruct import CForceHead, StateRef, check_mirror
from ._lib import lib
from .diagnostics import Box, ParticleState, _slab_side, _width
from .hill import extras_for, record_effect

__all__ = ["Streaming", "StreamingSums", "add_streaming_flux"]

_START_NAME = "ringplug_streaming_start"
_END_NAME = "ringplug_streaming"

lib.rp_streaming_setup.restype = ctypes.c_void_p
lib.rp_streaming_setup.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
lib.rp_streaming_set_fold.restype = ctypes.c_int
lib.rp_streaming_set_fold.argtypes = [ctypes.c_void_p, ctypes.c_int]
lib.rp_streaming_folded.restype = ctypes.c_uint64
lib.rp_streaming_folded.argtypes = [ctypes.c_void_p, ctypes.c_int]


class _CSums(ctypes.Structure):
    """``struct rp_streaming_sums`` of csrc/streaming.h."""

    _fields_ = [("steps", ctypes.c_uint64), ("n_cross_z", ctypes.c_uint64),
                ("n_cross_x", ctypes.c_uint64), ("time", ctypes.c_double),
                ("q_z", ctypes.c_double), ("q_x", ctypes.c_double)]


class _CPublic(ctypes.Structure):
    """``struct rp_streaming_public`` of csrc/streaming.h."""

    _fields_ = [("head", CForceHead), ("sums", _CSums)]


check_mirror(_CSums, "rp_streaming_sums")
check_mirror(_CPublic, "rp_streaming_public")


@dataclass(frozen=True)
class StreamingSums:
    """Streaming momentum sums over the steps since the last read.

    Attributes
    ----------
    steps : int
        Steps summed.
    time : float
        Their total length (s).
    q_z, q_x : float
        Sum over the z = 0 (x = 0) crossings of m |v_z| (m |v_x|) (kg m/s).
    n_cross_z, n_cross_x : int
        Crossings counted.
    """

    steps: int
    time: float
    q_z: float
    q_x: float
    n_cross_z: int
    n_cross_x: int

    def pressures(self, state: ParticleState, box: Box, *,
                  ring_width: str | float = "box") -> dict[str, float]:
        """The streaming pressures of eq. C.6 averaged over the summed steps.

        Units and areas as `ringplug.diagnostics.streaming_pressure`:
        A_z = W Ly (W from ``ring_width``: ``"box"``, ``"w_r"`` or metres), A_x =
        t_v rp Ly, with w_r and t_v of ``state`` (the end of the summed interval).

        Parameters
        ----------
        state : ParticleState
            The particles now (for W and t_v).
        box : Box
        ring_width : {"box", "w_r"} or float

        Returns
        -------
        dict
            ``p_z_str``, ``p_x_str`` (Pa; NaN if no time was summed or an area is 0),
            ``n_cross_z``, ``n_cross_x`` (crossings counted).
        """
        A_z = _width(ring_width, state, box) * box.Ly
        A_x = _slab_side(state.z) * box.Ly if state.n else 0.0
        T = self.time
        return {
            "p_z_str": self.q_z / (T * A_z) if T > 0 and A_z > 0 else math.nan,
            "p_x_str": self.q_x / (T * A_x) if T > 0 and A_x > 0 else math.nan,
            "n_cross_z": float(self.n_cross_z),
            "n_cross_x": float(self.n_cross_x),
        }


class Streaming:
    """Handle on the per-step streaming-flux sums of a simulation (see the module).

    The sums live in C, in a state the two operators share and REBOUNDx frees when
    both are removed; from then on every method raises `ringplug.StaleHandleError`
    (a RuntimeError).
    """

    def __init__(self, sim: rebound.Simulation, rebx: object, operators: tuple[object, object],
                 address: int) -> None:
        self.sim = sim
        self._rebx = rebx
        self._operators = operators
        self._ref = StateRef(rebx, address, "streaming-flux operators")

    @property
    def _c(self) -> _CPublic:
        return _CPublic.from_address(self._ref.get())

    def peek(self) -> StreamingSums:
        """The sums since the last read, without resetting them."""
        s = self._c.sums
        return StreamingSums(int(s.steps), float(s.time), float(s.q_z), float(s.q_x),
                             int(s.n_cross_z), int(s.n_cross_x))

    def read_accumulators(self) -> StreamingSums:
        """Return the sums since the last read and reset them to zero."""
        out = self.peek()
        s = self._c.sums
        ctypes.memset(ctypes.addressof(s), 0, ctypes.sizeof(s))
        return out

    @property
    def fold(self) -> bool:
        """Whether ghill may do the operators' two particle passes in its own loops.

        True by default: under ghill, when nothing else runs between the operators
        and the step, ghill records the start state in its first drift and tests
        the crossings in its last loop (csrc/streaming.c), which saves two passes
        over the particles per step.  The sums are the same bits either way; False
        makes the operators do all their work (for comparisons and benchmarks).
        """
        return bool(lib.rp_streaming_set_fold(self._ref.get(), -1))

    @fold.setter
    def fold(self, on: bool) -> None:
        lib.rp_streaming_set_fold(self._ref.get(), 1 if on else 0)

    @property
    def folded_steps(self) -> tuple[int, int]:
        """Steps so far whose start record and whose crossing test ghill's loops did."""
        a = self._ref.get()
        return int(lib.rp_streaming_folded(a, 0)), int(lib.rp_streaming_folded(a, 1))

    def get_state(self) -> dict[str, np.ndarray]:
        """The unread sums as arrays (for a checkpoint)."""
        s = self._c.sums
        return {"counters_u64": np.array([s.steps, s.n_cross_z, s.n_cross_x], dtype=np.uint64),
                "sums_f64": np.array([s.time, s.q_z, s.q_x], dtype=float)}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore what `get_state` returned."""
        try:
            u = np.asarray(state["counters_u64"], dtype=np.uint64)
            f = np.asarray(state["sums_f64"], dtype=float)
        except KeyError as e:
            raise ValueError(f"streaming state lacks {e.args[0]!r}") from None
        if u.shape != (3,) or f.shape != (3,):
            raise ValueError("streaming state arrays have the wrong shape")
        s = self._c.sums
        s.steps, s.n_cross_z, s.n_cross_x = (int(x) for x in u)
        s.time, s.q_z, s.q_x = (float(x) for x in f)

    def __repr__(self) -> str:
        if not self._ref.alive():
            return "<ringplug.Streaming (stale: its operators were removed)>"
        s = self.peek()
        return (f"<ringplug.Streaming steps={s.steps} n_cross_z={s.n_cross_z} "
                f"n_cross_x={s.n_cross_x}>")


def add_streaming_flux(sim: rebound.Simulation) -> Streaming:
    """Sum the streaming momentum flux across z = 0 and x = 0 at every step, in C.

    Works with every integrator and boundary; the operators only read the particles,
    so trajectories are unchanged bit for bit.  Under ghill their two passes over the
    particles are done inside ghill's own loops when nothing runs between (see
    `Streaming.fold`; the same sums, bit for bit).

    Parameters
    ----------
    sim : rebound.Simulation
        The patch (SI units).

    Returns
    -------
    Streaming
        Read the sums with `Streaming.read_accumulators` and turn them into
        pressures with `StreamingSums.pressures`.

    Raises
    ------
    TypeError
        ``sim`` is not a rebound.Simulation.
    ValueError
        The flux is already summed for this simulation.
    """
    checks.instance("sim", sim, rebound.Simulation, "a rebound.Simulation")
    rebx = extras_for(sim)
    try:
        rebx.get_operator(_END_NAME)
    except AttributeError:
        pass
    else:
        raise ValueError("the streaming flux is already summed for this simulation")
    start = rebx.create_operator(_START_NAME)
    end = rebx.create_operator(_END_NAME)
    address = lib.rp_streaming_setup(ctypes.addressof(rebx), ctypes.addressof(start),
                                     ctypes.addressof(end))
    rebx.process_messages()
    if not address:
        raise MemoryError("ringplug could not set up the streaming flux")
    record_effect(sim, "streaming", {})  # for ringplug.restore
    return Streaming(sim, rebx, (start, end), address)

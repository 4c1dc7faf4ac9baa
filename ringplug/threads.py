"""Threads of ringplug's C loops (OpenMP; C side: ``csrc/threads.c``).

The drift and kick of ``ghill``/``ghill_rk4``, the contact search and forces, the
cut-off gravity and the C diagnostics run their per-particle loops on OpenMP
threads.  Each simulation keeps its own setting (`set_threads`); ``0`` (the
default) means ``OMP_NUM_THREADS`` if it is set, else one thread, so that a
process running several simulations (a Dask worker, a sweep) does not start one
thread per core in each.  The diagnostics kernels, which take arrays rather
than a simulation, always use that default.

Results do not depend on the thread count: every loop either writes only its own
particle's data or sums in an order fixed by the particles alone, so a run with
4 threads gives the same bits as a run with 1 (tests/test_threads.py).

ghill's two particle loops give each thread one contiguous chunk of the particle
array, the same in both loops, sized by the threads' measured speeds
(`thread_chunks`): a thread on a slower core (a virtual CPU the host shares, a
laptop's efficiency core) gets fewer particles rather than holding the other up at
every step.  The chunks do not change the results either.

Threads need cores of their own.  With GNU libgomp's default wait policy a thread
that finishes a loop first spins for the other; on a machine whose cores are busy with
other processes (load above the core count) 2 threads were measured 15-30x slower in
wall time than 1 (N = 1e5, load 8), and as fast as 1 with ``OMP_WAIT_POLICY=passive``
(set before Python starts).  Hence the default of one thread.

Built without OpenMP (the compiler had none) everything runs on one thread;
`openmp_info` says so.  A process forked from one that already ran threads
(``multiprocessing`` with the fork start method) runs its loops on one thread:
GNU libgomp's thread pool does not survive ``fork``.
"""

from __future__ import annotations

import ctypes
import os
import warnings

import rebound

from . import checks
from ._lib import lib

__all__ = ["MAX_THREADS", "openmp_info", "set_threads", "thread_chunks", "threads_of"]

MAX_THREADS = 1024
"""Largest accepted thread setting."""

lib.rp_sim_set_threads.restype = ctypes.c_int
lib.rp_sim_set_threads.argtypes = [ctypes.c_void_p, ctypes.c_int]
lib.rp_sim_threads.restype = ctypes.c_int
lib.rp_sim_threads.argtypes = [ctypes.c_void_p]
lib.rp_openmp_enabled.restype = ctypes.c_int
lib.rp_openmp_enabled.argtypes = []
lib.rp_threads_resolve.restype = ctypes.c_int
lib.rp_threads_resolve.argtypes = [ctypes.c_int]
lib.rp_ghill_chunks.restype = ctypes.c_int
lib.rp_ghill_chunks.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_size_t), ctypes.c_int]
lib.rp_ghill_hold_chunks.restype = ctypes.c_int
lib.rp_ghill_hold_chunks.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_size_t),
                                     ctypes.c_int]
lib.rp_split_simulate.restype = ctypes.c_int
lib.rp_split_simulate.argtypes = [ctypes.c_size_t, ctypes.c_int, ctypes.POINTER(ctypes.c_double),
                                  ctypes.c_int, ctypes.POINTER(ctypes.c_size_t)]


def set_threads(sim: rebound.Simulation, threads: int | None) -> int:
    """Set the number of threads of every ringplug effect attached to ``sim``.

    Parameters
    ----------
    sim : rebound.Simulation
        A simulation with ringplug's integrator and/or contact and gravity forces
        already attached (effects attached later start with the default).
    threads : int or None
        Threads for the C loops, 1 to `MAX_THREADS`; ``0`` or ``None``: the default
        (``OMP_NUM_THREADS`` if set, else 1).  Results are the same for any value.

    Returns
    -------
    int
        The number of threads the loops will use (1 without OpenMP).
    """
    checks.instance("sim", sim, rebound.Simulation, "a rebound.Simulation")
    n = 0 if threads is None else checks.integer("threads", threads, 0, MAX_THREADS)
    if n > 1 and not lib.rp_openmp_enabled():
        warnings.warn(openmp_info(), RuntimeWarning, stacklevel=2)
    if lib.rp_sim_set_threads(ctypes.addressof(sim), n) < 0:
        raise ValueError(f"threads must be in [0, {MAX_THREADS}], got {threads}")
    return threads_of(sim)


def threads_of(sim: rebound.Simulation) -> int:
    """The number of threads ringplug's loops use for ``sim`` (1 without OpenMP)."""
    checks.instance("sim", sim, rebound.Simulation, "a rebound.Simulation")
    return int(lib.rp_sim_threads(ctypes.addressof(sim)))


def thread_chunks(sim: rebound.Simulation) -> list[tuple[int, int]]:
    """The particles each thread takes in ``ghill``'s two loops, as ``[lo, hi)`` index
    ranges of ``sim.particles``, one per thread (empty on one thread or before a step).

    ghill's loops give each thread one contiguous chunk, the same in both loops (its
    particles stay in its core's cache), sized by the threads' measured speeds: after
    every step the bounds move towards chunks proportional to each thread's particles
    per second (averaged over ~8 steps, on multiples of 64 particles).  A thread on a
    slower core (a host that gives a virtual CPU part of a core, a laptop's efficiency
    cores) then gets fewer particles instead of holding the other up at every step.
    The results do not depend on the chunks (tests/test_threads.py).

    Parameters
    ----------
    sim : rebound.Simulation
        A simulation integrated with ``ghill``.

    Returns
    -------
    list of (int, int)
    """
    checks.instance("sim", sim, rebound.Simulation, "a rebound.Simulation")
    bounds = (ctypes.c_size_t * (MAX_THREADS + 1))()
    team = int(lib.rp_ghill_chunks(ctypes.addressof(sim), bounds, MAX_THREADS))
    if team < 0:
        raise ValueError(f"thread_chunks needs the 'ghill' integrator, not "
                         f"{str(sim.integrator)!r}")
    return [(int(bounds[t]), int(bounds[t + 1])) for t in range(team)]


def _hold_chunks(sim: rebound.Simulation, bounds: list[int] | None) -> None:
    """For tests: hold ghill's chunks at ``bounds`` (0, ..., N; one more than the
    threads), or let them follow the threads' speeds again (None)."""
    arr = (ctypes.c_size_t * (len(bounds) if bounds else 1))(*(bounds or [0]))
    team = len(bounds) - 1 if bounds else 0
    if lib.rp_ghill_hold_chunks(ctypes.addressof(sim), arr, team) != 0:
        raise ValueError(f"bounds {bounds} are not 0 <= ... <= N = {sim.N} for ghill")


def _split_after(n: int, speeds: list[float], steps: int) -> list[int]:
    """For tests: the chunk bounds (0, ..., n) the split's rule reaches after ``steps``
    steps of threads with these speeds (items per second), from the static split."""
    sp = (ctypes.c_double * len(speeds))(*speeds)
    out = (ctypes.c_size_t * (len(speeds) + 1))()
    if lib.rp_split_simulate(n, len(speeds), sp, steps, out) != 0:
        raise ValueError(f"speeds {speeds} must be > 0, for 2 to 64 threads")
    return [int(b) for b in out]


def openmp_info() -> str:
    """One line: whether the C core has OpenMP and the default thread count."""
    if not lib.rp_openmp_enabled():
        return ("ringplug C core built without OpenMP (none in the compiler, or "
                "RINGPLUG_OPENMP=0 at build time): "
                "every loop runs on one thread")
    env = os.environ.get("OMP_NUM_THREADS")
    default = int(lib.rp_threads_resolve(0))
    where = f"OMP_NUM_THREADS={env}" if env else "OMP_NUM_THREADS unset"
    return (f"ringplug C core built with OpenMP: default {default} thread(s) ({where}); "
            f"{os.cpu_count()} cores; ringplug.set_threads or the 'threads' setting "
            "chooses per simulation")

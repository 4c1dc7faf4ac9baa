"""Load ringplug's C library and check it matches the running REBOUND.

The C core is compiled against the headers of one REBOUND release and reaches
into ``struct reb_simulation``; against any other release its field offsets
would be wrong.  Loading therefore refuses, with a clear error, when the running
REBOUND/REBOUNDx is not the one the library was built for.
"""

from __future__ import annotations

import ctypes
import glob
import os

import rebound
import reboundx

__all__ = ["lib", "rebound_lib", "reboundx_lib", "ReboundVersionError"]


class ReboundVersionError(ImportError):
    """The installed REBOUND or REBOUNDx is not the release ringplug was built against."""


def _find_library() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    candidates = sorted(glob.glob(os.path.join(here, "_libringplug*.so")))
    if not candidates:
        raise ImportError(
            f"ringplug's C library (_libringplug*.so) is missing from {here}; "
            "install the package with 'pip install .' (or 'pip install -e .')."
        )
    return candidates[0]


def _global(cdll: ctypes.CDLL) -> ctypes.CDLL:
    # Re-open the library REBOUND(x) already loaded with RTLD_GLOBAL: the same
    # instance (same globals) then resolves our library's undefined symbols,
    # whichever directory an editable or a wheel install put us in.
    return ctypes.CDLL(cdll._name, mode=ctypes.RTLD_GLOBAL)


def check_versions(built_rebound: str, built_reboundx: str, built_size: int,
                   running_rebound: str, running_reboundx: str, running_size: int) -> None:
    """Raise `ReboundVersionError` unless the built and running versions agree.

    Parameters
    ----------
    built_rebound, built_reboundx : str
        Versions the C library was compiled against.
    built_size : int
        ``sizeof(struct reb_simulation)`` at compile time (bytes).
    running_rebound, running_reboundx : str
        Versions of the imported ``rebound`` and ``reboundx``.
    running_size : int
        ``reb_simulation_struct_size()`` of the loaded librebound (bytes).
    """
    if built_rebound != running_rebound or built_reboundx != running_reboundx:
        raise ReboundVersionError(
            f"ringplug was built against rebound {built_rebound} / reboundx "
            f"{built_reboundx}, but rebound {running_rebound} / reboundx "
            f"{running_reboundx} is installed; reinstall ringplug "
            "(pip install --force-reinstall --no-cache-dir ringplug) or install "
            f"rebound=={built_rebound} reboundx=={built_reboundx}."
        )
    if built_size != running_size:
        raise ReboundVersionError(
            f"struct reb_simulation is {running_size} bytes in the loaded librebound "
            f"but {built_size} bytes in the headers ringplug was built with; "
            "reinstall ringplug against this REBOUND."
        )


rebound_lib = _global(rebound.clibrebound)
reboundx_lib = _global(reboundx.clibreboundx)
lib = ctypes.CDLL(_find_library())

lib.rp_built_rebound_version.restype = ctypes.c_char_p
lib.rp_built_reboundx_version.restype = ctypes.c_char_p
lib.rp_built_simulation_struct_size.restype = ctypes.c_size_t
rebound_lib.reb_simulation_struct_size.restype = ctypes.c_size_t

check_versions(
    lib.rp_built_rebound_version().decode(),
    lib.rp_built_reboundx_version().decode(),
    lib.rp_built_simulation_struct_size(),
    rebound.__version__,
    reboundx.__version__,
    rebound_lib.reb_simulation_struct_size(),
)

if lib.rp_register_integrators() != 0:
    raise ImportError("ringplug could not register its integrators with REBOUND")

lib.rp_hill_force_setup.restype = ctypes.c_void_p
lib.rp_hill_force_setup.argtypes = [ctypes.c_void_p, ctypes.c_void_p,
                                    ctypes.c_double, ctypes.c_double, ctypes.c_double]

# Contacts (csrc/contact.c, ringplug/contact.py).
lib.rp_contacts_setup.restype = ctypes.c_void_p
lib.rp_contacts_setup.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
lib.rp_contacts_memory.restype = ctypes.c_size_t
lib.rp_contacts_memory.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
lib.rp_contacts_set_memory.restype = ctypes.c_int
lib.rp_contacts_set_memory.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                                       ctypes.c_size_t]
reboundx_lib.rebx_get_param.restype = ctypes.c_void_p
reboundx_lib.rebx_get_param.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_char_p]

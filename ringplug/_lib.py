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

__all__ = ["lib", "rebound_lib", "reboundx_lib", "ReboundVersionError"]


class ReboundVersionError(ImportError):
    """The installed REBOUND or REBOUNDx is not the release ringplug was built against."""


def _find_library() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    candidates = sorted(glob.glob(os.path.join(here, "_libringplug*.so")))
    if not candidates:
        if os.path.exists(os.path.join(os.path.dirname(here), "csrc")):
            # The bare source tree, found first because Python looks in the current
            # directory (the repository root) before the installed package: use the
            # library of that installed package when it is this very version.
            installed = _installed_library()
            if installed is not None:
                return installed
            raise ImportError(
                f"this is ringplug's source tree ({here}), imported because the current "
                "directory is the repository root, and it has no compiled library: run "
                "Python from another directory to use the installed ringplug, or build "
                "the library here with 'pip install -e .'"
            )
        raise ImportError(
            f"ringplug's C library (_libringplug*.so) is missing from {here}; "
            "reinstall the package ('pip install --force-reinstall --no-deps .' from the "
            "source tree)."
        )
    return candidates[0]


def _installed_library() -> str | None:
    """The compiled library of the installed ringplug distribution of this version."""
    from importlib import metadata

    from ._version import __version__

    # Every distribution of the name: 'pip install .' also leaves a ringplug.egg-info in
    # the repository root, which the current directory on sys.path finds first.
    for dist in metadata.distributions(name="ringplug"):
        if dist.version != __version__:
            continue
        for f in dist.files or ():
            if f.parent.name == "ringplug" and f.name.startswith("_libringplug") \
                    and f.name.endswith(".so"):
                path = str(dist.locate_file(f))
                if os.path.exists(path):
                    return path
    return None


_REINSTALL_REBOUNDX = (
    "pip install --force-reinstall --no-deps --no-cache-dir --no-binary reboundx "
    "reboundx==5.1.0"
)


def _load_library() -> ctypes.CDLL:
    """Load ``_libringplug`` and, through it, the environment's ``libreboundx``.

    ringplug's library names ``librebound`` and ``libreboundx`` by file name with an
    ``$ORIGIN``-relative rpath, so loading it maps both from this environment.  The
    dynamic linker then knows ``librebound`` under the bare name that ``libreboundx``
    asks for, and ``libreboundx`` loads whatever absolute RUNPATHs its own build
    baked in (REBOUNDx 5.1.0 ships only an sdist; a wheel built for another venv and
    reused from pip's cache points at that venv).  This is why ringplug imports
    ``reboundx`` only after this call.
    """
    path = _find_library()
    try:
        return ctypes.CDLL(path)
    except OSError as exc:
        raise ImportError(
            f"ringplug's C library {path} could not be loaded ({exc}); it looks for "
            "librebound and libreboundx next to the ringplug package (site-packages); "
            "reinstall ringplug in this environment: pip install --force-reinstall "
            "--no-deps --no-cache-dir ."
        ) from None


def loaded_librebound_files(maps: str) -> list[str]:
    """Distinct ``librebound`` files mapped into a process, from its ``/proc/self/maps``."""
    files = set()
    for line in maps.splitlines():
        path = line.split()[-1] if line.split() else ""
        name = os.path.basename(path)
        if name.startswith("librebound.") or name.startswith("librebound-"):
            files.add(path)
    return sorted(files)


def _check_one_librebound() -> None:
    # Two copies of REBOUND's globals in one process: either reboundx was imported before
    # ringplug from a wheel built for another venv, or this ringplug is a source tree
    # whose library was built in place (an editable install) for another venv.
    try:
        with open("/proc/self/maps") as fh:
            files = loaded_librebound_files(fh.read())
    except OSError:
        return  # not Linux: nothing to read, the dynamic linker differs anyway
    if len(files) > 1:
        raise ImportError(
            f"two copies of librebound are loaded ({', '.join(files)}). Either reboundx "
            "was imported before ringplug and bound to another environment's librebound "
            f"(import ringplug first, or rebuild reboundx for this venv: "
            f"{_REINSTALL_REBOUNDX}), or the ringplug imported here ({_find_library()}) "
            "was built in place for another environment (run Python outside the source "
            "tree, or rebuild it here with 'pip install -e .')"
        )


def _import_reboundx():
    try:
        import reboundx
    except OSError as exc:
        raise ImportError(
            f"REBOUNDx's own library does not load in this environment ({exc}). "
            "REBOUNDx 5.1.0 is built from source and bakes absolute library paths of the "
            "environment it was first built in; a copy reused from pip's cache breaks in "
            f"another venv. Rebuild it here: {_REINSTALL_REBOUNDX}"
        ) from None
    return reboundx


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


lib = _load_library()
reboundx = _import_reboundx()
_check_one_librebound()
rebound_lib = rebound.clibrebound
reboundx_lib = reboundx.clibreboundx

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

# Contacts (csrc/contact.c, ringplug/contact.py).
lib.rp_contacts_setup.restype = ctypes.c_void_p
lib.rp_contacts_setup.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
lib.rp_contacts_memory.restype = ctypes.c_size_t
lib.rp_contacts_memory.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
lib.rp_contacts_set_memory.restype = ctypes.c_int
lib.rp_contacts_set_memory.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                                       ctypes.c_size_t]

"""ringplug: local planetary-ring patches around non-spherical bodies, on REBOUND.

SI units throughout (m, kg, s; G = scipy.constants.G).
"""

from . import diagnostics, sweep  # sweep imports Dask only when a sweep runs
from ._cstruct import StaleHandleError
from ._lib import ReboundVersionError
from ._version import __version__
from .body import (
    Frequencies,
    FrequencySquares,
    LaplaceWarning,
    ScaledFrequencies,
    Spheroid,
    frequency_squares_over_beta,
)
from .contact import Contacts, add_contacts
from .crosscheck import crosscheck
from .gravity import SelfGravity, add_self_gravity
from .hill import FIT_INTEGRATORS, HillTerms, attach, extras_for
from .multipole import PRESETS, Multipole, preset
from .orbit import OrbitFrequencies, add_body_force, measure_orbit_frequencies
from .patch import Patch, PatchConfig, load_config
from .restore import Restored, restore
from .streaming import Streaming, add_streaming_flux
from .threads import openmp_info, set_threads

__all__ = [
    "FIT_INTEGRATORS",
    "Contacts",
    "Frequencies",
    "FrequencySquares",
    "HillTerms",
    "LaplaceWarning",
    "Multipole",
    "OrbitFrequencies",
    "PRESETS",
    "Patch",
    "PatchConfig",
    "ReboundVersionError",
    "Restored",
    "ScaledFrequencies",
    "SelfGravity",
    "Spheroid",
    "StaleHandleError",
    "Streaming",
    "__version__",
    "add_body_force",
    "add_contacts",
    "add_self_gravity",
    "add_streaming_flux",
    "attach",
    "crosscheck",
    "diagnostics",
    "extras_for",
    "frequency_squares_over_beta",
    "load_config",
    "measure_orbit_frequencies",
    "openmp_info",
    "preset",
    "restore",
    "set_threads",
    "sweep",
]

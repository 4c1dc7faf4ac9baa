"""ringplug: local planetary-ring patches around non-spherical bodies, on REBOUND.

SI units throughout (m, kg, s; G = scipy.constants.G).
"""

from ._lib import ReboundVersionError
from .body import (
    Frequencies,
    FrequencySquares,
    LaplaceWarning,
    ScaledFrequencies,
    Spheroid,
    frequency_squares_over_beta,
)
from .hill import HillTerms, attach

__version__ = "0.1.0"

__all__ = ["Frequencies", "HillTerms", "ReboundVersionError", "attach", "__version__"]
__all__ += [
    "FrequencySquares",
    "LaplaceWarning",
    "ScaledFrequencies",
    "Spheroid",
    "frequency_squares_over_beta",
]
from .contact import Contacts, add_contacts  # noqa: E402

__all__ += ["Contacts", "add_contacts"]
from . import diagnostics  # noqa: E402

__all__ += ["diagnostics"]
from .gravity import SelfGravity, add_self_gravity  # noqa: E402
from .patch import Patch, PatchConfig, load_config  # noqa: E402

__all__ += ["Patch", "PatchConfig", "SelfGravity", "add_self_gravity", "load_config"]

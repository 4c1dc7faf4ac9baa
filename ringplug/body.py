"""Central bodies, seen from the ring through three frequencies.

The central body acts on a local ring patch only through the circular (Ω),
epicyclic (κ) and vertical (ν) frequencies at the guiding centre.  `Frequencies`
holds them; bodies that compute them from their shape live beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real

__all__ = ["Frequencies"]


def _finite_real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise TypeError(f"{name} must be a real number (rad/s), got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


@dataclass(frozen=True, init=False)
class Frequencies:
    r"""Circular, epicyclic and vertical frequencies at a ring's guiding centre.

    The generalised Hill equations of the patch are

    .. math::
        \ddot x - 2\Omega\dot y + (\kappa^2 - 4\Omega^2) x = F_x/m,\quad
        \ddot y + 2\Omega\dot x = F_y/m,\quad
        \ddot z + \nu^2 z = F_z/m .

    Parameters
    ----------
    Omega : float
        Circular frequency Ω (rad/s), finite and > 0.
    kappa : float
        Epicyclic frequency κ (rad/s), finite and > 0 (κ² ≤ 0 has no epicycles and
        no shearing sheet; use `from_squares` to pass κ² and get that refused).
    nu : float, optional
        Vertical frequency ν (rad/s), finite and ≥ 0.  Give either ``nu`` or ``nu2``.
    nu2 : float, optional
        ν² (rad²/s²), finite, any sign.  ν² < 0 (a vertically unstable plane, which
        some bodies have) is supported: the exact Hill flow then uses cosh/sinh and
        vertical displacements grow as exp(|ν| t).

    Attributes
    ----------
    Psi : float
        Shear rate Ψ = (κ² − 4Ω²)/(2Ω) (rad/s); −1.5 Ω for a Keplerian disk.  The mean
        azimuthal velocity of a guiding centre at radial offset x is Ψx.
    xi : float
        ξ = κ² − 3Ω² (rad²/s²), the radial tidal term of the paper.
    """

    Omega: float
    kappa: float
    nu2: float

    def __init__(self, Omega: float, kappa: float, nu: float | None = None, *,
                 nu2: float | None = None) -> None:
        O = _finite_real("Omega", Omega)
        k = _finite_real("kappa", kappa)
        if O <= 0.0:
            raise ValueError(f"Omega must be > 0 rad/s, got {O}")
        if k <= 0.0:
            raise ValueError(f"kappa must be > 0 rad/s (kappa**2 > 0 for epicycles), got {k}")
        if (nu is None) == (nu2 is None):
            raise TypeError("give exactly one of nu (rad/s) or nu2 (rad^2/s^2)")
        if nu is not None:
            n = _finite_real("nu", nu)
            if n < 0.0:
                raise ValueError(f"nu must be >= 0 rad/s (pass nu2 < 0 for an unstable plane), got {n}")
            n2 = n * n
        else:
            n2 = _finite_real("nu2", nu2)
        object.__setattr__(self, "Omega", O)
        object.__setattr__(self, "kappa", k)
        object.__setattr__(self, "nu2", n2)

    @classmethod
    def from_squares(cls, Omega2: float, kappa2: float, nu2: float) -> Frequencies:
        """Build from Ω², κ², ν² (rad²/s²), as a potential's derivatives give them.

        Raises
        ------
        ValueError
            If Ω² ≤ 0 or κ² ≤ 0 (no circular orbits / no epicycles), or any is not finite.
        """
        O2 = _finite_real("Omega2", Omega2)
        k2 = _finite_real("kappa2", kappa2)
        if O2 <= 0.0:
            raise ValueError(f"Omega2 must be > 0 rad^2/s^2 (no circular orbit), got {O2}")
        if k2 <= 0.0:
            raise ValueError(
                f"kappa2 must be > 0 rad^2/s^2, got {k2}: kappa**2 <= 0 has no epicycles "
                "and no shearing sheet"
            )
        return cls(math.sqrt(O2), math.sqrt(k2), nu2=nu2)

    @classmethod
    def keplerian(cls, Omega: float) -> Frequencies:
        """Point-mass (spherical) body: Ω = κ = ν (rad/s)."""
        return cls(Omega, Omega, Omega)

    @property
    def nu(self) -> float:
        """Vertical frequency ν (rad/s); NaN when ν² < 0 (see `nu2`)."""
        return math.sqrt(self.nu2) if self.nu2 >= 0.0 else math.nan

    @property
    def Psi(self) -> float:
        """Shear rate Ψ = (κ² − 4Ω²)/(2Ω) (rad/s)."""
        return (self.kappa**2 - 4.0 * self.Omega**2) / (2.0 * self.Omega)

    @property
    def xi(self) -> float:
        """ξ = κ² − 3Ω² (rad²/s²)."""
        return self.kappa**2 - 3.0 * self.Omega**2

    @property
    def period(self) -> float:
        """Orbital period 2π/Ω (s)."""
        return 2.0 * math.pi / self.Omega

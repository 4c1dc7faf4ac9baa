r"""Axisymmetric bodies given by their zonal harmonics, and the named body presets.

`Multipole` is a body known by its exterior potential in the standard geodesy form,
with the gravitational parameter GM, a reference radius R and the even zonal
harmonics J₂, J₄, … (spherical radius ρ, latitude φ, ``sin φ = z/ρ``):

.. math::
    \Phi(\rho, \varphi) = -\frac{GM}{\rho}\Big[1 - \sum_{n\ge1} J_{2n}
        \Big(\frac{R}{\rho}\Big)^{2n} P_{2n}(\sin\varphi)\Big] .

This is how planets are measured (spacecraft tracking gives GM and the J's); a real
planet is centrally condensed, so its J's are not those of a homogeneous spheroid of
its shape (`ringplug.Spheroid`), which `Spheroid.multipole` gives for comparison.

`preset` returns the named bodies of `PRESETS`, each with its source.

SI units throughout (m, kg, s, rad/s); G = ``scipy.constants.G``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from numbers import Real
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize
from scipy.constants import G

from . import checks
from .body import Frequencies, FrequencySquares, Spheroid, _positive, _positive_array

__all__ = ["Multipole", "PRESETS", "Preset", "preset"]

_METHODS = ("closed", "quad")
# Nodes of the trapezoid rule on the circle of the "quad" method: its error falls as
# (h/d)^n with d ≥ 4h the distance to the nearest singularity (ρ = 0), so 64 nodes
# leave < 1e-38; round-off, not the rule, limits it.
_CONTOUR_NODES = 64


def _legendre_at_zero(n_max: int) -> NDArray[np.float64]:
    """P_2n(0) = (−1)ⁿ (2n)!/(4ⁿ (n!)²) for n = 1 … n_max, by its ratio recurrence."""
    p = np.empty(n_max)
    prev = 1.0
    for n in range(1, n_max + 1):
        prev = -prev * (2 * n - 1) / (2 * n)
        p[n - 1] = prev
    return p


def _horner(coef: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Σₙ coef[n−1] xⁿ for n = 1 … len(coef) (0 for no coefficients)."""
    out = np.zeros_like(x)
    for c in coef[::-1]:
        out = (out + c) * x
    return out


def _legendre_sum(J: NDArray[np.float64], s: ArrayLike, mu: ArrayLike) -> ArrayLike:
    """Σₙ J_2n s^{2n} P_2n(μ), P_l by Bonnet's recurrence (real or complex μ, s)."""
    total = np.zeros_like(mu * s)
    if len(J) == 0:
        return total
    p_prev, p = np.ones_like(mu), mu
    s2 = s * s
    sp = np.ones_like(total)
    for ell in range(2, 2 * len(J) + 1):
        p_prev, p = p, ((2 * ell - 1) * mu * p - (ell - 1) * p_prev) / ell
        if ell % 2 == 0:
            sp = sp * s2
            total = total + J[ell // 2 - 1] * sp * p
    return total


class Multipole:
    r"""An axisymmetric body given by GM, a reference radius R and its even zonal harmonics.

    Exterior potential (ρ spherical radius, z height above the equator, μ = z/ρ):

    .. math::
        \Phi = -\frac{GM}{\rho}\Big[1 - \sum_{n=1}^{N} J_{2n} (R/\rho)^{2n} P_{2n}(\mu)\Big].

    With x = (R/r)², p_n = P_2n(0) = (−1)ⁿ(2n)!/(4ⁿ(n!)²) and differentiating term by
    term in the equatorial plane (the derivation is in ``docs/bodies.md``):

    .. math::
        \Omega^2 = \frac{GM}{r^3}\Big[1 - \sum (2n+1)\,p_n J_{2n} x^n\Big],\quad
        \kappa^2 = \frac{GM}{r^3}\Big[1 + \sum (2n+1)(2n-1)\,p_n J_{2n} x^n\Big],\quad
        \nu^2 = \frac{GM}{r^3}\Big[1 - \sum (2n+1)^2\,p_n J_{2n} x^n\Big].

    ν² uses Legendre's equation, P''_l(0) = −l(l+1)P_l(0); κ² + ν² = 2Ω² then holds
    term by term ((2n+1)(2n−1) − (2n+1)² + 2(2n+1) = 0), the check of Laplace's equation.
    For J₂ alone: Ω² ≈ GM/r³(1 + 1.5J₂x), κ² ≈ GM/r³(1 − 1.5J₂x), ν² ≈ GM/r³(1 + 4.5J₂x).

    The series describes the field outside the sphere ρ = R (for a planet: outside the
    planet; R is usually its equatorial radius); points with ρ ≤ R are refused.

    Parameters
    ----------
    GM : float
        Gravitational parameter (m³/s²), finite, > 0.  Mass = GM/G.
    R : float
        Reference radius of the harmonics (m), finite, > 0.
    J : sequence of float
        J₂, J₄, J₆, … (dimensionless, finite), relative to `R`; empty for a point mass.
        Odd harmonics (north–south asymmetry) are not modelled: the equatorial plane is
        then a plane of symmetry, as the local patch assumes.
    mean_radius : float, optional
        Radius of the sphere of the body's volume (m), > 0.  Only `zeta` needs it
        (ζ = r²/mean_radius², the paper's scaled distance, matching
        `Spheroid.zeta` for ``mean_radius = Spheroid.effective_radius``).
    name : str, optional
        A label for tables and repr.

    Examples
    --------
    >>> saturn = ringplug.preset("saturn")          # Cassini's J2..J12
    >>> saturn.frequencies(1.0e8)                    # Ω, κ, ν at 100,000 km (rad/s)
    """

    def __init__(self, *, GM: float, R: float, J: Sequence[float] | ArrayLike = (),
                 mean_radius: float | None = None, name: str | None = None) -> None:
        self._GM = _positive("GM", GM, "m^3/s^2")
        self._R = _positive("R", R, "m")
        if isinstance(J, (str, bytes)) or isinstance(J, Real):
            raise TypeError(f"J must be a sequence of real numbers [J2, J4, ...], got {J!r}")
        try:
            Js = np.array([float(x) for x in J], dtype=float)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"J must be a sequence of real numbers [J2, J4, ...], got {J!r}"
                            ) from exc
        if not np.all(np.isfinite(Js)):
            raise ValueError(f"J must be finite (dimensionless), got {list(Js)}")
        self._J = Js
        self._J.setflags(write=False)
        self._mean_radius = (None if mean_radius is None
                             else _positive("mean_radius", mean_radius, "m"))
        if name is not None and not isinstance(name, str):
            raise TypeError(f"name must be a str, got {type(name).__name__}")
        self.name = name
        n = np.arange(1, len(Js) + 1, dtype=float)
        pJ = _legendre_at_zero(len(Js)) * Js
        # Coefficients of xⁿ in the brackets of Ω², κ², ν² (class docstring).
        self._cO = -(2 * n + 1) * pJ
        self._ck = (2 * n + 1) * (2 * n - 1) * pJ
        self._cn = -(2 * n + 1) ** 2 * pJ

    # -- properties ----------------------------------------------------------

    @property
    def GM(self) -> float:
        """Gravitational parameter GM (m³/s²)."""
        return self._GM

    @property
    def mass(self) -> float:
        """Mass GM/G (kg)."""
        return self._GM / G

    @property
    def R(self) -> float:
        """Reference radius of the harmonics (m)."""
        return self._R

    @property
    def J(self) -> tuple[float, ...]:
        """(J₂, J₄, …), dimensionless, relative to `R`."""
        return tuple(float(x) for x in self._J)

    @property
    def J2(self) -> float:
        """J₂ relative to `R` (dimensionless); 0 for a point mass."""
        return float(self._J[0]) if len(self._J) else 0.0

    @property
    def mean_radius(self) -> float | None:
        """Radius of the sphere of equal volume (m), or None if not given."""
        return self._mean_radius

    def __repr__(self) -> str:
        label = f"{self.name!r}, " if self.name else ""
        js = ", ".join(f"{x:.6g}" for x in self._J[:4]) + (", ..." if len(self._J) > 4 else "")
        return (f"Multipole({label}GM={self._GM:.10g} m^3/s^2, R={self._R:.6g} m, "
                f"J=[{js}] ({len(self._J)} terms))")

    def equivalent_sphere(self) -> Multipole:
        """The point mass (or homogeneous sphere) of the same GM: the reference
        (subscript 0) of the paper's scaled frequencies, eq. (13)."""
        return Multipole(GM=self._GM, R=self._R, J=(), mean_radius=self._mean_radius,
                         name=f"{self.name} (sphere)" if self.name else None)

    # -- ring quantities -----------------------------------------------------

    def _radii(self, r: ArrayLike) -> NDArray[np.float64]:
        ra = _positive_array("r", r, "m")
        inside = ra <= self._R
        if np.any(inside):
            raise ValueError(
                f"r must be > R = {checks.short(self._R)} m (the harmonic series describes the "
                f"field outside the sphere of the reference radius), got r = "
                f"{checks.short(ra[inside].flat[0])} m"
            )
        return ra

    def zeta(self, r: ArrayLike) -> float | NDArray[np.float64]:
        """ζ = r²/mean_radius² (dimensionless), as the paper scales ring distances.

        Raises
        ------
        ValueError
            If the body was built without `mean_radius`.
        """
        if self._mean_radius is None:
            raise ValueError("zeta needs the body's mean_radius (m), which this Multipole "
                             "was built without; pass mean_radius=... or use the radius")
        ra = _positive_array("r", r, "m")
        out = ra * ra / self._mean_radius**2
        return float(out) if out.ndim == 0 else out

    def frequency_squares(self, r: ArrayLike, *, method: str = "closed") -> FrequencySquares:
        """Ω², κ², ν² (rad²/s²) in the equatorial plane at ring radii r (m), vectorised.

        Parameters
        ----------
        r : array_like
            Distances from the body's centre (m), each finite and > R.
        method : {"closed", "quad"}
            The closed series of the class docstring (default), or the derivatives of
            `potential` itself by contour quadrature (Cauchy's integral formula with
            the trapezoid rule on a circle in the complex r or z plane): an
            independent check that does not use the coefficients above.

        Returns
        -------
        FrequencySquares
            Arrays of r's shape (floats for a scalar r).  κ² ≤ 0 is returned as is.
        """
        if method not in _METHODS:
            raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
        ra = self._radii(r)
        if method == "closed":
            x = (self._R / ra) ** 2
            u = self._GM / ra**3
            O2 = u * (1.0 + _horner(self._cO, x))
            k2 = u * (1.0 + _horner(self._ck, x))
            n2 = u * (1.0 + _horner(self._cn, x))
        else:
            O2, k2, n2 = (np.empty_like(ra) for _ in range(3))
            for i in np.ndindex(ra.shape):
                O2[i], k2[i], n2[i] = self._contour_squares(float(ra[i]))
        if ra.ndim == 0:
            return FrequencySquares(float(O2), float(k2), float(n2))
        return FrequencySquares(O2, k2, n2)

    def _contour_squares(self, r: float) -> tuple[float, float, float]:
        # The circle keeps |ρ| ≥ r − h > R, where the terms of the series still
        # decrease, so no term is evaluated where it is large and cancels.
        h = min(0.25 * r, 0.9 * (r - self._R))
        th = 2.0 * np.pi * np.arange(_CONTOUR_NODES) / _CONTOUR_NODES
        e = np.exp(1j * th)
        fr = self._potential_complex(r + h * e, np.zeros_like(e))
        fz = self._potential_complex(np.full_like(e, r), h * e)
        d1 = float(np.mean(fr * np.exp(-1j * th)).real) / h
        d2 = 2.0 * float(np.mean(fr * np.exp(-2j * th)).real) / h**2
        dz2 = 2.0 * float(np.mean(fz * np.exp(-2j * th)).real) / h**2
        O2 = d1 / r
        return O2, d2 + 3.0 * O2, dz2

    def _potential_complex(self, r: NDArray, z: NDArray) -> NDArray:
        rho = np.sqrt(r * r + z * z)  # principal branch: Re(r² + z²) > 0 on the contours
        return -self._GM / rho * (1.0 - _legendre_sum(self._J, self._R / rho, z / rho))

    def frequencies(self, r: float, *, method: str = "closed") -> Frequencies:
        """Ω, κ, ν (rad/s) at ring radius r (m), r > R, in the equatorial plane.

        Raises
        ------
        ValueError
            If r ≤ R, or if κ² ≤ 0 there (no epicycles, no shearing sheet).
        """
        rr = _positive("r", r, "m")
        O2, k2, n2 = self.frequency_squares(rr, method=method)
        if O2 <= 0.0 or k2 <= 0.0:
            raise ValueError(
                f"Omega^2 = {O2:.6g}, kappa^2 = {k2:.6g} rad^2/s^2 at r = {rr} m around "
                f"{self!r}: no stable circular orbit there (no shearing sheet)"
            )
        return Frequencies.from_squares(O2, k2, n2)

    def potential(self, r: ArrayLike, z: ArrayLike = 0.0) -> float | NDArray[np.float64]:
        """Exterior potential Φ(r, z) (J/kg = m²/s²) at cylindrical radius r, height z (m).

        Broadcast over r and z; points with ρ = √(r² + z²) ≤ R are refused.
        """
        ra = np.asarray(r, dtype=float)
        za = np.asarray(z, dtype=float)
        if np.any(~np.isfinite(ra) | (ra < 0.0)):
            raise ValueError(f"r must be finite and >= 0 m, got {ra[~(ra >= 0.0)].flat[0]}")
        if np.any(~np.isfinite(za)):
            raise ValueError(f"z must be finite (m), got {za[~np.isfinite(za)].flat[0]}")
        ra, za = np.broadcast_arrays(ra, za)
        rho = np.hypot(ra, za)
        inside = rho <= self._R
        if np.any(inside):
            raise ValueError(
                f"sqrt(r^2 + z^2) must be > R = {self._R} m (the harmonic series holds "
                f"outside the reference sphere), got {rho[inside].flat[0]} m"
            )
        phi = -self._GM / rho * (1.0 - _legendre_sum(self._J, self._R / rho, za / rho))
        return float(phi) if phi.ndim == 0 else phi

    def roche_radius(self, particle_density: float) -> float:
        r"""Roche radius r_Roche (m) for identical particles of `particle_density`.

        The same criterion as `Spheroid.roche_radius` (paper eq. C.7): the tidal
        stretching of a synchronously rotating pair of touching particles equals
        their mutual attraction, 4Ω² − κ² = πGρ_p/3, solved here on r > R.

        Parameters
        ----------
        particle_density : float
            ρ_p (kg/m³), finite, > 0.

        Raises
        ------
        ValueError
            If 4Ω² − κ² < πGρ_p/3 already just outside R: the Roche radius then lies
            inside the reference sphere, where the series does not describe the field.
        """
        rho_p = _positive("particle_density", particle_density, "kg/m^3")
        target = math.pi * G * rho_p / 3.0

        def excess(r: float) -> float:
            O2, k2, _ = self.frequency_squares(r)
            return (4.0 * O2 - k2) / target - 1.0

        lo = self._R * (1.0 + 1e-12)
        if excess(lo) < 0.0:
            raise ValueError(
                f"the Roche radius for particle_density = {rho_p} kg/m^3 lies inside R = "
                f"{self._R} m, where the harmonic series does not describe the field"
            )
        hi = max(2.0 * lo, 2.0 * (9.0 * self._GM / (math.pi * G * rho_p)) ** (1.0 / 3.0))
        while excess(hi) > 0.0:
            hi *= 2.0
        return optimize.brentq(excess, lo, hi, xtol=1e-300, rtol=4.0 * np.finfo(float).eps,
                               maxiter=500)

    def guiding_centre_radius(self, L_z: float) -> float:
        """Radius r_g (m) of the circular orbit of specific angular momentum `L_z`.

        r_g² Ω(r_g) = L_z (m²/s); the epicycle of a slightly eccentric equatorial orbit
        is centred there, not at its initial or mean radius (which differ from r_g at
        first and second order in the eccentricity).
        """
        return _guiding_centre(self, L_z, self._R)


def _guiding_centre(body: Multipole | Spheroid, L_z: float, r_min: float) -> float:
    Lz = _positive("L_z", L_z, "m^2/s")

    def f(r: float) -> float:
        return r * r * math.sqrt(body.frequency_squares(r).Omega2) / Lz - 1.0

    lo = r_min * (1.0 + 1e-12)
    if f(lo) > 0.0:
        raise ValueError(f"L_z = {Lz} m^2/s is below that of a circular orbit at the "
                         f"body's surface radius {r_min} m")
    hi = 2.0 * lo
    while f(hi) < 0.0:
        hi *= 2.0
    return optimize.brentq(f, lo, hi, xtol=1e-300, rtol=4.0 * np.finfo(float).eps, maxiter=500)


# ---------------------------------------------------------------------------
# Named bodies
# ---------------------------------------------------------------------------

class Preset(NamedTuple):
    """A named body: how it is built and where its numbers come from."""

    description: str
    source: str
    body: Multipole | Spheroid
    #: m: the default ``r_gc`` of a run with this preset (`ringplug.PatchConfig`), a
    #: distance inside the body's rings
    ring_radius: float = 1.0e8


# Saturn's gravity from Cassini's Grand Finale orbits: Iess, L., Militzer, B., Kaspi, Y.,
# et al. (2019), "Measurement and implications of Saturn's gravity field and ring mass",
# Science 364, eaat2965, doi:10.1126/science.aat2965, reference radius 60,330 km.
# Unnormalised even zonal harmonics J2..J12 (odd ones, J3..J11 < 0.4e-6, are dropped:
# they break the north-south symmetry the patch assumes).
SATURN_R = 60330.0e3  # m
SATURN_J = (16290.573e-6, -935.314e-6, 86.340e-6, -14.624e-6, 4.672e-6, -0.997e-6)
# GM (planet without rings and moons), Jacobson, R. A., et al. (2006), "The gravity field
# of the Saturnian system from satellite observations and spacecraft tracking data",
# AJ 132, 2520, Table 3: 37,931,207.7 ± 1.1 km^3/s^2.
SATURN_GM = 37931207.7e9  # m^3/s^2
# JPL Horizons physical data for Saturn (body 699, updated 2009): equatorial 1-bar
# radius 60,268 ± 4 km, polar radius 54,364 ± 10 km, volumetric mean radius 58,232 km.
SATURN_A_R = 60268.0e3  # m
SATURN_A_Z = 54364.0e3  # m
SATURN_MEAN_RADIUS = 58232.0e3  # m
# Chariklo as in the paper (Sec. 6.1.1, after Braga-Ribas et al. 2014, Nature 508, 72):
# a_r = 144.9 km, oblateness 1 - a_z/a_r = 0.213.  The paper gives no density; 1000 kg/m^3
# is an assumption (it scales Omega, kappa, nu by sqrt(rho), not kappa*, Omega*, nu*).
CHARIKLO_A_R = 144.9e3  # m
CHARIKLO_OBLATENESS = 0.213
CHARIKLO_DENSITY = 1000.0  # kg/m^3, assumed
# Chariklo's inner, denser ring C1R: radius 390.6 +- 3.3 km (Braga-Ribas et al. 2014,
# Nature 508, 72); C2R lies at 404.8 km.
CHARIKLO_C1R = 390.6e3  # m
# Saturn's presets keep ringplug's default distance, 100,000 km: the B ring.


def _presets() -> dict[str, Preset]:
    return {
        "saturn": Preset(
            "Saturn, centrally condensed: GM and zonal harmonics J2..J12 (R = 60,330 km)",
            "J2..J12: Iess et al. (2019), Science 364, eaat2965; GM: Jacobson et al. (2006), "
            "AJ 132, 2520; mean radius 58,232 km: JPL Horizons (Saturn, 699)",
            Multipole(GM=SATURN_GM, R=SATURN_R, J=SATURN_J, mean_radius=SATURN_MEAN_RADIUS,
                      name="saturn"),
        ),
        "saturn-homogeneous": Preset(
            "a homogeneous spheroid of Saturn's mass and 1-bar figure (a_r = 60,268 km, "
            "a_z = 54,364 km): what the homogeneous model gives for the real shape",
            "GM: Jacobson et al. (2006), AJ 132, 2520; radii: JPL Horizons (Saturn, 699)",
            Spheroid(mass=SATURN_GM / G, a_r=SATURN_A_R, a_z=SATURN_A_Z),
        ),
        "chariklo": Preset(
            "Chariklo as in the paper: homogeneous spheroid, a_r = 144.9 km, "
            "1 - theta = 0.213, density 1000 kg/m^3 (assumed: the paper gives none)",
            "shape: Braga-Ribas et al. (2014), Nature 508, 72, as used by the paper "
            "(Sec. 6.1.1); density: an assumption",
            Spheroid(a_r=CHARIKLO_A_R, theta=1.0 - CHARIKLO_OBLATENESS,
                     density=CHARIKLO_DENSITY),
            ring_radius=CHARIKLO_C1R,
        ),
    }


PRESETS: dict[str, Preset] = _presets()


def preset(name: str) -> Multipole | Spheroid:
    """The named body of `PRESETS` (``"saturn"``, ``"saturn-homogeneous"``, ``"chariklo"``).

    Raises
    ------
    ValueError
        For an unknown name (the message lists the known ones).
    """
    checks.instance("preset", name, str, "a str")
    try:
        return PRESETS[name.lower()].body
    except KeyError:
        raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {name!r}") from None

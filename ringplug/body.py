"""Central bodies, seen from the ring through three frequencies.

The central body acts on a local ring patch only through the circular (Ω),
epicyclic (κ) and vertical (ν) frequencies at the guiding centre.  `Frequencies`
holds them; bodies that compute them from their shape live beside it:
`Spheroid` is the homogeneous oblate/prolate spheroid of the paper (Sec. 2.2, 6.1).

SI units throughout (m, kg, s, rad/s); G = ``scipy.constants.G``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import integrate, optimize
from scipy.constants import G

if TYPE_CHECKING:
    from .multipole import Multipole

from . import checks

__all__ = [
    "Frequencies",
    "FrequencySquares",
    "LaplaceWarning",
    "ScaledFrequencies",
    "Spheroid",
    "frequency_squares_over_beta",
]


def _finite_real(name: str, value: object, unit: str = "rad/s") -> float:
    return checks.finite(name, value, unit)


def _check_reference(reference: object) -> None:
    if not isinstance(reference, Frequencies):
        raise TypeError(
            f"reference must be a ringplug.Frequencies, got {type(reference).__name__}"
        )
    if reference.nu2 <= 0.0:
        raise ValueError(
            f"reference.nu2 must be > 0 rad^2/s^2 to scale nu by it, got {reference.nu2}"
        )


class LaplaceWarning(UserWarning):
    """Frequencies that no exterior gravitational field can produce.

    Any body's field obeys Laplace's equation outside the body; in its equatorial
    plane of symmetry that reads κ² + ν² = 2Ω².  Frequencies that violate it are
    still simulated (the paper's Section 6.2 varies Ω, κ, ν independently on purpose),
    so this is a warning, never an error.  Silence it with the standard `warnings`
    filters, e.g. ``warnings.simplefilter("ignore", ringplug.LaplaceWarning)``.
    """


class ScaledFrequencies(NamedTuple):
    """Frequencies relative to a reference body (paper eq. 13), dimensionless.

    In the paper's order κ*, Ω*, ν*; the reference (subscript 0) is usually the
    sphere of the same mass and volume at the same ring radius.
    """

    kappa: float
    Omega: float
    nu: float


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
    laplace_residual : float
        (κ² + ν² − 2Ω²)/Ω², zero for any real exterior field (dimensionless).

    Notes
    -----
    Laplace's equation outside the body gives κ² + ν² = 2Ω² in the equatorial plane.
    The constructor does *not* check it: it is the path every body (e.g.
    `Spheroid.frequencies`) and the C layer use, and frequencies that break it are
    legitimate inputs (the paper's Section 6.2).  Frequencies a user chooses by
    hand are checked where they enter: `from_scaled` warns with `LaplaceWarning`,
    and `check_laplace` warns on demand.
    """

    Omega: float
    kappa: float
    nu2: float

    def __init__(self, Omega: float, kappa: float, nu: float | None = None, *,
                 nu2: float | None = None) -> None:
        Om = _finite_real("Omega", Omega)
        k = _finite_real("kappa", kappa)
        if Om <= 0.0:
            raise ValueError(f"Omega must be > 0 rad/s, got {Om}")
        if k <= 0.0:
            raise ValueError(f"kappa must be > 0 rad/s (kappa**2 > 0 for epicycles), got {k}")
        if (nu is None) == (nu2 is None):
            raise TypeError("give exactly one of nu (rad/s) or nu2 (rad^2/s^2)")
        if nu is not None:
            n = _finite_real("nu", nu)
            if n < 0.0:
                raise ValueError(
                    f"nu must be >= 0 rad/s (pass nu2 < 0 for an unstable plane), got {n}"
                )
            n2 = n * n
        else:
            n2 = _finite_real("nu2", nu2)
        object.__setattr__(self, "Omega", Om)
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
        return shear_rate(self.Omega**2, self.kappa**2, self.Omega)

    @property
    def xi(self) -> float:
        """ξ = κ² − 3Ω² (rad²/s²)."""
        return xi_of(self.Omega**2, self.kappa**2)

    @property
    def period(self) -> float:
        """Orbital period 2π/Ω (s)."""
        return 2.0 * math.pi / self.Omega

    @property
    def laplace_residual(self) -> float:
        """(κ² + ν² − 2Ω²)/Ω² (dimensionless); 0 for any real exterior field."""
        return (self.kappa**2 + self.nu2 - 2.0 * self.Omega**2) / self.Omega**2

    def check_laplace(self, rtol: float = 1e-6) -> float:
        """Warn if these frequencies violate Laplace's equation, κ² + ν² = 2Ω².

        Parameters
        ----------
        rtol : float
            Allowed ``|laplace_residual|`` (dimensionless, ≥ 0).  The default 1e-6
            accepts frequencies typed with ~7 significant digits.

        Returns
        -------
        float
            `laplace_residual`.

        Warns
        -----
        LaplaceWarning
            If ``|laplace_residual| > rtol``: no body's exterior field gives these
            frequencies.  The simulation is still valid as a model (paper Sec. 6.2).
        """
        return self._warn_unless_laplace(rtol, "", stacklevel=3)

    def _warn_unless_laplace(self, rtol: float, what: str, stacklevel: int) -> float:
        tol = _finite_real("rtol", rtol, "dimensionless")
        if tol < 0.0:
            raise ValueError(f"rtol must be >= 0 (dimensionless), got {tol}")
        res = self.laplace_residual
        if abs(res) > tol:
            warnings.warn(
                f"{what}kappa^2 + nu^2 - 2 Omega^2 = {res:.3g} Omega^2 (|residual| > rtol = "
                f"{tol:g}): no exterior gravitational field has these frequencies (Laplace's "
                "equation); fine for a parameter study such as the paper's Section 6.2",
                LaplaceWarning,
                stacklevel=stacklevel,
            )
        return res

    def scaled(self, reference: Frequencies) -> ScaledFrequencies:
        """These frequencies relative to a reference body, paper eq. (13).

        κ* = κ/κ₀, Ω* = Ω/Ω₀, ν* = ν/ν₀, dimensionless.

        Parameters
        ----------
        reference : Frequencies
            The reference (usually the sphere of equal mass and volume at the same
            radius, `Spheroid.equivalent_sphere`).  Its ν² must be > 0.

        Returns
        -------
        ScaledFrequencies
            ``(kappa, Omega, nu)``; ``nu`` is NaN if this ν² < 0.
        """
        _check_reference(reference)
        return ScaledFrequencies(
            self.kappa / reference.kappa, self.Omega / reference.Omega, self.nu / reference.nu
        )

    @classmethod
    def from_scaled(
        cls,
        kappa_star: float,
        Omega_star: float,
        nu_star: float,
        reference: Frequencies,
        *,
        rtol: float = 1e-6,
    ) -> Frequencies:
        """Frequencies given relative to a reference body (paper eq. 13, Sec. 6.2).

        κ = κ*κ₀, Ω = Ω*Ω₀, ν = ν*ν₀ (rad/s).  The paper's Section 6.2 varies one of
        κ*, Ω*, ν* at a time about a sphere's values, which breaks Laplace's equation
        on purpose; this constructor allows that and warns.

        Parameters
        ----------
        kappa_star, Omega_star : float
            κ* and Ω* (dimensionless, finite, > 0).
        nu_star : float
            ν* (dimensionless, finite, ≥ 0).
        reference : Frequencies
            The reference body's frequencies (rad/s), ν₀² > 0.
        rtol : float
            Allowed ``|laplace_residual|`` (dimensionless), as in `check_laplace`.

        Warns
        -----
        LaplaceWarning
            If κ² + ν² = 2Ω² is violated by more than ``rtol`` Ω².
        """
        _check_reference(reference)
        values = {}
        for name, v in (("kappa_star", kappa_star), ("Omega_star", Omega_star),
                        ("nu_star", nu_star)):
            x = _finite_real(name, v, "dimensionless")
            if x < 0.0 or (x == 0.0 and name != "nu_star"):
                bound = ">= 0" if name == "nu_star" else "> 0"
                raise ValueError(f"{name} must be {bound} (dimensionless), got {x}")
            values[name] = x
        freqs = cls(values["Omega_star"] * reference.Omega,
                    values["kappa_star"] * reference.kappa,
                    values["nu_star"] * reference.nu)
        what = (f"kappa*={values['kappa_star']:g}, Omega*={values['Omega_star']:g}, "
                f"nu*={values['nu_star']:g} give ")
        freqs._warn_unless_laplace(rtol, what, stacklevel=3)
        return freqs


# ---------------------------------------------------------------------------
# Homogeneous spheroids
# ---------------------------------------------------------------------------

_METHODS = ("closed", "quad")

# Below |g| = 0.1 the closed forms lose ~1/|g| to cancellation; the series of the
# same functions in g converge like |g|^n there, so 24 terms leave < 1e-24.
_SERIES_G = 0.1
_SERIES_N = 24
_N = np.arange(_SERIES_N, dtype=float)
_COEF_A = 1.0 / (2.0 * _N + 1.0)
_COEF_B = 1.0 / (2.0 * _N + 3.0)
_COEF_C = (2.0 * _N + 2.0) / (2.0 * _N + 3.0)

# Relative tolerance for over-determined input (e.g. a_r, a_z, theta all given).
_CONSISTENCY_RTOL = 1e-9


def shear_rate(Omega2: ArrayLike, kappa2: ArrayLike,
               Omega: ArrayLike | None = None) -> NDArray[np.float64] | float:
    """Shear rate Ψ = (κ² − 4Ω²)/(2Ω) (rad/s): a guiding centre at x moves along y at Ψx.

    Parameters
    ----------
    Omega2, kappa2 : float or array_like
        Ω², κ² (rad²/s²).
    Omega : float or array_like, optional
        Ω (rad/s) if known (default √Ω²), so that Ψ is computed from the same Ω.
    """
    root = np.sqrt(Omega2) if Omega is None else Omega
    return (kappa2 - 4.0 * Omega2) / (2.0 * root)


def xi_of(Omega2: ArrayLike, kappa2: ArrayLike) -> NDArray[np.float64] | float:
    """ξ = κ² − 3Ω² (rad²/s²), from Ω² and κ² (rad²/s²)."""
    return kappa2 - 3.0 * Omega2


class FrequencySquares(NamedTuple):
    """Ω², κ², ν² (rad²/s²) over an array of ring radii, as numpy arrays.

    κ² may be ≤ 0 (very oblate bodies, close in): there are then no epicycles and
    `Frequencies` refuses to be built; these arrays still report the values.
    """

    Omega2: NDArray[np.float64]
    kappa2: NDArray[np.float64]
    nu2: NDArray[np.float64]

    @property
    def Psi(self) -> NDArray[np.float64]:
        """Shear rate Ψ = (κ² − 4Ω²)/(2Ω) (rad/s), see `shear_rate`."""
        return shear_rate(self.Omega2, self.kappa2)

    @property
    def xi(self) -> NDArray[np.float64]:
        """ξ = κ² − 3Ω² (rad²/s²)."""
        return xi_of(self.Omega2, self.kappa2)


def _check_method(method: str) -> str:
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    return method


_positive = checks.positive


def _positive_array(name: str, value: ArrayLike, unit: str) -> NDArray[np.float64]:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be real numbers ({unit}), got {value!r}") from exc
    bad = ~np.isfinite(a) | (a <= 0.0)
    if np.any(bad):
        raise ValueError(f"{name} must be finite and > 0 {unit}, got {a[bad].flat[0]}")
    return a


def _series(g: NDArray[np.float64], coef: NDArray[np.float64]) -> NDArray[np.float64]:
    """Σₙ coef[n] (−g)ⁿ by Horner's rule."""
    x = -g
    out = np.full_like(g, coef[-1])
    for c in coef[-2::-1]:
        out = out * x + c
    return out


def _shape_functions(
    theta: NDArray[np.float64], lam: NDArray[np.float64]
) -> tuple[NDArray[np.float64], ...]:
    r"""The three elementary integrals of a homogeneous spheroid, in units of a_r.

    With t = u/a_r², θ = a_z/a_r, e² = 1 − θ², q² = θ² + λ, s² = 1 + λ (so q² + e² = s²)
    and the substitution w² = θ² + t:

    .. math::
        \int_\lambda^\infty \frac{dt}{(1+t)\sqrt{\theta^2+t}} = \frac{2A}{q},\quad
        \int_\lambda^\infty \frac{dt}{(1+t)^2\sqrt{\theta^2+t}} = \frac{C}{q^3},\quad
        \int_\lambda^\infty \frac{dt}{(1+t)(\theta^2+t)^{3/2}} = \frac{2B}{q^3},

    with g = e²/q² and

    .. math::
        A = \frac{\arctan\sqrt g}{\sqrt g}\ (g>0),\quad
        A = \frac{\operatorname{artanh}\sqrt{-g}}{\sqrt{-g}}\ (g<0),\quad
        B = \frac{1 - A}{g},\quad C = \frac{A - q^2/s^2}{g}.

    g > 0 is oblate, g < 0 prolate (then −1 < g < 0 outside the body).  For
    |g| < 0.1 the series A = Σ(−g)ⁿ/(2n+1), B = Σ(−g)ⁿ/(2n+3),
    C = Σ(−g)ⁿ(2n+2)/(2n+3) replace the cancelling differences; the sphere is g = 0
    (A = 1, B = 1/3, C = 2/3).  For the prolate case artanh(f/q) with f² = −e² is
    evaluated as log1p(f(q+s+f)/((q+s)s)), exact to round-off even as f/q → 1
    (very prolate bodies, close in).

    Returns
    -------
    A, B, C, q, s2 : ndarray
    """
    e2 = (1.0 - theta) * (1.0 + theta)
    q2 = theta * theta + lam
    q = np.sqrt(q2)
    s2 = 1.0 + lam
    g = e2 / q2
    A = np.empty_like(g)
    B = np.empty_like(g)
    C = np.empty_like(g)

    small = np.abs(g) < _SERIES_G
    if np.any(small):
        gs = g[small]
        A[small] = _series(gs, _COEF_A)
        B[small] = _series(gs, _COEF_B)
        C[small] = _series(gs, _COEF_C)

    obl = ~small & (g > 0.0)
    if np.any(obl):
        x = np.sqrt(e2[obl]) / q[obl]
        A[obl] = np.arctan(x) / x
    pro = ~small & (g < 0.0)
    if np.any(pro):
        f = np.sqrt(-e2[pro])
        qp = q[pro]
        sp = np.sqrt(s2[pro])
        A[pro] = np.log1p(f * (qp + sp + f) / ((qp + sp) * sp)) / (f / qp)
    big = ~small
    if np.any(big):
        gb = g[big]
        B[big] = (1.0 - A[big]) / gb
        C[big] = (A[big] - q2[big] / s2[big]) / gb
    return A, B, C, q, s2


def _quad(fun, lo: float, scales: tuple[float, ...]) -> float:
    """∫_lo^∞ fun(t) dt by QUADPACK, given the lengths over which the integrand varies.

    With s₁ ≤ … the `scales` (> 0), qags integrates [lo, lo + s₁] and then one
    decade at a time up to lo + s_max, and qagi the rest in τ = (t − lo)/s_max.  Each
    piece then holds a smooth, O(1)-varying integrand: a thin oblate body close in has
    its peak of width θ² + λ at t = lo, a very prolate one decays on 1 + λ first and
    on θ² + λ only much later, and far rings (large λ) put the decay at large t,
    which an unscaled qagi map would squeeze against its end point.
    """
    opts = {"epsabs": 0.0, "epsrel": 1e-13, "limit": 400}
    s_lo, s_hi = min(scales), max(scales)
    n = max(1, math.ceil(math.log10(s_hi / s_lo)))
    edges = [0.0, *np.geomspace(s_lo, s_hi, n + 1)] if s_hi > s_lo else [0.0, s_hi]
    total = 0.0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b > a:
            total += integrate.quad(fun, lo + a, lo + b, **opts)[0]
    tail, _ = integrate.quad(lambda tau: fun(lo + s_hi * tau), 1.0, math.inf, **opts)
    return total + s_hi * tail


def _squares_over_beta(
    theta: NDArray[np.float64], lam: NDArray[np.float64], method: str
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Ω²/β, κ²/β, ν²/β at λ = r²/a_r² − 1 > 0 in the equatorial plane (broadcast)."""
    theta, lam = np.broadcast_arrays(np.asarray(theta, float), np.asarray(lam, float))
    theta = theta.astype(float, copy=True)
    lam = lam.astype(float, copy=True)
    q = np.sqrt(theta * theta + lam)
    s2 = 1.0 + lam
    # 2Ω² + ν² = 4Ω² − κ²: the boundary term of ∂²Φ/∂r² (λ depends on r), eq. (7a).
    boundary = 2.0 * theta / (s2 * q)
    if method == "closed":
        _, B, C, q, s2 = _shape_functions(theta, lam)
        q3 = q * q * q
        O2 = theta * C / q3
        n2 = 2.0 * theta * B / q3
    else:
        O2 = np.empty_like(theta)
        n2 = np.empty_like(theta)
        for i in np.ndindex(theta.shape):
            th, la = float(theta[i]), float(lam[i])
            th2 = th * th
            scales = (1.0 + la, th2 + la)  # the factors 1 + t and θ² + t at t = λ
            O2[i] = th * _quad(lambda t, th2=th2: 1.0 / ((1.0 + t) ** 2 * math.sqrt(th2 + t)),
                               la, scales)
            n2[i] = th * _quad(lambda t, th2=th2: 1.0 / ((1.0 + t) * (th2 + t) ** 1.5),
                               la, scales)
    k2 = 4.0 * O2 - boundary
    return O2, k2, n2


def frequency_squares_over_beta(
    theta: ArrayLike, zeta: ArrayLike, *, method: str = "closed"
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    r"""Ω²/β, κ²/β, ν²/β of a homogeneous spheroid as functions of θ and ζ only.

    β = 2πGρ (s⁻²).  With λ = ζθ^{2/3} − 1 (= r²/a_r² − 1) and t = u/a_r²
    (paper Sec. 6.1.1, re-derived; see `Spheroid`):

    .. math::
        \frac{\Omega^2}{\beta} = \theta\int_\lambda^\infty\frac{dt}{(1+t)^2\sqrt{\theta^2+t}},
        \quad
        \frac{\nu^2}{\beta} = \theta\int_\lambda^\infty\frac{dt}{(1+t)(\theta^2+t)^{3/2}},
        \quad
        \frac{\kappa^2}{\beta} = \frac{4\Omega^2}{\beta}
            - \frac{2}{\zeta\sqrt{\zeta + \theta^{4/3} - \theta^{-2/3}}} .

    Parameters
    ----------
    theta : array_like
        Axis ratio θ = a_z/a_r (dimensionless), finite, > 0.
    zeta : array_like
        ζ = r²/(a_r² a_z)^{2/3} (dimensionless), > θ^{-2/3} (ring outside the body).
        Broadcast against `theta`.
    method : {"closed", "quad"}
        Closed forms in elementary functions, or QUADPACK quadrature (the check).

    Returns
    -------
    Omega2, kappa2, nu2 : ndarray
        Dimensionless; multiply by β for rad²/s².
    """
    _check_method(method)
    th = _positive_array("theta", theta, "(dimensionless)")
    ze = _positive_array("zeta", zeta, "(dimensionless)")
    th, ze = np.broadcast_arrays(th, ze)
    lam = ze * th ** (2.0 / 3.0) - 1.0
    inside = lam <= 0.0
    if np.any(inside):
        i = np.flatnonzero(inside.ravel())[0]
        raise ValueError(
            f"zeta must be > theta**(-2/3) (ring outside the body's equator), got "
            f"zeta = {ze.flat[i]} at theta = {th.flat[i]} (limit {th.flat[i] ** (-2 / 3)})"
        )
    return _squares_over_beta(th, lam, method)


class Spheroid:
    r"""Homogeneous oblate (θ < 1) or prolate (θ > 1) spheroid, the paper's central body.

    Density ρ, equatorial semi-axis a_r, polar semi-axis a_z, θ = a_z/a_r.
    Exterior potential (paper eqs. 1–5, Chandrasekhar 1969) in cylindrical (r, z):

    .. math::
        \Phi(r,z) = -\pi G\rho\, a_r^2 a_z \int_\lambda^\infty
            \Big(1 - \frac{r^2}{a_r^2+u} - \frac{z^2}{a_z^2+u}\Big)
            \frac{du}{(a_r^2+u)\sqrt{a_z^2+u}},

    λ the largest root of r²/(a_r²+λ) + z²/(a_z²+λ) = 1 (λ = 0 inside, which gives
    the interior potential).  The integrand vanishes at u = λ, so first derivatives
    do not see λ's dependence on (r, z).  At z = 0, λ = r² − a_r², and with
    β = 2πGρ, Q = √(r² − a_r² + a_z²):

    .. math::
        \Omega^2 = \frac1r\frac{\partial\Phi}{\partial r}
            = \beta a_r^2 a_z\int_\lambda^\infty\frac{du}{(a_r^2+u)^2\sqrt{a_z^2+u}},\qquad
        \nu^2 = \frac{\partial^2\Phi}{\partial z^2}
            = \beta a_r^2 a_z\int_\lambda^\infty\frac{du}{(a_r^2+u)(a_z^2+u)^{3/2}},

    (the z-derivative of λ vanishes at z = 0).  Differentiating ∂Φ/∂r = rΩ² once
    more, the lower limit λ(r) contributes −βa_r²a_z r (∂λ/∂r)/((a_r²+λ)²√(a_z²+λ));
    with a_r² + λ = r², ∂λ/∂r = 2r and √(a_z²+λ) = Q:

    .. math::
        \frac{\partial^2\Phi}{\partial r^2} = \Omega^2 - \frac{2\beta a_r^2 a_z}{r^2 Q},
        \qquad \kappa^2 = \frac{\partial^2\Phi}{\partial r^2} + 3\Omega^2
            = 4\Omega^2 - \frac{2\beta a_r^2 a_z}{r^2 Q} .

    Since [2/(a_r²+u) + 1/(a_z²+u)]/Δ = −2 d(1/Δ)/du with Δ = (a_r²+u)√(a_z²+u),
    2Ω² + ν² = 2βa_r²a_z/(r²Q) exactly: κ² + ν² = 2Ω² (Laplace's equation).
    The integrals are elementary (`_shape_functions`): with q = Q/a_r,
    g = (a_r² − a_z²)/Q², Ω² = βθ C(g)/q³, ν² = 2βθ B(g)/q³.

    The frequencies depend only on θ and ζ = r²/(a_r² a_z)^{2/3}
    (`frequency_squares_over_beta`).  For θ → 1 this is GM/r³ for all three; for
    small oblateness, J2 = (a_r² − a_z²)/(5a_r²) and Ω² ≈ GM/r³(1 + 1.5 J2 (a_r/r)²),
    κ² ≈ GM/r³(1 − 1.5 J2 (a_r/r)²), ν² ≈ GM/r³(1 + 4.5 J2 (a_r/r)²).

    The frequencies agree with the paper's printed Sec. 6.1.1 forms (its b(t, θ)
    integrals and its κ² boundary term 2/(ζ√(ζ + θ^{4/3} − θ^{−2/3}))).

    All parameters are keyword-only: give the shape and size one way, and ρ or M.

    Parameters
    ----------
    mass : float, optional
        M (kg), finite, > 0.
    density : float, optional
        ρ (kg/m³), finite, > 0.
    theta : float, optional
        θ = a_z/a_r (dimensionless), finite, > 0.  With `mass` and `density` and no
        axes, the volume M/ρ is kept and the axes follow (the paper's Saturn family).
    a_r, a_z : float, optional
        Equatorial and polar semi-axes (m), finite, > 0.  Any two of `a_r`, `a_z`,
        `theta` fix the axes; then exactly one of `mass`, `density` is needed.

    Over-determined input (e.g. all three of a_r, a_z, theta, or axes with both mass
    and density) is accepted when consistent to 1e-9 relative, else ValueError.

    Raises
    ------
    ValueError
        Non-finite or non-positive values, missing or inconsistent parameters.
    TypeError
        Non-numeric values.

    Examples
    --------
    >>> saturn = Spheroid(mass=5.68e26, density=687.0, theta=0.9)
    >>> f = saturn.frequencies(1.0e8)        # Ω, κ, ν at 100,000 km (rad/s)
    """

    def __init__(
        self,
        *,
        mass: float | None = None,
        density: float | None = None,
        theta: float | None = None,
        a_r: float | None = None,
        a_z: float | None = None,
    ) -> None:
        given = {
            name: _positive(name, v, unit)
            for name, v, unit in (
                ("mass", mass, "kg"),
                ("density", density, "kg/m^3"),
                ("theta", theta, "(dimensionless)"),
                ("a_r", a_r, "m"),
                ("a_z", a_z, "m"),
            )
            if v is not None
        }
        M, rho = given.get("mass"), given.get("density")
        th, ar, az = given.get("theta"), given.get("a_r"), given.get("a_z")

        n_shape = sum(x is not None for x in (th, ar, az))
        if ar is not None or az is not None:
            if n_shape < 2:
                raise ValueError(
                    "give two of a_r, a_z (m) and theta to fix the axes; got only "
                    + ", ".join(f"{k}={v}" for k, v in given.items() if k in ("a_r", "a_z"))
                )
            if ar is None:
                ar = az / th
            elif az is None:
                az = th * ar
            elif th is not None and not _close(th, az / ar):
                raise ValueError(
                    f"inconsistent axes: theta = {th} but a_z/a_r = {az}/{ar} = {az / ar}"
                )
            volume = 4.0 / 3.0 * math.pi * ar * ar * az
            if M is None and rho is None:
                raise ValueError("give density (kg/m^3) or mass (kg) with the axes")
            if M is None:
                M = rho * volume
            elif rho is None:
                rho = M / volume
            elif not _close(M, rho * volume):
                raise ValueError(
                    f"inconsistent mass, density and axes: mass = {M} kg but density * volume "
                    f"= {rho} kg/m^3 * {volume} m^3 = {rho * volume} kg"
                )
        else:
            if th is None or M is None or rho is None:
                missing = [k for k in ("mass", "density", "theta") if k not in given]
                raise ValueError(
                    "give mass (kg), density (kg/m^3) and theta (volume fixed), or two of "
                    f"a_r, a_z (m), theta with density or mass; missing {', '.join(missing)}"
                )
            volume = M / rho
            ar = (3.0 * volume / (4.0 * math.pi * th)) ** (1.0 / 3.0)
            az = th * ar
        if not all(math.isfinite(x) and x > 0.0 for x in (ar, az, M, rho)):
            raise ValueError(
                f"parameters give a degenerate body: a_r = {ar} m, a_z = {az} m, "
                f"mass = {M} kg, density = {rho} kg/m^3"
            )
        self._a_r = float(ar)
        self._a_z = float(az)
        # θ exactly as given when given (θ = 1 must stay exactly 1 for the sphere).
        self._theta = float(th) if th is not None else az / ar
        self._mass = float(M)
        self._density = float(rho)

    # -- construction helpers ------------------------------------------------

    @classmethod
    def sphere(cls, mass: float, radius: float) -> Spheroid:
        """Homogeneous sphere of `mass` (kg) and `radius` (m): θ = 1."""
        return cls(mass=mass, a_r=radius, theta=1.0)

    def with_theta(self, theta: float) -> Spheroid:
        """The body of the same mass and volume with axis ratio `theta` (the paper's
        Saturn family, Sec. 4): a_r = (3V/(4πθ))^{1/3}, a_z = θ a_r."""
        return Spheroid(mass=self._mass, density=self._density, theta=theta)

    def equivalent_sphere(self) -> Spheroid:
        """The sphere of the same mass and volume (radius `effective_radius`), the
        reference (subscript 0) of the paper's scaled frequencies, eq. (13)."""
        return self.with_theta(1.0)

    # -- properties ----------------------------------------------------------

    @property
    def a_r(self) -> float:
        """Equatorial semi-axis a_r (m)."""
        return self._a_r

    @property
    def a_z(self) -> float:
        """Polar semi-axis a_z (m)."""
        return self._a_z

    @property
    def theta(self) -> float:
        """Axis ratio θ = a_z/a_r (dimensionless): < 1 oblate, > 1 prolate."""
        return self._theta

    @property
    def mass(self) -> float:
        """Mass M (kg)."""
        return self._mass

    @property
    def density(self) -> float:
        """Density ρ (kg/m³)."""
        return self._density

    @property
    def volume(self) -> float:
        """Volume (4π/3) a_r² a_z (m³)."""
        return 4.0 / 3.0 * math.pi * self._a_r**2 * self._a_z

    @property
    def effective_radius(self) -> float:
        """Radius of the sphere of equal volume, (a_r² a_z)^{1/3} (m)."""
        return (self._a_r**2 * self._a_z) ** (1.0 / 3.0)

    @property
    def beta(self) -> float:
        """β = 2πGρ (s⁻²), the frequency-squared scale of paper eq. (4)."""
        return 2.0 * math.pi * G * self._density

    @property
    def J2(self) -> float:
        """Zonal harmonic J2 = (a_r² − a_z²)/(5 a_r²) relative to a_r (dimensionless)."""
        return (1.0 - self._theta) * (1.0 + self._theta) / 5.0

    def zonal_harmonics(self, n_terms: int) -> NDArray[np.float64]:
        r"""J₂, J₄, …, J_2N of the homogeneous spheroid relative to a_r (dimensionless).

        .. math::
            J_{2n} = (-1)^{n+1}\,\frac{3\,(a_r^2 - a_z^2)^n}{(2n+1)(2n+3)\,a_r^{2n}},

        from the axis potential expanded in 1/z (derivation in ``docs/bodies.md``).
        Oblate: alternating, J₂ > 0; prolate (a_z > a_r): every J_2n < 0.

        Parameters
        ----------
        n_terms : int
            N ≥ 0, the number of harmonics.
        """
        if isinstance(n_terms, bool) or not isinstance(n_terms, int) or n_terms < 0:
            raise ValueError(f"n_terms must be an integer >= 0, got {n_terms!r}")
        n = np.arange(1, n_terms + 1, dtype=float)
        e2 = (1.0 - self._theta) * (1.0 + self._theta)  # (a_r² − a_z²)/a_r²
        return -3.0 * (-e2) ** n / ((2.0 * n + 1.0) * (2.0 * n + 3.0))

    def multipole(self, n_terms: int = 40) -> Multipole:
        """This body's exterior field as a `ringplug.Multipole` with N zonal harmonics.

        The series converges for r² > |a_r² − a_z²| (outside the focal circle of an
        oblate body, the foci of a prolate one) like qᴺ, q = |a_r² − a_z²|/r²; its
        frequencies then agree with `frequencies` to ~3qᴺ⁺¹ relative.  Reference
        radius a_r, mean radius `effective_radius` (so `zeta` agrees).

        Parameters
        ----------
        n_terms : int
            N ≥ 0 (default 40: < 1e-12 where q ≤ 0.48).
        """
        from .multipole import Multipole

        return Multipole(GM=G * self._mass, R=self._a_r, J=self.zonal_harmonics(n_terms),
                         mean_radius=self.effective_radius)

    def guiding_centre_radius(self, L_z: float) -> float:
        """Radius r_g (m) of the circular equatorial orbit of angular momentum `L_z`
        (m²/s): r_g² Ω(r_g) = L_z, the centre of a slightly eccentric orbit's epicycle."""
        from .multipole import _guiding_centre

        return _guiding_centre(self, L_z, self._a_r)

    def __repr__(self) -> str:
        return (
            f"Spheroid(a_r={self._a_r:.6g} m, a_z={self._a_z:.6g} m, theta={self._theta:.6g}, "
            f"mass={self._mass:.6g} kg, density={self._density:.6g} kg/m^3)"
        )

    # -- ring quantities -----------------------------------------------------

    def _lam(self, r: ArrayLike) -> NDArray[np.float64]:
        """λ/a_r² = r²/a_r² − 1 for ring radii r, refusing rings inside the body."""
        ra = _positive_array("r", r, "m")
        inside = ra <= self._a_r
        if np.any(inside):
            raise ValueError(
                f"r must be > a_r = {checks.short(self._a_r)} m (a ring outside the body's "
                f"equator), got r = {checks.short(ra[inside].flat[0])} m"
            )
        # (r − a)(r + a) keeps λ accurate for rings just outside the surface.
        return (ra - self._a_r) * (ra + self._a_r) / self._a_r**2

    def zeta(self, r: ArrayLike) -> float | NDArray[np.float64]:
        """ζ = r²/(a_r² a_z)^{2/3} (dimensionless) for ring radius r (m), r > 0."""
        ra = _positive_array("r", r, "m")
        out = ra * ra / (self._a_r**2 * self._a_z) ** (2.0 / 3.0)
        return float(out) if out.ndim == 0 else out

    def frequency_squares(self, r: ArrayLike, *, method: str = "closed") -> FrequencySquares:
        """Ω², κ², ν² (rad²/s²) in the equatorial plane at ring radii r (m), vectorised.

        Parameters
        ----------
        r : array_like
            Distances from the body's centre (m), each finite and > a_r.
        method : {"closed", "quad"}
            Closed forms (default) or QUADPACK quadrature (independent check).

        Returns
        -------
        FrequencySquares
            Arrays of r's shape (floats for a scalar r).  κ² ≤ 0 is returned as is.
        """
        _check_method(method)
        lam = self._lam(r)
        O2, k2, n2 = _squares_over_beta(np.full_like(lam, self._theta), lam, method)
        b = self.beta
        if lam.ndim == 0:
            return FrequencySquares(float(b * O2), float(b * k2), float(b * n2))
        return FrequencySquares(b * O2, b * k2, b * n2)

    def frequencies(self, r: float, *, method: str = "closed") -> Frequencies:
        """Ω, κ, ν (rad/s) at ring radius r (m), r > a_r, in the equatorial plane.

        Raises
        ------
        ValueError
            If r ≤ a_r, or if κ² ≤ 0 there (circular orbits radially unstable, as close
            to very oblate bodies: no shearing sheet).
        """
        rr = _positive("r", r, "m")
        O2, k2, n2 = self.frequency_squares(rr, method=method)
        if k2 <= 0.0:
            raise ValueError(
                f"kappa^2 = {k2:.6g} rad^2/s^2 <= 0 at r = {rr} m around {self!r}: circular "
                "orbits there are radially unstable (no epicycles, no shearing sheet); "
                "move the ring out or make the body less oblate"
            )
        return Frequencies.from_squares(O2, k2, n2)

    def potential(
        self, r: ArrayLike, z: ArrayLike = 0.0, *, method: str = "closed"
    ) -> float | NDArray[np.float64]:
        r"""Gravitational potential Φ(r, z) (J/kg = m²/s²), exterior and interior.

        In units of a_r (R = r/a_r, Z = z/a_r), with λ the largest root of
        λ² + λ(1 + θ² − R² − Z²) + θ²(1 − R²) − Z² = 0 (λ = 0 inside the body),
        q² = θ² + λ and A, B, C of `_shape_functions`:

        .. math::
            \Phi = -\frac{\beta a_r^2}{2}\,\theta
                \Big[\frac{2A}{q} - R^2\frac{C}{q^3} - Z^2\frac{2B}{q^3}\Big].

        Parameters
        ----------
        r : array_like
            Cylindrical radius (m), finite, ≥ 0.
        z : array_like
            Height above the equatorial plane (m), finite.  Broadcast against r.
        method : {"closed", "quad"}
        """
        _check_method(method)
        ra = np.asarray(r, dtype=float)
        za = np.asarray(z, dtype=float)
        if np.any(~np.isfinite(ra) | (ra < 0.0)):
            raise ValueError(f"r must be finite and >= 0 m, got {ra[~(ra >= 0.0)].flat[0]}")
        if np.any(~np.isfinite(za)):
            raise ValueError(f"z must be finite (m), got {za[~np.isfinite(za)].flat[0]}")
        ra, za = np.broadcast_arrays(ra, za)
        R2 = (ra / self._a_r) ** 2
        Z2 = (za / self._a_r) ** 2
        th = np.full_like(R2, self._theta)
        t2 = self._theta**2
        b = 1.0 + t2 - R2 - Z2
        c0 = t2 * (1.0 - R2) - Z2
        disc = np.sqrt(b * b - 4.0 * c0)
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = np.where(b <= 0.0, 0.5 * (disc - b), -2.0 * c0 / (b + disc))
        lam = np.where(c0 >= 0.0, 0.0, lam)  # c0 ≥ 0: inside or on the body
        if method == "closed":
            A, B, C, q, _ = _shape_functions(th, lam)
            bracket = 2.0 * A / q - (R2 * C + 2.0 * Z2 * B) / q**3
        else:
            # w² = θ² + t makes the integrand decay as w⁻² instead of t⁻³ᐟ², which
            # QUADPACK's infinite-interval rule handles to round-off.
            e2 = (1.0 - self._theta) * (1.0 + self._theta)
            bracket = np.empty_like(R2)
            for i in np.ndindex(R2.shape):
                la, rr2, zz2 = float(lam[i]), float(R2[i]), float(Z2[i])
                w0 = math.sqrt(t2 + la)
                if la > 0.0:
                    # Outside, 1 − R²/(1+t) − Z²/(θ²+t) = (t − λ)(t − λ₋)/((1+t)(θ²+t)),
                    # λλ₋ = c0: written so, far from the body the integrand does not
                    # cancel to round-off near t = λ.
                    lm = float(c0[i]) / la
                    fun = lambda w, w0=w0, lm=lm: (  # noqa: E731
                        2.0 * (w - w0) * (w + w0) * (w * w - t2 - lm) / ((w * w + e2) ** 2 * w * w)
                    )
                else:
                    fun = lambda w, rr2=rr2, zz2=zz2: (  # noqa: E731
                        2.0 * (1.0 - rr2 / (w * w + e2) - zz2 / (w * w)) / (w * w + e2)
                    )
                bracket[i] = _quad(fun, w0, (w0, math.sqrt(1.0 + la)))  # w at t = λ, √(1+λ)
        phi = -0.5 * self.beta * self._a_r**2 * self._theta * bracket
        return float(phi) if phi.ndim == 0 else phi

    def roche_radius(self, particle_density: float) -> float:
        r"""Roche radius r_Roche (m) for identical particles of `particle_density`.

        Paper eq. (C.7): r⁶ + r⁴(a_z² − a_r²) − (12 ρ′ a_r² a_z)² = 0, ρ′ = ρ/ρ_p, i.e.
        r²√(r² − a_r² + a_z²) = 12 ρ′ a_r² a_z.  By the derivation in `Spheroid` this
        is 4Ω² − κ² = 2Ω² + ν² = πGρ_p/3: the tidal stretching of a synchronously
        rotating pair of touching particles equals their mutual attraction
        Gm/(2R_p)²/R_p.  For a sphere r_Roche = a (12ρ′)^{1/3}.

        Parameters
        ----------
        particle_density : float
            ρ_p (kg/m³), finite, > 0.

        Returns
        -------
        float
            The unique root with r² > max(0, a_r² − a_z²) (m).  It may lie inside the
            body (r < a_r) for dense particles; no ring is then tidally prevented
            from accreting.
        """
        rho_p = _positive("particle_density", particle_density, "kg/m^3")
        k = 12.0 * self._density / rho_p * self._theta  # 12 ρ′ a_r² a_z / a_r³
        e2 = (1.0 - self._theta) * (1.0 + self._theta)
        # x = r²/a_r²: x²(x − e²) = k², increasing for x > max(0, e²).
        lo = max(0.0, e2)
        # x = lo + k^{2/3} + |e²| already makes the left side ≥ k²; doubling it keeps
        # the bracket strict when round-off makes that bound (nearly) the root, θ ≈ 1.
        hi = 2.0 * (lo + k ** (2.0 / 3.0) + abs(e2))
        x = optimize.brentq(lambda x: x * x * (x - e2) - k * k, lo, hi,
                            xtol=1e-300, rtol=4.0 * np.finfo(float).eps, maxiter=500)
        return self._a_r * math.sqrt(x)


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= _CONSISTENCY_RTOL * max(abs(a), abs(b))

"""Magnetic laws of the plant: how the coil's inductance and the lifting force depend on the gap.

Every law reduces to three coefficient functions of the gap ``z`` (metres, positive downward
from the magnet face), which is all the equations of motion need:

``L_eff(z)``  inductance seen by the winding in ``di/dt = (u - R i - k_e v i) / L_eff``  [H]
``k_f(z)``    force coefficient: the magnetic force on the ball is ``k_f(z) i**2`` [N/A^2]
              (negative: it pulls the ball up, against +z)
``k_e(z)``    back-EMF coefficient: the motional EMF is ``k_e(z) v i`` [H/m]

For a gap-dependent inductance ``L(z)`` the Euler-Lagrange derivation of seed 000 (its
equations 17-19) gives ``L_eff = L``, ``k_f = L'/2`` and ``k_e = L'``. The textbook model of
seed 001 is a different model form: constant ``L``, force ``-K i**2 / z`` and no back-EMF.

Each law is a frozen dataclass whose fields are floats or numpy arrays of one shape (one value
per batch member); all methods are plain arithmetic, so the same code serves a Python float and
an array. ``xp`` is the math module to use: :mod:`math` for floats (fast), :mod:`numpy` for
arrays.

The simulation's inner loop uses each law's *kernel* (:meth:`MagneticLaw.kernel_constants`,
:meth:`MagneticLaw.kernel_fn`): the coefficients as functions of a gap coordinate
``zeta = alpha z + beta`` and in a unit ``lam`` of inductance, both chosen per law so that they
cost the fewest operations, with the caller's scale factors folded into the constants. For the
exponential law ``zeta = -z/a + ln(f L0 / 2a)`` and ``lam = 2a / f`` (``f`` the force scale):
with ``X = exp(zeta)`` the lift coefficient is ``X`` itself and ``L / lam = L_inf / lam + X``.
:meth:`MagneticLaw.coefficients` is the same kernel at unit scales: each law's formula exists
once.

Sources: shared/reference/plant-data.md, "Inductance laws seen in practice".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

__all__ = [
    "MagneticLaw",
    "InductanceLaw",
    "ExponentialInductance",
    "HyperbolicInductance",
    "OffsetInverseInductance",
    "TextbookMagnetics",
    "TEXTBOOK_MIN_GAP",
]

#: Gap [m] below which the textbook force ``K i^2 / z`` is evaluated at this value instead.
#: The seed-001 law is singular at contact (z -> 0); a real ball touches the face over a finite
#: area, so the force saturates. 0.1 mm keeps the state finite and leaves the force unchanged
#: everywhere above it; it is part of the textbook preset's documented contact model.
TEXTBOOK_MIN_GAP = 1.0e-4

#: Prefix of the ``__dict__`` keys under which laws and plant parameter sets cache their inner-loop
#: closures (dropped when pickled).
FN_CACHE_PREFIX = "_fn_"
_FN_MATH = FN_CACHE_PREFIX + "math"
_FN_NP = FN_CACHE_PREFIX + "numpy"


def _check_positive_finite(owner: str, name: str, value: Any) -> None:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    if not np.all(arr > 0):
        raise ValueError(f"{owner}.{name} must be > 0, got {value!r}")


def _inverse_square_constants(la: Any, a: Any, L1: Any, fs: Any, es: Any) -> tuple[Any, ...]:  # noqa: N803
    """Kernel constants of ``L = L1 + la / (a + z)`` (:class:`HyperbolicInductance`)."""
    k = (0.5 * fs * la) ** 0.5
    lam = la / k
    return lam, 1.0 / k, a / k, -L1 / lam, -es / k


def _inverse_square_kernel(K: tuple[Any, ...]) -> Callable[[Any], tuple[Any, Any, Any]]:  # noqa: N803
    neg_r, ce = K[3:]

    def coefficients(zeta: Any) -> tuple[Any, Any, Any]:
        q = 1.0 / zeta
        q2 = q * q
        return neg_r - q, q2, ce * q2

    return coefficients


@dataclass(frozen=True)
class MagneticLaw:
    """Base class: a law gives ``(L_eff, k_f, k_e)`` and their gap derivatives."""

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_positive_finite(type(self).__name__, f.name, getattr(self, f.name))

    def coefficients(self, z: Any, xp: Any = np) -> tuple[Any, Any, Any]:
        """Return ``(L_eff(z), k_f(z), k_e(z))``."""
        return self.coefficient_fn(xp)(z)

    def coefficient_fn(self, xp: Any = np) -> Callable[[Any], tuple[Any, Any, Any]]:
        """``z -> (L_eff(z), k_f(z), k_e(z))`` with the law's constants bound.

        The kernel (:meth:`kernel_fn`) at unit scales, its ``L_eff / lam`` and ``k_e / lam``
        times ``lam``. Built once per law object and ``xp`` (:mod:`math` or :mod:`numpy`) and
        cached on it: the law is frozen, so its constants cannot change (code that writes into
        a law's field arrays in place builds a new law object, as
        :func:`~maglev_gym.randomization.fast_params` does, or drops the cache, as
        :func:`~maglev_gym.physics.dynamics.update_members` does).
        """
        key = _FN_MATH if xp is math else (_FN_NP if xp is np else None)
        if key is None:
            return self._coefficient_fn(xp)
        fn = self.__dict__.get(key)
        if fn is None:
            fn = self.__dict__[key] = self._coefficient_fn(xp)
        return fn

    def _coefficient_fn(self, xp: Any) -> Callable[[Any], tuple[Any, Any, Any]]:
        K = self.kernel_constants()  # noqa: N806
        lam, alpha, beta = K[:3]
        neg_lam = -lam
        kernel = self.kernel_fn(xp, K)

        def coefficients(z: Any) -> tuple[Any, Any, Any]:
            zeta = z if alpha is None else z * alpha
            neg_L_n, lift, k_e_n = kernel(zeta if beta is None else zeta + beta)  # noqa: N806
            return neg_lam * neg_L_n, -lift, lam * k_e_n

        return coefficients

    def kernel_constants(self, force_scale: Any = 1.0, emf_scale: Any = 1.0) -> tuple[Any, ...]:
        """The constants :meth:`kernel_fn` binds, ``(lam, alpha, beta, ...)`` first.

        ``lam`` is the inductance unit [H] and ``zeta = alpha z + beta`` the gap coordinate the
        kernel takes (``alpha``/``beta`` ``None``: ``1``/``0``). ``force_scale`` (> 0) multiplies
        ``k_f`` and ``emf_scale`` multiplies ``k_e``: the equations' kernel passes ``s / m`` and
        ``s`` (``s`` its time scale), so that those factors cost nothing per evaluation. Floats,
        or per-member arrays where the fields or the scales are arrays; the same function
        serves a block of members (:func:`~maglev_gym.physics.dynamics.derived_values`).
        """
        raise NotImplementedError

    def kernel_fn(self, xp: Any, K: tuple[Any, ...]) -> Callable[[Any], tuple[Any, Any, Any]]:  # noqa: N803
        """``zeta -> (-L_eff / lam, -force_scale k_f, emf_scale k_e / lam)`` with ``K`` from
        :meth:`kernel_constants` bound (the inner loop of every simulation). The middle entry,
        the lift coefficient, is ``>= 0`` for an attracting law; the inductance comes negated,
        so that the kernel's ``di/dt = (i (R + k_e v) - u) / (-L)`` divides in place (the same
        value as ``(u - i (R + k_e v)) / L``, exactly).

        Arrays in ``K`` are bound, not copied: writing into them changes the closure. The
        last two entries are new, distinct arrays (or floats) that the caller may write into:
        the equations' kernel does so.
        """
        raise NotImplementedError

    def __getstate__(self) -> dict[str, Any]:
        # the cached closures are derived (and not picklable): rebuilt on first use
        return {k: v for k, v in self.__dict__.items() if not k.startswith(FN_CACHE_PREFIX)}

    def coefficient_derivatives(self, z: Any, xp: Any = np) -> tuple[Any, Any, Any]:
        """Return ``(dL_eff/dz, dk_f/dz, dk_e/dz)`` (for the Jacobian)."""
        raise NotImplementedError

    def gap_for_force_coefficient(self, k_f: Any) -> Any:
        """Invert ``k_f(z) = k_f`` for the gap (analytic; used by :func:`equilibrium`).

        ``k_f`` must be negative (an attracting force). The result may lie outside the
        preset's gap range; the caller checks.
        """
        raise NotImplementedError

    def replace(self, **changes: Any) -> MagneticLaw:
        """A copy with some fields changed (e.g. arrays of per-member values)."""
        import dataclasses

        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class InductanceLaw(MagneticLaw):
    """A gap-dependent inductance ``L(z)`` used by the Euler-Lagrange model (seed 000).

    Subclasses give ``L``, ``dL`` (= L') and ``d2L`` (= L'') analytically.
    """

    def L(self, z: Any, xp: Any = np) -> Any:  # noqa: N802 - physics name
        raise NotImplementedError

    def dL(self, z: Any, xp: Any = np) -> Any:  # noqa: N802
        raise NotImplementedError

    def d2L(self, z: Any, xp: Any = np) -> Any:  # noqa: N802
        raise NotImplementedError

    # Seed 000 eqs. 18-19: force (1/2) L' i^2, back-EMF L' v i, winding inductance L (lam = 1,
    # zeta = z).
    def kernel_constants(self, force_scale: Any = 1.0, emf_scale: Any = 1.0) -> tuple[Any, ...]:
        return 1.0, None, None, -0.5 * force_scale, emf_scale

    def kernel_fn(self, xp: Any, K: tuple[Any, ...]) -> Callable[[Any], tuple[Any, Any, Any]]:  # noqa: N803
        neg_half, es = K[3:]

        def coefficients(z: Any) -> tuple[Any, Any, Any]:
            d = self.dL(z, xp)
            return -self.L(z, xp), neg_half * d, es * d

        return coefficients

    def coefficient_derivatives(self, z: Any, xp: Any = np) -> tuple[Any, Any, Any]:
        d2 = self.d2L(z, xp)
        return self.dL(z, xp), 0.5 * d2, d2


@dataclass(frozen=True)
class ExponentialInductance(InductanceLaw):
    """``L(z) = L_inf + L0 exp(-z / a)`` (INTECO MLS force fit; plant-data.md entry 1).

    The force ``-(L0 / 2a) i^2 exp(-z/a)`` is INTECO's ``i^2 FemP1/FemP2 exp(-z/FemP2)`` with
    ``L0 = 2 FemP1`` and ``a = FemP2``.
    """

    L_inf: Any
    L0: Any
    a: Any

    def L(self, z: Any, xp: Any = np) -> Any:  # noqa: N802
        return self.L_inf + self.L0 * xp.exp(-z / self.a)

    def dL(self, z: Any, xp: Any = np) -> Any:  # noqa: N802
        return -self.L0 / self.a * xp.exp(-z / self.a)

    def d2L(self, z: Any, xp: Any = np) -> Any:  # noqa: N802
        return self.L0 / (self.a * self.a) * xp.exp(-z / self.a)

    # One exp for all three coefficients. The lift coefficient -f k_f = f (L0 / 2a) exp(-z/a) is
    # X = exp(zeta) with zeta = -z/a + ln(f L0 / 2a); in the unit lam = 2a / f, L / lam =
    # L_inf / lam + X and k_e / lam = L' / lam = -X / a (kernel_fn returns -L / lam).
    def kernel_constants(self, force_scale: Any = 1.0, emf_scale: Any = 1.0) -> tuple[Any, ...]:
        a = self.a
        lam = 2.0 * a / force_scale
        x0 = self.L0 / lam
        return lam, -1.0 / a, (np.log(x0) if isinstance(x0, np.ndarray) else math.log(x0)), -self.L_inf / lam, -emf_scale / a

    def kernel_fn(self, xp: Any, K: tuple[Any, ...]) -> Callable[[Any], tuple[Any, Any, Any]]:  # noqa: N803
        neg_r, ce = K[3:]
        exp = xp.exp

        def coefficients(zeta: Any) -> tuple[Any, Any, Any]:
            x = exp(zeta)
            return neg_r - x, x, ce * x

        return coefficients

    def gap_for_force_coefficient(self, k_f: Any) -> Any:
        # k_f = -(L0 / 2a) exp(-z/a)  =>  z = -a ln(-2 a k_f / L0)
        return -self.a * np.log(-2.0 * self.a * np.asarray(k_f) / self.L0)


@dataclass(frozen=True)
class HyperbolicInductance(InductanceLaw):
    """``L(z) = L1 + L0 a / (a + z)`` (Khalil, Nonlinear Systems, ex. 12.8; plant-data.md 2, 5)."""

    L1: Any
    L0: Any
    a: Any

    def L(self, z: Any, xp: Any = np) -> Any:  # noqa: N802
        return self.L1 + self.L0 * self.a / (self.a + z)

    def dL(self, z: Any, xp: Any = np) -> Any:  # noqa: N802
        s = self.a + z
        return -self.L0 * self.a / (s * s)

    def d2L(self, z: Any, xp: Any = np) -> Any:  # noqa: N802
        s = self.a + z
        return 2.0 * self.L0 * self.a / (s * s * s)

    # With la = L0 a and k = sqrt(f la / 2): the lift coefficient f la / 2 (a + z)^2 is Q^2 for
    # Q = 1 / zeta, zeta = (a + z) / k; in the unit lam = la / k, L / lam = L1 / lam + Q and
    # k_e / lam = -la / (a + z)^2 / lam = -Q^2 / k.
    def kernel_constants(self, force_scale: Any = 1.0, emf_scale: Any = 1.0) -> tuple[Any, ...]:
        return _inverse_square_constants(self.L0 * self.a, self.a, self.L1, force_scale, emf_scale)

    def kernel_fn(self, xp: Any, K: tuple[Any, ...]) -> Callable[[Any], tuple[Any, Any, Any]]:  # noqa: N803
        return _inverse_square_kernel(K)

    def gap_for_force_coefficient(self, k_f: Any) -> Any:
        # k_f = -(L0 a / 2) / (a + z)^2  =>  z = sqrt(L0 a / (-2 k_f)) - a
        return np.sqrt(self.L0 * self.a / (-2.0 * np.asarray(k_f))) - self.a


@dataclass(frozen=True)
class OffsetInverseInductance(InductanceLaw):
    """``L(z) = L_inf + xi / (x_inf + z)`` (Hafner & Riedmiller 2011; plant-data.md entry 3)."""

    L_inf: Any
    xi: Any
    x_inf: Any

    def L(self, z: Any, xp: Any = np) -> Any:  # noqa: N802
        return self.L_inf + self.xi / (self.x_inf + z)

    def dL(self, z: Any, xp: Any = np) -> Any:  # noqa: N802
        s = self.x_inf + z
        return -self.xi / (s * s)

    def d2L(self, z: Any, xp: Any = np) -> Any:  # noqa: N802
        s = self.x_inf + z
        return 2.0 * self.xi / (s * s * s)

    # The hyperbolic law's kernel with la = xi, a = x_inf, L1 = L_inf.
    def kernel_constants(self, force_scale: Any = 1.0, emf_scale: Any = 1.0) -> tuple[Any, ...]:
        return _inverse_square_constants(self.xi, self.x_inf, self.L_inf, force_scale, emf_scale)

    def kernel_fn(self, xp: Any, K: tuple[Any, ...]) -> Callable[[Any], tuple[Any, Any, Any]]:  # noqa: N803
        return _inverse_square_kernel(K)

    def gap_for_force_coefficient(self, k_f: Any) -> Any:
        # k_f = -(xi / 2) / (x_inf + z)^2  =>  z = sqrt(xi / (-2 k_f)) - x_inf
        return np.sqrt(self.xi / (-2.0 * np.asarray(k_f))) - self.x_inf


@dataclass(frozen=True)
class TextbookMagnetics(MagneticLaw):
    """Seed 001's model form: constant inductance ``L``, force ``-K i^2 / z``, no back-EMF.

    Seed 001: ``L di/dt = u - R i`` and ``m d2y/dt2 = m g - K i^2 / y``. Its units line for
    ``K`` is loose; ``K i^2 / z`` is a force, so ``K`` is in N m / A^2. The force is evaluated
    at ``max(z, TEXTBOOK_MIN_GAP)`` so that it stays finite at contact (see that constant).
    """

    L: Any  # noqa: N815
    K: Any

    # lam = L: L / lam = 1, no back-EMF; zeta = z.
    def kernel_constants(self, force_scale: Any = 1.0, emf_scale: Any = 1.0) -> tuple[Any, ...]:
        return self.L, None, None, self.K * force_scale

    def kernel_fn(self, xp: Any, K: tuple[Any, ...]) -> Callable[[Any], tuple[Any, Any, Any]]:  # noqa: N803
        cf, maximum = K[3], (np.maximum if xp is np else max)

        def coefficients(z: Any) -> tuple[Any, Any, Any]:
            zz = maximum(z, TEXTBOOK_MIN_GAP)
            return -1.0, cf / zz, 0.0 * zz

        return coefficients

    def coefficient_derivatives(self, z: Any, xp: Any = np) -> tuple[Any, Any, Any]:
        zz = xp.maximum(z, TEXTBOOK_MIN_GAP) if xp is np else max(z, TEXTBOOK_MIN_GAP)
        zero = 0.0 * zz
        # d/dz (-K / z) = K / z^2 above the regularisation gap, 0 below it.
        above = np.asarray(z) > TEXTBOOK_MIN_GAP
        dkf = np.where(above, self.K / (zz * zz), 0.0)
        return zero, dkf if np.ndim(dkf) else float(dkf), zero

    def gap_for_force_coefficient(self, k_f: Any) -> Any:
        # k_f = -K / z  =>  z = -K / k_f  (seed 001: y0 = K u0^2 / (m g R^2))
        return -self.K / np.asarray(k_f)

"""Magnetic laws of the plant: how the coil's inductance depends on the gap.

A law is a frozen dataclass of its published parameters (floats, or arrays of one value per
batch member). The simulation never calls these classes in its loop: each law maps its
fields onto the plant record's ``L_inf, L0, a, K`` (:data:`RECORD_FIELDS`, with its
:data:`LAW_CODES` entry), and the compiled model (:mod:`.model`) evaluates the law from the
record. The methods here are the same equations written in numpy, for people and for the
tests, which prove them equal to the compiled model; :meth:`MagneticLaw.gap_for_force_coefficient`
(the analytic inverse that :func:`~.analysis.equilibrium` needs) exists only here.

For a gap-dependent inductance ``L(z)`` (gap ``z`` in metres, positive down from the magnet
face) the co-energy is ``W'(z, i) = L(z) i^2 / 2`` and seed 000's Euler-Lagrange derivation
(its eqs. 17-19) gives the flux linkage ``lambda = dW'/di = L i``, the force
``dW'/dz = L'(z) i^2 / 2`` (negative: it pulls the ball up, against +z) and the motional EMF
``L'(z) v i``. :meth:`MagneticLaw.coefficients` returns them as ``(L_eff, k_f, k_e) = (L, L'/2,
L')``. The textbook model of seed 001 is another model form: constant ``L``, force
``-K i^2 / z`` and no back-EMF (so no co-energy: see the README's note on its energy balance).

Sources: shared/reference/plant-data.md, "Inductance laws seen in practice".
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from ..checks import check_real_array

__all__ = [
    "MagneticLaw",
    "InductanceLaw",
    "ExponentialInductance",
    "HyperbolicInductance",
    "OffsetInverseInductance",
    "TextbookMagnetics",
    "TEXTBOOK_MIN_GAP",
    "LAW_CODES",
]

#: Gap [m] below which the textbook force ``K i^2 / z`` is evaluated at this value instead.
#: The seed-001 law is singular at contact (z -> 0); a real ball touches the face over a finite
#: area, so the force saturates. 0.1 mm keeps the state finite and leaves the force unchanged
#: everywhere above it; it is part of the textbook preset's documented contact model.
TEXTBOOK_MIN_GAP = 1.0e-4

#: The compiled model's code of each law (the plant record's ``law`` field).
LAW_CODES = {"exponential": 0, "hyperbolic": 1, "offset_inverse": 2, "textbook": 3}


def _check_positive_finite(owner: str, name: str, value: Any) -> None:
    if not np.all(check_real_array(f"{owner}.{name}", value) > 0):
        raise ValueError(f"{owner}.{name} must be > 0, got {value!r}")


@dataclass(frozen=True)
class MagneticLaw:
    """Base class: a law gives ``(L_eff, k_f, k_e)`` and their gap derivatives."""

    #: the law's code in the compiled model (:data:`LAW_CODES`)
    code: ClassVar[int]
    #: ``{field of this law: field of the plant record}``
    RECORD_FIELDS: ClassVar[dict[str, str]]

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_positive_finite(type(self).__name__, f.name, getattr(self, f.name))

    def coefficients(self, z: Any) -> tuple[Any, Any, Any]:
        """``(L_eff(z), k_f(z), k_e(z))``: winding inductance [H], force per A^2 [N/A^2],
        motional-EMF coefficient [H/m]."""
        raise NotImplementedError

    def gap_for_force_coefficient(self, k_f: Any) -> Any:
        """Invert ``k_f(z) = k_f`` for the gap (analytic; used by :func:`~.analysis.equilibrium`).

        ``k_f`` must be negative (an attracting force). The result may lie outside the
        preset's gap range; the caller checks.
        """
        raise NotImplementedError

    def replace(self, **changes: Any) -> MagneticLaw:
        """A copy with some fields changed (e.g. arrays of per-member values)."""
        return dataclasses.replace(self, **changes)

    def record_values(self) -> dict[str, Any]:
        """This law as the plant record's fields: ``law`` (its code) and its :attr:`RECORD_FIELDS`."""
        out: dict[str, Any] = {"law": self.code}
        for own, rec in self.RECORD_FIELDS.items():
            out[rec] = getattr(self, own)
        return out


@dataclass(frozen=True)
class InductanceLaw(MagneticLaw):
    """A gap-dependent inductance ``L(z)`` (seed 000's Euler-Lagrange model).

    Subclasses give ``L``, ``dL`` (= L') and ``d2L`` (= L'') analytically.
    """

    def L(self, z: Any) -> Any:  # noqa: N802 - physics name
        """The inductance ``L(z)`` [H] at gaps ``z`` [m] (a float or an array, broadcast with
        the law's fields)."""
        raise NotImplementedError

    def dL(self, z: Any) -> Any:  # noqa: N802
        """``dL/dz`` [H/m] at gaps ``z`` [m] (negative: the inductance falls with the gap)."""
        raise NotImplementedError

    def d2L(self, z: Any) -> Any:  # noqa: N802
        """``d^2L/dz^2`` [H/m^2] at gaps ``z`` [m]."""
        raise NotImplementedError

    def coefficients(self, z: Any) -> tuple[Any, Any, Any]:
        # seed 000 eqs. 18-19: force (1/2) L' i^2, back-EMF L' v i, winding inductance L
        d = self.dL(z)
        return self.L(z), 0.5 * d, d


@dataclass(frozen=True)
class ExponentialInductance(InductanceLaw):
    """``L(z) = L_inf + L0 exp(-z / a)`` (INTECO MLS force fit; plant-data.md entry 1):
    ``L_inf``, ``L0`` [H], ``a`` [m].

    The force ``-(L0 / 2a) i^2 exp(-z/a)`` is INTECO's ``i^2 FemP1/FemP2 exp(-z/FemP2)`` with
    ``L0 = 2 FemP1`` and ``a = FemP2``.
    """

    L_inf: Any
    L0: Any
    a: Any

    code: ClassVar[int] = LAW_CODES["exponential"]
    RECORD_FIELDS: ClassVar[dict[str, str]] = {"L_inf": "L_inf", "L0": "L0", "a": "a"}

    def L(self, z: Any) -> Any:  # noqa: N802
        return self.L_inf + self.L0 * np.exp(-z / self.a)

    def dL(self, z: Any) -> Any:  # noqa: N802
        return -self.L0 / self.a * np.exp(-z / self.a)

    def d2L(self, z: Any) -> Any:  # noqa: N802
        return self.L0 / (self.a * self.a) * np.exp(-z / self.a)

    def gap_for_force_coefficient(self, k_f: Any) -> Any:
        # k_f = -(L0 / 2a) exp(-z/a)  =>  z = -a ln(-2 a k_f / L0)
        return -self.a * np.log(-2.0 * self.a * np.asarray(k_f) / self.L0)


@dataclass(frozen=True)
class HyperbolicInductance(InductanceLaw):
    """``L(z) = L1 + L0 a / (a + z)`` (Khalil, Nonlinear Systems, ex. 12.8; plant-data.md 2, 5):
    ``L1``, ``L0`` [H], ``a`` [m]."""

    L1: Any
    L0: Any
    a: Any

    code: ClassVar[int] = LAW_CODES["hyperbolic"]
    RECORD_FIELDS: ClassVar[dict[str, str]] = {"L1": "L_inf", "L0": "L0", "a": "a"}

    def L(self, z: Any) -> Any:  # noqa: N802
        return self.L1 + self.L0 * self.a / (self.a + z)

    def dL(self, z: Any) -> Any:  # noqa: N802
        s = self.a + z
        return -self.L0 * self.a / (s * s)

    def d2L(self, z: Any) -> Any:  # noqa: N802
        s = self.a + z
        return 2.0 * self.L0 * self.a / (s * s * s)

    def gap_for_force_coefficient(self, k_f: Any) -> Any:
        # k_f = -(L0 a / 2) / (a + z)^2  =>  z = sqrt(L0 a / (-2 k_f)) - a
        return np.sqrt(self.L0 * self.a / (-2.0 * np.asarray(k_f))) - self.a


@dataclass(frozen=True)
class OffsetInverseInductance(InductanceLaw):
    """``L(z) = L_inf + xi / (x_inf + z)`` (Hafner & Riedmiller 2011; plant-data.md entry 3):
    ``L_inf`` [H], ``xi`` [H m], ``x_inf`` [m]."""

    L_inf: Any
    xi: Any
    x_inf: Any

    code: ClassVar[int] = LAW_CODES["offset_inverse"]
    RECORD_FIELDS: ClassVar[dict[str, str]] = {"L_inf": "L_inf", "xi": "L0", "x_inf": "a"}

    def L(self, z: Any) -> Any:  # noqa: N802
        return self.L_inf + self.xi / (self.x_inf + z)

    def dL(self, z: Any) -> Any:  # noqa: N802
        s = self.x_inf + z
        return -self.xi / (s * s)

    def d2L(self, z: Any) -> Any:  # noqa: N802
        s = self.x_inf + z
        return 2.0 * self.xi / (s * s * s)

    def gap_for_force_coefficient(self, k_f: Any) -> Any:
        # k_f = -(xi / 2) / (x_inf + z)^2  =>  z = sqrt(xi / (-2 k_f)) - x_inf
        return np.sqrt(self.xi / (-2.0 * np.asarray(k_f))) - self.x_inf


@dataclass(frozen=True)
class TextbookMagnetics(MagneticLaw):
    """Seed 001's model form: constant inductance ``L`` [H], force ``-K i^2 / z``, no back-EMF.

    Seed 001: ``L di/dt = u - R i`` and ``m d2y/dt2 = m g - K i^2 / y``, ``K`` in
    kg m^2 / (A^2 s^2) = N m / A^2 (``K i^2 / z`` is a force; plant-data.md's kg m^3 would
    not be). The force is evaluated
    at ``max(z, TEXTBOOK_MIN_GAP)`` so that it stays finite at contact (see that constant).
    """

    L: Any  # noqa: N815
    K: Any

    code: ClassVar[int] = LAW_CODES["textbook"]
    RECORD_FIELDS: ClassVar[dict[str, str]] = {"L": "L_inf", "K": "K"}

    def coefficients(self, z: Any) -> tuple[Any, Any, Any]:
        zz = np.maximum(z, TEXTBOOK_MIN_GAP)
        return self.L + 0.0 * zz, -self.K / zz, 0.0 * zz

    def gap_for_force_coefficient(self, k_f: Any) -> Any:
        # k_f = -K / z  =>  z = -K / k_f  (seed 001: y0 = K u0^2 / (m g R^2))
        return -self.K / np.asarray(k_f)

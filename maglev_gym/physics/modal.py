"""Modal (Jordan) analysis of a linear model, as seed 001 does it, on plain numpy.

Seed 001 ("Jordan Decomposition", "Matrix Exponentiation", "Closed Form Solution") solves
``dx/dt = A x + B u`` about its equilibrium through the eigen-decomposition of ``A``:

* eigenvalues ``lambda_k`` and eigenvectors ``q_k`` (``(A - lambda_k I) q_k = 0``), normalised to
  unit Euclidean length; the seed's printed vectors also have their first non-zero entry
  positive (in the seed's state order ``(i, y, v)``), which fixes each one's sign;
* ``Q = [q_1 ... q_n]``, ``J = Q^-1 A Q = diag(lambda_k)``;
* ``e^{At} = Q e^{Jt} Q^-1``;
* the response to a constant input ``u`` from ``x(0)``
  (``x(t) = e^{At} x(0) + int_0^t e^{A(t - tau)} B u dtau``) as a sum of exponentials::

      x(t) = c + r t + sum_k a_k e^{lambda_k t},
      a_k = q_k (w_k + beta_k / lambda_k),  c = -sum_k q_k beta_k / lambda_k   (lambda_k != 0)
      a_k = q_k w_k,                         r =  sum_k q_k beta_k             (lambda_k == 0)

  with ``w = Q^-1 x(0)`` and ``beta = Q^-1 B u``: ``int_0^t e^{lambda (t - tau)} dtau`` is
  ``(e^{lambda t} - 1) / lambda``, or ``t`` for ``lambda = 0``.

Everything takes plain arrays of any size (``A`` is ``n x n``, ``B`` ``n x m``), in the manner
of python-control, so it serves every preset, any operating point and larger state vectors:

>>> from maglev_gym import physics
>>> from maglev_gym.physics import modal
>>> p = physics.preset("textbook")
>>> A, B, C, D = physics.linearize(p, physics.equilibrium(p, voltage=7.0))
>>> md = modal.modal(A)                    # md.eigenvalues, md.Q, md.Q_inv, md.J
>>> md.eigenvalues.round(2)                # [1/s]: the coil's -R/L, and +-sqrt(g / z)
array([-100.  ,  -31.34,   31.34])
>>> md.expm(0.01).round(4)                 # e^{A 0.01 s} = Q e^{J 0.01} Q^-1
array([[ 1.0495e+00,  1.0200e-02, -1.0000e-04],
       [ 9.9815e+00,  1.0495e+00, -1.8100e-02],
       [ 0.0000e+00,  0.0000e+00,  3.6790e-01]])
>>> cf = modal.step_closed_form(A, B, u=[1.0], x0=[0.01, 0.0, 0.0])   # the seed's closed form
>>> cf.coefficients[0].round(6)            # gap: the factors of e^{lambda_k t}
array([0.000311, 0.002922, 0.003913])
>>> cf(0.0)                                # x(0) = x0
array([0.01, 0.  , 0.  ])

Only a diagonalisable ``A`` has this form (the maglev plants' eigenvalues are distinct); a
defective or nearly defective one (eigenvector matrix condition number above ``max_cond``) is
refused with a ``ValueError``, since ``Q^-1`` would be meaningless there: use
``scipy.linalg.expm`` then. Complex eigenvalues give complex ``Q`` and coefficients whose sums
are real (conjugate pairs); :meth:`Modal.expm` and :meth:`ClosedForm.__call__` return real
arrays for a real ``A``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..checks import check_number, check_real_array

__all__ = ["MAX_GROWTH", "Modal", "ClosedForm", "modal", "normalise_eigenvectors", "step_closed_form"]

#: Largest ``Re(lambda) t`` of a linear response: ``e^{709}`` is the largest float.
MAX_GROWTH = 700.0

#: An eigenvector entry below this fraction of the vector's largest is taken as zero when its
#: sign is fixed (so a rounding-level entry never decides the sign).
NEGLIGIBLE = 1e-9


class Modal(NamedTuple):
    """The eigen-decomposition ``A = Q J Q^-1`` (seed 001's "Jordan form")."""

    eigenvalues: np.ndarray  #: ``lambda_k``, shape (n,), ordered by real part, then imaginary part
    Q: np.ndarray  #: eigenvectors as columns, shape (n, n), unit length, first non-zero entry > 0
    Q_inv: np.ndarray  #: ``Q^-1``
    J: np.ndarray  #: ``diag(lambda_k)``

    def expm(self, t: Any) -> np.ndarray:
        """``e^{At} = Q e^{Jt} Q^-1`` at time ``t`` [s]: shape (n, n), or (T, n, n) for ``t`` (T,);
        ``ValueError`` where the fastest growing mode overflows (``Re(lambda) t >`` :data:`MAX_GROWTH`)."""
        t = check_real_array("t", t)
        _check_growth(t, self.eigenvalues)
        e = np.exp(np.multiply.outer(t, self.eigenvalues))  # (..., n)
        out = np.einsum("ik,...k,kj->...ij", self.Q, e, self.Q_inv)
        return _real_part(out)


class ClosedForm(NamedTuple):
    """``x(t) = constant + ramp t + sum_k coefficients[:, k] e^{eigenvalues[k] t}``.

    The response of ``dx/dt = A x + B u`` to a constant ``u`` from ``x(0)``, in the model's own
    (deviation) coordinates. ``coefficients[j, k]`` is the factor of ``e^{lambda_k t}`` in state
    ``j``; ``ramp`` is non-zero only where ``A`` has a zero eigenvalue.
    """

    eigenvalues: np.ndarray  #: (n,)
    constant: np.ndarray  #: (n,): the final value ``-A^-1 B u`` for a non-singular ``A``
    ramp: np.ndarray  #: (n,)
    coefficients: np.ndarray  #: (n, n)

    def __call__(self, t: Any) -> np.ndarray:
        """The state at ``t`` [s]: shape (n,) for a scalar ``t``, (n, T) for ``t`` of shape (T,);
        ``ValueError`` where a mode overflows (:meth:`Modal.expm`)."""
        t = check_real_array("t", t)
        _check_growth(t, self.eigenvalues)
        e = np.exp(np.multiply.outer(self.eigenvalues, t))  # (n,) + t.shape
        x = np.tensordot(self.coefficients, e, axes=(1, 0))
        x = x + np.multiply.outer(self.constant, np.ones_like(t)) + np.multiply.outer(self.ramp, t)
        return _real_part(x)


def _check_growth(t: np.ndarray, eigenvalues: np.ndarray) -> None:
    """Refuse times where ``e^(lambda t)`` overflows (past ``e^709``; the modal sums would hold
    ``inf - inf = NaN``): a growing mode at large ``t``, a decaying one at large negative ``t``."""
    growth = np.multiply.outer(np.ravel(t), np.real(eigenvalues)).max(axis=1)  # per time, the fastest-growing mode's
    if np.any(growth > MAX_GROWTH):
        worst = int(np.argmax(growth))
        raise ValueError(f"e^(A t) overflows at t = {np.ravel(t)[worst]:g} s: Re(lambda) t reaches {growth[worst]:.3g} > {MAX_GROWTH:g} "
                         f"(eigenvalues {eigenvalues})")


def _real_part(x: np.ndarray) -> np.ndarray:
    """``x`` as a real array where its imaginary part is rounding (conjugate terms cancelled)."""
    if not np.iscomplexobj(x):
        return x
    size = np.max(np.abs(x)) if x.size else 0.0
    return np.real(x) if np.all(np.abs(np.imag(x)) <= 1e-9 * size) else x


def _check_matrix(name: str, a: Any, shape: tuple[int | None, int | None]) -> np.ndarray:
    arr = np.asarray(a)
    if arr.dtype.kind not in "fiuc":  # a string, a bool or an object: the type is wrong, as checks.check_real_array says
        raise TypeError(f"{name} must be a 2-D array of numbers, got {a!r}")
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array of numbers, got shape {arr.shape}")
    arr = arr.astype(complex if arr.dtype.kind == "c" else float)
    for want, got, what in zip(shape, arr.shape, ("rows", "columns"), strict=True):
        if want is not None and got != want:
            raise ValueError(f"{name} must have {want} {what}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf), got {a!r}")
    return arr


def normalise_eigenvectors(V: Any) -> np.ndarray:  # noqa: N803
    """Each column scaled to unit Euclidean length with its first non-negligible entry real > 0.

    Seed 001's normalisation ("Normalizing eigenvectors"): its ``lambda_1 = -100`` eigenvector
    ``(-3217.267, 1, -100)`` in its order ``(i, y, v)`` (the seed prints the first entry's sign
    wrong, ``3217.267``) becomes its ``Q`` column ``(.999517, -3.1067e-4, .031067)``. An entry
    is negligible below :data:`NEGLIGIBLE` times the column's largest.
    """
    V = _check_matrix("eigenvector matrix", V, (None, None))  # noqa: N806
    out = V / np.linalg.norm(V, axis=0, keepdims=True)
    for j in range(out.shape[1]):
        col = out[:, j]
        k = np.flatnonzero(np.abs(col) > NEGLIGIBLE * np.max(np.abs(col)))[0]
        out[:, j] = col / (col[k] / abs(col[k]))
    if np.iscomplexobj(out) and np.all(np.imag(out) == 0):
        out = np.real(out)
    return out


def modal(A: Any, *, max_cond: float = 1e12) -> Modal:  # noqa: N803
    """The eigen-decomposition of ``A`` as seed 001 normalises it.

    Args:
        A: square matrix, e.g. ``physics.linearize(p, eq).A``.
        max_cond: largest accepted condition number of ``Q``; above it ``A`` is (nearly)
            defective and a ``ValueError`` says so.
    """
    A = _check_matrix("A", A, (None, None))  # noqa: N806
    if A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ValueError(f"A must be square and non-empty, got shape {A.shape}")
    max_cond = check_number("max_cond", max_cond, 1.0, lo_open=True)
    lam, V = np.linalg.eig(A)  # noqa: N806
    if not np.iscomplexobj(A) and np.all(np.imag(lam) == 0):
        # numpy >= 2.5 returns complex eigenpairs for every real A; before, real ones for real
        # eigenvalues (LAPACK's real eigenvectors then have exactly zero imaginary parts)
        lam, V = np.real(lam), np.real(V)  # noqa: N806
    order = np.lexsort((np.imag(lam), np.real(lam)))
    lam, V = lam[order], V[:, order]  # noqa: N806
    Q = normalise_eigenvectors(V)  # noqa: N806
    cond = np.linalg.cond(Q)
    if not np.isfinite(cond) or cond > max_cond:
        raise ValueError(
            f"A has no usable eigenvector basis (condition number of Q {cond:.3g} > max_cond "
            f"{max_cond:.3g}; eigenvalues {lam}): it is defective or nearly so, so there is no "
            "diagonal modal form; use scipy.linalg.expm"
        )
    if np.iscomplexobj(Q) and not np.iscomplexobj(lam):
        lam = lam.astype(complex)
    return Modal(eigenvalues=lam, Q=Q, Q_inv=np.linalg.inv(Q), J=np.diag(lam))


def step_closed_form(A: Any, B: Any, u: Any, x0: Any = None, *, md: Modal | None = None) -> ClosedForm:  # noqa: N803
    """Seed 001's closed-form response to the constant input ``u`` from ``x0``.

    Args:
        A, B: the linear model (deviation coordinates), ``n x n`` and ``n x m``.
        u: the constant input (deviation), shape (m,) (a scalar for one input).
        x0: initial state (deviation), shape (n,); zero by default.
        md: :func:`modal` of ``A``, if already computed.

    Returns:
        :class:`ClosedForm`; ``cf(t)`` evaluates it.
    """
    A = _check_matrix("A", A, (None, None))  # noqa: N806
    n = A.shape[0]
    B = np.asarray(B)  # noqa: N806
    B = _check_matrix("B", B[:, None] if B.ndim == 1 else B, (n, None))  # noqa: N806
    m = B.shape[1]
    # (check_real_array: numpy's float cast took u="1" and u=True as the input 1)
    u = check_real_array("u", u)
    u = u.reshape(-1) if u.ndim <= 1 else u
    if u.shape != (m,):
        raise ValueError(f"u must be {m} finite value(s), one per input, got {u!r}")
    x0 = np.zeros(n) if x0 is None else check_real_array("x0", x0)
    if x0.shape != (n,):
        raise ValueError(f"x0 must be {n} finite value(s), one per state, got {x0!r}")
    md = modal(A) if md is None else md
    lam, Q, Qi = md.eigenvalues, md.Q, md.Q_inv  # noqa: N806
    w = Qi @ x0
    beta = Qi @ (B @ u)
    scale = max(np.max(np.abs(lam)), 1.0)
    zero = np.abs(lam) <= 1e-12 * scale
    safe = np.where(zero, 1.0, lam)
    weights = np.where(zero, w, w + beta / safe)
    coefficients = Q * weights[None, :]
    constant = _real_part(-(Q[:, ~zero] @ (beta[~zero] / lam[~zero])))
    ramp = _real_part(Q[:, zero] @ beta[zero])
    return ClosedForm(eigenvalues=lam, constant=constant, ramp=ramp, coefficients=coefficients)

"""Named least-squares fits, their confidence intervals and what the data does not identify.

A :class:`Problem` is a residual function of named parameters, some of them fixed. :func:`solve`
minimises its sum of squares with ``scipy.optimize.least_squares`` (trust-region reflective,
within bounds) and returns the free parameters' :class:`Estimate`\\ s.

**Intervals.** The residuals of a simulation-error fit are correlated in time (a model error
lasts as long as the transient that causes it), so the textbook covariance ``s^2 (J^T J)^-1``
would give intervals far too narrow. The covariance here is the Newey-West estimator
(Newey & West 1987; a sandwich ``(J^T J)^-1 S (J^T J)^-1`` whose middle ``S`` sums the scores
``g_n = J_n^T r_n`` and their products up to ``lags`` apart, with Bartlett weights, within each
recording). The number of lags is where the residuals' autocorrelation first falls below
:data:`CORRELATION_FLOOR` or, where its lag-1 value is negative, where its sum over adjacent
pairs of lags ``(2m, 2m + 1)`` does (Geyer's initial positive sequence, Geyer 1992; at most
a quarter of the recording): with white residuals it
is about the textbook covariance; with a bias that lasts a whole recording the interval
widens to what a handful of independent recordings can tell. The pairs matter where the
residual alternates sample to sample (a rig's current under its controller, lag-1
correlation -0.8 on the UAQ ``constante`` recording) over a slower error: the lag-1 value
alone, negative, would end the count at once and leave the slow error out. A correlation
never makes a parameter better known than independent samples would (the covariance is at
least the white one in every direction, :func:`newey_west_covariance`). Intervals are
``value +- 1.96 std`` (95 %).

**Identifiability.** A free parameter is *not identifiable* when its 95 % half-width exceeds
:data:`MAX_RELATIVE_HALF_WIDTH` of its size (its value, or its typical scale for a signed
parameter near zero): the data then says little more than that it lies in a wide range, and a
value returned from there would be an arbitrary point of a valley. :func:`weakest_direction`
names the combination of parameters that the data constrains least (the smallest singular
vector of the Jacobian in relative units): e.g. that ``R``, the drive's gain and offset and
the constant inductance can all grow by the same factor at almost no cost.

**Groups that disagree.** The covariance counts the correlation within a recording, not a
difference between recordings: rigs drift between runs (the UAQ rig's held current 10 % apart
at one gap in recordings 3 minutes apart), and a fit pooled over them can then be sure of a
value that no single recording gives. :func:`widened_by_groups` widens each interval to the
jackknife over the groups (each recording left out in turn; Efron & Stein 1981, the delete-one
group jackknife of cluster-robust inference), so that what the recordings disagree on reads as
not identifiable.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import least_squares

__all__ = [
    "Estimate",
    "Problem",
    "Solution",
    "solve",
    "newey_west_covariance",
    "correlation_lags",
    "correlation_time",
    "weakest_direction",
    "widened_by_groups",
    "CORRELATION_FLOOR",
    "MAX_RELATIVE_HALF_WIDTH",
    "Z95",
]

#: Residual autocorrelation below which lags stop counting (:func:`correlation_lags`).
CORRELATION_FLOOR = 0.05
#: Largest 95 % half-width, relative to a parameter's size, of an identifiable parameter.
MAX_RELATIVE_HALF_WIDTH = 0.5
#: Two-sided 95 % quantile of the standard normal, and the 95 % quantile of chi-square(1).
Z95 = 1.959963984540054
CHI2_95_1 = 3.841458820694124


@dataclass(frozen=True)
class Estimate:
    """One parameter's result.

    Attributes:
        name: the parameter's name (a :class:`~maglev_gym.physics.PlantParams` field, a law
            field or a drive map field).
        value: the value used.
        unit: its unit.
        status: ``"fitted"``, ``"fixed"`` (given by the user), ``"chosen"`` (a discrete choice
            the data made, e.g. the delay), ``"not identifiable"`` or ``"not fitted"``.
        low, high: the 95 % interval (NaN when not fitted).
        std: standard error (NaN when not fitted).
        note: why, for anything but a plain fit.
    """

    name: str
    value: float
    unit: str = ""
    status: str = "fitted"
    low: float = float("nan")
    high: float = float("nan")
    std: float = float("nan")
    note: str = ""

    def as_dict(self) -> dict[str, object]:
        out: dict[str, object] = {"value": float(self.value), "unit": self.unit, "status": self.status}
        if np.isfinite(self.std):
            out.update(low=float(self.low), high=float(self.high), std=float(self.std))
        if self.note:
            out["note"] = self.note
        return out


@dataclass
class Problem:
    """A named least-squares problem.

    Attributes:
        names: every parameter, in order.
        start: start value of each free parameter.
        fixed: values of the fixed ones.
        residual: ``values -> residual vector``, ``values`` a dict over every name.
        segments: lengths of the consecutive runs of the residual vector that are one
            recording each (lags of the covariance stay inside a run).
        scale: each parameter's typical size (the solver's ``x_scale`` and the size against
            which a signed parameter's interval is judged).
        lower, upper: bounds of free parameters (default unbounded).
        units: each parameter's unit.
        signed: parameters that may take either sign (their size for the identifiability
            verdict is at least their ``scale``).
        loss: ``"linear"`` (least squares) or ``"soft_l1"`` (robust: residuals beyond
            ``f_scale`` count about linearly; ``scipy.optimize.least_squares``' loss).
        f_scale: the robust loss's scale, in residual units.
    """

    names: Sequence[str]
    start: Mapping[str, float]
    fixed: Mapping[str, float]
    residual: Callable[[dict[str, float]], np.ndarray]
    segments: Callable[[], Sequence[int]]
    scale: Mapping[str, float]
    lower: Mapping[str, float] = field(default_factory=dict)
    upper: Mapping[str, float] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=dict)
    signed: Sequence[str] = ()
    loss: str = "linear"
    f_scale: float = 1.0

    @property
    def free(self) -> list[str]:
        return [n for n in self.names if n not in self.fixed]


@dataclass
class Solution:
    """What :func:`solve` found."""

    values: dict[str, float]
    free: list[str]
    residual: np.ndarray  #: at the solution (with the robust loss: times the square roots of its weights)
    jacobian: np.ndarray
    covariance: np.ndarray
    lags: int
    estimates: dict[str, Estimate]
    cost: float  #: the objective at the solution (half the sum of squares, or the robust loss's)
    evaluations: int
    tau: float = 1.0  #: residual samples per independent one (:func:`correlation_time`)
    threshold: float = 0.0  #: the 95 % rise of the sum of squares (chi-square, 1 dof, correlated noise)
    weak: dict = field(default_factory=dict)  #: the weakest direction and the profile along it
    raw_residual: np.ndarray | None = None  #: the residual before robust weights

    @property
    def sse(self) -> float:
        return 2.0 * self.cost


def _autocorrelation(residual: np.ndarray, segments: Sequence[int], max_lag: int) -> np.ndarray:
    """The residuals' autocorrelation at lags ``0 .. max_lag``, averaged over the segments with
    their lengths as weights. A segment's residuals are not centred on their own mean: a bias
    that lasts a whole recording is the most correlated error there is, and counts."""
    acf = np.zeros(max_lag + 1)
    total = 0
    for s in _split(residual, segments):
        x = s
        n = x.size
        spec = np.fft.rfft(x, 2 * n)
        r = np.fft.irfft(spec * np.conj(spec))[: max_lag + 1]
        if r[0] > 0:
            acf[: r.size] += n * r / r[0]
            total += n
    return acf / total if total else acf


def correlation_lags(residual: np.ndarray, segments: Sequence[int]) -> int:
    """The lags the residuals stay correlated over, at most a quarter of the shortest segment:
    the lag at which their autocorrelation (:func:`_autocorrelation`) first falls below
    :data:`CORRELATION_FLOOR`; where the lag-1 one is negative (an alternation), ``2 m - 1``
    for the first ``m >= 1`` at which the sum of the autocorrelations at lags ``2 m`` and
    ``2 m + 1`` falls below it.

    Pairs, not single lags (Geyer 1992, "Practical Markov chain Monte Carlo", Statistical
    Science 7, the initial positive sequence): an error that alternates sample to sample has
    negative odd lags, which alone would end the count at lag 1 and hide a slower error under
    it; the sum of two adjacent lags cancels the alternation and keeps the slow part. On
    synthetic held currents with such an error (AR(1) at -0.8 plus a random-walk offset) the
    single-lag rule stopped at 0 lags and its 95 % intervals of the force law held the truth
    in 11 % of draws; the pairs, 44 %, as for the same offset under white noise (a drift
    over a whole recording is what no single recording measures)."""
    longest = min(int(n) for n in segments if n > 0) // 4
    if longest < 1:
        return 0
    acf = _autocorrelation(residual, segments, longest + 1)
    if acf[1] >= 0.0:
        # no alternation to cancel: the single-lag rule (pairs would also run on past a
        # positive correlation's first dip below the floor, e.g. the UAQ electrical fit's at
        # lag 123, out to the quarter of the recording, and refuse its shipped calibration)
        below = np.flatnonzero(acf[1:longest + 1] < CORRELATION_FLOOR)
        return int(below[0]) if below.size else longest
    pairs = acf[0:longest:2] + acf[1:longest + 1:2]  # lags (0, 1), (2, 3), ...
    below = np.flatnonzero(pairs[1:] < CORRELATION_FLOOR)
    return min(2 * int(below[0]) + 1, longest) if below.size else longest


def correlation_time(residual: np.ndarray, segments: Sequence[int], lags: int) -> float:
    """``1 + 2 sum_l (1 - l / (lags + 1)) rho_l`` over ``l = 1 .. lags``: the samples per
    independent one (the scalar form of the Newey-West weights), at least 1."""
    if lags < 1:
        return 1.0
    acf = _autocorrelation(residual, segments, lags)
    w = 1.0 - np.arange(1, lags + 1) / (lags + 1.0)
    return max(1.0, 1.0 + 2.0 * float(np.sum(w * acf[1:])))


def _split(x: np.ndarray, segments: Sequence[int]) -> list[np.ndarray]:
    edges = np.cumsum([0, *segments])
    if edges[-1] != x.shape[0]:
        raise ValueError(f"segments add up to {edges[-1]} rows, the residual has {x.shape[0]}")
    return [x[a:b] for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def newey_west_covariance(jac: np.ndarray, residual: np.ndarray, segments: Sequence[int], lags: int,
                          curvature: np.ndarray | None = None) -> np.ndarray:
    """``(J^T C J)^-1 S (J^T C J)^-1`` with the Bartlett-weighted score sums ``S`` (module docstring);
    the sums stay within each segment. ``C`` is diagonal, ``curvature`` (default ones): each
    row's share of the cost's curvature where it is not the plain sum of squares'.

    With a robust loss (:func:`solve`) ``jac`` and ``residual`` are the reweighted problem's,
    ``sqrt(w) J`` and ``sqrt(w) r`` with the loss's weights ``w = psi(r) / r``: their scores are
    the M-estimator's ``psi(r) J``, but its cost curves as ``psi'(r) J^T J`` (Huber 1981), and
    soft-L1's ``psi' = w^3`` falls faster than ``w``: ``curvature`` is ``w^2`` there. The bread
    ``(J^T J)^-1`` of the weights held fixed made the intervals too narrow wherever the noise
    reaches the loss's scale (a line under noise 2.4 times it: 67-72 % of 95 % intervals held
    the truth).

    ``S`` is at least the white one ``sum g_n g_n^T`` in every direction: negative correlations
    (an alternating residual) make the Bartlett sum smaller, which for a model that holds
    the truth would be right (the alternation averages out), but the sum's estimate of that is
    its least certain part, and on a rig's logs the alternation comes with model errors that
    do not alternate. So a parameter is never known better than from independent samples
    (the conservative choice; the threshold's :func:`correlation_time` is at least 1 alike).
    On synthetic held currents with AR(1) noise at -0.8 the intervals then held the truth in
    100 of 100 draws.

    Computed in unit columns (each parameter's column divided by its norm, the result scaled
    back): the same covariance for a nonsingular ``J^T J``, but ``pinv``'s cut-off is relative
    to the largest singular value, and with parameters in units 1e4 apart (henries beside
    volts) it dropped a determined direction (variances off by 100 %)."""
    column = np.linalg.norm(jac, axis=0)
    column[column == 0.0] = 1.0  # a parameter the residual ignores: its column stays zero
    jac = jac / column
    c = np.ones(jac.shape[0]) if curvature is None else np.asarray(curvature, dtype=float)
    bread = np.linalg.pinv(jac.T @ (jac * c[:, None]))
    scores = jac * residual[:, None]
    white = scores.T @ scores
    meat = np.zeros((jac.shape[1], jac.shape[1]))
    for g in _split(scores, segments):
        meat += g.T @ g
        for lag in range(1, min(lags, g.shape[0] - 1) + 1):
            w = 1.0 - lag / (lags + 1.0)
            c = g[lag:].T @ g[:-lag]
            meat += w * (c + c.T)
    if lags >= 1:
        # in the white meat's units (W^-1/2 S W^-1/2), every eigenvalue at least 1
        ew, ev = np.linalg.eigh(white)
        root = (ev * np.sqrt(np.maximum(ew, 0.0))) @ ev.T
        inv_root = np.linalg.pinv(root)
        lam, u = np.linalg.eigh(inv_root @ meat @ inv_root)
        meat = root @ ((u * np.maximum(lam, 1.0)) @ u.T) @ root
    return bread @ meat @ bread / np.outer(column, column)


def weakest_direction(jac: np.ndarray, sizes: np.ndarray) -> tuple[float, np.ndarray]:
    """The least-constrained relative direction: ``(sigma, v)`` with ``v`` the unit vector of
    relative changes ``d theta_k / size_k`` along which the residual changes least, and
    ``sigma`` the residual norm's change per unit move along it."""
    scaled = jac * sizes[None, :]
    _, sv, vt = np.linalg.svd(scaled, full_matrices=False)
    v = vt[-1]
    return float(sv[-1]), v * np.sign(v[np.argmax(np.abs(v))])


#: Relative steps of the profile (:func:`solve` with ``profile=True``): ``exp(+-step)`` times
#: the parameter, up to a factor of e^2 = 7.4 each way.
PROFILE_STEPS = (0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0)


def _least_squares(problem: Problem, free: list[str], start: Mapping[str, float], fixed: Mapping[str, float],
                   max_nfev: int | None = None) -> Any:
    x0 = np.array([start[n] for n in free], dtype=float)
    lo = np.array([problem.lower.get(n, -np.inf) for n in free], dtype=float)
    hi = np.array([problem.upper.get(n, np.inf) for n in free], dtype=float)
    x0 = np.clip(x0, np.nextafter(lo, np.inf), np.nextafter(hi, -np.inf))  # strictly inside the bounds
    xs = np.array([problem.scale[n] for n in free], dtype=float)

    def fun(x: np.ndarray) -> np.ndarray:
        values = dict(fixed)
        values.update({n: float(v) for n, v in zip(free, x, strict=True)})
        return problem.residual(values)

    return least_squares(fun, x0, bounds=(lo, hi), x_scale=xs, method="trf", max_nfev=max_nfev,
                         loss=problem.loss, f_scale=problem.f_scale)


def solve(problem: Problem, *, profile: bool = False, max_nfev: int | None = None) -> Solution:
    """Least squares over the free parameters of ``problem``, with intervals and the
    identifiability verdict of each (module docstring).

    With ``profile``, the linear (Newey-West) intervals are checked against the profile of
    the cost along the least-constrained parameter (the largest component of
    :func:`weakest_direction`): that parameter is stepped by :data:`PROFILE_STEPS` each way,
    the others refitted at each step, as long as the cost stays within the 95 % threshold
    (:attr:`Solution.threshold`). Every parameter's interval is widened to the range it
    covers along that path, out to where the path crosses the threshold (interpolated between
    the last step inside and the first outside): a curved valley that the linearisation misses
    is found so.
    """
    free = problem.free
    if not free:  # every parameter fixed (a stage the user pinned): its residual, nothing estimated
        values = dict(problem.fixed)
        r = problem.residual(values)
        return Solution(values, [], r, np.zeros((r.size, 0)), np.zeros((0, 0)), 0,
                        {k: Estimate(k, v, problem.units.get(k, ""), "fixed") for k, v in values.items()},
                        0.5 * float(r @ r), 1)
    res = _least_squares(problem, free, problem.start, problem.fixed, max_nfev)
    cost = float(res.cost)
    raw = res.fun
    w = np.ones(raw.size)  # the robust loss's weights psi(r) / r (least squares: ones)
    if problem.loss != "linear":
        # the robust estimate is the weighted least-squares fit with the weights of its own
        # residuals (iteratively reweighted least squares at convergence): the intervals, the
        # threshold and the profile use that weighted problem
        if problem.loss != "soft_l1":
            raise ValueError(f"loss must be 'linear' or 'soft_l1', got {problem.loss!r}")
        sqrt_w = (1.0 + (raw / problem.f_scale) ** 2) ** -0.25
        w = sqrt_w ** 2
        base = problem.residual
        problem = dataclasses.replace(problem, residual=lambda v: sqrt_w * base(v), loss="linear",
                                      start={n: float(x) for n, x in zip(free, res.x, strict=True)})
        res = _least_squares(problem, free, problem.start, problem.fixed, max_nfev)
    values = dict(problem.fixed)
    values.update({n: float(v) for n, v in zip(free, res.x, strict=True)})
    r, J = res.fun, res.jac
    segs = list(problem.segments())
    lags = correlation_lags(r, segs)
    tau = correlation_time(r, segs, lags)
    cov = newey_west_covariance(J, r, segs, lags, curvature=w ** 2)  # soft-L1's psi' = w^3 (its docstring)
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    sse = float(r @ r)
    # the 95 % rise of the reweighted sum of squares (its weights held, as the profile holds
    # them): chi2 tau times the variance per unit curvature, sum(psi^2) sum(w) / sum(psi')^2 with
    # psi^2 = w r^2 and psi' = w^3 (r the reweighted residual); least squares' w = 1 gives s^2
    n_res = r.size
    threshold = (CHI2_95_1 * tau * float(np.sum(w * r * r)) * float(np.sum(w)) / float(np.sum(w ** 3)) ** 2
                 * n_res / max(n_res - len(free), 1))
    xs = np.array([problem.scale[n] for n in free], dtype=float)
    signed = np.array([n in problem.signed for n in free])
    sizes = np.where(signed, np.maximum(np.abs(res.x), xs), np.abs(res.x))
    # a parameter the residual does not depend on has a zero column: pinv gives it a zero
    # variance, which would read as a value known exactly; nothing is known of it
    column = np.linalg.norm(J * sizes, axis=0)
    std[column <= 1e-12 * max(float(column.max(initial=0.0)), np.finfo(float).tiny)] = np.inf
    sigma, direction = weakest_direction(J, sizes)
    # the direction as relative changes of each value (a signed parameter's too: d theta / theta)
    relative = direction * sizes / np.where(res.x != 0, res.x, 1.0)
    weak: dict[str, Any] = {"sigma": sigma, "direction": dict(zip(free, (float(x) for x in relative), strict=True))}
    low = res.x - Z95 * std
    high = res.x + Z95 * std
    if profile:
        name = free[int(np.argmax(np.abs(direction)))]
        path = _profile(problem, free, values, sse, threshold, name, signed, sizes)
        weak["profile_parameter"], weak["profile"] = name, path
        inside = np.array([[pt["values"][n] for n in free] for pt in path if pt["inside"]])
        low, high = np.minimum(low, inside.min(axis=0)), np.maximum(high, inside.max(axis=0))

    bound_lo = np.array([problem.lower.get(n, -np.inf) for n in free], dtype=float)
    bound_hi = np.array([problem.upper.get(n, np.inf) for n in free], dtype=float)
    low, high = np.maximum(low, bound_lo), np.minimum(high, bound_hi)  # a positive parameter stays positive
    estimates: dict[str, Estimate] = {}
    for k, n in enumerate(free):
        v = float(res.x[k])
        identified = 0.5 * (high[k] - low[k]) <= MAX_RELATIVE_HALF_WIDTH * sizes[k]
        note = "" if identified else f"95 % range [{low[k]:.4g}, {high[k]:.4g}]: the data cannot tell these values apart"
        estimates[n] = Estimate(n, v, problem.units.get(n, ""), "fitted" if identified else "not identifiable",
                                float(low[k]), float(high[k]), float(std[k]), note)
    for n, v in problem.fixed.items():
        estimates[n] = Estimate(n, float(v), problem.units.get(n, ""), "fixed")
    return Solution(values, free, r, J, cov, lags, estimates, cost, int(res.nfev), tau, threshold, weak, raw)


def widened_by_groups(sol: Solution, problem: Problem, left_out: Sequence[Mapping[str, float]],
                      group: str = "recording") -> Solution:
    """``sol`` with each free parameter's standard error at least the delete-one-group
    jackknife's, ``sqrt((G - 1) / G sum_g (theta_g - mean theta)^2)`` over the ``G`` fits in
    ``left_out`` (each with one group left out), its interval at least ``value +- 1.96`` of it
    (within the bounds) and the identifiability verdict taken again on it (module docstring).
    Fewer than two groups leave ``sol`` as it is."""
    g = len(left_out)
    if g < 2 or not sol.free:
        return sol
    estimates = dict(sol.estimates)
    for n in sol.free:
        e = estimates[n]
        xs = np.array([float(v[n]) for v in left_out])
        jack = math.sqrt((g - 1) / g * float(np.sum((xs - xs.mean()) ** 2)))
        if not jack > e.std:  # the recordings agree within the pooled fit's own error
            continue
        low = max(min(e.low, e.value - Z95 * jack), problem.lower.get(n, -np.inf))
        high = min(max(e.high, e.value + Z95 * jack), problem.upper.get(n, np.inf))
        size = max(abs(e.value), problem.scale[n]) if n in problem.signed else abs(e.value)
        identified = 0.5 * (high - low) <= MAX_RELATIVE_HALF_WIDTH * size
        spread = (f"the {g} fits with one {group} left out give {xs.min():.4g} to {xs.max():.4g} "
                  f"{e.unit}".rstrip())
        note = (f"95 % range [{low:.4g}, {high:.4g}] from the {group}s' disagreement ({spread})"
                + ("" if identified else ": the data cannot tell these values apart"))
        estimates[n] = dataclasses.replace(e, status="fitted" if identified else "not identifiable", low=float(low),
                                           high=float(high), std=jack, note=note)
    return dataclasses.replace(sol, estimates=estimates)


def _profile(problem: Problem, free: list[str], best: dict[str, float], sse: float, threshold: float, name: str,
             signed: np.ndarray, sizes: np.ndarray) -> list[dict[str, Any]]:
    """The profile of the cost along ``name``: ``[{"value", "dsse", "inside", "values"}]`` from
    the lowest value of ``name`` to the highest, the best fit included (``dsse`` 0)."""
    k = free.index(name)
    others = [n for n in free if n != name]
    path = [{"value": best[name], "dsse": 0.0, "inside": True, "values": dict(best)}]
    lo, hi = problem.lower.get(name, -np.inf), problem.upper.get(name, np.inf)
    for sign in (+1, -1):
        start, d_start = dict(best), 0.0
        for step in PROFILE_STEPS:
            value = best[name] + sign * step * sizes[k] if signed[k] else best[name] * float(np.exp(sign * step))
            if not lo < value < hi:
                break
            fixed = {**problem.fixed, name: value}
            if others:
                res = _least_squares(problem, others, start, fixed)
                values = {**fixed, **{n: float(v) for n, v in zip(others, res.x, strict=True)}}
                d = float(res.fun @ res.fun) - sse
            else:
                values = dict(fixed)
                rr = problem.residual(values)
                d = float(rr @ rr) - sse
            inside = d <= threshold
            if not inside:
                # the crossing of the threshold, between the last step inside and this one (linear
                # in the values): the interval reaches it, not the grid's last step inside
                f = (threshold - d_start) / (d - d_start) if d > d_start else 0.0
                cross = {n: start[n] + f * (values[n] - start[n]) for n in values}
                path.append({"value": cross[name], "dsse": threshold, "inside": True, "values": cross})
            path.append({"value": value, "dsse": d, "inside": inside, "values": values})
            if not inside:
                break
            start, d_start = values, d
    return sorted(path, key=lambda pt: pt["value"])

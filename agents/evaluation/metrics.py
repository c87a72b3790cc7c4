"""Metrics of closed-loop trajectories: pure functions of arrays, SI units in, SI units out.

A batch of episodes is a :class:`Trajectories`: arrays of shape ``(N, T)`` (member, step),
of which the first ``lengths[k]`` steps of member ``k`` belong to its episode (the rest is
padding and is ignored). Sample ``j`` is the state *after* control step ``j``, at time
``(j + 1) dt``; the state at time 0 is ``initial_gap``.

Definitions (per episode):

* **error** ``e = gap - reference`` (true gap, never the observation).
* **RMS error** ``sqrt(mean(e^2))`` over the whole episode; ``rms_steady`` over its second half.
* **step**: the last reference change inside the episode (``reference[j] != reference[j-1]``);
  without one, the step from the initial gap to the reference (``reference[0] -
  initial_gap``). ``t_step`` is the time of that change (0 without one).
* **settling time**: time from ``t_step`` until the error last *leaves* the band
  ``max(rel_band |step|, abs_band)`` (0 if it never leaves it; ``nan`` when the episode ends
  outside the band).
* **overshoot**: the largest excursion beyond the reference in the step's direction after
  ``t_step``, as a fraction of ``|step|`` (0 when it never crosses; ``nan`` for a step smaller
  than ``abs_band``).
* **chatter**: mean ``|w_j - w_{j-1}|`` of the applied duty (two windings: the sum of both's).
* **power**: mean coil power [W]: the driven windings' ohmic loss ``R(T) i^2`` (the env's step
  info ``power``: the warm coil's resistance, both windings of the two-coil plant).
* **success**: the episode ran to its time limit (not terminated: no contact, no fall) and the
  final error is inside ``success_band``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from maglev_gym.checks import check_int, check_number, check_real_array

__all__ = [
    "Trajectories",
    "valid_mask",
    "rms_error",
    "step_info",
    "settling_time",
    "overshoot",
    "chatter",
    "mean_power",
    "success",
    "episode_metrics",
    "summarize",
    "METRIC_NAMES",
    "suite_score",
    "score_resamples",
    "score_interval",
    "score_difference_interval",
    "BOOTSTRAP_RESAMPLES",
    "BOOTSTRAP_SEED",
    "RMS_CAP_MM",
    "rms_cap_mm",
    "penalized_rms_mm",
]


@dataclass
class Trajectories:
    """Recorded episodes, padded to a common length ``T``.

    Attributes:
        dt: control period [s].
        gap, reference, duty, current: ``(N, T)`` true gap [m], reference [m], applied duty,
            true current [A].
        lengths: ``(N,)`` number of valid steps of each episode.
        terminated: ``(N,)`` the episode ended by termination (contact or fall), not by its
            time limit.
        initial_gap: ``(N,)`` gap at time 0 [m] (defaults to the first sample).
        power: ``(N, T)`` coil power [W] (the step info's ``power``); ``None``: not recorded,
            the power metric NaN.
        duty2: ``(N, T)`` winding 2's applied duty (the two-coil plant), or ``None`` (one winding).
    """

    dt: float
    gap: np.ndarray
    reference: np.ndarray
    duty: np.ndarray
    current: np.ndarray
    lengths: np.ndarray
    terminated: np.ndarray
    initial_gap: np.ndarray | None = None
    power: Any = None
    duty2: Any = None

    def __post_init__(self) -> None:
        self.dt = check_number("dt", self.dt, lo=0.0, lo_open=True)
        self.gap = np.atleast_2d(check_real_array("gap", self.gap))
        if self.gap.ndim != 2 or 0 in self.gap.shape:
            raise ValueError(f"gap must be an (N, T) array with N, T >= 1, got shape {self.gap.shape}")
        n, t = self.gap.shape
        self.reference = _broadcast("reference", check_real_array("reference", self.reference), (n, t))
        self.duty = _broadcast("duty", check_real_array("duty", self.duty), (n, t))
        self.current = _broadcast("current", check_real_array("current", self.current), (n, t))
        self.lengths = _broadcast("lengths", _lengths(self.lengths, t), (n,))
        self.terminated = _broadcast("terminated", _flags("terminated", self.terminated), (n,))
        if self.initial_gap is None:
            self.initial_gap = self.gap[:, 0].copy()
        self.initial_gap = _broadcast("initial_gap", check_real_array("initial_gap", self.initial_gap), (n,))
        if self.power is not None:
            self.power = _broadcast("power", check_real_array("power", self.power), (n, t))
        if self.duty2 is not None:
            self.duty2 = _broadcast("duty2", check_real_array("duty2", self.duty2), (n, t))

    @property
    def error(self) -> np.ndarray:
        """``(N, T)`` gap error ``gap - reference`` [m]."""
        return self.gap - self.reference


def _broadcast(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` broadcast to ``shape``, or a ``ValueError`` naming ``name`` and both shapes."""
    try:
        return np.broadcast_to(value, shape)
    except ValueError:
        raise ValueError(f"{name} of shape {value.shape} does not fit the trajectories' shape {shape}") from None


def _lengths(value: Any, T: int) -> np.ndarray:
    """Episode lengths as an int array if they are integers (not bools) in ``[0, T]``: a length
    beyond the recorded samples would index past them."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "iu":
        raise TypeError(f"lengths must be integers in [0, {T}], got {arr.dtype} values: {value!r}")
    if arr.size and (arr.min() < 0 or arr.max() > T):
        raise ValueError(f"lengths must be integers in [0, {T}] (the samples recorded), got {value!r}")
    return arr.astype(int)


def _flags(name: str, value: Any) -> np.ndarray:
    """``value`` as a bool array if it holds bools (``"false"`` or 0/1 would cast silently)."""
    arr = np.asarray(value)
    if arr.dtype.kind != "b":
        raise TypeError(f"{name} must be bools (True or False), got {arr.dtype} values: {value!r}")
    return arr


def _require(what: str, mapping: Any, keys: tuple[str, ...]) -> None:
    """A ``ValueError`` naming the ``keys`` that ``mapping`` (``what``) lacks."""
    if not isinstance(mapping, dict):
        raise TypeError(f"{what} must be a dict, got {mapping!r}")
    missing = [k for k in keys if k not in mapping]
    if missing:
        raise ValueError(f"{what} lacks {missing}; it needs {list(keys)}")


def valid_mask(lengths: np.ndarray, T: int) -> np.ndarray:
    """``(N, T)`` boolean: step ``j`` of member ``k`` is inside its episode."""
    return np.arange(T)[None, :] < np.asarray(lengths)[:, None]


def _masked_mean(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    cnt = mask.sum(axis=1)
    tot = np.where(mask, x, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)


def rms_error(tr: Trajectories, start_fraction: float = 0.0) -> np.ndarray:
    """RMS of the gap error [m] per episode, from ``start_fraction`` (in ``[0, 1)``) of its length on."""
    _check_trajectories(tr)
    start_fraction = check_number("start_fraction", start_fraction, 0.0, 1.0, hi_open=True)
    T = tr.gap.shape[1]
    mask = valid_mask(tr.lengths, T)
    if start_fraction > 0:
        first = np.floor(start_fraction * tr.lengths).astype(int)
        mask &= np.arange(T)[None, :] >= first[:, None]
    return np.sqrt(_masked_mean(tr.error**2, mask))


def step_info(tr: Trajectories) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(j_step, step, ref_final)`` per episode: index of the first sample after the last
    reference change (0 without one), signed step size [m], and the reference after it."""
    _check_trajectories(tr)
    n, T = tr.gap.shape
    mask = valid_mask(tr.lengths, T)
    ref = tr.reference
    change = np.zeros((n, T), dtype=bool)
    change[:, 1:] = (ref[:, 1:] != ref[:, :-1]) & mask[:, 1:]
    has = change.any(axis=1)
    last = np.where(has, T - 1 - np.argmax(change[:, ::-1], axis=1), 0)
    rows = np.arange(n)
    r_after = ref[rows, last]
    r_before = np.where(has, ref[rows, np.maximum(last - 1, 0)], tr.initial_gap)
    return last, r_after - r_before, r_after


def _bands(step: np.ndarray, rel_band: float, abs_band: float) -> np.ndarray:
    rel_band = check_number("rel_band", rel_band, 0.0)
    abs_band = check_number("abs_band", abs_band, 0.0)
    return np.maximum(rel_band * np.abs(step), abs_band)


def _check_trajectories(tr: Any) -> None:
    """``tr`` a :class:`Trajectories` (the metrics read its fields by name)."""
    if not isinstance(tr, Trajectories):
        raise TypeError(f"the metrics take a Trajectories (the harness's run_scenario(...).trajectories), got {type(tr).__name__}")


def settling_time(tr: Trajectories, rel_band: float = 0.02, abs_band: float = 1e-4) -> np.ndarray:
    """Settling time [s] after the last reference change (module docstring); ``nan`` when
    the episode ends outside the band."""
    _check_trajectories(tr)
    n, T = tr.gap.shape
    j0, step, r = step_info(tr)
    band = _bands(step, rel_band, abs_band)
    idx = np.arange(T)[None, :]
    mask = valid_mask(tr.lengths, T) & (idx >= j0[:, None])
    outside = (np.abs(tr.gap - r[:, None]) > band[:, None]) & mask
    any_out = outside.any(axis=1)
    last_out = np.where(any_out, T - 1 - np.argmax(outside[:, ::-1], axis=1), -1)
    # Sample j is at time (j + 1) dt; the change at sample j0 happened at time j0 dt.
    t_settle = np.where(any_out, (last_out + 1 - j0) * tr.dt, 0.0)
    ends_outside = any_out & (last_out == tr.lengths - 1)
    return np.where(ends_outside, np.nan, t_settle)


def overshoot(tr: Trajectories, abs_band: float = 1e-4) -> np.ndarray:
    """Overshoot after the last reference change, as a fraction of the step (>= 0)."""
    _check_trajectories(tr)
    abs_band = check_number("abs_band", abs_band, 0.0)
    n, T = tr.gap.shape
    j0, step, r = step_info(tr)
    idx = np.arange(T)[None, :]
    mask = valid_mask(tr.lengths, T) & (idx >= j0[:, None])
    beyond = np.sign(step)[:, None] * (tr.gap - r[:, None])
    peak = np.where(mask, beyond, -np.inf).max(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.maximum(peak, 0.0) / np.abs(step)
    return np.where(np.abs(step) < abs_band, np.nan, frac)


def chatter(tr: Trajectories) -> np.ndarray:
    """Mean ``|dw|`` of the applied duty per step (two windings: ``|dw1| + |dw2|``); ``nan``
    for an episode of fewer than two steps (no change to average), however long the batch's
    padding."""
    _check_trajectories(tr)
    T = tr.duty.shape[1]
    mask = valid_mask(tr.lengths, T)[:, 1:]
    change = np.abs(np.diff(tr.duty, axis=1))
    if tr.duty2 is not None:
        change = change + np.abs(np.diff(tr.duty2, axis=1))
    return _masked_mean(change, mask)


def mean_power(tr: Trajectories) -> np.ndarray:
    """Mean coil power [W] (module docstring); NaN where it was not recorded."""
    _check_trajectories(tr)
    if tr.power is None:
        return np.full(tr.gap.shape[0], np.nan)
    return _masked_mean(tr.power, valid_mask(tr.lengths, tr.power.shape[1]))


def success(tr: Trajectories, band: float = 5e-4) -> np.ndarray:
    """Ran to the time limit and ``|final error| <= band`` (a gap [m] > 0)."""
    _check_trajectories(tr)
    band = check_number("band", band, 0.0, lo_open=True)
    rows = np.arange(tr.gap.shape[0])
    last = np.maximum(tr.lengths - 1, 0)
    final_err = np.abs(tr.error[rows, last])
    return (~tr.terminated) & (tr.lengths > 0) & (final_err <= band)


def episode_metrics(
    tr: Trajectories,
    *,
    success_band: float = 5e-4,
    rel_band: float = 0.02,
    abs_band: float = 1e-4,
) -> dict[str, np.ndarray]:
    """Every metric per episode, ``(N,)`` arrays (module docstring): ``success`` (boolean,
    within ``success_band`` [m] at the end), ``rms`` and ``rms_steady`` [m], ``settling_time``
    [s] (band ``max(rel_band |step|, abs_band)``, ``abs_band`` [m]), ``overshoot`` (a fraction
    of the step), ``chatter`` (duty per step), ``power`` [W] and ``length`` [steps]."""
    _check_trajectories(tr)
    return {
        "success": success(tr, success_band),
        "rms": rms_error(tr),
        "rms_steady": rms_error(tr, 0.5),
        "settling_time": settling_time(tr, rel_band, abs_band),
        "overshoot": overshoot(tr, abs_band),
        "chatter": chatter(tr),
        "power": mean_power(tr),
        "length": np.asarray(tr.lengths, dtype=float),
    }


#: Summary names, units as reported (mm, s, %, W).
METRIC_NAMES = (
    "success_rate",
    "rms_mm",
    "rms_steady_mm",
    "settling_time_s",
    "settled_fraction",
    "overshoot_pct",
    "chatter",
    "power_w",
)


#: the per-episode metrics :func:`summarize` reads
_PER_EPISODE_KEYS = ("success", "rms", "rms_steady", "settling_time", "overshoot", "chatter", "power")


def summarize(per_episode: dict[str, np.ndarray]) -> dict[str, float]:
    """Scenario figures: success rate, and means over the *successful* episodes of the RMS
    error [mm], steady RMS [mm], settling time [s], overshoot [%], chatter and power [W]
    (over all episodes when none succeeded; ``nan`` where undefined). An episode that never
    settles into the band has no settling time: that mean is over the episodes that settled,
    and ``settled_fraction`` says what share of the episodes averaged that is (a controller
    settling fewer episodes does not look faster for it)."""
    _require("per_episode", per_episode, _PER_EPISODE_KEYS)
    ok = np.asarray(per_episode["success"], dtype=bool)
    sel = ok if ok.any() else np.ones_like(ok)

    def mean(key: str, scale: float = 1.0) -> float:
        x = np.asarray(per_episode[key], dtype=float)[sel]
        x = x[np.isfinite(x)]
        return float(np.mean(x) * scale) if x.size else float("nan")

    return {
        "success_rate": float(ok.mean()) if ok.size else float("nan"),
        "rms_mm": mean("rms", 1e3),
        "rms_steady_mm": mean("rms_steady", 1e3),
        "settling_time_s": mean("settling_time"),
        "settled_fraction": float(np.mean(np.isfinite(np.asarray(per_episode["settling_time"], dtype=float)[sel])))
        if sel.any() else float("nan"),
        "overshoot_pct": mean("overshoot", 100.0),
        "chatter": mean("chatter"),
        "power_w": mean("power"),
        "episodes": int(ok.size),
    }


def success_percent(rate: float) -> str:
    """A success rate as the tables print it, in per cent: whole where it is whole, else one
    decimal rounded down, so that one lost episode in 200 reads 99.5, never 100."""
    if not math.isfinite(rate):
        return "-"
    p = math.floor(1000.0 * rate + 1e-9) / 10.0
    return f"{p:.0f}" if p == int(p) else f"{p:.1f}"


#: per-scenario RMS cap of the suite score [mm] on mls (its travel's half: :func:`rms_cap_mm`),
#: and of a summary that names none
RMS_CAP_MM = 10.0


def rms_cap_mm(z_max: float) -> float:
    """The RMS cap [mm] of a plant of travel ``z_max`` [m]: half the travel (10 mm on mls), an
    error no held ball exceeds for long; the harness puts it in each summary (``rms_cap_mm``)."""
    return 0.5e3 * check_number("z_max", z_max, 0.0, lo_open=True)


def suite_score(summaries: dict[str, dict[str, float]]) -> float:
    """The leaderboard score: ``100 x mean success rate - mean min(RMS [mm], cap)`` over the
    scenarios, ``cap`` the summary's ``rms_cap_mm`` (half the plant's travel: 10 mm on mls;
    :data:`RMS_CAP_MM` where it names none); a non-finite RMS, and a scenario without a single
    success, count as the cap (its RMS is then :func:`summarize`'s over lost episodes, shorter
    the sooner the ball was lost: a controller that slams the ball into the magnet would rank
    above one that lets it fall). Higher is better; success decides, RMS breaks ties."""
    if not isinstance(summaries, dict):
        raise TypeError(f"summaries must be a dict {{scenario: summary}}, got {summaries!r}")
    if not summaries:
        return float("nan")
    for name, summary in summaries.items():
        _require(f"the summary of scenario {name!r}", summary, ("success_rate", "rms_mm"))
    succ = [float(s["success_rate"]) for s in summaries.values()]
    caps = [float(s.get("rms_cap_mm", RMS_CAP_MM)) for s in summaries.values()]
    rms = [min(float(s["rms_mm"]), cap) if np.isfinite(s["rms_mm"]) and float(s["success_rate"]) > 0 else cap
           for s, cap in zip(summaries.values(), caps, strict=True)]
    return 100.0 * float(np.mean(succ)) - float(np.mean(rms))


#: resamples of :func:`score_resamples` and its generator's seed: a board's intervals are the
#: same on every run of the same episodes (and on every shard: each entry draws from this seed alone)
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0


def score_resamples(per_episode: dict[str, dict[str, Any]], caps: dict[str, float] | None = None, *,
                    resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> np.ndarray:
    """``(resamples,)`` bootstrap replicates of :func:`suite_score` over the episodes.

    ``per_episode``: ``{scenario: {"success": (n,) bools, "rms": (n,) [m]}}`` (the harness's
    :func:`episode_metrics`), ``caps``: ``{scenario: rms cap [mm]}`` (:data:`RMS_CAP_MM` where
    absent). Each replicate draws every scenario's ``n`` episodes with replacement (stratified:
    a scenario keeps its count and its weight in the score), takes its success rate and RMS
    over the successes as :func:`summarize` does, and scores them with :func:`suite_score`.
    The indices depend on ``seed`` and the scenarios' counts, in ``per_episode``'s order (one
    generator draws them scenario by scenario): two entries with the same scenarios in the same
    order (the harness's suite order) draw the same episodes, so the difference of their
    replicates is a paired bootstrap of their score difference; :func:`score_difference_interval`
    pairs them by scenario name whatever their order."""
    played = _played("per_episode", per_episode)
    resamples = check_int("resamples", resamples, lo=1)
    return _resampled(played, caps, resamples, check_int("seed", seed, lo=0))


def _played(what: str, per_episode: Any) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{scenario: (success, rms [mm])}`` of :func:`score_resamples`'s ``per_episode``, every
    scenario checked before any draw."""
    if not isinstance(per_episode, dict) or not per_episode:
        raise ValueError(f"{what} must be a non-empty dict {{scenario: per-episode metrics}}, got {per_episode!r}")
    played: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, per in per_episode.items():
        _require(f"the per-episode metrics of scenario {name!r}", per, ("success", "rms"))
        ok, rms = np.asarray(per["success"]), np.asarray(per["rms"], dtype=float) * 1e3
        if ok.dtype.kind != "b" or ok.ndim != 1 or ok.size == 0 or rms.shape != ok.shape:
            raise ValueError(f"scenario {name!r}: success must be an (n,) bool array, n >= 1, and rms one of the same "
                             f"shape, got {ok.dtype} {ok.shape} and {rms.shape}")
        played[name] = ok, rms
    return played


def _resampled(played: dict[str, tuple[np.ndarray, np.ndarray]], caps: dict[str, float] | None,
               resamples: int, seed: int) -> np.ndarray:
    """:func:`score_resamples` of checked episodes (:func:`_played`)."""
    rng = np.random.default_rng(seed)
    caps = caps or {}
    drawn: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, (ok, rms) in played.items():
        rate, mean_rms = np.empty(resamples), np.empty(resamples)
        block = max(1, 2**20 // ok.size)  # resamples drawn at a time: --episodes 10000 would hold 2000 x 10000 indices
        for first in range(0, resamples, block):
            idx = rng.integers(0, ok.size, size=(min(block, resamples - first), ok.size))
            held = ok[idx] & np.isfinite(rms[idx])  # summarize's RMS: the finite ones of the successes
            count = held.sum(axis=1)
            rows = slice(first, first + idx.shape[0])
            rate[rows] = ok[idx].mean(axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                mean_rms[rows] = np.where(count > 0, np.where(held, rms[idx], 0.0).sum(axis=1) / np.maximum(count, 1), np.nan)
        drawn[name] = rate, mean_rms
    return np.array([suite_score({name: {"success_rate": rate[b], "rms_mm": rms[b],
                                         "rms_cap_mm": float(caps.get(name, RMS_CAP_MM))}
                                  for name, (rate, rms) in drawn.items()})
                     for b in range(resamples)])


def _percentiles(scores: np.ndarray, level: float) -> tuple[float, float]:
    """``(low, high)``: the central ``level`` (checked by the callers, before the draws) of the
    bootstrap replicates ``scores``."""
    low, high = np.quantile(scores, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return float(low), float(high)


def score_interval(per_episode: dict[str, dict[str, Any]], caps: dict[str, float] | None = None, *,
                   level: float = 0.95, resamples: int = BOOTSTRAP_RESAMPLES,
                   seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """``(low, high)``: the percentile bootstrap interval at ``level`` (in ``(0, 1)``) of
    :func:`suite_score` over the episodes (:func:`score_resamples`; seeded: the same episodes
    give the same interval). It says how far the score could move on other draws of the same
    scenarios; zero-width where every episode scores alike. Two entries that played the same
    episodes (the leaderboard's) differ by more than their intervals suggest where they win
    and lose on the same draws: overlapping intervals do not make a tie; compare them paired
    (:func:`score_difference_interval`)."""
    level = check_number("level", level, 0.0, 1.0, lo_open=True, hi_open=True)  # before the draws
    return _percentiles(score_resamples(per_episode, caps, resamples=resamples, seed=seed), level)


def score_difference_interval(per_episode: dict[str, dict[str, Any]], reference: dict[str, dict[str, Any]],
                              caps: dict[str, float] | None = None, *, level: float = 0.95,
                              resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """``(low, high)``: the paired percentile bootstrap interval at ``level`` of
    ``suite_score(per_episode) - suite_score(reference)``, two entries' per-episode metrics
    (:func:`score_resamples`'s) on the same episodes: the same scenarios, each with the same
    count, episode ``k`` the same seeded draw for both (the harness's suite). Each replicate
    draws the same episodes for both (one ``seed``): what two entries share, the draw's
    difficulty, cancels, so the interval is as wide as they differ episode by episode; it lies
    above 0 where ``per_episode`` scores better beyond the noise, and is zero-width for an entry
    compared with itself.

    Raises:
        ValueError: the two did not play the same scenarios and counts (no pairing), or
            :func:`score_resamples`'s errors; before any draw.
    """
    mine, ref = _played("per_episode", per_episode), _played("reference", reference)
    counts = {name: ok.size for name, (ok, _) in mine.items()}
    ref_counts = {name: ok.size for name, (ok, _) in ref.items()}
    if counts != ref_counts:
        raise ValueError(f"per_episode and reference must hold the same episodes to be paired (scenario: count), "
                         f"got {counts} and {ref_counts}")
    resamples, seed = check_int("resamples", resamples, lo=1), check_int("seed", seed, lo=0)
    level = check_number("level", level, 0.0, 1.0, lo_open=True, hi_open=True)
    ref = {name: ref[name] for name in mine}  # the draws go scenario by scenario in one order for both
    return _percentiles(_resampled(mine, caps, resamples, seed) - _resampled(ref, caps, resamples, seed), level)


def penalized_rms_mm(summary: dict[str, float], cap: float | None = None) -> float:
    """One scenario's mean RMS gap error [mm] with each episode that is not a success (the
    ball lost, or outside the success band at the end) counted as ``cap``: ``s min(rms, cap)
    + (1 - s) cap`` for success rate ``s`` and :func:`summarize`'s RMS over the successes.
    ``cap`` ``None``: the summary's ``rms_cap_mm`` (half the plant's travel), else
    :data:`RMS_CAP_MM`. Lower is better; the hyperparameter search's objective
    (:mod:`agents.optimize`)."""
    if cap is None:
        cap = summary.get("rms_cap_mm", RMS_CAP_MM) if isinstance(summary, dict) else RMS_CAP_MM
    cap = check_number("cap", cap, 0.0, lo_open=True)
    _require("summary", summary, ("success_rate", "rms_mm"))
    s = float(summary["success_rate"])
    rms = float(summary["rms_mm"])
    if not np.isfinite(s):
        return cap
    held = min(rms, cap) if np.isfinite(rms) else cap
    return s * held + (1.0 - s) * cap

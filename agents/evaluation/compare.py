"""Entries on the suite: the one loop every comparison runs, and ``compare_with_baselines``.

:func:`evaluate_entries` evaluates named entries (anything :func:`.policies.resolve` takes) on
a list of scenarios; an entry that fails records its error and the others go on. The
leaderboard ranks its results; :func:`compare_with_baselines` (train.py's final evaluation)
puts trained models next to ``lqr``, and :func:`comparison_table` / :func:`verdict` say how
they compare: the score difference with its paired bootstrap interval (every entry plays the
same seeded episodes), "beats" only where that interval lies above 0.
"""

from __future__ import annotations

import functools
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from maglev_gym.checks import check_choice, check_int
from maglev_gym.physics.preset_file import preset_digest, same_preset

from .harness import merged_env_kwargs, run_suite
from .metrics import (
    RMS_CAP_MM,
    score_difference_interval,
    score_interval,
    success_percent,
    suite_score,
)
from .policies import PolicyEntry, resolve
from .scenarios import ENV_IDS, Scenario, default_suite, select

__all__ = ["EntryResult", "compare_with_baselines", "comparison_table", "evaluate_entries", "verdict"]


@dataclass
class EntryResult:
    """One entry's figures on the scenarios (or its error).

    Attributes:
        name, kind, source: the entry's (:class:`.policies.PolicyEntry`).
        summaries: ``{scenario: summary}`` (:func:`.metrics.summarize`).
        error: ``"Type: message"`` of what failed, else None.
        seconds: wall time of its evaluation.
        env_overrides: the env keyword arguments it ran with besides each scenario's own.
        entry: the resolved entry (None when it could not be resolved), to run it again.
        trajectories: ``{scenario: Trajectories}`` when asked for.
        per_episode: ``{scenario: {metric: (n,) array}}`` (:func:`.metrics.episode_metrics`),
            episode ``k`` the scenario's ``k``-th seeded draw for every entry.
    """

    name: str
    kind: str
    source: str
    summaries: dict[str, dict[str, float]] = field(default_factory=dict)
    error: str | None = None
    seconds: float = 0.0
    env_overrides: dict[str, Any] = field(default_factory=dict)
    entry: PolicyEntry | None = field(default=None, repr=False)
    trajectories: dict[str, Any] = field(default_factory=dict, repr=False)
    per_episode: dict[str, dict[str, Any]] = field(default_factory=dict, repr=False)

    @property
    def episodes(self) -> int:
        """Episodes over every scenario evaluated (0 for an error)."""
        return int(sum(s.get("episodes", 0) for s in self.summaries.values()))

    @property
    def score(self) -> float:
        """:func:`.metrics.suite_score` of the summaries (NaN for an error)."""
        return suite_score(self.summaries) if self.error is None else float("nan")

    @functools.cached_property  # a bootstrap: the table, the CSV, results.json and the summary line read it
    def score_interval(self) -> tuple[float, float]:
        """The 95 % bootstrap interval of :attr:`score` over the episodes
        (:func:`.metrics.score_interval`, seeded; computed once, on first read, after the
        evaluation); NaNs for an error, or without per-episode metrics (a result built from
        summaries alone)."""
        if self.error is not None or not self.per_episode or set(self.per_episode) != set(self.summaries):
            return float("nan"), float("nan")
        return score_interval(self.per_episode, {k: s.get("rms_cap_mm", RMS_CAP_MM) for k, s in self.summaries.items()})

    @property
    def per_episode_json(self) -> dict[str, dict[str, list]]:
        """``{scenario: {"success": [bool], "rms_mm": [float]}}``, each scenario's episodes in
        their seeded order: what a paired comparison of two entries reads (the leaderboard's
        results.json, :func:`compare_with_baselines`'s result; :func:`verdict`)."""
        return {n: {"success": np.asarray(p["success"], dtype=bool).tolist(),
                    "rms_mm": (np.asarray(p["rms"], dtype=float) * 1e3).tolist()}
                for n, p in self.per_episode.items()}


def evaluate_entries(
    entries: Sequence[tuple[str, Any]],
    suite: list[Scenario],
    *,
    env_overrides: dict | None = None,
    progress: bool = False,
    keep_trajectories: bool = False,
    desc: str = "evaluation",
) -> list[EntryResult]:
    """Every ``(name, spec)`` entry on every scenario of ``suite``, in order.

    ``env_overrides`` go to every scenario's env under the scenario's own arguments (the
    scenario wins a clash; an entry's own ``env_kwargs`` must agree with both). An entry that
    cannot be resolved or fails on a scenario gets its ``error`` and no figures; the loop goes
    on. ``progress``: one bar over entries x scenarios, labelled ``desc``."""
    overrides = dict(env_overrides or {})
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(entries) * len(suite), desc=desc, unit="scenario")
    results = []
    for name, spec in entries:
        t0 = time.perf_counter()
        done: list[Scenario] = []

        def ran_one(scenario: Scenario, done: list[Scenario] = done) -> None:
            done.append(scenario)
            if bar is not None:
                bar.update(1)

        try:
            entry = resolve(spec, name=name)
        except Exception as exc:
            entry = None
            result = EntryResult(name, "?", str(spec), error=f"{type(exc).__name__}: {exc}")
        if entry is not None:
            result = EntryResult(name, entry.kind, entry.source, env_overrides=merged_env_kwargs(overrides, entry.env_kwargs),
                                 entry=entry)
            if bar is not None:
                bar.set_postfix_str(name)
            try:
                ran = run_suite(entry, suite, env_overrides=overrides, progress=ran_one)
                result.summaries = {k: r.summary for k, r in ran.items()}
                result.per_episode = {k: r.per_episode for k, r in ran.items()}
                if keep_trajectories:
                    result.trajectories = {k: r.trajectories for k, r in ran.items()}
            except Exception as exc:
                result.error = f"{type(exc).__name__}: {exc}"
        if bar is not None:  # the scenarios an error left out
            bar.update(len(suite) - len(done))
        result.seconds = time.perf_counter() - t0
        results.append(result)
    if bar is not None:
        bar.close()
    return results


def compare_with_baselines(
    policy: Any,
    *,
    env_id: str | None = None,
    env_kwargs: dict | None = None,
    seed: int | None = None,
    n_episodes: int | None = None,
    scenarios: str | Sequence[str] = "all",
    baselines: tuple[str, ...] = ("lqr",),
    verbose: int = 1,
    progress: bool = False,
) -> dict[str, Any]:
    """Evaluate ``policy`` and the ``baselines`` on the default suite of ``env_kwargs["preset"]``
    in the env ``env_id`` (one of :data:`.scenarios.ENV_IDS`: ``"MagLevTwoCoil-v0"`` runs the
    suite on the two-coil plant). Without a ``preset`` given, the suite is the preset the
    policy's run trained on (its ``args.yml``: a model trained on ``rig.yaml`` is compared on
    ``rig.yaml``), ``mls`` for a policy without a run; without an ``env_id``, the env the run
    trained in (a two-coil model is compared on the two-coil plant), ``MagLev-v0`` without a run.

    ``policy``: anything :func:`.policies.resolve` takes (a model file, a built-in name, a
    callable), or ``{name: that}`` for several. ``env_kwargs`` (e.g. ``obs_mode``) go to every
    scenario's env under the scenario's own arguments; ``scenarios`` picks some of the suite
    (names or a comma-separated string); ``n_episodes`` overrides every scenario's episode
    count (an int >= 1); ``seed`` (an int >= 0, default 2024) the suite's base seed;
    ``baselines`` a tuple of entry names. Returns a JSON-able dict: ``{"env_id",
    "preset", "episodes", "seconds", "baselines", "entries": {name: {"score", "error",
    "scenarios": {scenario: summary}, "per_episode": {scenario: {"success", "rms_mm"}}}}}``
    (``per_episode``: :attr:`EntryResult.per_episode_json`, what :func:`verdict` pairs). A
    failing entry gets its ``error`` instead of figures.
    ``progress``: a bar over entries x scenarios.

    Raises:
        TypeError, ValueError: a bad argument, before anything runs (``env_id`` not one the
            suite runs in, a count that is not a positive int, ``baselines`` a str...).
    """
    _check_comparison_args(env_id, env_kwargs, seed, n_episodes, baselines)
    if isinstance(policy, dict):
        named = [(str(k), v) for k, v in policy.items()]
    else:
        named = [(policy if isinstance(policy, str) else (getattr(policy, "name", None) or "policy"), policy)]
    kw = dict(env_kwargs or {})
    # the runs' args.yml, read once for both defaults (and not at all when both are given)
    runs = _run_args(named) if "preset" not in kw or env_id is None else []
    preset = kw.pop("preset") if "preset" in kw else _run_preset(runs)
    if env_id is None:
        env_id = _run_env(runs)
    base_seed = 2024 if seed is None else seed
    suite = select(default_suite(preset, episodes=n_episodes, seed=base_seed, env_id=env_id), scenarios)
    clash = sorted({name for name, _ in named} & set(baselines))
    if clash:  # the results are keyed by name: the baseline's row would replace the policy's
        raise ValueError(f"policy name(s) {clash} are also baselines {list(baselines)}: name the policy otherwise "
                         "(a dict {name: policy}) or leave that baseline out")
    named += [(b, b) for b in baselines]
    t0 = time.perf_counter()
    results = evaluate_entries(named, suite, env_overrides=kw, progress=progress)
    out = {
        "env_id": env_id,
        "preset": preset,
        "episodes": {sc.name: sc.episodes for sc in suite},
        "seconds": time.perf_counter() - t0,
        "baselines": list(baselines),
        "entries": {str(r.name): {"score": None if r.error else r.score, "error": r.error, "scenarios": r.summaries,
                                  "per_episode": r.per_episode_json}
                    for r in results},
    }
    if verbose:
        print(comparison_table(out))
    return out


def _run_args(named: list[tuple[str, Any]]) -> list[tuple[str, str | os.PathLike, dict]]:
    """``(name, model file, its run's args.yml)`` for the model files among ``named``
    (``(name, policy)``) that have a run folder."""
    from agents.runs import run_args

    found = []
    for name, policy in named:
        if not isinstance(policy, (str, os.PathLike)) or not Path(policy).exists():
            continue  # a built-in's name, a callable, a missing file (its entry's error says so)
        args = run_args(policy)
        if args:  # else a model file without a run folder
            found.append((name, policy, args))
    return found


def _run_preset(runs: list[tuple[str, str | os.PathLike, dict]]) -> str:
    """The preset the ``runs`` (:func:`_run_args`) trained on, from their ``args.yml`` (a
    preset file where it is now, :func:`agents.runs.trained_preset_file`); ``"mls"`` where
    there is no run.

    Raises:
        ValueError: the runs trained on different presets (one suite holds one plant), or on a
            preset file that is gone or edited since.
    """
    from agents.runs import trained_preset_file

    found: dict[str, str] = {}  # preset -> the first entry's name that trained on it
    for name, policy, args in runs:
        given = args.get("env_kwargs")
        recorded = given.get("preset") if isinstance(given, dict) else None
        preset = trained_preset_file(policy, args) or str(recorded or "mls")
        # one plant: one name, or files of one content (two copies of a rig.yaml at two paths)
        if not any(same_preset(preset, seen) or preset_digest(preset) == preset_digest(seen) != "" for seen in found):
            found[preset] = name
    if len(found) > 1:
        raise ValueError(f"the policies' runs trained on different presets ({', '.join(f'{n}: {p}' for p, n in found.items())}): "
                         "compare them on one, env_kwargs={'preset': ...}")
    return next(iter(found), "mls")


def _run_env(runs: list[tuple[str, str | os.PathLike, dict]]) -> str:
    """The env (one of :data:`.scenarios.ENV_IDS`) the ``runs`` (:func:`_run_args`) trained
    in, from their ``args.yml``'s ``env_id``; ``"MagLev-v0"`` where there is no run, or none
    records another env (its entry's error then names the env it acts in).

    Raises:
        ValueError: the runs trained in different envs (one suite runs in one env).
    """
    found: dict[str, str] = {}  # env id -> the first entry's name that trained in it
    for name, _, args in runs:
        env_id = args.get("env_id")
        if env_id in ENV_IDS:
            found.setdefault(env_id, name)
    if len(found) > 1:
        raise ValueError(f"the policies' runs trained in different envs ({', '.join(f'{n}: {e}' for e, n in found.items())}): "
                         "compare them in one, env_id=...")
    return next(iter(found), "MagLev-v0")


def _check_comparison_args(env_id: Any, env_kwargs: Any, seed: Any, n_episodes: Any, baselines: Any) -> None:
    """:func:`compare_with_baselines`'s arguments: an env the suite runs in (another id would
    run the one-coil suite and be reported under its name), counts as ints, the baselines a
    sequence of names (a str would be run letter by letter)."""
    if env_id is not None:
        check_choice("env_id", env_id, ENV_IDS)
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise TypeError(f"env_kwargs must be a dict of env keyword arguments or None, got {env_kwargs!r}")
    if seed is not None:
        check_int("seed", seed, lo=0)
    if n_episodes is not None:
        check_int("n_episodes", n_episodes, lo=1)
    if isinstance(baselines, (str, bytes)) or not isinstance(baselines, Sequence):
        raise TypeError(f"baselines must be a tuple of entry names, e.g. ('lqr',), got {baselines!r}")
    for k, b in enumerate(baselines):
        if not isinstance(b, str):
            raise TypeError(f"baselines[{k}] must be an entry name (a str), got {b!r}")


def _check_result(result: Any) -> None:
    """``result`` shaped as :func:`compare_with_baselines` returns it."""
    if not isinstance(result, dict) or not {"entries", "episodes"} <= set(result):
        raise ValueError(f"expected compare_with_baselines(...)'s result (a dict with 'entries' and 'episodes'), got {result!r}")


#: Fewer episodes than this on the verdict's scenario: its text says they are too few to tell
#: (a trained agent's margin over ``lqr`` is micrometres of RMS: a handful of episodes cannot show it).
MIN_VERDICT_EPISODES = 20


def verdict(result: dict, name: str, reference: str = "lqr", scenario: str = "randomized") -> dict | None:
    """How entry ``name`` of :func:`compare_with_baselines`'s ``result`` compares with
    ``reference`` on ``scenario``: the difference of their scores there (the suite score of that
    scenario, ``100 x success rate - RMS [mm]``, :func:`.metrics.suite_score`) with its paired 95 %
    bootstrap interval (:func:`.metrics.score_difference_interval`: both played the same seeded
    episodes). ``outcome``: ``"beats"`` where the interval lies above 0, ``"loses to"`` where it
    lies below, else ``"ties with"`` (within noise). ``None`` when either was not evaluated
    there. ``episodes``: the scenario's count; below :data:`MIN_VERDICT_EPISODES` the text says so.

    Returns:
        ``{"beats_lqr": bool (beats ``reference``, whichever it is), "outcome", "reference",
        "scenario", "episodes", "score_difference", "score_difference_interval": [low, high],
        "text"}``.

    Raises:
        ValueError: ``result`` is not :func:`compare_with_baselines`'s, or lacks either entry's
            per-episode results on ``scenario`` (``per_episode``: the interval pairs them).
    """
    _check_result(result)
    rows = {k: e["scenarios"].get(scenario) for k, e in result["entries"].items()}
    me, ref = rows.get(name), rows.get(reference)
    if not me or not ref:
        return None
    played = []
    for who in (name, reference):
        per = (result["entries"][who].get("per_episode") or {}).get(scenario)
        if not isinstance(per, dict) or not {"success", "rms_mm"} <= set(per):
            raise ValueError(f"entry {who!r} of the result has no per-episode results on {scenario!r} "
                             "(compare_with_baselines's 'per_episode': {scenario: {'success', 'rms_mm'}}); "
                             f"the verdict's paired interval needs them, got {sorted(per) if isinstance(per, dict) else per!r}")
        played.append({scenario: {"success": np.asarray(per["success"], dtype=bool),
                                  "rms": np.asarray(per["rms_mm"], dtype=float) * 1e-3}})
    caps = {scenario: me.get("rms_cap_mm", RMS_CAP_MM)}
    diff = suite_score({scenario: me}) - suite_score({scenario: ref})
    low, high = score_difference_interval(played[0], played[1], caps)
    outcome = "beats" if low > 0.0 else "loses to" if high < 0.0 else "ties with"
    episodes = int(result["episodes"].get(scenario, 0))
    few = f" ({episodes} episodes: too few to tell)" if episodes < MIN_VERDICT_EPISODES else ""
    noise = " (within noise)" if outcome == "ties with" else ""
    text = (f"{outcome} {reference} on {scenario}{noise}{few}: score difference {diff:+.4f} (95 % {low:+.4f} to {high:+.4f}), "
            f"success {success_percent(me['success_rate'])}% vs {success_percent(ref['success_rate'])}%, "
            f"RMS gap error {me['rms_mm']:.3f} vs {ref['rms_mm']:.3f} mm")
    return {"beats_lqr": outcome == "beats", "outcome": outcome, "reference": reference, "scenario": scenario,
            "episodes": episodes, "score_difference": diff, "score_difference_interval": [low, high], "text": text}


_COLUMNS = (("success_rate", "success", "{}%"), ("rms_mm", "RMS mm", "{:.3f}"),
            ("rms_steady_mm", "steady mm", "{:.3f}"), ("settling_time_s", "settle s", "{:.2f}"),
            ("settled_fraction", "settled", "{:.0%}"),  # the settling time is over these episodes only
            ("chatter", "chatter", "{:.3f}"))


def comparison_table(result: dict) -> str:
    """:func:`compare_with_baselines`'s result as a text table (scenario x entry), then each
    error and each entry's :func:`verdict` against each baseline on ``randomized``."""
    _check_result(result)
    entries = result["entries"]
    scenarios = list(result["episodes"])
    width = max([len("entry")] + [len(n) for n in entries])
    lines = [f"{'scenario':<12} {'entry':<{width}} " + " ".join(f"{h:>9}" for _, h, _ in _COLUMNS)]
    for sc in scenarios:
        for name, row in entries.items():
            summary = row["scenarios"].get(sc)
            if summary is None:
                continue
            cells = []
            for key, _, fmt in _COLUMNS:
                v = summary.get(key)
                shown = success_percent(v) if key == "success_rate" else v
                cells.append(f"{fmt.format(shown):>9}" if v is not None and math.isfinite(v) else f"{'-':>9}")
            lines.append(f"{sc:<12} {name:<{width}} " + " ".join(cells))
    bases = result.get("baselines", ("lqr",))
    for name, row in entries.items():
        if row["error"]:
            lines.append(f"{name}: ERROR {row['error']}")
        elif name not in bases:
            for base in bases:
                v = verdict(result, name, reference=base)
                if v is not None:
                    lines.append(f"{name}: {v['text']}")
    return "\n".join(lines)

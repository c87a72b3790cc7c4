"""Leaderboard: every entry on the scenario suite -> leaderboard.md, leaderboard.csv, plots.

    python -m agents.leaderboard                          # built-ins + every run under logs/
    python -m agents.leaderboard --log-folder logs --out results --preset mls
    python -m agents.leaderboard --entries lqr constant path/to/model.zip --episodes 8
    python -m agents.leaderboard --scenarios hold,steps --no-plots
    python -m agents.leaderboard --suites realistic          # only the realistic set
    python -m agents.leaderboard --env MagLevTwoCoil-v0      # the coupled-coil plant's board

Entries: the built-ins ``lqr``, ``lqr-scheduled``, ``constant``, ``random`` and each trained
model that :func:`agents.runs.find_runs` finds in the log folder (``logs`` when it exists,
unless ``--log-folder`` names another): the run's best model with its wrapper chain rebuilt
(:mod:`agents.loading`); its entry carries the run's observation settings
(:data:`agents.runs.OBSERVATION_ENV_KEYS` from its ``args.yml`` and its preset file's ``env``
section: a ``rig.yaml``'s 10 ms control period on any board), so the model sees the
observation it was trained on, and its name says those unlike the default env's. An entry
that fails (a missing model file, a wrong observation shape, a policy that raises) gets a row
with its error; the others are still evaluated and written. Options are checked before anything runs.

**Score** (higher is better): ``100 x mean success rate - mean RMS error [mm]`` over the
scenarios, each scenario's RMS (over its successful episodes) capped at half the plant's
travel (10 mm on mls), and counted at that cap where the scenario has no success
(``agents.evaluation.metrics.suite_score``). A success counts a hundred times more than a
millimetre of RMS error, so success decides and RMS breaks ties. Each scenario weighs alike,
whatever its episode count. Beside it, its 95 % interval: a seeded bootstrap over each
scenario's episodes (``agents.evaluation.metrics.score_interval``), the same on every run.

Scenario sets (``--suites``, default both): ``default`` (``agents.evaluation.default_suite``)
and ``realistic`` (``realistic_suite``: the rig's effects, docs/effects.md); each set is
ranked in its own table, ``--scenarios`` picks scenarios of either set. ``--env
MagLevTwoCoil-v0`` plays both sets on the two-coil plant (its built-in presets), with the
built-ins and that env's runs (a board ranks one env's runs: the other's observe and act
otherwise).

Outputs in ``--out``: ``leaderboard.md`` (ranked summary table + per-scenario detail),
``leaderboard.csv`` (one row per entry and scenario, the score and its interval's ``score_low`` and
``score_high``, every metric, the scenario's preset (a
preset file's path as given, and ``preset_sha256``, its content's digest), episodes and seed,
the code's version), ``results.json`` (with the code's version and commit and the packages' versions, ``preset_sha256``,
each entry's ``score_interval`` and ``per_episode`` success and RMS, episode ``k`` the same draw for every entry),
``step_response.png`` (every entry on the same reference step, nominal plant) and
``success_vs_deviation.png`` (success rate of the randomised scenario against the width of
the plant randomisation: 0, 10, ... % up to the widest ranges the env accepts, 40 % on mls); the realistic set's tables in
``leaderboard-realistic.md`` and ``.csv`` (and its ``results-realistic.json``). They are
written into a staging folder beside ``--out`` (inside it, hidden, when it exists) and moved
into it when every set is done, so an error or Ctrl-C part way leaves ``--out`` as it was. Entries named with ``--entries`` are
checked first (an unknown name or a missing file is one line, exit status 2); a broken run
found in the log folder is ranked last with its error.

A model is a Stable-Baselines3 ``.zip`` and its statistics a ``vecnormalize.pkl``, both read
with pickle, which runs what the file says: every run under the log folder is loaded, so keep
only runs you trust there (one copied from elsewhere is code you run).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from agents.cli import ArgumentParser, integer, positive_integer
from agents.evaluation import policies, scenarios
from agents.evaluation.compare import EntryResult, evaluate_entries
from agents.evaluation.metrics import METRIC_NAMES, success_percent
from agents.runs import model_file, run_model_file
from agents.serialization import write_json
from maglev_gym.checks import unwritable_reason, user_path
from maglev_gym.envs.config import MagLevConfig
from maglev_gym.outputs import (
    file_figure,
    is_disk_error,
    is_terminal,
    markdown_cell,
    markdown_image,
    write_folder,
)
from maglev_gym.physics.preset_file import preset_digest, same_preset

__all__ = ["discover_entries", "main", "ranked", "write_tables"]

BUILTIN_ORDER = ("lqr", "lqr-scheduled", "constant", "random")
DEVIATIONS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
#: the distance between the base seeds of two scenario sets (a set holds far fewer scenarios)
SUITE_SEED_STRIDE = 1007


# --------------------------------------------------------------------------------- entries
def _entry_key(name: str, spec: Any) -> str:
    """What an entry stands for: the model file it loads (a run folder's as the loader picks it,
    a path with or without ``.zip``), else its built-in name or its entry's name."""
    source = getattr(spec, "source", spec)  # a discovered run's PolicyEntry: its model path
    if isinstance(source, str):
        path = Path(source)
        if path.is_dir():
            try:
                return str(run_model_file(path).resolve())
            except ValueError:
                return str(path.resolve())
        found = model_file(path)
        if found is not None:
            return str(found.resolve())
        if isinstance(spec, str):
            return spec
    return f"entry:{name}"


def _unique_entries(entries: list[tuple[str, Any]]) -> list[tuple[str, Any]]:
    """``entries`` without repeats (the same built-in, or the same model however it is named:
    a file with or without ``.zip``, its run folder, a run found under ``-f`` too; a repeat would
    be evaluated again and ranked twice, and break the merge of CSVs across machines); each
    repeat dropped is said on stderr."""
    seen: set[str] = set()
    out = []
    for name, spec in entries:
        key = _entry_key(name, spec)
        if key in seen:
            print(f"[leaderboard] {name} is listed more than once: evaluated once", file=sys.stderr)
            continue
        seen.add(key)
        out.append((name, spec))
    return out


def distinct_names(entries: list[tuple[str, Any]]) -> list[tuple[str, Any]]:
    """``entries`` with every name once: runs of two log folders named alike (each
    ``ppo/MagLev-v0_1``) get their model's path after the name (the tables, plots and the
    deviation sweep key on names)."""
    import dataclasses

    counts: dict[str, int] = {}
    for name, _ in entries:
        counts[name] = counts.get(name, 0) + 1
    out = []
    for name, spec in entries:
        if counts[name] > 1 and isinstance(spec, policies.PolicyEntry):
            name = f"{name} [{spec.source}]"
            spec = dataclasses.replace(spec, name=name)
        out.append((name, spec))
    return out


def discover_entries(log_folder: str | Path | None, builtins: tuple[str, ...] = BUILTIN_ORDER,
                     preset: str = "mls", env_id: str = "MagLev-v0") -> list[tuple[str, Any]]:
    """``(name, entry)`` for the built-ins and every run of the board's env ``env_id`` in
    ``log_folder`` (a run of the other env observes and acts otherwise, and is left out); a run
    trained on another preset than the board's ``preset`` says so in its name."""
    out: list[tuple[str, Any]] = [(b, b) for b in builtins]
    if log_folder is None or not Path(log_folder).is_dir():
        return out
    from agents.runs import find_runs

    for run in find_runs(log_folder):
        if run.env_id != env_id:
            print(f"[leaderboard] {run.name} left off: a {run.env_id} run (the board ranks {env_id} runs; "
                  f"--env {run.env_id} ranks it)", file=sys.stderr)
            continue
        name = run_entry_name(run, preset)
        out.append((name, policies.sb3_entry(run.model_path, name=name, vecnormalize_path=run.vecnormalize_path)))
    return out


def _plant_note(run: Any, trained_on: str, preset: str) -> list[str]:
    """``["trained on ..."]`` where the run's plant is not the board's: another preset, or, two
    preset files, another content (its args.yml's ``preset_sha256``): the board's file edited
    since, or another rig's; the same content at another path (a moved file) is the same plant."""
    board = preset_digest(preset)
    if run.preset_sha256 and board:
        if run.preset_sha256 == board:
            return []
        return [f"trained on {trained_on}" + (f" as it was, sha256 {run.preset_sha256}" if same_preset(trained_on, preset) else "")]
    return [] if same_preset(trained_on, preset) else [f"trained on {trained_on}"]


def run_entry_name(run: Any, preset: str, model: str | Path | None = None) -> str:
    """A run's name on the board: ``<algo>/<env>_<n>`` (its ``model`` file's name after it when
    that is not the run's chosen one) and what sets it apart: its seed (run numbers follow the
    order runs started in), a residual's base, another preset it was trained on (or the board's
    preset file with another content: edited since), an interrupted training."""
    trained_on = run.preset or MagLevConfig.preset  # args.yml names no preset: the env's default
    # the env settings its entry carries (runs.OBSERVATION_ENV_KEYS, the drive's polarity) where
    # they are not the default's: the board plays it on that env, beside entries on the default one
    defaults = dataclasses.asdict(MagLevConfig())

    def unlike_default(key: str, value: Any) -> bool:
        if isinstance(value, dict):  # a sub-config's fields it gave
            return any(v != defaults[key].get(f) for f, v in value.items())
        return value != defaults.get(key)

    own_env = [f"{key} {value!r}" for key, value in run.observation_env.items() if unlike_default(key, value)]
    notes = ([] if run.seed is None else [f"seed {run.seed}"]) + own_env + (
        [] if run.residual is None else [f"residual on {run.residual}"]) + _plant_note(run, trained_on, preset) + (
        ["training interrupted"] if _interrupted(run.path) else [])
    name = run.name
    if model is not None:
        model, folder = Path(model).resolve(), Path(run.path).resolve()
        if model != Path(run.model_path).resolve():  # its path in the run folder (a checkpoint's too)
            name += f"/{(model.relative_to(folder) if model.is_relative_to(folder) else Path(model.name)).as_posix()}"
    return f"{name} ({', '.join(notes)})" if notes else name


def _interrupted(run_dir: str | Path) -> bool:
    """Whether the run's ``training.json`` says Ctrl-C or kill stopped its training."""
    from agents.runs import run_files

    training = next(run_files(run_dir, "training.json"), None)
    return isinstance(training, dict) and bool(training.get("interrupted"))


def named_entry(entry: str, preset: str, env_id: str = "MagLev-v0") -> tuple[str, Any]:
    """``(name, entry)`` of an ``--entries`` item: a run folder, or a model file in one, named
    as :func:`discover_entries` names the run (not by its path, which differs from machine to
    machine); anything else by itself."""
    from agents.runs import run_at, run_file_paths, run_folder_of

    path = Path(entry)
    found = run_file_paths(path, "args.yml")  # the run folder, the one above (a checkpoint's) or a zoo run's <env_id>/
    if not found:
        return entry, entry
    run = run_at(run_folder_of(found[0]))
    if run is None:
        return entry, entry
    if run.env_id != env_id:
        raise ValueError(f"{entry} is a {run.env_id} run: this board ranks {env_id} runs (--env {run.env_id} ranks it)")
    model = Path(run.model_path) if path.is_dir() else model_file(path)
    if model is None:
        return entry, entry  # not there: the entry's own error says so
    name = run_entry_name(run, preset, model)
    vecnormalize = run.vecnormalize_path if path.is_dir() else None
    return name, policies.sb3_entry(str(model), name=name, vecnormalize_path=vecnormalize)


def ranked(results: list[EntryResult]) -> list[EntryResult]:
    """Sorted by score (best first); entries with errors last, in their given order."""
    ok = [r for r in results if r.error is None]
    bad = [r for r in results if r.error is not None]
    return sorted(ok, key=lambda r: -r.score) + bad


# ---------------------------------------------------------------------------------- output
def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        if not math.isfinite(x):
            return "-"
        return f"{x:.{digits}g}" if abs(x) < 1e4 else f"{x:.0f}"
    return str(x)


def code_version(code: dict[str, Any]) -> str:
    """The CSV's ``code`` cell of :func:`agents.runs.provenance`'s ``code``: the package's
    version, then (in a git checkout) its commit's first 12 digits and ``+changes`` where the
    tree had uncommitted ones, e.g. ``0.1.0 c5f5e2bec227``."""
    commit = code.get("commit")
    return (f"{code['maglev_gym']}" + (f" {commit[:12]}" if commit else "")
            + ("+changes" if commit and code.get("uncommitted_changes") else ""))


def write_tables(results: list[EntryResult], suite: list[scenarios.Scenario], out: Path, *,
                 preset: str, seconds: float | None = None, images: list[str] | None = None,
                 suite_name: str = "default", preset_sha256: str | None = None,
                 env_id: str = "MagLev-v0") -> tuple[Path, Path]:
    """``leaderboard.md``, ``leaderboard.csv`` and ``results.json`` in ``out`` (another
    scenario set than ``default``: ``leaderboard-<set>.md``, ``.csv``, ``results-<set>.json``);
    returns the table files' paths. ``preset_sha256``: the preset file's
    :func:`~maglev_gym.physics.preset_file.preset_digest` as the evaluation read it (``None``:
    the file's now, relative to the current folder)."""
    # the digest of the file the entries played (main takes it before evaluating): the file as it
    # is now may have changed, moved or gone since, and an unreadable one here lost the whole run
    digest = preset_digest(preset) if preset_sha256 is None else preset_sha256
    out.mkdir(parents=True, exist_ok=True)
    rows = ranked(results)
    names = [s.name for s in suite]
    stem = "" if suite_name == "default" else f"-{suite_name}"
    title = "" if suite_name == "default" else f", {suite_name} scenarios"
    lines = [
        f"# Leaderboard: {env_id}, preset `{preset}`{title}",
        "",
        "Score = 100 x mean success rate - mean RMS gap error [mm] (capped at half the travel per scenario, "
        "and at that cap where a scenario has no success), over the scenarios; higher is better. Cells: "
        "success % / RMS error [mm] (over the successful episodes; over all where none succeeded). 95 % interval: the "
        "score's seeded bootstrap over each scenario's episodes (the spread other draws of the scenarios would give; "
        "every entry plays the same draws, so compare two entries paired: results.json's `per_episode`). "
        "Generated by `python -m agents.leaderboard`.",
        "",
        "| rank | entry | episodes | score | 95 % interval | " + " | ".join(names) + " |",
        "|---|---|---|---|---|" + "---|" * len(names),
    ]
    errors = []  # after the table: a blockquote inside it would end it
    for k, r in enumerate(rows, 1):
        if r.error is not None:
            lines.append(f"| - | {markdown_cell(r.name)} | 0 | error | - | " + " | ".join(["-"] * len(names)) + " |")
            errors.append(f"> **{markdown_cell(r.name)}**: {r.error.replace(chr(10), ' ')}")
            continue
        cells = []
        for n in names:
            s = r.summaries.get(n)
            cells.append("-" if s is None else f"{success_percent(s['success_rate'])} / {_fmt(s['rms_mm'])}")
        low, high = r.score_interval
        interval = f"{low:.2f} to {high:.2f}" if math.isfinite(low) else "-"
        lines.append(f"| {k} | {markdown_cell(r.name)} | {r.episodes} | {r.score:.2f} | {interval} | " + " | ".join(cells) + " |")
    for err in errors:
        lines += ["", err]
    lines += ["", "## Scenarios", ""]
    for s in suite:
        lines.append(f"- `{s.name}` ({s.episodes} episodes, seed {s.seed}): {s.description}")
    lines += ["", "## Detail", "",
              "| entry | scenario | success % | RMS mm | steady RMS mm | settling s (settled %) | overshoot % | chatter | power W |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        for n in names:
            s = r.summaries.get(n)
            if s is None:
                continue
            lines.append(
                f"| {markdown_cell(r.name)} | {n} | {success_percent(s['success_rate'])} | {_fmt(s['rms_mm'])} | {_fmt(s['rms_steady_mm'])} | "
                f"{_fmt(s['settling_time_s'])} ({success_percent(s['settled_fraction'])}) | "
                f"{_fmt(s['overshoot_pct'])} | {_fmt(s['chatter'])} | {_fmt(s['power_w'])} |"
            )
    if seconds is not None:
        lines += ["", f"Evaluation time: {seconds:.1f} s."]
    for img in images or []:
        lines += ["", markdown_image(img)]
    (out / f"leaderboard{stem}.md").write_text("\n".join(lines) + "\n", encoding="utf-8")

    from agents.runs import provenance

    made_by = provenance()  # the package version and git commit that made these figures
    with open(out / f"leaderboard{stem}.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        # each row's scenario as played (its env, preset, episodes and seed): what a merge of shards
        # must find equal for the rows to compare (docs/tuning.md)
        seeds = {s.name: s.seed for s in suite}
        # and the code that played it: another commit's physics or metrics give other figures
        # under the same columns, which a merge could not tell apart otherwise
        code = code_version(made_by)
        # a preset file's content (``digest``; its path is as typed: one name on two machines may be two rigs)
        w.writerow(["rank", "entry", "kind", "score", "score_low", "score_high", "scenario", "env", "preset", "preset_sha256",
                    "episodes", "seed", "code", *METRIC_NAMES, "error"])
        for k, r in enumerate(rows, 1):
            if r.error is not None:
                w.writerow(["", r.name, r.kind, "", "", "", "", env_id, preset, digest, 0, "", code,
                            *([""] * len(METRIC_NAMES)), r.error])
                continue
            for n in names:
                s = r.summaries.get(n)
                if s is None:
                    continue
                # the score in full (repr): rounded, close entries of two shards tie, and their merge ranks them
                # in the shards' order, not by score
                w.writerow([k, r.name, r.kind, repr(float(r.score)), *[repr(x) if math.isfinite(x) else "" for x in r.score_interval],
                            n, env_id, preset, digest, s["episodes"], seeds.get(n, ""), code,
                            *[f"{s[m]:.6g}" for m in METRIC_NAMES], ""])

    payload = {
        "env": env_id,
        "preset": preset,
        "preset_sha256": digest,
        "code": made_by,
        "seconds": seconds,
        "scenarios": [dataclasses.asdict(s) for s in suite],
        "entries": [
            {"name": r.name, "kind": r.kind, "source": r.source, "score": r.score, "score_interval": list(r.score_interval),
             "error": r.error, "seconds": r.seconds, "env_overrides": r.env_overrides, "summaries": r.summaries,
             # each scenario's episodes in their seeded order (the k-th is the same draw for every entry):
             # what a paired comparison of two entries reads
             "per_episode": r.per_episode_json}
            for r in rows
        ],
    }
    write_json(out / f"results{stem}.json", payload)
    return out / f"leaderboard{stem}.md", out / f"leaderboard{stem}.csv"


# ----------------------------------------------------------------------------------- plots
def step_scenario(preset: str, env_id: str = "MagLev-v0") -> scenarios.Scenario:
    """One nominal episode of ``env_id``: released at rest at the low gap, reference at the high gap."""
    lo, hi = scenarios.operating_gaps(scenarios.plant_of(preset, env_id), [0.0, 1.0],
                                      gap_range=scenarios.env_defaults(preset, env_id).reference.range)
    return scenarios.Scenario("step-response", 1, 7, {"preset": preset, "randomize": False},
                              references=(float(hi),), initial_gaps=(float(lo),), env_id=env_id)


def working(results: list[EntryResult]) -> list[tuple[str, Any]]:
    """``(name, resolved entry)`` of the entries that ran without an error (for the plots)."""
    return [(r.name, r.entry) for r in results if r.error is None and r.entry is not None]


#: line styles and markers the plots cycle with matplotlib's ten colours: entries whose curves
#: coincide stay visible (a dashed line over a solid one, another marker), and 20 entries differ
#: in colour or style
LINE_STYLES = ("-", "--", "-.", ":")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")


def entry_style(k: int) -> dict[str, Any]:
    """The plot style of the ``k``-th entry: colour ``C{k % 10}``, a line style and a marker
    that change every entry (unique colour and style pairs up to 20 entries), so that two
    entries differ without their colours too (in grey, to a colour-blind reader)."""
    return {"color": f"C{k % 10}", "linestyle": LINE_STYLES[k % len(LINE_STYLES)], "marker": MARKERS[k % len(MARKERS)]}


def plot_step_response(results: list[EntryResult], preset: str, path: Path, progress: bool = False,
                       env_id: str = "MagLev-v0") -> None:
    """Gap against time of every (working) entry on the same step of ``env_id``."""
    sc = step_scenario(preset, env_id)
    fig, ax = file_figure(figsize=(7, 4), dpi=100)
    ref_drawn = False
    for k, r in enumerate(evaluate_entries(working(results), [sc], keep_trajectories=True, progress=progress,
                                           desc="step response")):
        if r.error is not None:
            print(f"[leaderboard] step response of {r.name} failed: {r.error}", file=sys.stderr)
            continue
        tr = r.trajectories[sc.name]
        n = int(tr.lengths[0])
        t = (np.arange(n) + 1) * tr.dt
        if not ref_drawn:
            ax.plot(t, tr.reference[0, :n] * 1e3, "k--", lw=1, label="reference")
            ref_drawn = True
        style = entry_style(k)
        ax.plot(t, tr.gap[0, :n] * 1e3, lw=1.6 if style["linestyle"] == "-" else 1.3, color=style["color"],
                linestyle=style["linestyle"], label=r.name)
    ax.set_xlim(0.0, 1.2)
    ax.invert_yaxis()
    ax.set_xlabel("time [s]")
    ax.set_ylabel("gap [mm] (magnet at the top)")
    ax.set_title(f"Step response, nominal {preset}" + ("" if env_id == "MagLev-v0" else f" ({env_id})"))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path)


def deviation_suite(preset: str, episodes: int, deviations: tuple[float, ...] = DEVIATIONS,
                    seed: int = 99, env_id: str = "MagLev-v0") -> list[scenarios.Scenario]:
    """The randomised scenario of ``env_id`` with the plant ranges at +-each deviation (m, R, E, law)."""
    zmax = float(scenarios.plant_of(preset, env_id).z_max)
    return [scenarios.Scenario(f"randomized-{d:.2f}", episodes, seed,
                               {"preset": preset, "randomize": True, "randomization": scenarios.plant_widths(d)},
                               **scenarios.success_bands(zmax), env_id=env_id)
            for d in deviations]


def deviation_sweep(results: list[EntryResult], preset: str, episodes: int,
                    deviations: tuple[float, ...] = DEVIATIONS, progress: bool = False,
                    env_id: str = "MagLev-v0") -> dict[str, list[float | None]]:
    """Success rate of each (working) entry on :func:`deviation_suite` (None where it failed)."""
    suite = deviation_suite(preset, episodes, deviations, env_id=env_id)
    out: dict[str, list[float | None]] = {}
    for r in evaluate_entries(working(results), suite, progress=progress, desc="deviation sweep"):
        if r.error is not None:
            print(f"[leaderboard] deviation sweep of {r.name} failed: {r.error}", file=sys.stderr)
        out[r.name] = [r.summaries[s.name]["success_rate"] if s.name in r.summaries else None for s in suite]
    return out


def plot_deviation(sweep: dict[str, list[float | None]], path: Path, deviations: tuple[float, ...] = DEVIATIONS,
                   preset: str = "mls", env_id: str = "MagLev-v0") -> None:
    """The deviation sweep as a plot at ``path``: each entry's success rate on ``preset``'s
    plants against the plant deviation (``sweep[name]``, one rate or ``None`` per deviation)."""
    fig, ax = file_figure(figsize=(6, 4), dpi=100)
    for k, (name, rates) in enumerate(sweep.items()):
        ax.plot(np.asarray(deviations) * 100, np.array(rates, dtype=float) * 100, label=name, markersize=5,
                markerfacecolor="none", **entry_style(k))
    ax.set_xlabel("plant randomisation width, \u00b1 [%] (m, R, E, inductance law)")
    ax.set_ylabel("success rate [%]")
    ax.set_ylim(-5, 105)
    ax.set_title(f"Robustness, randomised {preset}" + ("" if env_id == "MagLev-v0" else f" ({env_id})"))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def write_plots(results: list[EntryResult], preset: str, sweep_episodes: int, out: Path,
                progress: bool = False, env_id: str = "MagLev-v0") -> list[str]:
    """``step_response.png``, ``success_vs_deviation.png`` and ``deviation_sweep.json`` in
    ``out``; returns the images written. A failing plot is reported and the tables are still
    written. ``progress``: bars over the runs the plots need."""
    images: list[str] = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        plot_step_response(results, preset, out / "step_response.png", progress, env_id)
        images.append("step_response.png")
        deviations = tuple(d for d in DEVIATIONS if scenarios.accepts_width(preset, d, env_id))
        if len(deviations) < len(DEVIATIONS):
            left = ", ".join(f"+-{d:.0%}" for d in DEVIATIONS if d not in deviations)
            print(f"[leaderboard] deviation sweep: {left} left out (the env refuses ranges whose plants "
                  "cannot hold the lowest reference)", file=sys.stderr)
        sweep = deviation_sweep(results, preset, sweep_episodes, deviations, progress, env_id)
        plot_deviation(sweep, out / "success_vs_deviation.png", deviations, preset=preset, env_id=env_id)
        write_json(out / "deviation_sweep.json", {"deviations": deviations, "success": sweep})
        images.append("success_vs_deviation.png")
    except Exception as exc:
        if is_disk_error(exc):
            raise  # the disk's fault, not the plots': the tables cannot be written either
        traceback.print_exc()
        print("[leaderboard] plots failed; tables are still written", file=sys.stderr)
    return images


# ------------------------------------------------------------------------------------ main


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m agents.leaderboard", description=__doc__.split("\n\n")[0],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--log-folder", "-f", type=user_path, default=None,
                   help="training log folder to search for runs (default: logs, when it exists)")
    p.add_argument("--out", "-o", type=user_path, default="results", help="output folder (default: results)")
    p.add_argument("--episodes", type=positive_integer, default=None,
                   help="episodes per scenario (default: the suite's, 12-100 per scenario); up to 256 they are the "
                        "first of the same draws, above 256 every draw differs (the env's episode pool)")
    p.add_argument("--scenarios", default="all",
                   help=f"comma-separated subset of {', '.join(scenarios.SCENARIO_NAMES + scenarios.REALISTIC_NAMES)}")
    p.add_argument("--suites", default="default,realistic",
                   help=f"comma-separated scenario sets, each ranked in its own table ({', '.join(scenarios.SUITES)})")
    p.add_argument("--preset", default="mls", help="plant preset: a name or a preset file, e.g. rig.yaml (default: mls)")
    p.add_argument("--env", default="MagLev-v0", choices=scenarios.ENV_IDS,
                   help="the env the scenarios play and whose runs are ranked (default: MagLev-v0; MagLevTwoCoil-v0: the "
                        "coupled-coil plant, its built-in presets)")
    p.add_argument("--entries", nargs="+", type=user_path, default=None,
                   help="entries to evaluate instead of the built-ins and logs/'s runs (names, run folders, model "
                        ".zip files or module:factory); with --log-folder given, its runs are added")
    p.add_argument("--seed", type=integer("an integer >= 0", lambda n: n >= 0), default=2024,
                   help="base seed of the suite")
    p.add_argument("--sweep-episodes", type=positive_integer, default=50, help="episodes per width in the deviation sweep")
    p.add_argument("--no-plots", action="store_true", help="skip the plots")
    # a bar redrawn with \r in a log file or a CI log is noise: by default only on a terminal
    p.add_argument("-P", "--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bars on stderr (default: when stderr is a terminal)")
    return p


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.leaderboard`` (module docstring) on ``argv`` (``None``: the command
    line); returns 0 (failed entries are ranked with their error). A bad option exits with
    status 2 and one line on stderr, before anything runs."""
    parser = build_parser()
    args = parser.parse_args(argv)
    from maglev_gym import physics
    from maglev_gym.physics.preset_file import is_preset_path

    digest = ""
    if args.env == "MagLevTwoCoil-v0":
        from maglev_gym.physics.two_coil import two_coil_preset

        try:
            two_coil_preset(args.preset)
        except (ValueError, TypeError) as exc:
            parser.fail(f"--preset: {exc} (--env {args.env})")
    elif is_preset_path(args.preset):
        try:
            physics.preset(args.preset)
            # the file's content as the entries play it: write_tables records this, not the file
            # as it is after the evaluation (edited, moved or removed meanwhile)
            digest = preset_digest(args.preset)
        except (OSError, ValueError, TypeError) as exc:
            parser.fail(f"--preset: {exc}")
    elif args.preset not in physics.preset_names():
        parser.fail(f"--preset: expected one of {', '.join(physics.preset_names())} or a preset file (*.yaml), got {args.preset!r}")
    if not args.scenarios.strip():  # chosen_suites reads it as every scenario: on the command line, a slip
        parser.fail(f"--scenarios: expected scenario names (comma-separated) or 'all', got {args.scenarios!r}")
    try:
        suites = chosen_suites(args.suites, args.scenarios, preset=args.preset, episodes=args.episodes, seed=args.seed,
                               env_id=args.env)
    except ValueError as exc:
        parser.fail(str(exc))
    except MemoryError:  # each scenario's per-episode lists, tiled to --episodes
        parser.fail(f"--episodes: {args.episodes} episodes per scenario do not fit in this machine's memory")
    if args.log_folder is not None and (not args.log_folder.strip() or not Path(args.log_folder).is_dir()):
        parser.fail(f"--log-folder: expected an existing folder of training runs, got {args.log_folder!r}")
    # with --entries, a log folder's runs join only where -f names one: a shard of the
    # leaderboard evaluates its share, not every run of the machine's logs/ again
    log_folder = args.log_folder if args.log_folder is not None else (None if args.entries else "logs")
    out = Path(args.out)
    reason = unwritable_reason(args.out, "folder")
    if reason is not None:
        parser.fail(f"--out: {reason}")

    named = []
    for e in args.entries or ():  # a typo, a missing file, another env's run: one line now, not an ERROR row later
        try:
            policies.resolve(str(e))
            named.append(named_entry(str(e), args.preset, args.env))
        except ValueError as exc:
            parser.fail(f"--entries: {exc}")

    builtins = BUILTIN_ORDER if args.entries is None else ()
    entries = distinct_names(_unique_entries(named + discover_entries(log_folder, builtins, args.preset, args.env)))
    progress = args.progress if args.progress is not None else is_terminal(sys.stderr)
    written = []

    def render(staging: Path) -> None:  # into a staging folder, moved into --out when every set is done
        for name, suite in suites.items():  # each set ranked in its own table
            t0 = time.perf_counter()
            results = evaluate_entries(entries, suite, progress=progress)
            seconds = time.perf_counter() - t0
            # the plots show the default set's entries on the nominal and randomised plants
            images = ([] if args.no_plots or name != "default" else
                      write_plots(results, args.preset, args.sweep_episodes, staging, progress, args.env))
            md, table = write_tables(results, suite, staging, preset=args.preset, seconds=seconds, images=images,
                                     suite_name=name, preset_sha256=digest, env_id=args.env)
            tag = "" if name == "default" else f"[{name}] "
            for r in ranked(results):
                status = (f"score {r.score:7.2f} (95 % {' to '.join(f'{x:.2f}' for x in r.score_interval)})"
                          if r.error is None else f"ERROR {r.error}")
                print(f"{tag}{r.name:30s} {status}  ({r.seconds:.1f} s)")
            written.append(f"wrote {out / md.name} and {out / table.name} ({seconds:.1f} s of evaluation)")

    # the folder shows one run: an earlier run's tables, results and plots that this one did not
    # write (another suite, --no-plots) go
    write_folder(out, render, owned=LEADERBOARD_FILES)
    print("\n".join(written))
    return 0


#: the files a leaderboard folder holds (glob patterns)
LEADERBOARD_FILES = ("leaderboard*.md", "leaderboard*.csv", "results*.json", "step_response.png",
                     "success_vs_deviation.png", "deviation_sweep.json")


def chosen_suites(suite_names: str, scenario_names: str, *, preset: str, episodes: int | None,
                  seed: int, env_id: str = "MagLev-v0") -> dict[str, list[scenarios.Scenario]]:
    """The scenario sets named in ``suite_names`` (comma-separated) on the env ``env_id``, each cut to the scenarios
    named in ``scenario_names`` (``all``: every one; sets left empty are dropped). ``ValueError``
    naming the option for an unknown set or scenario. Each set's seeds start elsewhere
    (``seed + SUITE_SEED_STRIDE k`` for the ``k``-th set of :data:`~agents.evaluation.scenarios.SUITES`: the
    realistic set's ``seed + 1007``), so no two sets play the same episodes."""
    names = [n.strip() for n in suite_names.split(",") if n.strip()]
    unknown = [n for n in names if n not in scenarios.SUITES]
    if unknown or not names:
        raise ValueError(f"--suites: unknown scenario set(s) {unknown}; valid: {list(scenarios.SUITES)}")
    order = list(scenarios.SUITES)
    full = {n: scenarios.SUITES[n](preset, episodes=episodes, seed=seed + SUITE_SEED_STRIDE * order.index(n),
                                   env_id=env_id)
            for n in names}
    if scenario_names in (None, "", "all"):
        return full
    wanted = [x.strip() for x in scenario_names.split(",") if x.strip()]
    known = [s.name for suite in full.values() for s in suite]
    bad = [w for w in wanted if w not in known]
    if bad or not wanted:
        # the suites are whole: a scenario of theirs not in them is one the preset's plant leaves out
        what = (scenarios.missing_scenarios(bad, list(full), preset, where=f"--suites {','.join(full)}", left_out=bad,
                                               env_id=env_id)
                if bad else f"no scenario named in {scenario_names!r}")
        raise ValueError(f"--scenarios: {what}; valid: {known} (or 'all')")
    picked = {n: [s for s in suite if s.name in wanted] for n, suite in full.items()}
    return {n: suite for n, suite in picked.items() if suite}


if __name__ == "__main__":
    from maglev_gym.outputs import run_command

    run_command(main, "[leaderboard]", "--out is as it was")  # the staging folder is gone already

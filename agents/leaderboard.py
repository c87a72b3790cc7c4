"""Leaderboard: every entry on the scenario suite -> leaderboard.md, leaderboard.csv, plots.

    python -m agents.leaderboard                          # built-ins + every run under logs/
    python -m agents.leaderboard --log-folder logs --out results --preset mls
    python -m agents.leaderboard --entries lqr constant path/to/model.zip --episodes 8
    python -m agents.leaderboard --scenarios hold,steps --no-plots
    python -m agents.leaderboard --suites realistic          # only the realistic set

Entries: the built-ins ``lqr``, ``lqr-scheduled``, ``constant``, ``random`` and each trained
model that ``agents.sb3.find_runs`` finds in the log folder (its final model with its
VecNormalize statistics; its entry carries the run's observation settings,
``agents.run_files.OBSERVATION_ENV_KEYS`` from its ``args.yml``, so the model sees the
observation it was trained on). An entry that fails (a missing model file, a wrong
observation shape, a policy that raises) gets a row with its error; the others are still
evaluated and written.

**Score** (higher is better): ``100 x mean success rate - mean RMS error [mm]`` over the
scenarios, each scenario's RMS (over its successful episodes, all episodes when none
succeeded) capped at 10 mm. A success counts a hundred times more than a millimetre of RMS
error, so success decides and RMS breaks ties.

Scenario sets (``--suites``, default both): ``default`` (``agents.evaluation.default_suite``)
and ``realistic`` (``realistic_suite``: the rig's effects, docs/effects.md); each set is
ranked in its own table, ``--scenarios`` picks scenarios of either set.

Outputs in ``--out``: ``leaderboard.md`` (ranked summary table + per-scenario detail),
``leaderboard.csv`` (one row per entry and scenario, every metric), ``results.json``,
``step_response.png`` (every entry on the same reference step, nominal plant) and
``success_vs_deviation.png`` (success rate of the randomised scenario against the width of
the plant randomisation: 0, 10, ..., 60 %); the realistic set's tables in
``leaderboard-realistic.md`` and ``.csv`` (and its ``results-realistic.json``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluation import harness, policies, scenarios
from agents.evaluation.metrics import METRIC_NAMES, suite_score

__all__ = ["EntryResult", "score", "evaluate_entries", "discover_entries", "write_tables", "main"]

BUILTIN_ORDER = ("lqr", "lqr-scheduled", "constant", "random")
DEVIATIONS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)


@dataclass
class EntryResult:
    """One entry's figures on the suite (or its error)."""

    name: str
    kind: str
    source: str
    summaries: dict[str, dict[str, float]] = field(default_factory=dict)
    error: str | None = None
    seconds: float = 0.0
    env_overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def episodes(self) -> int:
        return int(sum(s.get("episodes", 0) for s in self.summaries.values()))

    @property
    def score(self) -> float:
        return score(self.summaries) if self.error is None else float("nan")


def score(summaries: dict[str, dict[str, float]]) -> float:
    """``100 x mean success rate - mean min(RMS mm, 10)`` over the scenarios (module docstring)."""
    return suite_score(summaries)


# --------------------------------------------------------------------------------- entries
def discover_entries(log_folder: str | Path | None, builtins: tuple[str, ...] = BUILTIN_ORDER) -> list[tuple[str, Any, dict]]:
    """``(name, spec, env_overrides)`` for the built-ins and every run in ``log_folder``."""
    out: list[tuple[str, Any, dict]] = [(b, b, {}) for b in builtins]
    if log_folder is None or not Path(log_folder).is_dir():
        return out
    try:
        from agents.sb3 import find_runs
    except Exception as exc:  # SB3 missing: say so, keep the built-ins
        print(f"[leaderboard] cannot look for trained runs ({type(exc).__name__}: {exc})", file=sys.stderr)
        return out
    for run in find_runs(log_folder):
        # run numbers follow the order runs started in, so the seed is named where known
        notes = ([] if run.seed is None else [f"seed {run.seed}"]) + (
            [] if run.residual is None else [f"residual on {run.residual}"])
        name = f"{run.name} ({', '.join(notes)})" if notes else run.name
        entry = policies.sb3_entry(run.model_path, name=name, vecnormalize_path=run.vecnormalize_path)
        out.append((name, entry, {}))  # the entry carries the run's observation settings
    return out


def evaluate_entries(
    entries: list[tuple[str, Any, dict]],
    suite: list[scenarios.Scenario],
    *,
    preset: str | None = None,
    progress: bool = True,
) -> list[EntryResult]:
    """Evaluate every entry on every scenario; a failing entry records its error and the
    loop goes on."""
    results = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(entries) * len(suite), desc="leaderboard", unit="scenario")
    for name, spec, overrides in entries:
        t0 = time.perf_counter()
        try:
            entry = policies.resolve(spec, name=name)
            res = EntryResult(name, entry.kind, entry.source, env_overrides={**overrides, **entry.env_kwargs})
        except Exception as exc:
            res = EntryResult(name, "?", str(spec), error=f"{type(exc).__name__}: {exc}")
            results.append(res)
            if bar is not None:
                bar.update(len(suite))
            continue
        done = 0
        for sc in suite:
            if bar is not None:
                bar.set_postfix_str(f"{name}: {sc.name}")
            try:
                r = harness.run_scenario(entry, sc, preset=preset, env_overrides=overrides)
            except Exception as exc:
                res.error = f"{type(exc).__name__}: {exc}"
                res.summaries = {}
                break
            res.summaries[sc.name] = r.summary
            done += 1
            if bar is not None:
                bar.update(1)
        if bar is not None and done < len(suite):
            bar.update(len(suite) - done)
        res.seconds = time.perf_counter() - t0
        results.append(res)
    if bar is not None:
        bar.close()
    return results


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


def write_tables(results: list[EntryResult], suite: list[scenarios.Scenario], out: Path, *,
                 preset: str, seconds: float | None = None, images: list[str] | None = None,
                 suite_name: str = "default") -> None:
    """``leaderboard.md``, ``leaderboard.csv`` and ``results.json`` in ``out`` (another
    scenario set than ``default``: ``leaderboard-<set>.md``, ``.csv``, ``results-<set>.json``)."""
    out.mkdir(parents=True, exist_ok=True)
    rows = ranked(results)
    names = [s.name for s in suite]
    stem = "" if suite_name == "default" else f"-{suite_name}"
    title = "" if suite_name == "default" else f", {suite_name} scenarios"
    lines = [
        f"# Leaderboard: MagLev-v0, preset `{preset}`{title}",
        "",
        "Score = 100 x mean success rate - mean RMS gap error [mm] (capped at 10 mm per scenario), over "
        "the scenarios; higher is better. Cells: success % / RMS error [mm] (over the successful "
        "episodes). Generated by `python -m agents.leaderboard`.",
        "",
        "| rank | entry | episodes | score | " + " | ".join(names) + " |",
        "|---|---|---|---|" + "---|" * len(names),
    ]
    for k, r in enumerate(rows, 1):
        if r.error is not None:
            err = r.error.replace("|", "\\|").replace("\n", " ")
            lines.append(f"| - | {r.name} | 0 | error | " + " | ".join(["-"] * len(names)) + f" |\n\n> **{r.name}**: {err}\n")
            continue
        cells = []
        for n in names:
            s = r.summaries.get(n)
            cells.append("-" if s is None else f"{100 * s['success_rate']:.0f} / {_fmt(s['rms_mm'])}")
        lines.append(f"| {k} | {r.name} | {r.episodes} | {r.score:.2f} | " + " | ".join(cells) + " |")
    lines += ["", "## Scenarios", ""]
    for s in suite:
        lines.append(f"- `{s.name}` ({s.episodes} episodes, seed {s.seed}): {s.description}")
    lines += ["", "## Detail", "",
              "| entry | scenario | success % | RMS mm | steady RMS mm | settling s | overshoot % | chatter | power W |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        for n in names:
            s = r.summaries.get(n)
            if s is None:
                continue
            lines.append(
                f"| {r.name} | {n} | {100 * s['success_rate']:.0f} | {_fmt(s['rms_mm'])} | {_fmt(s['rms_steady_mm'])} | "
                f"{_fmt(s['settling_time_s'])} | {_fmt(s['overshoot_pct'])} | {_fmt(s['chatter'])} | {_fmt(s['power_w'])} |"
            )
    if seconds is not None:
        lines += ["", f"Evaluation time: {seconds:.1f} s."]
    for img in images or []:
        lines += ["", f"![{img}]({img})"]
    (out / f"leaderboard{stem}.md").write_text("\n".join(lines) + "\n")

    with open(out / f"leaderboard{stem}.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["rank", "entry", "kind", "score", "scenario", "episodes", *METRIC_NAMES, "error"])
        for k, r in enumerate(rows, 1):
            if r.error is not None:
                w.writerow(["", r.name, r.kind, "", "", 0, *([""] * len(METRIC_NAMES)), r.error])
                continue
            for n in names:
                s = r.summaries.get(n)
                if s is None:
                    continue
                w.writerow([k, r.name, r.kind, f"{r.score:.4f}", n, s["episodes"],
                            *[f"{s[m]:.6g}" for m in METRIC_NAMES], ""])

    payload = {
        "preset": preset,
        "seconds": seconds,
        "scenarios": [dataclasses.asdict(s) | {"env_kwargs": _jsonable(s.env_kwargs)} for s in suite],
        "entries": [
            {"name": r.name, "kind": r.kind, "source": r.source, "score": r.score, "error": r.error,
             "seconds": r.seconds, "env_overrides": r.env_overrides, "summaries": r.summaries}
            for r in rows
        ],
    }
    (out / f"results{stem}.json").write_text(json.dumps(_jsonable(payload), indent=2))


def _jsonable(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return _jsonable(dataclasses.asdict(x))
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


# ----------------------------------------------------------------------------------- plots
def step_scenario(preset: str) -> scenarios.Scenario:
    """One nominal episode: released at rest at the low gap, reference at the high gap."""
    from maglev_gym import physics

    lo, hi = scenarios.operating_gaps(physics.preset(preset), [0.0, 1.0])
    return scenarios.Scenario("step-response", 1, 7, {"preset": preset, "randomize": False},
                              references=(float(hi),), initial_gaps=(float(lo),))


def plot_step_response(entries: list[tuple[str, Any, dict]], results: list[EntryResult], preset: str,
                       path: Path) -> None:
    """Gap against time of every (working) entry on the same step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = step_scenario(preset)
    ok = {r.name for r in results if r.error is None}
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    ref_drawn = False
    for name, spec, overrides in entries:
        if name not in ok:
            continue
        try:
            r = harness.run_scenario(policies.resolve(spec, name=name), sc, env_overrides=overrides)
        except Exception as exc:
            print(f"[leaderboard] step response of {name} failed: {exc}", file=sys.stderr)
            continue
        tr = r.trajectories
        n = int(tr.lengths[0])
        t = (np.arange(n) + 1) * tr.dt
        if not ref_drawn:
            ax.plot(t, tr.reference[0, :n] * 1e3, "k--", lw=1, label="reference")
            ref_drawn = True
        ax.plot(t, tr.gap[0, :n] * 1e3, lw=1.3, label=name)
    ax.set_xlim(0.0, 1.2)
    ax.invert_yaxis()
    ax.set_xlabel("time [s]")
    ax.set_ylabel("gap [mm] (magnet at the top)")
    ax.set_title(f"Step response, nominal {preset}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def deviation_sweep(entries: list[tuple[str, Any, dict]], results: list[EntryResult], preset: str,
                    episodes: int, deviations: tuple[float, ...] = DEVIATIONS, seed: int = 99,
                    ) -> dict[str, list[float]]:
    """Success rate of each entry on the randomised scenario with plant ranges +-deviation."""
    ok = {r.name for r in results if r.error is None}
    out: dict[str, list[float]] = {}
    for name, spec, overrides in entries:
        if name not in ok:
            continue
        rates = []
        for d in deviations:
            rand = {"mass": d, "resistance": d, "inductance": d, "supply": d}
            sc = scenarios.Scenario(f"randomized-{d:.2f}", episodes, seed,
                                    {"preset": preset, "randomize": True, "randomization": rand},
                                    success_band=0.025 * _zmax(preset), abs_band=0.005 * _zmax(preset))
            try:
                r = harness.run_scenario(policies.resolve(spec, name=name), sc, env_overrides=overrides)
                rates.append(r.summary["success_rate"])
            except Exception as exc:
                print(f"[leaderboard] deviation sweep of {name} failed: {exc}", file=sys.stderr)
                rates.append(float("nan"))
        out[name] = rates
    return out


def _zmax(preset: str) -> float:
    from maglev_gym import physics

    return float(physics.preset(preset).z_max)


def plot_deviation(sweep: dict[str, list[float]], path: Path, deviations: tuple[float, ...] = DEVIATIONS,
                   preset: str = "mls") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for name, rates in sweep.items():
        ax.plot(np.asarray(deviations) * 100, np.asarray(rates) * 100, "o-", label=name)
    ax.set_xlabel("plant randomisation width +-[%] (m, R, E, inductance law)")
    ax.set_ylabel("success rate [%]")
    ax.set_ylim(-5, 105)
    ax.set_title(f"Robustness, randomised {preset}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# ------------------------------------------------------------------------------------ main
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.leaderboard", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--log-folder", "-f", default="logs", help="training log folder to search for runs (default: logs)")
    p.add_argument("--out", "-o", default="results", help="output folder (default: results)")
    p.add_argument("--episodes", type=int, default=None,
                   help="episodes per scenario (default: the suite's, 12-100 per scenario)")
    p.add_argument("--scenarios", default="all",
                   help=f"comma-separated subset of {', '.join(scenarios.SCENARIO_NAMES + scenarios.REALISTIC_NAMES)}")
    p.add_argument("--suites", default="default,realistic",
                   help=f"comma-separated scenario sets, each ranked in its own table ({', '.join(scenarios.SUITES)})")
    p.add_argument("--preset", default="mls", help="plant preset (default: mls)")
    p.add_argument("--entries", nargs="+", default=None,
                   help="entries to evaluate instead of the built-ins (names or model .zip files); runs in --log-folder are added")
    p.add_argument("--seed", type=int, default=2024, help="base seed of the suite")
    p.add_argument("--sweep-episodes", type=int, default=50, help="episodes per width in the deviation sweep")
    p.add_argument("--no-plots", action="store_true", help="skip the plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    out = Path(args.out)
    try:
        suites = _suites(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    suite = suites.pop("default", [])
    builtins = BUILTIN_ORDER if args.entries is None else ()
    entries = discover_entries(args.log_folder, builtins)
    if args.entries is not None:
        entries = [(str(e), str(e), {}) for e in args.entries] + entries
    for name, other in suites.items():  # the other sets first: their own tables
        t0 = time.perf_counter()
        other_results = evaluate_entries(entries, other, progress=not args.no_progress)
        write_tables(other_results, other, out, preset=args.preset, seconds=time.perf_counter() - t0, suite_name=name)
        for r in ranked(other_results):
            status = f"score {r.score:7.2f}" if r.error is None else f"ERROR {r.error}"
            print(f"[{name}] {r.name:30s} {status}  ({r.seconds:.1f} s)")
        print(f"wrote {out / f'leaderboard-{name}.md'}")
    if not suite:
        return 0
    t0 = time.perf_counter()
    results = evaluate_entries(entries, suite, progress=not args.no_progress)
    seconds = time.perf_counter() - t0
    images = []
    if not args.no_plots:
        try:
            plot_step_response(entries, results, args.preset, out_path(out, "step_response.png"))
            images.append("step_response.png")
            sweep = deviation_sweep(entries, results, args.preset, args.sweep_episodes)
            plot_deviation(sweep, out_path(out, "success_vs_deviation.png"), preset=args.preset)
            (out / "deviation_sweep.json").write_text(json.dumps(_jsonable({"deviations": DEVIATIONS, "success": sweep}), indent=2))
            images.append("success_vs_deviation.png")
        except Exception:
            traceback.print_exc()
            print("[leaderboard] plots failed; tables are still written", file=sys.stderr)
    write_tables(results, suite, out, preset=args.preset, seconds=seconds, images=images)
    for r in ranked(results):
        status = f"score {r.score:7.2f}" if r.error is None else f"ERROR {r.error}"
        print(f"{r.name:30s} {status}  ({r.seconds:.1f} s)")
    print(f"wrote {out / 'leaderboard.md'} and {out / 'leaderboard.csv'} ({seconds:.1f} s of evaluation)")
    return 0


def _suites(args: argparse.Namespace) -> dict[str, list[scenarios.Scenario]]:
    """The chosen scenario sets, each cut to the chosen scenarios (sets left empty dropped);
    ``ValueError`` for an unknown set or scenario."""
    names = [n.strip() for n in args.suites.split(",") if n.strip()]
    unknown = [n for n in names if n not in scenarios.SUITES]
    if unknown:
        raise ValueError(f"unknown scenario set(s) {unknown}; valid: {list(scenarios.SUITES)}")
    full = {n: scenarios.SUITES[n](args.preset, episodes=args.episodes, seed=args.seed if n == "default" else args.seed + 1007)
            for n in names}
    wanted = None if args.scenarios in (None, "", "all") else [x.strip() for x in args.scenarios.split(",") if x.strip()]
    if wanted is None:
        return full
    known = [s.name for suite in full.values() for s in suite]
    bad = [w for w in wanted if w not in known]
    if bad:
        raise ValueError(f"unknown scenario(s) {bad}; valid: {known}")
    picked = {n: scenarios.select(suite, [w for w in wanted if w in {s.name for s in suite}]) for n, suite in full.items()}
    return {n: suite for n, suite in picked.items() if any(s.name in wanted for s in suite)}


def out_path(out: Path, name: str) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    return out / name


if __name__ == "__main__":
    sys.exit(main())

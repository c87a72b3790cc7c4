"""Training quality: SAC and PPO with the shipped hyperparameters over several seeds, each run
evaluated by the harness next to ``lqr``; a table and a learning-curve plot.

    python benchmarks/train_quality.py                         # sac + ppo, seeds 0 1 2, 2 at a time
    python benchmarks/train_quality.py --algos sac --seeds 0 1 2 3
    python benchmarks/train_quality.py --report-only           # aggregate the runs already there

Each run is ``python train.py --algo A --seed S -f LOG_FOLDER`` (default budgets from
``agents/hyperparams/*.yml``), so it writes its own run folder, including ``evaluation.json``
(the harness's comparison with lqr on ``--eval-scenarios``) and ``evaluations.csv`` (the
learning curve: periodic evaluation on the default, randomised env). The leaderboard picks the
runs up with ``python -m agents.leaderboard -f LOG_FOLDER``.
"""

from __future__ import annotations

import argparse
import csv
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.algorithms import ALGOS  # noqa: E402
from agents.cli import ArgumentParser, integer, positive_integer  # noqa: E402
from maglev_gym.checks import unwritable_reason  # noqa: E402


def run_jobs(jobs: list[list[str]], parallel: int, log_dir: Path) -> list[str]:
    """Run the train.py command lines, at most ``parallel`` at a time; returns the failed jobs'
    tags (their output is in ``log_dir``)."""
    failed: list[str] = []
    log_dir.mkdir(parents=True, exist_ok=True)
    pending = list(jobs)
    running: list[tuple[subprocess.Popen, str, float, object]] = []
    while pending or running:
        while pending and len(running) < parallel:
            cmd = pending.pop(0)
            tag = f"{cmd[cmd.index('--algo') + 1]}_seed{cmd[cmd.index('--seed') + 1]}"
            out = open(log_dir / f"{tag}.log", "w", encoding="utf-8")  # noqa: SIM115 - closed when the job ends
            print(f"[train_quality] start {tag}: {shlex.join(cmd)}", flush=True)  # quoted: it runs as copied
            # in this process's folder: the log folder (and any path in the extra arguments) is
            # then the one the table reads, whatever the folder the script was started from
            running.append((subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT), tag,
                            time.perf_counter(), out))
        time.sleep(2)
        for job in list(running):
            proc, tag, t0, out = job
            if proc.poll() is not None:
                out.close()
                running.remove(job)
                print(f"[train_quality] done  {tag}: rc {proc.returncode}, {time.perf_counter() - t0:.0f} s",
                      flush=True)
                if proc.returncode != 0:
                    failed.append(tag)
    return failed


def collect(log_folder: Path, algos: list[str], seeds: list[int], scenario: str,
            reevaluate: bool = False) -> list[dict]:
    """One row per (algo, seed): the latest run of that seed under ``log_folder``."""
    from agents.runs import find_runs

    latest: dict[tuple[str, int], dict] = {}
    for run in find_runs(log_folder):
        path = Path(run.path)
        try:
            args = yaml.safe_load((path / "args.yml").read_text(encoding="utf-8"))
            training = json.loads((path / "training.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        key = (run.algo, int(args["seed"]))
        if run.algo not in algos or key[1] not in seeds or training.get("interrupted"):
            continue
        row = {"algo": run.algo, "seed": key[1], "run": run.name, "steps": training["steps"],
               "wall_s": training["wall_time_s"], "interrupted": training["interrupted"], "path": str(path)}
        ev = json.loads(Path(run.evaluation_path).read_text(encoding="utf-8")) if run.evaluation_path else {}
        if (reevaluate or "chosen" not in ev or scenario not in ev.get("scenarios", {})
                or (ev.get("scenario") == scenario and "outcome" not in ev)):
            # no evaluation, or one from before train.py evaluated the best model or gave its
            # verdict an interval: do it now
            import train

            ev = train.final_evaluation(path, run.env_id, dict(args.get("env_kwargs") or {}),
                                        scenarios=scenario, verbose=0) or {}
        if ev:
            rows = ev["scenarios"].get(scenario, {})
            me, lqr = rows.get(ev["name"]), rows.get("lqr")
            if me and lqr:
                # the verdict train.py gave (agents.evaluation.verdict: the score difference's paired
                # interval); None on a scenario it gave none for
                row.update(success=me["success_rate"], rms_mm=me["rms_mm"], rms_steady_mm=me["rms_steady_mm"],
                           lqr_success=lqr["success_rate"], lqr_rms_mm=lqr["rms_mm"],
                           outcome=ev.get("outcome") if ev.get("scenario") == scenario else None)
        from agents.hyperparameters import Hyperparams
        from agents.runs import run_config

        config = run_config(path)  # in the file's own form: dict(...) text read as the trainer reads it
        row["eval_env_kwargs"] = Hyperparams.from_entry(run.algo, config).eval_env_kwargs if config else {}
        curve = path / "evaluations.csv"
        if curve.is_file():
            with open(curve) as f:
                row["curve"] = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
        if key not in latest or run.run_id > latest[key]["_id"]:
            latest[key] = {**row, "_id": run.run_id}
    return [latest[k] for k in sorted(latest)]


def _ms(x: list[float], fmt: str) -> str:
    x = [v for v in x if v is not None and np.isfinite(v)]
    if not x:
        return "-"
    return (fmt.format(np.mean(x)) + " ± " + fmt.format(np.std(x))) if len(x) > 1 else fmt.format(x[0])


def _beating(rs: list[dict]) -> str:
    """``beats/judged``: of the runs with a verdict on the table's scenario (train.py gives one on
    ``randomized`` only), those that beat lqr; ``-`` where none has one (not "0/n": none was judged)."""
    judged = [r for r in rs if r.get("outcome")]
    return f"{sum(r['outcome'] == 'beats' for r in judged)}/{len(judged)}" if judged else "-"


def report(rows: list[dict], scenario: str) -> str:
    lines = [f"Harness scenario {scenario!r}: each run vs lqr (same episodes)", "",
             "| algo | seed | steps | wall time | success | RMS mm | steady RMS mm | lqr success | lqr RMS mm | vs lqr |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "success" not in r:
            lines.append(f"| {r['algo']} | {r['seed']} | {r['steps']} | {r['wall_s'] / 60:.1f} min | (no evaluation) |||||")
            continue
        lines.append(
            f"| {r['algo']} | {r['seed']} | {r['steps']:,} | {r['wall_s'] / 60:.1f} min | {r['success']:.0%} | "
            f"{r['rms_mm']:.3f} | {r['rms_steady_mm']:.3f} | {r['lqr_success']:.0%} | {r['lqr_rms_mm']:.3f} | "
            f"{r['outcome'] or '-'} |")
    lines += ["", "| algo | seeds | steps | wall time [min] | success | RMS mm | lqr RMS mm | runs beating lqr |",
              "|---|---|---|---|---|---|---|---|"]
    for algo in sorted({r["algo"] for r in rows}):
        rs = [r for r in rows if r["algo"] == algo and "success" in r]
        if not rs:
            continue
        lines.append(
            f"| {algo} | {len(rs)} | {int(np.mean([r['steps'] for r in rs])):,} | "
            f"{_ms([r['wall_s'] / 60 for r in rs], '{:.1f}')} | {_ms([100 * r['success'] for r in rs], '{:.0f}')} % | "
            f"{_ms([r['rms_mm'] for r in rs], '{:.3f}')} | {_ms([r['lqr_rms_mm'] for r in rs], '{:.3f}')} | "
            f"{_beating(rs)} |")
    return "\n".join(lines)


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    algos = sorted({r["algo"] for r in rows if r.get("curve")})
    if not algos:
        return
    fig, axes = plt.subplots(2, len(algos), figsize=(5.5 * len(algos), 6.5), squeeze=False)
    for j, algo in enumerate(algos):
        rs = [r for r in rows if r["algo"] == algo and r.get("curve")]
        for r in rs:
            t = [c["timesteps"] for c in r["curve"]]
            axes[0, j].plot(t, [c["rms_gap_error_mm"] for c in r["curve"]], marker=".", label=f"seed {r['seed']}")
            axes[1, j].plot(t, [100 * c["success_rate"] for c in r["curve"]], marker=".", label=f"seed {r['seed']}")
        # the curves are the run's periodic evaluation env (its eval_env_kwargs), not a harness
        # scenario: no lqr line from another task beside them (the table compares with lqr)
        rms = [c["rms_gap_error_mm"] for r in rs for c in r["curve"] if c["rms_gap_error_mm"] > 0]
        if rms and max(rms) > 10 * min(rms):  # log only where the range spans a decade
            axes[0, j].set_yscale("log")
        kw = {k: v for r in rs for k, v in r.get("eval_env_kwargs", {}).items()}
        env = ", ".join(f"{k}={v}" for k, v in sorted(kw.items())) or "the training env's defaults"
        axes[0, j].set_title(f"{algo.upper()}: periodic evaluation\n({env})", fontsize=9)
        axes[0, j].set_ylabel("RMS gap error [mm]")
        axes[1, j].set_ylabel("success rate [%]")
        axes[1, j].set_xlabel("training steps")
        axes[1, j].set_ylim(-5, 105)
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"[train_quality] learning curves: {path}")


def main(argv=None) -> int:
    ap = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algos", nargs="+", default=["sac", "ppo"], choices=ALGOS, help="algorithms trained")
    ap.add_argument("--seeds", nargs="+", type=integer("an integer in [0, 2**31 - 1]", lambda n: 0 <= n < 2**31),
                    default=[0, 1, 2], help="train.py's --seed of each run (the table finds runs by it)")
    ap.add_argument("-f", "--log-folder", default="logs/quality", help="train.py's log folder of the runs")
    ap.add_argument("--parallel", type=positive_integer, default=2,
                    help="training processes at a time")
    ap.add_argument("--eval-scenarios", default="randomized",
                    help="harness scenarios of each run's final evaluation")
    ap.add_argument("--scenario", default="randomized", help="scenario of the table")
    ap.add_argument("--plot", default=None,
                    help="the learning curves' image (default: learning_curves.png in the log folder)")
    ap.add_argument("--report-only", action="store_true", help="no training: aggregate existing runs")
    ap.add_argument("--reevaluate", action="store_true", help="run the harness evaluation of every run again")
    ap.add_argument("extra", nargs=argparse.REMAINDER, help="after --: more train.py arguments")
    args = ap.parse_args(argv)
    from agents.evaluation import default_suite, select

    try:  # the scenarios are checked before hours of training, not after
        select(default_suite("mls"), args.eval_scenarios)
        select(default_suite("mls"), [args.scenario])
    except ValueError as exc:
        ap.error(str(exc))
    log_folder = Path(args.log_folder)
    plot_path = Path(args.plot) if args.plot is not None else log_folder / "learning_curves.png"
    if args.plot is not None and (reason := unwritable_reason(args.plot, "file")) is not None:
        ap.error(f"--plot: {reason}")  # checked before hours of training
    if not args.report_only and (reason := unwritable_reason(args.log_folder, "folder")) is not None:
        ap.error(f"--log-folder: {reason}")
    if args.report_only and not log_folder.is_dir():
        ap.error(f"--log-folder: --report-only aggregates the runs of an existing folder, got {args.log_folder!r}")
    if not args.report_only:
        extra = [a for a in args.extra if a != "--"]
        jobs = [[sys.executable, str(ROOT / "train.py"), "--algo", algo, "--seed", str(seed), "-f", str(log_folder),
                 "--no-progress", "-v", "0", "--eval-scenarios", args.eval_scenarios, *extra]
                for algo in args.algos for seed in args.seeds]
        failed = run_jobs(jobs, args.parallel, log_folder / "quality_logs")
    else:
        failed = []
    rows = collect(log_folder, args.algos, args.seeds, args.scenario, args.reevaluate)
    print(report(rows, args.scenario))
    plot(rows, plot_path)
    if failed:
        print(f"[train_quality] failed: {', '.join(failed)} (their output: {log_folder / 'quality_logs'})", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""One scenario on several episode sets: how much of a comparison with ``lqr`` is luck.

    python benchmarks/eval_sets.py logs/sac/MagLev-v0_1/best_model.zip logs/ppo/MagLev-v0_1/best_model.zip
    python benchmarks/eval_sets.py lqr path/to/model.zip --scenario randomized --seeds 2026 777 2024 31337

The harness's ``randomized`` scenario is 100 episodes from one seed (2026), so one lost
episode moves the success rate by 1 point and the RMS by several percent. This script plays
the scenario on each of ``--seeds`` (the harness's own seed first) and prints, per entry, the
failures and the RMS gap error of each set, their mean, and the duty chatter (mean |dw|) of
the last set. An entry is anything ``agents.evaluation.policies.resolve`` takes (``lqr``, a
model ``.zip``). ``lqr`` is always evaluated first, as the reference.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.cli import ArgumentParser, integer  # noqa: E402
from agents.evaluation import default_suite, evaluate_entries  # noqa: E402
from agents.evaluation.policies import resolve  # noqa: E402
from agents.evaluation.scenarios import select  # noqa: E402


def main(argv=None) -> int:
    ap = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("entries", nargs="*", help="models (.zip) or built-in names")
    ap.add_argument("--scenario", default="randomized", help="the harness scenario whose episode sets are drawn")
    ap.add_argument("--preset", default="mls", help="the suite's preset")
    ap.add_argument("--seeds", nargs="+", type=integer("an integer >= 0", lambda n: n >= 0), default=None,
                    help="episode-set seeds (default: the scenario's own, then 777 2024 31337)")
    args = ap.parse_args(argv)
    try:  # a typo is one line now, not an ERROR row after the other entries' work
        scenario = select(default_suite(args.preset), [args.scenario])[0]
        for entry in args.entries:
            resolve(entry)
    except (TypeError, ValueError) as exc:
        ap.error(str(exc))
    seeds = args.seeds or [scenario.seed, 777, 2024, 31337]
    entries = ["lqr", *[e for e in args.entries if e != "lqr"]]
    sets = [dataclasses.replace(scenario, name=f"{scenario.name}-{seed}", seed=seed) for seed in seeds]
    print(f"scenario {args.scenario}, {scenario.episodes} episodes per set, seeds {seeds}")
    print(f"{'entry':<48} {'failures per set':<18} {'RMS mm per set':<30} {'mean RMS':>8} {'chatter':>8}")
    for entry in entries:
        [r] = evaluate_entries([(entry, entry)], sets)
        if r.error is not None:
            print(f"{entry[-48:]:<48} ERROR {r.error}", flush=True)
            continue
        runs = [r.summaries[s.name] for s in sets]
        fails = [round((1 - s["success_rate"]) * s["episodes"]) for s in runs]
        rms = [s["rms_mm"] for s in runs]
        print(f"{entry[-48:]:<48} {str(fails):<18} {' '.join(f'{x:.3f}' for x in rms):<30} "
              f"{np.mean(rms):>8.4f} {runs[-1]['chatter']:>8.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

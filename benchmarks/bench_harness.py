"""Time the LQR entries on the whole scenario suite (batched env), cold design caches.

    python benchmarks/bench_harness.py [--preset mls] [--repeat 1]

Prints the seconds per entry and in total, and the env steps per second of the harness
(episodes x steps over wall time). The README's figure comes from this script.
"""

from __future__ import annotations

import time

from agents import lqr
from agents.cli import ArgumentParser, DefaultsHelpFormatter, positive_integer
from agents.evaluation import default_suite, run_suite
from maglev_gym.envs.config import make_config


def main() -> None:
    ap = ArgumentParser(description=__doc__.splitlines()[0], formatter_class=DefaultsHelpFormatter)
    ap.add_argument("--preset", default="mls", help="the suite's preset (a name or a preset file)")
    ap.add_argument("--repeat", type=positive_integer, default=1, help="timings of the suite; the fastest is printed")
    args = ap.parse_args()
    try:
        suite = default_suite(args.preset)
    except (TypeError, ValueError) as exc:
        ap.error(f"--preset: {exc}")
    # each scenario's own episode length, in control periods (the env's config of its settings)
    steps = sum(s.episodes * make_config(**{"preset": args.preset, **s.env_kwargs}).episode_steps for s in suite)
    total = 0.0
    for entry in ("lqr", "lqr-scheduled"):
        best = float("inf")
        for _ in range(args.repeat):
            lqr._DESIGN_CACHE.clear()  # cold: the designs are part of the cost
            t0 = time.perf_counter()
            res = run_suite(entry, suite)
            best = min(best, time.perf_counter() - t0)
        ok = all(r.summary["success_rate"] == 1.0 for r in res.values())
        print(f"{entry:14s} {best:6.2f} s for {len(suite)} scenarios, {sum(s.episodes for s in suite)} episodes "
              f"({steps / best / 1e3:.0f} k member-steps/s), all succeeded: {ok}")
        total += best
    print(f"total          {total:6.2f} s")


if __name__ == "__main__":
    main()

"""How fast each controller removes the measured tracking error after a release.

    python benchmarks/offset_decay.py logs/ppo/MagLev-v0_2/best_model.zip logs/sac/MagLev-v0_1/best_model.zip
    python benchmarks/offset_decay.py --scenario randomized --seed 777 path/to/model.zip

Plays a harness scenario (``randomized`` by default: 100 released balls on randomised plants,
each at rest within 1 mm of its fixed reference) and prints, per entry and time window, the RMS
over episodes of each episode's *mean* error in the window, for

- the measured error, the observation's ``sensor_error`` component (about ``(z - r) / 1 mm``
  at the sensor curve's centre): what a controller's integral action can drive to zero;
- the true gap error ``z - r`` [mm], which keeps the sensor's gain and offset error.

A slowly shrinking measured error is weak integral action: the plant's holding duty differs
from the one the controller starts from, and the controller takes long to find it. The last
column is the spread (std over episodes) of the observation's error integral (``error_integral``)
at the end: the larger it is, the more integral a controller needs for the same correction.
``lqr`` is always evaluated first. An entry is anything ``agents.evaluation.policies.resolve``
takes (``lqr``, a model ``.zip``).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.cli import ArgumentParser, integer  # noqa: E402
from agents.evaluation import default_suite, run_scenario  # noqa: E402
from agents.evaluation.policies import PolicyEntry, resolve  # noqa: E402
from agents.evaluation.scenarios import select  # noqa: E402

#: time windows [s] after the release
WINDOWS = ((0.0, 0.1), (0.1, 0.5), (0.5, 1.5), (1.5, 3.0))


class _Recorder:
    """Passes observations to ``policy`` and keeps two of their components per step."""

    def __init__(self, policy, columns: tuple[int, int]):
        self.policy, self.columns, self.rows = policy, columns, []

    def __call__(self, obs):
        self.rows.append(np.asarray(obs)[:, self.columns].copy())
        return self.policy(obs)

    def reset(self, mask=None):
        reset = getattr(self.policy, "reset", None)
        return reset(mask) if callable(reset) else None


def measure(entry: str, scenario, windows=WINDOWS) -> dict:
    """Window RMS of the per-episode mean measured and true errors, and the integral's spread.

    Only episodes that keep the ball to the end count (a lost ball has no settled error).
    """
    inner = resolve(entry)
    recorders: list[_Recorder] = []

    def build(env, sc):
        names = env.obs_names
        if "sensor_error" not in names:
            raise ValueError(f"{entry}: offset_decay needs obs_mode='sensor' (observation {names})")
        rec = _Recorder(inner.build(env, sc), (names.index("sensor_error"), names.index("error_integral")))
        recorders.append(rec)
        return rec

    # the wrapper keeps the entry's env_kwargs: the observation the model was trained on
    res = run_scenario(PolicyEntry(inner.name, inner.kind, inner.source, build, inner.env_kwargs), scenario)
    tr = res.trajectories
    # the observation after step k is recorded as the input of step k + 1: row k + 1 <-> step k
    obs = np.stack(recorders[0].rows[1:], axis=1)  # (episodes, steps, 2)
    ok = ~tr.terminated
    steps = min(obs.shape[1], tr.gap.shape[1])
    measured = obs[ok, :steps, 0]
    true_mm = (tr.gap[ok, :steps] - tr.reference[ok, :steps]) * 1e3
    out = {"name": inner.name, "episodes": int(ok.sum()), "lost": int((~ok).sum()), "measured": [], "true": []}
    for a, b in windows:
        k0, k1 = int(round(a / tr.dt)), min(steps, int(round(b / tr.dt)))
        for key, x in (("measured", measured), ("true", true_mm)):
            m = x[:, k0:k1].mean(axis=1) if k1 > k0 else np.full(len(x), np.nan)
            out[key].append(float(np.sqrt(np.mean(m**2))) if len(m) else float("nan"))
    out["integral_spread"] = float(np.std(obs[ok, steps - 1, 1])) if ok.any() else float("nan")
    return out


def main(argv=None) -> int:
    ap = ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("entries", nargs="*", help="models (.zip) or built-in names; lqr is always first")
    ap.add_argument("--scenario", default="randomized", help="a harness scenario (default: randomized)")
    ap.add_argument("--seed", type=integer("an integer >= 0", lambda n: n >= 0), default=None, help="the episode set (default: the scenario's)")
    ap.add_argument("--preset", default="mls", help="the suite's preset")
    args = ap.parse_args(argv)
    try:  # a mistake is one line, before any episode runs
        sc = select(default_suite(args.preset), [args.scenario])[0]
        for e in args.entries:
            resolve(e)
    except ValueError as exc:
        ap.error(str(exc))
    if args.seed is not None:
        sc = dataclasses.replace(sc, seed=args.seed)
    entries = ["lqr"] + [e for e in args.entries if e != "lqr"]
    head = " ".join(f"{a:g}-{b:g} s" for a, b in WINDOWS)
    print(f"{args.scenario} (seed {sc.seed}, {sc.episodes} episodes): RMS over episodes of the window-mean error")
    print(f"| entry | lost | measured error, {head} | true error mm, {head} | integral spread |")
    print("|---|---|---|---|---|")
    fmt = " / ".join
    for e in entries:
        r = measure(e, sc)
        print(f"| {r['name']} | {r['lost']} | {fmt(f'{x:.3f}' for x in r['measured'])} | "
              f"{fmt(f'{x:.3f}' for x in r['true'])} | {r['integral_spread']:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

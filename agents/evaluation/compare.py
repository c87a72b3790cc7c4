"""``compare_with_baselines``: a trained policy next to ``lqr`` on the suite (train.py's final step)."""

from __future__ import annotations

import time
from typing import Any

from .harness import run_scenario
from .metrics import suite_score
from .policies import resolve
from .scenarios import default_suite

__all__ = ["compare_with_baselines"]

#: env kwargs that the suite's scenarios set themselves (a command-line value is overridden)
_SUITE_KEYS = ("preset",)


def compare_with_baselines(
    policy: Any,
    *,
    env_id: str = "MagLev-v0",
    env_kwargs: dict | None = None,
    seed: int | None = None,
    n_episodes: int | None = None,
    baselines: tuple[str, ...] = ("lqr",),
    verbose: int = 1,
) -> dict[str, Any]:
    """Evaluate ``policy`` (a callable or anything :func:`.policies.resolve` takes) and the
    ``baselines`` on the default suite of ``env_kwargs["preset"]``.

    ``env_kwargs`` (e.g. ``obs_mode``) go to every scenario's env under the scenario's own
    arguments; ``n_episodes`` overrides every scenario's episode count; ``seed`` (>= 0) the
    suite's base seed. Returns a JSON-able dict: ``{"env_id", "preset", "episodes", "seconds",
    "entries": {name: {"score", "error", "scenarios": {scenario: summary}}}}``. A failing
    entry gets its ``error`` instead of figures.
    """
    kw = dict(env_kwargs or {})
    preset = kw.get("preset", "mls")
    overrides = {k: v for k, v in kw.items() if k not in _SUITE_KEYS}
    base_seed = 2024 if seed is None or seed < 0 else int(seed)
    suite = default_suite(preset, episodes=n_episodes, seed=base_seed)
    t0 = time.perf_counter()
    entries: dict[str, Any] = {}
    for spec in (policy, *baselines):
        name = spec if isinstance(spec, str) else (getattr(spec, "name", None) or "policy")
        row: dict[str, Any] = {"score": None, "error": None, "scenarios": {}}
        try:
            entry = resolve(spec, name=name)
            for sc in suite:
                row["scenarios"][sc.name] = run_scenario(entry, sc, env_overrides=overrides).summary
            row["score"] = suite_score(row["scenarios"])
        except Exception as exc:
            row["error"] = f"{type(exc).__name__}: {exc}"
            row["scenarios"] = {}
        entries[str(name)] = row
    out = {
        "env_id": env_id,
        "preset": preset,
        "episodes": {sc.name: sc.episodes for sc in suite},
        "seconds": time.perf_counter() - t0,
        "entries": entries,
    }
    if verbose:
        names = [sc.name for sc in suite]
        print("success % / RMS mm  " + "  ".join(f"{n:>14s}" for n in names) + "     score")
        for ename, row in entries.items():
            if row["error"]:
                print(f"{ename:20s} ERROR {row['error']}")
                continue
            cells = [f"{100 * row['scenarios'][n]['success_rate']:5.0f} / {row['scenarios'][n]['rms_mm']:6.3f}" for n in names]
            print(f"{ename:20s}" + "  ".join(f"{c:>14s}" for c in cells) + f"  {row['score']:8.2f}")
    return out

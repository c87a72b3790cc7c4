"""Evaluation: the seeded scenario suite, trajectory metrics, the batched-env harness, policies.

>>> from agents.evaluation import default_suite, run_suite
>>> results = run_suite("lqr", default_suite("mls"))          # {scenario: ScenarioResult}
>>> results["hold"].summary["success_rate"]
1.0
"""

from .compare import (
    EntryResult,
    compare_with_baselines,
    comparison_table,
    evaluate_entries,
    verdict,
)
from .harness import PolicyError, ScenarioResult, make_env, run_scenario, run_suite
from .metrics import METRIC_NAMES, Trajectories, episode_metrics, suite_score, summarize
from .policies import BUILTINS, ConstantPolicy, PolicyEntry, RandomPolicy, resolve, sb3_entry
from .scenarios import (
    ENV_IDS,
    REALISTIC_NAMES,
    SCENARIO_NAMES,
    SUITES,
    Scenario,
    default_suite,
    operating_gaps,
    realistic_suite,
    select,
)

__all__ = [
    "BUILTINS",
    "ENV_IDS",
    "METRIC_NAMES",
    "REALISTIC_NAMES",
    "SCENARIO_NAMES",
    "SUITES",
    "ConstantPolicy",
    "EntryResult",
    "PolicyEntry",
    "PolicyError",
    "RandomPolicy",
    "Scenario",
    "ScenarioResult",
    "Trajectories",
    "compare_with_baselines",
    "comparison_table",
    "default_suite",
    "episode_metrics",
    "evaluate_entries",
    "make_env",
    "operating_gaps",
    "realistic_suite",
    "resolve",
    "run_scenario",
    "run_suite",
    "sb3_entry",
    "select",
    "suite_score",
    "summarize",
    "verdict",
]

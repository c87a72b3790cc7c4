"""benchmarks/offset_decay.py: the measured-error windows come from the right observations."""

import dataclasses
import importlib.util
from pathlib import Path

import pytest

from agents.evaluation import default_suite
from agents.evaluation.scenarios import select

_spec = importlib.util.spec_from_file_location(
    "offset_decay", Path(__file__).resolve().parents[1] / "benchmarks" / "offset_decay.py")
offset_decay = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(offset_decay)


def _scenario(**env):
    sc = select(default_suite("mls"), ["randomized"])[0]
    return dataclasses.replace(sc, episodes=12, env_kwargs={**sc.env_kwargs, "episode_seconds": 1.0, **env})


def test_lqr_integral_action_removes_the_measured_error_not_the_sensor_bias():
    r = offset_decay.measure("lqr", _scenario(), windows=((0.0, 0.1), (0.5, 1.0)))
    assert r["lost"] == 0 and r["episodes"] == 12
    first, last = r["measured"]
    # released within 1 mm of the reference: a measured offset at first, none once settled
    assert first > 0.05 and last < 0.01
    # the true error keeps the randomised sensor gain and offset (tens of micrometres)
    assert r["true"][1] > 5 * last
    assert r["integral_spread"] > 0.0


def test_state_observations_are_refused():
    with pytest.raises(ValueError, match="obs_mode='sensor'"):
        offset_decay.measure("lqr", _scenario(obs_mode="state"))

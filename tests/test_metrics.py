"""Metrics on synthetic trajectories with known RMS, settling time, overshoot, chatter, power."""

import math

import numpy as np
import pytest

from agents.evaluation.metrics import Trajectories, episode_metrics, suite_score, summarize

DT = 1e-3
T = 2000
t = (np.arange(T) + 1) * DT  # sample j is at (j + 1) dt


def _tr(gap, ref, **kw):
    gap = np.atleast_2d(gap)
    n = gap.shape[0]
    kw.setdefault("duty", 0.3)
    kw.setdefault("current", 1.0)
    kw.setdefault("lengths", np.full(n, gap.shape[1]))
    kw.setdefault("terminated", np.zeros(n, bool))
    return Trajectories(dt=DT, gap=gap, reference=ref, **kw)


def test_rms_of_a_sine_and_a_constant():
    amp = 2e-4
    ref = 0.008
    sine = ref + amp * np.sin(2 * np.pi * 5 * t)  # whole periods over 2 s
    const = np.full(T, ref + 3e-4)
    m = episode_metrics(_tr(np.stack([sine, const]), ref))
    assert m["rms"][0] == pytest.approx(amp / math.sqrt(2), rel=1e-3)
    assert m["rms"][1] == pytest.approx(3e-4, rel=1e-12)
    assert m["rms_steady"][1] == pytest.approx(3e-4, rel=1e-12)


def test_first_order_step_settling_time_and_no_overshoot():
    z0, r, tau = 0.010, 0.008, 0.05
    gap = r + (z0 - r) * np.exp(-t / tau)
    m = episode_metrics(_tr(gap, r, initial_gap=z0), rel_band=0.02, abs_band=1e-6)
    # 2 % band: exp(-t/tau) = 0.02 at t = tau ln 50
    assert m["settling_time"][0] == pytest.approx(tau * math.log(50), abs=DT)
    assert m["overshoot"][0] == 0.0
    assert m["success"][0]


def test_second_order_overshoot_and_settling_after_a_mid_episode_step():
    zeta, wn = 0.3, 40.0
    j0 = 500
    r0, r1 = 0.006, 0.010
    ref = np.where(np.arange(T) < j0, r0, r1)
    ts = t - j0 * DT  # time since the change (the change happens at time j0 dt)
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    resp = 1 - np.exp(-zeta * wn * ts) * np.sin(wd * ts + phi) / math.sqrt(1 - zeta**2)
    gap = np.where(np.arange(T) < j0, r0, r0 + (r1 - r0) * resp)
    m = episode_metrics(_tr(gap, ref), rel_band=0.05, abs_band=1e-6)
    expected_os = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert m["overshoot"][0] == pytest.approx(expected_os, rel=1e-3)
    # settling time: last time the response leaves the 5 % band, found on a fine grid
    fine = np.arange(0, 1.5, 1e-6)
    env = np.exp(-zeta * wn * fine) * np.abs(np.sin(wd * fine + phi)) / math.sqrt(1 - zeta**2)
    t_exact = fine[np.nonzero(env > 0.05)[0].max()]
    assert m["settling_time"][0] == pytest.approx(t_exact, abs=2 * DT)
    # a step down has its overshoot measured downward
    gap_dn = np.where(np.arange(T) < j0, r1, r1 + (r0 - r1) * resp)
    ref_dn = np.where(np.arange(T) < j0, r1, r0)
    m = episode_metrics(_tr(gap_dn, ref_dn), rel_band=0.05, abs_band=1e-6)
    assert m["overshoot"][0] == pytest.approx(expected_os, rel=1e-3)


def test_never_settling_gives_nan_and_failure_padding_ignored():
    r = 0.008
    gap = np.full((2, T), r)
    gap[0] = r + 2e-3  # stays 2 mm off: outside every band, fails the success band
    gap[1, :1000] = r
    gap[1, 1000:] = 1.0  # padding after the episode ended: must be ignored
    tr = _tr(gap, r, lengths=np.array([T, 1000]), terminated=np.array([False, True]))
    m = episode_metrics(tr, success_band=5e-4)
    assert math.isnan(m["settling_time"][0])
    assert not m["success"][0]
    assert not m["success"][1]  # terminated early
    assert m["rms"][1] == 0.0  # padding ignored
    s = summarize(m)
    assert s["success_rate"] == 0.0
    assert s["episodes"] == 2


def test_chatter_and_power():
    duty = np.tile([0.2, 0.4], T // 2)
    cur = np.full(T, 2.0)
    m = episode_metrics(_tr(np.full(T, 0.008), 0.008, duty=duty, current=cur, power=3.0 * cur**2))
    assert m["chatter"][0] == pytest.approx(0.2)
    assert m["power"][0] == pytest.approx(3.0 * 4.0)
    assert np.isnan(episode_metrics(_tr(np.full(T, 0.008), 0.008, duty=duty, current=cur))["power"][0])  # not recorded
    s = summarize(m)
    assert s["success_rate"] == 1.0
    assert s["rms_mm"] == 0.0
    assert s["power_w"] == pytest.approx(12.0)


def _five(**kw):
    """Trajectories of one 5-sample episode, with ``kw`` replacing its fields."""
    args = {"dt": DT, "gap": np.full((1, 5), 0.008), "reference": 0.008, "duty": 0.3, "current": 1.0,
            "lengths": 5, "terminated": False, **kw}
    return Trajectories(**args)


@pytest.mark.parametrize(("kw", "exc", "match"), [
    ({"lengths": 10}, ValueError, r"lengths must be integers in \[0, 5\].*got 10"),
    ({"lengths": -1}, ValueError, r"lengths must be integers in \[0, 5\].*got -1"),
    ({"lengths": 2.5}, TypeError, r"lengths must be integers"),
    ({"lengths": True}, TypeError, r"lengths must be integers"),
    ({"gap": np.zeros((1, 0)), "lengths": 0}, ValueError, r"gap must be an \(N, T\) array with N, T >= 1"),
    ({"gap": np.zeros((0, 5))}, ValueError, r"gap must be an \(N, T\) array"),
    ({"gap": [["a"] * 5]}, TypeError, "gap must be a real number"),
    ({"reference": [0.008, 0.009]}, ValueError, r"reference of shape \(2,\) does not fit"),
    ({"duty": np.nan}, ValueError, "duty must be finite"),
    ({"duty2": np.nan}, ValueError, "duty2 must be finite"),
    ({"duty2": np.zeros((1, 3))}, ValueError, r"duty2 of shape \(1, 3\) does not fit"),
    ({"dt": 0.0}, ValueError, r"dt must be a finite real number > 0\.0, got 0\.0"),
    ({"dt": -1e-3}, ValueError, "dt must be a finite real number > 0.0"),
    ({"dt": float("nan")}, ValueError, "dt must be a finite real number > 0.0, got nan"),
    ({"dt": "0.001"}, TypeError, "dt must be a finite real number"),
    ({"terminated": "false"}, TypeError, "terminated must be bools"),
    ({"terminated": np.array(["false"])}, TypeError, "terminated must be bools"),
    ({"terminated": 0}, TypeError, "terminated must be bools"),
])
def test_trajectories_refuse_bad_fields(kw, exc, match):
    with pytest.raises(exc, match=match):
        _five(**kw)


@pytest.mark.parametrize(("call", "match"), [
    (lambda: summarize({}), r"per_episode lacks \['success', 'rms'"),
    (lambda: summarize({"success": [True]}), r"per_episode lacks \['rms', 'rms_steady'"),
    (lambda: suite_score({"a": {"success_rate": 1.0}}), r"summary of scenario 'a' lacks \['rms_mm'\]"),
    (lambda: suite_score({"a": {"rms_mm": 1.0}}), r"summary of scenario 'a' lacks \['success_rate'\]"),
])
def test_summaries_name_the_keys_they_lack(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_metric_arguments_are_checked():
    from agents.evaluation import comparison_table, verdict
    from agents.evaluation.metrics import (
        chatter,
        episode_metrics,
        mean_power,
        overshoot,
        penalized_rms_mm,
        rms_error,
        settling_time,
        step_info,
        success,
    )

    n, T = 2, 5
    tr = Trajectories(dt=0.002, gap=np.full((n, T), 0.008), reference=np.full((n, T), 0.008), duty=np.zeros((n, T)),
                      current=np.zeros((n, T)), lengths=np.full(n, T), terminated=np.zeros(n, bool),
                      initial_gap=np.full(n, 0.008), power=np.zeros((n, T)))
    for call, error, message in (
        (lambda: rms_error(tr, 2.0), ValueError, "start_fraction must be"),
        (lambda: settling_time(tr, rel_band=float("nan")), ValueError, "rel_band must be"),
        (lambda: success(tr, float("nan")), ValueError, "band must be"),
        (lambda: episode_metrics({"gap": np.zeros(3)}), TypeError, "the metrics take a Trajectories"),
        (lambda: overshoot(tr, abs_band=-1.0), ValueError, "abs_band must be"),
        *((lambda f=f: f({"gap": np.zeros((1, 3))}), TypeError, "the metrics take a Trajectories")
          for f in (settling_time, overshoot, chatter, mean_power, step_info)),
        (lambda: penalized_rms_mm({"success_rate": 1.0, "rms_mm": 0.1}, cap=-1), ValueError, "cap must be"),
        (lambda: verdict({}, "x"), ValueError, "compare_with_baselines"),
        (lambda: comparison_table({}), ValueError, "compare_with_baselines"),
    ):
        with pytest.raises(error, match=message):
            call()
    assert np.all(rms_error(tr) == 0.0) and np.all(success(tr))


def test_steady_rms_window_starts_at_the_episodes_midpoint_sample():
    """``rms_steady`` covers samples ``floor(L/2) .. L-1``: an error on exactly the first sample
    of that window counts (a 10-sample episode, one 1 mm error at sample 5: sqrt(1/5) mm)."""
    gap = np.full((1, 10), 0.008)
    gap[0, 5] = 0.009
    m = episode_metrics(_tr(gap, 0.008))
    assert m["rms_steady"][0] == pytest.approx(1e-3 / math.sqrt(5), rel=1e-9)
    gap[0, 5], gap[0, 4] = 0.008, 0.009  # the last sample before the window: not counted
    assert episode_metrics(_tr(gap, 0.008))["rms_steady"][0] == 0.0


def test_success_judges_the_final_sample_of_the_episode():
    """Success needs the *last* sample of the episode within the band: a trajectory on the
    reference throughout but 2 mm off at its final sample fails, and one off only at the
    sample before the last succeeds."""
    gap = np.full((2, 10), 0.008)
    gap[0, -1] = 0.010
    gap[1, -2] = 0.010
    m = episode_metrics(_tr(gap, 0.008), success_band=5e-4)
    assert m["success"].tolist() == [False, True]


def test_overshoot_of_a_step_under_the_absolute_band_is_nan():
    """A reference step smaller than ``abs_band`` has no meaningful overshoot fraction: NaN,
    not a (huge) number, so it drops out of the summary's mean."""
    gap = np.full((1, 10), 0.008)
    gap[0, 5] = 0.009
    ref = np.full((1, 10), 0.008)
    ref[0, 5:] = 0.008 + 5e-5  # a 0.05 mm step, under abs_band 0.1 mm
    assert math.isnan(episode_metrics(_tr(gap, ref), abs_band=1e-4)["overshoot"][0])
    # the same trajectory judged with a band below the step: a finite fraction
    assert np.isfinite(episode_metrics(_tr(gap, ref), abs_band=1e-5)["overshoot"][0])


def test_chatter_ignores_the_duty_jump_past_the_episodes_end():
    """Chatter averages ``|dw|`` over the episode's own steps: a 5-sample episode with a flat
    duty has chatter 0 even when the padding after its end jumps to 1."""
    duty = np.zeros((1, 10))
    duty[0, 5:] = 1.0
    m = episode_metrics(_tr(np.full((1, 10), 0.008), 0.008, duty=duty, lengths=np.array([5]),
                            terminated=np.array([True])))
    assert m["chatter"][0] == 0.0


def test_the_rms_cap_is_half_the_plant_s_travel():
    """The score's cap and a lost episode's RMS in the tuning objective: 10 mm on mls's 20 mm,
    50 mm on khalil's 100 mm (where a held ball's RMS over a reference step passes 10 mm, and a
    fixed 10 mm counted it as lost); the harness puts each scenario's cap in its summary."""
    from agents.evaluation import default_suite, select
    from agents.evaluation.harness import run_suite
    from agents.evaluation.metrics import RMS_CAP_MM, penalized_rms_mm, rms_cap_mm, suite_score

    assert rms_cap_mm(0.020) == pytest.approx(RMS_CAP_MM) and rms_cap_mm(0.1) == pytest.approx(50.0)
    held = {"success_rate": 1.0, "rms_mm": 20.0, "rms_cap_mm": 50.0}
    assert penalized_rms_mm(held) == pytest.approx(20.0) and suite_score({"s": held}) == pytest.approx(80.0)
    assert penalized_rms_mm({**held, "success_rate": 0.5}) == pytest.approx(0.5 * 20.0 + 0.5 * 50.0)
    assert penalized_rms_mm({"success_rate": 1.0, "rms_mm": 20.0}) == pytest.approx(RMS_CAP_MM)  # a summary naming none
    [hold] = select(default_suite("khalil", episodes=1), "hold")
    [result] = run_suite(lambda obs: np.full((obs.shape[0], 1), 0.3, np.float32), [hold]).values()
    assert result.summary["rms_cap_mm"] == pytest.approx(50.0)


def test_chatter_of_a_one_step_episode_does_not_depend_on_the_padding():
    """A one-step episode has no duty change to average: its chatter is NaN (undefined, as
    the summaries treat it) whether the batch is recorded one step long or longer; it was 0
    for a one-step recording and NaN for the same episode padded to two."""
    alone = episode_metrics(_tr(np.full((1, 1), 0.008), 0.008, duty=np.array([[0.4]])))
    padded = episode_metrics(_tr(np.full((1, 2), 0.008), 0.008, duty=np.array([[0.4, 0.9]]),
                                 lengths=np.array([1]), terminated=np.array([True])))
    assert math.isnan(padded["chatter"][0])
    assert math.isnan(alone["chatter"][0])


def _episodes(n, lost=0, seed=1, spread=1e-4):
    """Per-episode metrics of ``n`` episodes, the first ``lost`` of them lost, RMS about 0.3 mm."""
    rng = np.random.default_rng(seed)
    return {"success": np.arange(n) >= lost, "rms": 3e-4 + spread * rng.standard_normal(n) ** 2,
            "rms_steady": np.zeros(n), "settling_time": np.zeros(n), "overshoot": np.zeros(n),
            "chatter": np.zeros(n), "power": np.zeros(n)}


def test_the_score_interval_holds_the_score_is_seeded_and_narrows_with_episodes():
    """The leaderboard's score had no uncertainty: 99.74 against 99.65 read as a ranking. Its
    bootstrap interval over the episodes contains the score, is the same for the same seed,
    narrows with more episodes, and has no width where every episode scores alike."""
    from agents.evaluation.metrics import score_interval

    per = {"a": _episodes(16, lost=2), "b": _episodes(12, seed=2)}
    score = suite_score({k: summarize(p) for k, p in per.items()})
    low, high = score_interval(per)
    assert low < score < high and high - low > 1.0  # two lost of 16 move the score by points
    assert score_interval(per) == (low, high) and score_interval(per, seed=1) != (low, high)
    more = {k: {m: np.tile(v, 8) for m, v in p.items()} for k, p in per.items()}  # the same episodes, 8x as many
    assert suite_score({k: summarize(p) for k, p in more.items()}) == pytest.approx(score)
    low8, high8 = score_interval(more)
    assert low8 < score < high8 and high8 - low8 < 0.6 * (high - low)
    alike = {"a": _episodes(16, spread=0.0), "b": {**_episodes(4, lost=4, spread=0.0)}}
    assert score_interval(alike) == pytest.approx((suite_score({k: summarize(p) for k, p in alike.items()}),) * 2)
    assert score_interval({"a": _episodes(1)}) == pytest.approx((100 - 1e3 * _episodes(1)["rms"][0],) * 2)
    # each scenario's cap, as suite_score: a scenario without a success counts at it
    assert score_interval({"a": _episodes(3, lost=3)}, {"a": 2.5}) == (-2.5, -2.5)


def test_score_resamples_of_two_entries_are_paired():
    """Two entries on the same scenarios draw the same episodes: one whose every episode is
    0.01 mm better differs by exactly 0.01 in every resample (its own interval overlaps the other's)."""
    from agents.evaluation.metrics import score_interval, score_resamples

    a = {"a": _episodes(16), "b": _episodes(12, seed=2, spread=3e-4)}
    b = {k: {**p, "rms": p["rms"] - 1e-5} for k, p in a.items()}
    diff = score_resamples(b) - score_resamples(a)
    assert diff == pytest.approx(np.full(diff.shape, 0.01))
    (la, ha), (lb, hb) = score_interval(a), score_interval(b)
    assert la < lb < ha < hb


def test_the_paired_score_difference_interval():
    """The paired interval of two entries' score difference (the verdict's): seeded, holding the
    observed difference, zero-width for an entry against itself, and far narrower than the
    entries' own intervals where they share the episodes' difficulty; two entries that did not
    play the same episodes are refused, before any draw."""
    from agents.evaluation.metrics import score_difference_interval, score_interval

    a = {"a": _episodes(16, lost=1), "b": _episodes(12, seed=2, spread=3e-4)}
    rng = np.random.default_rng(3)
    b = {k: {**p, "rms": p["rms"] - 1e-5 + 2e-6 * rng.standard_normal(p["rms"].size)} for k, p in a.items()}
    observed = suite_score({k: summarize(p) for k, p in b.items()}) - suite_score({k: summarize(p) for k, p in a.items()})
    low, high = score_difference_interval(b, a)
    assert low < observed < high and 0 < low  # b better by 0.01 mm on every episode, give or take 0.002
    assert score_difference_interval(b, a) == (low, high) and score_difference_interval(b, a, seed=1) != (low, high)
    assert score_difference_interval(b, {"b": a["b"], "a": a["a"]}) == (low, high)  # paired by name, not by order
    (la, ha), (lb, hb) = score_interval(a), score_interval(b)
    assert la < lb < ha < hb and high - low < 0.05 * (hb - lb)  # unpaired the two overlap
    assert score_difference_interval(a, a) == (0.0, 0.0)
    assert score_difference_interval(b, a, {"a": 2.5, "b": 2.5}) == score_difference_interval(b, a, {"a": 2.5, "b": 2.5})
    for other, match in (({"a": a["a"]}, r"same episodes to be paired .*\{'a': 16, 'b': 12\} and \{'a': 16\}"),
                         ({**a, "b": _episodes(13)}, r"\{'a': 16, 'b': 13\}"),
                         ({}, "reference must be a non-empty dict")):
        with pytest.raises(ValueError, match=match):
            score_difference_interval(a, other)
    with pytest.raises(ValueError, match="level must be"):
        score_difference_interval(a, a, level=0.0)


@pytest.mark.parametrize("kwargs, per, error, match", [
    ({"resamples": 0}, None, ValueError, "resamples must be an integer >= 1, got 0"),
    ({"seed": -1}, None, ValueError, "seed must be an integer >= 0"),
    ({"level": 1.0}, None, ValueError, "level must be"),
    ({}, {}, ValueError, "per_episode must be a non-empty dict"),
    ({}, {"a": {"success": np.ones(3)}}, ValueError, r"lacks \['rms'\]"),
    ({}, {"a": {"success": np.ones(3), "rms": np.ones(3)}}, ValueError, "success must be an \\(n,\\) bool array"),
    ({}, {"a": {"success": np.ones(3, bool), "rms": np.ones(2)}}, ValueError, "rms one of the same shape"),
])
def test_the_score_interval_refuses_what_it_cannot_draw(kwargs, per, error, match):
    from agents.evaluation.metrics import score_interval

    with pytest.raises(error, match=match):
        score_interval({"a": _episodes(4)} if per is None else per, **kwargs)

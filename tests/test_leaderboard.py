"""Leaderboard: tables and plots are written, a bad entry is an error row, the rest survive."""

import csv
import json

import gymnasium as gym
import pytest

from agents import leaderboard


@pytest.fixture
def log_folder(tmp_path):
    logs = tmp_path / "logs"
    # a run whose model file is garbage
    bad = logs / "sac" / "MagLev-v0_1"
    bad.mkdir(parents=True)
    (bad / "MagLev-v0.zip").write_text("not a zip")
    # a real SB3 model with the wrong observation shape (Pendulum: 3 values, MagLev: 7)
    from stable_baselines3 import PPO

    wrong = logs / "ppo" / "MagLev-v0_2"
    wrong.mkdir(parents=True)
    model = PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=64, batch_size=32, device="cpu")
    model.save(wrong / "MagLev-v0.zip")
    # trained with a slower error integral (its args.yml): the entry carries that setting
    (wrong / "args.yml").write_text("algo: ppo\nenv_kwargs:\n  integral_time: 0.05\n  episode_seconds: 1.0\n")
    return logs


def test_bad_entries_are_error_rows_and_the_rest_is_written(tmp_path, log_folder):
    out = tmp_path / "results"
    rc = leaderboard.main([
        "--log-folder", str(log_folder), "--out", str(out), "--scenarios", "hold,steps",
        "--episodes", "3", "--entries", "lqr", "constant", str(tmp_path / "missing.zip"),
        "--no-plots", "--no-progress",
    ])
    assert rc == 0
    md = (out / "leaderboard.md").read_text()
    rows = list(csv.DictReader(open(out / "leaderboard.csv")))
    by_entry = {}
    for r in rows:
        by_entry.setdefault(r["entry"], []).append(r)
    # the working entries: one row per scenario, lqr ranked first
    assert [r["scenario"] for r in by_entry["lqr"]] == ["hold", "steps"]
    assert all(float(r["success_rate"]) == 1.0 for r in by_entry["lqr"])
    assert by_entry["lqr"][0]["rank"] == "1" and by_entry["constant"][0]["rank"] == "2"
    # the bad ones: an error each, named
    assert "model file not found" in by_entry[str(tmp_path / "missing.zip")][0]["error"]
    assert by_entry["sac/MagLev-v0_1"][0]["error"]
    assert "shape" in by_entry["ppo/MagLev-v0_2"][0]["error"]
    for name in ("lqr", "constant", "sac/MagLev-v0_1", "ppo/MagLev-v0_2"):
        assert name in md
    assert "| 1 | lqr |" in md
    # results.json names the env settings each entry ran with: the run's observation keys only
    entries = {e["name"]: e for e in json.loads((out / "results.json").read_text())["entries"]}
    assert entries["ppo/MagLev-v0_2"]["env_overrides"] == {"integral_time": 0.05}
    assert entries["lqr"]["env_overrides"] == {}


def test_plots_and_score(tmp_path):
    out = tmp_path / "results"
    rc = leaderboard.main([
        "--log-folder", str(tmp_path / "none"), "--out", str(out), "--scenarios", "hold",
        "--episodes", "2", "--entries", "lqr", "--sweep-episodes", "3", "--no-progress",
    ])
    assert rc == 0
    for f in ("leaderboard.md", "leaderboard.csv", "results.json", "step_response.png", "success_vs_deviation.png"):
        assert (out / f).stat().st_size > 0, f
    assert (out / "step_response.png").read_bytes()[:4] == b"\x89PNG"
    s = {"a": {"success_rate": 1.0, "rms_mm": 0.5}, "b": {"success_rate": 0.5, "rms_mm": float("nan")}}
    assert leaderboard.score(s) == pytest.approx(100 * 0.75 - (0.5 + 10.0) / 2)


def test_unknown_scenario_is_a_usage_error(tmp_path, capsys):
    assert leaderboard.main(["--scenarios", "nope", "--out", str(tmp_path), "--no-progress"]) == 2
    assert "unknown scenario" in capsys.readouterr().err


def test_the_realistic_set_is_ranked_in_its_own_table(tmp_path):
    out = tmp_path / "results"
    rc = leaderboard.main([
        "--log-folder", str(tmp_path / "none"), "--out", str(out), "--suites", "default,realistic",
        "--scenarios", "hold,warm-coil", "--episodes", "1", "--entries", "lqr", "--no-plots", "--no-progress",
    ])
    assert rc == 0
    md = (out / "leaderboard-realistic.md").read_text()
    assert "realistic scenarios" in md and "| 1 | lqr |" in md and "warm-coil" in md and "| hold" not in md
    rows = list(csv.DictReader(open(out / "leaderboard-realistic.csv")))
    assert [r["scenario"] for r in rows] == ["warm-coil"] and float(rows[0]["success_rate"]) == 1.0
    assert [r["scenario"] for r in csv.DictReader(open(out / "leaderboard.csv"))] == ["hold"]
    assert leaderboard.main(["--suites", "nope", "--out", str(tmp_path), "--no-progress"]) == 2

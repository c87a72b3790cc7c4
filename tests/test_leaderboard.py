"""Leaderboard: tables and plots are written, a bad entry is an error row, the rest survive,
options are checked before anything runs, results.json is strict JSON."""

import csv
import json
from pathlib import Path

import gymnasium as gym
import pytest
import yaml

from agents import leaderboard
from agents.evaluation.metrics import suite_score
from agents.runs import provenance


def _strict_json(path):
    def refuse(token):
        raise ValueError(f"{path.name} holds {token}, which is not JSON")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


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
        "--episodes", "3", "--entries", "lqr", "constant",
        "--no-plots", "--no-progress",
    ])
    assert rc == 0
    PPO_2 = "ppo/MagLev-v0_2 (integral_time 0.05)"  # noqa: N806  (its env setting, named: not the default's 0.2)
    md = (out / "leaderboard.md").read_text(encoding="utf-8")
    rows = list(csv.DictReader(open(out / "leaderboard.csv")))
    by_entry = {}
    for r in rows:
        by_entry.setdefault(r["entry"], []).append(r)
    # the working entries: one row per scenario, lqr ranked first
    assert [r["scenario"] for r in by_entry["lqr"]] == ["hold", "steps"]
    assert all(float(r["success_rate"]) == 1.0 for r in by_entry["lqr"])
    assert by_entry["lqr"][0]["rank"] == "1" and by_entry["constant"][0]["rank"] == "2"
    # the bad runs found in the log folder: an error each, named
    assert by_entry["sac/MagLev-v0_1"][0]["error"]
    assert "shape" in by_entry[PPO_2][0]["error"]
    for name in ("lqr", "constant", "sac/MagLev-v0_1", PPO_2):
        assert name in md
    assert "| 1 | lqr |" in md
    # results.json names the env settings each entry ran with: the run's observation keys only;
    # it is strict JSON (constant never settles: its settling time is null, and an error row's score)
    entries = {e["name"]: e for e in _strict_json(out / "results.json")["entries"]}
    assert _strict_json(out / "results.json")["code"]["maglev_gym"]  # what code made the figures
    assert entries[PPO_2]["env_overrides"] == {"integral_time": 0.05}
    assert entries["lqr"]["env_overrides"] == {}
    assert entries["constant"]["summaries"]["steps"]["settling_time_s"] is None
    assert entries[PPO_2]["score"] is None
    # the model named without .zip (SB3's convention) is the same entry: its run's settings come along
    (out / "step_response.png").write_bytes(b"an earlier run's plot")
    (out / "mine.txt").write_text("kept")
    assert leaderboard.main(["--out", str(out), "--scenarios", "hold", "--episodes", "2", "--no-plots", "--no-progress",
                             "--entries", str(log_folder / "ppo" / "MagLev-v0_2" / "MagLev-v0")]) == 0
    [entry] = _strict_json(out / "results.json")["entries"]
    assert entry["env_overrides"] == {"integral_time": 0.05}
    # a rerun into the folder shows that run alone: the earlier run's plot is gone, other files stay
    assert not (out / "step_response.png").exists() and (out / "mine.txt").read_text(encoding="utf-8") == "kept"


def test_progress_bars_only_on_a_terminal_unless_asked(tmp_path, capsys):
    # piped or in a log file (stderr no terminal), tqdm's \r-redrawn bars are noise: off by
    # default there, as train.py's -P; -P/--progress asks for them, --no-progress turns them off
    argv = ["--out", str(tmp_path / "out"), "--scenarios", "hold", "--episodes", "1", "--entries", "lqr",
            "--suites", "default", "--no-plots"]
    assert leaderboard.main(argv) == 0
    assert "scenario/s" not in capsys.readouterr().err
    assert leaderboard.main([*argv, "-P"]) == 0
    assert "evaluation: 100%" in capsys.readouterr().err
    assert leaderboard.main([*argv, "--no-progress"]) == 0
    assert "scenario/s" not in capsys.readouterr().err


def test_plots_and_score(tmp_path):
    out = tmp_path / "results"
    (tmp_path / "none").mkdir()  # a log folder without runs
    rc = leaderboard.main([
        "--log-folder", str(tmp_path / "none"), "--out", str(out), "--scenarios", "hold",
        "--episodes", "2", "--entries", "lqr", "--sweep-episodes", "3", "--no-progress",
    ])
    assert rc == 0
    for f in ("leaderboard.md", "leaderboard.csv", "results.json", "step_response.png", "success_vs_deviation.png"):
        assert (out / f).stat().st_size > 0, f
    assert (out / "step_response.png").read_bytes()[:4] == b"\x89PNG"
    s = {"a": {"success_rate": 1.0, "rms_mm": 0.5}, "b": {"success_rate": 0.5, "rms_mm": float("nan")}}
    assert suite_score(s) == pytest.approx(100 * 0.75 - (0.5 + 10.0) / 2)
    # a scenario without a success counts at the cap, whatever the RMS of its lost episodes
    # (shorter the sooner the ball is lost: slamming it into the magnet ranked above letting it fall)
    slammed, dropped = {"success_rate": 0.0, "rms_mm": 3.7}, {"success_rate": 0.0, "rms_mm": 5.3}
    assert suite_score({"a": slammed}) == suite_score({"a": dropped}) == pytest.approx(-10.0)
    sweep = _strict_json(out / "deviation_sweep.json")
    # the sweep covers the ranges the env accepts (+-50 % draws mls plants no duty <= 1 holds)
    assert sweep["deviations"] == [0.0, 0.1, 0.2, 0.3, 0.4]
    assert len(sweep["success"]["lqr"]) == 5 and None not in sweep["success"]["lqr"]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--scenarios", "nope"], "--scenarios: unknown scenario(s) ['nope']"),
        (["--scenarios", ","], "--scenarios: no scenario named in ','"),
        # a set's scenario that is not played was called unknown, as a typo is
        (["--preset", "textbook", "--scenarios", "eddy-lag"],
         "--scenarios: 'eddy-lag' is not played on preset 'textbook' (its plant's model does not carry the effect)"),
        # the two-coil plant's mls leaves out what MagLev-v0's mls plays: "on preset 'mls'" named the wrong plant
        (["--env", "MagLevTwoCoil-v0", "--scenarios", "eddy-lag"],
         "--scenarios: 'eddy-lag' is not played on MagLevTwoCoil-v0's preset 'mls' (its plant's model does not carry"),
        (["--suites", "default", "--scenarios", "rig,nope"],
         "--scenarios: unknown scenario(s) ['nope']; 'rig' is in the realistic set, not in --suites default; valid: ['hold'"),
        (["--suites", "nope"], "--suites: unknown scenario set(s) ['nope']"),
        (["--episodes", "0"], "argument --episodes: expected a positive integer, got 0"),
        (["--episodes", "-2"], "got -2"),
        (["--sweep-episodes", "0"], "argument --sweep-episodes: expected a positive integer, got 0"),
        (["--seed", "-1"], "argument --seed: expected an integer >= 0, got -1"),
        (["--preset", "nope"], "--preset: expected one of mls, textbook, khalil, hafner or a preset file (*.yaml), got 'nope'"),
        (["--preset", "/no/such/rig.yaml"], "--preset: "),
        (["--log-folder", "/no/such/logs"], "--log-folder: expected an existing folder of training runs, got '/no/such/logs'"),
        # a CLI fuzz pass (cli27): an empty --scenarios ran every scenario; tracebacks: numpy's
        # MemoryError tiling a scenario's lists, pathlib's OSError on a name no file system takes
        (["--scenarios", ""], "--scenarios: expected scenario names (comma-separated) or 'all', got ''"),
        (["--episodes", str(10**14), "--entries", "lqr"],
         f"--episodes: {10**14} episodes per scenario do not fit in this machine's memory"),
        (["--entries", "x" * 300], "argument --entries: 'xxxxx"),
        (["--entries", "x" * 300], "...(300 characters)' cannot name a file or folder: a name in it is 300 bytes"),
        (["--entries", "a/" * 3000], "cannot name a file or folder: File name too long"),
    ],
)
def test_bad_options_are_one_line_errors_before_anything_runs(tmp_path, capsys, monkeypatch, argv, message):
    def no_evaluation(*args, **kwargs):
        raise AssertionError("evaluated before the options were checked")

    monkeypatch.setattr(leaderboard, "evaluate_entries", no_evaluation)
    out = tmp_path / "results"
    with pytest.raises(SystemExit) as exc:
        leaderboard.main([*argv, "--out", str(out), "--no-progress"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("python -m agents.leaderboard: error: ") and err.count("\n") == 1, err
    assert message in err
    assert not out.exists()


def test_an_out_path_that_is_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "afile").write_text("")
    with pytest.raises(SystemExit) as exc:
        leaderboard.main(["--out", str(tmp_path / "afile"), "--no-progress"])
    assert exc.value.code == 2
    assert "--out: expected a folder" in capsys.readouterr().err


def test_the_realistic_set_is_ranked_in_its_own_table(tmp_path):
    out = tmp_path / "results"
    (tmp_path / "none").mkdir()
    rc = leaderboard.main([
        "--log-folder", str(tmp_path / "none"), "--out", str(out), "--suites", "default,realistic",
        "--scenarios", "hold,warm-coil", "--episodes", "1", "--entries", "lqr", "--no-plots", "--no-progress",
    ])
    assert rc == 0
    md = (out / "leaderboard-realistic.md").read_text(encoding="utf-8")
    assert "realistic scenarios" in md and "| 1 | lqr |" in md and "warm-coil" in md and "| hold" not in md
    rows = list(csv.DictReader(open(out / "leaderboard-realistic.csv")))
    assert [r["scenario"] for r in rows] == ["warm-coil"] and float(rows[0]["success_rate"]) == 1.0
    assert [r["scenario"] for r in csv.DictReader(open(out / "leaderboard.csv"))] == ["hold"]


@pytest.mark.parametrize("entry, message", [
    ("lqrr", "--entries: unknown policy 'lqrr'"),
    ("missing.zip", "--entries: model file not found"),
    ("notamodel.zip", "is not a Stable-Baselines3 model file"),
    ("nosuchmodule_xyz:make", "--entries: policy 'nosuchmodule_xyz:make': cannot import 'nosuchmodule_xyz'"),
    ("json:nosuchfactory", "'json' has no callable 'nosuchfactory'"),
])
def test_a_bad_entry_on_the_command_line_is_one_line_and_writes_nothing(tmp_path, capsys, entry, message):
    out = tmp_path / "results"
    if entry == "notamodel.zip":
        (tmp_path / entry).write_text("hello")
    with pytest.raises(SystemExit) as exc:
        leaderboard.main(["--entries", "lqr", str(tmp_path / entry) if entry.endswith(".zip") else entry,
                          "--out", str(out), "--no-progress"])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ([entry] if entry == "notamodel.zip" else [])


def test_an_interrupted_run_leaves_the_output_folder_as_it_was(tmp_path, monkeypatch):
    out = tmp_path / "results"
    out.mkdir()
    (out / "leaderboard.md").write_text("earlier results")
    calls = []

    def interrupted(*args, **kwargs):  # the second scenario set is interrupted
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    real = leaderboard.evaluate_entries
    monkeypatch.setattr(leaderboard, "evaluate_entries", interrupted)
    with pytest.raises(KeyboardInterrupt):
        leaderboard.main(["--entries", "lqr", "--scenarios", "hold,warm-coil", "--episodes", "2", "--out", str(out),
                          "--no-plots", "--no-progress"])
    assert len(calls) == 2  # the default set was evaluated and its tables written, then the realistic one stopped
    assert sorted(p.name for p in out.iterdir()) == ["leaderboard.md"]
    assert (out / "leaderboard.md").read_text(encoding="utf-8") == "earlier results"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]  # no staging folder left


def test_entries_without_a_log_folder_evaluate_only_those_entries(tmp_path, log_folder, monkeypatch):
    monkeypatch.chdir(tmp_path)  # logs/ here holds two runs
    out = tmp_path / "shard"
    assert leaderboard.main(["--entries", "lqr", "--scenarios", "hold", "--episodes", "2", "--out", str(out),
                             "--no-plots", "--no-progress"]) == 0
    assert {r["entry"] for r in csv.DictReader(open(out / "leaderboard.csv"))} == {"lqr"}


def test_a_python_factory_is_an_entry_made_per_scenario(tmp_path, monkeypatch):
    """``--entries module:factory``: a controller of the user's own, ``factory(env) -> policy``,
    made anew for each scenario (its batch size is the scenario's), on the board by its name."""
    (tmp_path / "my_controllers.py").write_text(
        "import numpy as np\n"
        "from maglev_gym import physics\n"
        "MADE = []\n"
        "class HoldDuty:\n"
        "    def __init__(self, env):\n"
        "        self.duty = float(physics.equilibrium(env.params, gap=float(env.params.z_nominal)).duty)\n"
        "        MADE.append(env.num_envs)\n"
        "    def __call__(self, obs):\n"
        "        return np.full((obs.shape[0], 1), self.duty)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "board"
    assert leaderboard.main(["--entries", "lqr", "my_controllers:HoldDuty", "--scenarios", "hold,steps", "--episodes", "2",
                             "--out", str(out), "--no-plots", "--no-progress"]) == 0
    import my_controllers

    assert my_controllers.MADE == [2, 2]  # one policy per scenario
    assert {r["entry"] for r in csv.DictReader(open(out / "leaderboard.csv"))} == {"lqr", "my_controllers:HoldDuty"}


def test_a_broken_python_factory_is_an_error_row_naming_the_entry_and_where(tmp_path, monkeypatch, capsys):
    """A user's ``module:factory`` that raises when made, returns no policy, or misbehaves mid-episode:
    each is its entry's error row saying what and where (a bare ``KeyError: 'gain'`` said neither
    that the factory raised nor which policy; a lambda's ``<lambda>`` named no entry), and the
    others are ranked."""
    (tmp_path / "broken_controllers.py").write_text(
        "import numpy as np\n"
        "def raising_factory(env):\n"
        "    raise KeyError('gain')\n"
        "def no_policy(env):\n"
        "    return 3\n"
        "def wrong_shape(env):\n"
        "    return lambda obs: np.zeros((obs.shape[0], 2))\n"
        "class FailsAtStep3:\n"
        "    def __init__(self, env):\n"
        "        self.k = 0\n"
        "    def __call__(self, obs):\n"
        "        self.k += 1\n"
        "        if self.k > 3:\n"
        "            raise RuntimeError('sensor lost')\n"
        "        return np.full((obs.shape[0], 1), 0.34)\n"
        "GAIN = 2.5\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "board"
    entries = ["broken_controllers:raising_factory", "broken_controllers:no_policy", "broken_controllers:wrong_shape",
               "broken_controllers:FailsAtStep3"]
    assert leaderboard.main(["--entries", "lqr", *entries, "--scenarios", "hold", "--suites", "default",
                             "--episodes", "2", "--out", str(out), "--no-plots", "--no-progress"]) == 0
    errors = {r["entry"]: r["error"] for r in csv.DictReader(open(out / "leaderboard.csv"))}
    assert errors["lqr"] == ""
    assert errors["broken_controllers:raising_factory"] == (
        "PolicyError: policy broken_controllers:raising_factory: its factory (called with the env of scenario 'hold', "
        "it returns a policy) raised KeyError: 'gain'")
    assert errors["broken_controllers:no_policy"].startswith(
        "TypeError: the policy must be a callable obs -> action, got int from the factory of policy broken_controllers:no_policy")
    assert errors["broken_controllers:wrong_shape"] == (
        "PolicyError: policy broken_controllers:wrong_shape returned actions of shape (2, 2), expected (2, 1) "
        "(scenario 'hold', step 0)")
    assert errors["broken_controllers:FailsAtStep3"] == (
        "PolicyError: policy broken_controllers:FailsAtStep3 raised RuntimeError: sensor lost (scenario 'hold', step 3)")
    # an attribute that is there but is no factory is said so, not reported missing
    with pytest.raises(SystemExit):
        leaderboard.main(["--entries", "broken_controllers:GAIN", "--out", str(out), "--no-plots", "--no-progress"])
    assert ("--entries: policy 'broken_controllers:GAIN': broken_controllers.GAIN is not callable (float 2.5); "
            "expected a factory(env) -> policy") in capsys.readouterr().err


def test_a_run_on_another_control_period_says_so_in_its_name(tmp_path):
    """Its entry plays the env it trained on (its observation's settings), beside entries on
    the default one: the name says so (it was shown only in results.json)."""
    run = tmp_path / "ppo" / "MagLev-v0_1"
    run.mkdir(parents=True)
    (run / "MagLev-v0.zip").write_bytes(b"")
    (run / "args.yml").write_text(yaml.safe_dump({"algo": "ppo", "seed": 1, "env_kwargs": {"control_period": 0.004,
                                                                                            "integral_time": 0.2}}))
    [(name, _)] = leaderboard.discover_entries(tmp_path, builtins=())
    assert name == "ppo/MagLev-v0_1 (seed 1, control_period 0.004)"


def test_a_run_on_a_preset_file_plays_at_its_files_control_period(tmp_path):
    """A run trained on a rig.yaml whose env section sets a 10 ms control period records only
    the preset in its args.yml: its entry played on mls's board at mls's 2 ms, an observation
    at another rate than it trained at, under a name that said only "trained on rig.yaml". Its
    entry carries the file's period as a run's own --env-kwargs one (which wins over the file),
    and its name says so."""
    from maglev_gym.physics.preset_file import preset_digest

    rig = tmp_path / "rig.yaml"
    rig.write_bytes((Path(__file__).resolve().parents[1] / "data" / "uaq-levitador" / "rig.yaml").read_bytes())
    for n, kwargs in ((1, {}), (2, {"control_period": 0.004})):
        run = tmp_path / "logs" / "sac" / f"MagLev-v0_{n}"
        run.mkdir(parents=True)
        (run / "MagLev-v0.zip").write_bytes(b"")
        (run / "args.yml").write_text(yaml.safe_dump({"algo": "sac", "seed": 0, "preset_sha256": preset_digest(rig),
                                                      "env_kwargs": {"preset": str(rig), **kwargs}}))
    (first, one), (second, two) = leaderboard.discover_entries(tmp_path / "logs", builtins=())
    assert one.env_kwargs == {"control_period": 0.01} and two.env_kwargs == {"control_period": 0.004}
    assert first == f"sac/MagLev-v0_1 (seed 0, control_period 0.01, trained on {rig})"
    assert second == f"sac/MagLev-v0_2 (seed 0, control_period 0.004, trained on {rig})"
    name, given = leaderboard.named_entry(str(tmp_path / "logs" / "sac" / "MagLev-v0_1"), "mls")  # --entries RUN
    assert name == first and given.env_kwargs == {"control_period": 0.01}
    from agents.evaluation.harness import env_kwargs_for
    from agents.evaluation.scenarios import default_suite, select

    [hold] = select(default_suite("mls", episodes=1), "hold")
    assert env_kwargs_for(hold, required=one.env_kwargs)["control_period"] == 0.01


def test_a_run_trained_on_another_preset_says_so_in_its_name(tmp_path):
    for n, kwargs in ((1, {}), (2, {"preset": "textbook", "randomize": False}), (3, {"preset": "mls"})):
        run = tmp_path / "ppo" / f"MagLev-v0_{n}"
        run.mkdir(parents=True)
        (run / "MagLev-v0.zip").write_bytes(b"")
        (run / "args.yml").write_text(yaml.safe_dump({"algo": "ppo", "seed": n, "env_kwargs": kwargs}))
    names = [name for name, _ in leaderboard.discover_entries(tmp_path, builtins=())]
    assert names == ["ppo/MagLev-v0_1 (seed 1)", "ppo/MagLev-v0_2 (seed 2, trained on textbook)", "ppo/MagLev-v0_3 (seed 3)"]
    names = [name for name, _ in leaderboard.discover_entries(tmp_path, builtins=(), preset="textbook")]
    assert names == ["ppo/MagLev-v0_1 (seed 1, trained on mls)", "ppo/MagLev-v0_2 (seed 2)",
                     "ppo/MagLev-v0_3 (seed 3, trained on mls)"]


def test_entries_on_the_command_line_are_named_as_their_runs(tmp_path):
    """A run folder (or a model in one) given with --entries is named as discovery names its run,
    not by its path (which differs between machines, and breaks a merge of shards); an
    interrupted training says so."""
    import json

    run = tmp_path / "logs" / "ppo" / "MagLev-v0_4"
    run.mkdir(parents=True)
    (run / "MagLev-v0.zip").write_bytes(b"")
    (run / "args.yml").write_text(yaml.safe_dump({"algo": "ppo", "seed": 7, "env_kwargs": {}}))
    assert leaderboard.named_entry(str(run), "mls")[0] == "ppo/MagLev-v0_4 (seed 7)"
    (run / "best_model.zip").write_bytes(b"")
    (run / "training.json").write_text(json.dumps({"interrupted": True}))
    assert leaderboard.named_entry(str(run), "mls")[0] == "ppo/MagLev-v0_4 (seed 7, training interrupted)"
    name, entry = leaderboard.named_entry(str(run / "MagLev-v0.zip"), "mls")
    assert name == "ppo/MagLev-v0_4/MagLev-v0.zip (seed 7, training interrupted)" and entry.source.endswith("MagLev-v0.zip")
    checkpoint = run / "checkpoints" / "rl_model_400_steps.zip"
    checkpoint.parent.mkdir()
    checkpoint.write_bytes(b"")
    assert leaderboard.named_entry(str(checkpoint), "mls")[0] == \
        "ppo/MagLev-v0_4/checkpoints/rl_model_400_steps.zip (seed 7, training interrupted)"
    # the same run name from another log folder: both keep their entries, told apart by path
    other = tmp_path / "elsewhere" / "ppo" / "MagLev-v0_4"
    other.mkdir(parents=True)
    (other / "MagLev-v0.zip").write_bytes(b"")
    (other / "args.yml").write_text(yaml.safe_dump({"algo": "ppo", "seed": 7, "env_kwargs": {}}))
    (other / "training.json").write_text(json.dumps({"interrupted": True}))
    named = leaderboard.distinct_names(
        [leaderboard.named_entry(str(other), "mls"), (name, entry), leaderboard.named_entry(str(run), "mls")])
    names = [n for n, _ in named]
    assert len(set(names)) == 3 and names[0].endswith(f"[{other / 'MagLev-v0.zip'}]") and names[1] == name
    assert names[2].endswith(f"[{run / 'best_model.zip'}]") and named[2][1].name == names[2]
    assert leaderboard.named_entry("lqr", "mls") == ("lqr", "lqr")
    assert leaderboard.named_entry(str(tmp_path / "model.zip"), "mls")[0] == str(tmp_path / "model.zip")


def test_a_run_folder_is_an_entry(log_folder, tmp_path):
    """A run folder stands for its model (best_model.zip, else the final one), with its run's
    settings, as agents.export reads one."""
    from agents.evaluation.policies import resolve

    entry = resolve(log_folder / "ppo" / "MagLev-v0_2")
    assert entry.source.endswith("MagLev-v0_2/MagLev-v0.zip") and entry.env_kwargs == {"integral_time": 0.05}
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="not a run folder"):
        resolve(tmp_path / "empty")


def test_a_two_coil_run_folder_without_args_yml_is_an_entry(tmp_path):
    """A two-coil run folder without args.yml (copied without it, or an args.yml without
    env_id) was refused by --entries as "a folder without best_model.zip or MagLev-v0.zip",
    though find_runs (-f) found it: its model file is the env id its name gives."""
    from agents.runs import find_runs, run_model_file

    run = tmp_path / "logs" / "sac" / "MagLevTwoCoil-v0_1"
    run.mkdir(parents=True)
    (run / "MagLevTwoCoil-v0.zip").write_bytes(b"")
    assert run_model_file(run) == run / "MagLevTwoCoil-v0.zip" == Path(find_runs(tmp_path / "logs")[0].model_path)
    (run / "args.yml").write_text(yaml.safe_dump({"algo": "sac", "seed": 0, "env_kwargs": {}}))
    assert run_model_file(run) == run / "MagLevTwoCoil-v0.zip"
    (run / "args.yml").write_text(yaml.safe_dump({"algo": "sac", "env_id": "MagLev-v0"}))  # args.yml's word wins
    with pytest.raises(ValueError, match=r"without best_model.zip or MagLev-v0.zip \(not a run folder\)"):
        run_model_file(run)
    other = tmp_path / "renamed_2"
    other.mkdir()
    (other / "MagLev-v0.zip").write_bytes(b"")
    assert run_model_file(other) == other / "MagLev-v0.zip"  # another name: MagLev-v0's file, as before


def test_runs_of_another_env_are_left_off_the_board(tmp_path, capsys):
    from agents.leaderboard import discover_entries

    run = tmp_path / "logs" / "ppo" / "MagLevTwoCoil-v0_1"
    run.mkdir(parents=True)
    (run / "MagLevTwoCoil-v0.zip").write_text("not read")
    assert [name for name, _ in discover_entries(tmp_path / "logs", builtins=())] == []
    assert "ppo/MagLevTwoCoil-v0_1 left off: a MagLevTwoCoil-v0 run" in capsys.readouterr().err
    # named on the command line: refused, saying which env it is for
    (run / "args.yml").write_text(yaml.safe_dump({"algo": "ppo", "seed": 0, "env_kwargs": {}}))
    with pytest.raises(ValueError, match=r"is a MagLevTwoCoil-v0 run: this board ranks MagLev-v0 runs \(--env MagLevTwoCoil-v0"):
        leaderboard.named_entry(str(run), "mls")


def test_the_two_coil_board_plays_its_env_and_ranks_its_runs(tmp_path, capsys):
    """``--env MagLevTwoCoil-v0``: the scenarios (and the plots' episodes) run on the two-coil
    plant, the tables and CSV say so, and that env's runs are ranked while the one-coil runs
    are left off; a preset file (a one-coil plant) is refused before anything runs."""
    from agents.leaderboard import discover_entries

    for env_id in ("MagLev-v0", "MagLevTwoCoil-v0"):
        run = tmp_path / "logs" / "ppo" / f"{env_id}_1"
        run.mkdir(parents=True)
        (run / f"{env_id}.zip").write_text("not read")
        (run / "args.yml").write_text(yaml.safe_dump({"algo": "ppo", "seed": 0, "env_id": env_id, "env_kwargs": {}}))
    names = [name for name, _ in discover_entries(tmp_path / "logs", (), "mls", "MagLevTwoCoil-v0")]
    assert names == ["ppo/MagLevTwoCoil-v0_1 (seed 0)"]
    assert "ppo/MagLev-v0_1 left off: a MagLev-v0 run (the board ranks MagLevTwoCoil-v0 runs" in capsys.readouterr().err
    assert leaderboard.named_entry(str(tmp_path / "logs" / "ppo" / "MagLevTwoCoil-v0_1"), "mls",
                                   "MagLevTwoCoil-v0")[0] == "ppo/MagLevTwoCoil-v0_1 (seed 0)"

    out = tmp_path / "board"
    assert leaderboard.main(["--env", "MagLevTwoCoil-v0", "--entries", "lqr", "constant", "--suites", "default",
                             "--scenarios", "hold", "--episodes", "2", "--out", str(out), "--no-plots", "--no-progress"]) == 0
    assert (out / "leaderboard.md").read_text(encoding="utf-8").startswith("# Leaderboard: MagLevTwoCoil-v0, preset `mls`")
    rows = list(csv.DictReader(open(out / "leaderboard.csv", encoding="utf-8")))
    assert {r["env"] for r in rows} == {"MagLevTwoCoil-v0"} and {r["entry"] for r in rows} == {"lqr", "constant"}
    results = _strict_json(out / "results.json")
    assert results["env"] == "MagLevTwoCoil-v0" and {s["env_id"] for s in results["scenarios"]} == {"MagLevTwoCoil-v0"}
    # the plots' episodes are the two-coil plant's too (a one-duty policy cannot play them)
    assert leaderboard.step_scenario("mls", "MagLevTwoCoil-v0").env_id == "MagLevTwoCoil-v0"
    assert {s.env_id for s in leaderboard.deviation_suite("mls", 2, env_id="MagLevTwoCoil-v0")} == {"MagLevTwoCoil-v0"}
    capsys.readouterr()
    with pytest.raises(SystemExit):
        leaderboard.main(["--env", "MagLevTwoCoil-v0", "--preset", "rig.yaml", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert "--preset: unknown two-coil preset 'rig.yaml'" in err and "built-in presets only" in err
    assert not (tmp_path / "x").exists()


def test_an_entry_given_twice_is_evaluated_once(tmp_path, log_folder, capsys):
    """`--entries lqr lqr` ranked lqr twice (and a run folder named two ways twice), which
    broke the CSVs' merge across machines."""
    run = log_folder / "ppo" / "MagLev-v0_2"
    out = tmp_path / "twice"
    assert leaderboard.main(["--entries", "lqr", "lqr", str(run), str(run) + "/", "--scenarios", "hold", "--episodes", "2",
                             "--out", str(out), "--no-plots", "--no-progress"]) == 0
    rows = [r["entry"] for r in csv.DictReader(open(out / "leaderboard.csv"))]
    assert len(rows) == 2 and rows.count("lqr") == 1
    assert "is listed more than once: evaluated once" in capsys.readouterr().err
    # a run given by its model file and found again under -f: once
    alone = leaderboard._unique_entries(leaderboard.discover_entries(log_folder, (), "mls"))
    both = leaderboard._unique_entries([(str(run / "MagLev-v0"), str(run / "MagLev-v0"))]
                                       + leaderboard.discover_entries(log_folder, (), "mls"))
    assert len(both) == len(alone)


def test_the_documented_shard_merge_refuses_shards_played_otherwise(tmp_path):
    """docs/tuning.md's merge of leaderboard shards: rows of one scenario played alike merge,
    best score first; a shard of other episodes (or seed, preset) is refused (the columns
    matched, and it was ranked beside the others)."""
    import re
    import subprocess
    import sys

    text = (Path(__file__).resolve().parents[1] / "docs" / "tuning.md").read_text(encoding="utf-8")
    [merge] = re.findall(r"<<'EOF'\n(.*?)\nEOF\n", text, flags=re.S)
    shards = {}
    for name, entry, episodes in (("a", "lqr", "2"), ("b", "constant", "2"), ("c", "constant", "3")):
        shards[name] = tmp_path / name / "leaderboard.csv"
        assert leaderboard.main(["--entries", entry, "--scenarios", "hold", "--episodes", episodes, "--out",
                                 str(tmp_path / name), "--no-plots", "--no-progress"]) == 0
    merged = subprocess.run([sys.executable, "-", str(shards["a"]), str(shards["b"])], input=merge, text=True,
                            capture_output=True)
    assert merged.returncode == 0, merged.stderr
    rows = list(csv.DictReader(merged.stdout.splitlines()))
    assert [r["entry"] for r in rows] == ["lqr", "constant"] and rows[0]["seed"] == rows[1]["seed"] != ""
    refused = subprocess.run([sys.executable, "-", str(shards["a"]), str(shards["c"])], input=merge, text=True,
                             capture_output=True)
    assert refused.returncode != 0 and "shards played hold otherwise" in refused.stderr
    # the same scenario on the two-coil plant (--env) is another scenario
    two = tmp_path / "two" / "leaderboard.csv"
    assert leaderboard.main(["--env", "MagLevTwoCoil-v0", "--entries", "constant", "--scenarios", "hold", "--episodes", "2",
                             "--out", str(two.parent), "--no-plots", "--no-progress"]) == 0
    refused = subprocess.run([sys.executable, "-", str(shards["a"]), str(two)], input=merge, text=True, capture_output=True)
    assert refused.returncode != 0 and "shards played hold otherwise" in refused.stderr
    # an entry in two shards (two machines' runs of one name, a built-in on both) was merged
    # into twice its rows, ranked twice under one name
    dup = tmp_path / "d" / "leaderboard.csv"
    assert leaderboard.main(["--entries", "lqr", "--scenarios", "hold", "--episodes", "2", "--out",
                             str(dup.parent), "--no-plots", "--no-progress"]) == 0
    twice = subprocess.run([sys.executable, "-", str(shards["a"]), str(dup)], input=merge, text=True,
                           capture_output=True)
    assert twice.returncode != 0 and f"lqr is in {shards['a']} and {dup}" in twice.stderr
    # a shard of other code (another commit's physics or metrics) is refused: the CSV says which
    rows_b = list(csv.DictReader(open(shards["b"])))
    assert {r["code"] for r in rows_b} == {leaderboard.code_version(provenance())}
    other = tmp_path / "other_code.csv"
    with open(other, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, list(rows_b[0]))
        w.writeheader()
        w.writerows({**r, "code": "0.0.9 0123456789ab"} for r in rows_b)
    refused = subprocess.run([sys.executable, "-", str(shards["a"]), str(other)], input=merge, text=True,
                             capture_output=True)
    assert refused.returncode != 0 and "shards played hold otherwise" in refused.stderr


def test_the_documented_shard_merge_compares_a_preset_file_by_its_content(tmp_path, monkeypatch):
    """The CSV recorded a preset file by its path as typed: two machines' ``rig.yaml`` of two
    rigs merged as one preset, and ``rig.yaml`` and ``./rig.yaml`` (one file) were refused. It
    records the file's content digest beside the path, and the merge compares that."""
    import re
    import subprocess
    import sys

    from agents.evaluation import scenarios
    from agents.evaluation.compare import EntryResult
    from maglev_gym.physics.preset_file import preset_digest

    text = (Path(__file__).resolve().parents[1] / "docs" / "tuning.md").read_text(encoding="utf-8")
    [merge] = re.findall(r"<<'EOF'\n(.*?)\nEOF\n", text, flags=re.S)
    rig = (Path(__file__).resolve().parents[1] / "data" / "uaq-levitador" / "rig.yaml").read_text(encoding="utf-8")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "rig.yaml").write_text(rig, encoding="utf-8")
    (tmp_path / "b" / "rig.yaml").write_text(rig.replace("m: 0.018", "m: 0.019"), encoding="utf-8")
    suite = scenarios.select(scenarios.default_suite(), ["hold"])
    summary = {"success_rate": 1.0, "rms_mm": 0.1, "rms_steady_mm": 0.1, "settling_time_s": 0.1, "settled_fraction": 1.0,
               "overshoot_pct": 0.0, "chatter": 0.0, "power_w": 1.0, "episodes": 16}

    def shard(folder, entry, preset):  # a shard played in ``folder`` (its machine) with --preset ``preset``
        monkeypatch.chdir(tmp_path / folder)
        out = tmp_path / folder / entry
        leaderboard.write_tables([EntryResult(entry, "builtin", entry, summaries={"hold": summary})], suite, out,
                                 preset=preset)
        return str(out / "leaderboard.csv")

    one, spelt_otherwise = shard("a", "lqr", "rig.yaml"), shard("a", "constant", "./rig.yaml")
    other_rig = shard("b", "random", "rig.yaml")
    [row] = csv.DictReader(open(one))
    assert row["preset"] == "rig.yaml" and row["preset_sha256"] == preset_digest(tmp_path / "a" / "rig.yaml")
    assert len(row["preset_sha256"]) == 12 and preset_digest("mls") == ""
    assert json.loads((Path(one).parent / "results.json").read_text(encoding="utf-8"))["preset_sha256"] \
        == row["preset_sha256"]
    merged = subprocess.run([sys.executable, "-", one, spelt_otherwise], input=merge, text=True, capture_output=True)
    assert merged.returncode == 0, merged.stderr
    refused = subprocess.run([sys.executable, "-", one, other_rig], input=merge, text=True, capture_output=True)
    assert refused.returncode != 0 and "shards played hold otherwise" in refused.stderr


def test_the_preset_digest_is_the_files_as_the_entries_played_it(tmp_path, monkeypatch):
    """write_tables read the preset file again after the whole evaluation: a file removed
    meanwhile (a temporary rig.yaml, a checkout switched) lost every result to 'preset file
    ... cannot be read', and one edited meanwhile was recorded by its new content."""
    from maglev_gym.physics.preset_file import preset_digest

    rig = tmp_path / "rig.yaml"
    rig.write_bytes((Path(__file__).resolve().parents[1] / "data" / "uaq-levitador" / "rig.yaml").read_bytes())
    played = preset_digest(rig)
    evaluate = leaderboard.evaluate_entries

    def evaluate_then_remove(*args, **kwargs):
        results = evaluate(*args, **kwargs)
        rig.unlink()
        return results

    monkeypatch.setattr(leaderboard, "evaluate_entries", evaluate_then_remove)
    out = tmp_path / "board"
    assert leaderboard.main(["--entries", "constant", "--scenarios", "hold", "--episodes", "1", "--preset", str(rig),
                             "--out", str(out), "--no-plots", "--no-progress"]) == 0
    assert {r["preset_sha256"] for r in csv.DictReader(open(out / "leaderboard.csv"))} == {played}
    assert json.loads((out / "results.json").read_text(encoding="utf-8"))["preset_sha256"] == played


def test_the_csv_score_is_the_score_in_full(tmp_path):
    """The CSV's score was rounded to 4 decimals: two shards' entries closer than that tied, and
    the documented merge ranked them in the shards' order, not as one run of both ranks them."""
    out = tmp_path / "one"
    assert leaderboard.main(["--entries", "lqr", "--scenarios", "hold", "--episodes", "2", "--out", str(out),
                             "--no-plots", "--no-progress"]) == 0
    [entry] = json.loads((out / "results.json").read_text(encoding="utf-8"))["entries"]
    assert {float(r["score"]) for r in csv.DictReader(open(out / "leaderboard.csv"))} == {entry["score"]}
    # and its interval, as played: the CSV's and results.json's one, around the score
    [row] = csv.DictReader(open(out / "leaderboard.csv"))
    assert [float(row["score_low"]), float(row["score_high"])] == entry["score_interval"]
    assert entry["score_interval"][0] <= entry["score"] <= entry["score_interval"][1]
    assert len(entry["per_episode"]["hold"]["success"]) == len(entry["per_episode"]["hold"]["rms_mm"]) == 2
    assert leaderboard.code_version({"maglev_gym": "0.1.0", "commit": None, "uncommitted_changes": None}) == "0.1.0"
    assert leaderboard.code_version({"maglev_gym": "0.1.0", "commit": "c5f5e2bec227bfb7", "uncommitted_changes": True}) \
        == "0.1.0 c5f5e2bec227+changes"


def test_the_realistic_set_leaves_out_what_the_plant_cannot_carry():
    """textbook's constant inductance has no co-energy to couple an eddy loop or saturate: its
    realistic set leaves those scenarios out and plays every effect it does carry (each of its
    scenarios errored before); mls's set is the full one."""
    import dataclasses

    from agents.evaluation import evaluate_entries
    from agents.evaluation.scenarios import realistic_suite

    names = [s.name for s in realistic_suite("textbook")]
    assert names == ["warm-coil", "sensor-light", "power-stage", "rig", "long-hold"]
    rig = next(s for s in realistic_suite("textbook") if s.name == "rig")
    assert "eddy" not in rig.env_kwargs["effects"] and "thermal" in rig.env_kwargs["effects"]
    assert len(realistic_suite("mls")) == 7
    short = [dataclasses.replace(s, env_kwargs={**s.env_kwargs, "episode_seconds": 0.05}).with_episodes(1)
             for s in realistic_suite("textbook")]
    [result] = evaluate_entries([("lqr", "lqr")], short)
    assert result.error is None and set(result.summaries) == set(names)


def test_an_entry_name_holding_a_bar_stays_in_its_markdown_cell(tmp_path):
    """An entry's name is the user's (a run folder, a module:factory): a '|' in it split its
    rows into more cells than the header has."""
    from agents.evaluation import scenarios
    from agents.evaluation.compare import EntryResult

    suite = scenarios.select(scenarios.default_suite(), ["hold"])
    summary = {"success_rate": 1.0, "rms_mm": 0.1, "rms_steady_mm": 0.1, "settling_time_s": 0.1, "settled_fraction": 1.0,
               "overshoot_pct": 0.0, "chatter": 0.0, "power_w": 1.0, "episodes": 1}
    ok = EntryResult("runs|a/sac", "sb3", "x", summaries={"hold": summary})
    bad = EntryResult("runs|b/sac", "sb3", "x", error="ValueError: no")
    md_path, _ = leaderboard.write_tables([ok, bad], suite, tmp_path, preset="mls")
    rows = [ln for ln in md_path.read_text(encoding="utf-8").splitlines() if ln.startswith("| ") and "runs" in ln]
    header = next(ln for ln in md_path.read_text(encoding="utf-8").splitlines() if ln.startswith("| rank"))
    cells = lambda ln: len(ln.replace("\\|", "").split("|"))  # noqa: E731
    assert rows and all(cells(ln) == cells(header) for ln in rows[:2]), rows
    assert "runs\\|a/sac" in rows[0]


def test_an_entry_name_with_markup_shows_as_itself(tmp_path):
    """An entry's name is the user's: ``*x*`` showed as an italic ``x`` in the tables and in the
    error note under them (``> **name**``, where its ``*`` ended the bold)."""
    from agents.evaluation import scenarios
    from agents.evaluation.compare import EntryResult

    suite = scenarios.select(scenarios.default_suite(), ["hold"])
    summary = {"success_rate": 1.0, "rms_mm": 0.1, "rms_steady_mm": 0.1, "settling_time_s": 0.1, "settled_fraction": 1.0,
               "overshoot_pct": 0.0, "chatter": 0.0, "power_w": 1.0, "episodes": 1}
    ok = EntryResult("m *x* #1.zip", "sb3", "x", summaries={"hold": summary})
    bad = EntryResult("bad *y*.zip", "sb3", "x", error="ValueError: no")
    md_path, _ = leaderboard.write_tables([ok, bad], suite, tmp_path, preset="mls", images=["step response.png"])
    text = md_path.read_text(encoding="utf-8")
    assert "| 1 | m \\*x\\* #1.zip |" in text and "> **bad \\*y\\*.zip**: ValueError: no" in text
    assert "![step response.png](step%20response.png)" in text


def test_the_deviation_plot_tells_entries_apart_without_colour_and_names_its_axis(tmp_path, captured_figures):
    """Two entries' sweep lines differ in marker and line style as well as colour (the first
    two shared the circle: two overlaid 100 % lines read as one in grey), and the x axis reads
    as a +- width in per cent."""
    figures = captured_figures(leaderboard)
    leaderboard.plot_deviation({"lqr": [1.0, 1.0], "lqr-scheduled": [1.0, 1.0]}, tmp_path / "sweep.png",
                               deviations=(0.1, 0.2))
    (ax,) = figures[0].axes
    first, second = ax.get_lines()
    assert first.get_marker() != second.get_marker() and first.get_linestyle() != second.get_linestyle()
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["lqr", "lqr-scheduled"]
    assert ax.get_xlabel() == "plant randomisation width, \u00b1 [%] (m, R, E, inductance law)"
    assert ax.get_ylabel() == "success rate [%]"


def test_the_tables_give_each_score_its_bootstrap_interval(tmp_path):
    """The board ranked 99.74 above 99.65 with no word of the episodes' spread. Each entry's
    score now has its 95 % bootstrap interval over the episodes in the table, the CSV and
    results.json (with the per-episode results a paired comparison reads); one without
    per-episode results, or an error, has none ("-", empty)."""
    import numpy as np

    from agents.evaluation import scenarios
    from agents.evaluation.compare import EntryResult
    from agents.evaluation.metrics import summarize

    suite = scenarios.select(scenarios.default_suite(), ["hold", "steps"])
    rng = np.random.default_rng(3)

    def played(n, lost):
        return {"success": np.arange(n) >= lost, "rms": 2e-4 + 1e-4 * rng.random(n), "rms_steady": np.zeros(n),
                "settling_time": np.zeros(n), "overshoot": np.zeros(n), "chatter": np.zeros(n), "power": np.ones(n)}

    per = {"hold": played(16, 0), "steps": played(12, 3)}
    full = EntryResult("mine", "callable", "mine", summaries={k: {**summarize(p), "rms_cap_mm": 10.0} for k, p in per.items()},
                       per_episode=per)
    bare = EntryResult("summaries-only", "builtin", "lqr", summaries={k: dict(s) for k, s in full.summaries.items()})
    broken = EntryResult("broken", "builtin", "x", error="ValueError: no")
    out = tmp_path / "board"
    leaderboard.write_tables([full, bare, broken], suite, out, preset="mls")
    low, high = full.score_interval
    assert low < full.score < high and full.score_interval == (low, high)  # seeded: the same on every call
    md = (out / "leaderboard.md").read_text(encoding="utf-8")
    assert "| rank | entry | episodes | score | 95 % interval | hold | steps |" in md
    assert f"| 1 | mine | 28 | {full.score:.2f} | {low:.2f} to {high:.2f} | 100 / " in md
    assert f"| 2 | summaries-only | 28 | {full.score:.2f} | - | 100 / " in md and "| - | broken | 0 | error | - | - | - |" in md
    rows = {(r["entry"], r["scenario"]): r for r in csv.DictReader(open(out / "leaderboard.csv"))}
    assert (float(rows["mine", "steps"]["score_low"]), float(rows["mine", "steps"]["score_high"])) == (low, high)
    assert rows["summaries-only", "hold"]["score_low"] == rows["broken", ""]["score_high"] == ""
    entries = {e["name"]: e for e in _strict_json(out / "results.json")["entries"]}
    assert entries["mine"]["score_interval"] == [low, high]
    assert entries["mine"]["per_episode"]["steps"]["success"] == [False] * 3 + [True] * 9
    assert entries["mine"]["per_episode"]["hold"]["rms_mm"] == pytest.approx(per["hold"]["rms"] * 1e3)
    assert entries["summaries-only"]["score_interval"] == [None, None] and entries["broken"]["per_episode"] == {}

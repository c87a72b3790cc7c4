"""benchmarks/: what their docstrings show runs, a mistake is one line before any work, and
what they write is where they read it, from any folder."""

import importlib.util
import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _module(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _docstring_commands(module, script):
    """The argument lists of the docstring's ``python benchmarks/<script>`` lines."""
    lines = [ln.strip() for ln in module.__doc__.splitlines()]
    return [shlex.split(ln.split("#")[0])[2:] for ln in lines if ln.startswith(f"python benchmarks/{script}")]


def test_eval_sets_docstring_examples_parse(capsys):
    eval_sets = _module("eval_sets")
    commands = _docstring_commands(eval_sets, "eval_sets.py")
    assert len(commands) == 2
    for argv in commands:
        # the model paths do not exist here: parsing passed when the model is what is refused
        with pytest.raises(SystemExit) as exc:
            eval_sets.main(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "model file not found" in err and "--seeds" not in err, err


def test_export_accuracy_without_a_c_compiler_is_one_line_before_any_export(tmp_path):
    # a PATH without cc, gcc or clang: the C columns cannot be measured
    env = {**os.environ, "PATH": str(tmp_path), "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "export_accuracy.py"), "lqr", "--steps", "5", "--envs", "1"],
                       env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "C compiler" in r.stderr and "Traceback" not in r.stderr
    assert "| controller" not in r.stdout


def test_train_quality_refuses_an_unwritable_log_folder_before_training(tmp_path, capsys):
    train_quality = _module("train_quality")
    not_a_folder = tmp_path / "a_file"
    not_a_folder.write_text("")
    with pytest.raises(SystemExit) as exc:
        train_quality.main(["-f", str(not_a_folder / "logs")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "error: --log-folder:" in err and "is a file" in err and err.count("\n") == 1, err


def test_train_quality_jobs_run_in_the_folder_the_table_reads_from(tmp_path, monkeypatch):
    # train.py's relative -f (and any relative path after --) must mean the folder that
    # collect() then reads: the caller's, not the repository's
    train_quality = _module("train_quality")
    here = tmp_path / "elsewhere"
    here.mkdir()
    monkeypatch.chdir(here)
    marker = tmp_path / "cwd.txt"
    fake = tmp_path / "fake_train.py"  # a stand-in for train.py that only tells where it ran
    fake.write_text(f"from pathlib import Path\nPath({str(marker)!r}).write_text(str(Path.cwd()))\n")
    jobs = [[sys.executable, str(fake), "--algo", "ppo", "--seed", "0", "-f", "logs/quality"]]
    assert train_quality.run_jobs(jobs, 1, Path("logs/quality") / "quality_logs") == []
    assert Path(marker.read_text(encoding="utf-8")).resolve() == here.resolve()


def test_train_quality_prints_each_job_as_a_command_that_runs_as_copied(tmp_path, monkeypatch, capsys):
    """The ``start`` line's command was joined with spaces: a log folder named ``my runs #1``
    read as three arguments and a comment when pasted into a shell."""
    train_quality = _module("train_quality")
    monkeypatch.chdir(tmp_path)
    job = [sys.executable, "-c", "pass", "--algo", "ppo", "--seed", "0", "-f", "my runs #1/it's"]
    assert train_quality.run_jobs([job], 1, tmp_path / "quality_logs") == []
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("[train_quality] start"))
    assert shlex.split(line.split(": ", 1)[1]) == job

"""The report command ``python -m maglev_gym.analysis``: every preset, its files, its checks."""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from maglev_gym import analysis, physics

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", physics.preset_names())
def test_report_runs_on_every_preset_and_writes_its_plots(name, tmp_path, capsys):
    out = tmp_path / name
    assert analysis.main(["--preset", name, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for section in ("Equilibrium", "A =", "Eigenvalues", "Q =", "Q^-1 =", "J = Q^-1 A Q =",
                    "Closed-form linear response", "expanded:", "factored:", "poles of G(s)/s:",
                    "zeros of G(s):", "gaps differ by more than 1 %", "reaches the magnet face",
                    "Energy books"):
        assert section in text, section
    assert sorted(p.name for p in out.iterdir()) == sorted(analysis.OUTPUT_FILES)
    assert (out / "report.txt").read_text(encoding="utf-8") == text.split("\nwrote ")[0]
    for png in ("step_response.png", "pole_zero.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    table = np.genfromtxt(out / "responses.csv", delimiter=",", names=True)
    assert {"z_linear_m", "z_nonlinear_m", "i_nonlinear_A", "u_V"} <= set(table.dtype.names)
    assert np.all(np.isfinite(table["z_nonlinear_m"]))
    # the default step (+1 % of the equilibrium voltage) lifts the ball to the magnet
    assert table["z_nonlinear_m"][-1] == 0.0
    assert not list(tmp_path.glob(f".{name}.*"))  # no temporary folder left behind


def test_report_reproduces_seed_001_closed_form_as_pasted(tmp_path):
    # the README's command, run as a user would
    cmd = [sys.executable, "-m", "maglev_gym.analysis", "--preset", "textbook", "--voltage", "7",
           "--step", "1", "--dx0", "0.01,0,0"]
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    text = run.stdout
    assert "z(t) - 0.00998981 = 0.00285423 + 0.000310807 e^{-100 t} + 0.00292157 e^{-31.3369 t} + 0.00391339 e^{31.3369 t}" in text
    # the term seed 001's printed v(t) leaves out
    assert "v(t) = -0.0310807 e^{-100 t} - 0.0915529 e^{-31.3369 t} + 0.122634 e^{31.3369 t}" in text
    assert "factored: -280.286 / ((s + 100) (s + 31.3369) (s - 31.3369))" in text
    assert "expected of the textbook law (seed 001)" in text  # its books do not close, by design


def test_report_duty_input_and_an_explicit_span(tmp_path, capsys):
    assert analysis.main(["--preset", "mls", "--input", "duty", "--step", "0.001", "--duration", "0.03",
                          "--dt", "0.001"]) == 0
    text = capsys.readouterr().out
    assert "input duty" in text and "W(s)" in text
    assert "reaches no stop in the simulated span" in text


def test_report_runs_on_the_two_coil_plant_and_writes_its_plots(tmp_path, capsys):
    out = tmp_path / "two"
    # the control winding stepped alone; a 0.1 ms sample keeps the nonlinear run short
    assert analysis.main(["--plant", "two-coil", "--step", "0,0.02", "--dt", "1e-4", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for section in ("preset 'mls-2coil'", "x0 = (z = 0.008 m, v = 0 m/s, i = ", "i2 = ", "winding voltages (u1, u2)0 = ",
                    "A =", "Q^-1 =", "J = Q^-1 A Q =", "Input step at t = 0: u1 held, u2 +0.02 V (stepped: u2)",
                    "i2(t) - ", "G_1(s) = Z(s) / U1(s)  (winding 1's voltage; not stepped)",
                    "G_2(s) = Z(s) / U2(s)  (winding 2's voltage; stepped, u2 +0.02 V)", "poles of G_2(s)/s:",
                    "gaps differ by more than 10 %", "reaches the magnet face", "residual"):
        assert section in text, section
    assert "The step's output" not in text  # one input stepped: its own channel is the step's output
    assert sorted(p.name for p in out.iterdir()) == sorted(analysis.OUTPUT_FILES)
    for png in ("step_response.png", "pole_zero.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    table = np.genfromtxt(out / "responses.csv", delimiter=",", names=True)
    assert {"z_linear_m", "i2_linear_A", "i2_nonlinear_A", "u1_V", "u2_V"} <= set(table.dtype.names)
    p = physics.two_coil_preset("mls")
    eq = physics.equilibrium(p, gap=p.z_nominal)
    np.testing.assert_allclose(table["u1_V"], eq.voltage[0], rtol=1e-9)  # winding 1 held
    np.testing.assert_allclose(table["u2_V"], eq.voltage[1] + 0.02, rtol=1e-9)
    assert table["z_nonlinear_m"][-1] == 0.0  # lifted to the magnet
    # the report's poles are the linearisation's eigenvalues, on the four-state plant
    A = physics.linearize(p, eq).A  # noqa: N806
    poles = [complex(w.replace(" ", "")) for w in text.split("poles of G_1(s):")[1].splitlines()[0].split(",")]
    np.testing.assert_allclose(sorted(poles, key=lambda r: (r.real, r.imag)),
                               sorted(np.linalg.eigvals(A), key=lambda r: (r.real, r.imag)), rtol=1e-5)
    # the energy books of the coupled windings balance (an Euler-Lagrange model)
    residual = float(text.split("% of the net")[0].rsplit(": ", 1)[1])
    assert 0 <= residual < 1e-4


def test_two_coil_transfer_functions_match_the_mimo_system(tmp_path):
    p = physics.two_coil_preset("mls")
    eq = physics.equilibrium(p, gap=p.z_nominal)
    step = np.array([0.03, -0.01])
    a = analysis.analyse(p, eq, step=step, duration=0.005, dt=1e-4)
    assert [ch.input for ch in a.channels] == ["u1", "u2"] and list(a.system.state_labels) == ["z", "v", "i", "i2"]
    s = np.array([5j, 80.0 + 300j, -20.0 + 2000j])
    mimo = np.array([a.system(x) for x in s])[:, 0, :]  # python-control's G(s), 1 x 2 per point
    for j, ch in enumerate(a.channels):
        np.testing.assert_allclose([ch.G(x) for x in s], mimo[:, j], rtol=1e-8)
    # both windings stepped: the step's output is sum_j step_j G_j(s) (over s)
    np.testing.assert_allclose([a.step_output.G(x) for x in s], mimo @ step, rtol=1e-8)
    np.testing.assert_allclose([a.step_output.G_step(x) * x for x in s], mimo @ step, rtol=1e-8)
    text = analysis.format_report(a)
    assert "Input step at t = 0: u1 +0.03 V, u2 -0.01 V (stepped: u1, u2)" in text
    assert "The step's output: Z(s) = H(s) / s, H(s) = 0.03 G_1(s) - 0.01 G_2(s)" in text
    analysis.write_outputs(a, tmp_path / "both")
    assert (tmp_path / "both" / "pole_zero.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--plant", "three-coil"], "invalid choice: 'three-coil'"),
        (["--plant", "two-coil", "--preset", "textbook"], "'textbook' has no two-coil parameter set"),
        (["--plant", "two-coil", "--voltage", "3"], "argument --voltage: the two-coil plant's operating point is set by --gap"),
        (["--duty2", "0.2"], "argument --duty2: only with --plant two-coil"),
        (["--plant", "two-coil", "--duty2", "1.5"], "duty2 1.5 is outside winding 2's drive range [0, 1]"),
        (["--plant", "two-coil", "--duty2", "0.9"], "winding 2 alone pulls harder than the ball's weight"),
        (["--plant", "two-coil", "--step", "0.1"], "step must hold 2 value(s)"),
        (["--plant", "two-coil", "--dx0", "0.001,0,0"], "x0 must hold 4 values"),
        (["--step", "6"], "outside the drive's range"),
        (["--voltage", "13"], "needs duty > 1"),
        (["--step", "nan"], "expected finite numbers"),
        (["--step", "a,b"], "argument --step: expected comma-separated numbers, got 'a,b'"),
        (["--preset", "mls", "--duty", "1.5"], "duty 1.5 is outside the drive's [0, 1]"),
        (["--voltage", "abc"], "argument --voltage: expected a number, got 'abc'"),
        (["--dx0", "0.01,0"], "x0 must hold 3 values"),
        (["--duration", "0"], "expected a finite number > 0"),
        (["--preset", "nope"], "invalid choice"),
        (["--gap", "0.01", "--duty", "0.5"], "not allowed with argument"),
        (["--plant", "two-coil", "--step", "0,0"], "every input's step is 0 and no --dx0 is given: nothing would move"),
        # a CLI fuzz pass (cli27): the count ran to 300 digits
        (["--dt", "1e-300"], "duration 2 s at dt 1e-300 s needs 2e+300 samples; at most 1000000 are allowed"),
        # a YAML error's lines and argparse's usage block: the error is one line, as train.py's
        (["--preset", "__BAD_YAML__"], "is not valid YAML: while parsing a flow sequence"),
    ],
)
def test_report_refuses_bad_input_before_writing(argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    (tmp_path / "bad.yaml").write_text("[1\n")
    with pytest.raises(SystemExit) as exit_info:
        analysis.main([*(a.replace("__BAD_YAML__", str(tmp_path / "bad.yaml")) for a in argv), "--out", str(out)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("python -m maglev_gym.analysis: error: ") and err.count("\n") == 1, err
    assert not out.exists()


def test_report_refuses_an_out_path_that_is_a_file(tmp_path, capsys):
    target = tmp_path / "taken"
    target.write_text("keep me")
    with pytest.raises(SystemExit):
        analysis.main(["--out", str(target)])
    assert "--out: expected a folder, got the file" in capsys.readouterr().err
    assert target.read_text(encoding="utf-8") == "keep me"


def test_a_failed_write_leaves_no_half_written_folder(tmp_path, monkeypatch):
    p = physics.preset("textbook")
    eq = physics.equilibrium(p, voltage=7.0)
    a = analysis.analyse(p, eq, step=0.01, duration=0.02)

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(analysis, "_plot_pole_zero", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        analysis.write_outputs(a, tmp_path / "run")
    assert list(tmp_path.iterdir()) == []


def _fenced_blocks(text: str, language: str) -> list[str]:
    """The fenced code blocks of ``text`` whose info string is ``language``."""
    blocks, lang, lines = [], None, []
    for line in text.splitlines():
        if lang is None and line.startswith("```"):
            lang, lines = line[3:].strip(), []
        elif lang is not None and line.strip() == "```":
            if lang == language:
                blocks.append("\n".join(lines))
            lang = None
        elif lang is not None:
            lines.append(line)
    return blocks


def test_docs_analysis_examples_run_as_pasted(tmp_path, capsys):
    text = (ROOT / "docs" / "analysis.md").read_text(encoding="utf-8")
    code = _fenced_blocks(text, "python")
    assert code
    for block in code:
        exec(compile(block, "docs/analysis.md", "exec"), {})
    commands = [line for block in _fenced_blocks(text, "bash") for line in block.splitlines() if line.strip()]
    assert len(commands) == 3
    for k, line in enumerate(commands):
        words = shlex.split(line)
        assert words[:3] == ["python", "-m", "maglev_gym.analysis"], line
        args = words[3:]
        if "--out" in args:  # the docs' folder, redirected into the test's
            args[args.index("--out") + 1] = str(tmp_path / f"out{k}")
        assert analysis.main(args) == 0
    out = capsys.readouterr().out
    for line in _fenced_blocks(text, "")[0].splitlines():  # the closed form the docs quote
        formula = line.split("=", 1)[1].strip()
        assert f"= {formula}" in out, line


def test_an_output_folder_gets_the_mode_a_new_folder_gets(tmp_path):
    import os
    import stat

    from maglev_gym.outputs import write_folder

    umask = os.umask(0o022)
    try:  # rendered in a staging folder, moved into place: not mkdtemp's 0700
        write_folder(tmp_path / "out", lambda folder: (folder / "table.md").write_text("x"))
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == 0o755
    assert (tmp_path / "out" / "table.md").read_text(encoding="utf-8") == "x"


def test_an_existing_output_folder_on_its_own_file_system_is_written(tmp_path, monkeypatch):
    """The staging folder lay beside ``out``: where ``out`` is a mount point (a container's
    bound results folder) each move into it crossed file systems and failed with EXDEV once
    the whole render was done, and beside ``--out .`` is the current folder's parent, which
    the writability check never tried. An existing folder stages inside itself."""
    import errno
    import os

    from maglev_gym import outputs

    out = tmp_path / "mounted"
    out.mkdir()
    (out / "report.txt").write_text("earlier")
    real = os.replace

    def replace(src, dst):  # ``out`` on another file system: no rename from outside into it
        inside = [out.resolve() in Path(p).resolve().parents for p in (src, dst)]
        if inside[0] != inside[1]:
            raise OSError(errno.EXDEV, "Invalid cross-device link")
        real(src, dst)

    monkeypatch.setattr(outputs.os, "replace", replace)
    assert outputs.write_folder(out, lambda folder: (folder / "report.txt").write_text("new")) == [out / "report.txt"]
    assert (out / "report.txt").read_text(encoding="utf-8") == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["mounted"]
    assert sorted(p.name for p in out.iterdir()) == ["report.txt"]
    monkeypatch.chdir(out)  # ``.``: nothing made in its parent
    outputs.write_folder(".", lambda folder: (folder / "report.txt").write_text("again"))
    assert (out / "report.txt").read_text(encoding="utf-8") == "again" and sorted(p.name for p in tmp_path.iterdir()) == ["mounted"]


def test_a_file_is_replaced_whole_by_concurrent_writers_with_a_new_file_s_mode(tmp_path):
    """Each writer of one file writes its own temporary file (a fixed name had two writers
    remove each other's), renamed over the file; a failed write leaves the file as it was."""
    import os
    import stat
    import threading

    from agents.serialization import write_json
    from maglev_gym.outputs import replaced_file

    path, errors = tmp_path / "report.json", []

    def writer(k: int) -> None:
        try:
            for j in range(200):
                write_json(path, {"writer": k, "j": j, "pad": "x" * 2000})
        except OSError as err:
            errors.append(err)

    umask = os.umask(0o022)
    try:
        threads = [threading.Thread(target=writer, args=(k,)) for k in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        os.umask(umask)
    assert errors == [] and json.loads(path.read_text(encoding="utf-8"))["j"] == 199
    assert stat.S_IMODE(path.stat().st_mode) == 0o644 and sorted(p.name for p in tmp_path.iterdir()) == ["report.json"]
    with pytest.raises(RuntimeError), replaced_file(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("stopped")
    assert json.loads(path.read_text(encoding="utf-8"))["j"] == 199 and len(list(tmp_path.iterdir())) == 1


def test_a_temporary_name_another_writer_holds_is_left_to_it(tmp_path, monkeypatch):
    """Should the random name be taken, the write fails, and the other writer's file stays."""
    import secrets

    from maglev_gym.outputs import replaced_file

    monkeypatch.setattr(secrets, "token_hex", lambda n: "0" * (2 * n))
    theirs = tmp_path / f".report.{'0' * 16}.json"
    theirs.write_text("theirs")
    with pytest.raises(FileExistsError), replaced_file(tmp_path / "report.json"):
        pass
    assert theirs.read_text(encoding="utf-8") == "theirs" and not (tmp_path / "report.json").exists()


def test_negative_values_in_scientific_notation_and_duty2_zero_are_read(capsys):
    """argparse took ``-1e-3`` and ``-0.001,0,0`` for options ('expected one argument'), and
    ``--duty2 0`` was refused although the API holds winding 2 off with it."""
    assert analysis.main(["--voltage", "7", "--step", "-1e-3", "--duration", "0.05"]) == 0
    assert "the step u - u0 = -0.001 V" in capsys.readouterr().out
    assert analysis.main(["--voltage", "7", "--dx0", "-0.001,0,0", "--duration", "0.05"]) == 0
    assert "from x(0) - x0 = (-0.001, 0, 0)" in capsys.readouterr().out
    assert analysis.main(["--plant", "two-coil", "--duty2", "0", "--duration", "0.05"]) == 0


def test_two_coil_equilibrium_names_the_winding_voltages_under_input_duty(capsys):
    """With ``--input duty`` the two-coil report labelled the equilibrium's winding voltages
    with the duty inputs' names: ``winding voltages (w1, w2)0 = (0.4937, 3.657) V``."""
    assert analysis.main(["--plant", "two-coil", "--input", "duty", "--duty2", "0.3", "--duration", "0.05"]) == 0
    text = capsys.readouterr().out
    assert "winding voltages (u1, u2)0 = (0.493696, 3.657) V, duties (w1, w2)0 = (0.0405, 0.3)" in text
    assert "(w1, w2)0 = (0.493696" not in text


def test_the_equilibrium_is_found_for_a_duty(capsys):
    """--duty (the one operating-point option no test gave): the gap that duty holds."""
    assert analysis.main(["--preset", "mls", "--duty", "0.5", "--duration", "0.05"]) == 0
    assert "coil voltage u0 = 6.095 V, duty w0 = 0.5" in capsys.readouterr().out


def test_a_kill_while_a_folder_is_written_removes_it_and_exits_130(tmp_path, capsys):
    """SIGTERM stopped the analysis and calibration commands where they stood, leaving the
    hidden staging folder of their report behind: :func:`run_command` turns it into Ctrl-C's
    KeyboardInterrupt, which :func:`write_folder` cleans up after."""
    import os
    import signal

    from maglev_gym.outputs import run_command, write_folder

    def render(folder):
        (folder / "report.txt").write_text("half")
        os.kill(os.getpid(), signal.SIGTERM)

    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with pytest.raises(SystemExit) as exit_info:
            run_command(lambda: write_folder(tmp_path / "out", render) and 0, "analysis:")
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    assert exit_info.value.code == 130 and list(tmp_path.iterdir()) == []
    assert capsys.readouterr().err.strip() == "analysis: interrupted: nothing written"


def test_an_interrupted_folder_leaves_none_of_the_parents_it_made(tmp_path):
    """``--out results/board/today`` (parents missing) stopped part way: the staging folder went,
    the parents made for it stayed, empty; a parent that was there stays."""
    from maglev_gym.outputs import write_folder

    def render(folder):
        (folder / "leaderboard.md").write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_folder(tmp_path / "results" / "board" / "today", render)
    assert list(tmp_path.iterdir()) == []


def test_a_full_disk_while_a_folder_is_written_is_one_line_and_removes_it(tmp_path, capsys):
    """A disk that filled up while the leaderboard (or an analysis) wrote its folder ended the
    command in a traceback of the write; it is one line, exit status 1, the folder as it was."""
    import errno

    from maglev_gym.outputs import run_command, write_folder

    def render(folder):
        (folder / "leaderboard.md").write_text("half")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(SystemExit) as exit_info:
        run_command(lambda: write_folder(tmp_path / "out", render) and 0, "[leaderboard]", "--out is as it was")
    assert exit_info.value.code == 1 and list(tmp_path.iterdir()) == []
    assert capsys.readouterr().err.strip() == "[leaderboard] cannot write: [Errno 28] No space left on device; --out is as it was"


def test_nonlinear_run_bar_only_on_a_terminal(capsys, monkeypatch):
    # 20 001 samples: past the bar's threshold; piped or in a log file (stderr no terminal)
    # tqdm's \r-redrawn lines would be noise beside the report
    argv = ["--preset", "textbook", "--voltage", "7", "--step", "0.01", "--dt", "1e-4"]
    assert analysis.main(argv) == 0
    assert "nonlinear run" not in capsys.readouterr().err
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert analysis.main(argv) == 0
    assert "nonlinear run:" in capsys.readouterr().err


class _RaisingTty:
    """A stream whose ``isatty`` raises ``error`` (a terminal gone: ``OSError``)."""

    def __init__(self, error):
        self.error = error

    def isatty(self):
        raise self.error


def test_is_terminal_is_false_for_a_stream_that_cannot_say_and_true_for_a_terminal():
    """One test of a terminal for the progress bars and notices (the compile notice, the
    analysis's and the leaderboard's bars, train.py's, the training callback's stdout redirect):
    no stream, one without ``isatty``, a closed one (``ValueError``), one whose terminal is gone
    (``OSError``) and a file are no terminal; a pseudo-terminal is one."""
    import errno
    import io
    import os

    from maglev_gym.outputs import is_terminal

    closed = io.StringIO()
    closed.close()
    for stream in (None, object(), closed, _RaisingTty(OSError(errno.EIO, "Input/output error")), io.StringIO()):
        assert is_terminal(stream) is False, stream
    assert is_terminal(type("Tty", (), {"isatty": lambda self: 1})()) is True  # a truthy answer as a bool
    if not hasattr(os, "openpty"):
        pytest.skip("no pseudo-terminals here")
    leader, follower = os.openpty()
    with os.fdopen(follower, "w") as tty:
        assert is_terminal(tty) is True
    os.close(leader)


def test_the_nonlinear_run_bar_is_left_out_on_a_closed_stderr(monkeypatch):
    """A closed stderr (a daemon's) raised ``ValueError`` from the bar's terminal test."""
    import io

    closed = io.StringIO()
    closed.close()
    monkeypatch.setattr(sys, "stderr", closed)
    assert analysis._progress_bar() is None


def test_the_plot_writers_keep_the_callers_backend_and_figures(tmp_path):
    """A notebook calls the writers with its inline backend on and figures of its own open
    (``svg`` stands in for the inline backend here): they leave both as they were and no
    figure of theirs open. They called ``matplotlib.use("Agg")``, which turned a notebook's
    inline plots off for the rest of its kernel."""
    code = f"""
import matplotlib
matplotlib.use("svg")
import matplotlib.pyplot as plt
from pathlib import Path
from maglev_gym import analysis, physics
from agents import leaderboard
mine = plt.figure()
p = physics.preset("mls")
a = analysis.analyse(p, physics.equilibrium(p, gap=0.008), step=0.01, duration=0.05)
analysis.write_outputs(a, {str(tmp_path / "run")!r})
leaderboard.plot_deviation({{"lqr": [1.0, 0.5]}}, Path({str(tmp_path / "sweep.png")!r}), deviations=(0.1, 0.2))
print(matplotlib.get_backend(), plt.get_fignums() == [mine.number])
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["svg", "True"]
    assert (tmp_path / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "run" / "pole_zero.png").read_bytes()[:4] == b"\x89PNG"


def test_the_command_line_analyses_a_bipolar_drive_and_refuses_it_on_a_one_way_one(capsys):
    """--bipolar is the env's drive={"bipolar": True}: hafner's H-bridge holds the ball with a
    negative duty and current (the command line refused any duty below 0, which the physics API
    and the env take); on a calibrated rig's one-way drive it is refused as the env refuses it."""
    assert analysis.main(["--preset", "hafner", "--bipolar", "--duty", "-0.3", "--duration", "0.02"]) == 0
    out = capsys.readouterr().out
    assert "i = -1.5411 A" in out and "coil voltage u0 = -18 V, duty w0 = -0.3" in out
    with pytest.raises(SystemExit):
        analysis.main(["--preset", "hafner", "--duty", "-0.3"])
    assert "duty -0.3 is outside the drive's [0, 1]; --bipolar analyses a bipolar drive" in capsys.readouterr().err
    rig = str(Path(__file__).resolve().parents[1] / "data" / "uaq-levitador" / "rig.yaml")
    with pytest.raises(SystemExit):
        analysis.main(["--preset", rig, "--bipolar"])
    err = capsys.readouterr().err
    assert f"--bipolar: preset {rig!r} has a one-way drive (unipolar, knee" in err and "allowed: a preset with an affine drive" in err
    with pytest.raises(ValueError, match=r"drive bipolar=True: preset '.*rig\.yaml' has a one-way drive"):
        gym.make("MagLev-v0", preset=rig, drive={"bipolar": True})


def test_the_bipolar_refusal_names_the_one_way_drive_the_plant_has():
    """A knee alone makes a drive one-way (its volts never go negative) but not ``unipolar``: the
    refusal said "unipolar" of any one-way drive, a field this plant does not have set."""
    knee = physics.preset("textbook").replace(u_knee=0.5)
    with pytest.raises(ValueError, match=r"has a one-way drive \(knee 0\.5 V\)") as info:
        knee.with_bipolar_drive("--bipolar")
    assert "unipolar" not in str(info.value)
    with pytest.raises(ValueError, match=r"has a one-way drive \(unipolar, knee 0 V\)"):
        physics.preset("textbook").replace(unipolar=True).with_bipolar_drive("--bipolar")


def test_the_step_plot_says_what_its_dotted_lines_mark(tmp_path, captured_figures):
    """The dotted lines labelled "1 %" and "10 %" are where linear and nonlinear gaps part:
    the legend says so (the plot alone left a reader to guess)."""
    figures = captured_figures(analysis)
    p = physics.preset("textbook")
    a = analysis.analyse(p, physics.equilibrium(p, voltage=7.0), step=0.01)
    analysis.write_outputs(a, tmp_path / "run")
    top = figures[0].axes[0]
    labels = [t.get_text() for t in top.get_legend().get_texts()]
    assert "the gaps differ by (% of the excursion)" in labels
    assert labels.count("the gaps differ by (% of the excursion)") == 1  # one entry for both lines

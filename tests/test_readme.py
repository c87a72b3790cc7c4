"""The README is current: its python snippets run as pasted, its first command is the CI's,
it names only options and files that exist, and it stays short."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _blocks(language: str, text: str = README) -> list[str]:
    """The fenced code blocks of ``language`` (```python blocks are python; ```bash and the
    others are shell or text, not run)."""
    return re.findall(rf"^```{language}\n(.*?)^```", text, flags=re.M | re.S)


def test_every_python_snippet_runs_as_pasted(tmp_path):
    """The README's python blocks and those of the training reference it links to."""
    blocks = _blocks("python")
    assert len(blocks) >= 3
    blocks += _blocks("python", (ROOT / "docs" / "training.md").read_text(encoding="utf-8"))
    # one interpreter, one fresh namespace per block (each must stand alone), in a scratch folder
    script = "\n".join(
        ["import traceback", f"blocks = {blocks!r}",
         "for k, code in enumerate(blocks):",
         "    try:",
         "        exec(compile(code, f'README python block {k + 1}', 'exec'), {'__name__': '__main__'})",
         "    except BaseException:",
         "        traceback.print_exc()",
         "        raise SystemExit(f'README python block {k + 1} failed')"])
    # TMPDIR too: docs/training.md's tempfile.mkdtemp() run stayed in the system's /tmp after every test run
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path),
                               "TMPDIR": str(scratch),
                               **{k: v for k, v in os.environ.items() if k == "NUMBA_CACHE_DIR"}}, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    assert list(scratch.glob("*/ppo/MagLev-v0_1/MagLev-v0.zip")), "the snippets' temporary run is not in the test's folder"


def test_the_first_command_is_the_ci_command():
    ci = [line for line in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines() if line.startswith("pip install")]
    assert ci == ["pip install torch==2.13.0 && pip install -e \".[dev]\" && python -m pytest -q"]
    first = [line for line in _blocks("bash")[0].splitlines() if not line.startswith("#")]
    assert first[0] == ci[0]
    assert first[1] == "python train.py --algo sac"  # then the main job


def test_the_training_section_names_only_options_train_py_has():
    import train

    options = {s for action in train.build_parser()._actions for s in action.option_strings}
    section = ""
    for heading in ("## Training", "## Tuning across machines"):
        start = README.index(heading)
        section += README[start:README.index("\n## ", start + 1)].replace("tensorboard --logdir", "")
    named = set(re.findall(r"(?<![\w-])(--?[a-z][a-z-]*)", section)) - {"-params", "-i", "-n", "-f", "-tb", "-v", "-h", "-P"}
    named = {n for n in named if n.startswith("--")}
    assert named <= options, sorted(named - options)


def test_named_files_and_modules_exist_and_the_readme_is_short():
    for path in set(re.findall(r"`((?:benchmarks|agents|docs|maglev_gym)/[\w./-]+)`", README)) | set(
            re.findall(r"python (benchmarks/\w+\.py)", README)):
        assert (ROOT / path).exists(), path
    assert "agents.sb3" not in README and "load_policy" not in README
    assert len(README.splitlines()) < 300


def test_the_observation_table_lists_the_components_in_order_with_their_scalings():
    """The README's observation table: maglev_gym.envs.core.SENSOR_OBS in index order, each
    row with the scaling the env applies (tests/test_env.py pins the formulas): the previous duty
    ``2 w - 1`` but a bipolar drive's ``w`` itself, the error integral per ``integral_time`` and
    the ADC's range ``v_range`` (it read "integral of V - V(r)", volt-seconds; and "10 V", the
    default range, where a ``sensor`` option sets another)."""
    from maglev_gym.envs.core import SENSOR_OBS

    table = re.findall(r"^\| (\d) \| `(\w+)` \| (.*) \|$", README, flags=re.M)
    assert [(int(k), name) for k, name, _ in table] == list(enumerate(SENSOR_OBS))
    rows = {name: what for _, name, what in table}
    assert "`2 w - 1`" in rows["prev_duty"] and "bipolar" in rows["prev_duty"]
    assert "dt / (integral_time v_range)" in rows["error_integral"]
    assert "`v_range`" in rows["sensor_voltage"] and "`current_range`" in rows["current"]


def test_the_leaderboard_paragraph_names_its_options_and_only_those():
    """The leaderboard's options the README names exist, and it names the two a reader needs to
    play its own claims: ``--preset`` (the ``hafner`` result) and ``-o`` (where the tables go
    other than ``results/``; it named neither)."""
    from agents.leaderboard import build_parser

    options = {s for action in build_parser()._actions for s in action.option_strings}
    start = README.index("**Leaderboard**")
    paragraph = README[start:README.index("\n\n", start)]
    named = set(re.findall(r"(?<![\w-])(--?[a-zA-Z][a-z-]*)", paragraph.split("Score =")[0].replace("python -m", "")))
    assert named <= options, sorted(named - options)
    assert {"--preset", "-o"} <= named


def test_every_effect_is_listed_wherever_the_effects_are_listed():
    """docs/architecture.md's "Adding an effect": the README's effects table, docs/effects.md's
    sections and the docstrings that list the effects name every one of
    ``physics.effects.EFFECT_NAMES`` (the plant's alone: ``PLANT_EFFECTS``), in order where
    they are tables."""
    from maglev_gym import physics
    from maglev_gym.envs import MagLevEnv
    from maglev_gym.physics.effects import EFFECT_NAMES, PLANT_EFFECTS

    start = README.index("| effect | model |")
    table = README[start:README.index("\n\n", start)]
    rows = re.findall(r"^\| (`\w+`(?:, `\w+`)*) \|", table, flags=re.M)
    assert [name for row in rows for name in re.findall(r"`(\w+)`", row)] == list(EFFECT_NAMES)
    effects_md = (ROOT / "docs" / "effects.md").read_text(encoding="utf-8")
    sections = re.findall(r"^### (.*)$", effects_md, flags=re.M)
    assert [name for heading in sections for name in re.findall(r"`(\w+)`", heading.split(":")[0])] == list(EFFECT_NAMES)
    for where, doc, names in (("MagLevEnv", MagLevEnv.__doc__, EFFECT_NAMES),
                              ("maglev_gym.physics", physics.__doc__, PLANT_EFFECTS),
                              ("maglev_gym.physics.dynamics", physics.dynamics.__doc__, PLANT_EFFECTS),
                              ("maglev_gym.physics.effects", physics.effects.__doc__, EFFECT_NAMES)):
        missing = [name for name in names if f"``{name}``" not in doc]
        assert not missing, (where, missing)


def test_every_place_the_effect_checklist_names_is_real():
    """docs/architecture.md's "Adding an effect" names its places by their code names; each must
    be defined where the code is (a renamed table would leave a contributor looking for it), and
    the places a new state touches include the member record the env step carries it in
    (``MEMBER_DTYPE``: it said only ``FullState`` and dynamics' tables, and that
    ``envs/step.py`` does not change)."""
    doc = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    section = doc[doc.index("## Adding an effect"):doc.index("\n## ", doc.index("## Adding an effect") + 1)]
    # `NAME`, `module.NAME`, `Class.NAME`, `NAME[key]`, `NAME = ...`: the last dotted name
    names = {re.split(r"[\[ =(]", m.split("::")[-1])[0].split(".")[-1] for m in re.findall(r"`([^`]+)`", section)}
    names = {n for n in names if re.fullmatch(r"[A-Za-z_]\w+", n) and ("_" in n or n[0].isupper())}  # not `T`, `-F v`
    sources = "\n".join(p.read_text(encoding="utf-8") for folder in ("maglev_gym", "agents", "tests", "benchmarks")
                        for p in (ROOT / folder).rglob("*.py"))
    # a def, a class, an assignment, a record dtype's field (("lag_on", "b1")) or a table's key ("i_e": 3)
    found = re.findall(r'^\s*(?:def|class) (\w+)|^\s*(\w+)\s*(?::[^=\n]*)?=|\(\s*"(\w+)",\s*"[a-z]\d*"|"(\w+)":',
                       sources, flags=re.M)
    defined = {name for groups in found for name in groups if name}
    assert len(names) > 30 and not sorted(names - defined), sorted(names - defined)
    new_state = section[section.index("A new state also"):section.index("5. **Randomisation**")]
    assert "MEMBER_DTYPE" in new_state and "envs/step.py" in new_state


def test_the_lqr_docstring_leaves_the_suite_tallies_to_the_docs():
    """agents.lqr's docstring said the LQR loses "2 now" of the `rig` scenario's 100 episodes where
    the README's table says 3: tallies in a docstring go stale as the suite changes; the README
    and docs/experiments.md hold them."""
    import agents.lqr

    assert not re.search(r"\d+ of 100|\d+ now\b", agents.lqr.__doc__)
    assert "The LQR's start at rest" in (ROOT / "docs" / "experiments.md").read_text(encoding="utf-8")


def test_the_rig_losses_the_text_gives_match_the_realistic_table():
    """The text said `lqr` drops 2 of the `rig` scenario's 100 where its table says 97 % (3)."""
    header = next(line for line in README.splitlines() if line.startswith("| rank | entry | score |") and "warm-coil" in line)
    col = [c.strip() for c in header.strip("|").split("|")].index("rig")
    table = README[README.index(header):].split("\n\n")[0].splitlines()[2:]
    for entry, said in (("lqr", r"`lqr` still drops (\d+) of the 100"),):
        row = next(r for r in table if f"| {entry} |" in r)
        success = float([c.strip() for c in row.strip("|").split("|")][col].split("/")[0])
        assert int(re.search(said, README).group(1)) == round(100 - success)

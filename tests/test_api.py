"""The public API surface: every ``__all__`` of maglev_gym and agents names what its module
holds, each exported function and class says what it does, the names the README and docs/
point users at import from the paths they give, and the version is pyproject's."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import agents
import maglev_gym

ROOT = Path(__file__).resolve().parents[1]
MODULES = sorted(
    [pkg.__name__ for pkg in (maglev_gym, agents)]
    + [m.name for pkg in (maglev_gym, agents) for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")
       if not m.name.endswith(".__main__")])


@pytest.mark.parametrize("name", MODULES)
def test_every_name_in_all_imports_and_is_public_and_documented(name):
    """``from module import *`` works (each ``__all__`` name exists, once, none private), and
    each exported function and class has a docstring (``agents.leaderboard.main`` and
    ``agents.cli.positive_integer`` had none: ``help()`` showed only a signature)."""
    module = importlib.import_module(name)
    names = getattr(module, "__all__", None)
    if names is None:
        assert name == "agents", f"{name} has no __all__"
        return
    assert len(set(names)) == len(names), f"{name}.__all__ repeats a name"
    namespace: dict = {}
    exec(f"from {name} import *", namespace)
    for n in names:
        assert n in namespace, f"{name}.__all__ names {n!r}, which it does not hold"
        assert not n.startswith("_") or n == "__version__", f"{name}.__all__ exports the private {n!r}"
        obj = getattr(module, n)
        if inspect.isclass(obj) or inspect.isfunction(obj) or hasattr(obj, "py_func"):
            assert inspect.getdoc(obj), f"{name}.{n} has no docstring"


def _doc_references() -> list[tuple[str, str]]:
    """``(where, dotted name)`` of every ``from X import Y`` and backticked ``X.Y`` the README
    and docs/ give for maglev_gym, agents or ``physics`` (the README's ``from maglev_gym import
    physics``); docs/experiments.md is the history, naming what the code was then."""
    refs = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        if path.name == "experiments.md":
            continue
        for k, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            where = f"{path.name}:{k}"
            for m in re.finditer(r"from\s+((?:maglev_gym|agents)[\w.]*)\s+import\s+([\w, ]+)", line):
                refs += [(where, f"{m.group(1)}.{n.strip()}") for n in m.group(2).split(",") if n.strip()]
            for code in re.findall(r"`([^`]+)`", line):
                for m in re.finditer(r"(?<![\w./-])((?:maglev_gym|agents|physics)(?:\.\w+)+)(?![\w/-])", code):
                    if not re.search(r"\.(py|md|yml|yaml|json|csv|txt)$", m.group(1)):
                        refs.append((where, m.group(1)))
    return refs


def test_the_names_the_docs_give_import_from_their_paths_and_are_exported():
    """Each resolves (a module, or an attribute of the longest module prefix) and, where the
    module has an ``__all__``, is in it (docs/calibration.md points at
    ``physics.preset_file.SCALE_LIMITS``, which that module's ``__all__`` left out)."""
    refs = _doc_references()
    assert len(refs) > 40
    problems = []
    for where, dotted in refs:
        parts = ("maglev_gym." + dotted if dotted.startswith("physics.") else dotted).split(".")
        for k in range(len(parts), 0, -1):
            try:
                obj = importlib.import_module(".".join(parts[:k]))
            except ImportError:
                continue
            owner, rest = obj, parts[k:]
            break
        else:
            problems.append(f"{where}: {dotted} (no module)")
            continue
        for p in rest:
            if not hasattr(obj, p):
                problems.append(f"{where}: {dotted} ({'.'.join(parts[:k])} has no {p!r})")
                break
            obj = getattr(obj, p)
        else:
            if rest and hasattr(owner, "__all__") and rest[0] not in owner.__all__:
                problems.append(f"{where}: {dotted} (not in {owner.__name__}.__all__)")
    assert not problems, "\n".join(problems)


def test_the_version_is_pyprojects():
    version = re.search(r'^version = "([^"]+)"', (ROOT / "pyproject.toml").read_text(encoding="utf-8"), flags=re.M).group(1)
    assert maglev_gym.__version__ == version


def test_the_subpackages_are_reached_from_a_bare_import_without_importing_them_early():
    """The README's ``help(maglev_gym.envs.MagLevEnv)`` failed after ``import maglev_gym`` alone
    (AttributeError: the package does not import its envs until a ``gym.make``); they come on
    first use, and the bare import still leaves them out."""
    import subprocess
    import sys

    code = ("import sys, maglev_gym; assert 'maglev_gym.envs' not in sys.modules; "
            "assert maglev_gym.envs.MagLevEnv.__name__ == 'MagLevEnv'; "
            "assert callable(maglev_gym.calibration.load) and callable(maglev_gym.analysis.main)")
    subprocess.run([sys.executable, "-c", code], check=True)

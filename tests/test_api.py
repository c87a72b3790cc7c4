"""The public API surface: every ``__all__`` of maglev_gym and agents names what its module
holds, each exported function and class says what it does, the names the README and docs/
point users at import from the paths they give, and the version is pyproject's."""

from __future__ import annotations

import dataclasses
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


def _args_names(doc: str, heading: str) -> list[str] | None:
    """The names a Google-style ``Args:``/``Attributes:`` section lists (``a, b: ...`` lists
    two), or None without one."""
    lines, names = doc.splitlines(), None
    for k, line in enumerate(lines):
        if line.strip() != heading:
            continue
        names, base = names or [], None
        for entry in lines[k + 1:]:
            if not entry.strip():
                continue
            indent = len(entry) - len(entry.lstrip())
            base = indent if base is None else base
            if indent < base or re.fullmatch(r"[A-Z]\w*( \w+)?:", entry.strip()):
                break
            m = re.match(r"\s*(\*{0,2}\w+(?:, \*{0,2}\w+)*)( \(.*?\))?:(\s|$)", entry)
            if indent == base:
                assert m, f"{heading} entry {entry.strip()!r} names no parameter"
                names += [n.lstrip("*") for n in m.group(1).split(", ")]
    return names


def _exported(name: str):
    """``(qualified name, object)`` of every exported function and class of module ``name``
    that is defined in this project, and of those classes' public methods and properties."""
    module = importlib.import_module(name)
    for n in getattr(module, "__all__", []):
        obj = getattr(module, n)
        f = getattr(obj, "py_func", obj)
        if inspect.isfunction(f) and f.__module__.startswith(("maglev_gym", "agents")):
            yield f"{name}.{n}", f
        elif inspect.isclass(obj) and obj.__module__.startswith(("maglev_gym", "agents")):
            yield f"{name}.{n}", obj
            for mn, m in vars(obj).items():
                m = getattr(getattr(m, "__func__", m), "fget", getattr(m, "__func__", m))
                if not mn.startswith("_") and inspect.isfunction(m):
                    yield f"{name}.{n}.{mn}", m


@pytest.mark.parametrize("name", MODULES)
def test_args_sections_name_the_signatures_parameters(name):
    """A docstring's ``Args:`` lists exactly the parameters of the signature (``help()``
    readers take it for the reference), and a record's ``Attributes:`` only fields it has."""
    problems = []
    for qual, obj in _exported(name):
        doc = inspect.cleandoc(obj.__doc__ or "")
        init = vars(obj).get("__init__") if inspect.isclass(obj) else obj
        if inspect.isclass(obj) and init is None and dataclasses.is_dataclass(obj):
            init = obj
        documented = _args_names(doc, "Args:")
        if documented is not None and init is not None:
            real = [p for p in inspect.signature(init).parameters if p not in ("self", "cls")]
            if sorted(documented) != sorted(real):
                problems.append(f"{qual}: Args {documented}, signature {real}")
        attributes = _args_names(doc, "Attributes:") if inspect.isclass(obj) else None
        if attributes:
            fields = {f.name for f in dataclasses.fields(obj)} if dataclasses.is_dataclass(obj) else set()
            unknown = [a for a in attributes if a not in fields and not hasattr(obj, a)]
            if unknown:
                problems.append(f"{qual}: Attributes names {unknown}, which it does not have")
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("name", ["maglev_gym.physics", "maglev_gym.calibration", "maglev_gym.envs", "agents.evaluation"])
def test_the_public_methods_of_the_user_facing_exports_say_what_they_do(name):
    """``help()`` on a method or property showed only its signature: the inductance laws'
    ``L``, ``dL``, ``d2L`` (no unit), ``DriveMap.as_dict``/``from_dict``, ``FitOptions``'
    parameter names, ``Trajectories.error``... (inherited docstrings count)."""
    missing = [qual for qual, obj in _exported(name) if not inspect.getdoc(obj)]
    assert not missing, missing


@pytest.mark.parametrize("cls_name", ["MagLevEnv", "MagLevTwoCoilEnv"])
def test_the_env_docstrings_have_gymnasiums_sections_and_their_version_history(cls_name):
    """``help(MagLevEnv)`` reads as a Gymnasium env's page: its sections, a version history
    naming the registered version (it had none), and ``reset``/``step`` documented by the env
    (they showed Gymnasium's generic text, no option, no info key)."""
    import gymnasium

    from maglev_gym import envs

    cls = getattr(envs, cls_name)
    doc = inspect.getdoc(cls)
    sections = re.findall(r"^## (.+)$", doc, flags=re.M)
    assert sections[0] == "Description" and sections[-1] == "Version History", sections
    assert {"Action Space", "Observation Space", "Arguments"} <= set(sections)
    ids = [k for k, spec in gymnasium.registry.items() if spec.entry_point == f"maglev_gym.envs:{cls_name}"]
    history = doc[doc.index("## Version History"):]
    assert ids and all(f"* {k.rsplit('-', 1)[1]}:" in history for k in ids), (ids, history)
    for env_cls in (envs.MagLevEnv, envs.MagLevVectorEnv):
        for method in ("reset", "step"):
            own = vars(env_cls)[method].__doc__ or ""
            assert "info" in own, f"{env_cls.__name__}.{method} has no docstring of its own"
    assert all(f"``{key}``" in vars(envs.MagLevEnv)["reset"].__doc__ for key in ("reference", "state", "start_gap"))


def test_episode_metrics_names_every_metric_it_returns():
    """Its docstring said "every metric" and named only ``success``: each key, with its unit."""
    import numpy as np

    from agents.evaluation import Trajectories, episode_metrics

    z = np.full((1, 4), 0.008)
    tr = Trajectories(dt=0.002, gap=z, reference=z, duty=z, current=z, lengths=np.array([4]), terminated=np.array([False]))
    doc = inspect.getdoc(episode_metrics)
    assert all(f"``{key}``" in doc for key in episode_metrics(tr)), doc

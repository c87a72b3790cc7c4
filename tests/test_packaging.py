"""What the wheel and the source distribution hold, checked without building either: the
files the packages read by path are package data, and MANIFEST.in's folders ship the
checkout's own files, not what its runs left among them."""

from __future__ import annotations

import fnmatch
import os
import pathlib
import shutil

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("maglev_gym", "agents")
#: what numba and Python write beside the sources (never package data)
CACHE_FILES = ("*.py[cod]", "*.nbi", "*.nbc", "numba-sources.sha256", ".numba-sources.*.sha256")


def _package_data() -> dict[str, list[str]]:
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    with open(ROOT / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["tool"]["setuptools"]["package-data"]


def test_every_file_the_packages_read_by_path_is_package_data() -> None:
    """An installed wheel holds only the ``.py`` files and the package data: a file beside the
    sources that the code opens (the hyperparameter files, the search space) but no glob of
    ``package-data`` names is missing from ``pip install .``."""
    from agents.hyperparameters import HYPERPARAMS_DIR
    from agents.optimize import SEARCH_SPACES_FILE

    if ROOT not in HYPERPARAMS_DIR.parents:
        pytest.skip("agents imported from an installed copy, not this checkout")
    data = _package_data()
    read = [*HYPERPARAMS_DIR.rglob("*.yml"), SEARCH_SPACES_FILE]
    assert SEARCH_SPACES_FILE.is_file() and len(read) > 3
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*"):
            if path.is_file() and path.suffix != ".py" and not any(fnmatch.fnmatch(path.name, p) for p in CACHE_FILES):
                read.append(path)
    # setuptools globs each pattern in its package's folder (a "*" stays within one folder)
    shipped = {p.resolve() for package, globs in data.items() for glob in globs for p in (ROOT / package).glob(glob)}
    for path in read:
        assert path.resolve() in shipped, (f"{path.resolve().relative_to(ROOT)} is not in [tool.setuptools.package-data]: "
                                           f"the wheel lacks it")


def test_the_source_distribution_leaves_out_what_the_checkouts_runs_wrote(tmp_path, monkeypatch) -> None:
    """``recursive-include data *`` took every file under data/: a compiled module, numba's
    cache (a ``NUMBA_CACHE_DIR`` inside the tree), a log or a model left there went into the
    sdist a maintainer uploads. MANIFEST.in, applied as setuptools' sdist applies it, to the
    file list of a tree holding such files."""
    FileList = pytest.importorskip("setuptools.command.egg_info").FileList
    kept = ["data/uaq-levitador/rig.yaml", "data/uaq-levitador/LICENSE", "data/uaq-levitador/a.txt.gz",
            "data/inteco-mls/force.csv", "tests/test_x.py", "benchmarks/bench_x.py", "docs/img/x.png", "docs/x.md",
            "train.py", ".ci/run"]
    junk = ["data/uaq-levitador/__pycache__/x.cpython-311.pyc", "data/.numba_cache/envs_x/step.f-1.py311.nbi",
            "data/.numba_cache/envs_x/step.f-1.py311.1.nbc", "data/.numba_cache/maglev_gym_x/numba-sources.sha256",
            "data/calibrate.log", "data/logs/sac/MagLev-v0_1/MagLev-v0.zip", "data/logs/vecnormalize.pkl",
            "data/tb/events.out.tfevents.1.host", "tests/__pycache__/test_x.cpython-311.pyc", "benchmarks/x.pyc"]
    for name in [*kept, *junk, "LICENSE", "README.md"]:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes(b"")
    monkeypatch.chdir(tmp_path)  # FileList matches the files under the working directory
    files = FileList()
    files.findall()
    for line in (ROOT / "MANIFEST.in").read_text(encoding="utf-8").splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            files.process_template_line(line)
    listed = {pathlib.PurePath(f).as_posix() for f in files.files}
    assert set(kept) <= listed, sorted(set(kept) - listed)
    assert not listed & set(junk), sorted(listed & set(junk))


def test_the_source_distribution_holds_every_tracked_file() -> None:
    """MANIFEST.in names data/'s files by kind: a tracked file of another kind (or outside its
    folders) would be left out of the sdist, and the tests run from it. Each file git tracks,
    outside the packages (which setuptools adds itself), is matched."""
    import subprocess

    FileList = pytest.importorskip("setuptools.command.egg_info").FileList
    if not (ROOT / ".git").exists() or shutil.which("git") is None:
        pytest.skip("not a git checkout (an unpacked sdist)")
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    # setuptools adds these itself (the packages, pyproject.toml, the template); .gitignore stays out
    wanted = {f for f in tracked if f.split("/")[0] not in PACKAGES and f not in ("pyproject.toml", "MANIFEST.in", ".gitignore")}
    files = FileList()
    cwd = os.getcwd()
    try:
        os.chdir(ROOT)  # FileList's recursive-include matches the files under the working directory
        for line in (ROOT / "MANIFEST.in").read_text(encoding="utf-8").splitlines():
            if line.strip() and not line.lstrip().startswith("#"):
                files.process_template_line(line)
    finally:
        os.chdir(cwd)
    missing = wanted - {pathlib.PurePath(f).as_posix() for f in files.files}
    assert not missing, f"MANIFEST.in leaves out {sorted(missing)}"

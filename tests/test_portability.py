"""Windows and macOS, simulated on Linux: what those systems lack or refuse, taken away or made
to fail here (``os.register_at_fork``, ``os.getuid``, an unprivileged ``os.symlink``, a loaded
DLL that cannot be deleted, MinGW's ``-fPIC`` warning under ``-Werror``), and the text files
the package writes or reads named with their encoding (Windows' default is the locale's)."""

from __future__ import annotations

import ast
import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str, drop: tuple[str, ...] = (), **env: str) -> subprocess.CompletedProcess:
    environ = {**{k: v for k, v in os.environ.items() if k not in ("PYTEST_XDIST_WORKER", *drop)}, **env}
    environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=environ)


def test_the_package_imports_without_os_register_at_fork():
    """Windows' ``os`` has no ``register_at_fork`` (no fork): ``import maglev_gym`` must not need it.
    Both are taken away, as Windows lacks both: the standard library's ``random`` calls
    ``register_at_fork`` where ``os.fork`` exists, so taking the one alone failed the test in
    any interpreter that had not imported ``random`` at start-up (numpy's random imports it
    first, within ``import gymnasium``): it passed only where a site ``.pth`` hook had."""
    done = _python("import os; del os.register_at_fork, os.fork\nimport maglev_gym.envs; print('imported')")
    assert done.returncode == 0 and "imported" in done.stdout, done.stderr


def test_the_test_suite_configures_without_os_getuid():
    """Windows' ``os`` has no ``getuid``: tests/conftest.py (the README's first command) must not need it."""
    done = _python("import os, importlib.util; del os.getuid\n"
                   "spec = importlib.util.spec_from_file_location('c', 'tests/conftest.py')\n"
                   "spec.loader.exec_module(importlib.util.module_from_spec(spec)); print('configured')",
                   drop=("NUMBA_CACHE_DIR",), USERNAME="student")  # as a user runs it: the cache folder named after the user
    assert done.returncode == 0 and "configured" in done.stdout, done.stderr


def _needs_compiler():
    from agents.export.reference import compiler

    cc = compiler()
    if cc is None:
        pytest.skip("no C compiler")
    return cc


def test_the_c_export_compiles_with_a_mingw_like_compiler(tmp_path, monkeypatch):
    """MinGW's gcc warns that ``-fPIC`` is ignored for Windows, and ``-Werror`` makes that an
    error: on Windows the flag is not passed."""
    import agents.export.reference as reference
    from agents.export import export

    real = _needs_compiler()
    fake = tmp_path / "mingw-gcc"
    fake.write_text(f"#!{sys.executable}\nimport os, sys\n"
                    "if '-fPIC' in sys.argv and '-Werror' in sys.argv:\n"
                    "    sys.exit('cc1: error: -fPIC ignored for target (all code is position independent) [-Werror]')\n"
                    f"os.execv({real!r}, [{real!r}, *sys.argv[1:]])\n", encoding="utf-8")
    fake.chmod(0o755)
    export("lqr", c=tmp_path / "c", check_steps=0)
    monkeypatch.setattr(reference, "_WINDOWS", True, raising=False)
    assert reference.compile_c(tmp_path / "c", tmp_path / "maglev_policy.dll", cc=str(fake)).is_file()


def test_the_c_check_passes_where_a_loaded_library_cannot_be_deleted(tmp_path, monkeypatch):
    """Windows refuses to delete a DLL a process has loaded (ctypes never unloads one): the
    export's check must not fail on removing its temporary library."""
    from agents.export import export

    _needs_compiler()
    unlink = os.unlink

    def windows_unlink(path, *args, **kwargs):
        if str(path).endswith("libmaglev_policy.so"):
            raise PermissionError(errno.EACCES, "Access is denied", str(path))
        return unlink(path, *args, **kwargs)

    monkeypatch.setattr(os, "unlink", windows_unlink)
    monkeypatch.setattr(os, "remove", windows_unlink)
    report = export("lqr", c=tmp_path / "c", check_steps=20, check_envs=1)
    assert report["c_max_error"] is not None and (tmp_path / "c" / "maglev_policy.c").is_file()


def test_a_journal_storage_works_where_symlinks_need_a_privilege(tmp_path, monkeypatch):
    """Windows lets only an administrator make a symbolic link, Optuna's default journal lock
    (WinError 1314, optuna#4298): there the journal takes the O_EXCL lock file."""
    import optuna

    import agents.optimize as optimize

    def refused(*args, **kwargs):
        raise OSError(errno.EINVAL, "A required privilege is not held by the client")

    monkeypatch.setattr(os, "symlink", refused)
    monkeypatch.setattr(optimize, "_SYMLINKS_NEED_PRIVILEGE", True, raising=False)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(study_name="s", storage=optimize.open_storage(str(tmp_path / "study.log")))
    study.optimize(lambda trial: trial.suggest_float("x", 0, 1), n_trials=2)
    assert len(study.trials) == 2 and not (tmp_path / "study.log.lock").exists()


def _text_io_without_encoding(path: Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not isinstance(node, ast.Call) or any(k.arg == "encoding" for k in node.keywords):
            continue
        f = node.func
        if isinstance(f, ast.Attribute) and f.attr in ("read_text", "write_text"):
            found.append(f"{path.relative_to(ROOT)}:{node.lineno}: .{f.attr}()")
        elif isinstance(f, ast.Name) and f.id == "open":
            mode = node.args[1] if len(node.args) > 1 else next((k.value for k in node.keywords if k.arg == "mode"), None)
            if not (isinstance(mode, ast.Constant) and "b" in str(mode.value)):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}: open()")
    return found


def test_text_files_are_opened_with_an_encoding():
    """Without ``encoding=`` Python on Windows reads and writes the locale's code page (cp1252),
    not UTF-8: a hyperparameter file with a UTF-8 comment may not decode, a name outside the
    code page may not encode."""
    sources = [ROOT / "train.py", *sorted((ROOT / "agents").rglob("*.py")), *sorted((ROOT / "maglev_gym").rglob("*.py"))]
    assert [hit for path in sources for hit in _text_io_without_encoding(path)] == []

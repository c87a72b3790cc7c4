"""The stale-cache rule of ``maglev_gym._jit``: a changed source drops every cached function."""

from __future__ import annotations

import hashlib
import os
import pathlib

import numpy as np
import pytest

from maglev_gym import _jit


@pytest.mark.parametrize("layout", ["NUMBA_CACHE_DIR", "beside the sources", "user-wide"])
def test_cache_files_go_when_the_sources_change_and_stay_when_they_do_not(tmp_path, monkeypatch, layout):
    """In every place numba may cache (a read-only tree's functions go to its user-wide folder,
    where stale machine code once ran after an edit)."""
    envs = _jit.PACKAGE / "envs"
    # numba's locators under a cache directory: <folder name>_<sha1 of the folder's path>
    located = f"envs_{hashlib.sha1(str(envs).encode()).hexdigest()}"
    import numba

    monkeypatch.setattr(numba.config, "CACHE_DIR", "")  # numba's setting (the variable, or its config file)
    if layout == "NUMBA_CACHE_DIR":
        monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
        folders, stamp = _jit._cache_folders()[0]
        folder = tmp_path / located
    elif layout == "user-wide":
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
        folders, stamp = _jit._cache_folders()[-1]
        folder = tmp_path / "numba" / located
    else:  # a scratch copy of the layout: the package's real cache is left alone
        folders, stamp = [tmp_path / "envs" / "__pycache__"], tmp_path / "stamp"
        folder = folders[0]
    assert folder in folders
    monkeypatch.setattr(_jit, "_cache_folders", lambda: [(folders, stamp)])  # only this place is touched
    folder.mkdir(parents=True, exist_ok=True)
    cached = [folder / "step.member_step-63.py311.nbi", folder / "step.member_step-63.py311.1.nbc"]
    other = folder / "step.cpython-311.pyc"
    for path in cached + [other]:
        path.write_bytes(b"x")
    stamp.parent.mkdir(parents=True, exist_ok=True)
    stamp.write_text("the hash of older sources")
    _jit.invalidate_stale_cache()
    assert not any(path.exists() for path in cached) and other.exists()
    assert stamp.read_text(encoding="utf-8") == _jit._sources_hash()
    for path in cached:  # written again by numba under the current sources: kept
        path.write_bytes(b"x")
    _jit.invalidate_stale_cache()
    assert all(path.exists() for path in cached)


def test_a_function_numba_can_cache_nowhere_compiles_uncached_with_one_warning(monkeypatch):
    """An installed package read-only for its user and no writable user-wide folder either (a
    read-only home, a container's read-only file system): numba's ``cache=True`` raised
    ``RuntimeError`` at the decoration, so ``import maglev_gym`` failed."""
    import numba.core.caching as caching
    from numba.core.caching import NullCache

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # (its name in older numba: _CacheImpl)
    monkeypatch.setattr(impl, "_locator_classes", [])  # no locator finds a place it can write to
    monkeypatch.setattr(_jit, "_uncached_warned", False, raising=False)

    def doubled(x):
        return 2.0 * x

    with pytest.warns(RuntimeWarning, match="not cached.*NUMBA_CACHE_DIR") as caught:
        compiled = [_jit.jit(doubled), _jit.jit(inline="always")(doubled)]
    assert len([w for w in caught if "not cached" in str(w.message)]) == 1  # once a process
    for dispatcher in compiled:
        assert isinstance(dispatcher._cache, NullCache) and dispatcher(1.5) == 3.0


def test_the_uncached_warning_names_a_numba_cache_dir_that_cannot_be_written(monkeypatch):
    """With NUMBA_CACHE_DIR set (to a read-only folder) the warning said only "set
    NUMBA_CACHE_DIR to a writable folder", as if the variable had not been seen."""
    import numba
    import numba.core.caching as caching

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
    monkeypatch.setattr(impl, "_locator_classes", [])
    monkeypatch.setattr(_jit, "_uncached_warned", False, raising=False)
    monkeypatch.setattr(numba.config, "CACHE_DIR", "/read-only/numba-cache")

    def doubled(x):
        return 2.0 * x

    with pytest.warns(RuntimeWarning, match=r"NUMBA_CACHE_DIR='/read-only/numba-cache' cannot be written either; "
                                            r"set it to a writable folder"):
        _jit.jit(doubled)


def test_compiled_for_returns_the_compiled_version_for_the_arguments_types():
    import numba
    import numpy as np

    @numba.njit
    def scaled_sum(x, k):
        return k * x.sum()

    x = np.arange(4.0)
    code = _jit.compiled_for(scaled_sum, x, 2.0)  # compiles it: no call through numba's dispatch yet
    assert scaled_sum.signatures == [(numba.typeof(x), numba.float64)]
    assert code(x, 2.0) == scaled_sum(x, 2.0) == 12.0
    assert _jit.compiled_for(scaled_sum, x, 2.0) is code and len(scaled_sum.signatures) == 1  # looked up again


def test_a_new_cache_place_is_stamped_so_the_next_process_keeps_what_numba_writes(tmp_path, monkeypatch):
    """A fresh ``NUMBA_CACHE_DIR`` (no folder yet): the first process stamps it, numba fills it,
    and the next process keeps the files (it had deleted them, for want of a stamp, so every
    second run compiled again). Only the first place in numba's order is stamped."""
    first = ([tmp_path / "cache" / "envs_x"], tmp_path / "cache" / "maglev_gym_y" / "numba-sources.sha256")
    later = ([tmp_path / "user" / "envs_x"], tmp_path / "user" / "maglev_gym_y" / "numba-sources.sha256")
    monkeypatch.setattr(_jit, "_cache_folders", lambda: [first, later])
    _jit.invalidate_stale_cache()
    assert first[1].read_text(encoding="utf-8") == _jit._sources_hash() and not later[1].exists()
    first[0][0].mkdir(parents=True)
    cached = first[0][0] / "step.member_step-63.py311.nbi"
    cached.write_bytes(b"x")  # what numba wrote
    _jit.invalidate_stale_cache()
    assert cached.exists() and not later[1].exists()


def test_a_stamp_is_replaced_whole_or_not_at_all(tmp_path, monkeypatch):
    """A stamp written in place could be read half-written by a process starting meanwhile,
    which took it for stale sources and deleted the cache: written beside it and renamed over
    it, a failed rename leaves the old hash and no partial file."""
    stamp = tmp_path / "maglev_gym_y" / "numba-sources.sha256"
    assert _jit._write_stamp(stamp, "old") and stamp.read_text(encoding="utf-8") == "old"

    def failing_replace(src, dst):
        assert pathlib.Path(dst).read_text(encoding="utf-8") == "old"  # the new hash is complete beside it
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", failing_replace)
    assert not _jit._write_stamp(stamp, "new")
    assert stamp.read_text(encoding="utf-8") == "old" and sorted(p.name for p in stamp.parent.iterdir()) == [stamp.name]
    monkeypatch.undo()
    assert _jit._write_stamp(stamp, "new") and stamp.read_text(encoding="utf-8") == "new"
    assert sorted(p.name for p in stamp.parent.iterdir()) == [stamp.name]


def test_a_current_stamp_where_numba_cannot_write_does_not_keep_the_next_place_unstamped(tmp_path, monkeypatch):
    """A tree stamped once, then made read-only: numba caches in a later place, which is
    stamped (it was left without one, and the next process wiped what numba wrote there)."""
    first = ([tmp_path / "tree" / "__pycache__"], tmp_path / "tree" / "__pycache__" / "numba-sources.sha256")
    later = ([tmp_path / "user" / "envs_x"], tmp_path / "user" / "maglev_gym_y" / "numba-sources.sha256")
    first[0][0].mkdir(parents=True)
    first[1].write_text(_jit._sources_hash())
    monkeypatch.setattr(_jit, "_cache_folders", lambda: [first, later])
    monkeypatch.setattr(_jit, "_writable", lambda folder: folder != first[1].parent)  # the read-only tree
    _jit.invalidate_stale_cache()
    assert later[1].read_text(encoding="utf-8") == _jit._sources_hash()


@pytest.mark.parametrize("case", ["writable", "read-only", "read-only, a later place filled"])
def test_a_current_cache_this_process_cannot_write_to_warns_that_it_goes_unread(tmp_path, monkeypatch, case):
    """A cache warmed into an image's ``NUMBA_CACHE_DIR`` (or beside its sources), then run
    read-only or as another user: numba loads nothing from a folder it cannot write to, so
    every function compiled again (30 s) with no word of why. No warning where the place numba
    takes instead holds a cache already (a read-only install's user-wide one, from an earlier
    process: a warning at every import would be a false alarm)."""
    import warnings

    def filled_place(name: str) -> tuple[list[pathlib.Path], pathlib.Path]:
        folders = [tmp_path / name / "envs_x"]
        folders[0].mkdir(parents=True)
        (folders[0] / "step.step_one-63.py311.nbi").write_bytes(b"x")  # what the warm-up wrote
        stamp = tmp_path / name / "maglev_gym_y" / "numba-sources.sha256"
        stamp.parent.mkdir(parents=True)
        stamp.write_text(_jit._sources_hash())
        return folders, stamp

    places = [filled_place("image")]
    if case == "read-only, a later place filled":
        places.append(filled_place("user"))
    monkeypatch.setattr(_jit, "_cache_folders", lambda: places)
    monkeypatch.setattr(_jit, "_writable", lambda folder: case == "writable" or "user" in str(folder))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _jit.invalidate_stale_cache()
    unread = [w for w in caught if "reads only a cache it can write to" in str(w.message)]
    assert len(unread) == (1 if case == "read-only" else 0)
    if unread:
        assert str(tmp_path / "image") in str(unread[0].message) and "NUMBA_CACHE_DIR" in str(unread[0].message)


def test_the_unread_cache_warning_names_a_way_out_that_works_for_its_place(tmp_path) -> None:
    """A ``NUMBA_CACHE_DIR`` copied elsewhere still serves, so copying it is the advice there;
    the ``__pycache__`` folders beside a read-only install's sources are no ``NUMBA_CACHE_DIR``
    layout (numba finds nothing in a copy of them): there the advice is to warm a writable one."""
    import warnings

    advice = {}
    for place, folders in {"cache dir": [tmp_path / "cache" / "envs_x"],
                           "tree": [tmp_path / "site-packages" / "maglev_gym" / "__pycache__"]}.items():
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            _jit._warn_unread(folders)
        [w] = caught
        assert str(folders[0].parent) in str(w.message)
        advice[place] = str(w.message)
    assert "Copy the folder" in advice["cache dir"]
    assert "Copy the folder" not in advice["tree"] and "NUMBA_CACHE_DIR=FOLDER python -m maglev_gym.warm" in advice["tree"]


_AFTER_THE_WARM_UP = """
import collections, gymnasium as gym, numpy as np, numba.core.event as ev
compiled = collections.Counter()
class Compiles(ev.Listener):
    def on_start(self, event): pass
    def on_end(self, event):
        f = event.data["dispatcher"].py_func
        if f.__module__.startswith("maglev_gym."): compiled[f"{f.__module__}.{f.__qualname__}"] += 1
ev.register("numba:compile", Compiles())
import maglev_gym
from agents.lqr import make_lqr
from agents.evaluation import default_suite, realistic_suite, run_scenario, select
for env in (gym.make("MagLev-v0"), gym.make_vec("MagLev-v0", num_envs=64), gym.make("MagLev-v0", effects="all"),
            gym.make_vec("MagLev-v0", num_envs=40, effects="all"), gym.make("MagLevTwoCoil-v0")):
    env.reset(seed=0)
    env.step(env.action_space.sample())
for kw in ({}, {"effects": "all"}):  # NEXT_STEP: an ended member starts at the next step (start_outputs)
    env = gym.make_vec("MagLev-v0", num_envs=2, autoreset_mode="NextStep", max_episode_steps=1, **kw)
    env.reset(seed=0)
    for _ in range(2):
        env.step(env.action_space.sample())
env = gym.make("MagLev-v0")
obs, _ = env.reset(seed=0)
env.step(make_lqr(env)(obs))
for suite in (default_suite("mls", episodes=32), realistic_suite("mls", episodes=32)):
    run_scenario("lqr", select(suite, suite[0].name)[0])
print(dict(compiled))
"""


@pytest.mark.skipif(not os.environ.get("PYTEST_XDIST_WORKER"),
                    reason="needs the cache this run's warm-up wrote (tests/conftest.py, under pytest-xdist)")
def test_after_the_warm_up_the_envs_the_lqr_and_the_harness_compile_nothing(tmp_path):
    """``python -m maglev_gym.warm`` (the suite's warm-up too) left the LQR design's drive
    slope and the harness's reset with options to the first run, which compiled them, and a
    NEXT_STEP batched env's start of the members whose episode ended (``start_outputs``)."""
    import shutil
    import subprocess
    import sys

    from conftest import _WARM

    if not _WARM.is_dir():
        pytest.skip("the warm-up wrote no cache")
    shutil.copytree(_WARM, tmp_path / "cache")  # a copy: what this test's process compiles stays there
    root = str(pathlib.Path(_jit.__file__).parents[1])  # the package the warm-up compiled (its path names the cache)
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": path}
    done = subprocess.run([sys.executable, "-c", _AFTER_THE_WARM_UP], env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "{}", done.stdout


def test_a_process_whose_sources_were_edited_after_its_import_caches_nothing_more(monkeypatch):
    """Its code is the imported sources', while the stamp a later process renewed would vouch
    for the edited ones: a save from it would serve the old code to every process after it."""
    from numba.core.caching import NullCache

    from maglev_gym.physics import model

    dispatcher = model.drive_knee
    monkeypatch.setattr(dispatcher, "_cache", dispatcher._cache)  # restored after the test
    monkeypatch.setattr(_jit, "_IMPORTED_SOURCES", ())  # as if every source changed since the import
    monkeypatch.setattr(_jit, "_IMPORTED_HASH", "")
    monkeypatch.setattr(_jit._LISTENER, "warned", False)
    with pytest.warns(RuntimeWarning, match="sources changed since this process imported them"):
        assert dispatcher(np.int16(0), np.int16(5)) == 5  # no knee: the volts themselves; a signature compiled now, not from the cache
    assert isinstance(dispatcher._cache, NullCache)


def test_a_touched_source_with_the_same_contents_keeps_the_cache(monkeypatch):
    """A ``touch`` or a checkout back to the same contents moves a file's stat, not its hash."""
    monkeypatch.setattr(_jit, "_IMPORTED_SOURCES", ())
    assert not _jit._sources_changed() and _jit._IMPORTED_SOURCES == _jit._sources_state()
    monkeypatch.setattr(_jit, "_IMPORTED_SOURCES", ())
    monkeypatch.setattr(_jit, "_IMPORTED_HASH", "another")
    assert _jit._sources_changed()


UNCOMPILED_RUN = """
import sys, warnings
import numpy as np
import gymnasium as gym
import maglev_gym  # noqa: F401
from maglev_gym import physics
from maglev_gym.calibration import simulate
from agents.lqr import make_lqr
warnings.simplefilter("error", RuntimeWarning)  # the generator's wraparound must stay silent
RIG = "data/uaq-levitador/rig.yaml"
numbers = []
# (uncompiled, the pool's draws of a randomised effects env take seconds each)
for kw in ({}, {"effects": "all", "randomize": False}, {"preset": RIG}):
    env = gym.make("MagLev-v0", episode_seconds=0.01, **kw)
    obs, _ = env.reset(seed=3, options=None if kw else {"state": (0.008, 0.0, 0.8)})
    numbers.append(obs)
    for k in range(12):  # past the end of the 5-step episode
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample() * 0 + 0.4)
        numbers += [obs, [reward, info["gap"], info["current"]]]
        if terminated or truncated:
            obs, _ = env.reset()
            numbers.append(obs)
for mode in ("SameStep", "NextStep"):
    venv = gym.make_vec("MagLev-v0", num_envs=3, episode_seconds=0.01, autoreset_mode=mode)
    obs, _ = venv.reset(seed=4)
    numbers.append(obs.ravel())
    for k in range(12):  # through an autoreset of every member
        obs, reward, terminated, truncated, info = venv.step(np.full((3, 1), 0.35, np.float32))
        numbers += [obs.ravel(), reward, terminated, truncated, info["gap"],
                    info["final_obs"].ravel() if "final_obs" in info else []]
env = gym.make("MagLev-v0", episode_seconds=0.04)  # the LQR's per-period operating point
obs, _ = env.reset(seed=5)
policy = make_lqr(env.unwrapped, scheduled=True)
for k in range(20):
    action = policy(obs)
    obs, reward, terminated, truncated, info = env.step(action)
    numbers += [action, obs, [reward, info["current"]]]
# the physics API on every preset and the preset file, without and with every effect
for p in [physics.preset(name) for name in physics.preset_names()] + [physics.preset(RIG)]:
    gaps = np.linspace(0.15, 0.45, 4) * float(p.z_max)
    i, w = physics.holding_point(p, gaps)
    numbers += [i, w]
    for effects in (None, "all"):
        eq = physics.equilibrium(p, gap=gaps[1], effects=effects)
        X = eq.x[:, None] * np.linspace(0.95, 1.05, 3)
        A, B = physics.jacobian(p, eq.x, eq.voltage, effects=effects)
        ss = physics.linearize(p, eq, input="duty", effects=effects)
        numbers += [eq.x, [eq.duty], physics.derivatives(p, X, eq.voltage, effects=effects), A, B, ss.A, ss.B,
                    physics.rk4_step(p, X, eq.voltage, 0.002, effects=effects)]
# the calibration's free-run current and law
p = physics.preset(RIG)
t = np.arange(200) * 0.001
gap = 0.5 * float(p.z_max) + 0.001 * np.sin(2 * np.pi * 3 * t)
duty = 0.3 + 0.2 * np.sin(2 * np.pi * 5 * t)
numbers += [simulate.simulate_current(p, t, gap, np.gradient(gap, t), duty, delay=1, i0=0.5),
            *simulate.law_values(p, gaps), simulate.held_current(p, gaps)]
np.save(sys.argv[1], np.concatenate([np.ravel(np.asarray(x, float)) for x in numbers]))
"""


def test_the_step_runs_as_python_with_the_compiled_numbers(tmp_path) -> None:
    """numba's debugging switch, ``NUMBA_DISABLE_JIT=1``, runs the one step as plain Python (pdb
    and coverage see it; the README): the single env with and without every effect and on a
    preset file, the batched env through both autoreset modes, the LQR on the env, the physics
    API on every preset and the calibration's simulation give the compiled numbers, bit for bit
    (the two-coil env gives them too, but its first reset takes half a minute uncompiled)."""
    import os
    import pathlib
    import subprocess
    import sys

    script = tmp_path / "run.py"
    script.write_text(UNCOMPILED_RUN)
    root = pathlib.Path(__file__).resolve().parents[1]
    for name, switch in (("compiled", "0"), ("python", "1")):
        env = {**os.environ, "NUMBA_DISABLE_JIT": switch}
        subprocess.run([sys.executable, str(script), str(tmp_path / f"{name}.npy")], env=env, check=True, timeout=600,
                       cwd=root)
    compiled, python = np.load(tmp_path / "compiled.npy"), np.load(tmp_path / "python.npy")
    assert compiled.size > 2000 and np.isfinite(compiled).all()
    np.testing.assert_array_equal(python, compiled)


def test_no_record_field_is_hidden_by_a_numpy_record_attribute() -> None:
    """Run as Python (``NUMBA_DISABLE_JIT=1``) a record's fields are read as attributes of an
    ``np.record``, and an attribute of numpy's own wins (``.T``, the transpose, hid the winding
    temperature): no field of the records the compiled functions read may have such a name."""
    from maglev_gym.envs import records as env_records
    from maglev_gym.physics.params import PLANT_DTYPE

    taken = set(dir(np.record))

    def clashes(dtype, prefix):
        for name in dtype.names or ():
            sub = dtype.fields[name][0]
            yield from ([prefix + name] if name in taken else [])
            yield from clashes(sub, f"{prefix}{name}.")

    dtypes = {"PLANT_DTYPE": PLANT_DTYPE, **{k: v for k, v in vars(env_records).items() if k.endswith("_DTYPE")}}
    assert len(dtypes) >= 4
    assert [c for k, d in dtypes.items() for c in clashes(d, k + ".")] == []


@pytest.mark.parametrize("terminal", [True, False])
def test_the_first_compile_of_a_process_says_so_once_on_a_terminal(monkeypatch, capsys, terminal):
    """A first run compiles for 10-60 s before anything prints: on a terminal the first compile
    of the package's functions says so, once a process (numba raises no compile event for a
    function it loads from the cache); off one (a pipe, a log) it says nothing, as the progress bars."""
    import sys
    import types

    from numba.core.caching import NullCache

    from maglev_gym.physics import model

    dispatcher = model.drive_knee
    monkeypatch.setattr(dispatcher, "_cache", NullCache())  # compiled now, not loaded (restored after the test)
    monkeypatch.setattr(_jit._COMPILE_NOTICE, "told", False)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: terminal)
    signature = np.int8 if terminal else np.uint8  # a signature compiled nowhere else in the process
    assert dispatcher(signature(0), signature(5)) == 5
    err = capsys.readouterr().err
    if terminal:
        assert err.count("\n") == 1 and err.startswith("maglev_gym: compiling the plant and env step with numba"), err
        assert "not cached" in err  # (this dispatcher's cache was taken away)
    else:
        assert err == ""
    _jit._COMPILE_NOTICE.on_start(types.SimpleNamespace(data={"dispatcher": dispatcher}))  # a later compile
    assert capsys.readouterr().err == ""



@pytest.mark.parametrize("stderr", ["closed", "terminal gone"])
def test_a_compile_notice_that_cannot_be_written_does_not_fail_the_compile(monkeypatch, stderr):
    """A closed stderr (a daemon's) raised ValueError from the notice's ``isatty``, and a terminal
    gone (a hung-up session's: writes fail with EIO) OSError from its write, inside numba's
    compile event: the package's first compile of the process failed with it. The notice is left
    out; the function compiles."""
    import errno
    import io
    import sys

    import numba

    class GoneTerminal(io.StringIO):
        def isatty(self):
            return True

        def write(self, text):
            raise OSError(errno.EIO, "Input/output error")

    stream = GoneTerminal()
    if stderr == "closed":
        stream = io.StringIO()
        stream.close()

    def plus_one(x):
        return x + 1

    plus_one.__module__ = "maglev_gym.probe"  # one of the package's functions, to the notice; new: compiled now
    monkeypatch.setattr(_jit._COMPILE_NOTICE, "told", False)
    monkeypatch.setattr(sys, "stderr", stream)
    assert numba.njit(plus_one)(4) == 5
    assert _jit._COMPILE_NOTICE.told  # (the compile event came, and the notice was tried)


def test_warm_names_each_stage_on_stderr_as_it_starts():
    """``python -m maglev_gym.warm`` compiled for a minute and more in silence; it names each
    stage (with the seconds so far) on stderr, and where numba cached on stdout."""
    import subprocess
    import sys

    root = str(pathlib.Path(_jit.__file__).parents[1])
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
    done = subprocess.run([sys.executable, "-m", "maglev_gym.warm"], env={**os.environ, "PYTHONPATH": path},
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stderr.splitlines()
    assert [line.split(" (")[0] for line in lines[:2]] == ["[warm] 1/5 MagLev-v0, single and batched",
                                                          "[warm] 2/5 MagLev-v0 with effects='all'"], done.stderr
    assert len(lines) == 6 and lines[-1].startswith("[warm] done in "), done.stderr
    assert "numba's cache for maglev_gym is under" in done.stdout and "[warm]" not in done.stdout


def test_warm_takes_no_arguments_and_h_is_its_help(capsys, monkeypatch):
    """``python -m maglev_gym.warm -h`` (or a mistyped ``--cache-dir``) warmed for a minute, the
    argument unread (a CLI fuzz pass, cli27): help, or one line and exit status 2, before any work."""
    from maglev_gym import warm

    monkeypatch.setattr(warm, "warm", lambda say: pytest.fail("warmed"))
    with pytest.raises(SystemExit) as exc:
        warm.main(["--cache-dir", "x"])
    assert exc.value.code == 2
    assert capsys.readouterr().err == "python -m maglev_gym.warm: error: unrecognized arguments: --cache-dir x\n"
    with pytest.raises(SystemExit) as exc:
        warm.main(["-h"])
    assert exc.value.code == 0 and "NUMBA_CACHE_DIR" in capsys.readouterr().out


def test_git_ignores_the_cache_and_its_stamp_in_a_numba_cache_dir_inside_the_checkout():
    """NUMBA_CACHE_DIR pointed at a folder of the checkout (``build-cache/``, say): git status
    listed the stamp beside numba's files, and ``git add -A`` committed it (and the stamp's
    temporary file, where a process was killed between writing it and renaming it over the stamp)."""
    import shutil
    import subprocess

    root = pathlib.Path(__file__).resolve().parents[1]
    if shutil.which("git") is None or not (root / ".git").exists():
        pytest.skip("not a git checkout")
    folder = pathlib.Path("build-cache") / "maglev_gym_0123abcd"
    paths = [str(folder / name) for name in ("numba-sources.sha256", "step.step_one-10.py311.nbi",
                                              "step.step_one-10.py311.1.nbc")]
    paths.append(str(pathlib.Path("maglev_gym") / "__pycache__" / "numba-sources.sha256"))
    # the stamp's temporary file (outputs.replaced_file's name), left by a process killed while writing it
    paths.append(str(folder / ".numba-sources.0123456789abcdef.sha256"))
    ignored = subprocess.run(["git", "check-ignore", "--no-index", *paths], cwd=root, capture_output=True,
                             text=True, check=False).stdout.split()
    assert sorted(ignored) == sorted(paths)


def test_a_ctrl_c_that_comes_while_numba_compiles_stops_the_compile_as_keyboard_interrupt(monkeypatch, capsys):
    """LLVM's code generation calls back into Python through ctypes, and a Ctrl-C there was
    printed as "Exception ignored on calling ctypes callback function" and lost: numba went on
    and failed with ``RuntimeError: no compiled object yet`` (a traceback from a command
    interrupted during its first compile). A callback raising ``KeyboardInterrupt`` stands for
    the Ctrl-C here, inside a real compile."""
    import ctypes
    import sys

    import numba

    def interrupted():
        raise KeyboardInterrupt

    callback = ctypes.CFUNCTYPE(None)(interrupted)  # called from C: Python cannot pass the interrupt on

    @numba.njit
    def double(x):
        return 2 * x

    compile_ = double._compiler.compile

    def compile_with_a_ctrl_c(*args):
        callback()
        return compile_(*args)

    monkeypatch.setattr(double._compiler, "compile", compile_with_a_ctrl_c)
    hook = sys.unraisablehook
    with pytest.raises(KeyboardInterrupt):
        double(1)
    assert sys.unraisablehook is hook  # given back
    assert "Exception ignored" not in capsys.readouterr().err
    monkeypatch.setattr(double._compiler, "compile", compile_)
    assert double(2) == 4  # the next compile is a plain one


def test_a_ctrl_c_during_warm_is_one_line_and_exit_status_130(monkeypatch, capsys):
    """``python -m maglev_gym.warm`` ran its ``main`` bare: a Ctrl-C (or ``kill``) part way was a
    traceback of numba's and Gymnasium's frames, exit status 1. Its first stage's ``gym.make``
    stands for the stage the Ctrl-C came in."""
    import runpy
    import signal
    import sys
    import warnings

    import gymnasium

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(gymnasium, "make", interrupted)
    monkeypatch.setattr(sys, "argv", ["maglev_gym/warm.py"])  # (not pytest's, which warm's parser would refuse)
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}  # run_command sets them
    try:
        with warnings.catch_warnings(), pytest.raises(SystemExit) as exc:
            warnings.simplefilter("ignore", RuntimeWarning)  # runpy: the module is imported already
            runpy.run_module("maglev_gym.warm", run_name="__main__")
    except KeyboardInterrupt:  # (out of the command: a traceback; pytest would take it for its own)
        pytest.fail("the Ctrl-C left python -m maglev_gym.warm as a traceback")
    finally:
        for s, handler in handlers.items():
            signal.signal(s, handler)
    assert exc.value.code == 130
    err = capsys.readouterr().err
    assert err.splitlines()[-1] == "[warm] interrupted: what it compiled stays cached; run it again for the rest"
    assert "Traceback" not in err

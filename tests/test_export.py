"""python -m agents.export: ONNX and C exports of PPO, a residual SAC and the lqr baselines,
replayed on closed-loop runs of the Python policy (onnxruntime, the system C compiler), and
the command's checks."""

from __future__ import annotations

import doctest
import json
import re
import warnings
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

import train
from agents.export import TOLERANCE, export
from agents.export.__main__ import main as export_main
from maglev_gym.envs import MagLevVectorEnv
from maglev_gym.sensors import OpticalSensor

# 150-step episodes: each 200-step check crosses an episode start (the state's reset)
CHECK = {"env_kwargs": {"episode_seconds": 0.3}, "check_steps": 200, "check_envs": 2}
COMMON = ["-n", "256", "--n-envs", "4", "--seed", "0", "--eval-freq", "0", "--save-freq", "0", "--no-final-eval",
          "--no-progress", "-v", "0"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """A tiny PPO (VecNormalize, a zero-padded frame stack, actions in [-1, 1]), a tiny
    residual SAC on lqr-scheduled (it sees the observation and the controller's state; a
    reset-padded stack under VecNormalize) and a tiny plain SAC."""
    logs = tmp_path_factory.mktemp("export_logs")
    assert train.main(["--algo", "ppo", *COMMON, "-f", str(logs), "-params", "n_steps:64", "batch_size:64",
                       "n_epochs:1", "frame_stack:3", "frame_stack_padding:'zero'",
                       "policy_kwargs:dict(net_arch=dict(pi=[32, 32], vf=[16]))"]) == 0
    assert train.main(["--algo", "sac", *COMMON, "-f", str(logs), "-params", "learning_starts:64", "batch_size:32",
                       "buffer_size:1000", "gradient_steps:1", "frame_stack:2", "policy_kwargs:dict(net_arch=[32, 32])",
                       "residual:dict(base='lqr-scheduled', scale=0.3, observe=True, penalty=0.02)"]) == 0
    # a plain SAC: the duty itself, squashed by tanh and unscaled onto [0, 1]; no stack
    assert train.main(["--algo", "sac", *COMMON, "-f", str(logs), "-params", "learning_starts:64", "batch_size:32",
                       "buffer_size:1000", "gradient_steps:1", "frame_stack:1", "policy_kwargs:dict(net_arch=[16])",
                       "residual:None", "reward_shift:None"]) == 0
    # a bipolar drive's PPO: normalize_actions maps [-1, 1] onto the duty box [-1, 1] (it was refused)
    assert train.main(["--algo", "ppo", *COMMON, "-f", str(logs), "--env-kwargs", "preset:'hafner'",
                       "drive:dict(bipolar=True)", "-params", "n_steps:64", "batch_size:64", "n_epochs:1",
                       "policy_kwargs:dict(net_arch=dict(pi=[16], vf=[16]))"]) == 0
    # a TD3 (DDPG's actor too): mu ends in tanh itself, no latent_pi (its export was untested)
    assert train.main(["--algo", "td3", *COMMON, "-f", str(logs), "-params", "learning_starts:64", "batch_size:32",
                       "buffer_size:1000", "gradient_steps:1", "policy_kwargs:dict(net_arch=[16])"]) == 0
    return {"ppo": logs / "ppo" / "MagLev-v0_1", "sac": logs / "sac" / "MagLev-v0_1", "sac-plain": logs / "sac" / "MagLev-v0_2",
            "ppo-bipolar": logs / "ppo" / "MagLev-v0_2", "td3": logs / "td3" / "MagLev-v0_1"}


@pytest.mark.parametrize(("target", "env_kwargs"), [
    ("lqr", {"drive": {"delay_steps": 1}}),  # the commands in flight are part of the state
    ("lqr", {"preset": "hafner", "drive": {"bipolar": True}}),  # duties in [-1, 1], observed as they are
    # the ADC's range just above the episodes' largest reading at rest (1.05 x the curve at 5 mm + 0.05 V):
    # the readings nearer the coil clip
    ("lqr", {"sensor": {"v_range": ((1.0 + 0.05) * OpticalSensor(0.02).voltage(0.005) + 0.05) * (1.0 + 1e-9)}}),
    ("lqr-scheduled", {}),  # the SAC's base: its 80-odd designs are made once
    ("ppo", {}),
    ("sac", {}),
    ("sac-plain", {}),
    ("ppo-bipolar", {}),
    ("td3", {}),
])
def test_exports_reproduce_the_python_policy(tmp_path, runs, target, env_kwargs):
    source = runs.get(target, target)
    kw = {**CHECK, "env_kwargs": {**CHECK["env_kwargs"], **env_kwargs}}
    report = export(source, onnx=tmp_path / "policy.onnx", c=tmp_path / "c", **kw)
    for key in ("onnx_max_error", "c_max_error", "observation_max_error"):
        assert report[key] is not None and report[key] <= TOLERANCE, (key, report[key])
    spec = report["spec"]
    if target == "ppo":
        assert spec.links == ("normalize", "frame_stack") and spec.padding == "zero"
        assert spec.mapping == "normalize_actions" and spec.lqr is None
    if target == "sac":  # off-policy: the stack under VecNormalize
        assert spec.links == ("frame_stack", "normalize") and spec.padding == "reset"
        assert spec.mapping == "residual" and spec.lqr.scheduled and spec.squash
        assert spec.agent_obs_dim == 16  # the observation and the controller's 8 features
    if target == "sac-plain":
        assert spec.links == ("normalize",) and spec.mapping == "duty" and spec.squash and spec.action_low == 0.0
    if target == "td3":
        assert spec.mapping == "duty" and spec.squash and spec.lqr is None
        assert [la.kind for la in spec.layers][-2:] == ["linear", "tanh"]  # the actor's own tanh, once
    if target == "lqr":
        drive = env_kwargs.get("drive", {})
        assert spec.lqr.delay == drive.get("delay_steps", 0) and len(spec.lqr.grid) == 1
        assert spec.lqr.w_min == (-1.0 if drive.get("bipolar") else 0.0)
    if target == "lqr-scheduled":
        assert len(spec.lqr.grid) > 10
    code = (tmp_path / "c" / "maglev_policy.c").read_text(encoding="utf-8")
    header = (tmp_path / "c" / "maglev_policy.h").read_text(encoding="utf-8")
    assert "int maglev_policy_step(const float obs[MAGLEV_OBS_DIM], float *duty);" in header
    assert "malloc" not in code and re.findall(r"#include <(\w+\.h)>", code + header) == ["math.h"]
    assert "static const" in code
    # the scalings travel with both exports: the env's observation constants
    constants = MagLevVectorEnv(1, **spec.env_kwargs).observation_constants()  # the run's own env (a preset)
    meta = {p.key: p.value for p in onnx.load(str(tmp_path / "policy.onnx")).metadata_props}
    finite = {k: v for k, v in constants.items() if np.isfinite(v)}  # strict JSON: an infinite band is null
    read = json.loads(meta["maglev.observation_constants"])
    assert {k: read[k] for k in finite} == pytest.approx(finite) and all(read[k] is None for k in set(constants) - set(finite))
    assert f"#define MAGLEV_I_RANGE {constants['i_range']:.17g}" in header


def test_the_command_writes_checks_and_reports(tmp_path, capsys):
    assert export_main(["lqr", "--c", str(tmp_path / "lqr_c"), "--onnx", str(tmp_path / "lqr.onnx"),
                        "--check-steps", "100", "--check-envs", "1"]) == 0
    out = capsys.readouterr().out
    assert "ONNX (onnxruntime), all members: max |difference|" in out and "C (compiled), member 0" in out
    assert (tmp_path / "lqr_c" / "maglev_policy.c").is_file() and (tmp_path / "lqr.onnx").is_file()


@pytest.mark.parametrize(("argv", "message"), [
    (["lqr"], "nothing to write: give --onnx OUT.onnx and/or --c OUTDIR"),
    (["nowhere", "--c", "out"], "target: 'nowhere' is not lqr or lqr-scheduled, a run folder"),
    (["lqr", "--onnx", "policy.txt"], "--onnx: expected a file name ending in .onnx"),
    (["lqr", "--c", "FILE"], "--c: expected a folder, got the file"),
    (["lqr", "--c", "FILE/sub"], "--c: 'FILE/sub' cannot be made: 'FILE' is a file, not a folder"),
    (["lqr", "--c", "out", "--env-kwargs", "preset:'nope'"], "unknown preset 'nope'"),
    (["lqr", "--c", "out", "--env-kwargs", "randomize:'false'"], "--env-kwargs"),
    (["lqr", "--c", "out", "--check-steps", "-1"], "--check-steps: expected an integer >= 0, got -1"),
    # a CLI fuzz pass (cli27): "" was the current folder; tracebacks: pathlib's OSError on a
    # name no file system takes, numpy's MemoryError for the check's env
    (["", "--c", "out"], "target: expected lqr or lqr-scheduled, a run folder or an existing .zip model file, got ''"),
    (["x" * 300 + ".zip", "--c", "out"], "argument target: 'xxx"),
    (["lqr", "--onnx", "x" * 300 + ".onnx"], "argument --onnx: 'xxx"),
    (["lqr", "--c", "x" * 300], "a name in it is 300 bytes, longer than the 255 a file system takes"),
    (["lqr", "--c", "out", "--check-envs", str(10**11)], "--check-envs 100000000000: more than this machine's memory (Unable"),
])
def test_the_command_checks_its_inputs_first(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "FILE").write_text("")
    with pytest.raises(SystemExit) as exit_info:
        export_main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


def test_a_duty_the_c_step_refuses(tmp_path):
    """A non-finite observation: -1 and a duty of 0, not NaN on the coil."""
    import ctypes

    from agents.export.reference import compile_c

    export("lqr", c=tmp_path / "c", check_steps=0)
    lib = ctypes.CDLL(str(compile_c(tmp_path / "c")))
    obs = (ctypes.c_float * 8)(*([0.1] * 7 + [float("nan")]))
    duty = ctypes.c_float(0.5)
    assert lib.maglev_policy_step(obs, ctypes.byref(duty)) == -1 and duty.value == 0.0
    assert np.isfinite(duty.value)


def test_an_export_interrupted_in_its_check_is_removed(tmp_path, monkeypatch):
    import agents.export.reference as reference

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(reference, "replay_c", interrupted)
    with pytest.raises(KeyboardInterrupt):
        export("lqr", onnx=tmp_path / "lqr.onnx", c=tmp_path / "c", check_steps=20, check_envs=1)
    assert not (tmp_path / "lqr.onnx").exists() and not (tmp_path / "c").exists()


def test_an_export_that_misses_the_tolerance_is_removed(tmp_path, monkeypatch):
    import agents.export as export_module

    monkeypatch.setattr(export_module, "TOLERANCE", 0.0)  # the observation builder rounds to float32: > 0
    with pytest.raises(RuntimeError, match="exceeds 0: the export does not reproduce"):
        export("lqr", onnx=tmp_path / "lqr.onnx", c=tmp_path / "c", check_steps=20, check_envs=1)
    assert not (tmp_path / "lqr.onnx").exists() and not list((tmp_path / "c").glob("maglev_policy.*"))


@pytest.mark.parametrize("drive", [{}, {"pwm_bits": None}, {"bipolar": True}, {"bipolar": True, "pwm_bits": 4}])
def test_the_c_drive_duty_is_the_envs(tmp_path, drive):
    """maglev_drive_duty, what the rig's loop passes on as the last duty, is the duty the env's
    drive applies (clip, PWM levels; a bipolar drive's H-bridge duty), with pwm_bits=None too."""
    import ctypes

    from agents.export.reference import compile_c

    kwargs = {"preset": "hafner", "drive": drive}
    export("lqr", c=tmp_path / "c", check_steps=0, env_kwargs=kwargs)
    lib = ctypes.CDLL(str(compile_c(tmp_path / "c")))
    lib.maglev_drive_duty.restype = ctypes.c_double
    lib.maglev_drive_duty.argtypes = [ctypes.c_double]
    actions = np.linspace(-1.3, 1.3, 257)
    env = MagLevVectorEnv(actions.size, **kwargs)
    env.reset(seed=0)
    applied = env.step(actions.astype(np.float32)[:, None])[4]["duty"]
    c_duty = [lib.maglev_drive_duty(float(np.float32(a))) for a in actions]
    np.testing.assert_allclose(c_duty, applied, rtol=0, atol=1e-15)


def test_a_failed_export_leaves_the_earlier_one(tmp_path, monkeypatch):
    """A new export that fails its check replaces nothing: the files of the last good one stay."""
    import agents.export as export_module

    export("lqr", onnx=tmp_path / "lqr.onnx", c=tmp_path / "c", check_steps=20, check_envs=1)
    before = {p.name: p.read_bytes() for p in [tmp_path / "lqr.onnx", *(tmp_path / "c").iterdir()]}
    monkeypatch.setattr(export_module, "TOLERANCE", 0.0)
    with pytest.raises(RuntimeError, match="exceeds 0"):
        export("lqr", onnx=tmp_path / "lqr.onnx", c=tmp_path / "c", check_steps=20, check_envs=1,
               env_kwargs={"preset": "khalil"})
    after = {p.name: p.read_bytes() for p in [tmp_path / "lqr.onnx", *(tmp_path / "c").iterdir()]}
    assert after == before


def test_a_rejected_observation_restarts_the_c_controller(tmp_path):
    """After a non-finite observation (duty 0 on the coil) the C controller starts afresh, as
    after maglev_policy_reset: its next duty is the one a reset controller gives."""
    import ctypes

    from agents.export.reference import compile_c

    export("lqr", c=tmp_path / "c", check_steps=0)
    lib = ctypes.CDLL(str(compile_c(tmp_path / "c")))
    env = MagLevVectorEnv(1)
    obs = env.reset(seed=0)[0][0]
    good = (ctypes.c_float * 8)(*obs.tolist())
    bad = (ctypes.c_float * 8)(*([0.1] * 7 + [float("nan")]))
    duty = ctypes.c_float()

    def step(o):
        assert lib.maglev_policy_step(o, ctypes.byref(duty)) == 0
        return duty.value

    first = step(good)
    step(good)
    assert lib.maglev_policy_step(bad, ctypes.byref(duty)) == -1 and duty.value == 0.0
    assert step(good) == first


def test_a_model_of_another_env_is_refused_naming_it(tmp_path):
    run = tmp_path / "ppo" / "MagLevTwoCoil-v0_1"
    run.mkdir(parents=True)
    import gymnasium as gym
    from stable_baselines3 import PPO

    PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=64, batch_size=32, device="cpu").save(run / "MagLevTwoCoil-v0.zip")
    (run / "args.yml").write_text("algo: ppo\nenv_id: MagLevTwoCoil-v0\n")
    with pytest.raises(ValueError, match="a model of MagLevTwoCoil-v0; the exports are for MagLev-v0"):
        export(run, c=tmp_path / "c", check_steps=0)
    assert not (tmp_path / "c").exists()


def test_the_two_coil_env_is_refused_by_name(tmp_path, capsys):
    """``--env MagLevTwoCoil-v0`` (the other commands' option) was taken for ``--env-kwargs``:
    "expected key:value pairs, got 'MagLevTwoCoil-v0'"."""
    with pytest.raises(SystemExit) as exc:
        export_main(["lqr", "--c", str(tmp_path / "c"), "--env", "MagLevTwoCoil-v0"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "--env MagLevTwoCoil-v0: the exports are for MagLev-v0" in err, err
    assert not (tmp_path / "c").exists()


def test_a_plain_agent_without_normalisation_compiles(tmp_path, runs):
    """A plain agent (no VecNormalize, no residual, the action the duty) left ``clip`` unused:
    -Werror refused the export's own C."""
    import dataclasses

    from agents.export.c_source import write_c
    from agents.export.reference import compile_c

    spec = export(runs["sac-plain"], c=tmp_path / "c", check_steps=0)["spec"]
    bare = dataclasses.replace(spec, normalization=None, links=tuple(link for link in spec.links if link != "normalize"))
    write_c(bare, tmp_path / "bare")
    assert "clip(" not in (tmp_path / "bare" / "maglev_policy.c").read_text(encoding="utf-8").split("/* ---- the env's observation")[0]
    assert compile_c(tmp_path / "bare").is_file()


def test_a_bad_reading_is_not_kept_by_the_observation_builder(tmp_path):
    """A NaN reading left the integral NaN for good (every later observation refused, the coil
    off); an inf one became the next period's previous reading. Now its observation is refused
    and the next good reading starts afresh; readings beyond the ADC's range are clipped as the
    env clips them, and a NaN command drives no current."""
    import ctypes

    from agents.export.reference import compile_c

    export("lqr", c=tmp_path / "c", check_steps=0)
    lib = ctypes.CDLL(str(compile_c(tmp_path / "c")))
    lib.maglev_observation.argtypes = [ctypes.c_double] * 4 + [ctypes.c_float * 8]
    lib.maglev_drive_duty.restype = ctypes.c_double
    lib.maglev_drive_duty.argtypes = [ctypes.c_double]
    constants = MagLevVectorEnv(1).observation_constants()
    obs = (ctypes.c_float * 8)()
    lib.maglev_observation(5.0, 0.8, 0.008, 0.34, obs)
    lib.maglev_observation(6.0, 0.8, 0.008, 0.34, obs)
    for bad in (float("nan"), float("inf")):
        lib.maglev_observation(bad, 0.8, 0.008, 0.34, obs)
        assert np.all(np.isnan(np.array(obs[:])))
        lib.maglev_observation(5.5, 0.8, 0.008, 0.34, obs)
        assert obs[1] == obs[0] == np.float32(5.5 / constants["v_range"]) and obs[6] == 0.0  # afresh
    lib.maglev_observation(1e6, 0.8, 0.008, 0.34, obs)
    assert obs[0] == 1.0
    assert lib.maglev_drive_duty(float("nan")) == 0.0


def test_an_export_that_cannot_be_written_leaves_the_earlier_one(tmp_path, monkeypatch):
    """A copy into place that fails part-way (a full SD card: the staging folder is on another
    file system) left a new ONNX and header beside a cut-off .c; now nothing is replaced and no
    partial file is left."""
    import agents.export as export_module

    export("lqr-scheduled", onnx=tmp_path / "rig.onnx", c=tmp_path / "c", check_steps=0)
    files = [tmp_path / "rig.onnx", *sorted((tmp_path / "c").iterdir())]
    before = {p: p.read_bytes() for p in files}
    copies, copyfile = [], export_module.shutil.copyfile

    def copy_then_fail(src, dst):
        copies.append(dst)
        if len(copies) == 3:
            raise OSError(28, "No space left on device")
        return copyfile(src, dst)

    monkeypatch.setattr(export_module.shutil, "copyfile", copy_then_fail)
    with pytest.raises(OSError, match="No space left"):
        export("lqr", onnx=tmp_path / "rig.onnx", c=tmp_path / "c", check_steps=0)
    assert {p: p.read_bytes() for p in files} == before
    assert sorted(p.name for p in tmp_path.rglob(".*")) == []  # no staged copy left


def test_the_onnx_file_and_the_c_folder_must_differ(tmp_path, capsys):
    """The same path for both crashed with a FileExistsError after the ONNX file was written."""
    with pytest.raises(SystemExit) as exc:
        export_main(["lqr", "--onnx", str(tmp_path / "a.onnx"), "--c", str(tmp_path / "a.onnx")])
    assert exc.value.code == 2 and "the C folder cannot be the ONNX file or hold it" in capsys.readouterr().err
    assert not (tmp_path / "a.onnx").exists()


def test_a_two_coil_model_away_from_its_run_folder_is_named_so(tmp_path):
    """A two-coil model copied out of its run folder (no args.yml) is still refused as a
    MagLevTwoCoil-v0 model (its two duties), not as an observation mismatch."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    import maglev_gym  # noqa: F401  (registers the envs)
    from agents.export import load_target

    model = PPO("MlpPolicy", gym.make("MagLevTwoCoil-v0"), n_steps=64, batch_size=32, device="cpu")
    model.save(tmp_path / "bare.zip")
    with pytest.raises(ValueError, match=r"a model of MagLevTwoCoil-v0 \(two duties\); the exports are for MagLev-v0"):
        load_target(tmp_path / "bare.zip")


def test_the_c_lqr_matches_python_through_a_saturated_command(tmp_path):
    """The export check's episodes never clip the LQR's command; here one does: a start at
    11 mm without current for a 5 mm reference holds duty 1 for several periods, the error
    pushing further up (the integrator frozen, the anti-windup), then comes off the limit.
    The compiled C controller replays the Python one's duties within TOLERANCE throughout."""
    from agents.export.reference import Recording, compile_c, replay_c
    from agents.lqr import LQRController

    export("lqr", c=tmp_path / "c", check_steps=0)
    lib = compile_c(tmp_path / "c")
    env = MagLevVectorEnv(1)
    policy = LQRController.from_env(env)
    obs, _ = env.reset(seed=0, options={"reference": 0.005, "state": [0.011, 0.0, 0.0]})
    steps = 150
    rec_obs = np.zeros((steps, 1, obs.shape[1]), np.float32)
    duty = np.zeros((steps, 1), np.float32)
    first = np.zeros((steps, 1), bool)
    first[0] = True
    for t in range(steps):
        d = np.asarray(policy(obs), np.float32).reshape(1, 1)
        rec_obs[t], duty[t] = obs, d[:, 0]
        obs, _, terminated, truncated, info = env.step(d)
        assert not (terminated | truncated).any()
    assert (duty[:20] == 1.0).sum() >= 5 and (duty[40:] < 1.0).all()  # saturated, then off the limit
    assert abs(float(info["gap"][0]) - 0.005) < 5e-4  # and it got there
    c_duty, _ = replay_c(lib, Recording(rec_obs, first, duty, np.ones(1, bool)), env.observation_constants())
    assert np.abs(c_duty - duty[:, 0]).max() <= TOLERANCE


@pytest.mark.parametrize("activation", ["ELU", "LeakyReLU", "Hardtanh", "ReLU", "SiLU", "Sigmoid", "Tanh",
                                        "ELU()", "LeakyReLU()", "Hardtanh()"])
def test_every_implemented_activation_exports_to_c(tmp_path, activation):
    """Every activation spec.ACTIVATIONS lists writes C that compiles and computes torch's
    network: ELU and LeakyReLU (one parameter) raised IndexError while the generator built
    Hardtanh's expression (two) for them too. ``NAME()``: a layer given without its parameters
    computes torch's defaults (ELU's alpha 1, LeakyReLU's slope 0.01, Hardtanh's [-1, 1])."""
    import ctypes

    import torch
    from torch import nn

    from agents.export.c_source import write_c
    from agents.export.reference import compile_c, compiler
    from agents.export.spec import ACTIVATIONS, ControllerSpec, Layer

    if compiler() is None:
        pytest.skip("no C compiler")
    torch.manual_seed(0)
    defaults, activation = activation.endswith("()"), activation.removesuffix("()")
    module = getattr(nn, activation)
    act = module() if defaults else module(0.3) if activation == "ELU" else module(0.2) if activation == "LeakyReLU" else (
        module(-0.5, 0.7) if activation == "Hardtanh" else module())
    net = nn.Sequential(nn.Linear(8, 12), act, nn.Linear(12, 1))
    with torch.no_grad():
        net[2].weight.mul_(0.1)
        net[2].bias.fill_(0.5)  # the duty inside [0, 1]: the clip leaves the network's output
    kind = ACTIVATIONS[activation]
    param = () if defaults else {"elu": (0.3,), "leaky_relu": (0.2,), "hardtanh": (-0.5, 0.7)}.get(kind, ())
    layers = tuple(Layer("linear", m.weight.detach().numpy().astype(np.float32), m.bias.detach().numpy().astype(np.float32))
                   if isinstance(m, nn.Linear) else Layer(kind, param=param) for m in net)
    spec = ControllerSpec(name="net", source="test", obs_dim=8, constants=MagLevVectorEnv(1).observation_constants(),
                          env_kwargs={}, layers=layers, action_low=0.0, action_high=1.0, mapping="duty")
    write_c(spec, tmp_path / "c")
    assert f"/* {kind} */" in (tmp_path / "c" / "maglev_policy.c").read_text(encoding="utf-8")
    lib = ctypes.CDLL(str(compile_c(tmp_path / "c")))
    obs = np.random.default_rng(0).uniform(-3.0, 3.0, (64, 8)).astype(np.float32)
    with torch.no_grad():
        expected = np.clip(net(torch.from_numpy(obs)).numpy()[:, 0], 0.0, 1.0)
    duty = ctypes.c_float()
    got = []
    for o in obs:
        assert lib.maglev_policy_step((ctypes.c_float * 8)(*o.tolist()), ctypes.byref(duty)) == 0
        got.append(duty.value)
    assert 0.0 < np.mean((expected > 0.0) & (expected < 1.0))  # not all clipped
    np.testing.assert_allclose(got, expected, rtol=0, atol=TOLERANCE)


def test_the_c_refuses_to_build_under_fast_math(tmp_path):
    """-ffast-math lets the compiler drop isfinite(): a NaN observation then gave the full duty
    (1, and 0 as its return) instead of -1 and a duty of 0. The source now stops such a build."""
    import subprocess

    from agents.export.reference import compile_c, compiler

    cc = compiler()
    if cc is None:
        pytest.skip("no C compiler")
    export("lqr", c=tmp_path / "c", check_steps=0)
    assert compile_c(tmp_path / "c").is_file()  # the ordinary build is untouched
    done = subprocess.run([cc, "-std=c99", "-O2", "-ffast-math", "-c", "-o", str(tmp_path / "fast.o"),
                           str(tmp_path / "c" / "maglev_policy.c")], capture_output=True, text=True)
    assert done.returncode != 0 and "-ffast-math" in done.stderr, done.stderr


def test_a_model_path_that_would_close_the_c_comment_stays_in_it(tmp_path, monkeypatch):
    """The model's path, its name and the env's keyword arguments stand in the sources' first
    comment: a folder named ``best*`` (``best*/ppo/...``) ended it there, and the rest of the
    path was read as C (the check's build failed; with a newline in the path, C of its choosing
    was compiled into the controller)."""
    import agents.export as export_module
    from agents.export.reference import compiler

    if compiler() is None:
        pytest.skip("no C compiler")
    real = export_module.load_target
    crafted = "runs/best*/x\nint injected = 1; /*/MagLev-v0.zip"

    def load_target(*args, **kwargs):
        policy, env, kwargs_, _, _ = real(*args, **kwargs)
        return policy, env, {**kwargs_, "preset_note": "a*/b"}, "best*/ppo/MagLev-v0_1", crafted

    monkeypatch.setattr(export_module, "load_target", load_target)
    report = export("lqr", c=tmp_path / "c", check_steps=20, check_envs=1)  # compiled and checked: no error
    assert report["c_max_error"] <= TOLERANCE
    for name in ("maglev_policy.c", "maglev_policy.h"):
        text = (tmp_path / "c" / name).read_text(encoding="utf-8")
        head = text[:text.index("*/") + 2]  # the first comment, to its end
        assert "injected" in head and "best* /ppo" in head and ("a* /b" in head) == (name == "maglev_policy.h")


def test_a_run_whose_preset_file_moved_exports_with_the_file_given(tmp_path):
    """train.py records a preset file by its absolute path; a run copied to another machine (the
    rig's) named a file that is not there, and ``--env-kwargs preset:FILE`` could not say where
    it is now: the trained settings were rebuilt from the recorded path first."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    import maglev_gym  # noqa: F401  (registers the envs)
    from agents.export import load_target

    rig = Path(__file__).resolve().parents[1] / "data" / "uaq-levitador" / "rig.yaml"
    run = tmp_path / "ppo" / "MagLev-v0_1"
    run.mkdir(parents=True)
    PPO("MlpPolicy", gym.make("MagLev-v0", preset=str(rig)), n_steps=64, batch_size=32,
        device="cpu").save(run / "MagLev-v0.zip")
    (run / "args.yml").write_text(f"algo: ppo\nenv_id: MagLev-v0\nenv_kwargs:\n  preset: {tmp_path / 'gone' / 'rig.yaml'}\n")
    with pytest.raises(ValueError, match="does not exist here: give it where it is now"):
        load_target(run)
    with pytest.raises(ValueError, match="does not exist here"):  # a name is not the file it trained on
        load_target(run, {"preset": "mls"})
    _, env, kwargs, _, _ = load_target(run, {"preset": str(rig)})
    assert env.config.control_period == 0.01 and kwargs["preset"] == str(rig)
    (run / "args.yml").write_text(f"algo: ppo\nenv_id: MagLev-v0\nenv_kwargs:\n  preset: {rig}\n")
    _, env, kwargs, _, _ = load_target(run)  # the recorded file is where it was: nothing to give
    assert env.config.control_period == 0.01 and kwargs["preset"] == str(rig)


def test_a_run_whose_recorded_preset_path_starts_with_a_tilde_exports(tmp_path, monkeypatch):
    """An rl_zoo3 run's args.yml keeps its env_kwargs as typed (``preset: ~/rig.yaml``), and the
    env expands the ``~``; the export's check that the recorded file exists took the path as
    typed and refused the run ("does not exist here") with the file in its place."""
    import shutil

    import gymnasium as gym
    from stable_baselines3 import PPO

    import maglev_gym  # noqa: F401  (registers the envs)
    from agents.export import load_target

    rig = Path(__file__).resolve().parents[1] / "data" / "uaq-levitador" / "rig.yaml"
    home = tmp_path / "home"
    home.mkdir()
    shutil.copy(rig, home / "rig.yaml")
    monkeypatch.setenv("HOME", str(home))
    run = tmp_path / "ppo" / "MagLev-v0_1"
    run.mkdir(parents=True)
    PPO("MlpPolicy", gym.make("MagLev-v0", preset=str(rig)), n_steps=64, batch_size=32,
        device="cpu").save(run / "MagLev-v0.zip")
    (run / "args.yml").write_text("algo: ppo\nenv_id: MagLev-v0\nenv_kwargs:\n  preset: ~/rig.yaml\n")
    _, env, kwargs, _, _ = load_target(run)
    assert env.config.control_period == 0.01 and kwargs["preset"] == "~/rig.yaml"


def test_the_package_docstrings_example_runs_as_a_doctest(tmp_path, monkeypatch):
    """``agents.export``'s example shows its output (it showed none: ``--doctest-modules``
    failed it); it writes ``lqr.onnx`` and ``lqr_c/`` where it runs."""
    import agents.export
    from agents.export.reference import compiler

    if compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.chdir(tmp_path)
    result = doctest.testmod(agents.export)
    assert result.attempted > 0 and result.failed == 0
    assert (tmp_path / "lqr.onnx").is_file() and (tmp_path / "lqr_c" / "maglev_policy.c").is_file()


def test_the_report_holds_exactly_the_keys_the_docstring_lists(tmp_path, monkeypatch):
    """``export``'s docstring listed eight keys of the report; it returns nine: ``c_check``
    (why a written C export was not compiled and checked, what ``python -m agents.export``
    prints) was missing, so a caller on a machine without a C compiler had no word for it."""
    import agents.export.reference

    listed = re.search(r"Returns ``\{(.*?)\}``", export.__doc__, flags=re.S).group(1)
    documented = set(re.findall(r'"(\w+)"', listed))
    monkeypatch.setattr(agents.export.reference, "compiler", lambda: None)
    report = export("lqr", c=tmp_path / "c", check_steps=20, check_envs=1)
    assert set(report) == documented
    assert report["c_max_error"] is None and "no C compiler" in report["c_check"]


def test_the_docs_rig_loop_builds_the_envs_first_observation(tmp_path):
    """docs/export.md's loop, compiled as written: its release_ball() set the previous duty to
    the holding duty itself, where the env's first observation holds the drive's PWM level of it
    (start_member: command(w0)), an observation the controller never saw (up to half a level,
    5e-4 of the duty's observation on the 10-bit default). It now passes maglev_drive_duty() of it."""
    import ctypes
    import subprocess
    import sys

    from agents.export.reference import compiler

    cc = compiler()
    if cc is None:
        pytest.skip("no C compiler")
    doc = (Path(__file__).resolve().parents[1] / "docs" / "export.md").read_text(encoding="utf-8")
    loop = re.search(r"## The loop a rig runs\s+```c\n(.*?)```", doc, re.S).group(1)
    export("lqr", c=tmp_path, check_steps=0)
    # the rig's functions the loop calls, as globals; maglev_observation renamed in the loop's
    # unit only, to keep the observation it builds
    (tmp_path / "rig.c").write_text(
        '#include "maglev_policy.h"\n'
        "double reading_v, reading_i, reference_gap_m, pwm_written; float built[MAGLEV_OBS_DIM];\n"
        "double read_gap_sensor(void) { return reading_v; }\n"
        "double adc_to_volts(double v) { return v; }\n"
        "double read_coil_current(void) { return reading_i; }\n"
        "void write_pwm_duty(double d) { pwm_written = d; }\n"
        "void kept_observation(double v, double i, double r, double w, float obs[MAGLEV_OBS_DIM]) {\n"
        "    int j; maglev_observation(v, i, r, w, obs); for (j = 0; j < MAGLEV_OBS_DIM; ++j) built[j] = obs[j];\n}\n")
    (tmp_path / "loop.c").write_text(
        "double read_gap_sensor(void); double adc_to_volts(double v); double read_coil_current(void);\n"
        "void write_pwm_duty(double d); extern double reference_gap_m;\n"
        "void release_ball(double holding_duty); void control_tick(void);\n" + loop)
    lib_path = tmp_path / "librig.so"
    windows = sys.platform == "win32"  # as reference.compile_c: no -fPIC (a MinGW warning) and no -lm there
    objs = []
    for name, defines in (("maglev_policy.c", []), ("rig.c", []), ("loop.c", ["-Dmaglev_observation=kept_observation"])):
        obj = tmp_path / (name + ".o")  # the rename reaches the loop's unit alone
        done = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", *([] if windows else ["-fPIC"]),
                               "-c", "-o", str(obj), *defines, str(tmp_path / name)], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        objs.append(str(obj))
    done = subprocess.run([cc, "-shared", "-o", str(lib_path), *objs, *([] if windows else ["-lm"])], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    lib = ctypes.CDLL(str(lib_path))
    lib.release_ball.argtypes = [ctypes.c_double]
    env = MagLevVectorEnv(1)
    levels = env.observation_constants()["pwm_levels"]
    obs, _ = env.reset(seed=0)
    first = env.decode_obs(obs[0])
    for name, value in (("reading_v", first["sensor_voltage"]), ("reading_i", first["current"]),
                        ("reference_gap_m", first["reference"])):
        ctypes.c_double.in_dll(lib, name).value = value
    lib.release_ball(first["prev_duty"] + 0.4 / levels)  # a holding duty whose nearest PWM level is the env's
    lib.control_tick()
    built = np.array((ctypes.c_float * 8).in_dll(lib, "built")[:])
    np.testing.assert_allclose(built, obs[0], rtol=0, atol=TOLERANCE)


def test_a_network_overflowed_by_a_finite_observation_gives_minus_one_not_nan(tmp_path):
    """Finite observations far outside the env's (a reference or a duty no rig gives) can
    overflow a layer to inf - inf: the step returned 0 with a NaN duty, against the header's
    promise of a duty in [MAGLEV_W_MIN, 1]; it returns -1 with duty 0 now, and restarts."""
    import ctypes

    from agents.export.c_source import write_c
    from agents.export.reference import compile_c, compiler
    from agents.export.spec import ControllerSpec, Layer

    if compiler() is None:
        pytest.skip("no C compiler")
    ones = np.ones((2, 8), dtype=np.float32)  # both hidden units inf at FLT_MAX ...
    layers = (Layer("linear", ones, np.zeros(2, dtype=np.float32)), Layer("relu"),
              Layer("linear", np.array([[1.0, -1.0]], dtype=np.float32), np.array([0.5], dtype=np.float32)))  # ... inf - inf
    spec = ControllerSpec(name="net", source="test", obs_dim=8, constants=MagLevVectorEnv(1).observation_constants(),
                          env_kwargs={}, layers=layers, action_low=0.0, action_high=1.0, mapping="duty")
    write_c(spec, tmp_path / "c")
    lib = ctypes.CDLL(str(compile_c(tmp_path / "c")))
    duty = ctypes.c_float()
    huge = (ctypes.c_float * 8)(*([3.4e38] * 8))
    assert lib.maglev_policy_step(huge, ctypes.byref(duty)) == -1 and duty.value == 0.0
    ordinary = (ctypes.c_float * 8)(*([0.1] * 8))
    assert lib.maglev_policy_step(ordinary, ctypes.byref(duty)) == 0 and duty.value == pytest.approx(0.5)


def test_the_onnx_export_silences_only_the_legacy_exporters_notice(tmp_path, monkeypatch):
    """The TorchScript exporter is used on purpose, so its deprecation notices are silenced; any
    other warning of the export (a TracerWarning: a branch or a value traced as a constant, so a
    graph that may not be the policy) reaches the caller. All warnings were silenced."""
    legacy_export = torch.onnx.export

    def export_that_traces_a_constant(*args, **kwargs):
        warnings.warn("a tensor converted to a Python bool", torch.jit.TracerWarning, stacklevel=2)
        return legacy_export(*args, **kwargs)

    monkeypatch.setattr(torch.onnx, "export", export_that_traces_a_constant)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        export("lqr", onnx=tmp_path / "lqr.onnx", check_steps=0)
    assert [type(w.message) for w in caught] == [torch.jit.TracerWarning]


#: a firmware's harness of the C API: edge readings (non-finite, the ADC's rails, a negative or
#: huge current, a reference outside the travel, an absurd last duty), calls before any reset, a
#: long run of random readings, then a reset that must replay the first start bit for bit
_CONTRACT_HARNESS = r"""
#include "maglev_policy.h"
#include <stdio.h>
#include <string.h>

static int failures = 0;
static unsigned long lcg = 12345UL;

static double uniform(double lo, double hi) {
    lcg = (lcg * 1103515245UL + 12345UL) & 0x7fffffffUL;
    return lo + (hi - lo) * (double)lcg / 2147483648.0;
}

static float tick(double v, double i, double r, double w, int refused) {
    float obs[MAGLEV_OBS_DIM], duty = 7.0f;
    int rc;
    maglev_observation(v, i, r, w, obs);
    rc = maglev_policy_step(obs, &duty);
    if (!((rc == 0 && duty >= (float)MAGLEV_W_MIN && duty <= 1.0f) || (rc == -1 && duty == 0.0f)) || (refused && rc != -1)) {
        if (++failures < 10) printf("rc %d duty %g for (%g, %g, %g, %g)\n", rc, (double)duty, v, i, r, w);
    }
    return duty;
}

static void release(float *out, int n) {
    int t;
    double w = maglev_drive_duty(0.3);
    for (t = 0; t < n; ++t) {
        double z = 0.012 - 0.004 * (double)t / (double)n;
        double v = MAGLEV_CURVE_C - MAGLEV_CURVE_A * tanh((z - MAGLEV_CURVE_Z0) / MAGLEV_CURVE_S);
        out[t] = tick(v, 0.8, 0.008, w, 0);
        w = maglev_drive_duty((double)out[t]);
    }
}

int main(void) {
    static const double edges[][5] = {  /* sensor V, current A, reference m, last duty, refused */
        {NAN, 0.8, 0.008, 0.3, 1}, {5.0, INFINITY, 0.008, 0.3, 1}, {5.0, 0.8, -INFINITY, 0.3, 1}, {5.0, 0.8, 0.008, NAN, 1},
        {0.0, 0.8, 0.008, 0.3, 0}, {MAGLEV_V_RANGE, 0.8, 0.008, 0.3, 0}, {-MAGLEV_V_RANGE, 0.8, 0.008, 0.3, 0},
        {1e300, 0.8, 0.008, 0.3, 0}, {5.0, -5.0, 0.008, 0.3, 0}, {5.0, 1e300, 0.008, 0.3, 0}, {5.0, 0.8, -0.01, 0.3, 0},
        {5.0, 0.8, 0.05, 0.3, 0}, {5.0, 0.8, 1e300, 0.3, 0}, {5.0, 0.8, 0.008, 1e300, 0}, {5.0, 0.8, 0.008, -2.0, 0}};
    static float first[200], again[200];
    long t;
    size_t k;
    release(first, 200);  /* no reset called yet: the first step starts an episode */
    for (k = 0; k < sizeof edges / sizeof edges[0]; ++k)
        for (t = 0; t < 300; ++t) (void)tick(edges[k][0], edges[k][1], edges[k][2], edges[k][3], edges[k][4] != 0.0);
    for (t = 0; t < 200000; ++t)
        (void)tick(uniform(-MAGLEV_V_RANGE, MAGLEV_V_RANGE), uniform(-0.5, 4.0), uniform(0.002, 0.018), uniform(-1.0, 1.0), 0);
    maglev_observation_reset();
    maglev_policy_reset();
    release(again, 200);
    if (memcmp(first, again, sizeof first) != 0) { puts("a reset does not replay the first start"); ++failures; }
    printf("%d failures\n", failures);
    return failures != 0;
}
"""


@pytest.mark.parametrize(("target", "env_kwargs"), [
    ("lqr", {"preset": "hafner", "drive": {"bipolar": True, "delay_steps": 1}}),
    ("lqr-scheduled", {}),
    ("ppo", {}),
    ("sac", {}),
])
def test_the_c_holds_its_contract_under_strict_warnings_and_sanitizers(tmp_path, runs, target, env_kwargs):
    """A firmware's build: the export compiles under -Wconversion -Wdouble-promotion -Wshadow
    -Wpedantic -Werror, and a harness built with AddressSanitizer and UBSan (when the compiler
    has them) feeds it edge readings, 200k random ones and a reset: every step returns 0 with
    a duty in [MAGLEV_W_MIN, 1] or -1 with 0 (-1 for every non-finite reading), no sanitizer
    report, and the reset replays the first start bit for bit."""
    import os
    import subprocess

    from agents.export.reference import compiler

    cc = compiler()
    if cc is None or os.name == "nt":
        pytest.skip("no C compiler (or Windows: no sanitizers)")
    export(runs.get(target, target), c=tmp_path / "c", check_steps=0, env_kwargs=env_kwargs)
    strict = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Werror"]
    done = subprocess.run([cc, *strict, "-O2", "-c", "-o", str(tmp_path / "policy.o"), str(tmp_path / "c" / "maglev_policy.c")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    (tmp_path / "harness.c").write_text(_CONTRACT_HARNESS, encoding="utf-8")
    sanitize = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all"]
    (tmp_path / "probe.c").write_text("int main(void) { return 0; }\n", encoding="utf-8")
    asan = {**os.environ, "ASAN_OPTIONS": "detect_leaks=0"}
    probe = subprocess.run([cc, *sanitize, "-o", str(tmp_path / "probe"), str(tmp_path / "probe.c")], capture_output=True)
    if probe.returncode != 0 or subprocess.run([str(tmp_path / "probe")], capture_output=True, env=asan).returncode != 0:
        sanitize = []  # no sanitizer runtime, or one this machine cannot run (a kernel ASan's shadow memory refuses): the contract is still checked
    exe = tmp_path / "harness"
    done = subprocess.run([cc, *strict, "-O1", "-g", *sanitize, "-I", str(tmp_path / "c"), "-o", str(exe), str(tmp_path / "harness.c"),
                           str(tmp_path / "c" / "maglev_policy.c"), "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    ran = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300, env=asan)
    assert ran.returncode == 0 and ran.stdout.strip().endswith("0 failures"), ran.stdout + ran.stderr


def test_the_command_checks_a_reference_on_the_runs_own_preset(tmp_path, runs, capsys):
    """--env-kwargs are checked over the run's own env keyword arguments before anything is
    loaded: a reference in a textbook run's 30 mm travel is accepted (it was refused against
    mls's 20 mm), and one past it is refused naming the field, the value and the run's travel."""
    import shutil

    import yaml

    run = tmp_path / "textbook_run"
    shutil.copytree(runs["ppo"], run)
    args = yaml.safe_load((run / "args.yml").read_text(encoding="utf-8"))
    args["env_kwargs"] = {"preset": "textbook"}
    (run / "args.yml").write_text(yaml.safe_dump(args), encoding="utf-8")
    assert export_main([str(run), "--c", str(tmp_path / "c"), "--check-steps", "0",
                        "--env-kwargs", "reference:0.021", "randomize:false", "substeps:2"]) == 0
    with pytest.raises(SystemExit) as exit_info:
        export_main([str(run), "--c", str(tmp_path / "far"), "--env-kwargs", "reference:0.035"])
    assert exit_info.value.code == 2
    assert "reference.value must be a finite real number in (0.0, 0.03), got 0.035" in capsys.readouterr().err
    assert not (tmp_path / "far").exists()


def test_an_export_stopped_while_its_files_are_copied_leaves_no_c_folder(tmp_path, monkeypatch):
    """A Ctrl-C (or kill) while the checked files were copied to their destinations removed the
    copies, but the ``--c`` folder made for them stayed, empty, after "[export] interrupted:
    nothing written"."""
    import shutil

    from agents import export as export_module

    staged = tmp_path / "staging"
    staged.mkdir()
    for name in ("policy.onnx", "maglev_policy.c", "maglev_policy.h"):
        (staged / name).write_text(name)
    copy = shutil.copyfile

    def copy_then_ctrl_c(source, dest):
        if Path(source).name == "maglev_policy.h":
            raise KeyboardInterrupt
        return copy(source, dest)

    monkeypatch.setattr(shutil, "copyfile", copy_then_ctrl_c)
    out = tmp_path / "out"
    out.mkdir()
    (out / "policy.onnx").write_text("before")
    moves = [(staged / "policy.onnx", out / "policy.onnx"), (staged / "maglev_policy.c", out / "c" / "maglev_policy.c"),
             (staged / "maglev_policy.h", out / "c" / "maglev_policy.h")]
    with pytest.raises(KeyboardInterrupt):
        export_module._put_in_place(moves)
    assert sorted(p.name for p in out.iterdir()) == ["policy.onnx"] and (out / "policy.onnx").read_text() == "before"


def test_an_export_for_a_calibrated_rig_names_its_command_range(tmp_path):
    """The controller's duty spans a preset file's ``drive.command_range``, not the rig's
    driver's unit (0-9.86 on the UAQ rig): the header and the ONNX metadata said neither, and
    a deployer with the export alone wrote the duty where the rig takes its command."""
    from agents.export import load_target
    from agents.export.c_source import write_c
    from agents.export.graph import metadata
    from agents.export.spec import controller_spec
    from maglev_gym import calibration

    rig = str(Path(__file__).resolve().parents[1] / "data" / "uaq-levitador" / "rig.yaml")
    policy, env, kwargs, name, source = load_target("lqr", {"preset": rig})
    spec = controller_spec(policy, env, name=name, source=source, env_kwargs=kwargs)
    lo, hi = calibration.load(rig).drive.command_range
    assert spec.command_range == (lo, hi) == (0.0, 9.86)
    write_c(spec, tmp_path / "c")
    header = (tmp_path / "c" / "maglev_policy.h").read_text(encoding="utf-8")
    assert "#define MAGLEV_COMMAND_LO 0.0\n#define MAGLEV_COMMAND_HI 9.8599999999999994\n" in header
    assert json.loads(metadata(spec)["maglev.command_range"]) == [0.0, 9.86]
    # a built-in preset: the duty is the command, and nothing claims otherwise
    policy, env, kwargs, name, source = load_target("lqr")
    plain = controller_spec(policy, env, name=name, source=source, env_kwargs=kwargs)
    assert plain.command_range is None and json.loads(metadata(plain)["maglev.command_range"]) is None
    write_c(plain, tmp_path / "plain")
    assert "MAGLEV_COMMAND" not in (tmp_path / "plain" / "maglev_policy.h").read_text(encoding="utf-8")

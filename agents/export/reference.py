"""The Python policy in closed loop, recorded; the exports replayed on the same observations.

:func:`record` runs a policy in a batched env and keeps, per step, the observations it saw,
which members started an episode with them and the duty it returned. :func:`replay_onnx` and
:func:`replay_c` feed the same observations to an exported controller (carrying its state,
resetting it where an episode started) and return its duties, so that the difference to the
recorded ones is the export's error alone.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Recording", "compile_c", "compiler", "record", "replay_c", "replay_onnx"]


@dataclass
class Recording:
    """``obs (T, N, obs_dim)`` float32, ``first (T, N)`` bool, ``duty (T, N)`` float32,
    ``held (N,)`` bool."""

    obs: np.ndarray
    first: np.ndarray
    duty: np.ndarray
    held: np.ndarray  # (N,) the first episode of each member ran to its end without losing the ball


def record(policy: Any, env: Any, steps: int, seed: int = 0) -> Recording:
    """``steps`` closed-loop steps of ``policy`` (``obs (N, d) -> duty (N, 1)`` with
    ``reset(mask)``) in the batched ``env``, from ``env.reset(seed=seed)``."""
    obs, _ = env.reset(seed=seed)
    n = obs.shape[0]
    rec_obs = np.zeros((steps, *obs.shape), np.float32)
    rec_first = np.zeros((steps, n), bool)
    rec_duty = np.zeros((steps, n), np.float32)
    first = np.ones(n, bool)
    lost = np.zeros(n, bool)
    ended = np.zeros(n, bool)
    for t in range(steps):
        duty = np.asarray(policy(obs), np.float32).reshape(n, 1)
        rec_obs[t], rec_first[t], rec_duty[t] = obs, first, duty[:, 0]
        obs, _, terminated, truncated, _ = env.step(duty)
        done = np.asarray(terminated, bool) | np.asarray(truncated, bool)
        lost |= np.asarray(terminated, bool) & ~ended
        ended |= done
        if done.any():
            policy.reset(done)
        first = done
    return Recording(rec_obs, rec_first, rec_duty, ~lost)


def replay_onnx(path: str | Path, recording: Recording) -> np.ndarray:
    """The duties of the ONNX controller at ``path`` on the recorded observations (all members at once)."""
    from .graph import onnx_session

    session = onnx_session(path)
    size = int(session.get_inputs()[1].shape[1])
    steps, n = recording.first.shape
    state = np.zeros((n, size), np.float64)
    out = np.zeros((steps, n), np.float32)
    for t in range(steps):
        duty, state = session.run(["duty", "next_state"], {
            "obs": recording.obs[t], "state": state, "first": recording.first[t, :, None].astype(np.float32)})
        out[t] = duty[:, 0]
    return out


#: Windows (MinGW gcc, clang): every DLL's code is position independent, and MinGW's gcc says
#: that ``-fPIC`` is ignored, a warning that ``-Werror`` makes an error; the C library's math
#: functions need no ``-lm`` there.
_WINDOWS = sys.platform == "win32"


def compiler() -> str | None:
    """The system C compiler (``cc``, ``gcc`` or ``clang`` on PATH), or None."""
    return shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


def compile_c(folder: str | Path, out: str | Path | None = None, cc: str | None = None) -> Path:
    """``maglev_policy.c`` in ``folder`` compiled as a shared library (strict C99, every
    warning an error); ``RuntimeError`` with the compiler's message when it fails or no C
    compiler is installed."""
    folder = Path(folder)
    cc = cc or compiler()
    if cc is None:
        raise RuntimeError("no C compiler (cc, gcc or clang) on PATH")
    lib = Path(out) if out is not None else folder / "libmaglev_policy.so"
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", *([] if _WINDOWS else ["-fPIC"]), "-shared",
           "-o", str(lib), str(folder / "maglev_policy.c"), *([] if _WINDOWS else ["-lm"])]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {done.stderr.strip()}")
    return lib


def replay_c(library: str | Path, recording: Recording, constants: dict[str, float],
             member: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Member ``member``'s recorded observations through the compiled controller: its duties
    ``(T,)``, and the observations ``maglev_observation()`` builds from the readings the
    recorded ones encode ``(T, obs_dim)`` (the rig's side of the loop; ``constants``: the
    env's observation constants)."""
    lib = ctypes.CDLL(str(library))
    lib.maglev_policy_step.argtypes = [ctypes.POINTER(ctypes.c_float), ctypes.POINTER(ctypes.c_float)]
    lib.maglev_policy_step.restype = ctypes.c_int
    lib.maglev_observation.argtypes = [ctypes.c_double] * 4 + [ctypes.POINTER(ctypes.c_float)]
    steps = recording.first.shape[0]
    dim = recording.obs.shape[2]
    duties = np.zeros(steps, np.float32)
    built = np.zeros((steps, dim), np.float32)
    duty = ctypes.c_float()
    consts = constants
    obs_buf = (ctypes.c_float * dim)()
    out_buf = (ctypes.c_float * dim)()
    def last_duty(obs5: float) -> float:  # the observation's last duty (a bipolar one is itself)
        return (obs5 + 1.0) * 0.5 if consts.get("w_min", 0.0) == 0.0 else obs5

    for t in range(steps):
        o = recording.obs[t, member]
        if recording.first[t, member]:
            lib.maglev_policy_reset()
            lib.maglev_observation_reset()
        # the readings the observation encodes: sensor voltage, current, reference, last duty
        lib.maglev_observation(float(o[0]) * consts["v_range"], float(o[2]) * consts["i_range"],
                               (float(o[3]) + 1.0) * 0.5 * consts["z_max"], last_duty(float(o[5])), out_buf)
        built[t] = np.frombuffer(out_buf, np.float32)
        obs_buf[:] = [float(v) for v in o]
        if lib.maglev_policy_step(obs_buf, ctypes.byref(duty)) != 0:
            raise RuntimeError(f"maglev_policy_step refused the observation of step {t}")
        duties[t] = duty.value
    return duties, built

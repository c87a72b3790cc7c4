"""SB3 callbacks for MagLev training: control metrics in TensorBoard, evaluation, Ctrl-C.

* :class:`MagLevMetricsCallback` logs, from the env's step info (true gap, reference, duty),
  per finished training episode: ``maglev/rms_gap_error_mm``, ``maglev/success_rate``,
  ``maglev/ep_length`` and ``maglev/mean_duty`` (means over the last ``window`` episodes).
  It reads the batched info straight from :class:`agents.vec_env.SB3VecEnvAdapter` (no per-member
  dicts needed) and falls back to SB3's per-env info dicts (a ``DummyVecEnv`` of single envs).
* :class:`MagLevEvalCallback` is SB3's ``EvalCallback`` plus the same metrics on the evaluation
  episodes (``eval/rms_gap_error_mm``, ``eval/success_rate``, ``eval/ep_length``, ``eval/mean_duty``), a CSV of them
  (``evaluations.csv``: the learning curve) and the VecNormalize statistics of the best model.
* :class:`TrialEvaluation` measures a hyperparameter trial's model at set points of its
  training and reports to the Optuna trial, which its pruner may stop (:mod:`agents.optimize`).
* :class:`ProgressBarCallback` is SB3's progress bar (``learn(progress_bar=True)``) on stderr, the
  stream ``train.py -P`` is decided on and the harness's bars use, instead of stdout.
* :class:`CheckpointCallback` is SB3's, and :class:`MagLevEvalCallback`'s evaluation writes its
  files, with a Ctrl-C or ``kill`` held back meanwhile (:func:`maglev_gym.outputs.signals_deferred`:
  SB3 writes its model, statistics and evaluations in place, and an interruption there would
  leave a truncated ``best_model.zip``).
"""

from __future__ import annotations

import csv
import os
import sys
import warnings
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.callbacks import CheckpointCallback as SB3CheckpointCallback
from stable_baselines3.common.callbacks import ProgressBarCallback as SB3ProgressBarCallback

from agents.evaluation.scenarios import success_bands
from agents.final_info import step_values as batched_step_values
from agents.vec_env import SB3VecEnvAdapter, terminated_from_infos
from maglev_gym.outputs import is_terminal, signals_deferred

__all__ = [
    "CheckpointCallback",
    "EpisodeMetrics",
    "MagLevEvalCallback",
    "MagLevMetricsCallback",
    "ProgressBarCallback",
    "TrialEvaluation",
    "success_band_of",
]


def success_band_of(vec_env: Any) -> float | None:
    """The harness's success band [m] for ``vec_env``'s plant (the final ``|error|`` of a
    success: :func:`agents.evaluation.scenarios.success_bands`, 0.025 of the travel, 0.5 mm on
    ``mls``), or ``None`` for an env without MagLev's ``params`` (nothing to measure)."""
    try:
        params = vec_env.get_attr("params", [0])[0]
        return success_bands(float(params.z_max))["success_band"]
    except (AttributeError, TypeError):
        return None

_KEYS = ("gap", "reference", "duty")


class EpisodeMetrics:
    """Running per-member sums of one episode each: squared gap error, duty, steps.

    ``update(gap, reference, duty, dones, terminated)`` with ``(N,)`` arrays of the step just
    taken (for finished members: the episode's last step); returns the finished episodes'
    ``(rms [m], mean duty, length, success)`` lists.
    """

    def __init__(self, n: int, success_band: float):
        self.n = n
        self.band = success_band
        self.sq = np.zeros(n)
        self.duty = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)

    def update(self, gap: np.ndarray, reference: np.ndarray, duty: np.ndarray, dones: np.ndarray,
               terminated: np.ndarray) -> list[tuple[float, float, int, bool]]:
        """Add the step's values; the finished members' episodes (class docstring)."""
        err = np.asarray(gap, dtype=float) - np.asarray(reference, dtype=float)
        self.sq += err * err
        self.duty += np.asarray(duty, dtype=float)
        self.steps += 1
        out = []
        dones = np.asarray(dones, dtype=bool)
        if dones.any():
            for i in np.flatnonzero(dones):
                steps = max(int(self.steps[i]), 1)
                out.append((
                    float(np.sqrt(self.sq[i] / steps)),
                    float(self.duty[i] / steps),
                    int(self.steps[i]),
                    bool((not terminated[i]) and abs(err[i]) <= self.band),
                ))
            self.sq[dones] = 0.0
            self.duty[dones] = 0.0
            self.steps[dones] = 0
        return out


def step_values(vec_env: Any, infos: Any, dones: np.ndarray, n: int) -> tuple[np.ndarray, ...] | None:
    """``(gap, reference, duty, terminated)`` arrays of the last step, or None when the env's
    info has no gap. Finished members report their episode's last step (``final_info``)."""
    base = vec_env.unwrapped if vec_env is not None else None
    if isinstance(base, SB3VecEnvAdapter):
        vals = batched_step_values(base.last_info, _KEYS, dones)
        if vals is None:
            return None
        return (*(vals[k] for k in _KEYS), np.asarray(base.last_terminated, dtype=bool))
    # per-env info dicts (DummyVecEnv of single envs: a finished member's dict is its last step's)
    if not infos or "gap" not in infos[0]:
        return None
    gap = np.array([d.get("gap", np.nan) for d in infos], dtype=float)
    ref = np.array([d.get("reference", np.nan) for d in infos], dtype=float)
    duty = np.array([d.get("duty", np.nan) for d in infos], dtype=float).reshape(n, -1)[:, 0]
    return gap, ref, duty, terminated_from_infos(dones, infos)


class MagLevMetricsCallback(BaseCallback):
    """Training-episode control metrics in the logger (TensorBoard): RMS gap error [mm],
    success rate, episode length, mean duty; means over the last ``window`` episodes.
    ``success_band`` [m]: ``None`` for the harness's band of the training env's plant
    (:func:`success_band_of`)."""

    def __init__(self, window: int = 100, success_band: float | None = None, verbose: int = 0):
        super().__init__(verbose)
        self.window = window
        self.success_band = success_band
        self.rms = deque(maxlen=window)
        self.duty = deque(maxlen=window)
        self.length = deque(maxlen=window)
        self.success = deque(maxlen=window)
        self.tracker: EpisodeMetrics | None = None
        self.disabled = False

    def _on_training_start(self) -> None:
        band = self.success_band if self.success_band is not None else success_band_of(self.training_env)
        if band is None:
            self.disabled = True  # not a MagLev env: nothing to log
            return
        self.tracker = EpisodeMetrics(self.training_env.num_envs, band)

    def _on_step(self) -> bool:
        if self.disabled:
            return True
        n = self.training_env.num_envs
        vals = step_values(self.training_env, self.locals.get("infos"), self.locals["dones"], n)
        if vals is None:
            self.disabled = True  # not a MagLev env: nothing to log
            return True
        gap, ref, duty, term = vals
        for rms, duty_mean, length, ok in self.tracker.update(gap, ref, duty, self.locals["dones"], term):
            self.rms.append(rms)
            self.duty.append(duty_mean)
            self.length.append(length)
            self.success.append(ok)
        if self.rms:
            self.logger.record("maglev/rms_gap_error_mm", 1e3 * float(np.mean(self.rms)))
            self.logger.record("maglev/success_rate", float(np.mean(self.success)))
            self.logger.record("maglev/ep_length", float(np.mean(self.length)))
            self.logger.record("maglev/mean_duty", float(np.mean(self.duty)))
        return True


class ProgressBarCallback(SB3ProgressBarCallback):
    """SB3's rich progress bar over the steps of ``learn``, drawn on ``file`` (default: stderr).

    SB3's own draws on stdout (rich's default console), so ``train.py > train.log`` in a
    terminal showed no bar while training and wrote its last state into the log. The training
    logs are left on stdout: rich moves stdout's prints above the bar only when stdout is a
    terminal too (redirected, they stay in their file)."""

    def __init__(self, file: Any = None) -> None:
        super().__init__()
        self.file = file

    def _on_training_start(self) -> None:
        from rich.console import Console
        from tqdm import TqdmExperimentalWarning
        from tqdm.rich import tqdm

        file = self.file if self.file is not None else sys.stderr
        options = {"console": Console(file=file), "redirect_stdout": is_terminal(sys.stdout)}
        with warnings.catch_warnings():  # "rich is experimental/alpha": SB3 silences it too
            warnings.simplefilter("ignore", TqdmExperimentalWarning)
            self.pbar = tqdm(total=self.locals["total_timesteps"] - self.model.num_timesteps, options=options)


class MagLevEvalCallback(EvalCallback):
    """``EvalCallback`` that also measures the control metrics of the evaluation episodes,
    appends them to ``<log_path>/evaluations.csv`` and, on a new best model, saves the
    training env's VecNormalize statistics as ``best_vecnormalize.pkl`` next to it.

    ``eval_seed``: the evaluation env is re-seeded with it before every evaluation, so every
    evaluation plays the same episodes (plants, sensors, references, start states) and the
    best model is chosen on a fixed test set; without it (SB3's behaviour) each evaluation
    gets the next episodes of the env's stream and the choice partly rewards easy draws.
    ``success_band`` [m]: ``None`` for the harness's band of the evaluation env's plant
    (:func:`success_band_of`).
    """

    def __init__(self, *args: Any, success_band: float | None = None, eval_seed: int | None = None, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.success_band = success_band
        self.eval_seed = eval_seed
        self._episodes: list[tuple[float, float, int, bool]] = []
        self._tracker: EpisodeMetrics | None = None
        self._last_dones = None
        self.last_metrics: dict[str, float] = {}

    def _log_success_callback(self, locals_, globals_) -> None:
        super()._log_success_callback(locals_, globals_)
        n = self.eval_env.num_envs
        dones = locals_["dones"]
        # called once per member per step (for members still counting episodes): do the
        # whole batch at the first call of each step, then keep only the members that count
        if dones is self._last_dones:
            return
        self._last_dones = dones
        if self._tracker is None or self._tracker.n != n:
            band = self.success_band if self.success_band is not None else success_band_of(self.eval_env)
            if band is None:
                return  # not a MagLev env
            self._tracker = EpisodeMetrics(n, band)
        vals = step_values(self.eval_env, locals_.get("infos"), dones, n)
        if vals is None:
            return
        gap, ref, duty, term = vals
        counts, targets = locals_["episode_counts"], locals_["episode_count_targets"]
        finished = np.flatnonzero(np.asarray(dones, dtype=bool))
        results = self._tracker.update(gap, ref, duty, dones, term)
        for k, res in zip(finished, results, strict=True):
            if counts[k] < targets[k]:
                self._episodes.append(res)

    def _on_step(self) -> bool:
        evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if evaluating:
            self._episodes = []
            self._tracker = None
            self._last_dones = None
            if self.eval_seed is not None:  # applied at evaluate_policy's reset
                self.eval_env.seed(self.eval_seed)
        if not evaluating:
            return super()._on_step()
        # the evaluation writes best_model.zip, evaluations.npz, best_vecnormalize.pkl and
        # evaluations.csv: all of them or none, whatever signal comes (held back while the
        # evaluation's episodes run and the files are written: SB3 does both in one call)
        with signals_deferred():
            return self._evaluate_and_save()

    def _evaluate_and_save(self) -> bool:
        previous_best = self.best_mean_reward
        cont = super()._on_step()
        if self._episodes:
            rms, duty, length, ok = (np.array(x) for x in zip(*self._episodes, strict=True))
            self.last_metrics = {
                "timesteps": int(self.num_timesteps),
                "mean_reward": float(self.last_mean_reward),
                "success_rate": float(ok.mean()),
                "rms_gap_error_mm": 1e3 * float(rms.mean()),
                "mean_duty": float(duty.mean()),
                "ep_length": float(length.mean()),
                "episodes": len(ok),
            }
            self.logger.record("eval/rms_gap_error_mm", self.last_metrics["rms_gap_error_mm"])
            self.logger.record("eval/success_rate", self.last_metrics["success_rate"])
            self.logger.record("eval/mean_duty", self.last_metrics["mean_duty"])
            self.logger.record("eval/ep_length", self.last_metrics["ep_length"])
            # a row of its own after SB3's evaluation row: with its step, as SB3 writes that one
            self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
            self.logger.dump(self.num_timesteps)
            if self.log_path is not None:
                path = Path(self.log_path).parent / "evaluations.csv"  # SB3: <log_path>/evaluations
                new = not path.exists()
                with open(path, "a", newline="", encoding="utf-8") as f:
                    w = csv.DictWriter(f, fieldnames=list(self.last_metrics))
                    if new:
                        w.writeheader()
                    w.writerow(self.last_metrics)
        if self.best_mean_reward > previous_best and self.best_model_save_path is not None:
            vn = self.model.get_vec_normalize_env()
            if vn is not None:
                vn.save(os.path.join(self.best_model_save_path, "best_vecnormalize.pkl"))
        return cont


class TrialEvaluation(BaseCallback):
    """SB3 callback: at each of :func:`agents.optimize.evaluation_points` but the last, the objective's measure
    of the model as it is (``score``: ``model -> (value, summaries)``), reported to the Optuna
    ``trial`` as its step ``k`` (1, 2, ...: the zoo's evaluation index, what the pruners count);
    when the pruner says so, training stops and :attr:`pruned` is set. The last point is the
    trial's result, measured by :meth:`finish` on the trained model. :attr:`reports` keeps
    ``(training steps, value)`` of each. With ``progress`` (Optuna's bar is drawn, ``-P``) the
    verbose lines go through ``tqdm.write``, above the bar: a plain print lands on its line."""

    def __init__(self, trial: Any, score: Callable[[Any], tuple[float, dict]], points: list[int], verbose: int = 0,
                 progress: bool = False):
        super().__init__(verbose)
        self.trial, self.score, self.points, self.progress = trial, score, list(points), progress
        self.next = 0
        self.pruned = False
        self.reports: list[tuple[int, float]] = []

    def _report(self, value: float) -> None:
        self.reports.append((int(self.num_timesteps), value))
        self.trial.report(value, len(self.reports))
        if self.verbose:
            line = f"[optimize] trial {self.trial.number}: {value:.4f} mm after {self.num_timesteps} steps"
            if self.progress:  # Optuna's bar's own class (tqdm.auto): its write clears and redraws the bar
                from tqdm.auto import tqdm

                tqdm.write(line)
            else:
                print(line)

    def _on_step(self) -> bool:
        if self.next >= len(self.points) - 1 or self.num_timesteps < self.points[self.next]:
            return True
        while self.next < len(self.points) - 1 and self.num_timesteps >= self.points[self.next]:
            self.next += 1
        value, _ = self.score(self.model)
        self._report(value)
        if self.trial.should_prune():
            self.pruned = True
            return False
        return True

    def finish(self, model: Any) -> tuple[float, dict]:
        """The trained model's measure, reported as the last point; the trial's objective."""
        self.model = model
        self.num_timesteps = int(model.num_timesteps)
        value, summaries = self.score(model)
        self._report(value)
        return value, summaries


class CheckpointCallback(SB3CheckpointCallback):
    """SB3's ``CheckpointCallback`` whose saves (model, statistics, replay buffer) a Ctrl-C or
    ``kill`` cannot cut short (:func:`signals_deferred`), and whose folder comes with its first
    save (SB3 makes it at the start: a run shorter than ``save_freq`` would leave it empty)."""

    def _init_callback(self) -> None:
        pass

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq:
            return True
        with signals_deferred():
            os.makedirs(self.save_path, exist_ok=True)
            return super()._on_step()



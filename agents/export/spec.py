"""What a deployed controller computes, read off the objects the Python policy runs.

:func:`controller_spec` turns a trained model (through the wrapper chain
:meth:`agents.loading.TrainedModel.policy` rebuilds around an env) or the ``lqr`` /
``lqr-scheduled`` baseline into a :class:`ControllerSpec`: plain arrays and numbers, no
Python objects. Both back-ends read only this: the ONNX graph (:mod:`.graph`) and the C
source (:mod:`.c_source`), so each is checked against the same Python policy.

One control step of a spec, from the env's observation ``obs`` (:data:`maglev_gym.envs.core.SENSOR_OBS`):

1. ``lqr`` (the baseline, or a residual agent's base): the :class:`agents.lqr.LQRController`
   step (nominal sensor curve inverted, reference prefilter, operating point from the plant's
   force law, Kalman observer with its bias state, regulator, anti-windup) and its features;
2. what the agent sees (``observe``: the observation, the controller's features, or both);
3. the observation links in the run's order (``links``): SB3's ``VecNormalize`` with the
   saved statistics, the frame stack (zero or reset padding);
4. the actor network (deterministic: the Gaussian's mean, SAC's ``tanh`` of it), then SB3's
   ``predict`` (clip to the action space, or unscale a squashed action);
5. the action mapping to the duty: ``[-1, 1]`` onto ``[0, 1]`` (``normalize_actions``), the
   residual ``clip(w_lqr + scale a, 0, 1)`` (and the observer told the duty applied), or the
   duty itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["ControllerSpec", "Layer", "LQRSpec", "Normalization", "controller_spec", "network_layers"]

#: activation modules the exporters implement (torch class name -> kind)
ACTIVATIONS = {"Tanh": "tanh", "ReLU": "relu", "ELU": "elu", "LeakyReLU": "leaky_relu", "Sigmoid": "sigmoid",
               "Hardtanh": "hardtanh", "Identity": "identity", "SiLU": "silu"}


@dataclass(frozen=True)
class Layer:
    """One layer of the actor: ``linear`` (``weight (out, in)``, ``bias (out,)``) or an
    activation (:data:`ACTIVATIONS`; ``param``: ELU's alpha, LeakyReLU's slope, Hardtanh's
    ``(min, max)``)."""

    kind: str
    weight: np.ndarray | None = None
    bias: np.ndarray | None = None
    param: tuple = ()


@dataclass(frozen=True)
class Normalization:
    """SB3 ``VecNormalize``'s observation statistics: ``clip((x - mean) / sqrt(var + eps), -clip, clip)``."""

    mean: np.ndarray
    var: np.ndarray
    epsilon: float
    clip: float


@dataclass(frozen=True)
class LQRSpec:
    """An :class:`agents.lqr.LQRController` as numbers (its design for one env).

    Attributes:
        scheduled: gains picked per step at the grid gap nearest the set-point.
        grid: ``(G,)`` design gaps [m] (one: the nominal gap).
        K: ``(G, 4 + delay)`` regulator gains; Ao ``(G, 4, 4)``, Bo ``(G, 4)``, M ``(G, 4, 2)``
            the observer's discrete model and corrector gain.
        rest_bias, rest_duty: ``(G,)`` the bias and the duty excess per ampere of current over
            the equilibrium's at rest, the start of an episode (:class:`agents.lqr.LQRDesign`);
            rest_band the fraction of the holding current that excess is clipped to
            (:data:`agents.lqr.REST_CURRENT_BAND`).
        delay: drive delay [periods] (pending commands in the regulator state).
        dt: control period [s].
        prefilter: ``(Af (2, 2), Bf (2,))`` of the reference prefilter, or None.
        clip_low, clip_high: the set-point's clip of the operating point [m] (the gaps whose
            equilibrium the drive reaches).
        w_min: the duty's lower limit (-1: a bipolar drive).
        plant: ``m, g, R, E, u_offset, u_knee, z_max`` and the force law (``law``, ``L_inf``, ``L0``,
            ``a``, ``K``, ``min_gap``) of the nominal plant.
        sensor: the nominal curve ``c, A, z0, s`` and the inverted range ``x_lo, x_hi``.
        weights: Bryson weights of the features (``gap, velocity, current_fraction, integral, duty``).
    """

    scheduled: bool
    grid: np.ndarray
    K: np.ndarray
    Ao: np.ndarray
    Bo: np.ndarray
    M: np.ndarray
    rest_bias: np.ndarray
    rest_duty: np.ndarray
    rest_band: float
    delay: int
    dt: float
    prefilter: tuple[np.ndarray, np.ndarray] | None
    clip_low: float
    clip_high: float
    w_min: float
    plant: dict[str, float]
    sensor: dict[str, float]
    weights: dict[str, float]

    @property
    def state_size(self) -> int:
        """``xhat (4), xi, pending duties (delay), u_prev, set-point and rate (2)``."""
        return 8 + self.delay


@dataclass(frozen=True)
class ControllerSpec:
    """A deployable controller: see the module docstring for the step it describes.

    Attributes:
        name: a label (``ppo/MagLev-v0_3``, ``lqr``).
        source: the model file, or the baseline's name.
        obs_dim: the env's observation size.
        constants: the env's :meth:`~maglev_gym.envs.core.MagLevCore.observation_constants`.
        env_kwargs: the env keyword arguments the controller was designed for.
        lqr: the LQR step, or None (a plain agent).
        observe: what the agent sees of a residual's controller (:data:`agents.residual.OBSERVE`);
            False also for a plain agent.
        feature_columns: the controller's feature columns the agent sees (``observe``).
        links: ``normalize`` and ``frame_stack`` in the order the run applies them.
        normalization: VecNormalize's statistics, or None.
        frame_stack, padding: frames stacked and how a new episode's stack is filled.
        layers: the actor's layers (empty: the LQR alone).
        squash: SB3's predict unscales a squashed action (SAC, TD3) instead of clipping it.
        action_low, action_high: the model's action space (one dimension).
        mapping: ``duty`` (the action is the duty), ``normalize_actions`` or ``residual``.
        residual_scale: the residual's scale.
        duty_low, duty_high: the env's duty box that ``normalize_actions`` maps ``[-1, 1]`` onto
            (``[0, 1]``; a bipolar drive's ``[-1, 1]``).
        command_range: ``(c_lo, c_hi)``, the rig's commands of duty 0 and 1 (a preset file's
            ``drive.command_range``: the driver gets ``c_lo + w (c_hi - c_lo)``), or None
            (a built-in preset, a file without a drive section, a bipolar drive: the duty is
            the command).
    """

    name: str
    source: str
    obs_dim: int
    constants: dict[str, float]
    env_kwargs: dict[str, Any]
    lqr: LQRSpec | None = None
    observe: bool | str = False
    feature_columns: tuple[int, ...] = ()
    links: tuple[str, ...] = ()
    normalization: Normalization | None = None
    frame_stack: int = 1
    padding: str = "zero"
    layers: tuple[Layer, ...] = field(default=())
    squash: bool = False
    action_low: float = 0.0
    action_high: float = 1.0
    mapping: str = "duty"
    residual_scale: float = 0.0
    duty_low: float = 0.0
    duty_high: float = 1.0
    command_range: tuple[float, float] | None = None

    @property
    def agent_obs_dim(self) -> int:
        """What the agent sees per frame (before stacking)."""
        if self.lqr is None or self.observe is False:
            return self.obs_dim
        return (self.obs_dim if self.observe is True else 0) + len(self.feature_columns)

    @property
    def stack_size(self) -> int:
        """Values the frame stack keeps (0 without one)."""
        return self.frame_stack * self.agent_obs_dim if self.frame_stack > 1 else 0

    @property
    def state_size(self) -> int:
        """The controller's state carried from one step to the next: the LQR's, then the stack."""
        return (self.lqr.state_size if self.lqr is not None else 0) + self.stack_size


def network_layers(model: Any) -> tuple[tuple[Layer, ...], bool]:
    """The deterministic actor of an SB3 model as :class:`Layer`\\ s, and whether SB3's predict
    unscales its output (a squashed action) rather than clipping it. ``ValueError`` for a
    features extractor other than SB3's flatten, or a layer the exporters do not implement."""
    import torch.nn as nn
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    if hasattr(policy, "mlp_extractor"):  # PPO, A2C: latent_pi -> action_net (the Gaussian's mean)
        extractor = policy.pi_features_extractor if not policy.share_features_extractor else policy.features_extractor
        modules = [policy.mlp_extractor.policy_net, policy.action_net]
        squash = bool(policy.squash_output)
        if squash:
            modules.append(nn.Tanh())
    elif hasattr(policy, "actor") and hasattr(policy.actor, "latent_pi"):  # SAC, TQC: tanh(mu(latent_pi))
        extractor = policy.actor.features_extractor
        modules, squash = [policy.actor.latent_pi, policy.actor.mu, nn.Tanh()], True
    elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):  # TD3, DDPG: mu ends in tanh
        extractor = policy.actor.features_extractor
        modules, squash = [policy.actor.mu], True
    else:
        raise ValueError(f"cannot export the policy {type(policy).__name__}: not an SB3 actor-critic or actor policy")
    if not isinstance(extractor, FlattenExtractor):
        raise ValueError(f"cannot export a {type(extractor).__name__} features extractor (only SB3's FlattenExtractor)")
    layers: list[Layer] = []

    def walk(module: nn.Module) -> None:
        if isinstance(module, nn.Sequential):
            for child in module:
                walk(child)
        elif isinstance(module, nn.Linear):
            w = module.weight.detach().cpu().numpy().astype(np.float32)
            b = (module.bias.detach().cpu().numpy() if module.bias is not None else np.zeros(w.shape[0])).astype(np.float32)
            layers.append(Layer("linear", w, b))
        elif type(module).__name__ in ACTIVATIONS:
            kind = ACTIVATIONS[type(module).__name__]
            param: tuple = ()
            if kind == "elu":
                param = (float(module.alpha),)
            elif kind == "leaky_relu":
                param = (float(module.negative_slope),)
            elif kind == "hardtanh":
                param = (float(module.min_val), float(module.max_val))
            layers.append(Layer(kind, param=param))
        else:
            raise ValueError(f"cannot export the layer {type(module).__name__} (implemented: Linear, "
                             f"{', '.join(ACTIVATIONS)})")

    for m in modules:
        walk(m)
    return tuple(layers), squash


def lqr_spec(controller: Any) -> LQRSpec:
    """An :class:`agents.lqr.LQRController`'s design as numbers: every grid point's gains and
    observer (the Python controller designs them as the set-point reaches them)."""
    from agents.lqr import REST_CURRENT_BAND
    from maglev_gym.physics import TEXTBOOK_MIN_GAP

    c = controller
    designs = [c.design_at(float(g)) for g in c.grid]
    p = c.params
    law = p.magnetics.record_values()
    x_lo, x_hi = c.sensor.tanh_range
    prefilter = c.prefilter
    return LQRSpec(
        scheduled=bool(c.scheduled), grid=np.asarray(c.grid, dtype=float),
        K=np.stack([d.K[0] for d in designs]), Ao=np.stack([d.Ao for d in designs]),
        Bo=np.stack([d.Bo[:, 0] for d in designs]), M=np.stack([d.M for d in designs]),
        rest_bias=np.array([float(d.rest_bias[0]) for d in designs]), rest_duty=np.array([float(d.rest_duty[0, 0]) for d in designs]),
        rest_band=float(REST_CURRENT_BAND),
        delay=int(c.delay), dt=float(c.dt),
        prefilter=None if prefilter is None else (np.asarray(prefilter[0], float), np.asarray(prefilter[1], float)[:, 0]),
        clip_low=c.low_gap, clip_high=c.top_gap, w_min=float(c.w_min),
        plant={"m": float(p.m), "g": float(p.g), "R": float(p.R), "E": float(p.E), "u_offset": float(p.u_offset),
               "u_knee": float(p.u_knee), "z_max": float(p.z_max), "law": int(law["law"]), "L_inf": float(law.get("L_inf", 0.0)),
               "L0": float(law.get("L0", 0.0)), "a": float(law.get("a", 0.0)), "K": float(law.get("K", 0.0)),
               "min_gap": float(TEXTBOOK_MIN_GAP)},
        sensor={"c": float(c.sensor.c), "A": float(c.sensor.A), "z0": float(c.sensor.z0), "s": float(c.sensor.s),
                "x_lo": float(x_lo), "x_hi": float(x_hi)},
        weights={"gap": float(c.weights.gap), "velocity": float(c.weights.velocity),
                 "current_fraction": float(c.weights.current_fraction), "integral": float(c.weights.integral),
                 "duty": float(c.weights.duty)},
    )


def _command_range(config: Any) -> tuple[float, float] | None:
    """The rig's commands of duty 0 and 1 for the env ``config``: its preset file's
    ``drive.command_range`` (what the calibration fitted the drive map over), where the
    duty spans it; None otherwise (a bipolar drive's duty in ``[-1, 1]`` spans no file's range)."""
    from maglev_gym.physics import preset_file

    if not preset_file.is_preset_path(config.preset) or config.drive.bipolar:
        return None
    drive = preset_file.read_preset_file(config.preset).drive
    if not drive:
        return None
    lo, hi = drive["command_range"]
    return float(lo), float(hi)


def controller_spec(policy: Any, env: Any, *, name: str, source: str, env_kwargs: dict) -> ControllerSpec:
    """The spec of ``policy`` acting in ``env`` (a batched MagLev env): an
    :class:`agents.lqr.LQRController` (the baseline) or an :class:`agents.loading.ModelPolicy`
    (a trained model through its run's chain, whose links are read from the chain itself)."""
    from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize

    from agents.loading import ModelPolicy, ObservationFeed
    from agents.lqr import LQRController
    from agents.residual import SETPOINT_FEATURES, VecResidualLQR
    from agents.wrappers import VecFrameStackReset, VecNormalizeActions, VecRewardShift

    base = getattr(env, "unwrapped", env)
    if base.config.obs_mode != "sensor":
        raise ValueError(f"the exporters build the sensor-mode observation; this env has obs_mode={base.config.obs_mode!r}")
    common = dict(name=name, source=source, obs_dim=len(base.obs_names), constants=base.observation_constants(),
                  env_kwargs=dict(env_kwargs), command_range=_command_range(base.config))
    if isinstance(policy, LQRController):
        return ControllerSpec(**common, lqr=lqr_spec(policy))
    if not isinstance(policy, ModelPolicy):
        raise ValueError(f"cannot export {type(policy).__name__}: a trained model or lqr / lqr-scheduled")
    links: list[str] = []
    fields: dict[str, Any] = {}
    link = policy.chain
    while not isinstance(link, ObservationFeed):  # outermost first
        if isinstance(link, VecNormalize):
            links.append("normalize")
            if link.norm_obs:
                fields["normalization"] = Normalization(np.asarray(link.obs_rms.mean, float), np.asarray(link.obs_rms.var, float),
                                                        float(link.epsilon), float(link.clip_obs))
        elif isinstance(link, VecFrameStack):
            links.append("frame_stack")
            fields["frame_stack"] = int(link.stacked_obs.n_stack)
            fields["padding"] = "reset" if isinstance(link, VecFrameStackReset) else "zero"
            if link.stacked_obs.channels_first or link.stacked_obs.stack_dimension != -1:
                raise ValueError("cannot export a frame stack of image observations")
        elif isinstance(link, VecNormalizeActions):
            if link.low.size != 1:
                raise ValueError(f"cannot export normalize_actions onto a {link.low.size}-dimensional action box; one duty only")
            fields.update(mapping="normalize_actions", duty_low=float(link.low[0]), duty_high=float(link.high[0]))
        elif isinstance(link, VecResidualLQR):
            fields.update(lqr=lqr_spec(link.controller), observe=link.spec.observe, mapping="residual",
                          residual_scale=float(link.spec.scale))
            features = link.controller.feature_names
            if link.spec.observe == "setpoint":
                fields["feature_columns"] = tuple(features.index(n) for n in SETPOINT_FEATURES)
            elif link.spec.observe is not False:
                fields["feature_columns"] = tuple(range(len(features)))
        elif not isinstance(link, VecRewardShift):  # the reward shift leaves observations and actions alone
            raise ValueError(f"cannot export the wrapper {type(link).__name__}")
        link = link.venv
    layers, squash = network_layers(policy.model)
    space = policy.model.action_space
    return ControllerSpec(**common, links=tuple(reversed(links)), layers=layers, squash=squash,
                          action_low=float(space.low.reshape(-1)[0]), action_high=float(space.high.reshape(-1)[0]),
                          **fields)

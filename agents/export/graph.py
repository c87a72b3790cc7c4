"""A :class:`~.spec.ControllerSpec` as a torch module with explicit state, exported to ONNX.

:class:`ControllerModule` computes one control step for a batch of ``N`` rigs:
``(obs (N, obs_dim) float32, state (N, S) float64, first (N, 1) float32) -> (duty (N, 1)
float32, next_state (N, S) float64)``, where ``first = 1`` marks an episode's first
observation (the frame stack refills, the observer starts from the reading) and ``S`` is
:attr:`~.spec.ControllerSpec.state_size` (at least 1). The LQR's arithmetic is float64 as in
:mod:`agents.lqr`; the network's float32 as in SB3; the casts between them sit where the
Python policy has them, so the module reproduces it to float rounding.

:func:`export_onnx` writes it with ``torch.onnx.export`` (SB3's documented route) and the
spec's scalings as metadata; :func:`onnx_session` runs it with onnxruntime.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from maglev_gym.outputs import replaced_file

from .spec import ControllerSpec

__all__ = ["ControllerModule", "export_onnx", "onnx_session", "metadata"]

F64, F32 = torch.float64, torch.float32


def _const(x: Any, dtype: torch.dtype = F64) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x), dtype=dtype)


class ControllerModule(nn.Module):
    """One step of ``spec`` (see :mod:`.spec`) on batches, with the state in and out."""

    def __init__(self, spec: ControllerSpec) -> None:
        super().__init__()
        self.spec = spec
        q = spec.lqr
        if q is not None:
            for name in ("grid", "K", "Ao", "Bo", "M", "rest_bias", "rest_duty"):
                self.register_buffer(name, _const(getattr(q, name)))
            if q.prefilter is not None:
                self.register_buffer("Af", _const(q.prefilter[0]))
                self.register_buffer("Bf", _const(q.prefilter[1]))
        if spec.normalization is not None:
            n = spec.normalization
            self.register_buffer("mean", _const(n.mean))
            self.register_buffer("std", _const(np.sqrt(n.var + n.epsilon)))
        for k, layer in enumerate(spec.layers):
            if layer.kind == "linear":
                self.register_buffer(f"W{k}", _const(layer.weight, F32))
                self.register_buffer(f"b{k}", _const(layer.bias, F32))

    @property
    def state_size(self) -> int:
        return max(self.spec.state_size, 1)

    # ---- the LQR step (agents.lqr.LQRController.__call__ for one design table) -------------
    def _force_per_ampere2(self, z: torch.Tensor) -> torch.Tensor:
        """The nominal law's force at 1 A [N] (``magnetics(p, z, 1)[2]`` of the compiled model)."""
        p = self.spec.lqr.plant
        if p["law"] == 0:  # exponential: (1/2) L'(z), L' = -L0/a exp(-z/a)
            return 0.5 * (-(p["L0"] * torch.exp(-z / p["a"])) / p["a"])
        if p["law"] == 1:  # hyperbolic: L' = -L0 a / (a + z)^2
            s = 1.0 / (p["a"] + z)
            return 0.5 * (-(p["L0"] * p["a"] * s) * s)
        if p["law"] == 2:  # offset inverse: L' = -L0 / (a + z)^2
            s = 1.0 / (p["a"] + z)
            return 0.5 * (-(p["L0"] * s) * s)
        return -p["K"] / torch.clamp(z, min=p["min_gap"])  # textbook: -K / max(z, min_gap)

    def _lqr(self, obs: torch.Tensor, st: torch.Tensor, first: torch.Tensor):
        q, c = self.spec.lqr, self.spec.constants
        d = q.delay
        o = obs.to(F64)
        n = o.shape[0]
        xhat, xi = st[:, 0:4], st[:, 4]
        queue = st[:, 5:5 + d]
        u_prev, rf_state = st[:, 5 + d], st[:, 6 + d:8 + d]
        r = (o[:, 3] + 1.0) * 0.5 * c["z_max"]
        cur = o[:, 2] * c["i_range"]
        v = o[:, 0] * c["v_range"]
        sn = q.sensor
        x = torch.clamp((sn["c"] - v) / sn["A"], sn["x_lo"], sn["x_hi"])
        z_meas = sn["z0"] + sn["s"] * (0.5 * (torch.log1p(x) - torch.log1p(-x)))  # arctanh
        fresh = first[:, 0] > 0.5
        if q.prefilter is not None:
            rf0 = torch.where(fresh[:, None], torch.stack([z_meas, torch.zeros_like(z_meas)], 1), rf_state)
            rf_state = rf0 @ self.Af.T + r[:, None] * self.Bf[None, :]
            rf, rdf = rf_state[:, 0], rf_state[:, 1]
        else:
            rf, rdf = r, torch.zeros_like(r)
        p = q.plant
        rc = torch.clamp(rf, q.clip_low, q.clip_high)
        i_eq = torch.sqrt(-p["m"] * p["g"] / self._force_per_ampere2(rc))
        u_eq = p["R"] * i_eq
        if p["u_knee"] > 0.0:  # the drive's knee: its affine volts (physics.model.drive_knee_inverse)
            u_eq = u_eq + p["u_knee"] * torch.log(1.0 - torch.exp(-u_eq / p["u_knee"]))  # (ONNX has no expm1)
        w_eq = (u_eq - p["u_offset"]) / p["E"]
        x_eq = torch.stack([rc, rdf, i_eq], 1)
        if q.scheduled:
            idx = torch.argmin(torch.abs(self.grid[None, :] - rc[:, None]), dim=1)
            K, Ao, Bo, M = self.K[idx], self.Ao[idx], self.Bo[idx], self.M[idx]
            rest_bias, rest_duty = self.rest_bias[idx], self.rest_duty[idx]
        else:
            K, Ao, Bo, M = (t[0].expand(n, *t.shape[1:]) for t in (self.K, self.Ao, self.Bo, self.M))
            rest_bias, rest_duty = self.rest_bias[0].expand(n), self.rest_duty[0].expand(n)
        # observer: predict from the last estimate with the duty applied, correct with (z, i);
        # about the equilibrium, at rest (agents.lqr: the set-point moving at rdf is none)
        xe = torch.stack([rc, torch.zeros_like(rc), i_eq, torch.zeros_like(rc)], 1)
        pred = xe + torch.einsum("nij,nj->ni", Ao, xhat - xe) + Bo * (u_prev - w_eq)[:, None]
        innov = torch.stack([z_meas - pred[:, 0], cur - pred[:, 2]], 1)
        post = pred + torch.einsum("nij,nj->ni", M, innov)
        # a start at rest holding its own current (agents.lqr): the excess over i_eq is the
        # plant's; the bias that explains it, the duty that holds it in flight, the integrator
        # whose command is that duty
        di = torch.maximum(torch.minimum(cur - i_eq, q.rest_band * i_eq), -q.rest_band * i_eq)
        dw = rest_duty * di
        start = torch.stack([z_meas, torch.zeros_like(z_meas), cur, rest_bias * di], 1)
        xhat = torch.where(fresh[:, None], start, post)
        xi_rest = -(K[:, 2] * di + K[:, 4:4 + d].sum(1) * dw + dw) / K[:, 3]
        xi = torch.where(fresh, xi_rest, xi)
        if d:
            queue = torch.where(fresh[:, None], (w_eq + dw)[:, None].expand(n, d), queue)
        # regulator with the pending commands of the delay
        dx = xhat[:, :3] - x_eq
        s = torch.cat([dx, xi[:, None], queue - w_eq[:, None]], 1)
        u_unc = w_eq - (K * s).sum(1)
        u = torch.clamp(u_unc, q.w_min, 1.0)
        w = q.weights
        features = torch.stack([
            dx[:, 0] / w["gap"], dx[:, 1] / w["velocity"], dx[:, 2] / (w["current_fraction"] * torch.abs(x_eq[:, 2]) + 1e-9),
            xhat[:, 3] / 1.0, xi / w["integral"], (u - w_eq) / w["duty"], (rf - r) / w["gap"],
            2.0 * r / p["z_max"] - 1.0], 1).clamp(-10.0, 10.0)
        # conditional integration (anti-windup), then the queue of commands in flight
        e = xhat[:, 0] - rf
        du_int = -K[:, 3] * q.dt * e
        freeze = ((u_unc > 1.0) & (du_int > 0)) | ((u_unc < q.w_min) & (du_int < 0))
        xi = torch.where(freeze, xi, xi + q.dt * e)
        if d:
            u_prev = queue[:, 0]
            queue = torch.cat([queue[:, 1:], u[:, None]], 1)
        else:
            u_prev = u
        return u, features, [xhat, xi[:, None], queue, u_prev[:, None], rf_state]

    # ---- the agent --------------------------------------------------------------------------
    def _network(self, x: torch.Tensor) -> torch.Tensor:
        for k, layer in enumerate(self.spec.layers):
            if layer.kind == "linear":
                x = x @ getattr(self, f"W{k}").T + getattr(self, f"b{k}")
            elif layer.kind == "tanh":
                x = torch.tanh(x)
            elif layer.kind == "relu":
                x = torch.relu(x)
            elif layer.kind == "elu":
                x = nn.functional.elu(x, alpha=layer.param[0])
            elif layer.kind == "leaky_relu":
                x = nn.functional.leaky_relu(x, negative_slope=layer.param[0])
            elif layer.kind == "sigmoid":
                x = torch.sigmoid(x)
            elif layer.kind == "silu":
                x = nn.functional.silu(x)
            elif layer.kind == "hardtanh":
                x = torch.clamp(x, layer.param[0], layer.param[1])
        return x

    def forward(self, obs: torch.Tensor, state: torch.Tensor, first: torch.Tensor):
        spec = self.spec
        fresh = first > 0.5
        new_state: list[torch.Tensor] = []
        at = 0
        base = None
        if spec.lqr is not None:
            size = spec.lqr.state_size
            base, features, lqr_state = self._lqr(obs, state[:, at:at + size], first)
            at += size
            if spec.layers == ():  # the baseline alone: its command is the duty
                duty = base.to(F32)[:, None]
                return duty, self._pad([*lqr_state], state, first)
            base32 = base.to(F32)
            feats = features.to(F32)[:, list(spec.feature_columns)]
            x = {False: obs, True: torch.cat([obs, feats], 1)}.get(spec.observe, feats)
        else:
            x = obs
        for link in spec.links:
            if link == "normalize" and spec.normalization is not None:
                nz = spec.normalization
                x = torch.clamp((x.to(F64) - self.mean) / self.std, -nz.clip, nz.clip).to(F32)
            elif link == "frame_stack" and spec.frame_stack > 1:
                k, dim = spec.frame_stack, x.shape[1]
                old = state[:, at:at + k * dim].to(F32)
                rolled = torch.cat([old[:, dim:], x], 1)
                pad = x.repeat(1, k) if spec.padding == "reset" else torch.cat([torch.zeros_like(old[:, dim:]), x], 1)
                x = torch.where(fresh, pad, rolled)
                at += k * dim
                stack_state = x.to(F64)
        a = self._network(x)
        lo, hi = spec.action_low, spec.action_high
        if spec.squash:  # SB3's unscale_action, float32
            a = lo + (0.5 * (a + 1.0) * (hi - lo))
        else:
            a = torch.clamp(a, lo, hi)
        if spec.mapping == "normalize_actions":
            lo_d, hi_d = spec.duty_low, spec.duty_high
            duty = (lo_d + (torch.clamp(a.to(F64), -1.0, 1.0) + 1.0) * 0.5 * (hi_d - lo_d)).to(F32)
        elif spec.mapping == "residual":
            duty = torch.clamp(base32.to(F64)[:, None] + spec.residual_scale * torch.clamp(a.to(F64), -1.0, 1.0),
                               spec.lqr.w_min, 1.0).to(F32)
            xhat, xi, queue, u_prev, rf_state = lqr_state
            if spec.lqr.delay:  # the observer is told the duty applied (set_applied)
                queue = torch.cat([queue[:, :-1], duty.to(F64)], 1)
            else:
                u_prev = duty.to(F64)
            new_state = [xhat, xi, queue, u_prev, rf_state]
        else:
            duty = a
        if spec.stack_size:
            new_state.append(stack_state)
        return duty, self._pad(new_state, state, first)

    def _pad(self, parts: list[torch.Tensor], state: torch.Tensor, first: torch.Tensor) -> torch.Tensor:
        """The next state; a stateless controller passes a zero state on (its graph keeps the
        ``state`` and ``first`` inputs, so that every export has the same interface)."""
        if not parts:
            return state * 0.0 + first.to(F64) * 0.0
        return torch.cat([p.reshape(state.shape[0], -1) for p in parts], 1)


def metadata(spec: ControllerSpec) -> dict[str, str]:
    """What a rig needs besides the graph, as ONNX metadata (JSON values)."""
    return {
        "maglev.name": spec.name, "maglev.source": spec.source,
        # strict JSON: no Infinity (an integral band of inf means "always integrate": null)
        "maglev.observation_constants": json.dumps({k: (v if math.isfinite(v) else None) for k, v in spec.constants.items()}),
        "maglev.env_kwargs": json.dumps(spec.env_kwargs, default=str),
        "maglev.state_size": str(max(spec.state_size, 1)),
        # a calibrated rig's commands of duty 0 and 1 (null: the duty is the command)
        "maglev.command_range": json.dumps(None if spec.command_range is None else list(spec.command_range)),
        "maglev.inputs": "obs (N, 8) float32: the env's observation; state (N, state_size) float64: zeros at the "
                         "start, then next_state; first (N, 1) float32: 1 at an episode's first observation",
        "maglev.outputs": f"duty (N, 1) float32 in [{spec.constants['w_min']:g}, 1]; next_state (N, state_size) float64",
    }


def export_onnx(spec: ControllerSpec, path: str | Path) -> Path:
    """Write ``spec`` as an ONNX graph (inputs ``obs``, ``state``, ``first``; outputs ``duty``,
    ``next_state``; a dynamic batch axis) with :func:`metadata`."""
    import onnx

    module = ControllerModule(spec).eval()
    args = (torch.zeros(1, spec.obs_dim), torch.zeros(1, module.state_size, dtype=F64), torch.ones(1, 1))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with replaced_file(path) as tmp:
        batch = {0: "batch"}
        with warnings.catch_warnings():
            # the TorchScript exporter on purpose: the torch.export one needs onnxscript, and its
            # graph of lqr missed the Python duty by 3.6e-6 against this one's 6e-8 (300 checked
            # steps; the check allows 1e-5). Only its deprecation notices are silenced: a
            # TracerWarning (a branch or a value traced as a constant) still reaches the caller
            warnings.filterwarnings("ignore", "You are using the legacy TorchScript-based ONNX export", DeprecationWarning)
            warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"torch\.onnx\.")
            torch.onnx.export(module, args, str(tmp), dynamo=False, input_names=["obs", "state", "first"],
                              output_names=["duty", "next_state"], opset_version=17,
                              dynamic_axes={"obs": batch, "state": batch, "first": batch, "duty": batch, "next_state": batch})
        model = onnx.load(str(tmp))
        for key, value in metadata(spec).items():
            entry = model.metadata_props.add()
            entry.key, entry.value = key, value
        onnx.checker.check_model(model)
        onnx.save(model, str(tmp))
    return path


def onnx_session(path: str | Path) -> Any:
    """An onnxruntime session on the CPU for an exported controller."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.log_severity_level = 3
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])

"""A :class:`~.spec.ControllerSpec` as a dependency-free C99 source and header pair.

``maglev_policy.h`` / ``maglev_policy.c``: the weights, statistics and gains as ``static const``
arrays, every buffer fixed in size, no ``malloc``, only ``<math.h>``. The API:

* ``void maglev_policy_reset(void)``: the next step starts an episode (the frame stack
  refills, the observer starts from the reading); the first step after loading is one.
* ``int maglev_policy_step(const float obs[MAGLEV_OBS_DIM], float *duty)``: one control
  period, the duty in ``[MAGLEV_W_MIN, 1]``; the controller keeps its own state (frame stack,
  observer, integral, set-point). Returns 0, or -1 for a non-finite observation or command (``*duty``
  then holds 0, and the next step starts afresh, as after ``maglev_policy_reset``).
* ``double maglev_drive_duty(double duty)``: the duty the drive applies for a command, as
  :func:`maglev_gym.drive.command` makes it (clipped, rounded to the PWM's levels): what the
  rig's loop passes to the next ``maglev_observation``.
* ``void maglev_observation_reset(void)`` and ``void maglev_observation(double sensor_v,
  double current_a, double reference_m, double duty_prev, float obs[MAGLEV_OBS_DIM])``: the
  env's observation built from the rig's readings, as :func:`maglev_gym.envs.task.observe`
  does (previous reading, error integral with its band, scalings), the constants
  ``MAGLEV_*`` in the header.

Why not a generic ONNX-to-C compiler: the step has state that must persist between calls in
fixed buffers, and the LQR's arithmetic is float64 (its set-point is metres near 1e-2, and
``float`` would lose the 1e-5 agreement the tests ask for) while the network is float32; a
graph compiler emits a pure float function of its inputs. The generator is small and its
output reads like :mod:`agents.lqr` and SB3's networks, line by line.
``MAGLEV_ACCUMULATE`` (default ``double``) is the type the network's dot products sum in.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from maglev_gym.outputs import write_text

from .spec import ControllerSpec

__all__ = ["c_sources", "write_c"]


def _floats(values: np.ndarray, double: bool, indent: str = "") -> str:
    """A C initializer with one brace level per dimension (exact: 17 or 9 significant digits)."""
    values = np.asarray(values, dtype=np.float64 if double else np.float32)
    if values.ndim <= 1:
        items = [_num(float(v)) if double else _f32(v) for v in values.reshape(-1)]
        if len(items) <= 6:
            return "{" + ", ".join(items) + "}"
        lines = [", ".join(items[k:k + 6]) for k in range(0, len(items), 6)]
        return "{\n" + ",\n".join(f"{indent}    {line}" for line in lines) + f"\n{indent}}}"
    inner = [_floats(v, double, indent + "    ") for v in values]
    return "{\n" + ",\n".join(f"{indent}    {x}" for x in inner) + f"\n{indent}}}"


def _f32(x: float) -> str:
    """A float literal: 9 significant digits (exact for float32) with a point and the f suffix."""
    text = f"{float(np.float32(x)):.9g}"
    if not any(ch in text for ch in ".en"):
        text += ".0"
    return text + "f"


def _array(name: str, values: np.ndarray, double: bool = True) -> str:
    values = np.asarray(values)
    dims = "".join(f"[{n}]" for n in values.shape) or "[1]"
    ctype = "double" if double else "float"
    return f"static const {ctype} {name}{dims} = {_floats(values, double)};\n"


def _comment(text: object) -> str:
    """``text`` as it may stand inside a ``/* ... */`` comment: the model's path, its name and
    the env's keyword arguments come from the user, and a folder named ``best*`` (the path
    ``best*/ppo/...``) would end the comment there, the rest of the path read as code (a
    newline after it, C of the path's choosing); a ``/*`` in it is a warning -Wall makes
    (``-Werror``: the check's build fails). Those pairs are split by a space, line breaks
    become spaces (the comment's lines each start with `` * ``)."""
    out = " ".join(str(text).splitlines())
    while "*/" in out or "/*" in out:  # "/*/" splits into "/ */", split again
        out = out.replace("*/", "* /").replace("/*", "/ *")
    return out


def _num(x: float) -> str:
    if np.isinf(x):
        return "HUGE_VAL"
    text = f"{float(x):.17g}"
    return text if any(ch in text for ch in ".en") else text + ".0"


def _header(spec: ControllerSpec) -> str:
    c = spec.constants
    defines = [("OBS_DIM", str(spec.obs_dim)), ("CONTROL_PERIOD_S", _num(c["dt"])), ("V_RANGE", _num(c["v_range"])),
               ("I_RANGE", _num(c["i_range"])), ("Z_MAX", _num(c["z_max"])), ("INTEGRAL_K", _num(c["integral_k"])),
               ("INTEGRAL_BAND", _num(c["integral_band"])), ("ERROR_K", _num(c["error_k"])),
               ("CURVE_C", _num(c["curve_c"])), ("CURVE_A", _num(c["curve_A"])), ("CURVE_Z0", _num(c["curve_z0"])),
               ("CURVE_S", _num(c["curve_s"])), ("PWM_LEVELS", _num(c["pwm_levels"])), ("W_MIN", _num(c["w_min"]))]
    lines = "\n".join(f"#define MAGLEV_{k} {v}" for k, v in defines)
    if spec.command_range is not None:  # a calibrated rig: the duty is not its driver's unit
        lo, hi = spec.command_range
        lines += ("\n\n/* the rig's drive (the preset file's drive.command_range, in the logged command's unit): a duty w\n"
                  " * is the command MAGLEV_COMMAND_LO + w (MAGLEV_COMMAND_HI - MAGLEV_COMMAND_LO) to its driver */\n"
                  f"#define MAGLEV_COMMAND_LO {_num(lo)}\n#define MAGLEV_COMMAND_HI {_num(hi)}")
    return f"""/* maglev_policy.h: {_comment(spec.name)} ({_comment(spec.source)}), generated by `python -m agents.export`.
 * The controller of a MagLev rig: call maglev_policy_step() once per control period
 * (MAGLEV_CONTROL_PERIOD_S) with the observation maglev_observation() builds from the readings.
 * Designed for the env {_comment(spec.env_kwargs or '(defaults)')}. */
#ifndef MAGLEV_POLICY_H
#define MAGLEV_POLICY_H

#include <math.h>

/* the env's observation constants (MagLevEnv.observation_constants(); SI units) */
{lines}

#ifdef __cplusplus
extern "C" {{
#endif

/* the next maglev_policy_step() starts an episode (a release of the ball) */
void maglev_policy_reset(void);
/* one control period: *duty in [MAGLEV_W_MIN, 1]; 0, or -1 for a non-finite observation or
 * command (an observation far outside the env's overflowing the controller): then *duty = 0
 * and the controller starts afresh at the next observation, as at a release */
int maglev_policy_step(const float obs[MAGLEV_OBS_DIM], float *duty);
/* the duty the drive applies for the command `duty`, as the env's drive does: clipped to
 * [MAGLEV_W_MIN, 1], rounded to the PWM's levels (MAGLEV_PWM_LEVELS; 0: continuous) */
double maglev_drive_duty(double duty);

/* the next maglev_observation() is an episode's first (its previous reading is this one) */
void maglev_observation_reset(void);
/* the env's observation from the readings: sensor voltage [V] (after the ADC), coil
 * current [A], reference gap [m] and the duty commanded last period, maglev_drive_duty()'s
 * (at the start: maglev_drive_duty() of the duty that holds the ball where it rests) */
void maglev_observation(double sensor_v, double current_a, double reference_m, double duty_prev,
                        float obs[MAGLEV_OBS_DIM]);

#ifdef __cplusplus
}}
#endif

#endif /* MAGLEV_POLICY_H */
"""


_OBSERVATION = """
/* ---- the env's observation (maglev_gym.envs.task: integrate, observe) ---- */
static int obs_first = 1;
static double obs_v_prev = 0.0, obs_integral = 0.0;

void maglev_observation_reset(void) { obs_first = 1; }

static double clip1(double x) { return x < -1.0 ? -1.0 : (x > 1.0 ? 1.0 : x); }

void maglev_observation(double sensor_v, double current_a, double reference_m, double duty_prev,
                        float obs[MAGLEV_OBS_DIM]) {
    double v_ref = MAGLEV_CURVE_C - MAGLEV_CURVE_A * tanh((reference_m - MAGLEV_CURVE_Z0) / MAGLEV_CURVE_S);
    double i_meas = current_a < -MAGLEV_I_RANGE ? -MAGLEV_I_RANGE : (current_a > MAGLEV_I_RANGE ? MAGLEV_I_RANGE : current_a);
    int j;
    if (!(isfinite(sensor_v) && isfinite(current_a) && isfinite(reference_m) && isfinite(duty_prev))) {
        /* a bad reading: an observation maglev_policy_step refuses, and nothing of it kept (the
           previous reading and the integral start afresh at the next good one) */
        for (j = 0; j < MAGLEV_OBS_DIM; ++j) obs[j] = (float)NAN;
        obs_first = 1;
        return;
    }
    /* the ADC's range, as maglev_gym.sensors.read_gap clips the reading */
    sensor_v = sensor_v < -MAGLEV_V_RANGE ? -MAGLEV_V_RANGE : (sensor_v > MAGLEV_V_RANGE ? MAGLEV_V_RANGE : sensor_v);
    if (obs_first) {
        obs_v_prev = sensor_v;
        obs_integral = 0.0;
        obs_first = 0;
    } else {
        double error = sensor_v - v_ref;
        if (fabs(error) >= MAGLEV_INTEGRAL_BAND) error = 0.0;
        obs_integral = clip1(obs_integral + MAGLEV_INTEGRAL_K * error);
    }
    obs[0] = (float)(sensor_v / MAGLEV_V_RANGE);
    obs[1] = (float)(obs_v_prev / MAGLEV_V_RANGE);
    obs[2] = (float)(i_meas / MAGLEV_I_RANGE);
    obs[3] = (float)(2.0 * reference_m / MAGLEV_Z_MAX - 1.0);
    obs[4] = (float)clip1(v_ref / MAGLEV_V_RANGE);  /* the curve can leave a narrow ADC range */
    obs[5] = (float)(MAGLEV_W_MIN == 0.0 ? 2.0 * duty_prev - 1.0 : duty_prev);  /* a bipolar duty is in [-1, 1] */
    obs[6] = (float)obs_integral;
    obs[7] = (float)clip1((v_ref - sensor_v) * MAGLEV_ERROR_K);
    obs_v_prev = sensor_v;
}

double maglev_drive_duty(double duty) {
    /* maglev_gym.drive.command: a bipolar drive rounds its H-bridge's PWM duty (w + 1) / 2 */
    double d = MAGLEV_W_MIN == 0.0 ? duty : 0.5 * (duty + 1.0);
    if (!isfinite(d)) d = MAGLEV_W_MIN == 0.0 ? 0.0 : 0.5;  /* no number: the coil off (a bipolar drive at 0 V) */
    d = d < 0.0 ? 0.0 : (d > 1.0 ? 1.0 : d);
    if (MAGLEV_PWM_LEVELS > 0.0) d = floor(d * MAGLEV_PWM_LEVELS + 0.5) / MAGLEV_PWM_LEVELS;
    return MAGLEV_W_MIN == 0.0 ? d : 2.0 * d - 1.0;
}
"""


def _lqr_code(spec: ControllerSpec) -> str:
    q = spec.lqr
    p, sn, w, c = q.plant, q.sensor, q.weights, spec.constants
    d, g = q.delay, len(q.grid)
    law = {
        0: "return 0.5 * (-(LQR_L0 * exp(-z / LQR_A)) / LQR_A);",
        1: "double s = 1.0 / (LQR_A + z);\n    return 0.5 * (-(LQR_L0 * LQR_A * s) * s);",
        2: "double s = 1.0 / (LQR_A + z);\n    return 0.5 * (-(LQR_L0 * s) * s);",
        3: "return -LQR_KT / (z > LQR_MIN_GAP ? z : LQR_MIN_GAP);",
    }[p["law"]]
    arrays = ((_array("LQR_GRID", q.grid) if q.scheduled else "") + _array("LQR_K", q.K) + _array("LQR_AO", q.Ao) + _array("LQR_BO", q.Bo)
              + _array("LQR_M", q.M) + _array("LQR_REST_BIAS", q.rest_bias) + _array("LQR_REST_DUTY", q.rest_duty))
    if q.prefilter is not None:
        arrays += _array("LQR_AF", q.prefilter[0]) + _array("LQR_BF", q.prefilter[1])
    prefilter = """
    if (lqr_fresh) { lqr_rf[0] = z_meas; lqr_rf[1] = 0.0; }
    {
        double f0 = LQR_AF[0][0] * lqr_rf[0] + LQR_AF[0][1] * lqr_rf[1] + r * LQR_BF[0];
        double f1 = LQR_AF[1][0] * lqr_rf[0] + LQR_AF[1][1] * lqr_rf[1] + r * LQR_BF[1];
        lqr_rf[0] = f0; lqr_rf[1] = f1;
    }
    rf = lqr_rf[0]; rdf = lqr_rf[1];""" if q.prefilter is not None else "\n    rf = r; rdf = 0.0;"
    schedule = f"""
    for (j = 1; j < {g}; ++j) if (fabs(LQR_GRID[j] - rc) < fabs(LQR_GRID[k] - rc)) k = j;""" if q.scheduled else ""
    delay_fresh = f"\n        for (j = 0; j < {d}; ++j) lqr_queue[j] = w_eq + dw;" if d else ""
    queue_rest = "".join(f" + LQR_K[k][{4 + j}] * dw" for j in range(d))
    queue_terms = "".join(f" + LQR_K[k][{4 + j}] * (lqr_queue[{j}] - w_eq)" for j in range(d))
    if d:
        shift = "".join(f"\n    lqr_queue[{j}] = lqr_queue[{j + 1}];" for j in range(d - 1))
        applied = f"lqr_u_prev = lqr_queue[0];{shift}\n    lqr_queue[{d - 1}] = u;"
    else:
        applied = "lqr_u_prev = u;"
    set_applied = "" if spec.mapping != "residual" else f"""
/* the duty applied, when a residual agent changed the command (LQRController.set_applied) */
static void lqr_set_applied(double duty) {{
    {"lqr_queue[LQR_DELAY - 1] = duty;" if d else "lqr_u_prev = duty;"}
}}
"""
    return f"""
/* ---- the LQR step (agents.lqr.LQRController, float64): design for the gaps LQR_GRID ---- */
#define LQR_DELAY {d}
#define LQR_GRID_SIZE {g}
#define LQR_DT {_num(q.dt)}
#define LQR_CLIP_LOW {_num(q.clip_low)}
#define LQR_CLIP_HIGH {_num(q.clip_high)}
#define LQR_W_MIN {_num(q.w_min)}
#define LQR_REST_BAND {_num(q.rest_band)}
#define LQR_M_KG {_num(p['m'])}
#define LQR_G {_num(p['g'])}
#define LQR_R {_num(p['R'])}
#define LQR_E {_num(p['E'])}
#define LQR_U_OFFSET {_num(p['u_offset'])}
#define LQR_U_KNEE {_num(p['u_knee'])}
#define LQR_Z_MAX {_num(p['z_max'])}
#define LQR_L0 {_num(p['L0'])}
#define LQR_A {_num(p['a'])}
#define LQR_KT {_num(p['K'])}
#define LQR_MIN_GAP {_num(p['min_gap'])}
#define SENSOR_C {_num(sn['c'])}
#define SENSOR_A {_num(sn['A'])}
#define SENSOR_Z0 {_num(sn['z0'])}
#define SENSOR_S {_num(sn['s'])}
#define SENSOR_X_LO {_num(sn['x_lo'])}
#define SENSOR_X_HI {_num(sn['x_hi'])}
{arrays}
static int lqr_fresh = 1;
static double lqr_xhat[4], lqr_xi, lqr_u_prev, lqr_rf[2];
{"static double lqr_queue[LQR_DELAY];" if d else ""}
static double lqr_features[8];

/* the nominal law's force at 1 A [N] */
static double force_per_ampere2(double z) {{
    {law}
}}

static double clip(double x, double lo, double hi) {{ return x < lo ? lo : (x > hi ? hi : x); }}

/* one step of the controller: its duty command, and lqr_features */
static double lqr_step(const float obs[MAGLEV_OBS_DIM]) {{
    double r = ((double)obs[3] + 1.0) * 0.5 * {_num(c['z_max'])};
    double cur = (double)obs[2] * {_num(c['i_range'])};
    double v = (double)obs[0] * {_num(c['v_range'])};
    double x = clip((SENSOR_C - v) / SENSOR_A, SENSOR_X_LO, SENSOR_X_HI);
    double z_meas = SENSOR_Z0 + SENSOR_S * (0.5 * (log1p(x) - log1p(-x)));
    double rf, rdf, rc, i_eq, w_eq, x_eq[3], dx[3], u_unc, u, e, du_int;
    int j, k = 0;
    {prefilter}
    rc = clip(rf, LQR_CLIP_LOW, LQR_CLIP_HIGH);  /* the gaps whose equilibrium the drive reaches */
    i_eq = sqrt(-LQR_M_KG * LQR_G / force_per_ampere2(rc));
    w_eq = LQR_R * i_eq;
    if (LQR_U_KNEE > 0.0) w_eq += LQR_U_KNEE * log(-expm1(-w_eq / LQR_U_KNEE));  /* the drive's knee */
    w_eq = (w_eq - LQR_U_OFFSET) / LQR_E;
    x_eq[0] = rc; x_eq[1] = rdf; x_eq[2] = i_eq;{schedule}
    if (lqr_fresh) {{
        /* at rest, holding its own current: the excess over i_eq is the plant's (agents.lqr,
           start at rest): the bias that explains it, the duty that holds it in flight, the
           integrator whose command is that duty */
        double di = clip(cur - x_eq[2], -LQR_REST_BAND * x_eq[2], LQR_REST_BAND * x_eq[2]), dw = LQR_REST_DUTY[k] * di;
        lqr_xhat[0] = z_meas; lqr_xhat[1] = 0.0; lqr_xhat[2] = cur; lqr_xhat[3] = LQR_REST_BIAS[k] * di;
        lqr_xi = -(LQR_K[k][2] * di{queue_rest} + dw) / LQR_K[k][3];{delay_fresh}
        lqr_fresh = 0;
    }} else {{
        /* observer: predict with the duty applied, correct with the gap and the current */
        double xe[4], pred[4], innov[2];
        int a, b;
        xe[0] = x_eq[0]; xe[1] = 0.0; xe[2] = x_eq[2]; xe[3] = 0.0;  /* the equilibrium, at rest */
        for (a = 0; a < 4; ++a) {{
            double acc = 0.0;
            for (b = 0; b < 4; ++b) acc += LQR_AO[k][a][b] * (lqr_xhat[b] - xe[b]);
            pred[a] = xe[a] + acc + LQR_BO[k][a] * (lqr_u_prev - w_eq);
        }}
        innov[0] = z_meas - pred[0];
        innov[1] = cur - pred[2];
        for (a = 0; a < 4; ++a) lqr_xhat[a] = pred[a] + (LQR_M[k][a][0] * innov[0] + LQR_M[k][a][1] * innov[1]);
    }}
    for (j = 0; j < 3; ++j) dx[j] = lqr_xhat[j] - x_eq[j];
    u_unc = w_eq - (LQR_K[k][0] * dx[0] + LQR_K[k][1] * dx[1] + LQR_K[k][2] * dx[2] + LQR_K[k][3] * lqr_xi{queue_terms});
    u = clip(u_unc, LQR_W_MIN, 1.0);
    lqr_features[0] = clip(dx[0] / {_num(w['gap'])}, -10.0, 10.0);
    lqr_features[1] = clip(dx[1] / {_num(w['velocity'])}, -10.0, 10.0);
    lqr_features[2] = clip(dx[2] / ({_num(w['current_fraction'])} * fabs(x_eq[2]) + 1e-9), -10.0, 10.0);
    lqr_features[3] = clip(lqr_xhat[3] / 1.0, -10.0, 10.0);
    lqr_features[4] = clip(lqr_xi / {_num(w['integral'])}, -10.0, 10.0);
    lqr_features[5] = clip((u - w_eq) / {_num(w['duty'])}, -10.0, 10.0);
    lqr_features[6] = clip((rf - r) / {_num(w['gap'])}, -10.0, 10.0);
    lqr_features[7] = clip(2.0 * r / LQR_Z_MAX - 1.0, -10.0, 10.0);
    /* conditional integration: frozen while integrating would push the command further into its limit */
    e = lqr_xhat[0] - rf;
    du_int = -LQR_K[k][3] * LQR_DT * e;
    if (!((u_unc > 1.0 && du_int > 0) || (u_unc < LQR_W_MIN && du_int < 0))) lqr_xi = lqr_xi + LQR_DT * e;
    {applied}
    return u;
}}

{set_applied}"""


def _activation(layer) -> str:
    """The C expression of an activation layer in ``v`` (float). Only the layer's own kind is
    built: the parameters differ in number (ELU's alpha, LeakyReLU's slope, Hardtanh's two)."""
    kind, param = layer.kind, layer.param
    if kind == "elu":
        return f"(v > 0.0f ? v : {_f32(param[0] if param else 1.0)} * expm1f(v))"
    if kind == "leaky_relu":
        return f"(v > 0.0f ? v : {_f32(param[0] if param else 0.01)} * v)"
    if kind == "hardtanh":
        lo, hi = (_f32(param[0]), _f32(param[1])) if param else ("-1.0f", "1.0f")
        return f"(v < {lo} ? {lo} : (v > {hi} ? {hi} : v))"
    return {"tanh": "tanhf(v)", "relu": "(v > 0.0f ? v : 0.0f)", "sigmoid": "1.0f / (1.0f + expf(-v))",
            "silu": "v / (1.0f + expf(-v))", "identity": "v"}[kind]


def _activation_loop(layer, size: int) -> str:
    return f"    for (j = 0; j < {size}; ++j) {{ float v = x[j]; x[j] = {_activation(layer)}; }}  /* {layer.kind} */"


def _network_code(spec: ControllerSpec) -> str:
    arrays, steps = [], []
    width = spec.agent_obs_dim * max(spec.frame_stack, 1)
    widest = width
    size = width
    for k, layer in enumerate(spec.layers):
        if layer.kind == "linear":
            out, inp = layer.weight.shape
            arrays.append(_array(f"NET_W{k}", layer.weight, double=False) + _array(f"NET_B{k}", layer.bias, double=False))
            steps.append(f"    linear(&NET_W{k}[0][0], NET_B{k}, {out}, {inp}, x, y); swap(&x, &y);")
            size = out
            widest = max(widest, out)
        else:
            steps.append(_activation_loop(layer, size))
    return f"""
/* ---- the actor (float32, SB3's layers in order) ---- */
#ifndef MAGLEV_ACCUMULATE
#define MAGLEV_ACCUMULATE double
#endif
#define NET_WIDEST {widest}
{''.join(arrays)}
static void linear(const float *W, const float *b, int n_out, int n_in, const float *x, float *y) {{
    int o, i;
    for (o = 0; o < n_out; ++o) {{
        MAGLEV_ACCUMULATE acc = 0;
        const float *row = W + (long)o * n_in;
        for (i = 0; i < n_in; ++i) acc += (MAGLEV_ACCUMULATE)row[i] * (MAGLEV_ACCUMULATE)x[i];
        y[o] = (float)(acc + (MAGLEV_ACCUMULATE)b[o]);
    }}
}}

static void swap(float **a, float **b) {{ float *t = *a; *a = *b; *b = t; }}

static float net_a[NET_WIDEST], net_b[NET_WIDEST];

/* the network's output for the input `in` (NET_IN values) */
static float network(const float *in) {{
    float *x = net_a, *y = net_b;
    int j;
    for (j = 0; j < {width}; ++j) x[j] = in[j];
{chr(10).join(steps)}
    return x[0];
}}
"""


#: the step's last check: finite observations far outside the env's (a reference or a duty no
#: rig gives) can overflow a layer or the observer to inf - inf; the coil gets 0, never a NaN
_NO_NUMBER = ["    if (!isfinite(*duty)) { *duty = 0.0f; maglev_policy_reset(); return -1; }"]


def _step_code(spec: ControllerSpec) -> str:
    head = ["int maglev_policy_step(const float obs[MAGLEV_OBS_DIM], float *duty) {",
            "    int j;",
            "    for (j = 0; j < MAGLEV_OBS_DIM; ++j)",
            "        if (!isfinite(obs[j])) { *duty = 0.0f; maglev_policy_reset(); return -1; }"]
    if spec.lqr is not None and not spec.layers:
        return "\n".join(head + ["    *duty = (float)lqr_step(obs);"] + _NO_NUMBER + ["    first = 0;", "    return 0;", "}"]) + "\n"
    dim = spec.agent_obs_dim
    body = []
    if spec.lqr is not None:
        body.append("    base = (float)lqr_step(obs);  /* the residual's base command */")
        at = 0
        if spec.observe is not False and spec.observe is not True:
            pass
        else:
            body.append("    for (j = 0; j < MAGLEV_OBS_DIM; ++j) x[j] = obs[j];")
            at = spec.obs_dim
        if spec.observe is not False:
            for n, col in enumerate(spec.feature_columns):
                body.append(f"    x[{at + n}] = (float)lqr_features[{col}];")
    else:
        body.append("    for (j = 0; j < MAGLEV_OBS_DIM; ++j) x[j] = obs[j];")
    current, width = "x", dim
    for link in spec.links:
        if link == "normalize" and spec.normalization is not None:
            body.append(f"    for (j = 0; j < {width}; ++j) nx[j] = (float)clip(((double){current}[j] - NORM_MEAN[j]) "
                        f"/ NORM_STD[j], -NORM_CLIP, NORM_CLIP);  /* VecNormalize */")
            current = "nx"
        elif link == "frame_stack" and spec.frame_stack > 1:
            k = spec.frame_stack
            fill = f"{current}[j % {width}]" if spec.padding == "reset" else "0.0f"
            body += [f"    /* frame stack: {k} frames of {width}, newest last; {spec.padding} padding at an episode's start */",
                     "    if (first) {",
                     f"        for (j = 0; j < {(k - 1) * width}; ++j) stack[j] = {fill};",
                     "    } else {",
                     f"        for (j = 0; j < {(k - 1) * width}; ++j) stack[j] = stack[j + {width}];",
                     "    }",
                     f"    for (j = 0; j < {width}; ++j) stack[{(k - 1) * width} + j] = {current}[j];"]
            current, width = "stack", k * width
    body.append(f"    a = network({current});")
    lo, hi = f"{_f32(spec.action_low)}", f"{_f32(spec.action_high)}"
    if spec.squash:
        body.append(f"    a = {lo} + (0.5f * (a + 1.0f) * ({hi} - {lo}));  /* SB3's unscale_action */")
    else:
        body.append(f"    a = a < {lo} ? {lo} : (a > {hi} ? {hi} : a);  /* SB3 predict's clip to the action space */")
    if spec.mapping == "normalize_actions":
        lo_d, hi_d = _num(spec.duty_low), _num(spec.duty_high)
        body.append(f"    *duty = (float)({lo_d} + (clip((double)a, -1.0, 1.0) + 1.0) * 0.5 * ({hi_d} - {lo_d}));"
                    f"  /* [-1, 1] -> [{lo_d}, {hi_d}] */")
    elif spec.mapping == "residual":
        body.append(f"    *duty = (float)clip((double)base + {_num(spec.residual_scale)} * clip((double)a, -1.0, 1.0), "
                    f"{_num(spec.lqr.w_min)}, 1.0);")
        body.append("    lqr_set_applied((double)*duty);  /* the observer predicts with the duty applied */")
    else:
        body.append("    *duty = a;")
    widest = max(dim * max(spec.frame_stack, 1), 1)
    uses_nx = any("nx[" in line for line in body)
    decls = [f"    float x[{max(dim, 1)}]" + (f", nx[{widest}]" if uses_nx else "") + ", a;"]
    if spec.lqr is not None:
        decls.append("    float base;")
    return "\n".join(head[:2] + decls + head[2:] + body + _NO_NUMBER + ["    first = 0;", "    return 0;", "}"]) + "\n"


def c_sources(spec: ControllerSpec) -> dict[str, str]:
    """``{"maglev_policy.h": ..., "maglev_policy.c": ...}`` for ``spec``."""
    parts = [f"""/* maglev_policy.c: {_comment(spec.name)} ({_comment(spec.source)}), generated by `python -m agents.export`.
 * C99, no allocation, <math.h> only. Weights and gains are static const; the state is static. */
#include "maglev_policy.h"

/* -ffast-math (-Ofast, -ffinite-math-only) lets the compiler assume no NaN or inf: it drops the
   isfinite() checks, and a broken reading would reach the coil as a duty instead of -1 and 0 */
#if defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__
#error "maglev_policy.c relies on isfinite(): compile it without -ffast-math / -ffinite-math-only"
#endif

static int first = 1;
""", _OBSERVATION]
    step = _step_code(spec)
    if spec.lqr is not None:
        parts.append(_lqr_code(spec))
    elif "clip(" in step:  # the normalisation or the action mapping uses it (-Werror: no unused function)
        parts.append("\nstatic double clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }\n")
    if spec.normalization is not None:
        n = spec.normalization
        parts.append("\n/* ---- VecNormalize's saved statistics: (x - mean) / sqrt(var + eps), clipped ---- */\n"
                     + _array("NORM_MEAN", n.mean) + _array("NORM_STD", np.sqrt(n.var + n.epsilon))
                     + f"#define NORM_CLIP {_num(n.clip)}\n")
    if spec.stack_size:
        parts.append(f"\nstatic float stack[{spec.stack_size}];\n")
    if spec.layers:
        parts.append(_network_code(spec))
    reset = "void maglev_policy_reset(void) { first = 1;" + (" lqr_fresh = 1;" if spec.lqr is not None else "") + " }\n"
    parts.append("\n/* ---- the step ---- */\n" + reset + "\n" + step)
    return {"maglev_policy.h": _header(spec), "maglev_policy.c": "".join(parts)}


def write_c(spec: ControllerSpec, folder: str | Path) -> list[Path]:
    """Write :func:`c_sources` into ``folder`` (made if needed); the two paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, text in c_sources(spec).items():
        path = folder / name
        write_text(path, text)
        out.append(path)
    return out

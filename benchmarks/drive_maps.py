"""Which drive map explains the UAQ rig's command-to-current behaviour: leave one recording out.

    python benchmarks/drive_maps.py                 # every candidate map
    python benchmarks/drive_maps.py affine knee     # some of them

Each candidate is a static map from the logged command ``c`` to coil volts with a few
parameters. For each fold (fit on two recordings, predict the third) the force law comes
from the calibration's own force stage on the two (``calibration.calibrate`` with ``m`` 18 g,
``L1`` 0.0704 H and ``a`` 5.2 mm fixed: the affine map cannot identify ``L1``, so every map is
compared at the published value); then ``R`` and the
map's parameters are fitted by the calibration's simulation-error loop
(``calibration.simulate.current_response``, the unipolar clamp on, no delay) with its
weighting and soft-L1 loss, and the recording left out is predicted by a free run. The
table gives the held-out current NRMSE and the simulated held current on the quasi-steady
samples (``i_sim / i - 1``: median of its magnitude / median), per fold; the force law's
held current does not depend on the map (it is the force stage's).

The map is evaluated in Python and handed to the compiled loop as volts (a plant record with
``E = 1``, ``u_offset = 0``: the loop's ``coil_voltage`` is then the identity), so any static
map can be tried without touching the model. ``knee`` is the one the package implements
(``physics.params.drive_voltage``).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from maglev_gym.calibration import FitOptions, calibrate, read_log  # noqa: E402
from maglev_gym.calibration.fit import ROBUST_SCALE  # noqa: E402
from maglev_gym.calibration.simulate import current_response, current_substeps  # noqa: E402
from maglev_gym.physics.params import drive_voltage  # noqa: E402

COLUMNS = {"t": "t", "gap": "y", "current": "i", "command": "u", "reference": "yd"}
OPTIONS = FitOptions(law="hyperbolic", mass=0.018, fixed={"L1": 0.0704, "a": 0.0052}, profile=False,
                     require_identifiable=False, drive="affine")
KNOTS = np.array([0.0, 2.5, 5.0, 7.5, 9.86])  #: the lookup map's commands (the logged range, evenly)


def _pwl(c: np.ndarray, th: np.ndarray) -> np.ndarray:
    """Monotone piecewise-linear lookup: volts at the first knot, then non-negative increments."""
    return np.interp(c, KNOTS, np.concatenate([[th[0]], th[0] + np.cumsum(th[1:])]))


def _quadratic_knee(x: np.ndarray, k: float) -> np.ndarray:
    """0 below ``-k``, the line above ``k``, the parabola that joins them with its slope (C1)."""
    return np.where(x <= -k, 0.0, np.where(x >= k, x, (x + k) ** 2 / (4 * k)))


#: name: (volts(c, theta), start(affine gain, offset), lower, upper, description)
MAPS = {
    "affine": (lambda c, th: th[0] * c + th[1], lambda g, o: [g, o], [1e-3, -10], [5, 10],
               "gain c + offset (today's)"),
    "knee": (lambda c, th: drive_voltage(th[0], th[1], th[2], c), lambda g, o: [g, o, 0.3], [1e-3, -10, 1e-3], [5, 10, 5],
             "softplus of the affine map, knee width [V]"),
    "quadratic-knee": (lambda c, th: _quadratic_knee(th[0] * c + th[1], th[2]), lambda g, o: [g, o, 0.5],
                       [1e-3, -10, 1e-3], [5, 10, 10], "the affine map with a parabolic knee (C1) of half-width [V]"),
    "lookup-5": (_pwl, lambda g, o: [0.0] + list(np.diff(np.maximum(g * KNOTS + o, 0.0)) + 0.1),
                 [-3, 0, 0, 0, 0], [3, 10, 10, 10, 10], "monotone piecewise-linear, 5 knots over the command range"),
    "knee+top": (lambda c, th: drive_voltage(th[0], th[1], th[2], c) + th[3] * np.maximum(c - th[4], 0.0) ** 2,
                 lambda g, o: [g, o, 0.3, 0.1, 8.0], [1e-3, -10, 1e-3, 0, 5], [5, 10, 5, 10, 9.8],
                 "knee, plus a quadratic rise above a fitted command"),
}


def _record(L0: float, R: float, z_max: float) -> np.ndarray:
    from maglev_gym.physics import HyperbolicInductance, PlantParams

    p = PlantParams(name="probe", m=0.018, R=R, E=1.0, magnetics=HyperbolicInductance(L1=0.0704, L0=L0, a=0.0052),
                    z_max=z_max, z_nominal=0.005)
    return p.records()


def _simulate(lf, rec: np.ndarray, volts: np.ndarray, n_sub: int) -> np.ndarray:
    out = np.empty_like(lf.log.t)
    current_response(rec[0], lf.log.t, lf.gap, lf.velocity, np.ascontiguousarray(volts, dtype=float), 0,
                     float(lf.log.current[0]), n_sub, True, out)
    return out


def fit_map(name: str, train: list, L0: float, start_affine: tuple[float, float, float], z_max: float) -> tuple[np.ndarray, int]:
    """``(R, theta...)`` of map ``name`` fitted to the logs ``train`` (module docstring)."""
    volts, start, lo, hi, _ = MAPS[name]
    R0, g0, o0 = start_affine
    x0 = np.array([R0] + list(start(g0, o0)), dtype=float)
    v_max = max(float(np.max(np.abs(lf.velocity))) for lf in train)
    n_sub = 2 * current_substeps(_record(L0, R0, z_max)[0], z_max, v_max, 0.01)
    weights = [1.0 / (np.std(lf.log.current) * math.sqrt(lf.log.samples * len(train))) for lf in train]

    def residual(x: np.ndarray) -> np.ndarray:
        rec = _record(L0, x[0], z_max)
        return np.concatenate([w * (_simulate(lf, rec, volts(lf.log.command, x[1:]), n_sub) - lf.log.current)
                               for lf, w in zip(train, weights, strict=True)])

    mean_n = float(np.mean([lf.log.samples for lf in train]))
    sol = least_squares(residual, x0, bounds=([1e-2] + lo, [50.0] + hi), loss="soft_l1",
                        f_scale=ROBUST_SCALE / math.sqrt(mean_n * len(train)), x_scale=np.maximum(np.abs(x0), 0.1),
                        diff_step=1e-6)
    return sol.x, n_sub


def scores(name: str, x: np.ndarray, lf, L0: float, z_max: float, n_sub: int) -> tuple[float, float, float]:
    """Free-run NRMSE and the simulated held current's median error and bias on ``lf``."""
    sim = _simulate(lf, _record(L0, x[0], z_max), MAPS[name][0](lf.log.command, x[1:]), n_sub)
    i, q = lf.log.current, lf.quasi
    e = sim[q] / i[q] - 1.0
    return float(np.sqrt(np.mean((sim - i) ** 2)) / np.std(i)), float(np.median(np.abs(e))), float(np.median(e))


def main(names: list[str]) -> None:
    unknown = sorted(set(names) - set(MAPS))
    if unknown:
        raise SystemExit(f"unknown map(s) {unknown}; valid: {list(MAPS)}")
    t0 = time.perf_counter()
    logs = [read_log(p, COLUMNS, encoding="latin-1") for p in sorted((ROOT / "data" / "uaq-levitador").glob("*.txt.gz"))]
    full = calibrate(logs, OPTIONS)
    rng, z_max = full.drive.command_range, float(full.params.z_max)
    folds = []
    for k in range(len(logs)):
        res = calibrate([lg for j, lg in enumerate(logs) if j != k], OPTIONS, command_range=rng, travel=z_max)
        folds.append((res.estimates["L0"].value, (float(res.params.R), res.drive.gain, res.drive.offset)))
    print(f"force law and affine starts per fold in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    short = [lf.log.name.split("_")[1] for lf in full.logs]
    print("| map | parameters (with R) | " + " | ".join(f"{s}: NRMSE, simulated held" for s in short) + " | fit on all: NRMSE |")
    print("|---|---|" + "---|" * (len(short) + 1))
    for name in names or list(MAPS):
        cells = []
        for k, (L0, start) in enumerate(folds):
            train = [lf for j, lf in enumerate(full.logs) if j != k]
            x, n_sub = fit_map(name, train, L0, start, z_max)
            nrmse, med, bias = scores(name, x, full.logs[k], L0, z_max, n_sub)
            cells.append(f"{nrmse:.3f}, {100 * med:.1f} % / {100 * bias:+.1f} %")
        L0 = full.estimates["L0"].value
        x, n_sub = fit_map(name, full.logs, L0, (float(full.params.R), full.drive.gain, full.drive.offset), z_max)
        in_sample = ", ".join(f"{scores(name, x, lf, L0, z_max, n_sub)[0]:.3f}" for lf in full.logs)
        print(f"| {name} ({MAPS[name][4]}) | {len(x)} | " + " | ".join(cells) + f" | {in_sample} |", flush=True)
        print(f"  {name}: fit on all R, theta = {np.array2string(x, precision=4)}", file=sys.stderr)
    print(f"{time.perf_counter() - t0:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    from agents.cli import ArgumentParser

    ap = ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("maps", nargs="*", help=f"maps to compare (default: all of {', '.join(MAPS)})")
    maps = ap.parse_args().maps
    if sorted(set(maps) - set(MAPS)):
        ap.error(f"unknown map(s) {sorted(set(maps) - set(MAPS))}; valid: {list(MAPS)}")
    main(maps)

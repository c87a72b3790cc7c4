"""Calibration from rig logs: a synthetic log fitted back, bad logs, preset files, the env and
the LQR baseline on the calibrated UAQ plant."""

from __future__ import annotations

import dataclasses
import gzip
import math
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import maglev_gym  # noqa: F401 - registers MagLev-v0
from agents.evaluation import Scenario, default_suite, run_scenario, select
from agents.lqr import make_lqr
from maglev_gym import calibrate as cli
from maglev_gym import calibration, physics
from maglev_gym.calibration import FitOptions, LogError, NotIdentifiable, RigLog, read_log
from maglev_gym.calibration.simulate import simulate_current
from maglev_gym.physics.preset_file import read_preset_file, write_preset_file
from maglev_gym.sensors import OpticalSensor

ROOT = Path(__file__).resolve().parents[1]
UAQ = sorted((ROOT / "data" / "uaq-levitador").glob("*.txt.gz"))
UAQ_COLUMNS = {"t": "t", "gap": "y", "current": "i", "command": "u", "reference": "yd"}
RIG = ROOT / "data" / "uaq-levitador" / "rig.yaml"

#: the synthetic rig: a UAQ-like plant with a knee drive (0-10 command units) and a diode
TRUE = {"L1": 0.07, "L0": 0.035, "a": 0.005, "R": 5.0, "gain": 0.55, "offset": -1.5, "knee": 1.0}
COMMAND_RANGE = (0.0, 10.0)


def synthetic_params() -> physics.PlantParams:
    span = COMMAND_RANGE[1] - COMMAND_RANGE[0]
    return physics.PlantParams(
        name="synthetic", m=0.018, R=TRUE["R"], E=TRUE["gain"] * span, u_offset=TRUE["offset"], u_knee=TRUE["knee"], unipolar=True,
        magnetics=physics.HyperbolicInductance(L1=TRUE["L1"], L0=TRUE["L0"], a=TRUE["a"]), z_max=0.02, z_nominal=0.005,
    )


def synthetic_log(path: Path, preset: Path, seed: int, seconds: float = 5.0) -> Path:
    """The env under LQR (ideal sensors), the reference stepping over 3-8 mm every second,
    logged as a rig would: the applied duty as a 0-10 command, gap [mm] and current with
    noise, time in ms."""
    env = gym.make("MagLev-v0", preset=str(preset), randomize=False, control_period=0.005, episode_seconds=seconds,
                   reference={"profile": "steps", "range": (0.003, 0.008), "step_seconds": 1.0}, drive={"pwm_bits": None},
                   sensor={"ideal": True})
    policy = make_lqr(env.unwrapped)
    obs, info = env.reset(seed=seed)
    z, i, w = [info["state"][0]], [info["state"][2]], []
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(policy(obs))
        z.append(info["gap"])
        i.append(info["current"])
        w.append(info["duty"])
        done = term or trunc
    assert not term, "the LQR dropped the synthetic ball"
    rng = np.random.default_rng(seed)
    n = len(w)
    t = np.arange(n) * 0.005
    gap = np.asarray(z[:n]) + rng.normal(0, 10e-6, n)
    cur = np.asarray(i[:n]) + rng.normal(0, 2e-3, n)
    cmd = COMMAND_RANGE[0] + np.asarray(w) * (COMMAND_RANGE[1] - COMMAND_RANGE[0])
    rows = "\n".join(f"{1e3 * a:.3f},{1e3 * b:.5f},{c:.5f},{d:.5f}" for a, b, c, d in zip(t, gap, cur, cmd, strict=True))
    path.write_text("# synthetic rig log made by the env\ntime_ms,gap_mm,current_A,command_V\n" + rows + "\n")
    return path


SYN_COLUMNS = {"t": "time_ms", "gap": "gap_mm", "current": "current_A", "command": "command_V"}
SYN_UNITS = {"t": "ms", "gap": "mm"}


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory: pytest.TempPathFactory) -> dict:
    folder = tmp_path_factory.mktemp("synthetic")
    preset = write_preset_file(folder / "synthetic.yaml", synthetic_params())
    paths = [synthetic_log(folder / f"log{k}.csv", preset, seed=k) for k in (1, 2)]
    logs = [read_log(p, SYN_COLUMNS, units=SYN_UNITS) for p in paths]
    options = FitOptions(law="hyperbolic", mass=0.018, fixed={"L1": TRUE["L1"]}, delay=0, unipolar=True,
                         command_range=COMMAND_RANGE, travel=0.02)
    return {"folder": folder, "paths": paths, "logs": logs, "options": options,
            "result": calibration.calibrate(logs, options)}


# ----------------------------------------------------------------------------- the fit
def test_synthetic_log_is_fitted_back_within_its_intervals(synthetic: dict) -> None:
    """Within 3.6 standard errors in this draw: the 95 % intervals cover the truth in about
    98 % of parameter draws over seeds (47 of 48, docs/calibration.md), with heavier tails than
    a normal's: this draw's `a` lies 3.5 standard errors off, the one miss, the other seven
    draws' within 1.8."""
    est = synthetic["result"].estimates
    for name in ("L0", "a", "R", "gain", "offset", "knee"):
        e = est[name]
        assert e.status == "fitted", (name, e)
        assert abs(e.value - TRUE[name]) <= 3.6 * e.std, (name, e, TRUE[name])
        # and the interval says something: within 10 % of the value
        assert e.high - e.low < 0.2 * abs(TRUE[name]), (name, e)
    assert est["L1"].status == "fixed" and est["m"].status == "fixed"
    for lf in synthetic["result"].logs:
        assert lf.metrics["nrmse"] < 0.08  # the model class holds the truth: noise only
        assert abs(lf.metrics["held_bias"]) < 0.01


def test_calibrated_drive_map_is_the_env_drive(synthetic: dict) -> None:
    r = synthetic["result"]
    d = r.drive
    assert d.command_range == COMMAND_RANGE
    np.testing.assert_allclose(float(r.params.E), d.gain * 10.0)
    np.testing.assert_allclose(float(r.params.u_offset), d.offset)
    assert float(r.params.u_knee) == d.knee > 0
    c = np.array([0.0, 2.5, 10.0])
    np.testing.assert_allclose(d(c), r.params.coil_voltage(d.duty(c)))


def test_cross_validation_predicts_the_left_out_log(synthetic: dict) -> None:
    cv = calibration.cross_validate(synthetic["logs"], synthetic["options"])
    assert [f["log"] for f in cv] == ["log1", "log2"]
    for fold in cv:
        m = fold["metrics"]
        assert m["nrmse"] < 0.08 and m["held_median_error"] < 0.02
        assert m["persistence_nrmse"] > m["nrmse"]  # the free run beats "no change" on held-out data
    # the report's fitted values give each one's range over the folds (how far the logs agree)
    text = calibration.report.report_markdown(synthetic["result"], cv)
    row = next(line for line in text.splitlines() if line.startswith("| R | "))
    lo, hi = sorted(f["values"]["R"] for f in cv)
    assert row.endswith(f" {lo:.4g} to {hi:.4g} |"), row
    assert next(line for line in text.splitlines() if line.startswith("| L1 | ")).endswith(" - |")  # fixed


def test_electrical_scale_without_a_fixed_value_is_refused() -> None:
    """Seed 001's textbook law (constant L, no motional EMF): scaling L, R and the drive's
    volts together leaves the current exactly unchanged, so the fit must refuse to pick one
    point of that valley, and accept once L is fixed."""
    p = physics.preset("textbook").replace(u_offset=-0.5)
    rng = np.random.default_rng(3)
    t = np.arange(600) * 0.002
    command = np.repeat(rng.uniform(2.0, 9.0, 60), 10)
    duty = (command - 0.0) / 10.0
    gap = np.full(t.size, 0.01)
    i0 = 1.0
    current = simulate_current(p.replace(E=12.0), t, gap, np.zeros_like(t), duty, i0=i0)
    log = RigLog("step-commands", t, gap, current + rng.normal(0, 1e-3, t.size), command)
    opts = FitOptions(law="textbook", mass=float(p.m), fixed={"K": float(p.magnetics.K)}, delay=0, unipolar=False,
                      command_range=(0.0, 10.0), travel=0.03, drive="affine")
    with pytest.raises(NotIdentifiable, match=r"(?s)L = .*R = .*gain = .*trade off"):
        calibration.calibrate([log], opts)
    fitted = calibration.calibrate([log], dataclasses.replace(opts, fixed={"K": float(p.magnetics.K), "L": 0.01}))
    for name, true in (("R", 1.0), ("gain", 1.2), ("offset", -0.5)):
        e = fitted.estimates[name]
        assert e.status == "fitted" and e.low <= true <= e.high, (name, e)
    # the same affine drive fitted with a knee: the knee is what the logs do not show, and the
    # advice is the affine map, not a constant to fix (that advice named L and R before)
    with pytest.raises(NotIdentifiable) as refused:
        calibration.calibrate([log], dataclasses.replace(opts, fixed={"K": float(p.magnetics.K), "L": 0.01}, drive="knee"))
    text = str(refused.value)
    assert "knee = " in text and "--drive affine" in text and "--fix NAME=VALUE" not in text


def test_simulation_is_the_model_current() -> None:
    """The calibration's compiled loop is the model's current ODE: with the ball resting on
    its holder (no motion), it matches physics.rk4_step step by step; and the unipolar
    drive's current never goes below zero."""
    p = synthetic_params().replace(unipolar=False)  # with its knee drive
    t = np.arange(50) * 0.01
    duty = np.where(np.arange(50) < 25, 0.9, 0.5)
    sim = simulate_current(p, t, np.full(50, 0.02), np.zeros(50), duty, i0=0.1, substeps=8)
    x = np.array([0.02, 0.0, 0.1])
    for k in range(49):
        x = physics.rk4_step(p, x, p.coil_voltage(duty[k]), 0.01, substeps=8)
        assert x[0] == 0.02  # the ball stays on its holder: the current's ODE alone
        np.testing.assert_allclose(sim[k + 1], x[2], rtol=1e-12, atol=1e-12)
    down = simulate_current(synthetic_params().replace(u_knee=0.0), t, np.full(50, 0.005), np.zeros(50), np.zeros(50), i0=0.3)
    assert down.min() == 0.0 and down[-1] == 0.0


# ---------------------------------------------------------------------------- the logs
def test_the_uaq_logs_load_with_the_documented_mapping() -> None:
    assert len(UAQ) == 3
    log = read_log(UAQ[0], UAQ_COLUMNS, encoding="latin-1")
    assert log.name == "dataset_constante_20251217_205611" and log.samples == 2989
    assert log.sample_time == pytest.approx(0.01)
    assert 0.0 <= log.gap.min() and log.gap.max() < 0.025 and log.command.max() == pytest.approx(9.86)
    # positions instead of names, and units: the same numbers
    same = read_log(UAQ[0], {"t": 1, "gap": "2", "current": 5, "command": 6}, units={"gap": "m"}, encoding="latin-1")
    np.testing.assert_array_equal(same.gap, log.gap)


GOOD = "t,gap,current,command\n" + "".join(f"{0.01 * k:.2f},0.005,0.4,6.0\n" for k in range(30))


@pytest.mark.parametrize(
    ("text", "columns", "match"),
    [
        (GOOD, {"t": "t", "gap": "gap", "current": "current"}, r"must name the column of \['command'\]"),
        (GOOD, {"t": "t", "gap": "gap", "current": "amps", "command": "command"}, r"no column 'amps'.*\['t', 'gap', 'current', 'command'\]"),
        (GOOD.replace("0.10,", "0.05,", 1), None, r"line 12: time 0.05 s does not increase"),
        # a repeated time is no increase either (samples must be strictly in time order)
        (GOOD.replace("0.11,", "0.10,", 1), None, r"line 13: time 0.1 s does not increase \(previous 0.1 s\)"),
        (GOOD.replace("0.20,0.005,0.4", "0.20,nan,0.4"), None, r"line 22: gap \(column 2\) is 'nan'"),
        (GOOD.replace("0.20,0.005,0.4,6.0", "0.20,0.005,0.4"), None, r"line 22: 3 values, the first data row has 4"),
        (GOOD.replace("0.20,0.005", "0.20,five"), None, r"line 22: gap \(column 2\) is 'five', not a number"),
        ("t,gap,current,command\n0,0.005,0.4,6\n0.01,0.005,0.4,6\n", None, r"holds 2 samples; at least 20"),
        (GOOD, {"t": "t", "gap": "gap", "current": "current", "command": "command", "speed": "x"}, r"unknown log field.*'speed'"),
        (GOOD, {"t": 1, "gap": 2, "current": 3, "command": 9}, r"column 9 for 'command' does not exist: the file has 4 columns"),
        # one past the last column (positions are 1-based) is refused as the others are
        (GOOD, {"t": 1, "gap": 2, "current": 3, "command": 5}, r"column 5 for 'command' does not exist: the file has 4 columns \(positions 1-4\)"),
        (GOOD, {"t": 0, "gap": 2, "current": 3, "command": 4}, r"column 0 for 't' does not exist"),
        # a log in another unit or sign than it is read in
        (GOOD.replace("0.005,", "5.0,"), None, r"gap spans \[5, 5\] m; a gap lies in \[-0.001, 0.1\] m.*units gap=mm"),
        (GOOD.replace("0.005,", "-0.005,"), None, r"gap spans \[-0.005, -0.005\] m.*or of the other sign"),
        # 20 cm: beyond the 0.1 m travel of any one-magnet rig (centimetres read as metres?)
        (GOOD.replace("0.005,", "0.2,"), None, r"gap spans \[0.2, 0.2\] m; a gap lies in \[-0.001, 0.1\] m"),
        # millimetres read as microns: a ball held 5 um below the magnet (it used to fit, with a 5 um travel)
        (GOOD.replace("0.005,", "0.000005,"), None, r"gap reaches at most 5e-06 m; a held ball sits millimetres .*units gap=um for mm"),
        # decimal commas in a comma-separated file split every number in two
        (GOOD.replace(".", ","), None, r"the header has 4 names .* 8 values .*decimal commas in a comma-separated file\?"),
        (GOOD.replace(",0.4,", ",400,"), None, r"the current reaches 400 A.*units current=mA"),
        (GOOD.replace(",0.4,", ",-0.4,"), None, r"the current is <= 0 throughout .*read in the other sign"),
        (GOOD.replace("t,gap,current,command", "t,gap current,command"), None,
         r"line 1: the header has 3 names \['t', 'gap current', 'command'\], the data rows 4 values \(separated by ','\)"),
        ("t,gap,current,command\n" + "".join(f"{0.01 * k:.2f},0.005,0.4,6.0\n" for k in range(30) if not 10 <= k < 15), None,
         r"line 12: time jumps from 0.09 to 0.15 s at sample 10, 6 sample intervals of 0.01 s \(samples lost"),
        ("t,gap,current,command\n" + "".join(f"{10 * k},0.005,0.4,6.0\n" for k in range(30)), None,
         r"the median sample interval is 10 s.*units t=ms"),
        # whole milliseconds of a 1 kHz loop read as seconds
        ("t,gap,current,command\n" + "".join(f"{k},0.005,0.4,6.0\n" for k in range(30)), None,
         r"the median sample interval is 1 s; a rig's log samples every 1e-06-0.1 s \(is the time in ms"),
    ],
)
def test_bad_logs_are_clear_errors(tmp_path: Path, text: str, columns: dict | None, match: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(LogError, match=match):
        read_log(path, columns or {"t": "t", "gap": "gap", "current": "current", "command": "command"})


def test_headers_as_spreadsheets_write_them(tmp_path: Path) -> None:
    """Names with blanks, a pandas index column, quotes and a byte-order mark: the header is
    split by the data's separator and cleaned, and the columns are the named ones."""
    rows = "".join(f"{0.01 * k:.2f},{0.005 + 1e-5 * k:.5f},0.4,{6 + 0.1 * k:.1f}\n" for k in range(30))
    texts = {
        "blanks.csv": ("t (s),gap (m),current (A),command\n" + rows, ["t (s)", "gap (m)", "current (A)", "command"]),
        "pandas.csv": (",t,gap,current,command\n" + "".join(f"{k},{r}" for k, r in enumerate(rows.splitlines(True))),
                       ["t", "gap", "current", "command"]),
        "excel.csv": ('\ufeff"t","gap","current","command"\n' + rows, ["t", "gap", "current", "command"]),
        # a logger that ends every row with its separator; names separated by blanks over tab data
        "trailing.csv": ("t,gap,current,command,\n" + rows.replace("\n", ",\n"), ["t", "gap", "current", "command"]),
        "tabs.txt": ("t gap current command\n" + rows.replace(",", "\t"), ["t", "gap", "current", "command"]),
    }
    for name, (text, names) in texts.items():
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        log = read_log(path, dict(zip(("t", "gap", "current", "command"), names, strict=True)))
        np.testing.assert_allclose(log.gap, 0.005 + 1e-5 * np.arange(30))
        np.testing.assert_allclose(log.command, 6 + 0.1 * np.arange(30))


def test_logs_the_fit_cannot_use_are_named(synthetic: dict, tmp_path: Path) -> None:
    lg = synthetic["logs"][0]
    flat = dataclasses.replace(lg, name="flat", command=np.full_like(lg.command, 5.0))
    with pytest.raises(ValueError, match=r"log 'flat': the logged command is constant \(5.0\) over the whole recording"):
        calibration.calibrate([synthetic["logs"][1], flat], synthetic["options"])
    twin = dataclasses.replace(synthetic["logs"][1], name=lg.name, path="other/log1.csv")
    with pytest.raises(ValueError, match=r"'log1' names \['.*log1.csv', 'other/log1.csv'\].*rename one"):
        calibration.calibrate([lg, twin], synthetic["options"])


def test_the_written_env_runs_the_calibrated_plant(synthetic: dict) -> None:
    """The env section's reference range lies inside the travel, one stop margin (10 %) off the
    stops (rounded inwards: references up to 19.996 mm of a 20 mm travel give 17.9 mm), and where the
    default randomisation would draw plants that cannot hold it, it is narrowed until they can."""
    from maglev_gym.calibration.fit import holdable_env
    from maglev_gym.envs.config import make_config

    lg = synthetic["logs"][0]
    near_top = dataclasses.replace(lg, reference=np.linspace(0.004, 0.019996, lg.samples))
    res = calibration.calibrate([near_top], dataclasses.replace(synthetic["options"], profile=False))
    assert res.env["reference"]["range"] == [0.004, 0.0179]
    p = synthetic_params()
    env = holdable_env(p, {"control_period": 0.005, "reference": {"range": [0.011, 0.012]}})
    width = env["randomization"]["mass"]
    assert 0.0 < width < 0.15 and set(env["randomization"]) == {"mass", "resistance", "inductance", "supply"}
    with_file = write_preset_file(synthetic["folder"] / "narrow.yaml", p, env=env)
    make_config(preset=str(with_file))  # runs
    wider = {**env, "randomization": {k: v + 0.02 for k, v in env["randomization"].items()}}
    with pytest.raises(ValueError, match="a plant the episodes can draw"):
        make_config(preset=str(write_preset_file(synthetic["folder"] / "wide.yaml", p, env=wider)))


def test_a_preset_files_env_section_is_checked_naming_the_file(tmp_path: Path) -> None:
    from maglev_gym.envs.config import make_config

    # a bad value the keywords replace is no error: the merged settings are what the env runs
    fixed = write_preset_file(tmp_path / "fixed.yaml", synthetic_params(),
                              env={"control_period": 0.005, "reference": {"step_seconds": 1e-4}})
    assert make_config(preset=str(fixed), reference={"step_seconds": 0.5}).reference.step_seconds == 0.5
    path = write_preset_file(tmp_path / "rig.yaml", synthetic_params(), env={"control_period": -0.01})
    for read in (lambda: gym.make("MagLev-v0", preset=str(path)), lambda: calibration.load(path),
                 lambda: gym.make("MagLev-v0", preset=str(path), randomize=False)):
        with pytest.raises(ValueError, match=r"preset file '.*rig.yaml', its env section: control_period must be"):
            read()


def test_bad_units_encoding_and_missing_file(tmp_path: Path) -> None:
    cols = {"t": "t", "gap": "gap", "current": "current", "command": "command"}
    path = tmp_path / "log.csv"
    path.write_text(GOOD)
    with pytest.raises(LogError, match=r"unknown unit 'inch' for gap; valid: \['m', 'mm', 'um'\]"):
        read_log(path, cols, units={"gap": "inch"})
    with pytest.raises(LogError, match="does not exist"):
        read_log(tmp_path / "none.csv", cols)
    (tmp_path / "latin.csv").write_bytes(("# Duraci\xf3n\n" + GOOD).encode("latin-1"))
    with pytest.raises(LogError, match="not utf-8 text"):
        read_log(tmp_path / "latin.csv", cols)
    with pytest.raises(LogError, match="encoding: unknown text encoding 'nope'"):
        read_log(path, cols, encoding="nope")
    (tmp_path / "log.csv.gz").write_bytes(gzip.compress(GOOD.encode()))
    assert read_log(tmp_path / "log.csv.gz", cols).name == "log"


# ------------------------------------------------------------------------- preset files
def test_preset_file_round_trips(tmp_path: Path) -> None:
    p = synthetic_params()
    drive = {"gain": 0.55, "offset": -1.5, "command_range": [0.0, 10.0], "delay_samples": 0, "sample_time": 0.005, "knee": 1.0}
    path = write_preset_file(tmp_path / "rig.yaml", p, env={"control_period": 0.005}, drive=drive, sensor={"gap": {"quantum": 1e-5}})
    back = physics.preset(str(path))
    assert back == p and back.unipolar is True and type(back.magnetics) is physics.HyperbolicInductance
    f = read_preset_file(path)
    assert f.env == {"control_period": 0.005} and f.drive == drive and f.sensor["gap"]["quantum"] == 1e-5
    cal = calibration.load(path)
    assert cal.params == p
    np.testing.assert_allclose(cal.command_to_volts(np.array([0.0, 10.0])), np.log1p(np.exp([-1.5, 4.0])))  # softplus, knee 1 V
    for name in physics.preset_names():  # every built-in preset survives the file
        q = physics.preset(name)
        assert physics.preset(str(write_preset_file(tmp_path / f"{name}.yml", q))) == q


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda t: t.replace("unipolar: true", "unipolar: 'false'"), r"plant.unipolar must be a bool.*'false'"),
        (lambda t: t.replace("maglev_gym_preset: 1", "maglev_gym_preset: 2"), "maglev_gym_preset must be 1"),
        (lambda t: t.replace("  R: 5.0\n", ""), r"plant is missing \['R'\]"),
        (lambda t: t.replace("  R: 5.0", "  R: -5.0"), r"PlantParams.R must be > 0"),
        (lambda t: t.replace("law: hyperbolic", "law: cubic"), r"unknown plant law 'cubic'"),
        (lambda t: t + "extra: 1\n", r"unknown key\(s\) \['extra'\]"),
        (lambda t: t.replace("  m: 0.018", "  m: .nan"), r"plant.m must be a finite number"),
        (lambda t: t.replace("  u_knee: 1.0", "  u_knee: -1.0"), r"PlantParams.u_knee must be >= 0, got -1.0"),
        (lambda t: t.replace("  u_knee: 1.0", "  u_knee: wide"), r"plant.u_knee must be a finite number, got 'wide'"),
    ],
)
def test_bad_preset_files_are_refused(tmp_path: Path, edit, match: str) -> None:
    good = write_preset_file(tmp_path / "good.yaml", synthetic_params()).read_text(encoding="utf-8")
    bad = tmp_path / "bad.yaml"
    bad.write_text(edit(good))
    with pytest.raises(ValueError, match=match):
        physics.preset(str(bad))


def test_drive_map_that_disagrees_with_the_plant_is_refused(tmp_path: Path) -> None:
    drive = {"gain": 0.6, "offset": -1.5, "command_range": [0.0, 10.0], "knee": 1.0}
    with pytest.raises(ValueError, match=r"the drive map gives E = 6.0 but plant.E = 5.5"):
        write_preset_file(tmp_path / "rig.yaml", synthetic_params(), drive=drive)  # nothing unreadable is written
    path = write_preset_file(tmp_path / "rig.yaml", synthetic_params(), drive={**drive, "gain": 0.55})
    text = path.read_text(encoding="utf-8")
    assert "gain: 0.55" in text and "knee: 1.0" in text
    for edited, match in ((text.replace("gain: 0.55", "gain: 0.6"), r"the drive map gives E = 6.0 but plant.E = 5.5"),
                          (text.replace("\n  knee: 1.0", "\n  knee: 0.0"), r"the drive map gives u_knee = 0.0 but plant.u_knee = 1.0")):
        path.write_text(edited)  # a file edited on one side only, by every reader
        for read in (calibration.load, physics.preset):
            with pytest.raises(ValueError, match=match):
                read(str(path))
    # hand edits every reader refuses: a typo in the drive or sensor section, a bad delay, a key twice
    sensor = "sensor:\n  gap: {noise_std: 1.0e-5}\n"
    for edited, match in ((text.replace("\n  knee: 1.0", "\n  knee: 1.0\n  delay_sample: 1"), r"unknown drive key\(s\) \['delay_sample'\]"),
                          (text.replace("\n  knee: 1.0", "\n  knee: 1.0\n  delay_samples: -1"), r"drive.delay_samples must be an integer >= 0, got -1"),
                          (text + sensor.replace("noise_std", "noise_sd"), r"unknown sensor.gap key\(s\) \['noise_sd'\]"),
                          (text + "sensor:\n  light: {}\n", r"unknown sensor key\(s\) \['light'\]"),
                          (text.replace("  R: 5.0\n", "  R: 5.0\n  R: 6.0\n"), r"(?s)not valid YAML.*found the key 'R' twice")):
        path.write_text(edited)
        for read in (calibration.load, physics.preset):
            with pytest.raises(ValueError, match=match):
                read(str(path))
    path.write_text(text + sensor)
    assert calibration.load(str(path)).sensor == {"gap": {"noise_std": 1.0e-5}}


# ----------------------------------------------------------- the calibrated UAQ plant
def test_calibrated_rig_preset_runs_the_env_and_passes_check_env() -> None:
    env = gym.make("MagLev-v0", preset=str(RIG))
    cfg = env.unwrapped.config
    assert cfg.control_period == pytest.approx(0.01)  # the preset file's env defaults
    check_env(env.unwrapped, skip_render_check=True)
    faster = gym.make("MagLev-v0", preset=str(RIG), control_period=0.002, reference={"profile": "steps"})
    assert faster.unwrapped.config.control_period == 0.002  # a keyword wins over the file
    assert faster.unwrapped.config.reference.range == cfg.reference.range  # a sub-config dict merges over it
    with pytest.raises(ValueError, match="does not exist"):
        gym.make("MagLev-v0", preset="no-such-rig.yaml")


def test_lqr_holds_the_calibrated_rig() -> None:
    sc = select(default_suite(str(RIG)), ["hold"])[0].with_episodes(8)
    sc = Scenario(sc.name, sc.episodes, sc.seed, {**sc.env_kwargs, "episode_seconds": 2.0},
                  sc.references, sc.initial_gaps, sc.success_band, sc.abs_band)
    r = run_scenario("lqr", sc)
    assert r.summary["success_rate"] == 1.0
    assert not r.trajectories.terminated.any()
    p = physics.preset(str(RIG))
    assert p.unipolar and float(p.u_offset) < 0  # the drive the logs showed


# -------------------------------------------------------------------------------- CLI
def test_command_line_writes_the_preset_and_the_report(synthetic: dict, tmp_path: Path) -> None:
    out, report = tmp_path / "new" / "a" / "fit.yaml", tmp_path / "new" / "report"  # folders made as needed
    args = [str(synthetic["paths"][0]), "--columns", "t=time_ms,gap=gap_mm,current=current_A,command=command_V",
            "--units", "t=ms,gap=mm", "--mass", "0.018", "--fix", "L1=0.07", "--delay", "0", "--unipolar", "yes",
            "--command-range", "0,10", "--travel", "0.02", "--out", str(out), "--report", str(report)]
    assert cli.main(args) == 0
    cal = calibration.load(out)
    assert cal.drive.gain == pytest.approx(TRUE["gain"], rel=0.05)
    assert cal.env["control_period"] == pytest.approx(0.005) and cal.fit["parameters"]["R"]["status"] == "fitted"
    names = {q.name for q in report.iterdir()}
    assert {"report.md", "results.json", "held_current.png", "drive_map.png", "current_log1.png"} <= names
    assert "| R | " in (report / "report.md").read_text(encoding="utf-8") and "## What the logs do not identify" in (report / "report.md").read_text(encoding="utf-8")
    # a second run into the same report folder: the first run's files of the report's kinds go,
    # other files stay
    (report / "current_old.png").write_bytes(b"")
    (report / "notes.txt").write_text("mine")
    assert cli.main(args) == 0
    assert not (report / "current_old.png").exists() and (report / "notes.txt").read_text(encoding="utf-8") == "mine"
    with pytest.raises(SystemExit) as exc:
        cli.main(args[:-1] + [str(out)])  # --report the preset's own path
    assert exc.value.code == 2 and out.is_file()
    # a log the mapping does not fit: an error naming it, nothing written
    with pytest.raises(SystemExit) as exc:
        cli.main([str(synthetic["paths"][0]), "--columns", "t=t,gap=gap,current=i,command=u", "--mass", "0.018",
                  "--out", str(tmp_path / "none.yaml")])
    assert exc.value.code == 2 and not (tmp_path / "none.yaml").exists()


def test_command_line_exits_3_and_writes_nothing_when_the_logs_do_not_identify(tmp_path: Path, capsys) -> None:
    """The textbook plant's scale valley (test_electrical_scale_without_a_fixed_value_is_refused)
    from the command line: the explanation, exit status 3 and no preset or report."""
    p = physics.preset("textbook").replace(u_offset=-0.5)
    rng = np.random.default_rng(3)
    t = np.arange(600) * 0.002
    command = np.repeat(rng.uniform(2.0, 9.0, 60), 10)
    gap = np.full(t.size, 0.01)
    current = simulate_current(p.replace(E=12.0), t, gap, np.zeros_like(t), command / 10.0, i0=1.0)
    log = tmp_path / "steps.csv"
    log.write_text("t,gap,i,u\n" + "\n".join(f"{a},{b},{c},{d}" for a, b, c, d in
                                               zip(t, gap, current + rng.normal(0, 1e-3, t.size), command, strict=True)) + "\n")
    out, report = tmp_path / "fit.yaml", tmp_path / "report"
    code = cli.main([str(log), "--columns", "t=t,gap=gap,current=i,command=u", "--law", "textbook", "--mass", str(float(p.m)),
                     "--fix", f"K={float(p.magnetics.K)}", "--delay", "0", "--unipolar", "no", "--command-range", "0,10",
                     "--travel", "0.03", "--drive", "affine", "--out", str(out), "--report", str(report)])
    err = capsys.readouterr().err
    assert code == 3 and "trade off" in err and err.rstrip().endswith("nothing written.")
    assert not out.exists() and not report.exists()


@pytest.mark.parametrize(("argv", "message"), [
    (["--fix", "a=1", "--fix", "a=2"], "--fix: 'a' is given twice (1 and 2)"),
    (["--fix", "a=nan"], "argument --fix: a='nan': expected a finite number, got 'nan'"),
    (["--command-range", "5,1"], "argument --command-range: expected finite LO,HI with LO < HI, got '5,1'"),
    (["--command-range", "-60,inf"], "argument --command-range: expected finite LO,HI with LO < HI, got '-60,inf'"),
    (["--command-range", "a"], "argument --command-range: expected LO,HI, got 'a'"),
    (["--delay", "1.5"], "argument --delay: expected 'auto' or an integer >= 0, got '1.5'"),
    (["--unipolar", "maybe"], "argument --unipolar: expected one of ['auto', 'yes', 'no'], got 'maybe'"),
    (["--max-delay", "-1"], "--max-delay must be >= 0, got -1"),
    (["--delay", "999999"], "delay must be an integer in [0, 50] samples or None (chosen), got 999999"),  # it ran the fit
    (["--force-table", "f.csv"], "--base, --force-table and --inductance-table fit a law without logs"),
])
def test_command_line_refuses_bad_options_in_one_line(tmp_path: Path, capsys, argv: list, message: str) -> None:
    """Options no other test gave wrong: each an error naming it, exit status 2, nothing written."""
    out = tmp_path / "fit.yaml"
    with pytest.raises(SystemExit) as exc:
        cli.main(["log.csv", "--columns", "t=t,gap=y,current=i,command=u", "--mass", "0.018", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    # one line, as train.py's (argparse's usage block came first: 23 lines)
    assert exc.value.code == 2 and message in err and not out.exists()
    assert err.startswith("python -m maglev_gym.calibrate: error: ") and err.count("\n") == 1, err


def test_a_preset_path_from_python_may_start_with_a_tilde(tmp_path: Path, monkeypatch) -> None:
    """``gym.make(preset="~/rig.yaml")`` meets no shell: the ``~`` is the home folder there too
    (it was read as a folder ``~`` in the current one: 'does not exist')."""
    home, elsewhere = tmp_path / "home", tmp_path / "elsewhere"
    elsewhere.mkdir()
    write_preset_file(home / "rig.yaml", physics.preset("mls"), env={"control_period": 0.002})
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(elsewhere)
    from maglev_gym.physics.preset_file import preset_digest, same_preset

    assert physics.preset("~/rig.yaml").m == physics.preset("mls").m
    assert gym.make("MagLev-v0", preset="~/rig.yaml").unwrapped.config.control_period == 0.002
    assert calibration.load("~/rig.yaml").env == {"control_period": 0.002}
    assert same_preset("~/rig.yaml", str(home / "rig.yaml"))
    assert preset_digest("~/rig.yaml") == preset_digest(home / "rig.yaml")
    with pytest.raises(ValueError, match=r"preset file '~/other.yaml' does not exist"):
        physics.preset("~/other.yaml")


def test_the_command_lines_path_options_expand_a_tilde_after_an_equals_sign(tmp_path: Path, monkeypatch, capsys) -> None:
    """The shell expands ``--out ~/rig.yaml`` but not ``--out=~/rig.yaml``: the tool wrote into a
    new folder named ``~`` in the current one (which ``rm -r ~`` would then clean up with the home)."""
    home, cwd = tmp_path / "home", tmp_path / "cwd"
    home.mkdir()
    cwd.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(cwd)
    force = str(ROOT / "data" / "inteco-mls" / "force.csv")
    assert cli.main(["--base", "mls", "--force-table", force, "--out=~/rig.yaml", "--report=~/report"]) == 0
    capsys.readouterr()
    assert (home / "rig.yaml").is_file() and (home / "report" / "report.md").is_file()
    assert list(cwd.iterdir()) == []


def test_law_tables_from_the_command_line(tmp_path: Path, capsys) -> None:
    """--force-table on --base mls: a preset the env runs, the base's law kept (--law defaults
    to it); another --law is one line in the command line's terms, nothing written."""
    force = str(ROOT / "data" / "inteco-mls" / "force.csv")
    out = tmp_path / "refit.yaml"
    with pytest.raises(SystemExit) as exc:  # it named the API: "fit_law starts from the base preset's law"
        cli.main(["--base", "mls", "--law", "hyperbolic", "--force-table", force, "--out", str(out)])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "fit_law" not in err
    assert "--law hyperbolic: a law-table fit keeps the --base preset's law, and 'mls' has 'exponential'; " \
           "give --law exponential or leave --law out" in err
    assert not out.exists()
    # no --law: the base's (the default hyperbolic was mls's error); one table, worded as one
    assert cli.main(["--base", "mls", "--force-table", force, "--fix", "L_inf=0.1",
                     "--name", "refit", "--out", str(out), "--report", str(tmp_path / "report")]) == 0
    printed = capsys.readouterr().out
    assert "| L_inf | 0.1 | 0.1 | - | H | fixed |" in printed and f"wrote {out}, {tmp_path / 'report'}" in printed
    assert "better than the base on the force table: " in printed and "both tables" not in printed
    assert {q.name for q in (tmp_path / "report").iterdir()} == {"report.md", "results.json", "law_fit.png"}
    refit = physics.preset(str(out))
    assert refit.name == "refit" and refit.m == physics.preset("mls").m
    env = gym.make("MagLev-v0", preset=str(out))
    env.reset(seed=0)
    assert np.all(np.isfinite(env.step(env.action_space.sample())[0]))


# ------------------------------------------------------------------ item 5: mls law
def test_one_mls_law_cannot_match_both_the_force_and_the_inductance() -> None:
    data = ROOT / "data" / "inteco-mls"
    force = calibration.laws.read_table(data / "force.csv", "force")
    inductance = calibration.laws.read_table(data / "inductance.csv", "inductance")
    res = calibration.laws.fit_law(physics.preset("mls"), "exponential", force=force, inductance=inductance, weights=(0.0, 100.0))
    e = res.errors
    assert e["base"]["force_rms_relative"] < 1e-4  # today's law is the force table's own fit
    assert e["inductance only"]["inductance_rms"] < 0.5e-3  # one exponential fits the inductance alone
    assert e["base"]["mean_dLdz"] == pytest.approx(1.49, abs=0.01) and e["base"]["measured_mean_dLdz"] == pytest.approx(0.70, abs=0.01)
    # but no law of the form fits both: the force needs about twice the measured dL/dz
    assert e["inductance only"]["force_rms_relative"] > 0.4 and e["fit"]["force_rms_relative"] > 0.2
    assert not res.better_on_both  # so the mls preset keeps its force fit
    assert "better than the base on both tables: no" in calibration.laws.summary(res)


def test_gap_sensor_gain_and_offset_come_from_a_reference_sensor(synthetic: dict) -> None:
    """A log whose gap sensor reads 1.03 z + 0.2 mm, with a reference sensor's true gap:
    the fit finds the sensor's map back (and the law as with a true gap). The reference sensor
    has noise of its own (2 um): read exactly, the two sensors lie on one line, the residual
    is rounding and so is the interval, which then held 1/1.03 or missed it by one ulp as
    scipy's least squares landed (scipy 1.18: missed)."""
    lg = synthetic["logs"][0]
    reference = lg.gap + np.random.default_rng(3).normal(0.0, 2e-6, lg.gap.shape)
    biased = dataclasses.replace(lg, gap=1.03 * lg.gap + 2e-4, true_gap=reference)
    res = calibration.calibrate([biased], dataclasses.replace(synthetic["options"], profile=False))
    gain, offset = res.estimates["sensor_gain"], res.estimates["sensor_offset"]
    assert gain.status == "fitted" and gain.low <= 1 / 1.03 <= gain.high and gain.high - gain.low < 0.01
    assert offset.low <= -2e-4 / 1.03 <= offset.high
    # the law as with a true gap: one log's quasi-steady holds put a within 2 % (its interval,
    # which leaves out the quasi-steady test's own 2.5 % force error, need not hold the truth)
    assert res.estimates["a"].value == pytest.approx(TRUE["a"], rel=0.02)


@pytest.mark.parametrize(("gain", "offset"), [(1.25, 5e-4), (-1.0, 0.02)])
def test_a_gap_sensors_fit_corrects_the_travel_the_references_and_the_noise(synthetic: dict, gain: float,
                                                                             offset: float) -> None:
    """A gap sensor whose raw reading is not the gap (``true_gap = gain reading + offset``: a
    sensor reading 0.8 of the gap, a gain of 1.25, or one whose reading falls as the gap grows), the controller's
    reference logged in that reading: the default travel is the largest corrected gap (the
    largest raw reading clipped every gap above 6 mm and biased R and gain beyond their
    intervals), the env's references are gaps (they were the raw readings: 2-6 mm, or 12-17 mm
    for the inverted one), and its gap noise is the gap's, |gain| times the reading's."""
    lg = synthetic["logs"][0]
    true_ref = np.round(lg.gap, 3)  # the references the ball followed (to the mm)
    truth = lg.gap + np.random.default_rng(3).normal(0.0, 2e-6, lg.gap.shape)
    raw = dataclasses.replace(lg, gap=(lg.gap - offset) / gain, reference=(true_ref - offset) / gain, true_gap=truth)
    res = calibration.calibrate([raw], dataclasses.replace(synthetic["options"], travel=None, profile=False))
    assert res.estimates["sensor_gain"].value == pytest.approx(gain, rel=1e-3)
    assert float(res.params.z_max) == pytest.approx(float(lg.gap.max()), abs=2e-5)
    lo, hi = res.env["reference"]["range"]
    assert float(true_ref.min()) - 1e-4 <= lo < hi <= float(true_ref.max()) + 1e-4
    assert any("corrected by the gap sensor's fit" in note for note in res.notes)
    slope = abs(OpticalSensor(float(res.params.z_max)).slope(float(res.params.z_nominal)))
    gap_noise = res.env["sensor"]["noise_v"] / slope
    assert gap_noise == pytest.approx(abs(res.estimates["sensor_gain"].value) * res.sensor["gap"]["noise_std"], rel=1e-9)
    assert gap_noise == pytest.approx(10e-6, rel=0.3)  # the synthetic log's gap noise


def test_a_command_glitch_is_named_not_fitted(synthetic: dict) -> None:
    """One command of 1e30 set the command range by itself (the fit then ran for minutes at
    1362 sub-steps a sample); now it is named, with its sample."""
    lg = synthetic["logs"][0]
    command = lg.command.copy()
    command[73] = 1e30
    spike = dataclasses.replace(lg, name="spike", command=command)
    options = dataclasses.replace(synthetic["options"], command_range=None)
    with pytest.raises(ValueError, match=r"log 'spike': the command at sample 73 \(t = 0.365 s\) is 1e\+30, far outside"):
        calibration.calibrate([spike], options)


def test_every_electrical_parameter_fixed_fits_the_force_law_alone(synthetic: dict) -> None:
    """Fixing the whole electrical side was refused ('nothing to fit: every parameter is
    fixed') although the force law was free."""
    fixed = {k: TRUE[k] for k in ("L1", "R", "gain", "offset", "knee")}
    options = dataclasses.replace(synthetic["options"], fixed=fixed)
    result = calibration.calibrate(synthetic["logs"][:1], options)
    assert {k: result.estimates[k].status for k in fixed} == dict.fromkeys(fixed, "fixed")
    assert result.estimates["L0"].status == "fitted"
    assert result.estimates["L0"].value == pytest.approx(TRUE["L0"], rel=0.05)


def test_a_fold_without_quasi_steady_samples_is_one_line(synthetic: dict, tmp_path: Path, capsys) -> None:
    """A recording the ball is never held in: the fit on all logs works, the cross-validation
    fold trained on that log alone cannot fit the force law (it was a traceback)."""
    lg = synthetic["logs"][0]
    text = synthetic["paths"][0].read_text(encoding="utf-8").splitlines()
    rows = [line.split(",") for line in text[2:]]
    path = tmp_path / "neverheld.csv"
    path.write_text("\n".join(text[:2] + [",".join([r[0], "20.0", *r[2:]]) for r in rows]) + "\n")
    out = tmp_path / "fit.yaml"
    args = [str(synthetic["paths"][0]), str(path), "--columns", "t=time_ms,gap=gap_mm,current=current_A,command=command_V",
            "--units", "t=ms,gap=mm", "--mass", "0.018", "--fix", "L1=0.07", "--delay", "0", "--unipolar", "yes",
            "--command-range", "0,10", "--travel", "0.02", "--out", str(out)]
    with pytest.raises(SystemExit) as exc:
        cli.main(args)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and not out.exists() and lg.name
    assert "cross-validation (fit on all logs but one): no quasi-steady samples in the logs ['neverheld']" in err


def test_the_rig_presets_gap_noise_is_the_rigs_at_its_operating_gap():
    """The logged gap noise becomes the env's sensor volts at the rig's operating gap: at the
    curve's centre (1.8x steeper on the UAQ rig) it made the env's gap noise 1.8x the rig's."""
    from maglev_gym import calibration
    from maglev_gym.sensors import OpticalSensor

    rig = calibration.load("data/uaq-levitador/rig.yaml")
    slope = abs(OpticalSensor(float(rig.params.z_max)).slope(float(rig.params.z_nominal)))
    assert rig.env["sensor"]["noise_v"] == pytest.approx(rig.sensor["gap"]["noise_std"] * slope, rel=1e-12)
    env = gym.make("MagLev-v0", preset="data/uaq-levitador/rig.yaml")
    sensor = env.unwrapped.sensor
    assert sensor.noise_v / abs(sensor.slope(float(rig.params.z_nominal))) == pytest.approx(rig.sensor["gap"]["noise_std"])


def test_a_report_folder_shows_one_run_of_either_kind(tmp_path: Path) -> None:
    """A law-table report over a log calibration's folder (or the other way) removes the other
    kind's files it did not write; files that are no report's stay."""
    from maglev_gym.calibration.report import write_folder

    out = tmp_path / "report"
    out.mkdir()
    for name in ("current_old.png", "held_current.png", "profile.png", "notes.txt"):
        (out / name).write_text("earlier")
    write_folder(out, lambda tmp: [(tmp / n).write_text("new") for n in ("report.md", "law_fit.png")])
    assert sorted(p.name for p in out.iterdir()) == ["law_fit.png", "notes.txt", "report.md"]


def test_the_drive_map_saturates_outside_its_command_range() -> None:
    """An 8-bit PWM's command 300 is full duty, not 118 % of it: volts and duty stop at the
    range's ends, where the slope is 0."""
    d = calibration.DriveMap(0.02, -1.0, (0.0, 255.0), knee=0.5)
    assert d(300.0) == d(255.0) and d(-5.0) == d(0.0)
    assert d.duty(300.0) == 1.0 and d.duty(-5.0) == 0.0 and d.duty(127.5) == pytest.approx(0.5)
    assert d.slope(300.0) == 0.0 and d.slope(100.0) > 0.0
    np.testing.assert_allclose(d(np.array([100.0, 400.0])), [d(100.0), d(255.0)])
    # the inverse gives back the commands inside the range (volts above the knee's 0 V)
    commands = np.array([40.0, 100.0, 250.0])
    np.testing.assert_allclose(d.inverse(d(commands)), commands, rtol=1e-12)
    assert d.inverse(0.0) == -np.inf and isinstance(d.inverse(1.0), float)
    # its command for a duty is the rig's command range's point; a duty outside [0, 1] is no duty
    assert d.command(0.5) == pytest.approx(127.5) and d.command(np.array([0.0, 1.0])).tolist() == [0.0, 255.0]
    for bad in (1.5, -0.1):
        with pytest.raises(ValueError, match=r"duty must lie in \[0, 1\]"):
            d.command(bad)


def test_a_one_sample_gap_glitch_is_named() -> None:
    """A 0xFFFF reading (65.535 mm) for one sample would set the travel: refused, naming it."""
    n = 400
    t = 0.01 * np.arange(n)
    gap = 0.005 + 1e-4 * np.sin(t)
    gap[150] = 0.065535
    log = calibration.RigLog("glitchy", t, gap, 0.4 + 0.01 * np.sin(3 * t), 6.0 + np.sin(3 * t))
    with pytest.raises(ValueError, match=r"log 'glitchy': the gap at sample 150 \(t = 1.5 s\) is 0.065535 m.*a glitch"):
        calibration.calibrate([log], calibration.FitOptions(mass=0.018))


def test_a_saturated_gap_reading_is_not_a_held_gap() -> None:
    """A gap sensor stuck at its top reading (7 mm on a 20 mm travel) passes for a hold to
    every other test of the quasi-steady samples: its samples are left out; a ball on a holder
    (one reading throughout) is kept."""
    from maglev_gym.calibration.signals import quasi_steady

    n = 600
    t = 0.005 * np.arange(n)
    gap = 0.005 + 2e-5 * np.round(np.sin(7 * t))
    gap[300:] = 0.007  # saturated: the ball sank below the sensor's range
    log = calibration.RigLog("sat", t, gap, np.full(n, 0.4), np.full(n, 6.0) + 0.1 * np.sin(t))
    mask = quasi_steady(log, 0.02, (0.0, 10.0), 9.81)
    assert mask[:250].any() and not mask[300:].any()
    held = calibration.RigLog("holder", t, np.full(n, 0.005), np.full(n, 0.4), np.full(n, 6.0) + 0.1 * np.sin(t))
    assert quasi_steady(held, 0.02, (0.0, 10.0), 9.81)[50:-50].all()


@pytest.mark.parametrize("style", ["semicolon", "tab", "quoted"])
def test_a_european_spreadsheets_log_reads_as_the_plain_one(tmp_path: Path, style: str) -> None:
    """Decimal commas with semicolons or tabs between fields, or quoted with commas between
    them, read as the same numbers as the plain CSV."""
    t = 0.01 * np.arange(30)
    rows = [(f"{x:.2f}", "0.005", f"{0.4 + 0.01 * k:.3f}", "6.5") for k, x in enumerate(t)]
    plain = tmp_path / "plain.csv"
    plain.write_text("t,gap,current,command\n" + "".join(",".join(r) + "\n" for r in rows))
    comma = [[v.replace(".", ",") for v in r] for r in rows]
    text = {"semicolon": "t;gap;current;command\n" + "".join(";".join(r) + "\n" for r in comma),
            "tab": "t\tgap\tcurrent\tcommand\n" + "".join("\t".join(r) + "\n" for r in comma),
            "quoted": '"t","gap","current","command"\n' + "".join(",".join(f'"{v}"' for v in r) + "\n" for r in comma)}[style]
    european = tmp_path / "european.csv"
    european.write_text(text)
    columns = {"t": "t", "gap": "gap", "current": "current", "command": "command"}
    a, b = calibration.read_log(plain, columns), calibration.read_log(european, columns)
    for field in ("t", "gap", "current", "command"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_fast_logs_and_a_snapping_ball_are_no_gap_glitches() -> None:
    """The glitch test leaves real motion and a fast log's noise alone: a 10 kHz hold with the
    UAQ rig's 13 um of noise, a 10-bit reading dithering by a code, and a ball that snaps from
    12 mm to the magnet in a few samples (one way, not away and back)."""
    from maglev_gym.calibration.fit import _check_gap_glitches

    rng = np.random.default_rng(0)
    n = 4000
    t = 1e-4 * np.arange(n)
    noisy = 0.005 + 13e-6 * rng.standard_normal(n)
    coded = 0.004 + 4.9e-5 * rng.integers(0, 2, n)
    snap = np.concatenate([np.full(2000, 0.0126), [0.009, 0.0045, 0.0], np.zeros(n - 2003)])
    for gap in (noisy, coded, snap):
        _check_gap_glitches([calibration.RigLog("fast", t, gap, np.full(n, 0.4), 6.0 + np.sin(t))], 9.81)


def test_a_fast_one_way_gap_step_is_no_glitch() -> None:
    """A genuine step taking two samples at 1 kHz (10 -> 13 -> 16 mm, both jumps the same
    way) is real motion, accepted; the same two jumps away and back (10 -> 13 -> 10 mm) are
    a one-sample glitch, refused."""
    from maglev_gym.calibration.fit import _check_gap_glitches

    n = 300
    t = np.arange(n) * 0.001
    noise = 2e-5 * np.random.default_rng(0).standard_normal(n)
    step = np.where(np.arange(n) < 150, 0.010, 0.016)
    step[150] = 0.013
    _check_gap_glitches([calibration.RigLog("step", t, np.round((step + noise) / 1e-5) * 1e-5, np.full(n, 0.4), 6.0 + np.sin(t))], 9.81)
    spike = np.full(n, 0.010)
    spike[150] = 0.013
    with pytest.raises(ValueError, match=r"log 'spike': the gap at sample 150 .*a glitch"):
        _check_gap_glitches([calibration.RigLog("spike", t, np.round((spike + noise) / 1e-5) * 1e-5, np.full(n, 0.4), 6.0 + np.sin(t))], 9.81)


def test_a_command_glitch_below_the_bulk_is_named() -> None:
    """A single command of -6553.5 among commands of 6 +- 1 (a glitch on the low side, as
    far below the bulk as 1e30 is above it) is refused naming its sample, like a high one."""
    from maglev_gym.calibration.fit import _check_command_glitches

    n = 300
    t = np.arange(n) * 0.01
    cmd = 6.0 + np.sin(t)
    _check_command_glitches([calibration.RigLog("clean", t, np.full(n, 0.01), np.full(n, 0.4), cmd.copy())])
    cmd[100] = -6553.5
    with pytest.raises(ValueError, match=r"log 'low': the command at sample 100 \(t = 1 s\) is -6553.5, far outside"):
        _check_command_glitches([calibration.RigLog("low", t, np.full(n, 0.01), np.full(n, 0.4), cmd)])


def test_the_narrowed_randomisation_is_rounded_down_to_one_that_holds(tmp_path: Path) -> None:
    """holdable_env narrows the default plant ranges by a two-digit factor: the largest one
    that still holds, rounded down (not to the nearest, which can step past the holdable
    scale). For this plant and range the bisection's scale is 0.2656: 0.26 holds, 0.27 does
    not, and the file the function returns is one make_config accepts."""
    from maglev_gym.calibration.fit import PLANT_RANGES, holdable_env
    from maglev_gym.envs.config import UnholdableError, make_config
    from maglev_gym.randomization import RandomizationConfig

    p = synthetic_params()
    env = holdable_env(p, {"control_period": 0.005, "reference": {"range": [0.0105, 0.0125]}})
    default = RandomizationConfig()
    scales = {name: env["randomization"][name] / getattr(default, name) for name in PLANT_RANGES}
    assert scales == pytest.approx(dict.fromkeys(PLANT_RANGES, 0.26))
    make_config(preset=str(write_preset_file(tmp_path / "narrow.yaml", p, env=env)))  # runs
    wider = {**env, "randomization": {name: round(getattr(default, name) * 0.27, 6) for name in PLANT_RANGES}}
    with pytest.raises(UnholdableError):
        make_config(preset=str(write_preset_file(tmp_path / "wider.yaml", p, env=wider)))


def _flat_log(t: np.ndarray, **fields) -> RigLog:
    """A held ball (5 mm, 0.4 A, command 6) sampled at the times ``t``."""
    n = t.size
    return RigLog(name="held", t=t, gap=np.full(n, 0.005), current=np.full(n, 0.4), command=np.full(n, 6.0), **fields)


def test_a_log_needs_twenty_samples_and_one_lost_sample_is_a_dropout() -> None:
    """MIN_SAMPLES is 20 exactly (19 refused, 20 read), and a single lost sample (one interval
    twice the median) is a dropout, while 40 % jitter of one interval is not."""
    assert _flat_log(0.01 * np.arange(20)).samples == 20
    with pytest.raises(LogError, match=r"holds 19 samples; at least 20 are needed"):
        _flat_log(0.01 * np.arange(19))
    lost = np.delete(0.01 * np.arange(31), 10)
    with pytest.raises(LogError, match=r"time jumps from 0.09 to 0.11 s at sample 10, 2 sample intervals"):
        _flat_log(lost)
    jitter = 0.01 * np.arange(30)
    jitter[10:] += 0.004
    assert _flat_log(jitter).samples == 30


@pytest.mark.parametrize(
    ("units", "t_scale", "gap_scale", "current_scale"),
    [
        ({"t": "us", "gap": "um", "current": "mA"}, 1e-6, 1e-6, 1e-3),
        ({"t": "ms", "gap": "mm", "current": "A"}, 1e-3, 1e-3, 1.0),
        ({"t": "\u00b5s", "gap": "\u00b5m", "current": "mA"}, 1e-6, 1e-6, 1e-3),  # the micro sign a header holds
        ({"t": "\u03bcs", "gap": "\u03bcm", "current": "mA"}, 1e-6, 1e-6, 1e-3),  # the Greek mu
    ],
)
def test_units_scale_each_column_to_si(tmp_path: Path, units: dict, t_scale: float, gap_scale: float,
                                       current_scale: float) -> None:
    """Each unit option multiplies its column by its own factor (us 1e-6, um 1e-6, mA 1e-3,
    ms/mm 1e-3): a 1 kHz log in us reads with a 1 ms sample interval; the command is unscaled."""
    t_raw, gap_raw, amps_raw = 1e-3 / t_scale, 0.005 / gap_scale, 0.4 / current_scale
    path = tmp_path / "log.csv"
    path.write_text("t,gap,current,command\n"
                    + "".join(f"{t_raw * k!r},{gap_raw!r},{amps_raw!r},6.0\n" for k in range(30)))
    log = read_log(path, {"t": "t", "gap": "gap", "current": "current", "command": "command"}, units=units)
    assert log.sample_time == pytest.approx(1e-3, rel=1e-9)
    np.testing.assert_allclose(log.gap, 0.005, rtol=1e-9)
    np.testing.assert_allclose(log.current, 0.4, rtol=1e-9)
    np.testing.assert_array_equal(log.command, 6.0)


def test_the_command_lines_column_mapping_is_read_and_a_repeated_field_refused() -> None:
    """``t=t,gap=y`` reads as a mapping (blanks around the parts ignored); a field given twice
    is refused naming it, not silently the last value."""
    from maglev_gym.calibration.logs import parse_mapping

    assert parse_mapping("t=t, gap=y,current=i") == {"t": "t", "gap": "y", "current": "i"}
    with pytest.raises(LogError, match=r"columns: 't' is given twice in 't=t,gap=y,t=x'"):
        parse_mapping("t=t,gap=y,t=x")


# ------------------------------------------------------------------ identifiability report
def _line_problem(slope: float, noise: float, **bounds) -> calibration.identify.Problem:
    """Fit ``a`` in ``y = a x`` to 60 samples with a deterministic, slightly correlated noise."""
    from maglev_gym.calibration import identify

    x = np.linspace(0.0, 1.0, 60)
    y = slope * x + noise * np.sin(37.0 * np.arange(60))
    return identify.Problem(names=["a"], start={"a": 1.0}, fixed={}, residual=lambda v: v["a"] * x - y,
                            segments=lambda: [60], scale={"a": 1.0}, **bounds)


def test_the_interval_is_the_95_percent_one_and_wide_ones_are_not_identifiable() -> None:
    """A fitted parameter's interval is value +- 1.96 standard errors; one whose half-width
    exceeds half its size is reported "not identifiable" with a note; a bound clips the
    interval (a positive parameter's range stays positive); the 95 % threshold of the sum of
    squares is chi-square(1)'s quantile times the residual variance times the correlation time."""
    from maglev_gym.calibration import identify

    sol = identify.solve(_line_problem(2.0, 0.05))
    est = sol.estimates["a"]
    assert est.status == "fitted" and est.value == pytest.approx(2.0, abs=0.01)
    assert est.low == pytest.approx(est.value - 1.959964 * est.std, rel=1e-6)
    assert est.high == pytest.approx(est.value + 1.959964 * est.std, rel=1e-6)
    assert sol.tau > 1.5  # the sine noise is correlated: fewer independent samples than 60
    assert sol.threshold == pytest.approx(3.841459 * sol.sse / (60 - 1) * sol.tau, rel=1e-6)
    wide = identify.solve(_line_problem(0.3, 0.5)).estimates["a"]  # half-width about 0.8 of the value
    assert 0.5 < 0.5 * (wide.high - wide.low) / wide.value < 1.0
    assert wide.status == "not identifiable" and "cannot tell these values apart" in wide.note
    free = identify.solve(_line_problem(0.3, 2.0)).estimates["a"]
    assert free.low < 0.0
    positive = identify.solve(_line_problem(0.3, 2.0, lower={"a": 0.0})).estimates["a"]
    assert positive.low == 0.0 and positive.high == pytest.approx(free.high)


def test_correlation_lags_time_and_the_newey_west_covariance_of_a_constant_residual() -> None:
    """A constant residual never decorrelates: the lags stop at a quarter of the shortest
    segment; with ``lags`` L its correlation time is ``1 + 2 sum (1 - l/(L+1)) (n-l)/n``, and
    the Newey-West variance of a mean weights lag l by the Bartlett ``1 - l/(L+1)``."""
    from maglev_gym.calibration import identify

    r = np.ones(140)
    assert identify.correlation_lags(r, [100, 40]) == 10
    assert identify.correlation_time(np.ones(100), [100], 1) == pytest.approx(1.0 + 2.0 * 0.5 * 0.99)
    assert identify.correlation_time(np.ones(100), [100], 0) == 1.0
    cov = identify.newey_west_covariance(np.ones((10, 1)), np.ones(10), [10], 2)
    meat = 10 + 2 * (2 / 3 * 9 + 1 / 3 * 8)
    assert cov[0, 0] == pytest.approx(meat / 100)


def test_an_alternating_residual_does_not_hide_a_slow_error_nor_narrow_the_interval() -> None:
    """A residual that alternates sample to sample (lag-1 correlation about -0.8, as the UAQ
    rig's held current) over a slower error: the lag-1 value alone used to end the lag count
    at 0, the white interval of an offset held its truth in 10 of 40 draws; pairs of lags
    (Geyer's initial positive sequence) count the slow error. And the alternation alone never
    makes the interval narrower than the white one."""
    from maglev_gym.calibration import identify

    def ar1(n: int, rho: float, rng: np.random.Generator) -> np.ndarray:
        e, w = np.empty(n), rng.normal(size=n) * np.sqrt(1.0 - rho ** 2)
        e[0] = rng.normal()
        for k in range(1, n):
            e[k] = rho * e[k - 1] + w[k]
        return e

    n, x = 1000, np.linspace(0.0, 1.0, 1000)
    covered = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        e = ar1(n, -0.8, rng) + 0.5 * ar1(n, 0.98, rng)
        y = 2.0 + x + e
        sol = identify.solve(identify.Problem(
            names=["c", "s"], start={"c": 0.0, "s": 0.0}, fixed={}, residual=lambda v, y=y: v["c"] + v["s"] * x - y,
            segments=lambda: [n], scale={"c": 1.0, "s": 1.0}, signed=("c", "s")))
        assert sol.lags > 10, seed
        est = sol.estimates["c"]
        covered += est.low <= 2.0 <= est.high
    assert covered >= 20  # 24 (the slow error's share: a Bartlett window's known shortfall), 10 before
    e = ar1(n, -0.8, np.random.default_rng(0))
    jac = np.stack([np.ones(n), x], axis=1)
    white = identify.newey_west_covariance(jac, e, [n], 0)
    assert identify.correlation_lags(e, [n]) > 1
    np.testing.assert_allclose(identify.newey_west_covariance(jac, e, [n], identify.correlation_lags(e, [n])), white,
                               rtol=1e-9, atol=1e-15)


def test_the_robust_losss_interval_is_the_m_estimators() -> None:
    """A line under Gaussian noise 3 times the soft-L1 loss's scale (the synthetic rig's 19 mA
    of current noise against its 6 mA scale): the intercept's standard error is Huber's
    ``sqrt(E[psi^2]) / E[psi']`` times the least-squares one; the bread of the weights held
    fixed, ``E[w]`` for ``E[psi']``, gave half of it (95 % intervals held the truth in 67-72 %
    of draws). And the 95 % threshold of the reweighted sum of squares is where its profile
    reaches the interval's end."""
    from maglev_gym.calibration import identify

    n, sigma, f = 4000, 3.0, 1.0
    x = np.linspace(0.0, 1.0, n)
    y = 1.0 + 2.0 * x + sigma * np.random.default_rng(0).normal(size=n)
    problem = identify.Problem(names=["c", "s"], start={"c": 0.0, "s": 0.0}, fixed={},
                               residual=lambda v: v["c"] + v["s"] * x - y, segments=lambda: [n],
                               scale={"c": 1.0, "s": 1.0}, signed=("c", "s"), loss="soft_l1", f_scale=f)
    sol = identify.solve(problem, profile=True)
    e = sigma * np.random.default_rng(1).normal(size=400_000)  # the expectations over the noise
    psi, dpsi = e / np.sqrt(1.0 + (e / f) ** 2), (1.0 + (e / f) ** 2) ** -1.5
    X = np.stack([np.ones(n), x], axis=1)
    huber = np.sqrt(np.mean(psi ** 2) / np.mean(dpsi) ** 2 * np.linalg.inv(X.T @ X)[0, 0])
    assert sol.estimates["c"].std == pytest.approx(huber, rel=0.1)
    pts = [pt["values"]["c"] for pt in sol.weak["profile"] if pt["inside"]]
    half = 0.5 * (max(pts) - min(pts))
    assert half == pytest.approx(identify.Z95 * sol.estimates["c"].std, rel=0.1)


def test_the_force_law_is_not_biased_by_the_current_noise() -> None:
    """Held currents on a hyperbolic law with the UAQ rig's current noise (19 mA on about
    0.45 A): the relative error with the noisy logged current in its denominator biased the
    held current low by 2 (e / i)^2 and L0 high by 0.9 %, 6 standard errors (no 95 % interval
    of 30 synthetic fits held it); the law's own held current as the denominator is unbiased."""
    from maglev_gym.calibration import fit as F

    law = physics.HyperbolicInductance(L1=0.07, L0=0.035, a=0.005)
    p = synthetic_params()
    rng = np.random.default_rng(0)
    z = rng.uniform(0.003, 0.008, 20000)
    i_true = np.asarray(calibration.simulate.held_current(p, z), dtype=float)
    n = z.size
    log = RigLog("held", np.arange(n) * 0.01, z, i_true + rng.normal(0.0, 0.019, n), np.linspace(2.0, 8.0, n))
    opts = FitOptions(law="hyperbolic", mass=0.018, fixed={"L1": law.L1}, command_range=COMMAND_RANGE, travel=0.02,
                      profile=False)
    plants = F._Plants(opts, COMMAND_RANGE, 0.02, 0.005)
    lf = F.LogFit(log=log, gap=z, velocity=np.zeros(n), duty=log.command / 10.0, quasi=np.ones(n, bool),
                  acceleration=np.zeros(n))
    est = F._force_fit(opts, plants, [lf]).estimates
    assert abs(est["L0"].value - law.L0) <= 2.5 * est["L0"].std, est["L0"]
    assert abs(est["a"].value - law.a) <= 2.5 * est["a"].std, est["a"]


def test_a_parameter_the_residual_ignores_is_not_identifiable() -> None:
    """A parameter the residual does not depend on (a zero Jacobian column) had a zero
    variance from pinv and was reported "fitted" with the interval [v, v]."""
    from maglev_gym.calibration import identify

    x = np.linspace(0.0, 1.0, 60)
    y = 2.0 * x + 0.01 * np.sin(37.0 * np.arange(60))
    sol = identify.solve(identify.Problem(
        names=["a", "b"], start={"a": 1.0, "b": 1.0}, fixed={}, residual=lambda v: v["a"] * x - y,
        segments=lambda: [60], scale={"a": 1.0, "b": 1.0}))
    assert sol.estimates["a"].status == "fitted"
    ignored = sol.estimates["b"]
    assert ignored.status == "not identifiable" and "low" not in ignored.as_dict()


def test_the_covariance_does_not_depend_on_the_parameters_units() -> None:
    """Parameters in units 1e4 apart (henries beside volts): ``pinv(J^T J)``'s cut-off, relative
    to its largest singular value, dropped a determined direction of two nearly collinear
    columns (variances off by 100 %); in unit columns a change of units scales the covariance
    exactly. A column the residual ignores keeps a zero variance."""
    from maglev_gym.calibration import identify

    rng = np.random.default_rng(0)
    jac = rng.normal(size=(2000, 3))
    jac[:, 2] = 0.999 * jac[:, 0] + 0.05 * jac[:, 2]
    residual = rng.normal(size=2000)
    for lags in (0, 5):
        cov = identify.newey_west_covariance(jac, residual, [1000, 1000], lags)
        for size in (1e2, 1e4, 1e6):
            units = np.array([size, 1.0, 1.0 / size])
            rescaled = identify.newey_west_covariance(jac * units, residual, [1000, 1000], lags) * np.outer(units, units)
            np.testing.assert_allclose(rescaled, cov, rtol=1e-9)
    jac[:, 1] = 0.0
    cov = identify.newey_west_covariance(jac, residual, [2000], 3)
    assert np.all(np.isfinite(cov)) and cov[1, 1] == 0.0 and cov[0, 0] > 0.0


def test_a_separator_ending_every_data_row_adds_no_column(tmp_path: Path) -> None:
    """Data rows that end in their separator (``0.01,0.005,0.4,6.0,``) have 4 columns, not 5: a
    header written without the trailing separator, or one in a comment line, still names them."""
    rows = "".join(f"{0.01 * k:.2f},0.005,0.4,{6 + 0.1 * k:.1f},\n" for k in range(30))
    cols = {"t": "t", "gap": "gap", "current": "current", "command": "command"}
    for name, head in (("plain.csv", "t,gap,current,command\n"), ("comment.csv", "# t gap current command\n")):
        path = tmp_path / name
        path.write_text(head + rows)
        log = read_log(path, cols)
        np.testing.assert_allclose(log.command, 6 + 0.1 * np.arange(30))
    with pytest.raises(LogError, match=r"column 5 for 'command' does not exist: the file has 4 columns"):
        read_log(tmp_path / "plain.csv", {"t": 1, "gap": 2, "current": 3, "command": 5})


def test_a_preset_file_is_one_plant_written_to_a_yaml_file_with_a_two_value_command_range(tmp_path: Path) -> None:
    """write_preset_file refuses a batch of plants, a folder in the file's place, and a drive
    whose command range is not [lo, hi] (three values), each with its own message."""
    p = synthetic_params()
    (tmp_path / "folder.yaml").mkdir()
    with pytest.raises(ValueError, match=r"is a directory, not a preset file"):
        write_preset_file(tmp_path / "folder.yaml", p)
    batch = p.replace(m=np.array([0.018, 0.019]))
    with pytest.raises(ValueError, match="a preset file holds one plant, not a batch"):
        write_preset_file(tmp_path / "batch.yaml", batch)
    drive = {"gain": 0.55, "offset": -1.5, "command_range": [0.0, 5.0, 10.0], "knee": 1.0}
    with pytest.raises(ValueError, match=r"drive.command_range must be \[lo, hi\], got \[0.0, 5.0, 10.0\]"):
        write_preset_file(tmp_path / "rig.yaml", p, drive=drive)
    assert sorted(f.name for f in tmp_path.iterdir()) == ["folder.yaml"]


def test_the_documented_uaq_calibration_reproduces_the_shipped_rig_and_meets_the_nrmse_target(tmp_path: Path) -> None:
    """The README's command on the three shared recordings writes the shipped ``rig.yaml``
    and its report; the README's cross-validation table is this run's."""
    logs = sorted(str(p) for p in (ROOT / "data" / "uaq-levitador").glob("*.txt.gz"))
    assert len(logs) == 3
    out, report = tmp_path / "rig.yaml", tmp_path / "report"
    assert cli.main([*logs, "--columns", "t=t,gap=y,current=i,command=u,reference=yd", "--encoding", "latin-1",
                     "--law", "hyperbolic", "--mass", "0.018", "--fix", "a=0.0052", "--out", str(out),
                     "--report", str(report)]) == 0
    assert (report / "report.md").is_file() and (report / "held_current.png").is_file()
    mine, shipped = read_preset_file(out), read_preset_file(ROOT / "data" / "uaq-levitador" / "rig.yaml")
    for field in ("m", "R", "E", "u_offset", "u_knee"):
        assert float(getattr(mine.params, field)) == pytest.approx(float(getattr(shipped.params, field)), rel=1e-6), field
    for field in ("L0", "L1", "a"):
        assert getattr(mine.params.magnetics, field) == pytest.approx(getattr(shipped.params.magnetics, field), rel=1e-6)
    cv = mine.fit["cross_validation"]
    assert len(cv) == 3
    for name, m in cv.items():
        assert m["nrmse"] <= 0.12, name  # the target, on each recording the fit has not seen
        assert m["nrmse"] < m["persistence_nrmse"], name
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for key, label in (("constante", "constant"), ("escalon", "step"), ("senoidal", "sine")):
        (m,) = [v for k, v in cv.items() if key in k]
        assert f"| {label} | {m['nrmse']:.3f} " in readme, label  # the README's table is this run's


def test_a_bipolar_drives_negative_command_range_is_read(tmp_path: Path, capsys) -> None:
    """``--command-range -60,60`` (a bipolar drive's volts) is the option's value, not an
    unknown option: argparse stopped with 'expected one argument' before any log was read."""
    missing = tmp_path / "none.csv"
    with pytest.raises(SystemExit) as err:
        cli.main([str(missing), "--columns", "t=1,gap=2,current=3,command=4", "--mass", "0.8",
                  "--command-range", "-60,60", "--out", str(tmp_path / "rig.yaml")])
    assert err.value.code == 2
    text = capsys.readouterr().err
    assert "expected one argument" not in text and "does not exist" in text
    assert cli.parser().parse_args(cli._signed_values(["--command-range", "-60,60", "--out", "r.yaml"])).command_range == (-60.0, 60.0)
    # a value written without the digit before its point (-.5,.5) is the option's too
    assert cli.parser().parse_args(cli._signed_values(["--command-range", "-.5,.5", "--out", "r.yaml"])).command_range == (-0.5, 0.5)


def test_the_env_reference_range_keeps_off_the_stops() -> None:
    """Logged references reaching the default travel (the largest logged gap) are kept one
    stop margin inside it in the preset's env: a reference at the end of travel had the env's
    LQR ball hit the stop (an INTECO-like log, references up to 11.7 mm, travel 11.73 mm)."""
    from types import SimpleNamespace

    from maglev_gym.calibration.fit import _env_section

    p = synthetic_params().replace(z_max=0.0117, z_nominal=0.008)
    t = 0.001 * np.arange(100)
    ref = np.select([t < 0.03, t < 0.06], [0.0069, 0.0090], 0.0116)
    fits = [SimpleNamespace(log=_flat_log(t, reference=ref), reference=ref, gap=np.full(t.size, 0.008), quasi=np.ones(t.size, bool))]
    sensor = {"gap": {"noise_std": float("nan")}, "current": {"noise_std": float("nan")}}
    env = _env_section(p, fits, 0, 0.001, sensor, 0.1 * p.z_max)
    lo, hi = env["reference"]["range"]
    assert (lo, hi) == pytest.approx((0.0069, 0.0090))  # the 11.6 mm reference lies within 1.17 mm of the stop


def test_a_note_on_references_at_a_stop_says_what_the_env_range_is(synthetic: dict) -> None:
    """References all within the stop margin (18.5-19.9 mm of a 20 mm travel) cannot be kept off
    the stops: the env's range is theirs, and the note says so, not that it keeps off them."""
    lg = synthetic["logs"][0]
    at_stop = dataclasses.replace(lg, reference=np.linspace(0.0185, 0.0199, lg.samples))
    res = calibration.calibrate([at_stop], dataclasses.replace(synthetic["options"], profile=False))
    assert res.env["reference"]["range"] == [0.0185, 0.0199]
    (note,) = [n for n in res.notes if n.startswith("the logged references span")]
    assert "keeps off the stops" not in note and "none lies that margin off the stops" in note, note
    near_top = dataclasses.replace(lg, reference=np.linspace(0.004, 0.019996, lg.samples))
    res = calibration.calibrate([near_top], dataclasses.replace(synthetic["options"], profile=False))
    (note,) = [n for n in res.notes if n.startswith("the logged references span")]
    assert "keeps off the stops by that margin: [0.004, 0.0179] m" in note, note


def test_the_imposed_velocity_follows_a_step_transient() -> None:
    """The velocity the electrical fit imposes (its back-EMF) follows a 20 ms transient sampled
    at 1 kHz to 2 % RMS: the quadratic 0.05 s filter before lagged and flattened it (17 % RMS,
    34 % at the peak), which scaled L1, R and the gain up together by 9 % on a noise-free log."""
    from maglev_gym.calibration.signals import gap_velocity

    t, tau = 0.001 * np.arange(1000), 0.02
    s = np.clip((t - 0.3) / tau, 0.0, None)
    gap = 0.008 + 0.002 * (1.0 - np.exp(-s) * (1.0 + s))  # a critically damped 2 mm step
    true = 0.002 * s * np.exp(-s) / tau
    log = RigLog(name="step", t=t, gap=gap, current=np.full(t.size, 0.4), command=np.full(t.size, 6.0))
    error = gap_velocity(log) - true
    assert np.sqrt(np.mean(error**2)) <= 0.025 * np.sqrt(np.mean(true[true > 0] ** 2))
    assert np.abs(error).max() <= 0.12 * true.max()


def test_a_coarse_logs_velocity_filter_spans_seven_samples() -> None:
    """At 200 Hz the 0.02 s window is 4 samples: the quartic filter takes 7, never 5 (a quartic
    through 5 samples passes through each, so the velocity would be the quantised gap's noise
    differentiated, unsmoothed)."""
    from scipy.signal import savgol_filter

    from maglev_gym.calibration.signals import gap_velocity

    t = 0.005 * np.arange(200)
    gap = 0.008 + 1e-5 * np.random.default_rng(3).standard_normal(t.size)
    log = RigLog(name="coarse", t=t, gap=gap, current=np.full(t.size, 0.4), command=np.full(t.size, 6.0))
    want = savgol_filter(gap, 7, 4, deriv=1, delta=0.005, mode="interp")
    np.testing.assert_allclose(gap_velocity(log), want, rtol=1e-12, atol=1e-12)


def test_the_docs_excerpt_of_the_rig_preset_file_is_the_committed_file():
    """docs/calibration.md's excerpt of data/uaq-levitador/rig.yaml had a stale E (4.8274, not
    gain * 9.86 = 4.8555) and a drive knee (0.8416) unlike its own plant's u_knee (0.8461)."""
    import re

    import yaml

    root = Path(__file__).resolve().parents[1]
    rig = yaml.safe_load((root / "data" / "uaq-levitador" / "rig.yaml").read_text(encoding="utf-8"))
    text = (root / "docs" / "calibration.md").read_text(encoding="utf-8")
    excerpt = text[text.index("## The preset file"):text.index("**Writing one by hand**")]
    block = yaml.safe_load(re.search(r"```yaml\n(.*?)```", excerpt, re.S).group(1).replace(": ...", ": null"))
    for key in ("m", "R", "E", "u_offset", "u_knee", "z_max", "z_nominal"):
        assert block["plant"][key] == pytest.approx(rig["plant"][key], rel=1e-3), key
    for key in ("gain", "offset", "knee"):
        assert block["drive"][key] == pytest.approx(rig["drive"][key], rel=1e-3), key
    assert block["drive"]["command_range"] == rig["drive"]["command_range"]


def test_the_docs_quote_the_velocity_window_default_and_the_rig_files_delay_costs():
    """docs/calibration.md's option list gave the imposed velocity's window as 0.05 s after the
    default became 0.02 s, and its UAQ table the delay's cost at 1 sample as 0.0118 after the
    refit's 0.01167 (rig.yaml's note)."""
    import re

    import yaml

    from maglev_gym.calibration.fit import FitOptions

    root = Path(__file__).resolve().parents[1]
    text = (root / "docs" / "calibration.md").read_text(encoding="utf-8")
    options = text[text.index("Options: `--drive"):text.index("## Logs")]
    assert f"the electrical fit imposes, {FitOptions.velocity_window:g} s)" in options
    rig = yaml.safe_load((root / "data" / "uaq-levitador" / "rig.yaml").read_text(encoding="utf-8"))
    note = rig["fit"]["parameters"]["delay_samples"]["note"]
    costs = {int(k): float(v) for k, v in re.findall(r"(\d+): ([0-9.eE+-]+)[,;]", note)}
    row = next(line for line in text.splitlines() if line.startswith("| delay |"))
    assert f"cost {costs[0]:.4f} vs {costs[1]:.4f}" in row, (row, costs)


_COLS = {"t": "t", "gap": "gap", "current": "current", "command": "command"}
_ROWS = [(f"{0.01 * k:.2f}", f"{0.005 + 1e-5 * k:.5f}", f"{0.4 + 0.01 * k:.3f}", f"{6 + 0.1 * k:.1f}") for k in range(30)]


def test_a_mapped_name_that_two_header_columns_carry_is_refused(tmp_path: Path) -> None:
    """``current`` twice in the header (a logger's raw and filtered current): the name does not
    say which column, so it is an error naming both positions, never the first one taken."""
    path = tmp_path / "dup.csv"
    path.write_text("t,gap,current,current,command\n" + "".join(f"{t},{g},{2 * float(i)},{i},{u}\n" for t, g, i, u in _ROWS))
    with pytest.raises(LogError, match=r"dup.csv.*'current' \(for 'current'\) names columns 3 and 4.*give its position"):
        read_log(path, _COLS)
    log = read_log(path, {**_COLS, "current": 4})  # a position picks one
    np.testing.assert_allclose(log.current, 0.4 + 0.01 * np.arange(30))
    read_log(path, {"t": "t", "gap": "gap", "current": 3, "command": "command"})  # an unmapped duplicate is no matter


def test_a_thousands_separator_among_decimal_points_is_refused(tmp_path: Path) -> None:
    """A US spreadsheet's tab file, the current in mA with a thousands separator (``1,350``)
    beside decimal points: read as a decimal comma it is 1.35 mA, a thousand times too small."""
    path = tmp_path / "us.txt"
    path.write_text("t\tgap\tcurrent\tcommand\n" + "".join(f"{t}\t{g}\t{1000 * float(i) + 350:,.0f}\t{u}\n" for t, g, i, u in _ROWS))
    with pytest.raises(LogError, match=r"us.txt' line 27: current \(column 3\) is '1,000' where the other values have decimal points: a thousands separator"):
        read_log(path, _COLS, units={"current": "mA"})


def test_a_thousands_separator_among_exponents_and_leading_points_is_refused(tmp_path: Path) -> None:
    """The decimal points the thousands check looks for include a number without a digit before
    the point (``.005``) and one with an exponent (``1.5e-3``): a logger's scientific notation
    beside ``1,350`` mA is refused as the plain decimals are, not read as 1.35 mA."""
    path = tmp_path / "sci.txt"
    path.write_text("t\tgap\tcurrent\tcommand\n" + "".join(
        f"{float(t):.3e}\t{g.lstrip('0')}\t{1000 * float(i) + 350:,.0f}\t{float(u):.2e}\n" for t, g, i, u in _ROWS))
    with pytest.raises(LogError, match=r"sci.txt' line 27: current \(column 3\) is '1,000' where the other values have decimal points"):
        read_log(path, _COLS, units={"current": "mA"})


def test_a_gzip_log_reads_whatever_its_name_says(tmp_path: Path) -> None:
    """gzip data is known by its magic bytes: a ``.csv`` that is gzip, a ``.CSV.GZ`` and a
    plain text ``.gz`` all read as the plain log."""
    text = "t,gap,current,command\n" + "".join(",".join(r) + "\n" for r in _ROWS)
    (tmp_path / "plain.csv").write_text(text)
    want = read_log(tmp_path / "plain.csv", _COLS)
    for name, data in (("a.csv", gzip.compress(text.encode())), ("b.CSV.GZ", gzip.compress(text.encode())),
                       ("c.csv.gz", text.encode())):
        (tmp_path / name).write_bytes(data)
        got = read_log(tmp_path / name, _COLS, encoding="latin-1")
        np.testing.assert_array_equal(got.current, want.current)


def test_spreadsheet_quirks_read_or_say_what_to_do(tmp_path: Path) -> None:
    """Excel's rows of bare separators, a UTF-8 BOM read as latin-1 and Excel's UTF-16 "Unicode
    text" read as the plain log; a header repeated mid-file (logs concatenated) and a name of
    another case are errors that say so."""
    text = "t;gap;current;command\n" + "".join(";".join(v.replace(".", ",") for v in r) + "\n" for r in _ROWS)
    cases = {"empty_rows.csv": (text + ";;;\n;;;\n").encode(), "bom.csv": ("\ufeff" + text).encode(),
             "utf16.txt": ("\ufeff" + text.replace(";", "\t").replace("\n", "\r\n")).encode("utf-16-le"),
             "utf32.txt": ("\ufeff" + text).encode("utf-32-le")}  # its mark begins with UTF-16 LE's
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        log = read_log(tmp_path / name, _COLS, encoding="latin-1")
        np.testing.assert_allclose(log.current, 0.4 + 0.01 * np.arange(30))
    lines = text.splitlines(True)
    (tmp_path / "twice.csv").write_text("".join(lines[:16] + lines[:1] + lines[16:]))
    with pytest.raises(LogError, match=r"twice.csv' line 17: the header repeats \(two logs concatenated.*split the file"):
        read_log(tmp_path / "twice.csv", _COLS)
    (tmp_path / "upper.csv").write_text(text.replace("t;gap", "T;gap", 1))
    with pytest.raises(LogError, match=r"no column 't' \(for 't'\).*did you mean 'T'\? names match exactly"):
        read_log(tmp_path / "upper.csv", _COLS)


def test_a_column_mapped_to_two_fields_is_refused(tmp_path: Path) -> None:
    """gap and current read from one column (by name or by position) is a slip of the mapping,
    not a log: refused naming both fields and the column, where it used to load (a gap as the
    current, plausible amperes) and fit."""
    (tmp_path / "log.csv").write_text("t,gap,current,command\n" + "".join(",".join(r) + "\n" for r in _ROWS))
    for current in ("gap", 2):
        with pytest.raises(LogError, match=r"log.csv': gap and current both map column 2 \('gap'\); each field reads its own"):
            read_log(tmp_path / "log.csv", {**_COLS, "current": current})


def test_metadata_lines_before_the_header_are_skipped_or_named(tmp_path: Path) -> None:
    """A logger's text lines above the header (no comment prefix) are named with what to do;
    ``skip_lines`` skips them (line numbers stay the file's) and the log reads as the plain one."""
    text = "Rig: bench 3\nDate: 2025-01-01\nt,gap,current,command\n" + "".join(",".join(r) + "\n" for r in _ROWS)
    (tmp_path / "meta.csv").write_text(text)
    with pytest.raises(LogError, match=r"line 1: the header has 3 names .*text before the header .*--skip-lines N"):
        read_log(tmp_path / "meta.csv", _COLS)
    log = read_log(tmp_path / "meta.csv", _COLS, skip_lines=2)
    np.testing.assert_allclose(log.current, 0.4 + 0.01 * np.arange(30))
    with pytest.raises(LogError, match=r"line 10: current \(column 3\) is 'x'"):
        (tmp_path / "bad.csv").write_text(text.replace(",0.460,", ",x,"))
        read_log(tmp_path / "bad.csv", _COLS, skip_lines=2)
    with pytest.raises(LogError, match=r"holds no data rows after its first 40 lines"):
        read_log(tmp_path / "meta.csv", _COLS, skip_lines=40)
    for bad in (-1, 1.5, True):
        with pytest.raises(LogError, match=r"skip_lines must be a whole number of lines >= 0"):
            read_log(tmp_path / "meta.csv", _COLS, skip_lines=bad)


def test_a_sample_count_reads_with_its_rate_not_as_milliseconds(tmp_path: Path) -> None:
    """A logger that counts samples (0, 1, 2, ...) read as seconds is named as possibly a sample
    number (units t=ms alone, which the message used to suggest, reads it as 1 kHz and fits a
    plant ten times off); with ``sample_rate`` the count, or the row when no t is mapped, is timed."""
    rows = "".join(f"{k},{g},{i},{c}\n" for k, (_, g, i, c) in enumerate(_ROWS))
    (tmp_path / "n.csv").write_text("n,gap,current,command\n" + rows)
    cols = {**_COLS, "t": "n"}
    with pytest.raises(LogError, match=r"interval is 1 s.*units t=ms; a sample number\? its rate: .*--sample-rate HZ"):
        read_log(tmp_path / "n.csv", cols)
    for columns in (cols, {k: v for k, v in cols.items() if k != "t"}):
        log = read_log(tmp_path / "n.csv", columns, sample_rate=100)
        np.testing.assert_allclose(log.t, 0.01 * np.arange(30))
    with pytest.raises(LogError, match=r"units: t=ms and a sample rate \(100 Hz\) both give the time"):
        read_log(tmp_path / "n.csv", cols, units={"t": "ms"}, sample_rate=100)
    for bad in (0, -100.0, float("nan"), "100"):
        with pytest.raises(LogError, match=r"sample_rate must be a positive number of samples per second \[Hz\]"):
            read_log(tmp_path / "n.csv", cols, sample_rate=bad)
    with pytest.raises(LogError, match=r"must name the column of \['t'\] .*t too, or a sample rate"):
        read_log(tmp_path / "n.csv", {k: v for k, v in cols.items() if k != "t"})


def test_a_sample_rate_no_rig_logs_at_is_named_not_sent_to_a_time_unit(tmp_path: Path) -> None:
    """A rate given in kHz (5 for 5 kHz) or far too high times the samples 0.2 s or 0.5 us
    apart: the error names the rate, where it used to suggest ``units t=ms``, which is refused
    beside a rate. A complex rate is refused, not cast to its real part."""
    rows = "".join(f"{k},{g},{i},{c}\n" for k, (_, g, i, c) in enumerate(_ROWS))
    (tmp_path / "n.csv").write_text("n,gap,current,command\n" + rows)
    cols = {**_COLS, "t": "n"}
    for rate, interval in ((5, "0.2"), (2e6, "5e-07")):
        for columns in (cols, {k: v for k, v in cols.items() if k != "t"}):
            expected = f"sample_rate={rate:g} Hz gives a median sample interval of {interval} s; a rig's log samples every "
            with pytest.raises(LogError, match=re.escape(expected + "1e-06-0.1 s, at 10-1e+06 Hz (is the rate in kHz? give it in Hz)")):
                read_log(tmp_path / "n.csv", columns, sample_rate=rate)
    with pytest.raises(LogError, match=r"sample_rate must be a positive number of samples per second \[Hz\]"):
        read_log(tmp_path / "n.csv", cols, sample_rate=np.complex128(100))


def test_logs_in_a_european_or_a_lab_loggers_format_calibrate_as_the_plain_one(tmp_path: Path, capsys) -> None:
    """The command line with --skip-lines, --sample-rate and --units given twice (merged, as
    --fix is; a field given twice is refused, where the last --units used to replace the first
    silently) reads the lab's log as the plain one."""
    plain = "t,gap,current,command\n" + "".join(",".join(r) + "\n" for r in _ROWS)
    lab = ("Logger v2\nn;gap [mm];i [mA];duty [%]\n"
           + "".join(f"{k};{1e3 * float(g):.2f};{1e3 * float(i):.0f};{float(c):.1f}\n".replace(".", ",")
                     for k, (_, g, i, c) in enumerate(_ROWS)))
    (tmp_path / "plain.csv").write_text(plain)
    (tmp_path / "lab.csv").write_bytes(b"\xef\xbb\xbf" + lab.replace("\n", "\r\n").encode())
    seen = {}

    def fake_calibrate(logs, options, say):  # the logs as the fit would get them
        seen[logs[0].name] = logs[0]
        raise NotIdentifiable("stop here")

    mp = pytest.MonkeyPatch()
    mp.setattr(cli, "calibrate", fake_calibrate)
    try:
        base = ["--mass", "0.018", "--out", str(tmp_path / "x.yaml")]
        assert cli.main([str(tmp_path / "plain.csv"), "--columns", "t=t,gap=gap,current=current,command=command", *base]) == 3
        assert cli.main([str(tmp_path / "lab.csv"), "--skip-lines", "1", "--sample-rate", "100",
                         "--columns", "gap=gap [mm],current=i [mA]", "--columns", "command=duty [%]",
                         "--units", "gap=mm", "--units", "current=mA", *base]) == 3
        with pytest.raises(SystemExit) as exc:
            cli.main([str(tmp_path / "plain.csv"), "--columns", "t=t,gap=gap,current=current,command=command",
                      "--units", "current=mA", "--units", "current=A", *base])
    finally:
        mp.undo()
    assert exc.value.code == 2 and "--units: 'current' is given twice ('mA' and 'A')" in capsys.readouterr().err
    for key in ("t", "gap", "current", "command"):
        np.testing.assert_allclose(getattr(seen["lab"], key), getattr(seen["plain"], key), rtol=1e-9, atol=1e-12)


def test_a_knee_loose_with_the_electrical_scale_is_not_called_a_drive_without_a_knee() -> None:
    """The UAQ rig's first 5 s (each recording cut there): L1 and the knee (1.107 V, 95 %
    [0.747, 1.86], well off 0) are loose along the electrical scale, which moves L1, R, gain,
    offset and knee together. The advice is to fix one of that scale, not that the logs show no
    knee (--drive affine, whose fit these logs do not identify either); a knee that is loose on
    its own (the weakest direction mostly the knee) still gets that advice."""
    from maglev_gym.calibration.fit import _not_identifiable_message
    from maglev_gym.calibration.identify import Estimate

    opts = FitOptions(law="hyperbolic", mass=0.018, fixed={"a": 0.0052})
    bad = [Estimate("L1", 0.06372, "H", "not identifiable", 0.03869, 0.1149, 0.019),
           Estimate("knee", 1.107, "V", "not identifiable", 0.7467, 1.86, 0.28)]
    scale = {"direction": {"L1": 0.51, "R": 0.43, "gain": 0.43, "offset": 0.43, "knee": 0.44}}
    text = _not_identifiable_message(bad, scale, opts)
    assert "--drive affine" not in text and "no knee" not in text
    assert "--fix NAME=VALUE" in text and "trade off along" in text
    knee_only = {"direction": {"L1": 0.01, "R": -0.02, "gain": 0.03, "offset": 0.05, "knee": 0.99}}
    text = _not_identifiable_message(bad[1:], knee_only, opts)
    assert "--drive affine" in text and "--fix NAME=VALUE" not in text
    # a knee loose with the scale and nothing else flagged: the scale's advice, not none
    text = _not_identifiable_message(bad[1:], scale, opts)
    assert "--fix NAME=VALUE" in text and "--drive affine" not in text


def test_a_recording_name_holding_a_bar_stays_in_its_markdown_cell() -> None:
    """A recording's name is the user's (its file name): a '|' in it split its row of the
    report's tables into more cells than the header has (the leaderboard escapes it)."""
    from maglev_gym.calibration.report import cv_table

    metrics = {"nrmse": 0.1, "persistence_nrmse": 0.5, "held_median_error": 0.01, "held_bias": 0.0,
               "held_sim_median_error": 0.01, "held_sim_bias": 0.0}
    header, _, row = cv_table([{"log": "rig|a", "metrics": metrics}])
    cells = lambda ln: len(ln.replace("\\|", "").split("|"))  # noqa: E731
    assert cells(row) == cells(header) and row.startswith("| rig\\|a |"), row


def test_a_recording_name_shows_as_itself_in_the_report_and_its_plot_links_resolve() -> None:
    """A recording's file name is the user's: ``*x*`` showed as an italic ``x`` in the report's
    tables, and its plot (``current_<name>.png``) was linked as ``![n](current_step 'e' #1.png)``,
    which no Markdown reads as an image (a space ends a link; a ``#`` starts its fragment)."""
    import re
    import urllib.parse

    from maglev_gym.outputs import markdown_cell, markdown_image

    assert markdown_cell("const *x* [1] a_b _c_") == "const \\*x\\* \\[1\\] a_b \\_c\\_"
    assert markdown_cell("ppo/MagLev-v0_1 (seed 0)") == "ppo/MagLev-v0_1 (seed 0)"
    name = "current_step 'é' #1 (copy) [a]|b.png"
    image = markdown_image(name)
    link = re.fullmatch(r"!\[(.*)\]\((\S+)\)", image)
    assert link is not None, image  # one link target without spaces
    assert urllib.parse.unquote(link[2]) == name and "#" not in link[2]


def test_a_labview_measurement_file_reads_below_its_header_block(tmp_path: Path) -> None:
    """A LabVIEW ``.lvm``: tab-separated rows that each end in a tab (its ``Comment`` column,
    empty but in a few rows), under a metadata block. The error without ``skip_lines`` names the
    line of the header and the option; with it, the file reads as the plain log (the empty
    column used to make the data rows one value short of the header: an error no option cured)."""
    block = ("LabVIEW Measurement\t\nWriter_Version\t2\nSeparator\tTab\nDecimal_Separator\t.\n***End_of_Header***\t\n\t\n"
             "Channels\t3\t\t\t\nSamples\t30\t30\t30\t\n***End_of_Header***\t\t\t\t\n")
    rows = "".join("\t".join(r) + ("\tpump on\n" if k == 3 else "\t\n") for k, r in enumerate(_ROWS))
    cols = {**_COLS, "t": "X_Value"}
    for name, head in (("a.lvm", "X_Value\tgap\tcurrent\tcommand\tComment\n"), ("b.lvm", "X_Value\tgap\tcurrent\tcommand\tComment\t\n")):
        (tmp_path / name).write_text(block + head + rows)
        with pytest.raises(LogError, match=r"has no column 'X_Value' \(for 't'\).*line 10 names 'X_Value'.*skip_lines=9, --skip-lines 9"):
            read_log(tmp_path / name, cols)
        log = read_log(tmp_path / name, cols, skip_lines=9)
        np.testing.assert_allclose(log.current, 0.4 + 0.01 * np.arange(30))
        with pytest.raises(LogError, match=r"line 11: command \(column 5\) is '', not a number"):
            read_log(tmp_path / name, {**cols, "command": 5}, skip_lines=9)  # the empty column is one, and empty


def test_separators_a_spreadsheet_adds_or_a_pandas_index_leaves_read_as_the_plain_log(tmp_path: Path) -> None:
    """Excel's ``,,,`` ending data rows under a header without them (more than the one trailing
    separator that was dropped: they read as empty columns the header lacked), a headerless
    file of such rows, and pandas' tab file whose index column has no name (its header line
    starts with a tab, which was stripped with the line's blanks)."""
    want = 0.4 + 0.01 * np.arange(30)
    (tmp_path / "excel.csv").write_text("t,gap,current,command\n" + "".join(",".join(r) + ",,,\n" for r in _ROWS))
    (tmp_path / "bare.csv").write_text("".join(",".join(r) + ",,,\n" for r in _ROWS))
    (tmp_path / "pandas.tsv").write_text("\tt\tgap\tcurrent\tcommand\n" + "".join(f"{k}\t" + "\t".join(r) + "\n" for k, r in enumerate(_ROWS)))
    np.testing.assert_allclose(read_log(tmp_path / "excel.csv", _COLS).current, want)
    np.testing.assert_allclose(read_log(tmp_path / "bare.csv", {"t": 1, "gap": 2, "current": 3, "command": 4}).current, want)
    with pytest.raises(LogError, match=r"column 5 for 'command' does not exist: the file has 4 columns"):
        read_log(tmp_path / "bare.csv", {"t": 1, "gap": 2, "current": 3, "command": 5})
    np.testing.assert_allclose(read_log(tmp_path / "pandas.tsv", _COLS).current, want)
    # a row whose mapped value is missing is still one, and a short row too
    (tmp_path / "short.csv").write_text("t,gap,current,command\n" + "".join(",".join(r[:3] if k == 7 else r) + ",,,\n" for k, r in enumerate(_ROWS)))
    with pytest.raises(LogError, match=r"line 9: command \(column 4\) is '', not a number"):
        read_log(tmp_path / "short.csv", _COLS)
    (tmp_path / "short.csv").write_text("t,gap,current,command\n" + "".join(",".join(r[:3] if k == 7 else r) + "\n" for k, r in enumerate(_ROWS)))
    with pytest.raises(LogError, match=r"line 9: 3 values, the first data row has 4"):
        read_log(tmp_path / "short.csv", _COLS)


def test_a_header_of_names_with_blanks_over_blank_separated_data_says_what_to_do(tmp_path: Path) -> None:
    """``t [s] gap [m] ...`` over blank-separated numbers cannot be split into its names: the
    error says to skip the header and give positions, and those read the file."""
    (tmp_path / "log.txt").write_text("t [s] gap [m] i [A] u [V]\n" + "".join(" ".join(r) + "\n" for r in _ROWS))
    with pytest.raises(LogError, match=r"line 1: the header has 8 names .*skip the header \(skip_lines=1, --skip-lines 1\) "
                                       r"and give the columns' positions 1-4"):
        read_log(tmp_path / "log.txt", {"t": "t [s]", "gap": "gap [m]", "current": "i [A]", "command": "u [V]"})
    log = read_log(tmp_path / "log.txt", {"t": 1, "gap": 2, "current": 3, "command": 4}, skip_lines=1)
    np.testing.assert_allclose(log.current, 0.4 + 0.01 * np.arange(30))


def test_decimal_commas_beside_thousands_points_name_both(tmp_path: Path) -> None:
    """A European export whose milliseconds have thousands points (``1.000``) and whose gaps
    have decimal commas: the message names the point as a possible thousands separator too (it
    called the decimal comma one, and showed no point)."""
    path = tmp_path / "eu.csv"
    path.write_text("t;gap;current;command\n" + "".join(
        f"{50 * k:,}".replace(",", ".") + ";" + ";".join(v.replace(".", ",") for v in r[1:]) + "\n" for k, r in enumerate(_ROWS)))
    with pytest.raises(LogError, match=r"eu.csv' line 2: gap \(column 2\) is '0,00500' where the other values have decimal "
                                       r"points: a thousands separator\? \(or, with decimal commas, the point of t's '1.000' on line 22"):
        read_log(path, _COLS, units={"t": "ms"})


def test_time_that_repeats_or_goes_back_says_what_to_do(tmp_path: Path) -> None:
    """A repeated time (a coarse clock) and time restarting at zero (two recordings, a wrapping
    counter) name the line and the ways out: timing the rows by their number, which reads the
    file, or splitting it."""
    text = "t,gap,current,command\n" + "".join(",".join(r) + "\n" for r in _ROWS)
    (tmp_path / "repeat.csv").write_text(text.replace("0.11,", "0.10,", 1))
    (tmp_path / "restart.csv").write_text(text.replace("0.15,", "0.00,", 1))
    with pytest.raises(LogError, match=r"line 13: time 0.1 s does not increase .*a clock coarser than the samples\? At a steady "
                                       r"rate, time the rows by their number instead \(sample_rate=HZ, --sample-rate HZ"):
        read_log(tmp_path / "repeat.csv", _COLS)
    with pytest.raises(LogError, match=r"line 17: time 0.0 s does not increase \(previous 0.14 s\).*two recordings in one "
                                       r"file, or a counter that wraps\? Split the file there"):
        read_log(tmp_path / "restart.csv", _COLS)
    # a headerless comma file of decimal commas: each number split in two repeats its whole part
    (tmp_path / "split.csv").write_text("".join(",".join(r).replace(".", ",") + "\n" for r in _ROWS))
    with pytest.raises(LogError, match=r"line 2: time 0.0 s does not increase .*\(decimal commas in a comma-separated file, "
                                       r"each number read as two columns\? A comma cannot be both"):
        read_log(tmp_path / "split.csv", {"t": 1, "gap": 2, "current": 3, "command": 4})
    log = read_log(tmp_path / "repeat.csv", {k: v for k, v in _COLS.items() if k != "t"}, sample_rate=100)
    np.testing.assert_allclose(log.t, 0.01 * np.arange(30))


def test_a_binary_or_damaged_file_is_named_not_a_traceback(tmp_path: Path) -> None:
    """A damaged gzip stream raised zlib's own error (a traceback from the command line); a
    workbook, a MATLAB .mat or UTF-16 without its mark read as some text's garbage columns;
    one data row warned of a mean of an empty slice before its error."""
    import warnings
    import zipfile

    text = "t,gap,current,command\n" + "".join(",".join(r) + "\n" for r in _ROWS)
    packed = gzip.compress(text.encode())
    (tmp_path / "damaged.csv.gz").write_bytes(packed[:12] + bytes(40) + packed[52:])
    with pytest.raises(LogError, match=r"damaged.csv.gz' cannot be read as gzip: "):
        read_log(tmp_path / "damaged.csv.gz", _COLS)
    with zipfile.ZipFile(tmp_path / "book.xlsx", "w") as book:
        book.writestr("xl/workbook.xml", "<workbook/>")
    (tmp_path / "unmarked.txt").write_bytes(text.encode("utf-16-le"))
    (tmp_path / "data.mat").write_bytes(b"MATLAB 5.0 MAT-file, Platform: GLNXA64" + bytes(range(256)))
    for name in ("book.xlsx", "unmarked.txt", "data.mat"):
        for encoding in ("utf-8", "latin-1"):
            with pytest.raises(LogError, match=rf"{name}' holds NUL bytes.*Export it as CSV text, or give its encoding"):
                read_log(tmp_path / name, _COLS, encoding=encoding)
    np.testing.assert_allclose(read_log(tmp_path / "unmarked.txt", _COLS, encoding="utf-16-le").current, 0.4 + 0.01 * np.arange(30))
    (tmp_path / "one.csv").write_text("t,gap,current,command\n0,0.005,0.4,6\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(LogError, match=r"holds 1 samples; at least 20 are needed"):
            read_log(tmp_path / "one.csv", _COLS)


# ------------------------------------------------------------------------------ the plots
def test_the_current_plot_keeps_its_legends_off_the_recording(synthetic: dict, tmp_path: Path,
                                                              captured_figures) -> None:
    """The current and gap panels' legends lie beside their axes: inside, the UAQ sine
    recording's saturated current and far gaps ran under them."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from maglev_gym import outputs
    from maglev_gym.calibration.report import write_report

    figures = captured_figures(outputs)
    write_report(synthetic["result"], None, tmp_path / "report")
    current = next(f for f in figures if f.axes[0].get_ylabel() == "coil current [A]")
    renderer = FigureCanvasAgg(current).get_renderer()
    current.draw(renderer)
    with_legends = [ax for ax in current.axes if ax.get_legend() is not None]
    assert [ax.get_ylabel() for ax in with_legends] == ["coil current [A]", "gap [mm]"]
    for ax in with_legends:
        assert not ax.get_legend().get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))


def test_the_law_plot_draws_each_curve_in_its_own_colour_and_the_tradeoff_table_names_units(
        tmp_path: Path, captured_figures) -> None:
    """The trade-off's ends were drawn in the colour cycle's first colours, the fit's blue
    among them; the trade-off table's parameter columns had no units."""
    from matplotlib.colors import to_hex

    figures = captured_figures(calibration.laws)
    data = ROOT / "data" / "inteco-mls"
    force = calibration.laws.read_table(data / "force.csv", "force")
    inductance = calibration.laws.read_table(data / "inductance.csv", "inductance")
    res = calibration.laws.fit_law(physics.preset("mls"), "exponential", force=force, inductance=inductance, weights=(0.0, 100.0))
    calibration.laws.write_law_report(res, tmp_path / "report")
    curves = [line for line in figures[0].axes[0].get_lines() if not line.get_label().endswith("table")]
    assert [line.get_label() for line in curves] == ["base", "fit", "force only", "inductance weight 100"]
    assert len({to_hex(line.get_color()) for line in curves}) == len(curves)
    report = (tmp_path / "report" / "report.md").read_text(encoding="utf-8")
    assert "| weight | force RMS relative error | inductance RMS error [mH] | L_inf [H] | L0 [H] | a [m] |" in report


def test_a_clock_time_column_says_to_time_the_rows_by_their_number(tmp_path: Path) -> None:
    """A logger's wall-clock column (``20:56:11.250``, ISO dates) was only 'not a number'."""
    for stamp in ("20:56:{:06.3f}", "2025-12-17T20:56:{:06.3f}"):
        path = tmp_path / "clock.csv"
        path.write_text("t,gap,current,command\n" + "".join(f"{stamp.format(0.01 * k)},0.005,0.4,6.0\n" for k in range(30)),
                        encoding="utf-8")
        with pytest.raises(LogError, match=r"line 2: t \(column 1\) is .*not a number; a clock time or date\? .*--sample-rate"):
            read_log(path, _COLS)
    path.write_text("t,gap,current,command\n" + "".join(f"x{k},0.005,0.4,6.0\n" for k in range(30)), encoding="utf-8")
    with pytest.raises(LogError, match=r"is 'x0', not a number$"):
        read_log(path, _COLS)


def test_recordings_that_disagree_widen_the_pooled_interval_to_their_jackknife() -> None:
    """Three recordings of a level, each exact but 10 % apart (a rig that drifted between runs):
    the pooled fit's Newey-West interval counts each recording's offset as one long correlated
    error (its lags reach a quarter of a recording), less than the three disagree by; the
    jackknife over the recordings left out gives that spread, and a
    spread wider than +-50 % of the value reads as not identifiable. Recordings that agree leave
    the interval as it was."""
    from maglev_gym.calibration import identify

    rng = np.random.default_rng(0)

    def fit(levels: list[float]) -> tuple[identify.Solution, list[dict[str, float]]]:
        data = [lv + 1e-3 * rng.normal(size=500) for lv in levels]

        def problem(parts: list[np.ndarray]) -> identify.Problem:
            return identify.Problem(names=["c"], start={"c": 1.0}, fixed={},
                                    residual=lambda v: np.concatenate([v["c"] - d for d in parts]),
                                    segments=lambda: [d.size for d in parts], scale={"c": 1.0}, lower={"c": 1e-12})

        pooled = identify.solve(problem(data))
        left_out = [identify.solve(problem(data[:k] + data[k + 1:])).values for k in range(len(data))]
        return identify.widened_by_groups(pooled, problem(data), left_out), pooled

    widened, pooled = fit([1.0, 1.1, 0.9])
    e, p = widened.estimates["c"], pooled.estimates["c"]
    jack = math.sqrt(2 / 3 * sum((x - 1.0) ** 2 for x in (1.0, 0.95, 1.05)))  # the left-out means
    assert p.std < 0.5 * jack
    assert e.std == pytest.approx(jack, rel=1e-3) and e.status == "fitted"
    assert e.low == pytest.approx(e.value - identify.Z95 * e.std) and "disagreement" in e.note
    assert fit([1.0, 2.0, 0.2])[0].estimates["c"].status == "not identifiable"
    agree, pooled = fit([1.0, 1.0, 1.0])
    assert agree.estimates["c"].high - agree.estimates["c"].low < 2e-3
    assert identify.widened_by_groups(pooled, None, [pooled.values]) is pooled  # one group: nothing to compare

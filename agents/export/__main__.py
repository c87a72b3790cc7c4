"""``python -m agents.export RUN_OR_MODEL --onnx OUT.onnx --c OUTDIR``: a controller for a rig.

    python -m agents.export logs/ppo/MagLev-v0_1 --onnx ppo.onnx --c ppo_c
    python -m agents.export logs/sac/MagLev-v0_2/best_model.zip --c sac_c
    python -m agents.export lqr --c lqr_c --env-kwargs preset:"'textbook'"

Every input is checked before anything is loaded: a mistake is one line and exit status 2.
After writing, both exports are replayed on a recorded closed-loop run of the Python policy and
the largest duty differences are printed; one above 1e-5 is exit status 1 (docs/export.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agents.cli import ArgumentParser, integer, positive_integer
from agents.literals import cli_value, dict_string
from maglev_gym.checks import unwritable_reason, user_path

PROG = "python -m agents.export"


def build_parser() -> ArgumentParser:
    from agents.evaluation.scenarios import ENV_IDS

    p = ArgumentParser(prog=PROG, description="Export a trained MagLev controller (or lqr) to ONNX and C.",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("target", type=user_path, help="a run folder (its best_model.zip, else its final model), a model .zip, "
                                  "or lqr / lqr-scheduled")
    p.add_argument("--onnx", type=user_path, default=None, help="write the ONNX graph here (a .onnx file)")
    p.add_argument("--c", dest="c_folder", type=user_path, default=None,
                   help="write maglev_policy.c and maglev_policy.h into this folder")
    p.add_argument("--env", default="MagLev-v0", choices=ENV_IDS,
                   help="the env the controller acts in: MagLev-v0 only (one coil: its observation and one duty; "
                        "MagLevTwoCoil-v0 is refused)")
    p.add_argument("--env-kwargs", type=str, nargs="+", default=[],
                   help="env keyword arguments k:v the controller is designed for, over the run's own "
                        "(values are Python literals; true/false are bools)")
    p.add_argument("--check-steps", type=integer("an integer >= 0", lambda n: n >= 0), default=1500,
                   help="closed-loop steps of the Python policy the exports are checked on (0: no check)")
    p.add_argument("--check-envs", type=positive_integer, default=4,
                   help="members of that run (the ONNX check uses all, the C check the first)")
    p.add_argument("--seed", type=integer("an integer in [0, 2**31 - 1]", lambda n: 0 <= n < 2**31), default=0,
                   help="seed of the check's episodes")
    return p


def _env_kwargs(parser: ArgumentParser, items: list[str]) -> dict:
    out = {}
    for item in items:
        if ":" not in item:
            parser.fail(f"--env-kwargs: expected key:value pairs, got {item!r}")
        key, raw = (part.strip() for part in item.split(":", 1))
        try:
            value = cli_value(raw)
            out[key] = dict_string(value, f"--env-kwargs {key}") if isinstance(value, str) and value.startswith("dict(") else value
        except ValueError as exc:
            parser.fail(f"--env-kwargs: malformed value for {key!r}: {raw!r} ({exc})")
    return out


def _check_output(parser: ArgumentParser, option: str, given: str, folder: bool) -> None:
    if not given.strip():  # Path("") is ".": the checks below would take the current folder
        parser.fail(f"{option}: {unwritable_reason(given, 'folder' if folder else 'file')}")
    path = Path(given)
    if folder and path.exists() and not path.is_dir():
        parser.fail(f"{option}: expected a folder, got the file {str(path)!r}")
    if not folder:
        if path.suffix != ".onnx":
            parser.fail(f"{option}: expected a file name ending in .onnx, got {str(path)!r}")
        if path.is_dir():
            parser.fail(f"{option}: {str(path)!r} is a folder")
    reason = unwritable_reason(path, "folder" if folder else "file")
    if reason is not None:
        parser.fail(f"{option}: {reason}")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.onnx is None and args.c_folder is None:
        parser.fail("nothing to write: give --onnx OUT.onnx and/or --c OUTDIR")
    if args.env != "MagLev-v0":  # (else argparse took --env for --env-kwargs: "expected key:value pairs")
        parser.fail(f"--env {args.env}: the exports are for MagLev-v0 (one coil: its observation and one duty); "
                    f"a {args.env} controller (lqr's design for it or a run's) is not exported")
    from agents.export import design_env_kwargs, resolve_target

    try:
        _, path = resolve_target(args.target)
    except ValueError as exc:
        parser.fail(f"target: {exc}")
    env_kwargs = _env_kwargs(parser, args.env_kwargs)
    from maglev_gym.envs import make_config

    try:
        designed, trained = design_env_kwargs(path, env_kwargs)  # on the run's own: its preset's travel, ...
    except ValueError as exc:
        parser.fail(f"cannot export {args.target}: {exc}")
    try:
        config = make_config(**designed)
    except (TypeError, ValueError) as exc:
        parser.fail(f"--env-kwargs {env_kwargs}" + (f" over the run's {trained}" if trained else "") + f": {exc}")
    if config.obs_mode != "sensor" and "obs_mode" in env_kwargs:
        parser.fail("--env-kwargs obs_mode: the exports build the rig's sensor observation (obs_mode='sensor')")
    if args.onnx is not None:
        _check_output(parser, "--onnx", args.onnx, folder=False)
    if args.c_folder is not None:
        _check_output(parser, "--c", args.c_folder, folder=True)
    if args.onnx is not None and args.c_folder is not None:
        onnx, c_folder = Path(args.onnx).resolve(), Path(args.c_folder).resolve()
        if onnx == c_folder or c_folder in onnx.parents:
            parser.fail(f"--onnx {args.onnx!r} and --c {args.c_folder!r}: the C folder cannot be the ONNX file or hold it; "
                        "give them different paths")

    from agents.export import TOLERANCE, export

    try:
        report = export(args.target, onnx=args.onnx, c=args.c_folder, env_kwargs=env_kwargs,
                        check_steps=args.check_steps, check_envs=args.check_envs, seed=args.seed)
    except ValueError as exc:
        parser.fail(f"cannot export {args.target}: {exc}")
    except MemoryError as exc:  # the check's env of --check-envs members: numpy's size, without its dtype's fields
        needed = str(exc).split(" with shape")[0]
        parser.fail(f"cannot export {args.target}: --check-envs {args.check_envs}: more than this machine's memory"
                    + (f" ({needed})" if needed else ""))
    except RuntimeError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # writing the files (a full or read-only disk): what was there stays
        print(f"{PROG}: cannot write the export: {exc} (files already at the destinations are unchanged)", file=sys.stderr)
        return 1
    spec = report["spec"]
    chain = ", ".join(filter(None, ["lqr" if spec.lqr is not None else "", *spec.links,
                                    f"{len([la for la in spec.layers if la.kind == 'linear'])}-layer actor" if spec.layers else "",
                                    spec.mapping]))
    print(f"[export] {report['name']}: {chain}; state of {spec.state_size} values")
    if report["onnx"] is not None:
        print(f"[export] ONNX: {report['onnx']}")
    if report["c"] is not None:
        print(f"[export] C: {', '.join(str(p) for p in report['c'])}")
    if report["steps"]:
        for key, what in (("onnx_max_error", "ONNX (onnxruntime), all members"),
                          ("c_max_error", "C (compiled), member 0"),
                          ("observation_max_error", "C maglev_observation vs the env's observation")):
            if report[key] is not None:
                print(f"[export] check over {report['steps']} closed-loop steps, {what}: max |difference| "
                      f"{report[key]:.2e} (tolerance {TOLERANCE:g})")
    if report["c_check"]:
        print(f"[export] {report['c_check']}")
    return 0


if __name__ == "__main__":
    from maglev_gym.outputs import run_command

    run_command(main, "[export]")  # an unchecked export is removed already: say so, without a traceback

#!/usr/bin/env python
"""How closely the exports reproduce the Python policy: one markdown row per controller.

    python benchmarks/export_accuracy.py                                  # lqr, lqr-scheduled
    python benchmarks/export_accuracy.py logs/ppo/MagLev-v0_1 logs/sac/MagLev-v0_2 --steps 1500 --envs 4

Each target is exported to ONNX and C (a temporary folder) by :func:`agents.export.export`,
which replays both on ``--steps`` closed-loop steps of ``--envs`` members of the Python policy
(default episodes: 3 s, the harness's length) and returns the largest duty differences; the
table adds the controller's state size and the C source's size. docs/export.md keeps the figures.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from agents.cli import ArgumentParser, positive_integer
from agents.export import export, resolve_target
from agents.export.reference import compiler


def main() -> None:
    p = ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("targets", nargs="*", default=["lqr", "lqr-scheduled"], help="run folders, model files, lqr, lqr-scheduled")
    p.add_argument("--steps", type=positive_integer, default=1500, help="closed-loop steps of the check")
    p.add_argument("--envs", type=positive_integer, default=4, help="members of the check (the C check uses the first)")
    args = p.parse_args()
    for target in args.targets:  # a mistake is one line, before any export runs
        try:
            resolve_target(target)
        except ValueError as exc:
            p.error(str(exc))
    if compiler() is None:  # export() then skips the C check, and the C columns would have no figure
        p.error("the C columns need a C compiler (cc, gcc or clang) on PATH; none was found")
    print("| controller | chain | state | ONNX max error | C max error | C observation max error | C source | seconds |")
    print("|---|---|---|---|---|---|---|---|")
    for target in args.targets:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            r = export(target, onnx=Path(tmp) / "policy.onnx", c=Path(tmp) / "c", check_steps=args.steps,
                       check_envs=args.envs)
            spec = r["spec"]
            size = (Path(tmp) / "c" / "maglev_policy.c").stat().st_size
            chain = ", ".join(filter(None, ["lqr-scheduled" if spec.lqr is not None and spec.lqr.scheduled else
                                            "lqr" if spec.lqr is not None else "", *spec.links,
                                            f"actor {'x'.join(str(la.weight.shape[0]) for la in spec.layers if la.kind == 'linear')}"
                                            if spec.layers else "", spec.mapping]))
            print(f"| {r['name']} | {chain} | {spec.state_size} | {r['onnx_max_error']:.1e} | {r['c_max_error']:.1e} | "
                  f"{r['observation_max_error']:.1e} | {size / 1024:.0f} KiB | {time.perf_counter() - t0:.0f} |")


if __name__ == "__main__":
    main()

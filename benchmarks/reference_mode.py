"""Cost of reference mode: one Dyna planning update per learner in the default mode, in
reference mode with the sequential smoothing as k refits in turn (``smoothing_solver="loop"``,
reference mode's default) and as one triangular solve (``"triangular"``), all measured in the
same run on learners with full memories (``planning.planner_for``); plus one insertion into a
full actor-sized memory with each solver.

    python benchmarks/reference_mode.py [--batch 16 32] [--out benchmarks/results/reference_mode.md]
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace
from functools import partial

import torch

sys.path.insert(0, os.path.dirname(__file__))
from _common import fastest_interleaved, machine, print_table, time_per_call  # noqa: E402
from planning import planner_for  # noqa: E402

MODES = ("default", "reference (loop)", "reference (triangular)")


def preset_for(algo: str, mode: str):
    from dynamlac_torch.params import get_preset, reference_preset

    preset = get_preset(algo)
    if mode == "default":
        return preset
    preset = reference_preset(preset)
    solver = "triangular" if "triangular" in mode else "loop"
    return replace(preset, learner=replace(preset.learner, smoothing_solver=solver))


def planning_us(algo: str, mode: str, B: int) -> float:
    planner = planner_for(algo, list(range(B)), preset_for(algo, mode))
    return time_per_call(planner.step) / B * 1e6


def insert_us(solver: str, B: int, N: int = 2000, k: int = 20) -> float:
    """One sequential-smoothing insertion into B full memories of N rows (2-d inputs)."""
    from dynamlac_torch import LLR

    g = torch.Generator().manual_seed(0)
    mem = LLR(B, N, 2, 1, k, smoothing="sequential", smoothing_solver=solver)
    mem.inputs.copy_(torch.rand(B, N, 2, generator=g, dtype=torch.float64))
    mem.outputs.copy_(torch.rand(B, N, 1, generator=g, dtype=torch.float64))
    mem.relevance.copy_(torch.rand(B, N, generator=g, dtype=torch.float64))
    mem.count.fill_(N)
    x = torch.rand(B, 2, generator=g, dtype=torch.float64)
    y = torch.rand(B, 1, generator=g, dtype=torch.float64)
    return time_per_call(lambda: mem.insert(x, y)) / B * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--batch", type=int, nargs="+", default=[16, 32])
    ap.add_argument("--repeat", type=int, default=3, help="interleaved repeats (fastest kept)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    for algo in ("dyna_sac", "dyna_mlac"):
        for B in args.batch:
            t = fastest_interleaved(
                args.repeat, [partial(planning_us, algo, mode, B) for mode in MODES]
            )
            rows.append(
                [f"planning update, {algo}", B, f"{t[0]:.1f}"]
                + [f"{x:.1f} ({x / t[0]:.2f}x)" for x in t[1:]]
                + [f"{t[1] / t[2]:.2f}x"]
            )
    for B in args.batch:
        loop, tri = fastest_interleaved(
            args.repeat, [partial(insert_us, s, B) for s in ("loop", "triangular")]
        )
        rows.append(
            ["insert, N = 2000, k = 20", B, "–", f"{loop:.1f}", f"{tri:.1f}", f"{loop / tri:.2f}x"]
        )
    print_table(
        f"Reference mode, µs per learner ({machine()})",
        [
            "operation",
            "B",
            "default",
            *(f"{m} (÷ default)" for m in MODES[1:]),
            "loop ÷ triangular",
        ],
        rows,
        out=args.out,
    )


if __name__ == "__main__":
    main()

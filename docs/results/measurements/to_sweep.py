"""Lay the 32-seed measurement runs out as a Fig. 2a sweep directory and rebuild its report:

    python docs/results/measurements/to_sweep.py docs/results/fig2a

Each measurement file holds the per-learner learning curves of one cell (seeds 0–31), exactly
what ``dynamlac train`` / ``dynamlac sweep fig2a --full`` compute for that cell. Cells of the
full grid that have not been measured are listed as missing in the report.
"""

import glob
import hashlib
import json
import os
import sys

import torch

from dynamlac_torch.experiments import RunConfig, aggregate, figure_cells, summarize_curves
from dynamlac_torch.experiments.runner import atomic_write_text, curves_csv

HERE = os.path.dirname(os.path.abspath(__file__))


def main(out: str) -> None:
    cells = {c.name: c for c in figure_cells("fig2a", "full")}
    os.makedirs(os.path.join(out, "cells"), exist_ok=True)
    seeds = list(range(32))
    meta = {
        "figure": "fig2a",
        "preset": "full",
        "seeds": seeds,
        "cells": [c.to_dict() for c in cells.values()],
    }
    atomic_write_text(os.path.join(out, "sweep.json"), json.dumps(meta, indent=2) + "\n")
    for path in sorted(glob.glob(os.path.join(HERE, "*.json"))):
        with open(path) as f:
            d = json.load(f)
        curves = torch.tensor(d["curves"], dtype=torch.float64)
        cfg = RunConfig(
            d["algorithm"],
            d["setting"],
            curves.shape[1],
            tuple(d["seeds"]),
            d.get("planning_steps"),
        )
        name = next(
            n
            for n, c in cells.items()
            if c.algorithm == cfg.algorithm and c.planning_steps == cfg.planning_steps
        )
        if cells[name].episodes != cfg.episodes:
            # A shorter budget than the paper's: recorded as its own cell.
            cells[name] = type(cells[name])(**{**cells[name].__dict__, "episodes": cfg.episodes})
        d_out = os.path.join(out, "cells", name)
        os.makedirs(d_out, exist_ok=True)
        text = curves_csv(curves, cfg.seeds)
        summary = {
            "config": cfg.to_dict(),
            "episodes_done": cfg.episodes,
            "finished": True,
            "wall_time_s": d["wall_time_s"],
            **summarize_curves(curves, cfg),
            "curves_sha256": hashlib.sha256(text.encode()).hexdigest(),
        }
        atomic_write_text(
            os.path.join(d_out, "config.json"), json.dumps(cfg.to_dict(), indent=2) + "\n"
        )
        atomic_write_text(os.path.join(d_out, "curves.csv"), text)
        atomic_write_text(os.path.join(d_out, "summary.json"), json.dumps(summary, indent=2) + "\n")
    meta["cells"] = [c.to_dict() for c in cells.values()]
    atomic_write_text(os.path.join(out, "sweep.json"), json.dumps(meta, indent=2) + "\n")
    print(aggregate(out))


if __name__ == "__main__":
    main(sys.argv[1])

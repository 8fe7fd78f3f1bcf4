"""Sweeps: every cell of a figure as one batched run, cells in a local process pool.

Layout of a sweep directory::

    DIR/sweep.json            figure, preset, seeds (a rerun with others is refused)
    DIR/cells/<cell>/...      one run directory per cell (see runner.run)
    DIR/rise_times.csv        one row per cell and learner: rise times under every rule
    DIR/report.md             our numbers next to the paper's
    DIR/<figure>.png          the figure, plus learning_curves.png

Finished cells are skipped; interrupted ones resume from their checkpoints.
"""

from __future__ import annotations

import csv
import io
import json
import math
import multiprocessing as mp
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

from .._validation import check_int
from ..numerics import set_reproducible_numerics
from .grids import Cell, figure_cells
from .runner import RunConfig, atomic_write_text, load_summary, read_curves, run

__all__ = ["aggregate", "cell_config", "load_cells", "run_sweep"]


def cell_config(cell: Cell, seeds: list[int]) -> RunConfig:
    return RunConfig(
        cell.algorithm,
        cell.setting,
        cell.episodes,
        tuple(seeds),
        cell.planning_steps,
        dict(cell.overrides),
    )


def _run_cell(
    config: dict, out_dir: str, logger: str | None = None, group: str | None = None
) -> tuple[str, float]:

    set_reproducible_numerics()
    # One logger run per cell, under the sweep's logs/ folder, named after the cell.
    sweep_dir = os.path.dirname(os.path.dirname(out_dir))
    summary = run(
        RunConfig.from_dict(config),
        out_dir,
        logger=logger,
        logger_name=os.path.basename(out_dir),
        logger_group=group,
        log_dir=sweep_dir,
    )
    return out_dir, summary["wall_time_s"]


def _check_sweep(out: str, meta: dict) -> None:
    path = os.path.join(out, "sweep.json")
    if os.path.exists(path):
        with open(path) as f:
            old = json.load(f)
        if old != meta:
            raise ValueError(
                f"output directory {out!r} holds a sweep of a different configuration ({old}); "
                "choose another --out"
            )
    atomic_write_text(path, json.dumps(meta, indent=2) + "\n")


def run_sweep(
    figure: str,
    out: str,
    *,
    preset: str = "quick",
    seeds: int = 4,
    seed0: int = 0,
    jobs: int = 2,
    progress: bool = True,
    cells: list[Cell] | None = None,
    logger: str | None = None,
) -> dict:
    """Run (or finish) every cell of ``figure`` and write the table, report and figures.

    Args:
        figure: ``fig2a``, ``fig2b`` or ``fig3`` (the report's and figure's layout).
        out: sweep directory.
        preset: ``quick`` or ``full`` (spec §13.5 budgets).
        seeds: learners per cell; learner i of every cell gets seed seed0 + i.
        jobs: worker processes (each cell runs in a fresh process).
        cells: a custom grid instead of the preset's (same figure layout).
        logger: a torchrl logger kind: one logger run per cell under ``<out>/logs/`` (the
            wandb group is the sweep's folder name).
    """
    check_int("seeds", seeds, 1)
    check_int("seed0", seed0, 0)
    check_int("jobs", jobs, 1)
    cells = figure_cells(figure, preset) if cells is None else list(cells)
    seed_list = list(range(seed0, seed0 + seeds))
    os.makedirs(os.path.join(out, "cells"), exist_ok=True)
    _check_sweep(
        out,
        {
            "figure": figure,
            "preset": preset,
            "seeds": seed_list,
            "cells": [c.to_dict() for c in cells],
        },
    )
    todo = []
    for cell in cells:
        d = os.path.join(out, "cells", cell.name)
        if load_summary(d) is None:
            todo.append((cell_config(cell, seed_list).to_dict(), d))
    group = os.path.basename(os.path.abspath(out))
    t0 = time.time()
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=f"{figure} cells", unit="cell")
    if todo:
        if jobs == 1:
            for cfg, d in todo:
                _run_cell(cfg, d, logger, group)
                if bar is not None:
                    bar.update(1)
        else:
            ctx = mp.get_context("spawn")
            # A fresh process per cell: nothing (memory included) carries over between cells.
            with ProcessPoolExecutor(
                max_workers=jobs, mp_context=ctx, max_tasks_per_child=1
            ) as pool:
                futures = [pool.submit(_run_cell, cfg, d, logger, group) for cfg, d in todo]
                for fut in as_completed(futures):
                    fut.result()
                    if bar is not None:
                        bar.update(1)
    if bar is not None:
        bar.close()
    result = aggregate(out)
    result["wall_time_s"] = time.time() - t0
    return result


def load_cells(out: str) -> tuple[dict, list[tuple[Cell, dict]]]:
    """The sweep's metadata and its finished cells with their summaries."""
    with open(os.path.join(out, "sweep.json")) as f:
        meta = json.load(f)
    done = []
    for cell in (Cell.from_dict(c) for c in meta["cells"]):
        summary = load_summary(os.path.join(out, "cells", cell.name))
        if summary is not None:
            done.append((cell, summary))
    return meta, done


#: the rise-time columns of rise_times.csv (spec §13.2)
RISE_RULES = ("first_above", "k_in_a_row", "k_in_a_row_window_end", "first_above_relaxed")


def aggregate(out: str) -> dict:
    """Rebuild ``rise_times.csv``, ``report.md`` and the figures from the cells' result files."""
    from .report import cell_mode, write_report

    meta, done = load_cells(out)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(
        [
            "cell",
            "algorithm",
            "setting",
            "planning_steps",
            "component",
            "memory",
            "episodes",
            "mode",
            "learner",
            "seed",
            *RISE_RULES,
            "final_return",
        ]
    )
    for cell, s in done:
        rt = s["rise_times"]
        curves = read_curves(os.path.join(out, "cells", cell.name))
        for b, seed in enumerate(s["config"]["seeds"]):
            w.writerow(
                [
                    cell.name,
                    cell.algorithm,
                    cell.setting,
                    cell.planning_steps or "",
                    cell.component or "",
                    cell.memory or "",
                    cell.episodes,
                    cell_mode(s),
                    b,
                    seed,
                    *["" if rt[r][b] is None else rt[r][b] for r in RISE_RULES],
                    repr(float(curves[b, -1])),
                ]
            )
    atomic_write_text(os.path.join(out, "rise_times.csv"), buf.getvalue())
    figures = []
    try:
        from .plots import plot_sweep

        figures = plot_sweep(out, meta, done)
    except ImportError:  # matplotlib is an optional extra
        pass
    write_report(out, meta, done, figures)
    total = sum(s["wall_time_s"] for _, s in done)
    return {
        "cells": len(done),
        "expected": len(meta["cells"]),
        "cell_wall_time_s": total if not math.isnan(total) else None,
        "figures": figures,
    }

"""Sweeps: every cell of a figure as one batched run, on a local process pool or a Ray cluster.

Layout of a sweep directory::

    DIR/sweep.json            figure, preset, seeds, cells (a rerun with other figure, preset
                              or seeds, or that changes a started cell, is refused)
    DIR/cells/<cell>/...      one run directory per cell (see runner.run)
    DIR/cells/<cell>/shards/  with shard_seeds: one run directory per shard of the seeds
    DIR/rise_times.csv        one row per cell and learner: rise times under every rule
    DIR/report.md             our numbers next to the paper's
    DIR/<figure>.png          the figure, plus learning_curves.png

Finished cells are skipped; interrupted ones resume from their checkpoints.
"""

from __future__ import annotations

import csv
import fnmatch
import io
import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import replace

import torch

from .._validation import check_choice, check_int
from ..params import PRESETS
from .backends import BACKENDS, Task, import_ray, run_tasks
from .files import atomic_write_text
from .grids import BASELINE_ALGORITHMS, Cell, figure_cells
from .runner import RunConfig, load_summary, read_curves, write_results

__all__ = [
    "SweepError",
    "aggregate",
    "cell_config",
    "load_cells",
    "merge_shards",
    "run_sweep",
    "with_settings",
]


def cell_config(cell: Cell, seeds: list[int]) -> RunConfig:
    return RunConfig(
        cell.algorithm,
        cell.setting,
        cell.episodes,
        tuple(seeds),
        cell.planning_steps,
        dict(cell.overrides),
        param_set=cell.param_set or "table1",
        reference_mode=cell.reference_mode,
    )


def with_settings(
    cells: list[Cell],
    *,
    reference_mode: bool | Sequence[str] = False,
    overrides: dict | None = None,
) -> list[Cell]:
    """``cells`` in reference mode and/or with ``overrides`` added to each cell's own (a name
    a cell already sets is an error: Fig. 3's cells set their memory sizes).

    ``reference_mode``: True for every cell, or the algorithms whose cells run in it (e.g.
    ``("dyna_sac", "dyna_mlac")``: the Dyna cells in the authors' code's mode, SAC and MLAC
    in the default one)."""
    if isinstance(reference_mode, bool):
        names = tuple(PRESETS) if reference_mode else ()
        everyone = reference_mode
    else:
        names, everyone = tuple(reference_mode), False
        for name in names:
            check_choice("reference_mode algorithm", name, tuple(PRESETS))
    out = []
    for cell in cells:
        ref = everyone or cell.algorithm in names
        if ref and cell.algorithm in BASELINE_ALGORITHMS:
            raise ValueError(
                f"reference_mode applies to the LLR learners, not to {cell.algorithm} "
                f"(cell {cell.name})"
            )
        own = dict(cell.overrides)
        clash = sorted(set(own) & set(overrides or {}))
        if clash:
            raise ValueError(f"overrides {clash} are set by cell {cell.name} itself")
        extra = tuple(sorted((overrides or {}).items()))
        out.append(
            replace(
                cell, overrides=cell.overrides + extra, reference_mode=cell.reference_mode or ref
            )
        )
    return out


def _selected(cells: list[Cell], only: Sequence[str] | None) -> list[Cell]:
    """The cells matching a pattern of ``only`` (all for None); a pattern matching no cell
    is an error that lists the names."""
    if only is None:
        return cells
    unmatched = [p for p in only if not any(fnmatch.fnmatchcase(c.name, p) for c in cells)]
    if unmatched:
        raise ValueError(
            f"only: {unmatched} match no cell of this grid; its cells are {[c.name for c in cells]}"
        )
    return [c for c in cells if any(fnmatch.fnmatchcase(c.name, p) for p in only)]


def _started_shards(d: str) -> set[str]:
    """Names of the shards of the cell in ``d`` that hold work (a ``config.json``)."""
    root = os.path.join(d, "shards")
    if not os.path.isdir(root):
        return set()
    return {n for n in os.listdir(root) if os.path.exists(os.path.join(root, n, "config.json"))}


def _cell_started(out: str, name: str) -> bool:
    """Whether cell ``name`` of the sweep in ``out`` holds any work: its run's or a shard's
    ``config.json``."""
    d = os.path.join(out, "cells", name)
    return os.path.exists(os.path.join(d, "config.json")) or bool(_started_shards(d))


def _check_sweep(out: str, meta: dict) -> None:
    """Write ``meta`` to ``out``/sweep.json, refusing a sweep that would mix with the one there:
    another figure, preset or seeds, or a started cell that the new grid changes or drops.

    Cells that hold no work may change (a grid whose cells get their settings one at a time,
    such as the baselines after their sensitivity check): there is nothing of theirs to mix.
    """
    path = os.path.join(out, "sweep.json")
    if os.path.exists(path):
        with open(path) as f:
            old = json.load(f)
        frame = [k for k in ("figure", "preset", "seeds") if old.get(k) != meta[k]]
        new_cells = {Cell.from_dict(c).name: c for c in meta["cells"]}
        changed = []
        for c in old.get("cells", []):
            name = Cell.from_dict(c).name
            if new_cells.get(name) != c and _cell_started(out, name):
                changed.append(name)
        if frame or changed:
            what = f"its {', '.join(frame)} differ" if frame else f"started cells {changed} differ"
            raise ValueError(
                f"output directory {out!r} holds a sweep of a different configuration ({what}; "
                f"there: {old}); choose another --out"
            )
    atomic_write_text(path, json.dumps(meta, indent=2) + "\n")


def _shards(cell_seeds: list[int], shard_seeds: int | None) -> list[tuple[str, list[int]]]:
    """(directory name, seeds) of each shard of a cell split into shards of ``shard_seeds``
    learners, in seed order (none when it runs unsharded)."""
    if shard_seeds is None or shard_seeds >= len(cell_seeds):
        return []
    chunks = [cell_seeds[k : k + shard_seeds] for k in range(0, len(cell_seeds), shard_seeds)]
    return [(f"seeds_{c[0]}-{c[-1]}", c) for c in chunks]


def _check_shard_layout(
    out: str, cell: Cell, cell_seeds: list[int], shard_seeds: int | None
) -> None:
    """Refuse to run an unfinished cell whose work so far another layout would not resume —
    shards started with another ``shard_seeds``, or an unsharded run when sharding — so it is
    never silently redone beside; a finished cell is skipped whatever the layout."""
    d = os.path.join(out, "cells", cell.name)
    if load_summary(d, warn=False) is not None:
        return
    layout = {name for name, _ in _shards(cell_seeds, shard_seeds)}
    if layout and os.path.exists(os.path.join(d, "checkpoint.pt")):
        raise ValueError(
            f"shard_seeds: cell {cell.name!r} has an unsharded run in progress in {d!r}, which "
            f"shards of {shard_seeds} would not resume; rerun without shard_seeds "
            "(--shard-seeds)"
        )
    root = os.path.join(d, "shards")
    stray = sorted(_started_shards(d) - layout)
    if stray:
        size = max(int(n.split("-")[1]) - int(n[len("seeds_") :].split("-")[0]) + 1 for n in stray)
        raise ValueError(
            f"shard_seeds: cell {cell.name!r} has shards started under {root!r} "
            f"({', '.join(stray)}) that "
            + ("an unsharded run" if shard_seeds is None else f"shards of {shard_seeds}")
            + f" would not resume; rerun with shard_seeds (--shard-seeds) {size}, as they "
            "were started"
        )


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
    backend: str = "local",
    address: str | None = None,
    retries: int = 3,
    shard_seeds: int | None = None,
    shard_index: Sequence[int] | None = None,
    max_episodes: int | None = None,
    reference_mode: bool | Sequence[str] = False,
    overrides: dict | None = None,
    only: Sequence[str] | None = None,
) -> dict:
    """Run (or finish) every cell of ``figure`` and write the table, report and figures.

    Args:
        figure: ``fig2a``, ``fig2b``, ``fig3`` or ``baselines`` (torchrl's deep baselines;
            the report's and figure's layout).
        out: sweep directory.
        preset: ``quick`` or ``full`` (spec §13.5 budgets).
        seeds: learners per cell; learner i of every cell gets seed seed0 + i.
        jobs: worker processes (local: each cell runs in a fresh process; Ray started here:
            its CPUs).
        cells: a custom grid instead of the preset's (same figure layout).
        logger: a torchrl logger kind: one logger run per cell under ``<out>/logs/`` (the
            wandb group is the sweep's folder name).
        backend: ``local`` (a process pool) or ``ray`` (see
            :mod:`~dynamlac_torch.experiments.backends`).
        address: Ray cluster to join (``auto``, ``HOST:PORT``; default ``RAY_ADDRESS``).
        retries: Ray: runs of a task whose worker died.
        shard_seeds: split each cell's seeds into shards of this many learners, run as separate
            tasks under ``cells/<cell>/shards/`` and merged into the cell (equal to the
            unsharded cell bit for bit: learners are independent of their batch position).
        shard_index: with ``shard_seeds``, run only these shards (0-based, in seed order) of
            each selected cell — one SLURM array task's share, or what fits one sitting; the
            process that finds all of a cell's shards finished merges them.
        max_episodes: cap every cell's episode budget (a smoke test of a grid or a cluster).
        reference_mode: run every cell in reference mode (LLR learners only), or the cells of
            the algorithms named (:func:`with_settings`).
        overrides: parameters set in every cell (``LearnerParams`` or ``DeepRLParams``
            fields), e.g. ``{"smoothing_solver": "triangular"}``.
        only: run only the cells whose names match one of these shell patterns (e.g.
            ``"dyna_sac_*_P512"``); the sweep directory still describes the whole grid, so
            processes or machines given different ``only`` share one directory.

    Raises:
        SweepError: some cells failed (named in the message); the others are finished and the
        table, report and figures are written from them.
    """
    check_int("seeds", seeds, 1)
    check_int("seed0", seed0, 0)
    check_int("jobs", jobs, 1)
    check_int("retries", retries, 0)
    check_choice("backend", backend, BACKENDS)
    if backend == "ray":
        import_ray()  # a missing extra is an error before anything is written
    if shard_seeds is not None:
        check_int("shard_seeds", shard_seeds, 1)
    if shard_index is not None:
        if shard_seeds is None:
            raise ValueError("shard_index selects shards of shard_seeds learners: give shard_seeds")
        for i in shard_index:
            check_int("shard_index", i, 0)
    cells = figure_cells(figure, preset) if cells is None else list(cells)
    if max_episodes is not None:
        check_int("max_episodes", max_episodes, 1)
        cells = [replace(c, episodes=min(c.episodes, max_episodes)) for c in cells]
    if reference_mode or overrides:
        cells = with_settings(cells, reference_mode=reference_mode, overrides=overrides)
    seed_list = list(range(seed0, seed0 + seeds))
    # Checked before anything is written: a bad selection leaves no directory behind.
    selected = _selected(cells, only)
    if shard_index is not None:
        n_shards = max(-(-len(c.seeds(seed_list)) // shard_seeds) for c in selected)
        if max(shard_index) >= n_shards:
            raise ValueError(
                f"shard_index must be in [0, {n_shards - 1}]: the selected cells have at most "
                f"{n_shards} shards of {shard_seeds} learners, got {max(shard_index)}"
            )
    for cell in selected:
        _check_shard_layout(out, cell, cell.seeds(seed_list), shard_seeds)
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
    tasks: list[Task] = []
    sharded: dict[str, tuple[str, RunConfig, list[str]]] = {}
    for cell in selected:
        d = os.path.join(out, "cells", cell.name)
        if load_summary(d) is not None:
            continue
        cell_seeds = cell.seeds(seed_list)
        shards = _shards(cell_seeds, shard_seeds)
        if not shards:
            if shard_index is None or 0 in shard_index:
                tasks.append(Task(cell.name, cell_config(cell, cell_seeds).to_dict(), d))
            continue
        shard_dirs = []
        for j, (shard_name, chunk) in enumerate(shards):
            sd = os.path.join(d, "shards", shard_name)
            shard_dirs.append(sd)
            if load_summary(sd) is None and (shard_index is None or j in shard_index):
                name = f"{cell.name} seeds {chunk[0]}-{chunk[-1]}"
                tasks.append(Task(name, cell_config(cell, chunk).to_dict(), sd))
        sharded[cell.name] = (d, cell_config(cell, cell_seeds), shard_dirs)
    group = os.path.basename(os.path.abspath(out))
    t0 = time.time()
    bar = None
    if progress and tasks:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc=f"{figure} tasks", unit="task")
    failed = run_tasks(
        tasks,
        backend=backend,
        jobs=jobs,
        address=address,
        retries=retries,
        logger=logger,
        group=group,
        on_done=None if bar is None else (lambda _t: bar.update(1)),
    )
    if bar is not None:
        bar.close()
    for d, config, shard_dirs in sharded.values():
        if all(load_summary(sd, warn=False) is not None for sd in shard_dirs):
            merge_shards(d, config, shard_dirs)
    result = aggregate(out)
    result["wall_time_s"] = time.time() - t0
    if failed:
        lines = "\n".join(f"  {name}: {err}" for name, err in sorted(failed.items()))
        raise SweepError(
            f"{len(failed)} of {len(tasks)} tasks failed (the others finished; rerun to retry "
            f"them):\n{lines}",
            result,
        )
    return result


class SweepError(RuntimeError):
    """Some of a sweep's cells failed; ``result`` is the aggregate of the others."""

    def __init__(self, message: str, result: dict) -> None:
        super().__init__(message)
        self.result = result


def merge_shards(out_dir: str, config: RunConfig, shard_dirs: list[str]) -> dict:
    """Write the cell ``out_dir`` of ``config`` from its finished shards (in seed order): the
    same ``curves.csv`` and ``summary.json`` an unsharded run writes, bit for bit, except the
    wall time (the shards' sum) and ``shards`` (their number)."""
    summaries = [load_summary(sd, warn=False) for sd in shard_dirs]
    if any(s is None for s in summaries):
        raise ValueError(f"{out_dir}: not every shard is finished")
    curves = torch.cat([read_curves(sd) for sd in shard_dirs], dim=0)
    seeds = [seed for s in summaries for seed in s["config"]["seeds"]]
    if seeds != list(config.seeds):
        raise ValueError(f"{out_dir}: the shards hold seeds {seeds}, the cell {config.seeds}")
    planning = None
    if summaries[0].get("planning") is not None:
        planning = {
            "updates": summaries[0]["planning"]["updates"],
            "skipped": [x for s in summaries for x in s["planning"]["skipped"]],
            "restarts": [x for s in summaries for x in s["planning"]["restarts"]],
        }
    os.makedirs(out_dir, exist_ok=True)
    atomic_write_text(
        os.path.join(out_dir, "config.json"), json.dumps(config.to_dict(), indent=2) + "\n"
    )
    wall = sum(s["wall_time_s"] for s in summaries)
    return write_results(out_dir, config, curves, wall, planning, shards=len(shard_dirs))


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


def _write_fig3_points(out: str, done: list) -> None:
    """``fig3_returns.csv``: one row per Fig. 3 point (:func:`~.report.fig3_points`)."""
    from .report import FIG3_POINT_FIELDS, fig3_points

    points = fig3_points(out, done)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=FIG3_POINT_FIELDS)
    w.writeheader()
    for pt in points:
        w.writerow({k: "" if v is None else v for k, v in pt.items()})
    atomic_write_text(os.path.join(out, "fig3_returns.csv"), buf.getvalue())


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
    if meta["figure"] == "fig3":
        _write_fig3_points(out, done)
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

"""How far a sweep (or a single run) has got: finished, in progress or not started, per cell and
per shard, read from the files the runner writes — nothing is run or changed.

A run directory is *finished* when its ``summary.json`` checks out
(:func:`~dynamlac_torch.experiments.runner.load_summary`); otherwise its latest
``checkpoint.pt`` says how many learner-episodes are done and the wall time they took. A sharded
cell (``cells/<cell>/shards/seeds_a-b``) counts its shards' learner-episodes against the cell's
whole budget, so shards never started show as missing work.

    dynamlac status runs/fig2a          # one row per cell, plus the shards of unfinished cells
"""

from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import dataclass

import torch

from .grids import Cell, shard_first_seed
from .runner import RunConfig, load_summary, read_curves
from .stats import first_above

__all__ = [
    "RunProgress",
    "checkpoint_curves",
    "converged_at_most",
    "curves_so_far",
    "run_progress",
    "status_table",
    "sweep_status",
]


@dataclass(frozen=True)
class RunProgress:
    """The progress of one run directory (a cell, a shard, or a ``dynamlac train`` output).

    Attributes:
        name: the cell's name, ``"<cell> seeds a-b"`` for a shard, or the directory's name.
        path: the directory.
        learners: learners the run (or the whole cell, for a sharded cell's row) trains.
        episodes: learning episodes per learner (the budget).
        done: learner-episodes finished (≤ ``learners × episodes``).
        wall_time_s: wall time those took, in seconds (the runs' own clocks; 0 when none ran).
        state: ``"finished"``, ``"in progress"``, ``"not started"`` or ``"unreadable"`` (a
            checkpoint that does not load, which the runner would start again; or a
            ``config.json`` that is not a run's, where the runner refuses to run).
        updated_s_ago: seconds since the newest result file or checkpoint was written (None
            when there is none): a large value on a run meant to be running says it stopped.
        shard_of: for a shard's row, the cell it belongs to (None otherwise).
        reached: learners whose greedy return has reached the run's threshold so far (the
            paper's ``first_above`` rule; for a finished run its converged count), None when
            nothing ran or the checkpoint does not load. An unfinished run's count can only
            grow.
    """

    name: str
    path: str
    learners: int
    episodes: int
    done: int
    wall_time_s: float
    state: str
    updated_s_ago: float | None = None
    shard_of: str | None = None
    reached: int | None = None

    @property
    def total(self) -> int:
        """The run's budget in learner-episodes."""
        return self.learners * self.episodes

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total else 0.0

    @property
    def seconds_per_learner_episode(self) -> float | None:
        return self.wall_time_s / self.done if self.done else None

    @property
    def eta_s(self) -> float | None:
        """Core time left at the cost so far, in seconds (None when nothing ran yet): the wall
        time left for one process; shards running side by side divide it. A rough lower bound
        for the LLR learners, whose episodes cost more as their memories fill."""
        per = self.seconds_per_learner_episode
        return None if per is None else per * (self.total - self.done)


def checkpoint_curves(path: str) -> tuple[list[list[float]], float]:
    """The greedy-return curves so far and the wall time in seconds from a run's
    ``checkpoint.pt``: one list per learner that has started, in seed order — LLR runs train
    their learners as one batch (all of them, the same length); torchrl's deep baselines one
    after another (the finished learners', then the current one's).

    Raises:
        Exception: whatever ``torch.load`` raises for a file that is not a checkpoint, or
            KeyError for one of another layout.
    """
    state = torch.load(path, map_location="cpu", weights_only=True)
    if "finished" in state:  # a deep baseline's checkpoint
        current = state.get("current") or {}
        curves = [list(map(float, c)) for c in state["finished"]]
        if current.get("curve"):
            curves.append(list(map(float, current["curve"])))
        wall = float(sum(state["learner_wall_s"])) + float(current.get("wall_time", 0.0))
        return curves, wall
    e = int(state["episodes_done"])
    return state["curves"][:, :e].tolist(), float(state["wall_time"])


def curves_so_far(run_dir: str) -> tuple[list[list[float]], list[int]]:
    """A run's greedy-return curves so far, one list per learner that has started, and those
    learners' seeds: a finished run's ``curves.csv``, else its latest checkpoint's curves
    (both empty when nothing ran).

    Raises:
        FileNotFoundError: ``run_dir`` holds no ``config.json``.
    """
    with open(os.path.join(run_dir, "config.json")) as f:
        seeds = list(json.load(f)["seeds"])
    if load_summary(run_dir, warn=False) is not None:
        return read_curves(run_dir).tolist(), seeds
    ckpt = os.path.join(run_dir, "checkpoint.pt")
    if not os.path.exists(ckpt):
        return [], []
    curves, _ = checkpoint_curves(ckpt)
    return curves, seeds[: len(curves)]


def converged_at_most(run_dir: str, learners: int) -> int:
    """The most learners of a run that can still end converged under ``first_above``: its
    learners less those whose curves are complete without having reached the threshold — a
    finished run's converged count, ``learners`` for a run that has not started (no
    ``config.json``) or whose checkpoint does not load (the runner would start it again).

    ``learners`` is the run's budget while it has no ``config.json``; otherwise its seeds count.
    """
    cfg_path = os.path.join(run_dir, "config.json")
    if not os.path.exists(cfg_path):
        return learners
    with open(cfg_path) as f:
        config = RunConfig.from_dict(json.load(f))
    try:
        curves, _ = curves_so_far(run_dir)
    except Exception:  # an unreadable checkpoint: the run starts again, anything can happen
        return len(config.seeds)
    failed = sum(
        len(c) >= config.episodes and first_above(c, config.threshold) is None for c in curves
    )
    return len(config.seeds) - failed


def _checkpoint_progress(path: str, threshold: float, warn: bool) -> tuple[int, float, int] | None:
    """(learner-episodes done, wall time, learners that reached ``threshold``) from a run's
    ``checkpoint.pt``; None (and, with ``warn``, a warning) if it does not load."""
    try:
        curves, wall = checkpoint_curves(path)
    except Exception as err:  # report it; never fail the whole status on one file
        if warn:
            warnings.warn(
                f"cannot read {path!r} ({type(err).__name__}); the runner would start that "
                "run again",
                stacklevel=3,
            )
        return None
    reached = sum(first_above(c, threshold) is not None for c in curves)
    return sum(len(c) for c in curves), wall, reached


def _age(paths: list[str], now: float) -> float | None:
    times = [os.path.getmtime(p) for p in paths if os.path.exists(p)]
    return now - max(times) if times else None


def run_progress(
    run_dir: str,
    *,
    name: str | None = None,
    shard_of: str | None = None,
    learners: int | None = None,
    episodes: int | None = None,
    now: float | None = None,
    warn: bool = True,
) -> RunProgress:
    """The progress of one run directory (``shard_of``: the cell, for a shard); a file that
    does not load makes the row ``"unreadable"`` and, with ``warn``, a warning that names it.

    ``learners`` and ``episodes`` give the budget of a run whose ``config.json`` is not written
    yet (a cell of a sweep that has not started); otherwise they are read from it.

    Raises:
        FileNotFoundError: ``run_dir`` holds no ``config.json`` and no budget was given.
    """
    now = time.time() if now is None else now
    name = os.path.basename(os.path.normpath(run_dir)) if name is None else name
    cfg_path = os.path.join(run_dir, "config.json")
    if os.path.exists(cfg_path):
        try:
            with open(cfg_path) as f:
                cfg = json.load(f)
            learners, episodes = len(cfg["seeds"]), int(cfg["episodes"])
            threshold = RunConfig.from_dict(cfg).threshold
        except (OSError, ValueError, KeyError, TypeError) as err:
            # Another program's directory, or a damaged file: the runner refuses to run there.
            if warn:
                warnings.warn(f"cannot read {cfg_path!r} ({type(err).__name__})", stacklevel=2)
            age = _age([cfg_path], now)
            return RunProgress(
                name, run_dir, learners or 0, episodes or 0, 0, 0.0, "unreadable", age, shard_of
            )
    elif learners is None or episodes is None:
        raise FileNotFoundError(
            f"{run_dir!r} is neither a sweep directory (no sweep.json) nor a run directory "
            "(no config.json)"
        )
    else:  # the runner writes config.json before anything else: nothing ran here
        return RunProgress(name, run_dir, learners, episodes, 0, 0.0, "not started", None, shard_of)
    files = [os.path.join(run_dir, f) for f in ("summary.json", "checkpoint.pt", "config.json")]
    age = _age(files, now)
    summary = load_summary(run_dir, warn=False)
    reached = None
    if summary is not None:
        done, wall, state = learners * episodes, float(summary["wall_time_s"]), "finished"
        reached = int(summary["stats"]["first_above"]["n_converged"])
    elif os.path.exists(ckpt := os.path.join(run_dir, "checkpoint.pt")):
        got = _checkpoint_progress(ckpt, threshold, warn)
        done, wall, reached = (0, 0.0, None) if got is None else got
        state = "unreadable" if got is None else "in progress"
    else:
        done, wall, state = 0, 0.0, "not started"
    return RunProgress(name, run_dir, learners, episodes, done, wall, state, age, shard_of, reached)


def _shard_progress(cell_dir: str, cell_name: str, now: float, warn: bool) -> list[RunProgress]:
    shards_dir = os.path.join(cell_dir, "shards")
    if not os.path.isdir(shards_dir):
        return []
    rows = []
    for sub in os.listdir(shards_dir):
        d = os.path.join(shards_dir, sub)
        if os.path.exists(os.path.join(d, "config.json")):
            label = sub.replace("seeds_", "seeds ", 1)
            name = f"{cell_name} {label}"
            rows.append(run_progress(d, name=name, shard_of=cell_name, now=now, warn=warn))
    return sorted(rows, key=lambda r: shard_first_seed(os.path.basename(r.path)))


def sweep_status(out: str, *, now: float | None = None, warn: bool = True) -> list[RunProgress]:
    """One row per cell of the sweep in ``out`` (in ``sweep.json``'s order), each followed by
    the rows of its shards while the cell is unfinished; for a directory without
    ``sweep.json`` (a ``dynamlac train`` output) its one run.

    Raises:
        FileNotFoundError: ``out`` is neither a sweep nor a run directory.
    """
    now = time.time() if now is None else now
    meta_path = os.path.join(out, "sweep.json")
    if not os.path.exists(meta_path):
        if not os.path.isdir(out):
            raise FileNotFoundError(f"no such directory: {out!r}")
        return [run_progress(out, now=now, warn=warn)]
    with open(meta_path) as f:
        meta = json.load(f)
    rows: list[RunProgress] = []
    for cell in (Cell.from_dict(c) for c in meta["cells"]):
        d = os.path.join(out, "cells", cell.name)
        learners = len(cell.seeds(meta["seeds"]))
        row = run_progress(
            d, name=cell.name, learners=learners, episodes=cell.episodes, now=now, warn=warn
        )
        shards = [] if row.state == "finished" else _shard_progress(d, cell.name, now, warn)
        if shards:
            # The cell's budget against what its shards did; never-started shards add nothing.
            done = sum(s.done for s in shards)
            state = "in progress" if done else "not started"
            # Only unfinished shards say whether the cell is still being worked on.
            ages = [
                s.updated_s_ago
                for s in shards
                if s.state != "finished" and s.updated_s_ago is not None
            ]
            wall = sum(s.wall_time_s for s in shards)
            age = min(ages) if ages else None
            counts = [s.reached for s in shards if s.reached is not None]
            reached = sum(counts) if counts else None
            row = RunProgress(
                cell.name, d, learners, cell.episodes, done, wall, state, age, reached=reached
            )
        rows.append(row)
        rows.extend(shards)
    return rows


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "–"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def status_table(rows: list[RunProgress], *, last_written: bool = True) -> str:
    """A Markdown table of ``rows`` and a line with the totals over the runs (shard rows are
    counted in their cell's row, not again). ``last_written=False`` leaves out the one column
    that depends on the clock (for a report that must not change while nothing runs)."""
    header = (
        "| run | state | learners × episodes | done | reached threshold | wall | "
        "s per learner-episode | core time left (at that cost) |"
    )
    lines = [
        header + (" last written |" if last_written else ""),
        "|---|---|---|---|---|---|---|---|" + ("---|" if last_written else ""),
    ]
    for r in rows:
        per = r.seconds_per_learner_episode
        eta = None if r.state == "finished" else r.eta_s
        # Only for unfinished runs: there a long silence means a stopped run (a finished run's
        # file times are its checkout's in a clone).
        ago = None
        if r.state != "finished" and r.updated_s_ago is not None:
            ago = f"{_duration(r.updated_s_ago)} ago"
        reached = "–" if r.reached is None else f"{r.reached}/{r.learners}"
        wall = _duration(r.wall_time_s if r.done else None)
        lines.append(
            f"| {r.name} | {r.state} | {r.learners} × {r.episodes} | {r.fraction:.0%} | "
            f"{reached} | {wall} | {'–' if per is None else f'{per:.2f}'} | {_duration(eta)} |"
            + (f" {ago or '–'} |" if last_written else "")
        )
    cells = [r for r in rows if r.shard_of is None]
    finished = sum(r.state == "finished" for r in cells)
    done, total = sum(r.done for r in cells), sum(r.total for r in cells)
    lines += [
        "",
        f"{finished} of {len(cells)} runs finished; {done} of {total} learner-episodes "
        f"({done / total if total else 0:.0%}).",
    ]
    return "\n".join(lines)

"""`dynamlac status`: how far a sweep or run has got, read from its files (finished, in progress,
not started, sharded cells, torchrl baselines, unreadable checkpoints)."""

import json
import os

import pytest
import torch
from conftest import run_interrupted

from dynamlac_torch.cli import main
from dynamlac_torch.experiments import Cell, RunConfig, aggregate, run, run_sweep
from dynamlac_torch.experiments.runner import read_curves
from dynamlac_torch.experiments.status import (
    converged_at_most,
    curves_so_far,
    run_progress,
    status_table,
    sweep_status,
)

CELLS = [
    Cell("fig2a", "sac", "hard", 3),
    Cell("fig2a", "mlac", "hard", 4),
    Cell("fig2a", "dyna_sac", "hard", 3, 2),
    Cell("fig2a", "dyna_mlac", "hard", 2, 2),
]


def _checkpoint_wall(run_dir) -> float:
    return float(torch.load(os.path.join(run_dir, "checkpoint.pt"), weights_only=True)["wall_time"])


def test_sweep_status_counts_every_cell_and_shard(tmp_path):
    """A sweep with one cell finished, one interrupted after 2 of 4 episodes, one sharded cell
    with one of its two shards finished, and one never started."""
    out = str(tmp_path / "sw")
    run_sweep("fig2a", out, seeds=2, jobs=1, progress=False, cells=CELLS, only=["sac_hard"])
    mlac = os.path.join(out, "cells", "mlac_hard")
    run_interrupted(RunConfig("mlac", "hard", 4, (0, 1)), mlac, after=2)
    run_sweep(
        "fig2a",
        out,
        seeds=2,
        jobs=1,
        progress=False,
        cells=CELLS,
        only=["dyna_sac_*"],
        shard_seeds=1,
        shard_index=[1],
    )
    rows = {r.name: r for r in sweep_status(out)}
    assert list(rows) == [
        "sac_hard",
        "mlac_hard",
        "dyna_sac_hard_P2",
        "dyna_sac_hard_P2 seeds 1-1",
        "dyna_mlac_hard_P2",
    ]
    sac = rows["sac_hard"]
    with open(os.path.join(out, "cells", "sac_hard", "summary.json")) as f:
        assert sac.wall_time_s == json.load(f)["wall_time_s"]
    assert (sac.state, sac.learners, sac.episodes, sac.done, sac.fraction) == (
        "finished",
        2,
        3,
        6,
        1.0,
    )
    m = rows["mlac_hard"]
    assert (m.state, m.done, m.total) == ("in progress", 4, 8)  # 2 episodes × 2 learners
    assert m.wall_time_s == _checkpoint_wall(mlac) > 0
    assert m.eta_s == pytest.approx(m.wall_time_s)  # half done at that cost: as much again
    assert m.updated_s_ago is not None and m.updated_s_ago >= 0
    cell, shard = rows["dyna_sac_hard_P2"], rows["dyna_sac_hard_P2 seeds 1-1"]
    assert (shard.state, shard.done, shard.total, shard.shard_of) == (
        "finished",
        3,
        3,
        "dyna_sac_hard_P2",
    )
    # The cell counts its shards against its whole budget: shard 0-0 never started.
    assert (cell.state, cell.done, cell.total, cell.shard_of) == ("in progress", 3, 6, None)
    assert cell.wall_time_s == shard.wall_time_s
    assert cell.updated_s_ago is None  # no unfinished shard is writing
    assert cell.reached == shard.reached is not None
    d = rows["dyna_mlac_hard_P2"]
    assert (d.state, d.done, d.total, d.eta_s, d.reached) == ("not started", 0, 4, None, None)

    table = status_table(list(rows.values()))
    assert "| mlac_hard | in progress | 2 × 4 | 50% |" in table
    assert "| dyna_mlac_hard_P2 | not started | 2 × 2 | 0% | – | – | – | – | – |" in table
    # Shard rows are not counted twice: 6 + 4 + 3 + 0 of 6 + 8 + 6 + 4.
    assert table.splitlines()[-1] == "1 of 4 runs finished; 13 of 24 learner-episodes (54%)."

    # The report carries the same table without the clock-dependent column.
    aggregate(out)
    with open(os.path.join(out, "report.md")) as f:
        report = f.read()
    progress = report[report.index("## Progress") :]
    assert status_table(sweep_status(out), last_written=False) in progress
    assert (
        "last written" not in progress and "| mlac_hard | in progress | 2 × 4 | 50% |" in progress
    )


def test_status_of_a_train_directory_and_a_baseline(tmp_path):
    """A `dynamlac train` directory is one run; a torchrl baseline's checkpoint counts its
    finished learners' episodes plus the current learner's."""
    d = tmp_path / "sac"
    run(RunConfig("sac", "hard", 2, (0, 1, 2)), str(d))
    (row,) = sweep_status(str(d))
    assert (row.name, row.state, row.done, row.total) == ("sac", "finished", 6, 6)

    b = tmp_path / "td3"
    config = RunConfig("torchrl_td3", "hard", 3, (0, 1), overrides={"hidden": [8], "batch_size": 8})
    run_interrupted(config, b, after=4)  # learner 0's 3 episodes, then 1 of learner 1's
    state = torch.load(b / "checkpoint.pt", weights_only=True)
    (row,) = sweep_status(str(b))
    assert (row.state, row.done, row.total) == ("in progress", 4, 6)
    assert row.wall_time_s == sum(state["learner_wall_s"]) + state["current"]["wall_time"]
    curves, seeds = curves_so_far(str(b))
    assert [len(c) for c in curves] == [3, 1] and seeds == [0, 1]
    assert curves[0] == [float(x) for x in state["finished"][0]]
    assert curves[1] == [float(x) for x in state["current"]["curve"]]
    curves, seeds = curves_so_far(str(d))  # finished: its curves.csv
    assert seeds == [0, 1, 2] and curves == read_curves(str(d)).tolist()


def test_reached_counts_learners_at_the_threshold_so_far(tmp_path):
    """An unfinished run counts the learners whose greedy return reached the setting's
    threshold (−1700 at ±1.5 V) in the episodes done; a finished one its converged count."""
    d = tmp_path / "m"
    run_interrupted(RunConfig("mlac", "hard", 3, (0, 1, 2)), d, after=2)
    state = torch.load(d / "checkpoint.pt", weights_only=True)
    # Episode 3 is not done: a value there must not count.
    state["curves"] = torch.tensor(
        [[-1800.0, -1700.0, 0.0], [-1900.0, -1701.0, 0.0], [-1650.0, -2500.0, 0.0]],
        dtype=torch.float64,
    )
    torch.save(state, d / "checkpoint.pt")
    curves, seeds = curves_so_far(str(d))
    assert seeds == [0, 1, 2] and curves == [
        [-1800.0, -1700.0],
        [-1900.0, -1701.0],
        [-1650.0, -2500.0],
    ]
    (row,) = sweep_status(str(d))
    assert (row.state, row.done, row.reached) == ("in progress", 6, 2)
    assert "| m | in progress | 3 × 3 | 67% | 2/3 |" in status_table([row])
    f = tmp_path / "f"
    summary = run(RunConfig("dyna_mlac", "hard", 3, (0, 1), planning_steps=4), str(f))
    (row,) = sweep_status(str(f))
    assert row.reached == summary["stats"]["first_above"]["n_converged"]


def test_converged_at_most_drops_learners_out_of_episodes_below_the_threshold(tmp_path):
    """A torchrl baseline run of 3 learners × 3 episodes, interrupted in learner 1: learner 0
    used its episodes without reaching −1700, so at most 2 can end converged; had it reached
    the threshold once, all 3. A run not started gives its budget; a finished run its converged
    count; an unreadable checkpoint its seeds (the run starts again)."""
    b = tmp_path / "td3"
    config = RunConfig(
        "torchrl_td3", "hard", 3, (0, 1, 2), overrides={"hidden": [8], "batch_size": 8}
    )
    run_interrupted(config, b, after=4)
    state = torch.load(b / "checkpoint.pt", weights_only=True)
    state["finished"] = [[-4046.0, -1701.0, -3000.0]]
    state["current"]["curve"] = [-4046.0]  # learner 1: one episode left, still open
    torch.save(state, b / "checkpoint.pt")
    assert converged_at_most(str(b), 99) == 2
    state["finished"] = [[-4046.0, -1700.0, -3000.0]]  # reached once: first_above counts it
    torch.save(state, b / "checkpoint.pt")
    assert converged_at_most(str(b), 99) == 3
    (b / "checkpoint.pt").write_bytes(b"not a checkpoint")
    assert converged_at_most(str(b), 99) == 3
    assert converged_at_most(str(tmp_path / "never"), 8) == 8
    f = tmp_path / "f"
    summary = run(RunConfig("dyna_mlac", "hard", 3, (0, 1), planning_steps=4), str(f))
    assert converged_at_most(str(f), 99) == summary["stats"]["first_above"]["n_converged"]


def test_unreadable_checkpoint_and_bad_directories(tmp_path):
    d = tmp_path / "r"
    run_interrupted(RunConfig("sac", "hard", 3, (0,)), d, after=1)
    (d / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.warns(UserWarning, match=r"cannot read '.*checkpoint\.pt'"):
        row = run_progress(str(d))
    assert (row.state, row.done, row.eta_s, row.reached) == ("unreadable", 0, None, None)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "config.json").write_text('{"algorithm": "mlac"}')
    with pytest.warns(UserWarning, match=r"cannot read '.*config\.json' \(KeyError\)"):
        row = run_progress(str(tmp_path / "other"))
    assert (row.state, row.done, row.reached) == ("unreadable", 0, None)
    with pytest.raises(FileNotFoundError, match="neither a sweep directory"):
        sweep_status(str(tmp_path))
    with pytest.raises(FileNotFoundError, match="no such directory"):
        sweep_status(str(tmp_path / "missing"))


def test_cli_status_prints_the_table_and_json(tmp_path, capsys):
    d = tmp_path / "m"
    run_interrupted(RunConfig("mlac", "hard", 3, (0, 1)), d, after=1)
    assert main(["status", str(d)]) == 0
    out = capsys.readouterr().out
    assert f"## {d}" in out and "| m | in progress | 2 × 3 | 33% |" in out
    assert main(["status", "--json", str(d)]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["dir"] == str(d)
    assert [(r["state"], r["done"], r["total"]) for r in got["runs"]] == [("in progress", 2, 6)]
    assert main(["status", str(tmp_path / "missing")]) == 2
    assert "no such directory" in capsys.readouterr().err

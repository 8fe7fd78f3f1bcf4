"""torchrl loggers on the main path (issue 16 item 5): read back what ``dynamlac`` logged."""

import csv
import importlib.util

import pytest
from conftest import run_interrupted

from dynamlac_torch.cli import main
from dynamlac_torch.experiments import RunConfig, read_curves, run
from dynamlac_torch.experiments.loggers import make_logger

CFG = RunConfig("dyna_sac", "hard", 3, (0, 1), planning_steps=2)


def scalars(path: str) -> list[tuple[int, float]]:
    with open(path) as f:
        return [(int(s), float(v)) for s, v in csv.reader(f)]


def test_csv_logger_through_the_cli_resume_continues_the_same_run(tmp_path, capsys):
    out = tmp_path / "run"

    run_interrupted(CFG, out, logger="csv", logger_name="dyna_sac")
    args = ["train", "--algo", "dyna-sac", "--updates", "2", "--seeds", "2", "--episodes", "3"]
    assert main([*args, "--out", str(out), "--logger", "--quiet"]) == 0
    capsys.readouterr()
    logs = out / "logs" / "dyna_sac"
    curves = read_curves(str(out))
    mean = scalars(logs / "scalars" / "greedy_return" / "mean.csv")
    assert [s for s, _ in mean] == [1, 2, 3]  # episodes are the steps, none logged twice
    for b in range(2):
        got = scalars(logs / "scalars" / "greedy_return" / f"learner_{b}.csv")
        assert [v for _, v in got] == pytest.approx(curves[b].tolist(), rel=1e-12)
    assert [v for _, v in mean] == pytest.approx(curves.mean(0).tolist(), rel=1e-12)
    updates = scalars(logs / "scalars" / "planning" / "updates.csv")
    assert [v for _, v in updates] == [200.0, 400.0, 600.0]  # 2 updates × 100 steps per episode
    assert scalars(logs / "scalars" / "converged" / "first_above.csv")[0][0] == 3
    hparams = (logs / "texts" / "hparams0.txt").read_text()
    assert "algorithm: dyna_sac" in hparams and "planning_steps: 2" in hparams
    assert not (logs / "texts" / "hparams1.txt").exists()  # the resumed run logged them once


def test_tensorboard_logger_is_read_back(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run(RunConfig("sac", "hard", 2, (0, 1)), str(tmp_path), logger="tensorboard", logger_name="sac")
    # the scalars' event file; log_hparams writes its own one in a sub-folder
    assert list((tmp_path / "logs" / "sac").glob("events.out.*"))
    acc = EventAccumulator(str(tmp_path / "logs" / "sac"))
    acc.Reload()
    curves = read_curves(str(tmp_path))
    got = [(e.step, e.value) for e in acc.Scalars("greedy_return/mean")]
    assert [s for s, _ in got] == [1, 2]
    assert [v for _, v in got] == pytest.approx(curves.mean(0).tolist(), rel=1e-6)
    assert "planning/updates" not in acc.Tags()["scalars"]  # SAC has no planner


def test_missing_extra_is_named_and_unknown_logger_refused(tmp_path, monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "mlflow" else real(name, *a)
    )
    with pytest.raises(ImportError, match=r"dynamlac-torch\[mlflow\]"):
        make_logger("mlflow", str(tmp_path), "x")
    with pytest.raises(ValueError, match="logger"):
        run(CFG, str(tmp_path / "r"), logger="neptune")


def test_sweep_logs_one_run_per_cell(tmp_path, capsys):
    from dynamlac_torch.experiments import Cell, run_sweep

    cells = [Cell("fig2a", "sac", "hard", 1), Cell("fig2a", "dyna_sac", "hard", 1, 2)]
    run_sweep("fig2a", str(tmp_path), seeds=1, jobs=1, progress=False, cells=cells, logger="csv")
    names = sorted(p.name for p in (tmp_path / "logs").iterdir())
    assert names == sorted(c.name for c in cells)

"""Experiments: rise-time statistics, result files, resume, a tiny sweep end to end, the CLI."""

import json
import math
import os
from dataclasses import replace

import pytest
import torch
from conftest import run_interrupted

from dynamlac_torch.cli import main
from dynamlac_torch.experiments import (
    Cell,
    RunConfig,
    cell_stats,
    figure_cells,
    first_above,
    k_in_a_row,
    read_curves,
    run,
    run_sweep,
)
from dynamlac_torch.experiments.runner import load_summary
from dynamlac_torch.experiments.sweep import SweepError, cell_config, with_settings

# ---------------------------------------------------------------------------------------------
# Rise-time rules on synthetic curves.
# ---------------------------------------------------------------------------------------------


def test_first_above_and_never():
    assert first_above([-3000, -1800, -1650, -1900], -1700) == 3
    assert first_above([-3000, -1800], -1700) is None
    assert first_above([-3000, -1700], -1700) == 2  # ≥, and the last episode counts


def test_k_in_a_row_restarts_after_a_dip():
    curve = [-2000, -1600, -1650, -1800, -1600, -1690, -1500, -2500]
    assert k_in_a_row(curve, -1700, 3) == 5  # window 5..7, not 2..3
    assert k_in_a_row(curve, -1700, 2) == 2
    assert k_in_a_row([-1600, -1600], -1700, 3) is None
    assert k_in_a_row([-2000, -1600, -1600, -1600], -1700, 3) == 2  # window ends in the last one
    with pytest.raises(ValueError, match="^k must be"):
        k_in_a_row([0.0], 0.0, 0)


def test_converged_rule():
    from dynamlac_torch.trainers import converged_rule

    rule = converged_rule(-1700, 3)
    c = torch.tensor([[-2000.0, -1600, -1600, -1600], [-1650, -1800, -1600, -1600]])
    assert not rule(c)  # learner 1 has no 3-in-a-row window
    c[1, 1] = -1650
    assert rule(c)


def test_cell_stats_formulas():
    st = cell_stats([10, 20, None, 30, None])
    assert (st.n_runs, st.n_converged, st.n_never) == (5, 3, 2)
    assert st.converged_fraction == 0.6 and st.mean == 20 and st.median == 20
    assert math.isclose(st.sd, 10.0)
    assert math.isclose(st.ci_low, 20 - 1.96 * 10 / math.sqrt(3))
    one = cell_stats([7, None])
    assert one.mean == 7 and one.sd is None and one.ci_low is None
    none = cell_stats([None, None])
    assert none.mean is None and none.n_never == 2 and "never" in none.format()


def test_paper_grids():
    cells = figure_cells("fig2a", "full")
    assert len(cells) == 2 + 2 * 10
    budgets = {(c.algorithm, c.planning_steps): c.episodes for c in cells}
    assert budgets[("sac", None)] == 600 and budgets[("dyna_mlac", 512)] == 30
    assert budgets[("dyna_sac", 4)] == 250
    f3 = figure_cells("fig3", "full")
    assert len(f3) == 24 and all(c.setting == "normal" and c.planning_steps == 64 for c in f3)
    actor2000 = [c for c in f3 if c.component == "actor" and c.memory == 2000][0]
    assert dict(actor2000.overrides) == {"actor_memory": 2000, "actor_k": 20}
    with pytest.raises(ValueError, match="figure"):
        figure_cells("fig9")


# ---------------------------------------------------------------------------------------------
# One run: result files, resume, refusal of a different configuration.
# ---------------------------------------------------------------------------------------------
CFG = RunConfig("dyna_mlac", "hard", 3, (0, 1), planning_steps=2)
# Reference mode keeps an action chosen before planning across the checkpoint.
CFG_REF = RunConfig("dyna_mlac", "hard", 3, (0, 1), planning_steps=2, reference_mode=True)


@pytest.mark.parametrize("CFG", [CFG, CFG_REF], ids=["default", "reference_mode"])
def test_run_writes_files_and_resumes_bitwise(tmp_path, CFG):
    full = run(CFG, str(tmp_path / "full"))
    assert full["episodes_done"] == 3
    for name in ("config.json", "checkpoint.pt", "curves.csv", "summary.json"):
        assert (tmp_path / "full" / name).exists()
    ref = read_curves(str(tmp_path / "full"))
    assert ref.shape == (2, 3)

    run_interrupted(CFG, tmp_path / "cut")
    assert not (tmp_path / "cut" / "summary.json").exists()
    resumed = run(CFG, str(tmp_path / "cut"))
    assert torch.equal(read_curves(str(tmp_path / "cut")), ref)
    assert resumed["rise_times"] == full["rise_times"]
    assert resumed["planning"] == full["planning"]  # counters restored with the checkpoint


def test_finished_run_is_not_recomputed_and_other_config_refused(tmp_path):
    d = str(tmp_path / "r")
    run(RunConfig("sac", "hard", 1, (0,)), d)
    mtime = os.path.getmtime(os.path.join(d, "curves.csv"))
    run(RunConfig("sac", "hard", 1, (0,)), d)
    assert os.path.getmtime(os.path.join(d, "curves.csv")) == mtime
    with pytest.raises(ValueError, match="different configuration"):
        run(RunConfig("mlac", "hard", 1, (0,)), d)
    with open(os.path.join(d, "config.json")) as f:
        assert json.load(f)["algorithm"] == "sac"


def test_corrupt_summary_is_recomputed(tmp_path):
    d = str(tmp_path / "r")
    run(RunConfig("sac", "hard", 1, (0,)), d)
    with open(os.path.join(d, "summary.json"), "w") as f:
        f.write('{"config": {"episodes": 1}, "episodes_do')
    with pytest.warns(UserWarning, match=r"ignoring '.*summary\.json' \(JSONDecodeError"):
        s = run(RunConfig("sac", "hard", 1, (0,)), d)
    assert s["episodes_done"] == 1
    with open(os.path.join(d, "summary.json")) as f:
        assert json.load(f)["episodes_done"] == 1


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(algorithm="ppo"), "algorithm"),
        (dict(setting="easy"), "setting"),
        (dict(episodes=0), "episodes"),
        (dict(seeds=()), "seeds"),
        (dict(seeds=(1, 1)), "seeds"),
        (dict(algorithm="sac", planning_steps=4), "planning_steps"),
        (dict(overrides={"critic_mem": 3}), "overrides"),
        (dict(overrides={"critic_k": 1}), "critic_k"),
    ],
)
def test_run_config_bad_values(kwargs, field):
    args = dict(algorithm="dyna_sac", setting="hard", episodes=2, seeds=(0,))
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        RunConfig(**args)


# ---------------------------------------------------------------------------------------------
# A tiny sweep end to end.
# ---------------------------------------------------------------------------------------------
TINY = [Cell("fig2a", "sac", "hard", 3), Cell("fig2a", "dyna_mlac", "hard", 3, 2)]


def test_tiny_sweep_end_to_end_and_skip(tmp_path):
    out = str(tmp_path / "sw")
    res = run_sweep("fig2a", out, seeds=2, jobs=1, progress=False, cells=TINY)
    assert res["cells"] == 2 == res["expected"]
    for name in ("rise_times.csv", "report.md", "fig2a.png", "learning_curves.png"):
        assert os.path.exists(os.path.join(out, name)), name
    with open(os.path.join(out, "rise_times.csv")) as f:
        rows = f.read().strip().splitlines()
    assert len(rows) == 1 + 2 * 2 and rows[0].startswith("cell,algorithm")
    with open(os.path.join(out, "report.md")) as f:
        report = f.read()
    assert "| sac | – | 3 |" in report and "130.6 [112.7, 148.5]" in report
    assert "a quick sweep's budgets are shorter than the paper's" in report
    stamps = {
        c.name: os.path.getmtime(os.path.join(out, "cells", c.name, "summary.json")) for c in TINY
    }
    run_sweep("fig2a", out, seeds=2, jobs=1, progress=False, cells=TINY)
    for c in TINY:
        assert (
            os.path.getmtime(os.path.join(out, "cells", c.name, "summary.json")) == stamps[c.name]
        )
    with pytest.raises(ValueError, match="different configuration"):
        run_sweep("fig2a", out, seeds=3, jobs=1, progress=False, cells=TINY)


def test_sweep_only_some_cells_shares_one_directory(tmp_path):
    """--only: two runs with different patterns fill one sweep directory of the whole grid."""
    out = str(tmp_path / "sw")
    res = run_sweep("fig2a", out, seeds=1, jobs=1, progress=False, cells=TINY, only=["sac_*"])
    assert (res["cells"], res["expected"]) == (1, 2)
    assert not os.path.exists(os.path.join(out, "cells", "dyna_mlac_hard_P2", "summary.json"))
    res = run_sweep("fig2a", out, seeds=1, jobs=1, progress=False, cells=TINY, only=["dyna_*"])
    assert (res["cells"], res["expected"]) == (2, 2)
    with pytest.raises(ValueError, match=r"^only: \['mlac_\*'\] match no cell"):
        run_sweep("fig2a", out, seeds=1, jobs=1, progress=False, cells=TINY, only=["mlac_*"])


def test_sweep_grid_may_change_only_in_cells_without_work(tmp_path):
    """A cell that has not started may change between runs into one directory (sweep.json
    then records the new grid); a started cell that changes, or other seeds, are refused."""
    out = str(tmp_path / "sw")
    run_sweep("fig2a", out, seeds=1, jobs=1, progress=False, cells=TINY, only=["sac_*"])
    regridded = [TINY[0], replace(TINY[1], overrides=(("actor_lr", 0.01),))]
    res = run_sweep("fig2a", out, seeds=1, jobs=1, progress=False, cells=regridded, only=["dyna_*"])
    assert (res["cells"], res["expected"]) == (2, 2)
    with open(os.path.join(out, "sweep.json")) as f:
        assert json.load(f)["cells"] == [c.to_dict() for c in regridded]
    with open(os.path.join(out, "cells", "dyna_mlac_hard_P2", "config.json")) as f:
        assert json.load(f)["overrides"] == {"actor_lr": 0.01}
    # Now both cells hold work: changing either, or dropping one, is refused by name.
    for cells in ([replace(TINY[0], episodes=2), regridded[1]], [TINY[0]]):
        with pytest.raises(ValueError, match=r"different configuration \(started cells \["):
            run_sweep("fig2a", out, seeds=1, jobs=1, progress=False, cells=cells)
    with pytest.raises(ValueError, match=r"different configuration \(its seeds differ"):
        run_sweep("fig2a", out, seeds=2, jobs=1, progress=False, cells=regridded)
    with open(os.path.join(out, "sweep.json")) as f:  # the refusals wrote nothing
        assert json.load(f)["cells"] == [c.to_dict() for c in regridded]


def test_sweep_in_reference_mode_with_overrides(tmp_path):
    """``reference_mode`` and ``overrides`` reach every cell: each cell equals the run of its
    config by hand, and the report's mode column says ``reference``."""
    out = str(tmp_path / "ref")
    cells = [Cell("fig2a", "dyna_sac", "hard", 2, 2)]
    over = {"smoothing_solver": "triangular"}
    run_sweep(
        "fig2a",
        out,
        seeds=1,
        jobs=1,
        progress=False,
        cells=cells,
        reference_mode=True,
        overrides=over,
    )
    d = os.path.join(out, "cells", "dyna_sac_hard_P2")
    with open(os.path.join(d, "config.json")) as f:
        config = json.load(f)
    assert config["reference_mode"] is True and config["overrides"] == over
    by_hand = run(
        RunConfig("dyna_sac", "hard", 2, (0,), 2, over, reference_mode=True), str(tmp_path / "h")
    )
    assert torch.equal(read_curves(d), read_curves(str(tmp_path / "h")))
    assert by_hand["config"]["overrides"] == over
    with open(os.path.join(out, "report.md")) as f:
        assert "| dyna_sac | 2 | 2 | reference |" in f.read()
    with open(os.path.join(out, "sweep.json")) as f:
        assert json.load(f)["cells"][0]["reference_mode"] is True
    with pytest.raises(ValueError, match="^overrides \\['critic_memory'\\] are set by cell"):
        with_settings(figure_cells("fig3", "quick"), overrides={"critic_memory": 100})
    with pytest.raises(ValueError, match="^reference_mode applies to the LLR learners"):
        with_settings(figure_cells("baselines", "quick"), reference_mode=True)
    # A sweep without either writes the sweep.json every earlier sweep wrote.
    assert "reference_mode" not in Cell("fig2a", "sac", "hard", 3).to_dict()


def test_fig3_sweep_writes_its_points(tmp_path):
    """fig3_returns.csv: one row per point, the last episode's mean and 95% half-width over the
    learners (checked against NumPy), the paper's point and the CI overlap; the report's mode."""
    import csv

    import numpy as np

    from dynamlac_torch.experiments.grids import PAPER_FIG3

    out = str(tmp_path / "f3")
    cells = [replace(c, episodes=2, planning_steps=2) for c in figure_cells("fig3", "quick")[:2]]
    run_sweep("fig3", out, seeds=3, jobs=1, progress=False, cells=cells, reference_mode=True)
    with open(os.path.join(out, "fig3_returns.csv")) as f:
        rows = list(csv.DictReader(f))
    assert [(r["component"], int(r["memory"])) for r in rows] == [
        (c.component, c.memory) for c in cells
    ]
    for r, c in zip(rows, cells, strict=True):
        last = read_curves(os.path.join(out, "cells", c.name))[:, -1].numpy()
        mean, half = last.mean(), 1.96 * last.std(ddof=1) / np.sqrt(3)
        assert float(r["mean"]) == pytest.approx(mean, rel=1e-12)
        assert float(r["half_width"]) == pytest.approx(half, rel=1e-12)
        pm, ph = PAPER_FIG3[c.component][c.memory]
        assert (int(r["paper_mean"]), int(r["paper_half_width"])) == (pm, ph)
        assert r["overlap"] == str(bool(mean - half <= pm + ph and pm - ph <= mean + half))
        assert (r["mode"], int(r["runs"]), int(r["episode"])) == ("reference", 3, 2)
        assert int(r["k"]) == dict(c.overrides)[f"{c.component}_k"]
    with open(os.path.join(out, "report.md")) as f:
        assert f"| actor | 60 | 2 | reference | {float(rows[0]['mean']):.0f} ± " in f.read()


def _paper_fig3_points(changes=None):
    """The paper's Fig. 3 points (spec §14.3) as fig3_points rows, some moved by ``changes``
    {(component, N): (mean, half-width)}."""
    from dynamlac_torch.experiments.grids import PAPER_FIG3

    changes = changes or {}
    points = []
    for comp, series in PAPER_FIG3.items():
        for n, (mean, half) in series.items():
            mean, half = changes.get((comp, n), (mean, half))
            points.append(dict(component=comp, memory=n, mean=mean, half_width=half))
    return points


def test_fig3_claims_hold_on_the_papers_numbers_and_fail_when_broken():
    from dynamlac_torch.experiments.report import fig3_claims

    assert [holds for _, holds, _ in fig3_claims(_paper_fig3_points())] == [True] * 4
    # Each claim fails on its own when its points move (the others still hold).
    broken = {
        0: {("critic", 2000): (-3000, 100)},  # 1000 and 2000 apart
        1: {("model", 15): (-1200, 300)},  # no collapse
        2: {("critic", 250): (-4400, 150)},  # no jump at 125 → 250
        3: {("actor", 250): (-4000, 50), ("actor", 500): (-800, 50)},  # one big step
    }
    for claim, change in broken.items():
        verdicts = [holds for _, holds, _ in fig3_claims(_paper_fig3_points(change))]
        assert verdicts == [i != claim for i in range(4)], (claim, verdicts)
    # A missing point leaves its claims undecided, not failed.
    partial = [p for p in _paper_fig3_points() if p["component"] != "critic"]
    assert [holds for _, holds, _ in fig3_claims(partial)] == [None, True, None, True]


def _fig2_done(counts: dict, mean_shift: float = 0.0) -> list:
    """Fake finished Fig. 2a Dyna cells: the paper's mean and CI (moved by ``mean_shift``)
    with the converged counts of ``counts`` (P → (converged, runs)), in default mode."""
    from dynamlac_torch.experiments.grids import Cell
    from dynamlac_torch.experiments.report import paper_fig2

    done = []
    for P, (conv, runs) in counts.items():
        _, _, mean, lo, hi = paper_fig2("hard", "dyna_sac", P)
        st = dict(
            n_runs=runs,
            n_converged=conv,
            n_never=runs - conv,
            converged_fraction=conv / runs,
            mean=mean + mean_shift,
            sd=1.0,
            ci_low=lo + mean_shift,
            ci_high=hi + mean_shift,
            median=mean,
        )
        cell = Cell("fig2a", "dyna_sac", "hard", 30, planning_steps=P)
        done.append((cell, {"stats": {"first_above": st}, "config": {}}))
    return done


def test_fig2_consistency_checks_cells_pooled_counts_and_cis():
    from scipy.stats import fisher_exact

    from dynamlac_torch.experiments.report import fig2_consistency, paper_fig2

    paper = {P: paper_fig2("hard", "dyna_sac", P)[:2] for P in (8, 64, 128, 512)}
    text = "\n".join(fig2_consistency(_fig2_done(paper)))
    assert "p < 0.0025: none (of 4" in text and "misses the paper's: none" in text
    pooled_paper = "P ∈ {64, 128, 512}: 75/96 against the paper's 75/96, p = 1 (consistent)"
    assert f"pooled dyna_sac, default, {pooled_paper}" in text
    # The committed default cells' counts at P >= 64: flagged per cell and pooled.
    ours = {8: (31, 32), 64: (20, 32), 128: (17, 32), 512: (10, 32)}
    text = "\n".join(fig2_consistency(_fig2_done(ours, mean_shift=100.0)))
    p512 = fisher_exact([[10, 22], [25, 7]]).pvalue
    assert f"dyna_sac_hard_P512 (default, p = {p512:.2g})" in text
    assert "dyna_sac_hard_P128" not in text.split("\n")[2]  # p = 0.014 ≥ 0.0025
    pooled = fisher_exact([[47, 49], [75, 21]]).pvalue
    assert f"47/96 against the paper's 75/96, p = {pooled:.2g} (**inconsistent**)" in text
    missed = ", ".join(f"dyna_sac_hard_P{P} (default)" for P in ours)
    assert f"misses the paper's: {missed}" in text
    assert fig2_consistency([]) == []


def _fig2b_done(changes=None, drop=()) -> list:
    """Fake finished Fig. 2b cells with the paper's normal-setting numbers (spec §14.2): SAC
    and MLAC (their own rates and a Table I pair beside them) and both Dyna algorithms at
    P = 2…512, ``changes`` {(algorithm, P): (mean, low, high)} moving some, cells in ``drop``
    left out."""
    from dynamlac_torch.experiments.grids import P_GRID, Cell
    from dynamlac_torch.experiments.report import paper_fig2

    changes = changes or {}
    keys = [("sac", None), ("mlac", None)]
    keys += [(a, P) for a in ("dyna_sac", "dyna_mlac") for P in P_GRID if P >= 2]
    done = []
    for algo, P in keys:
        if (algo, P) in drop:
            continue
        conv, runs, mean, lo, hi = paper_fig2("normal", algo, P)
        mean, lo, hi = changes.get((algo, P), (mean, lo, hi))
        st = dict(
            n_runs=runs,
            n_converged=conv,
            n_never=runs - conv,
            converged_fraction=conv / runs,
            mean=mean,
            sd=1.0,
            ci_low=lo,
            ci_high=hi,
            median=mean,
        )
        for tag in (None, "table1") if P is None else (None,):
            cell = Cell("fig2b", algo, "normal", 50, planning_steps=P, tag=tag)
            done.append((cell, {"stats": {"first_above": dict(st)}, "config": {}}))
    return done


def test_fig2b_claims_hold_on_the_papers_numbers_and_fail_when_broken():
    from scipy.stats import fisher_exact

    from dynamlac_torch.experiments.report import fig2b_claims

    claims = fig2b_claims(_fig2b_done())
    assert [(c, holds) for c, holds, _ in claims] == [
        ("SAC ≈ MLAC", True),
        ("Dyna-SAC ≈ Dyna-MLAC", True),
    ]
    # The counts' test is reported beside the rule: the paper's P = 2 counts (40/40 against
    # 31/40) differ at p = 0.0024, and the claim still holds on its CIs.
    p2 = fisher_exact([[40, 0], [31, 9]]).pvalue
    assert "P = 2: Dyna-SAC 82.5 [64.6, 100.5] (40/40) vs Dyna-MLAC" in claims[1][2]
    assert f"(overlap; counts p = {p2:.2g})" in claims[1][2]
    # SAC's CI moved above MLAC's: the first claim fails, naming the slower one.
    claims = fig2b_claims(_fig2b_done({("sac", None): (250.0, 200.0, 300.0)}))
    assert claims[0][1] is False and "apart: SAC slower" in claims[0][2]
    assert claims[1][1] is True
    # Only the figure's own rates count: a Table I SAC far off changes nothing.
    done = _fig2b_done()
    done[1][1]["stats"]["first_above"].update(mean=400.0, ci_low=390.0, ci_high=410.0)
    assert done[1][0].tag == "table1"
    assert [h for _, h, _ in fig2b_claims(done)] == [True, True]
    # One P apart fails the Dyna claim, even with other P's still missing.
    moved = {("dyna_mlac", 16): (80.0, 70.0, 90.0)}
    claims = fig2b_claims(_fig2b_done(moved, drop={("dyna_sac", 512)}))
    assert claims[1][1] is False
    assert claims[1][2].startswith("apart at P = 16 — ")
    assert "apart: Dyna-MLAC slower" in claims[1][2]
    # A Dyna-MLAC cell that never converged cannot be "≈".
    never = _fig2b_done()
    st = next(s for c, s in never if (c.algorithm, c.planning_steps) == ("dyna_mlac", 512))
    st["stats"]["first_above"].update(
        n_converged=0, n_never=40, mean=None, ci_low=None, ci_high=None, median=None
    )
    claims = fig2b_claims(never)
    assert claims[1][1] is False and "one never converged" in claims[1][2]
    # Missing cells leave the claims undecided, not failed.
    claims = fig2b_claims(_fig2b_done(drop={("mlac", None), ("dyna_mlac", 512)}))
    assert [h for _, h, _ in claims] == [None, None]
    assert claims[1][2].startswith("P = 512 not both run yet")


def test_fig2b_figure_plots_the_figures_own_sac_and_mlac(monkeypatch, tmp_path):
    """The 2^0 point of each Dyna curve is SAC's or MLAC's cell with the figure's rates, not the
    Table I arm beside it (same algorithm and P, tag ``table1``), whichever comes last."""
    import copy

    from dynamlac_torch.experiments import plots
    from dynamlac_torch.experiments.grids import Cell

    done = _fig2b_done()
    table1 = [s for c, s in done if c.tag == "table1"]
    for s in table1:
        s["stats"]["first_above"].update(mean=400.0, ci_low=390.0, ci_high=410.0, n_converged=2)
    assert [c.tag for c, _ in done[:4]] == [None, "table1", None, "table1"]
    # Dyna-SAC at P = 1 (no published counterpart): a marker at 2^0, not a point of the line.
    one = (Cell("fig2b", "dyna_sac", "normal", 50, planning_steps=1), copy.deepcopy(done[0][1]))
    one[1]["stats"]["first_above"].update(n_converged=40, mean=85.0, ci_low=80.0, ci_high=90.0)
    done.append(one)
    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: figures.append(fig) or path)
    meta = {"figure": "fig2b", "seeds": list(range(40)), "preset": "full"}
    plots.plot_fig2(str(tmp_path), meta, done)
    rise, fraction = figures[0].axes
    for ax, algo, want in ((rise, "sac", 142.9), (rise, "mlac", 137.5)):
        (line,) = [ln for ln in ax.lines if ln.get_label() == f"dyna_{algo} (ours)"]
        assert line.get_xdata()[0] == 0 and line.get_ydata()[0] == pytest.approx(want)
    (line,) = [ln for ln in fraction.lines if ln.get_label() == "dyna_sac (ours)"]
    assert list(line.get_xdata()).count(0) == 1 and line.get_ydata()[0] == pytest.approx(24 / 40)
    markers = [
        (ln.get_xdata()[0], ln.get_ydata()[0]) for ln in fraction.lines if ln.get_marker() == "s"
    ]
    assert markers == [(0, 1.0)]


def test_fig2b_report_states_the_claims(tmp_path):
    import json

    from dynamlac_torch.experiments.report import write_report

    done = _fig2b_done({("sac", None): (250.0, 200.0, 300.0)})
    for _, s in done:
        s.update(threshold=-1000.0, wall_time_s=1.0)
        s["stats"]["k_in_a_row"] = s["stats"]["first_above_relaxed"] = s["stats"]["first_above"]
    meta = {"figure": "fig2b", "preset": "full", "seeds": list(range(40)), "cells": []}
    (tmp_path / "sweep.json").write_text(json.dumps(meta))
    text = write_report(str(tmp_path), meta, done, [])
    assert "The paper's claims (docs/results/fig2b/PLAN.md, fixed before running):" in text
    assert "* SAC ≈ MLAC: **fails** — SAC 250.0 [200.0, 300.0] (24/40)" in text
    assert "* Dyna-SAC ≈ Dyna-MLAC: holds — P = 2: " in text
    # Fig. 2a's report has no such section.
    meta["figure"] = "fig2a"
    assert "claims" not in write_report(str(tmp_path), meta, done, [])


def test_figure_legend_names_the_cells_mode():
    from dynamlac_torch.experiments.plots import ours_label

    done = _fig2_done({64: (20, 32), 128: (17, 32)})
    assert ours_label("dyna_sac", done) == "dyna_sac (ours)"
    done[1][1]["config"]["reference_mode"] = True
    assert ours_label("dyna_sac", done) == "dyna_sac (ours, reference)"
    assert ours_label("dyna_mlac", done) == "dyna_mlac (ours)"


def test_cli_sweep_passes_reference_mode_and_set(tmp_path, monkeypatch, capsys):
    seen = {}

    def fake_sweep(figure, out, **kw):
        seen.update(kw)
        raise SweepError("stopped here", {})

    monkeypatch.setattr("dynamlac_torch.experiments.run_sweep", fake_sweep)
    rc = main(
        [
            "sweep",
            "fig2a",
            "--out",
            str(tmp_path),
            "--reference-mode",
            "--set",
            "smoothing_solver=triangular",
            "--set",
            "tree_rebuild_every=3",
        ]
    )
    assert rc == 1 and "stopped here" in capsys.readouterr().err
    assert seen["reference_mode"] is True
    assert seen["overrides"] == {"smoothing_solver": "triangular", "tree_rebuild_every": 3}
    main(["sweep", "fig2b", "--out", str(tmp_path), "--reference-mode", "dyna-sac", "dyna_mlac"])
    assert seen["reference_mode"] == ("dyna_sac", "dyna_mlac")
    main(["sweep", "fig2b", "--out", str(tmp_path), "--only", "dyna_*_P512", "sac_*"])
    assert seen["reference_mode"] is False and seen["overrides"] == {}
    assert seen["only"] == ["dyna_*_P512", "sac_*"]
    assert seen["shard_index"] is None
    main(
        ["sweep", "fig2a", "--out", str(tmp_path), "--shard-seeds", "8", "--shard-index", "1", "3"]
    )
    assert seen["shard_seeds"] == 8 and seen["shard_index"] == [1, 3]


def test_reference_mode_for_some_algorithms_only():
    cells = with_settings(
        figure_cells("fig2b", "quick"),
        reference_mode=("dyna_sac", "dyna_mlac"),
        overrides={"smoothing_solver": "triangular"},
    )
    assert {c.algorithm: c.reference_mode for c in cells} == {
        "sac": False,
        "mlac": False,
        "dyna_sac": True,
        "dyna_mlac": True,
    }
    assert all(dict(c.overrides)["smoothing_solver"] == "triangular" for c in cells)
    # Every cell's config is valid: the solver leaves simultaneous smoothing as it is.
    from dynamlac_torch.experiments.sweep import cell_config

    configs = [cell_config(c, [0]) for c in cells]
    assert [c.reference_mode for c in configs] == [c.reference_mode for c in cells]
    with pytest.raises(ValueError, match="^reference_mode algorithm must be one of"):
        with_settings(cells, reference_mode=("dyna-sac",))


# ---------------------------------------------------------------------------------------------
# The command line.
# ---------------------------------------------------------------------------------------------


def test_cli_train_resume_and_show(tmp_path, capsys):
    d = str(tmp_path / "t")
    args = [
        "train",
        "--algo",
        "mlac",
        "--setting",
        "hard",
        "--seeds",
        "2",
        "--episodes",
        "2",
        "--out",
        d,
        "--quiet",
    ]
    assert main(args) == 0
    first = read_curves(d)
    assert main(args) == 0  # rerun: finished, nothing recomputed
    assert torch.equal(read_curves(d), first)
    out = capsys.readouterr().out
    assert '"episodes": 2' in out
    assert main(["show", d]) == 0
    assert os.path.exists(os.path.join(d, "value_policy.png"))
    assert os.path.exists(os.path.join(d, "swingup.gif"))


def test_cli_bad_input(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["train", "--algo", "td3", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        main(["train", "--algo", "sac", "--episodes", "0", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        main(["sweep", "fig7", "--out", str(tmp_path)])
    with pytest.raises(SystemExit, match="updates"):
        main(["train", "--algo", "sac", "--updates", "4", "--out", str(tmp_path)])
    d = str(tmp_path / "t")
    assert (
        main(["train", "--algo", "sac", "--episodes", "1", "--seeds", "1", "--out", d, "--quiet"])
        == 0
    )
    assert (
        main(["train", "--algo", "mlac", "--episodes", "1", "--seeds", "1", "--out", d, "--quiet"])
        == 2
    )
    assert "different configuration" in capsys.readouterr().err


def test_truncated_curves_detected_and_recomputed(tmp_path):
    d = str(tmp_path / "r")
    cfg = RunConfig("sac", "hard", 2, (0, 1))
    run(cfg, d)
    ref = read_curves(d)
    path = os.path.join(d, "curves.csv")
    with open(path) as f:
        lines = f.readlines()
    with open(path, "w") as f:
        f.writelines(lines[:-2])  # half-written file
    from dynamlac_torch.experiments import load_summary

    with pytest.warns(UserWarning, match="does not describe a finished run of its curves.csv"):
        assert load_summary(d) is None
    with pytest.warns(UserWarning, match=r"ignoring '.*summary\.json'"):
        run(cfg, d)
    assert torch.equal(read_curves(d), ref)


def test_corrupt_checkpoint_is_not_used(tmp_path):
    d = str(tmp_path / "r")
    cfg = RunConfig("sac", "hard", 2, (0,))
    run(cfg, d)
    ref = read_curves(d)
    os.remove(os.path.join(d, "summary.json"))
    with open(os.path.join(d, "checkpoint.pt"), "wb") as f:
        f.write(b"not a checkpoint")
    with pytest.warns(UserWarning, match=r"ignoring checkpoint '.*checkpoint\.pt'"):
        run(cfg, d)
    assert torch.equal(read_curves(d), ref)


class _Payload:
    """Unpickling this runs code: it creates the directory ``path``."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (os.mkdir, (self.path,))


def test_crafted_checkpoint_runs_no_code_and_is_reported(tmp_path):
    """A checkpoint from storage others can write to is loaded with weights_only=True: a pickle
    that would run code is refused with a warning naming the file, and the run starts again."""
    d = tmp_path / "r"
    config = RunConfig("sac", "hard", 1, (0,))
    run_interrupted(config, d, after=1)  # leaves config.json and checkpoint.pt
    ckpt, evidence = d / "checkpoint.pt", tmp_path / "code-ran"
    torch.save({"config": config.to_dict(), "episodes_done": 1, "x": _Payload(evidence)}, ckpt)
    crafted = tmp_path / "crafted.pt"
    crafted.write_bytes(ckpt.read_bytes())
    with pytest.warns(UserWarning, match=r"ignoring checkpoint '.*checkpoint\.pt' \(Unpickling"):
        s = run(config, str(d))
    assert s["episodes_done"] == 1 and not evidence.exists()
    # The same file unpickled without the guard would have run the payload.
    torch.load(crafted, weights_only=False)
    assert evidence.exists()


def test_sharded_sweep_equals_unsharded_locally(tmp_path):
    """--shard-seeds: shards of one learner each, merged, give the unsharded cells' curves and
    rise_times.csv bit for bit (learners are independent of their batch position)."""
    from dynamlac_torch.experiments.runner import load_summary

    plain, sharded = str(tmp_path / "plain"), str(tmp_path / "sharded")
    run_sweep("fig2a", plain, seeds=2, jobs=1, progress=False, cells=TINY)
    run_sweep("fig2a", sharded, seeds=2, jobs=1, progress=False, cells=TINY, shard_seeds=1)
    for name in ("rise_times.csv",) + tuple(f"cells/{c.name}/curves.csv" for c in TINY):
        with open(os.path.join(plain, name)) as f, open(os.path.join(sharded, name)) as g:
            assert f.read() == g.read(), name
    for c in TINY:
        a = load_summary(os.path.join(plain, "cells", c.name))
        b = load_summary(os.path.join(sharded, "cells", c.name))
        assert b.pop("shards") == 2
        a.pop("wall_time_s"), b.pop("wall_time_s")
        assert a == b, c.name


def test_compare_partial_takes_a_sharded_cells_finished_shards(tmp_path, capsys):
    """``dynamlac compare --partial``: a cell with 2 of its 3 one-learner shards finished enters
    as those two learners — the rise-time stats and last-10 returns of an unsharded run of
    their seeds, the shards' summed wall time — labelled "(2 of 3 learners)"; without
    ``--partial`` the unfinished cell is refused, naming the option."""
    from dynamlac_torch.experiments.comparison import finished_shards, load_row

    cell = Cell("fig2a", "sac", "hard", 3)
    out = tmp_path / "split"
    kw = dict(seeds=3, jobs=1, progress=False, cells=[cell], shard_seeds=1)
    run_sweep("fig2a", str(out), shard_index=[2, 0], **kw)
    cell_dir = str(out / "cells" / cell.name)
    shards = finished_shards(cell_dir)
    assert [os.path.basename(d) for d in shards] == ["seeds_0-0", "seeds_2-2"]
    ref = str(tmp_path / "ref")
    run(cell_config(cell, [0, 2]), ref)
    got, want = load_row(cell_dir, partial=True), load_row(ref)
    assert got.label == "sac_hard (2 of 3 learners)"
    assert (got.first_above, got.k_in_a_row) == (want.first_above, want.k_in_a_row)
    assert got.last10_mean == want.last10_mean and got.episodes == want.episodes == 3
    walls = sum(load_summary(d)["wall_time_s"] for d in shards)
    assert got.wall_per_learner_episode_s == pytest.approx(walls / 6, rel=1e-12)
    with pytest.raises(FileNotFoundError, match="--partial"):
        load_row(cell_dir)
    assert (
        main(
            ["compare", f"SAC={cell_dir}", "ref=" + ref, "--out", str(tmp_path / "c"), "--partial"]
        )
        == 0
    )
    assert "| SAC (2 of 3 learners) | 3 |" in capsys.readouterr().out


def test_shard_index_runs_only_its_shards_and_the_last_merges(tmp_path):
    """--shard-index: two sittings, each running one shard of every cell, leave the first's
    cells unmerged and the second's merged — equal to a sweep run in one go."""
    from dynamlac_torch.experiments.runner import load_summary

    one, split = str(tmp_path / "one"), str(tmp_path / "split")
    run_sweep("fig2a", one, seeds=2, jobs=1, progress=False, cells=TINY, shard_seeds=1)
    res = run_sweep(
        "fig2a", split, seeds=2, jobs=1, progress=False, cells=TINY, shard_seeds=1, shard_index=[1]
    )
    assert res["cells"] == 0
    for c in TINY:
        shards = os.path.join(split, "cells", c.name, "shards")
        assert load_summary(os.path.join(shards, "seeds_1-1")) is not None
        assert not os.path.exists(os.path.join(shards, "seeds_0-0"))
    res = run_sweep(
        "fig2a", split, seeds=2, jobs=1, progress=False, cells=TINY, shard_seeds=1, shard_index=[0]
    )
    assert res["cells"] == 2
    for name in ("rise_times.csv",) + tuple(f"cells/{c.name}/curves.csv" for c in TINY):
        with open(os.path.join(one, name)) as f, open(os.path.join(split, name)) as g:
            assert f.read() == g.read(), name


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"shard_index": [0]}, "give shard_seeds"),
        ({"shard_seeds": 1, "shard_index": [-1]}, "shard_index"),
        ({"shard_seeds": 1, "shard_index": [2]}, r"shard_index must be in \[0, 1\].*got 2"),
    ],
)
def test_bad_shard_index_is_refused_before_anything_is_written(tmp_path, kwargs, match):
    out = tmp_path / "sw"
    with pytest.raises(ValueError, match=match):
        run_sweep("fig2a", str(out), seeds=2, jobs=1, progress=False, cells=TINY, **kwargs)
    assert not out.exists()


def test_work_another_shard_layout_would_not_resume_is_refused(tmp_path):
    """A cell's started shards are never silently redone: a rerun without --shard-seeds, or
    with another size, is refused before anything is written; an unsharded run in progress
    refuses sharding; a finished cell is skipped whatever the layout."""
    out = str(tmp_path / "sw")
    kw = dict(seeds=2, jobs=1, progress=False, cells=TINY[:1])
    run_sweep("fig2a", out, shard_seeds=1, shard_index=[1], **kw)
    cell = os.path.join(out, "cells", TINY[0].name)
    before = sorted(os.listdir(cell))
    for shard_seeds, what in ((None, "an unsharded run"), (2, "shards of 2")):
        with pytest.raises(
            ValueError,
            match=rf"cell 'sac_hard' has shards started .*\(seeds_1-1\) that {what} would "
            r"not resume; rerun with shard_seeds \(--shard-seeds\) 1",
        ):
            run_sweep("fig2a", out, shard_seeds=shard_seeds, **kw)
    assert sorted(os.listdir(cell)) == before  # nothing new (no unsharded config.json)
    run_sweep("fig2a", out, shard_seeds=1, **kw)  # the same layout finishes and merges it
    assert load_summary(cell) is not None
    run_sweep("fig2a", out, **kw)  # finished: skipped, whatever the layout

    other = str(tmp_path / "other")
    run_interrupted(cell_config(TINY[0], [0, 1]), os.path.join(other, "cells", "sac_hard"))
    with pytest.raises(ValueError, match="has an unsharded run in progress"):
        run_sweep("fig2a", other, shard_seeds=1, **kw)


def test_a_failing_cell_is_named_and_the_others_finish(tmp_path):
    from dynamlac_torch.experiments.sweep import SweepError

    out = tmp_path / "sw"
    bad = out / "cells" / TINY[0].name
    bad.mkdir(parents=True)
    (bad / "config.json").write_text('{"algorithm": "mlac"}')  # another run's directory
    with pytest.raises(SweepError, match=r"1 of 2 tasks failed.*\n  sac_hard: ValueError"):
        run_sweep("fig2a", str(out), seeds=1, jobs=1, progress=False, cells=TINY)
    assert (out / "cells" / TINY[1].name / "summary.json").exists()
    assert (out / "rise_times.csv").exists()


def test_local_pool_survives_a_worker_that_dies(tmp_path, monkeypatch):
    """A worker process that dies (the test-only exit after the first checkpoint) breaks the
    process pool; the cells it took down are run again alone, and the results equal a clean
    sweep's."""
    from dynamlac_torch.experiments.runner import TEST_EXIT_ENV

    clean, crashed = str(tmp_path / "clean"), str(tmp_path / "crashed")
    run_sweep("fig2a", clean, seeds=1, jobs=1, progress=False, cells=TINY)
    marker = tmp_path / "died"
    monkeypatch.setenv(TEST_EXIT_ENV, str(marker))
    run_sweep("fig2a", crashed, seeds=1, jobs=2, progress=False, cells=TINY)
    assert marker.exists()  # a worker did die
    with (
        open(os.path.join(clean, "rise_times.csv")) as f,
        open(os.path.join(crashed, "rise_times.csv")) as g,
    ):
        assert f.read() == g.read()

"""torchrl's deep baselines (soft actor-critic, TD3) on the paper's plant: parameters, one agent's
update, runs with result files, resume bit for bit, the CLI, the sweep and the comparison."""

import dataclasses
import json
import math
import os

import pytest
import torch
from conftest import run_interrupted
from tensordict import TensorDict

from dynamlac_torch.baselines import (
    DeepActorCritic,
    DeepRLParams,
    ObservationFeatures,
    greedy_return,
    run_learner,
)
from dynamlac_torch.envs import PendulumSwingUpEnv
from dynamlac_torch.experiments import RunConfig, run
from dynamlac_torch.experiments.runner import read_curves

ALGOS = ("torchrl_soft_ac", "torchrl_td3")
#: Small networks and batches: the behaviour under test, not the published sizes.
TINY = {"hidden": [16, 16], "batch_size": 16}


def test_params_validate_every_field_by_name():
    with pytest.raises(ValueError, match=r"^gamma must be in \(0, 1\)"):
        DeepRLParams(gamma=1.0)
    with pytest.raises(ValueError, match="updates_per_step"):
        DeepRLParams(updates_per_step=0)
    with pytest.raises(ValueError, match="warmup_frames"):
        DeepRLParams(warmup_frames=-1)
    with pytest.raises(ValueError, match=r"hidden\[1\]"):
        DeepRLParams(hidden=(16, 0))
    with pytest.raises(ValueError, match="polyak"):
        DeepRLParams(polyak=1.0)
    with pytest.raises(ValueError, match="features"):
        DeepRLParams(features="polar")
    with pytest.raises(ValueError, match=r"unknown torchrl-baseline parameter\(s\) \['gama'\]"):
        DeepRLParams.with_overrides({"gama": 0.9})
    assert DeepRLParams.with_overrides({"hidden": [8]}).hidden == (8,)


def test_run_config_refuses_what_does_not_apply_to_a_baseline():
    with pytest.raises(ValueError, match="^planning_steps does not apply to torchrl_td3"):
        RunConfig("torchrl-td3", "hard", 3, (0,), 8)
    with pytest.raises(ValueError, match="^reference_mode does not apply"):
        RunConfig("torchrl_soft_ac", "hard", 3, (0,), reference_mode=True)
    with pytest.raises(ValueError, match="must be 'float32'"):
        RunConfig("torchrl_td3", "hard", 3, (0,), dtype="float64")
    with pytest.raises(ValueError, match="unknown torchrl-baseline parameter"):
        RunConfig("torchrl_td3", "hard", 3, (0,), overrides={"critic_memory": 250})
    c = RunConfig("torchrl-soft-ac", "normal", 3, (0,))
    assert c.algorithm == "torchrl_soft_ac" and c.dtype == "float32" and c.is_deep
    assert "dtype" not in c.to_dict()  # the algorithm's own dtype is not written
    # The LLR learners' configuration files are unchanged (no dtype key at float64).
    assert "dtype" not in RunConfig("sac", "hard", 3, (0,)).to_dict()
    assert RunConfig("sac", "hard", 3, (0,)).dtype == "float64"


def test_trig_features_make_the_hanging_start_one_point():
    f = ObservationFeatures("trig", 12 * math.pi)
    a = f(torch.tensor([[math.pi, 1.0]]))
    b = f(torch.tensor([[-math.pi, 1.0]]))
    torch.testing.assert_close(a, b, atol=1e-6, rtol=0)
    assert a.shape == (1, 3)
    torch.testing.assert_close(a[0, 2], torch.tensor(1.0 / (12 * math.pi)))
    assert torch.equal(ObservationFeatures("raw", 1.0)(a[:, :2]), a[:, :2])


@pytest.mark.parametrize("algorithm", ALGOS)
def test_agent_acts_within_the_bound_and_greedy_is_deterministic(algorithm):
    torch.manual_seed(0)
    env = PendulumSwingUpEnv(1, 1.5, dtype=torch.float32)
    agent = DeepActorCritic(algorithm, DeepRLParams(hidden=(16,)), env)
    td = env.reset()
    td["observation"] = torch.tensor([[0.3, -20.0]])
    for _ in range(20):
        assert agent.explore(td.clone())["action"].abs().max() <= 1.5
    r1, r2 = greedy_return(agent.actor, env), greedy_return(agent.actor, env)
    assert r1 == r2 and -1e5 < r1 < 0


@pytest.mark.parametrize("algorithm", ALGOS)
def test_updates_fit_the_critic_on_a_fixed_batch(algorithm):
    """Gradient updates of torchrl's loss on one stored episode lower its critic loss."""
    torch.manual_seed(1)
    env = PendulumSwingUpEnv(1, 1.5, dtype=torch.float32)
    # γ = 0.5: the TD targets are short sums of rewards (≈ −80), reachable in 200 updates.
    agent = DeepActorCritic(algorithm, DeepRLParams(hidden=(32, 32), lr=3e-3, gamma=0.5), env)
    batch = env.rollout(100).reshape(-1)
    before = agent.update(batch)["loss_qvalue"]
    for _ in range(199):
        after = agent.update(batch)["loss_qvalue"]
    assert agent.updates == 200
    assert after < 0.05 * before


@pytest.mark.parametrize("algorithm", ALGOS)
def test_tiny_run_writes_results_and_resumes_bit_for_bit(algorithm, tmp_path):
    config = RunConfig(algorithm, "hard", 3, (0, 1), overrides=TINY)
    full = run(config, str(tmp_path / "full"))
    curves = read_curves(str(tmp_path / "full"))
    assert curves.shape == (2, 3) and torch.isfinite(curves).all() and (curves < 0).all()
    with open(tmp_path / "full" / "curves.csv") as f:
        assert len(f.read().splitlines()) == 1 + 6
    assert full["finished"] and len(full["learner_wall_s"]) == 2
    assert set(full["rise_times"]) >= {"first_above", "k_in_a_row"}
    # Interrupted inside learner 0 (after its episode 2) and again inside learner 1 (after its
    # episode 1 = learner-episode 4), then resumed: the same curves bit for bit.
    part = str(tmp_path / "part")
    run_interrupted(config, part, after=2)
    run_interrupted(config, part, after=4)
    assert not os.path.exists(os.path.join(part, "summary.json"))
    # The checkpoint holds the stored transitions, not the buffer's preallocated capacity
    # (10⁶ transitions, tens of MB).
    assert os.path.getsize(os.path.join(part, "checkpoint.pt")) < 2_000_000
    resumed = run(config, part)
    assert resumed["curves_sha256"] == full["curves_sha256"]
    # Learners are independent of each other: learner 1 alone equals learner 1 of the pair.
    alone = run(RunConfig(algorithm, "hard", 3, (1,), overrides=TINY), str(tmp_path / "alone"))
    assert read_curves(str(tmp_path / "alone"))[0].tolist() == curves[1].tolist()
    assert alone["finished"]


def test_warmup_frames_act_uniformly_at_random_and_skip_updates():
    seen = []

    def record(e, r, snapshot):
        seen.append(snapshot())

    params = DeepRLParams(hidden=(8,), batch_size=8, warmup_frames=200)
    run_learner("torchrl_td3", params, u_max=1.5, seed=3, episodes=3, on_episode=record)
    assert [s["agent"]["updates"] for s in seen] == [0, 0, 100]
    actions = TensorDict(seen[-1]["buffer"], batch_size=[300])["action"]
    # The first 200 frames are uniform on [-1.5, 1.5], not the squashed policy's output.
    assert actions[:200].abs().max() <= 1.5 and actions[:200].std() > 0.6


def test_cli_train_td3_writes_the_issue_files(tmp_path):
    """The issue's Done-when command, with torchrl's published network sizes."""
    from dynamlac_torch.cli import main

    out = str(tmp_path / "D")
    argv = ["train", "--algo", "torchrl-td3", "--setting", "hard", "--seeds", "2"]
    assert main([*argv, "--episodes", "3", "--out", out, "--quiet"]) == 0
    with open(os.path.join(out, "curves.csv")) as f:
        assert len(f.read().splitlines()) == 1 + 6
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    assert summary["config"]["algorithm"] == "torchrl_td3" and summary["episodes_done"] == 3
    assert os.path.exists(os.path.join(out, "checkpoint.pt"))
    with pytest.raises(SystemExit, match="--updates applies to dyna-sac/dyna-mlac"):
        main(["train", "--algo", "torchrl-td3", "--updates", "4", "--out", out])


def test_cli_set_overrides_reach_the_parameters(tmp_path, capsys):
    from dynamlac_torch.cli import main

    out = str(tmp_path / "s")
    argv = ["train", "--algo", "torchrl-soft-ac", "--seeds", "1", "--episodes", "1", "--quiet"]
    sets = ["--set", "hidden=[8]", "--set", "batch_size=8", "--set", "gamma=0.97"]
    assert main([*argv, *sets, "--out", out]) == 0
    with open(os.path.join(out, "config.json")) as f:
        assert json.load(f)["overrides"] == {"hidden": [8], "batch_size": 8, "gamma": 0.97}
    assert main([*argv, "--set", "gama=0.9", "--out", str(tmp_path / "t")]) == 2
    assert "unknown torchrl-baseline parameter(s) ['gama']" in capsys.readouterr().err


def test_baselines_sweep_and_comparison(tmp_path):
    from dynamlac_torch.experiments import run_sweep
    from dynamlac_torch.experiments.comparison import load_row, write_comparison
    from dynamlac_torch.experiments.grids import Cell, figure_cells

    tiny = tuple(TINY.items())
    cells = [
        Cell("baselines", "torchrl_td3", "hard", 2, None, tiny),
        Cell("baselines", "torchrl_soft_ac", "normal", 2, None, tiny, max_seeds=1),
    ]
    out = str(tmp_path / "sweep")
    res = run_sweep("baselines", out, seeds=2, jobs=1, progress=False, cells=cells)
    assert res["cells"] == 2
    with open(os.path.join(out, "cells", "torchrl_soft_ac_normal", "summary.json")) as f:
        assert json.load(f)["config"]["seeds"] == [0]  # max_seeds caps the cell
    report = (tmp_path / "sweep" / "report.md").read_text()
    assert "## hard setting (threshold -1700.0)" in report
    assert "## normal setting (threshold -1000.0)" in report
    assert "| torchrl_td3_hard | 2 |" in report
    # The full grid: both algorithms, both settings, 300 episodes, normal capped at 16 seeds.
    full = figure_cells("baselines", "full")
    assert {(c.algorithm, c.setting, c.episodes, c.max_seeds) for c in full} == {
        ("torchrl_soft_ac", "hard", 300, None),
        ("torchrl_td3", "hard", 300, None),
        ("torchrl_soft_ac", "normal", 300, 16),
        ("torchrl_td3", "normal", 300, 16),
    }
    row = load_row(os.path.join(out, "cells", "torchrl_td3_hard"))
    assert row.episodes == 2 and row.first_above.n_runs == 2
    assert row.wall_per_learner_episode_s > 0
    md, _ = write_comparison(
        {"td3": os.path.join(out, "cells", "torchrl_td3_hard")}, str(tmp_path / "cmp")
    )
    with open(md) as f:
        assert "| td3 | 2 |" in f.read()
    with pytest.raises(ValueError, match="share one setting"):
        write_comparison(
            {
                "a": os.path.join(out, "cells", "torchrl_td3_hard"),
                "b": os.path.join(out, "cells", "torchrl_soft_ac_normal"),
            },
            str(tmp_path / "cmp2"),
        )


def test_sensitivity_check_script_runs_its_cells(tmp_path):
    """docs/results/baselines_sensitivity/run.py: 16 cells named by their setting; one of them,
    one learner, one episode, runs with its γ, updates per step and warm-up."""
    import json
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    script = os.path.join(root, "docs", "results", "baselines_sensitivity", "run.py")
    out = tmp_path / "sens"
    cmd = [sys.executable, script, "--episodes", "1", "--seeds", "1", "--jobs", "1"]
    cmd += ["--out", str(out), "--only", "torchrl_td3_hard_g97_u4_w0"]
    subprocess.run(cmd, check=True, cwd=root, capture_output=True)
    with open(out / "sweep.json") as f:
        assert len(json.load(f)["cells"]) == 16
    done = os.listdir(out / "cells")
    assert done == ["torchrl_td3_hard_g97_u4_w0"]
    with open(out / "cells" / done[0] / "config.json") as f:
        config = json.load(f)
    assert config["seeds"] == [2000]
    assert config["overrides"] == {"gamma": 0.97, "updates_per_step": 4, "warmup_frames": 0}
    pick = subprocess.run(
        [sys.executable, script, "--pick", "--out", str(out)],
        check=True,
        cwd=root,
        capture_output=True,
        text=True,
    ).stdout
    assert "torchrl_td3: torchrl_td3_hard_g97_u4_w0 (provisional, 1/8" in pick
    assert "('updates_per_step', 4)" in pick
    assert "torchrl_soft_ac: no finished cell yet (0/8)" in pick
    # The other TD3 cells used up their one episode below the threshold: none can beat the
    # winner's 0/1, but none is beaten either (a tie may still win on rise time).
    import importlib.util

    from dynamlac_torch.experiments.comparison import load_row

    spec = importlib.util.spec_from_file_location("sensitivity_run", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    others = [c.name for c in mod.cells(1) if c.algorithm == "torchrl_td3" and c.name != done[0]]
    assert len(others) == 7
    for name in others:
        (out / "cells" / name).mkdir()
        (out / "cells" / name / "config.json").write_text(
            (out / "cells" / done[0] / "config.json").read_text()
        )
        state = {"finished": [[-4046.0]], "current": None, "learner_wall_s": [1.0]}
        torch.save(state, out / "cells" / name / "checkpoint.pt")
    assert "(provisional, 1/8;" in mod.pick(str(out), 1)["torchrl_td3"]
    # Had the finished cell converged its learner, nothing left could reach it.
    won = load_row(str(out / "cells" / done[0]))
    won = dataclasses.replace(
        won, first_above=dataclasses.replace(won.first_above, n_converged=1, mean=1.0)
    )
    mod.pick_setting = lambda rows: won
    assert (
        "(decided at 1/8: the unfinished cells can reach at most 0/1 converged;"
        in (mod.pick(str(out), 1)["torchrl_td3"])
    )
    bad = subprocess.run(
        [sys.executable, script, "--pick", "--out", str(tmp_path / "none")],
        cwd=root,
        capture_output=True,
        text=True,
    )
    assert bad.returncode != 0 and "--out" in bad.stderr and "sweep.json" in bad.stderr


def test_baseline_overrides_follow_the_committed_check():
    """An algorithm's full cells leave torchrl's published settings only for the sensitivity
    check's settled winner: ``BASELINE_OVERRIDES`` equals what the committed ``pick.txt`` names
    once its pick is final or decided, and stays empty while it is provisional."""
    import ast

    from dynamlac_torch.experiments.grids import BASELINE_ALGORITHMS, BASELINE_OVERRIDES

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    path = os.path.join(root, "docs", "results", "baselines_sensitivity", "pick.txt")
    with open(path) as f:
        lines = {line.split(":", 1)[0]: line for line in f.read().splitlines()}
    assert sorted(lines) == sorted(BASELINE_ALGORITHMS)
    for algo, line in lines.items():
        picked = ast.literal_eval(line.rsplit(" = ", 1)[1])
        settled = "(final;" in line or "(decided at " in line
        assert BASELINE_OVERRIDES[algo] == (picked if settled else ()), line


def test_steps_to_threshold_with_none_one_and_several_converged():
    """Env steps to the threshold: rise episodes × 100 control steps, with the 95% CI when it
    exists — one converged learner has none (it printed a TypeError before)."""
    from dynamlac_torch.experiments.comparison import ComparisonRow
    from dynamlac_torch.experiments.stats import cell_stats

    def steps(rises):
        fa = cell_stats(rises)
        return ComparisonRow("x", "hard", 300, fa, fa, -2000.0, None, 1.0).steps_to_threshold

    assert steps([None, None]) == "– (0/2)"
    assert steps([230, None]) == "23000"
    st = cell_stats([40, 60])
    want = f"5000 [{st.ci_low * 100:.0f}, {st.ci_high * 100:.0f}]"
    assert steps([40, 60]) == want and st.ci_low < 50 < st.ci_high


def test_pick_setting_ranks_by_converged_then_rise_then_last10():
    """The sensitivity check's rule: most converged, then lower mean rise time, then (nothing
    converged, or still tied) the higher last-10 greedy return; the first of equals wins."""
    from dynamlac_torch.experiments.comparison import ComparisonRow, pick_setting
    from dynamlac_torch.experiments.stats import CellStats

    def row(label, converged, mean, last10):
        fa = CellStats(8, converged, 8 - converged, converged / 8, mean, None, None, None, mean)
        return ComparisonRow(label, "hard", 100, fa, fa, last10, None, 1.0)

    never = [row("a", 0, None, -3900.0), row("b", 0, None, -3800.0), row("c", 0, None, -3850.0)]
    assert pick_setting(never).label == "b"
    assert pick_setting(never + [row("d", 1, 90.0, -3990.0)]).label == "d"
    fast = [row("e", 5, 40.0, -2000.0), row("f", 5, 30.0, -2500.0), row("g", 4, 10.0, -1500.0)]
    assert pick_setting(fast).label == "f"
    assert pick_setting([row("h", 0, None, -3800.0), row("i", 0, None, -3800.0)]).label == "h"
    with pytest.raises(ValueError, match="rows"):
        pick_setting([])

"""The named parameter sets: Table I (default) and the rates of the authors' ±3 V result files
(spec §14.4), through the presets, RunConfig, the Fig. 2b grid, the CLI and Hydra."""

import json
import os

import pytest

from dynamlac_torch.experiments import RunConfig
from dynamlac_torch.experiments.grids import figure_cells
from dynamlac_torch.params import fig2b_files_preset, get_preset, param_set_preset


@pytest.mark.parametrize(
    "algorithm, actor_lr, critic_lr",
    [("sac", 0.005, 0.1), ("mlac", 0.02, 0.1), ("dyna_sac", 0.03, 0.1), ("dyna_mlac", 0.03, 0.1)],
)
def test_fig2b_files_rates(algorithm, actor_lr, critic_lr):
    base = get_preset(algorithm)
    p = fig2b_files_preset(base)
    assert (p.learner.actor_lr, p.learner.critic_lr) == (actor_lr, critic_lr)
    assert p.learner.model_k == (9 if base.uses_model else base.learner.model_k)
    if base.planner is not None:
        assert p.planner.sim_actor_lr == actor_lr / 2 and p.planner.sim_critic_lr == critic_lr / 2
        assert p.planner.planning_steps == base.planner.planning_steps
    # Nothing else moves.
    same = {"actor_lr", "critic_lr", "model_k"}
    for f in base.learner.__dataclass_fields__:
        if f not in same:
            assert getattr(p.learner, f) == getattr(base.learner, f), f
    assert param_set_preset(base, "table1") is base


def test_run_config_param_set():
    c = RunConfig("dyna_mlac", "normal", 3, (0,), 16, param_set="fig2b_files")
    assert c.preset().learner.actor_lr == 0.03 and c.preset().planner.sim_critic_lr == 0.05
    assert c.preset().planner.planning_steps == 16
    assert c.to_dict()["param_set"] == "fig2b_files"
    assert "param_set" not in RunConfig("sac", "hard", 3, (0,)).to_dict()
    # Overrides apply after the parameter set.
    o = RunConfig("mlac", "normal", 3, (0,), overrides={"model_k": 12}, param_set="fig2b_files")
    assert o.preset().learner.model_k == 12 and o.preset().learner.actor_lr == 0.02
    with pytest.raises(ValueError, match="^param_set must be one of"):
        RunConfig("sac", "hard", 3, (0,), param_set="table2")
    with pytest.raises(ValueError, match="^param_set does not apply to torchrl_td3"):
        RunConfig("torchrl_td3", "hard", 3, (0,), param_set="fig2b_files")


def test_fig2b_grid_runs_the_files_rates_and_table_one_beside_them():
    cells = figure_cells("fig2b", "full")
    names = [c.name for c in cells]
    assert len(names) == len(set(names)) == 24
    table1 = [c for c in cells if c.param_set is None]
    assert sorted(c.name for c in table1) == ["mlac_normal_table1", "sac_normal_table1"]
    assert all(c.param_set == "fig2b_files" for c in cells if c not in table1)
    assert all(c.param_set is None for c in figure_cells("fig2a", "full"))
    # Fig. 2a's sweep.json is unchanged: no param_set key for Table I cells.
    assert "param_set" not in figure_cells("fig2a", "full")[0].to_dict()


def test_cli_params_flag(tmp_path):
    from dynamlac_torch.cli import main

    out = str(tmp_path / "r")
    argv = ["train", "--algo", "mlac", "--setting", "normal", "--seeds", "1", "--episodes", "1"]
    assert main([*argv, "--params", "fig2b-files", "--out", out, "--quiet"]) == 0
    with open(os.path.join(out, "config.json")) as f:
        assert json.load(f)["param_set"] == "fig2b_files"


def test_hydra_nodes_of_the_files_rates():
    pytest.importorskip("hydra")
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    import dynamlac_torch.configs  # noqa: F401  (registers the nodes)

    conf = os.path.join(os.path.dirname(os.path.dirname(__file__)), "dynamlac_torch", "conf")
    with initialize_config_dir(version_base="1.3", config_dir=conf):
        cfg = compose(
            "train",
            overrides=[
                "trainers=mlac",
                "trainer=mlac_fig2b_files",
                "trainer.episodes=1",
            ],
        )
    assert cfg.trainer.learner.actor_lr == 0.02 and cfg.trainer.learner.model_k == 9
    assert instantiate(cfg.trainer).learner.params.critic_lr == 0.1

"""Hydra configs: our nodes in torchrl's groups, the presets, overrides, the entry point."""

import os
import subprocess
import sys

import pytest

hydra = pytest.importorskip("hydra")
from hydra import compose, initialize_config_dir  # noqa: E402
from hydra.utils import instantiate  # noqa: E402

import dynamlac_torch.configs  # noqa: E402,F401
from dynamlac_torch.trainers import LLRActorCriticTrainer  # noqa: E402

CONF = os.path.join(os.path.dirname(os.path.dirname(__file__)), "dynamlac_torch", "conf")


def _compose(overrides, config_dir=CONF, name="train"):
    with initialize_config_dir(version_base="1.3", config_dir=config_dir):
        return compose(name, overrides=overrides)


@pytest.mark.parametrize(
    "preset, rule, dyna",
    [
        ("standard_ac", "sac", False),
        ("mlac", "mlac", False),
        ("dyna_standard_ac", "sac", True),
        ("dyna_mlac", "mlac", True),
    ],
)
def test_presets_instantiate_and_train(preset, rule, dyna):
    cfg = _compose(
        [f"trainers={preset}", "envs=pendulum_hard", "trainer.env.num_envs=2", "trainer.episodes=2"]
        + (["trainer.dyna.planning_steps=2"] if dyna else [])
    )
    trainer = instantiate(cfg.trainer)
    assert isinstance(trainer, LLRActorCriticTrainer)
    assert trainer.learner.rule == rule and trainer.learner.u_max == 1.5
    assert (trainer.planner_hook is not None) == dyna
    if dyna:
        assert trainer.planner_hook.planner.params.planning_steps == 2
    trainer.train()  # 2 learners × 200 steps = 400 frames
    assert trainer.collected_frames == 400 and trainer.learning_curves.shape == (2, 2)


def test_table_one_parameters_and_overrides():
    cfg = _compose(
        [
            "trainers=mlac",
            "trainer.env.num_envs=3",
            "trainer.learner.critic_k=15",
            "trainer.seed0=10",
        ]
    )
    trainer = instantiate(cfg.trainer)
    p = trainer.learner.params
    assert (p.critic_lr, p.actor_lr, p.critic_memory, p.critic_k) == (0.3, 0.03, 2000, 15)
    assert trainer.learner.seeds == [10, 11, 12] and trainer.learner.u_max == 1.5


@pytest.mark.parametrize("preset", ["standard_ac", "mlac", "dyna_standard_ac", "dyna_mlac"])
def test_every_parameter_is_reachable_with_the_dataclass_defaults(preset):
    """The trainer nodes hold every LearnerParams / PlannerParams field, with the presets'
    values (one source of truth), and any of them can be overridden."""
    from dataclasses import fields

    from dynamlac_torch.params import LearnerParams, PlannerParams, get_preset

    want = get_preset(preset)
    cfg = _compose([f"trainers={preset}"])
    node = cfg.trainer.learner
    for f in fields(LearnerParams):
        got = node[f.name]
        got = tuple(got) if isinstance(want.learner.__dict__[f.name], tuple) else got
        assert got == getattr(want.learner, f.name), f.name
    if want.planner is None:
        assert cfg.trainer.dyna is None
    else:
        assert {f.name for f in fields(PlannerParams)} <= set(cfg.trainer.dyna)
    overrides = [
        "trainer.learner.tree_rebuild_every=7",
        "trainer.learner.state_scale=[0.5,2.0]",
        "trainer.env.num_envs=1",
    ]
    if want.planner is not None:
        overrides += ["trainer.dyna.sim_gamma=0.9", "trainer.dyna.sim_sigma=0.5"]
    trainer = instantiate(_compose([f"trainers={preset}", *overrides]).trainer)
    p = trainer.learner.params
    assert p.tree_rebuild_every == 7 and p.state_scale == (0.5, 2.0)
    if want.planner is not None:
        planner = trainer.planner_hook.planner
        assert planner.params.sim_gamma == 0.9 and planner.sigma == 0.5


def test_composes_with_torchrl_nodes(tmp_path):
    """A user config in torchrl's style: our trainer and env nodes, torchrl's csv logger."""
    (tmp_path / "config.yaml").write_text(
        "defaults:\n"
        "  - trainer@trainer: dyna_mlac\n"
        "  - env@trainer.env: pendulum_swingup\n"
        "  - logger@trainer.logger: csv\n"
        "  - _self_\n"
        "trainer:\n"
        "  episodes: 1\n"
        "  env: {num_envs: 2}\n"
        "  dyna: {planning_steps: 1}\n"
        f"  logger: {{exp_name: run, log_dir: {tmp_path / 'logs'}}}\n"
    )
    cfg = _compose([], config_dir=str(tmp_path), name="config")
    trainer = instantiate(cfg.trainer)
    trainer.train()
    assert (tmp_path / "logs" / "run" / "scalars").is_dir()


def test_bad_values_named():
    cfg = _compose(["trainers=standard_ac", "trainer.learner.critic_k=5000"])
    with pytest.raises(Exception, match="critic_k"):
        instantiate(cfg.trainer)
    cfg = _compose(["trainers=dyna_mlac", "trainer.dyna.planning_steps=0"])
    with pytest.raises(Exception, match="planning_steps"):
        instantiate(cfg.trainer)


def test_entry_point_help_and_run(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    out = subprocess.run(
        [sys.executable, "-m", "dynamlac_torch.train", "--help"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for name in (
        "standard_ac",
        "dyna_mlac",
        "pendulum_swingup",
        "dyna_planning",
        "trainers:",
        "envs: pendulum_hard, pendulum_normal",
    ):
        assert name in out, name
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "dynamlac_torch.train",
            "trainers=dyna_mlac",
            "envs=pendulum_hard",
            "trainer.dyna.planning_steps=2",
            "trainer.episodes=1",
            "trainer.env.num_envs=2",
            f"hydra.run.dir={tmp_path}",
        ],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert '"episodes": 1' in res.stdout
    assert (tmp_path / "curves.json").exists()


def test_ill_typed_and_missing_fields_are_named(tmp_path):
    with pytest.raises(Exception, match="episodes"):
        _compose(["trainers=mlac", "trainer.episodes=many"])
    with pytest.raises(Exception, match="u_max"):
        _compose(["trainers=mlac", "trainer.env.u_max=high"])
    (tmp_path / "config.yaml").write_text(
        "defaults:\n  - trainer@trainer: dyna_mlac\n  - _self_\n"  # no env node
    )
    cfg = _compose([], config_dir=str(tmp_path), name="config")
    with pytest.raises(Exception, match="Missing mandatory value: trainer.env"):
        instantiate(cfg.trainer)

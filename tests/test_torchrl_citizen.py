"""The learners at torchrl's seams (issue 16): exploration types, batch shapes, ``.to()``."""

import copy

import pytest
import torch
from torchrl.envs import SerialEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from dynamlac_torch import LLR, ActorCriticLearner, PendulumSwingUpEnv, get_preset
from dynamlac_torch.envs import swingup_reward
from dynamlac_torch.planning import DynaPlanner, EpisodeTracker

F64, F32 = torch.float64, torch.float32


def trained(rule="sac", B=3, steps=60, dtype=F64, use_model=None):
    """B learners after ``steps`` real steps on the hard pendulum (memories partly filled)."""
    env = PendulumSwingUpEnv.hard(num_envs=B, dtype=dtype)
    learner = ActorCriticLearner(
        B,
        rule,
        get_preset(rule).learner,
        list(range(B)),
        u_max=env.u_max,
        dtype=dtype,
        use_model=use_model,
    )
    run_steps(learner, env, steps)
    return learner, env


def run_steps(learner, env, steps, planner=None):
    td = env.reset()
    episodes = EpisodeTracker(learner.num_learners)
    for _ in range(steps):
        td = learner.policy_module()(td)
        td = env.step(td)
        nxt = td["next"]
        learner.update(
            td["observation"],
            td["action"],
            td["exploration_noise"],
            nxt["reward"],
            nxt["observation"],
            nxt["done"],
        )
        restart, active = episodes.observe(nxt["done"].reshape(-1))
        if planner is not None:
            planner.plan(3, restart=restart, start_state=td["observation"], active=active)
        td = env.step_mdp(td) if not bool(nxt["done"].any()) else env.reset()
    return td


# 1. Exploration types ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kind", [ExplorationType.DETERMINISTIC, ExplorationType.MODE, ExplorationType.MEAN]
)
def test_policy_is_greedy_and_draws_nothing_when_not_exploring(kind):
    learner, env = trained()
    obs = env.reset()
    counter = learner.act_noise.counter
    with set_exploration_type(kind):
        a1 = learner.policy_module()(obs.clone())
        a2 = learner.policy_module()(obs.clone())
    assert torch.equal(a1["action"], a2["action"])
    assert torch.equal(a1["action"], learner.greedy(obs["observation"]))
    assert torch.equal(a1["exploration_noise"], torch.zeros(3, 1, dtype=F64))
    assert learner.act_noise.counter == counter


def test_policy_explores_under_random_and_rollout_is_greedy_under_deterministic():
    learner, env = trained()
    counter = learner.act_noise.counter
    with set_exploration_type(ExplorationType.RANDOM):
        td = learner.policy_module()(env.reset())
    assert learner.act_noise.counter == counter + 1
    assert not torch.equal(td["action"], td["action_mean"])
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        greedy = env.rollout(20, policy=learner.policy_module(), break_when_any_done=False)
    plain = env.rollout(20, policy=learner.greedy_module(), break_when_any_done=False)
    assert torch.equal(greedy["action"], plain["action"])
    assert learner.act_noise.counter == counter + 1


# 2. Batch shapes -------------------------------------------------------------------------------
def test_policy_accepts_any_leading_shape_with_b_elements():
    learner, _ = trained(B=4)
    twin = copy.deepcopy(learner)
    env = SerialEnv(2, lambda: PendulumSwingUpEnv.hard(num_envs=2))
    try:
        td = env.reset()
        assert td.batch_size == (2, 2)
        out = learner.policy_module()(td.clone())
        flat = twin.policy_module()(td.reshape(4).clone())
        # element [i, j] is learner 2·i + j (row-major)
        assert out["action"].shape == (2, 2, 1)
        assert torch.equal(out["action"].reshape(4, 1), flat["action"])
        assert torch.equal(out["exploration_noise"].reshape(4, 1), flat["exploration_noise"])
        roll = env.rollout(5, policy=learner.policy_module(), break_when_any_done=False)
        assert roll["action"].shape == (2, 2, 5, 1)
    finally:
        env.close()
    with pytest.raises(ValueError, match=r"observation must have shape \[\*batch, 2\] with 4"):
        learner.greedy(torch.zeros(3, 2, dtype=F64))
    with pytest.raises(ValueError, match="observation"):
        learner.act(torch.zeros(2, 3, 2, dtype=F64))


# 3. .to() moves and casts everything -----------------------------------------------------------
def test_llr_to_float32_queries_in_float32_and_drops_caches():
    g = torch.Generator().manual_seed(0)
    m = LLR(2, 30, 2, 1, 5)
    for _ in range(20):
        m.insert(
            torch.randn(2, 2, dtype=F64, generator=g), torch.randn(2, 1, dtype=F64, generator=g)
        )
    x = torch.randn(2, 2, dtype=F64, generator=g)
    ref = m.query(x).value
    m32 = copy.deepcopy(m).to(F32)
    assert m32.dtype == F32 and m32.inputs.dtype == F32
    ans = m32.query(x.to(F32))
    assert ans.value.dtype == F32
    torch.testing.assert_close(ans.value.double(), ref, rtol=1e-4, atol=1e-4)
    m32.insert(x.to(F32), torch.zeros(2, 1, dtype=F32))
    with pytest.raises(TypeError, match="float32"):
        m32.query(x)  # float64 queries are refused by name once the memory is float32
    back = m32.to(F64)
    assert back.query(x).value.dtype == F64


@pytest.mark.parametrize("rule", ["sac", "mlac"])
def test_trained_learner_and_planner_to_float32_and_back_keep_training(rule):
    learner, env = trained(rule, B=2, steps=40, use_model=True)
    planner = DynaPlanner(
        learner,
        get_preset("dyna_" + rule).planner,
        swingup_reward,
        env.observation_low,
        env.observation_high,
    )
    run_steps(learner, env, 10, planner)
    learner.to(F32)
    planner.to(F32)
    assert learner.dtype == F32 and planner.state.dtype == F32 and planner.var_limit.dtype == F32
    floats = [
        t for t in learner.state_dict().values() if torch.is_tensor(t) and t.is_floating_point()
    ]
    assert floats and all(t.dtype == F32 for t in floats)
    env32 = PendulumSwingUpEnv.hard(num_envs=2, dtype=F32)
    count = learner.critic.llr.count.clone()
    run_steps(learner, env32, 30, planner)
    assert bool((learner.critic.llr.count > count).all())
    assert planner.updates == 30 * 3 + 10 * 3
    learner.to(F64)
    planner.to(F64)
    run_steps(learner, env, 10, planner)
    assert learner.act_noise.next().dtype == F64
    # the planner's state_dict is nn.Module's: buffers plus the counters and the noise stream
    sd = planner.state_dict()
    assert {"state", "steps", "skipped", "restarts", "_extra_state"} <= set(sd)
    assert "var_limit" not in sd and not any(k.startswith("learner") for k in sd)


# 4. float32 end to end -------------------------------------------------------------------------
def test_torchrl_float32_mlp_policy_runs_on_the_float32_env_without_double_to_float():
    from torchrl.envs.utils import check_env_specs
    from torchrl.modules import MLP, Actor

    env = PendulumSwingUpEnv.hard(num_envs=4, dtype="float32")
    check_env_specs(env)
    policy = Actor(MLP(in_features=2, out_features=1, num_cells=[16]), in_keys=["observation"])
    td = env.rollout(10, policy=policy)
    assert td["next", "observation"].dtype == F32 and td["action"].dtype == F32


def test_cli_and_config_dtype_float32(tmp_path, capsys):
    import json

    from dynamlac_torch.cli import main
    from dynamlac_torch.trainers import make_trainer

    args = ["train", "--algo", "mlac", "--seeds", "2", "--episodes", "1", "--dtype", "float32"]
    assert main([*args, "--out", str(tmp_path), "--quiet"]) == 0
    capsys.readouterr()
    assert json.loads((tmp_path / "config.json").read_text())["dtype"] == "float32"
    ckpt = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert ckpt["learner"]["critic.llr.outputs"].dtype == F32
    trainer = make_trainer("dyna_sac", 2, planning_steps=2, episodes=1, dtype=F32)
    trainer.train()
    assert trainer.learner.dtype == F32 and trainer.learning_curves.shape == (2, 1)


def test_hydra_env_dtype_float32():
    pytest.importorskip("hydra")
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    import dynamlac_torch.configs  # noqa: F401

    conf = str(__import__("pathlib").Path(__file__).parents[1] / "dynamlac_torch" / "conf")
    with initialize_config_dir(version_base="1.3", config_dir=conf):
        cfg = compose(
            "train",
            overrides=["trainers=mlac", "trainer.env.num_envs=2", "trainer.env.dtype=float32"],
        )
    trainer = instantiate(cfg.trainer)
    assert trainer.learner.dtype == F32 and trainer.learner.critic.llr.inputs.dtype == F32
    cfg.trainer.dtype = "float64"
    with pytest.raises(Exception, match="must equal the env's dtype"):
        instantiate(cfg.trainer)


# 6. The Collector's policy-transform warning -----------------------------------------------------
def test_collector_default_path_is_quiet():
    import warnings

    from torchrl.collectors import Collector

    learner, env = trained(B=2, steps=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        col = learner.collector(env, total_frames=4)
        batches = list(col)
        col.shutdown()
    assert len(batches) == 2 and batches[0]["exploration_noise"].shape == (2, 1, 1)  # [B, T, 1]
    # what the flag silences: torchrl 0.15 asks for an InitTracker for any nn.Module policy
    with pytest.warns(FutureWarning, match="InitTracker"):
        Collector(env, learner.policy_module(), frames_per_batch=2, total_frames=2).shutdown()

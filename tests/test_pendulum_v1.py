"""Gymnasium's Pendulum-v1 for the learners (issue 18): transform, reward, evaluation, runs."""

import math

import numpy as np
import pytest
import torch
from conftest import run_interrupted

gym = pytest.importorskip("gymnasium")

from torchrl.envs.utils import check_env_specs  # noqa: E402

from dynamlac_torch import ActorCriticLearner, get_preset  # noqa: E402
from dynamlac_torch.envs.gym_pendulum import (  # noqa: E402
    AngleObservation,
    FixedStartEvaluator,
    make_pendulum_v1,
    pendulum_v1_reward,
)
from dynamlac_torch.envs.presets import get_env_preset  # noqa: E402
from dynamlac_torch.experiments import RunConfig, read_curves, run  # noqa: E402


def test_angle_observation_transform_and_specs():
    env = make_pendulum_v1(2, seed=3)
    check_env_specs(env)
    spec = env.observation_spec["observation"]
    assert spec.shape == (2, 2) and spec.dtype == torch.float64
    assert torch.allclose(spec.space.high[0], torch.tensor([math.pi, 8.0], dtype=torch.float64))
    td = env.rollout(5)
    obs = td["next", "observation"]
    assert bool((obs[..., 0].abs() <= math.pi).all()) and bool((obs[..., 1].abs() <= 8).all())
    t = AngleObservation((-8.0,), (8.0,))
    th = torch.tensor([[-3.0], [0.5], [3.1]], dtype=torch.float64)
    x = torch.cat([th.cos(), th.sin(), torch.ones_like(th)], dim=-1)
    assert torch.allclose(t._apply_transform(x), torch.cat([th, torch.ones_like(th)], -1))


def test_reward_and_evaluation_match_gymnasium():
    rng = np.random.default_rng(0)
    g = gym.make("Pendulum-v1").unwrapped
    g.reset(seed=0)
    for _ in range(50):
        state = np.array([rng.uniform(-6, 6), rng.uniform(-8, 8)])
        u = rng.uniform(-2.5, 2.5)
        g.state = state.copy()
        _, r, *_ = g.step(np.array([u], dtype=np.float32))
        ours = pendulum_v1_reward(
            torch.from_numpy(state[None]),
            torch.tensor([[float(np.float32(u))]], dtype=torch.float64),
        )
        assert ours.item() == pytest.approx(r, rel=1e-6, abs=1e-6)
    # An empty actor (π ≡ 0): the evaluation is Pendulum-v1 rolled out from the starts with u = 0.
    ev = FixedStartEvaluator(2, starts=3, seed=1, max_steps=50)
    learner = ActorCriticLearner(2, "sac", seeds=[0, 1], u_max=2.0)
    before = {k: v.clone() for k, v in learner.state_dict().items() if torch.is_tensor(v)}
    got = ev(learner)
    expected = []
    for th0, thd0 in ev.start_states:
        g.state = np.array([th0, thd0])
        expected.append(sum(g.step(np.zeros(1, dtype=np.float32))[1] for _ in range(50)))
    assert got.tolist() == pytest.approx([np.mean(expected)] * 2, rel=1e-9)
    assert torch.equal(ev(learner), got)  # the same starts every time
    for k, v in learner.state_dict().items():
        if torch.is_tensor(v):
            assert torch.equal(v, before[k]), k


def test_env_preset_parameters_and_unknown_env():
    ep = get_env_preset("gym:Pendulum-v1")
    lp = ep.apply(get_preset("dyna_mlac")).learner
    assert lp.state_scale == (math.pi / 10, 0.8) and lp.critic_lr == 0.3 and lp.actor_k == 10
    assert lp.critic_bounds[0] == pytest.approx(-16.3 / 0.03)
    assert RunConfig("mlac", "hard", 1, (0,), env="gym:Pendulum-v1").threshold == -400
    with pytest.raises(ValueError, match="env must be one of"):
        RunConfig("mlac", "hard", 1, (0,), env="gym:CartPole-v1")


def test_run_resumes_bitwise_on_pendulum_v1(tmp_path):
    cfg = RunConfig("dyna_sac", "hard", 2, (0, 1), planning_steps=2, env="gym:Pendulum-v1")
    full = run(cfg, str(tmp_path / "full"))

    run_interrupted(cfg, tmp_path / "cut")
    resumed = run(cfg, str(tmp_path / "cut"))
    assert torch.equal(read_curves(str(tmp_path / "cut")), read_curves(str(tmp_path / "full")))
    assert resumed["planning"] == full["planning"]

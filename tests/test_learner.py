"""ActorCriticLearner and its torchrl Trainer: protocol, determinism, batch invariance, learning."""

import gc

import pytest
import torch

from dynamlac_torch.envs import PendulumSwingUpEnv
from dynamlac_torch.learner import ActorCriticLearner
from dynamlac_torch.noise import ACT_STREAM, NoiseStream
from dynamlac_torch.params import MLAC, SAC, LearnerParams, get_preset
from dynamlac_torch.planning import EpisodeTracker
from dynamlac_torch.trainers import greedy_returns, make_trainer

F64 = torch.float64


def tensors(module):
    return {k: v for k, v in module.state_dict().items() if isinstance(v, torch.Tensor)}


def plain_loop(algorithm, seeds, episodes, setting="hard", planning_steps=None):
    """A plain Python driver of spec §8 (no Collector, no Trainer) for comparison."""
    from dynamlac_torch.planning import DynaPlanner
    from dynamlac_torch.trainers import env_reward_fn

    preset = get_preset(algorithm)
    if planning_steps is not None:
        preset = preset.with_planning_steps(planning_steps)
    u_max = {"hard": 1.5, "normal": 3.0}[setting]
    B = len(seeds)
    env, ev = PendulumSwingUpEnv(B, u_max), PendulumSwingUpEnv(B, u_max)
    learner = ActorCriticLearner(
        B, preset.rule, preset.learner, seeds, u_max=u_max, use_model=preset.uses_model
    )
    planner = None
    if preset.planner is not None:
        planner = DynaPlanner(
            learner, preset.planner, env_reward_fn(env), env.observation_low, env.observation_high
        )
    curves = []
    episodes_seen = EpisodeTracker(learner.num_learners)
    for _ in range(episodes):
        td = env.reset()
        for _t in range(100):
            a, _, eps = learner.act(td["observation"])
            td["action"] = a
            nxt = env.step(td)["next"]
            learner.update(
                td["observation"], a, eps, nxt["reward"], nxt["observation"], nxt["done"]
            )
            restart, active = episodes_seen.observe(nxt["done"].reshape(-1))
            if planner is not None:
                planner.plan(restart=restart, start_state=td["observation"], active=active)
            td = nxt.clone()
        curves.append(greedy_returns(learner, ev, 100))
    return torch.stack(curves, 1), learner


def test_noise_streams_batch_invariant():
    alone = NoiseStream([7], ACT_STREAM)
    batch = NoiseStream([3, 5, 7, 11], ACT_STREAM)
    a = torch.stack([alone.next() for _ in range(2100)])
    b = torch.stack([batch.next() for _ in range(2100)])
    assert torch.equal(a[:, 0], b[:, 2])
    assert not torch.equal(b[:, 0], b[:, 2])
    assert abs(a.mean().item()) < 0.1 and abs(a.std().item() - 1) < 0.1


def test_trainer_runs_through_torchrl_and_matches_plain_loop():
    trainer = make_trainer("sac", 2, [4, 9], setting="hard", episodes=2)
    trainer.train()
    curves, learner = plain_loop("sac", [4, 9], 2)
    assert trainer.learning_curves.shape == (2, 2)
    assert torch.equal(trainer.learning_curves, curves)
    assert torch.equal(trainer.learner.actor.llr.outputs, learner.actor.llr.outputs)
    assert torch.equal(trainer.learner.critic.llr.outputs, learner.critic.llr.outputs)


def test_trainer_matches_plain_loop_mlac():
    trainer = make_trainer("mlac", 2, [1, 2], setting="normal", episodes=2)
    trainer.train()
    curves, learner = plain_loop("mlac", [1, 2], 2, setting="normal")
    assert torch.equal(trainer.learning_curves, curves)
    assert torch.equal(trainer.learner.model.llr.outputs, learner.model.llr.outputs)


@pytest.mark.parametrize("algorithm", ["dyna_sac", "dyna_mlac"])
def test_trainer_matches_plain_loop_dyna(algorithm):
    """The Trainer (Collector, DynaPlanningHook with its episode bookkeeping) and a plain loop
    with an EpisodeTracker give the same curves and memories bit for bit, over an episode
    boundary (2 episodes: the rollouts restart at the second episode's start)."""
    trainer = make_trainer(algorithm, 2, [5, 6], setting="hard", episodes=2, planning_steps=3)
    trainer.train()
    curves, learner = plain_loop(algorithm, [5, 6], 2, planning_steps=3)
    assert torch.equal(trainer.learning_curves, curves)
    for name in ("actor", "critic", "model"):
        got = getattr(trainer.learner, name).llr.outputs
        assert torch.equal(got, getattr(learner, name).llr.outputs), name
    assert trainer.planner_hook.planner.restarts.min() >= 2  # both episode starts, at least


def test_trainer_logs_floats_and_keeps_no_tensor_per_step():
    """torchrl's own loss logging keeps a 0-dim tensor per key and step for the whole run (they
    fragmented the heap: an MLAC run grew by GBs); the trainer logs Python floats instead."""
    from torchrl.trainers import TrainerHookBase

    def live_tensors():
        gc.collect()
        return sum(issubclass(type(o), torch.Tensor) for o in gc.get_objects())

    counts = []

    class Census(TrainerHookBase):
        def __call__(self, batch=None):
            counts.append(live_tensors() if len(counts) in (99, 299) else None)

        def state_dict(self):
            return {}

        def load_state_dict(self, state_dict):
            pass

        def register(self, trainer, name="census"):
            trainer.register_op("post_steps", self)

    trainer = make_trainer("mlac", 2, [0, 1], setting="hard", episodes=3)
    Census().register(trainer)
    trainer.train()
    log = trainer._log_dict
    assert len(log["td_error_abs"]) == len(log["actor_step_abs"]) == 300
    assert all(type(v) is float for v in log["td_error_abs"] + log["actor_step_abs"])
    assert log["optim_steps"][-1] == 300
    # 200 more steps: at most a tensor per episode more (the greedy curves), none per step.
    assert counts[299] - counts[99] <= 2


@pytest.mark.parametrize("algorithm", ["sac", "mlac"])
def test_batch_invariance(algorithm):
    """Learner with seed 7 alone equals the same seed as one row of a batch of four."""
    big = make_trainer(algorithm, 4, [3, 5, 7, 11], setting="hard", episodes=2)
    big.train()
    one = make_trainer(algorithm, 1, [7], setting="hard", episodes=2)
    one.train()
    assert torch.equal(big.learning_curves[2], one.learning_curves[0])
    big_state = tensors(big.learner)
    for name, buf in tensors(one.learner).items():
        assert torch.equal(big_state[name][2], buf[0]), name


def test_same_seeds_reproduce_bitwise():
    a = make_trainer("mlac", 2, [0, 1], setting="hard", episodes=2)
    b = make_trainer("mlac", 2, [0, 1], setting="hard", episodes=2)
    a.train()
    b.train()
    assert torch.equal(a.learning_curves, b.learning_curves)


def test_greedy_evaluation_changes_nothing():
    trainer = make_trainer("mlac", 2, [0, 1], setting="hard", episodes=1)
    trainer.train()
    learner = trainer.learner
    before = {k: v.clone() for k, v in tensors(learner).items()}
    counter = learner.act_noise.counter
    r1 = greedy_returns(learner, PendulumSwingUpEnv(2, 1.5), 100)
    r2 = greedy_returns(learner, PendulumSwingUpEnv(2, 1.5), 100)
    assert torch.equal(r1, r2) and learner.act_noise.counter == counter
    for k, v in tensors(learner).items():
        assert torch.equal(v, before[k]), k


def test_policy_module_keys_and_noise():
    learner = ActorCriticLearner(3, "sac", seeds=[0, 1, 2], u_max=1.5)
    env = PendulumSwingUpEnv(3, 1.5)
    td = learner.policy_module()(env.reset())
    assert td["action"].shape == (3, 1) and td["exploration_noise"].shape == (3, 1)
    # Empty actor: π ≡ 0, so the action is the clamped noise and the noise is kept unclipped.
    assert torch.equal(td["action_mean"], torch.zeros(3, 1, dtype=F64))
    assert torch.equal(td["action"], td["exploration_noise"].clamp(-1.5, 1.5))


def test_traces_reset_at_episode_start():
    trainer = make_trainer("sac", 1, [0], setting="hard", episodes=1)
    trainer.train()
    assert torch.equal(
        trainer.learner.critic.traces, torch.zeros_like(trainer.learner.critic.traces)
    )
    # The next transition opens an episode.
    assert not hasattr(trainer.learner, "episode_step")


def test_reference_episode_end_changes_only_last_transition():
    p = LearnerParams(critic_lr=0.3, reference_episode_end=True)
    learner = ActorCriticLearner(1, "mlac", p, [0], u_max=1.5)
    s = torch.tensor([[-3.0, 0.5]], dtype=F64)
    s2 = torch.tensor([[-2.9, 0.6]], dtype=F64)
    learner.update(
        s,
        torch.zeros(1, 1, dtype=F64),
        torch.zeros(1, 1, dtype=F64),
        -torch.ones(1, 1, dtype=F64),
        s2,
        torch.tensor([True]),
    )
    # The fake last transition (s, u) → s is what the model stored.
    assert torch.allclose(learner.model.llr.outputs[0, 0], learner.normalize(s)[0])
    # ... and no planning follows it.
    tracker = EpisodeTracker(1, reference_episode_end=True)
    assert tracker.observe(torch.tensor([True]))[1].tolist() == [False]
    assert tracker.observe(torch.tensor([False]))[0].tolist() == [True]  # then a new episode


@pytest.mark.slow
@pytest.mark.parametrize("preset", [SAC, MLAC])
def test_learning_improves_normal_setting(preset):
    """4 learners × 40 episodes on ±3 V: the last five greedy returns beat the first clearly.

    Measured (seeds 0–3): SAC first ≈ −4500, last five ≈ −2000…−2900; MLAC first ≈ −4600,
    last five ≈ −2200…−3300. The bound asks for an improvement of 800 on the mean.
    """
    trainer = make_trainer(preset.name, 4, [0, 1, 2, 3], setting="normal", episodes=40)
    trainer.train()
    c = trainer.learning_curves
    first = c[:, 0].mean().item()
    last = c[:, -5:].mean().item()
    assert last > first + 800, (first, last)


@pytest.mark.parametrize(
    "kwargs, exc, field",
    [
        (dict(rule="td3"), ValueError, "rule"),
        (dict(seeds=[0]), ValueError, "seeds"),
        (dict(seeds=None), ValueError, "seeds"),
        (dict(num_learners=0), ValueError, "num_learners"),
        (dict(u_max=-1.0), ValueError, "u_max"),
        (dict(rule="mlac", use_model=False), ValueError, "use_model"),
        (dict(params="fast"), TypeError, "params"),
    ],
)
def test_learner_bad_arguments(kwargs, exc, field):
    args = dict(num_learners=2, rule="sac", seeds=[0, 1])
    args.update(kwargs)
    with pytest.raises(exc, match=field):
        ActorCriticLearner(**args)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(actor_lr=-0.1), "actor_lr"),
        (dict(gamma=1.5), "gamma"),
        (dict(lambda_=-0.1), "lambda_"),
        (dict(sigma=-1.0), "sigma"),
        (dict(critic_memory=1), "critic_memory"),
        (dict(critic_k=3000), "critic_k"),
        (dict(model_k=1), "model_k"),
        (dict(mlac_variant="fancy"), "mlac_variant"),
        (dict(actor_insert="other"), "actor_insert"),
        (dict(smoothing="both"), "smoothing"),
    ],
)
def test_params_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        LearnerParams(**kwargs)


def test_unknown_algorithm_and_update_inputs():
    with pytest.raises(ValueError, match="algorithm"):
        get_preset("ppo")
    assert get_preset("standard_ac") is SAC and get_preset("dyna-mlac").name == "dyna_mlac"
    learner = ActorCriticLearner(2, "sac", seeds=[0, 1])
    good = torch.zeros(2, 2, dtype=F64)
    one = torch.zeros(2, 1, dtype=F64)
    with pytest.raises(ValueError, match="observation"):
        learner.update(
            torch.full((2, 2), float("nan"), dtype=F64),
            one,
            one,
            one,
            good,
            torch.zeros(2, dtype=torch.bool),
        )
    with pytest.raises(ValueError, match="action"):
        learner.update(
            good, torch.zeros(2, 2, dtype=F64), one, one, good, torch.zeros(2, dtype=torch.bool)
        )
    with pytest.raises(TypeError, match="reward"):
        learner.update(good, one, one, one.float(), good, torch.zeros(2, dtype=torch.bool))

"""Dyna planning: restarts, trust test, budget, planning reward, the hook, LearnedModelEnv."""

import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from dynamlac_torch.envs import LearnedModelEnv, PendulumSwingUpEnv, swingup_reward
from dynamlac_torch.learner import ActorCriticLearner
from dynamlac_torch.params import DYNA_MLAC, DYNA_SAC, PlannerParams
from dynamlac_torch.planning import DynaPlanner
from dynamlac_torch.trainers import make_trainer

F64 = torch.float64
OBS_LOW, OBS_HIGH = PendulumSwingUpEnv.observation_low, PendulumSwingUpEnv.observation_high


def trained_learner(rule="mlac", B=2, episodes=1, seeds=None):
    """Learners after one real episode of MLAC (the model holds 100 samples)."""
    preset = DYNA_MLAC if rule == "mlac" else DYNA_SAC
    trainer = make_trainer(
        preset.name, B, seeds or list(range(B)), setting="hard", episodes=episodes, planning_steps=1
    )
    trainer.train()
    return trainer.learner


def tensors(module):
    return {k: v.clone() for k, v in module.state_dict().items() if isinstance(v, torch.Tensor)}


class RewardSpy:
    def __init__(self):
        self.states = []

    def __call__(self, s, u):
        self.states.append(s.clone())
        return swingup_reward(s, u)


@pytest.mark.parametrize("rule", ["sac", "mlac"])
def test_restart_after_rollout_cap(rule):
    learner = trained_learner(rule)
    params = PlannerParams(trust_var_fraction=1e12, trust_mean_distance_limit=1e12)
    planner = DynaPlanner(learner, params, swingup_reward, OBS_LOW, OBS_HIGH)
    start = torch.tensor([[-3.0, 0.5], [-2.5, -1.0]], dtype=F64)
    yes, no = torch.ones(2, dtype=torch.bool), torch.zeros(2, dtype=torch.bool)
    planner.plan(1, restart=yes, start_state=start)  # as after the first step of an episode
    assert planner.steps.tolist() == [1, 1]
    planner.plan(98, restart=no, start_state=torch.zeros_like(start))  # not read: no restart
    assert planner.steps.tolist() == [99, 99]
    planner.plan(1, restart=no, start_state=start)  # the 100th simulated step restarts
    assert planner.steps.tolist() == [0, 0]
    assert torch.equal(planner.state, learner.normalize(start))
    assert planner.skipped.tolist() == [0, 0]
    assert planner.restarts.tolist() == [2, 2]  # the episode start and the cap


@pytest.mark.parametrize("rule", ["sac", "mlac"])
def test_untrusted_predictions_restart_and_count_as_skipped(rule):
    learner = trained_learner(rule)
    params = PlannerParams(trust_var_fraction=1e-300)
    planner = DynaPlanner(learner, params, swingup_reward, OBS_LOW, OBS_HIGH)
    before = tensors(learner)
    planner.plan(
        7, restart=torch.ones(2, dtype=torch.bool), start_state=torch.zeros(2, 2, dtype=F64)
    )
    assert planner.updates == 7 and planner.noise.counter == 7  # skipped iterations count
    assert planner.skipped.tolist() == [7, 7]
    assert planner.steps.tolist() == [0, 0]
    for k, v in tensors(learner).items():  # no memory changes
        assert torch.equal(v, before[k]), k


def test_trust_test_formula():
    learner = ActorCriticLearner(1, "mlac", seeds=[0], u_max=1.5)
    planner = DynaPlanner(learner, PlannerParams(), swingup_reward, OBS_LOW, OBS_HIGH)
    assert torch.allclose(planner.var_limit, torch.tensor([0.2, 0.24], dtype=F64))
    k = torch.tensor([10])
    ok = planner.trusted(torch.tensor([[0.19, 0.23]], dtype=F64), torch.tensor([6.4], dtype=F64), k)
    assert ok.tolist() == [True]
    assert planner.trusted(
        torch.tensor([[0.21, 0.1]], dtype=F64), torch.tensor([1.0]), k
    ).tolist() == [False]
    assert planner.trusted(
        torch.tensor([[0.1, 0.1]], dtype=F64), torch.tensor([6.6]), k
    ).tolist() == [False]
    assert planner.trusted(
        torch.full((1, 2), math.inf, dtype=F64), torch.tensor([1.0]), k
    ).tolist() == [False]


@pytest.mark.parametrize("on_next", [False, True])
def test_planning_reward_state(on_next):
    learner = trained_learner("sac")
    params = PlannerParams(
        trust_var_fraction=1e12,
        trust_mean_distance_limit=1e12,
        planning_reward_on_next_state=on_next,
    )
    spy = RewardSpy()
    planner = DynaPlanner(learner, params, spy, OBS_LOW, OBS_HIGH)
    start = torch.tensor([[-3.0, 0.5], [-2.5, -1.0]], dtype=F64)
    planner.plan(1, restart=torch.ones(2, dtype=torch.bool), start_state=start)
    s0 = planner.state.clone()
    pred_before = None
    if on_next:
        # ŝ' of the next iteration, from the memories as they are before it.
        mean, _ = learner.actor.query(s0)
        eps = planner.sigma * planner.noise._block[:, planner.noise.counter % 1024][:, None]
        a = (mean + eps).clamp(-1.5, 1.5)
        pred_before = learner.model.query(s0, a).next_state
    planner.step()
    want = learner.denormalize(pred_before if on_next else s0)
    assert torch.allclose(spy.states[-1], want, atol=1e-12)


def test_hook_fires_once_per_control_step():
    trainer = make_trainer("dyna_sac", 2, [0, 1], setting="hard", episodes=1, planning_steps=3)
    trainer.train()
    hook = trainer.planner_hook
    assert hook.calls == 100
    assert hook.planner.updates == 300 and hook.planner.noise.counter == 300
    assert trainer.learner.act_noise.counter == 100


@pytest.mark.parametrize("dyna, plain", [("dyna_sac", "sac"), ("dyna_mlac", "mlac")])
def test_disabled_planner_reproduces_non_dyna(dyna, plain):
    a = make_trainer(dyna, 2, [3, 4], setting="hard", episodes=2, planning_steps=4)
    a.planner_hook.enabled = False
    a.train()
    b = make_trainer(plain, 2, [3, 4], setting="hard", episodes=2)
    b.train()
    assert torch.equal(a.learning_curves, b.learning_curves)
    assert torch.equal(a.learner.actor.llr.outputs, b.learner.actor.llr.outputs)
    assert torch.equal(a.learner.critic.llr.outputs, b.learner.critic.llr.outputs)


def test_planning_batch_invariance():
    big = make_trainer("dyna_mlac", 3, [5, 7, 9], setting="hard", episodes=1, planning_steps=4)
    big.train()
    one = make_trainer("dyna_mlac", 1, [7], setting="hard", episodes=1, planning_steps=4)
    one.train()
    assert torch.equal(big.learning_curves[1], one.learning_curves[0])
    assert torch.equal(big.learner.critic.llr.outputs[1], one.learner.critic.llr.outputs[0])
    assert big.planner_hook.planner.skipped[1] == one.planner_hook.planner.skipped[0]


def test_hook_state_roundtrip():
    trainer = make_trainer("dyna_mlac", 2, [0, 1], setting="hard", episodes=1, planning_steps=2)
    trainer.train()
    hook = trainer.planner_hook
    state = hook.state_dict()
    other = make_trainer("dyna_mlac", 2, [0, 1], setting="hard", episodes=1, planning_steps=2)
    other.planner_hook.load_state_dict(state)
    p, q = hook.planner, other.planner_hook.planner
    assert torch.equal(p.state, q.state) and torch.equal(p.steps, q.steps)
    assert p.noise.counter == q.noise.counter and other.planner_hook.calls == hook.calls
    assert {"planning_updates", "planning_skipped", "planning_restarts"} <= set(hook.log())


def test_planner_bad_arguments():
    sac_only = ActorCriticLearner(1, "sac", seeds=[0])
    with pytest.raises(ValueError, match="process model"):
        DynaPlanner(sac_only, PlannerParams(), swingup_reward, OBS_LOW, OBS_HIGH)
    with pytest.raises(ValueError, match="planning_steps"):
        PlannerParams(planning_steps=0)
    from dynamlac_torch.trainers import DynaPlanningHook

    with pytest.raises(TypeError, match="planner must be a DynaPlanner"):
        DynaPlanningHook(None)
    planner = DynaPlanner(
        ActorCriticLearner(1, "mlac", seeds=[0]), PlannerParams(), swingup_reward, OBS_LOW, OBS_HIGH
    )
    with pytest.raises(ValueError, match="updates_per_step"), pytest.warns(DeprecationWarning):
        DynaPlanningHook(planner, 0)
    with pytest.raises(ValueError, match="restart="):
        planner.plan(1)
    with pytest.raises(ValueError, match="start_state must have shape"):
        planner.plan(
            1, restart=torch.ones(1, dtype=torch.bool), start_state=torch.zeros(2, 2, dtype=F64)
        )
    with pytest.raises(ValueError, match="planning"):
        make_trainer("sac", 1, [0], planning_steps=4)


def test_learned_model_env_specs_and_rollout():
    learner = trained_learner("mlac")
    env = LearnedModelEnv(
        learner.model, swingup_reward, state_scale=learner.params.state_scale, u_max=1.5
    )
    check_env_specs(env)
    td = env.rollout(20, policy=learner.greedy_module(), break_when_any_done=False)
    assert td.batch_size == (2, 20)
    # Step 0 equals the model's prediction at the start state and the greedy action.
    s0 = learner.normalize(td["observation"][:, 0])
    pred = learner.model.query(s0, td["action"][:, 0])
    assert torch.allclose(td["next", "observation"][:, 0], learner.denormalize(pred.next_state))
    want_r = swingup_reward(td["next", "observation"][:, 0], td["action"][:, 0])
    assert torch.allclose(td["next", "reward"][:, 0], want_r)


@pytest.mark.slow
def test_dyna_mlac_learns_hard_setting():
    """Dyna-MLAC, P = 16, ±1.5 V, 8 learners, ≤ 25 episodes: planning makes the hard setting quick.

    The paper: 31/32 within 150 episodes, mean rise time 30.5. Our 32-seed Fig. 2a cells
    (docs/results/fig2a): Dyna-MLAC's seeds 0–7 reach −1700 after 8, 12, 15, 21, 26, 26 and 32
    episodes (one never); no seed of MLAC without planning reaches it in fewer than 27. So at
    least 3 of 8 within 25 episodes is what planning buys. Training stops as soon as 3 have
    (measured here: 3 after 14 episodes, about 150 s on one core; 5 after 23).
    """

    def three_reached(curves):
        return int((curves >= -1700).any(dim=1).sum()) >= 3

    trainer = make_trainer(
        "dyna_mlac",
        8,
        list(range(8)),
        setting="hard",
        episodes=25,
        planning_steps=16,
        stop_rule=three_reached,
    )
    trainer.train()
    reached = (trainer.learning_curves >= -1700).any(dim=1)
    assert int(reached.sum()) >= 3, trainer.learning_curves.max(dim=1).values


def test_checkpoints_of_0_1_still_load():
    """0.1 kept the episode bookkeeping in the learner and had no tracker in the hook's state:
    such states load (the bookkeeping was saved at an episode end, where all restart)."""
    trainer = make_trainer("dyna_sac", 2, [0, 1], setting="hard", episodes=1, planning_steps=2)
    trainer.train()
    learner_state = dict(trainer.learner.state_dict())
    learner_state["episode_step"] = torch.zeros(2, dtype=torch.int64)
    learner_state["episode_start_state"] = torch.zeros(2, 2, dtype=F64)
    hook_state = trainer.planner_hook.state_dict()
    hook_state.pop("episodes")
    planner_state = dict(hook_state["planner"])
    planner_state.pop("start_state")
    hook_state["planner"] = planner_state
    other = make_trainer("dyna_sac", 2, [0, 1], setting="hard", episodes=1, planning_steps=2)
    other.learner.load_state_dict(learner_state)
    other.planner_hook.load_state_dict(hook_state)
    assert bool(other.planner_hook.episodes.starting.all())
    assert torch.equal(other.learner.critic.llr.outputs, trainer.learner.critic.llr.outputs)
    with pytest.raises(ValueError, match="planning_steps=2, this hook plans 3"):
        make_trainer(
            "dyna_sac", 2, [0, 1], setting="hard", episodes=1, planning_steps=3
        ).planner_hook.load_state_dict(trainer.planner_hook.state_dict())

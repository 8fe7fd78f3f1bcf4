"""Reference mode (issue 21): the preset that replays the authors' code, the action chosen
before planning, and the run configuration that carries them."""

import pytest
import torch

from dynamlac_torch import ActorCriticLearner, get_preset
from dynamlac_torch.envs import PendulumSwingUpEnv, swingup_reward
from dynamlac_torch.experiments import RunConfig, run
from dynamlac_torch.params import PlannerParams, reference_preset
from dynamlac_torch.planning import DynaPlanner, EpisodeTracker


@pytest.mark.parametrize("name", ["sac", "mlac", "dyna_sac", "dyna_mlac"])
def test_reference_preset_switches_every_artefact(name):
    base = get_preset(name)
    lp = reference_preset(base).learner
    assert lp.reference_episode_end and lp.smoothing == "sequential"
    assert lp.model_k == (10 if name == "dyna_mlac" else 9)
    assert lp.gamma == pytest.approx(0.97, abs=1e-7) and lp.gamma != 0.97  # single precision
    assert lp.search == ("reference_tree" if name == "dyna_sac" else "exact")
    assert lp.action_timing == ("before_planning" if name == "dyna_mlac" else "after_planning")
    assert lp.critic_lr == base.learner.critic_lr and lp.actor_lr == base.learner.actor_lr
    assert reference_preset(base).planner == base.planner


def _learner(timing: str) -> tuple[ActorCriticLearner, DynaPlanner, PendulumSwingUpEnv]:
    preset = get_preset("dyna_mlac")
    lp = preset.learner.__class__(**{**preset.learner.__dict__, "action_timing": timing})
    env = PendulumSwingUpEnv.hard(num_envs=3)
    learner = ActorCriticLearner(3, "mlac", lp, [4, 5, 6], u_max=env.u_max, use_model=True)
    planner = DynaPlanner(
        learner,
        PlannerParams(planning_steps=4),
        swingup_reward,
        env.observation_low,
        env.observation_high,
    )
    return learner, planner, env


def _td(env, a):
    from tensordict import TensorDict

    return TensorDict({"action": a}, batch_size=env.batch_size)


def test_before_planning_acts_with_the_pre_planning_mean():
    """With ``before_planning`` the action at t+1 is π(s_{t+1}) as it was before step t's
    planning (plus the same noise draw); with the default it is π after planning."""
    torch.manual_seed(0)
    for timing in ("after_planning", "before_planning"):
        learner, planner, env = _learner(timing)
        obs = env.reset()["observation"]
        episodes = EpisodeTracker(learner.num_learners)
        diffs, prev_before = 0, None
        for t in range(60):
            a, mean, eps = learner.act(obs)
            if prev_before is not None:
                expected = prev_before if timing == "before_planning" else learner.greedy(obs)
                assert torch.equal(mean, expected), (timing, t)
                diffs += int((prev_before != learner.greedy(obs)).any())
            td = env.step(_td(env, a))
            nxt = td["next", "observation"]
            learner.update(obs, a, eps, td["next", "reward"], nxt, td["next", "done"])
            prev_before = learner.greedy(nxt)
            restart, active = episodes.observe(td["next", "done"].reshape(-1))
            planner.plan(4, restart=restart, start_state=obs, active=active)
            obs = nxt
        assert diffs > 0  # planning did move the actor, so the two timings are distinguishable
        # One noise draw per real step either way; before planning the 61st is already drawn.
        assert learner.act_noise.state_dict()["counter"] == (
            61 if timing == "before_planning" else 60
        )


def test_before_planning_without_planning_is_bit_identical(tmp_path):
    """MLAC (no planner): choosing a_{t+1} right after the update changes nothing."""
    a = run(RunConfig("mlac", "hard", 2, (0, 1)), str(tmp_path / "a"))
    b = run(
        RunConfig("mlac", "hard", 2, (0, 1), overrides={"action_timing": "before_planning"}),
        str(tmp_path / "b"),
    )
    assert a["curves_sha256"] == b["curves_sha256"]


def test_run_config_reference_fields():
    plain = RunConfig("dyna_sac", "hard", 2, (0,), planning_steps=4)
    assert "reference_mode" not in plain.to_dict() and "planner_overrides" not in plain.to_dict()
    ref = RunConfig(
        "dyna_sac",
        "hard",
        2,
        (0,),
        planning_steps=4,
        reference_mode=True,
        planner_overrides={"sim_actor_lr": 0.015},
    )
    assert RunConfig.from_dict(ref.to_dict()) == ref
    preset = ref.preset()
    assert preset.learner.search == "reference_tree"
    assert preset.planner.sim_actor_lr == 0.015 and preset.planner.planning_steps == 4
    with pytest.raises(ValueError, match="planner_overrides"):
        RunConfig("dyna_sac", "hard", 2, (0,), planner_overrides={"sim_lr": 1.0})
    with pytest.raises(ValueError, match="planner_overrides"):
        RunConfig("sac", "hard", 2, (0,), planner_overrides={"sim_actor_lr": 1.0})
    with pytest.raises(ValueError, match="action_timing"):
        RunConfig("dyna_mlac", "hard", 2, (0,), overrides={"action_timing": "later"})


def test_default_config_matches_the_committed_cells():
    """New RunConfig fields at their defaults are left out of config.json, so the result
    folders of earlier versions still match (and resume)."""
    import json
    import os

    root = os.path.join(os.path.dirname(__file__), "..", "docs", "results", "fig2a", "cells")
    for cell, cfg in [
        ("sac_hard", RunConfig("sac", "hard", 300, tuple(range(32)))),
        ("dyna_mlac_hard_P64", RunConfig("dyna_mlac", "hard", 50, tuple(range(32)), 64)),
    ]:
        with open(os.path.join(root, cell, "config.json")) as f:
            assert json.load(f) == cfg.to_dict(), cell

"""Run one ablation arm of issue 21 (from the frozen worktree)."""
import json, sys, time
sys.path.insert(0, "/work/arms-wt")
import torch
torch.set_num_threads(1)
from dynamlac_torch.experiments import RunConfig, run

ARMS = {
    "dyna_sac_P512_reference": dict(algorithm="dyna_sac", planning_steps=512, episodes=30, reference_mode=True),
    "dyna_sac_P128_reference": dict(algorithm="dyna_sac", planning_steps=128, episodes=50, reference_mode=True),
    "dyna_mlac_P128_reference": dict(algorithm="dyna_mlac", planning_steps=128, episodes=50, reference_mode=True),
    "dyna_sac_P512_halved": dict(algorithm="dyna_sac", planning_steps=512, episodes=30,
                                 planner_overrides={"sim_actor_lr": 0.015, "sim_critic_lr": 0.1}),
    "dyna_mlac_P128_halved": dict(algorithm="dyna_mlac", planning_steps=128, episodes=50,
                                 planner_overrides={"sim_actor_lr": 0.015, "sim_critic_lr": 0.15}),
    "dyna_sac_P128_halved": dict(algorithm="dyna_sac", planning_steps=128, episodes=50,
                                 planner_overrides={"sim_actor_lr": 0.015, "sim_critic_lr": 0.1}),
    "dyna_sac_P512_stale_tree": dict(algorithm="dyna_sac", planning_steps=512, episodes=30,
                                     overrides={"search": "reference_tree", "tree_rebuild_every": 5}),
    "dyna_sac_P128_stale_tree": dict(algorithm="dyna_sac", planning_steps=128, episodes=50,
                                     overrides={"search": "reference_tree", "tree_rebuild_every": 5}),
    "dyna_mlac_P128_before_planning": dict(algorithm="dyna_mlac", planning_steps=128, episodes=50,
                                     overrides={"action_timing": "before_planning"}),
}
name = sys.argv[1]
seeds = tuple(range(1000, 1016))
cfg = RunConfig(setting="hard", seeds=seeds, **ARMS[name])
t = time.time()
s = run(cfg, f"/work/arms/{name}", on_episode=lambda e: print(name, "episode", e, round(time.time() - t), flush=True))
print(name, "done", s["stats"]["first_above"], round(time.time() - t), flush=True)

"""The ablation arms of issue 21: ``python docs/results/ablation/arms.py NAME [OUT] [FIRST-LAST]``.

Each arm is 16 learners (seeds 1000–1015, or the inclusive range FIRST-LAST, e.g. ``1016-1031``
for an arm's second half) on the hard setting; see PLAN.md for the decision rules fixed before
running. Run it from a frozen ``git worktree`` (one arm per core).
"""

import sys
import time

import torch

from dynamlac_torch.experiments import RunConfig, run

STALE = {"search": "reference_tree", "tree_rebuild_every": 5}
ARMS = {
    "dyna_sac_P512_reference": dict(
        algorithm="dyna_sac", planning_steps=512, episodes=30, reference_mode=True
    ),
    # Session 10: same-seed controls of the P = 128 arms (is their gain the mode or the seeds?).
    "dyna_mlac_P128_default": dict(algorithm="dyna_mlac", planning_steps=128, episodes=50),
    "dyna_sac_P128_default": dict(algorithm="dyna_sac", planning_steps=128, episodes=50),
    "dyna_sac_P128_reference": dict(
        algorithm="dyna_sac", planning_steps=128, episodes=50, reference_mode=True
    ),
    "dyna_mlac_P128_reference": dict(
        algorithm="dyna_mlac", planning_steps=128, episodes=50, reference_mode=True
    ),
    "dyna_sac_P512_stale_tree": dict(
        algorithm="dyna_sac", planning_steps=512, episodes=30, overrides=STALE
    ),
    "dyna_sac_P128_stale_tree": dict(
        algorithm="dyna_sac", planning_steps=128, episodes=50, overrides=STALE
    ),
    "dyna_mlac_P128_before_planning": dict(
        algorithm="dyna_mlac",
        planning_steps=128,
        episodes=50,
        overrides={"action_timing": "before_planning"},
    ),
    "dyna_sac_P512_halved": dict(
        algorithm="dyna_sac",
        planning_steps=512,
        episodes=30,
        planner_overrides={"sim_actor_lr": 0.015, "sim_critic_lr": 0.1},
    ),
    "dyna_mlac_P128_halved": dict(
        algorithm="dyna_mlac",
        planning_steps=128,
        episodes=50,
        planner_overrides={"sim_actor_lr": 0.015, "sim_critic_lr": 0.15},
    ),
}
# A reference arm with the sequential smoothing solved at once (same recurrence, rounding apart;
# about 2× cheaper at P = 512): the P = 512 arm in a session's time, and (session 10) whether
# the solver or the seeds separate the Dyna-MLAC P = 128 arm (loop) from its 32-seed cell.
for _arm in ("dyna_sac_P512_reference", "dyna_mlac_P128_reference"):
    ARMS[f"{_arm}_triangular"] = dict(ARMS[_arm], overrides={"smoothing_solver": "triangular"})
SEEDS = tuple(range(1000, 1016))

if __name__ == "__main__":
    torch.set_num_threads(1)
    name = sys.argv[1]
    out = sys.argv[2] if len(sys.argv) > 2 else f"runs/ablation/{name}"
    seeds = SEEDS
    if len(sys.argv) > 3:
        first, last = (int(v) for v in sys.argv[3].split("-"))
        seeds = tuple(range(first, last + 1))
    t0 = time.time()
    summary = run(
        RunConfig(setting="hard", seeds=seeds, **ARMS[name]),
        out,
        on_episode=lambda e: print(name, "episode", e, round(time.time() - t0), flush=True),
    )
    print(name, "done", summary["stats"]["first_above"], round(time.time() - t0), flush=True)

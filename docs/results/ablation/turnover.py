"""Memory turnover under planning (issue 21's per-update suspect): for Dyna-SAC at P, which
of the actor's and critic's 2000 rows were last written by a real step and which by a planning
iteration, how many planning inserts are accepted per real step, and how old the rows are.

    python docs/results/ablation/turnover.py P EPISODES [LEARNERS]   (seeds 0..LEARNERS-1)

It counts by wrapping ``LLR.insert`` and ``DynaPlanner.plan`` (nothing else changes).
"""

import collections
import sys

import torch

from dynamlac_torch import llr as llr_mod
from dynamlac_torch import planning
from dynamlac_torch.params import get_preset
from dynamlac_torch.trainers import make_trainer

REAL, PLAN = 0, 1


def main(P: int, episodes: int, B: int) -> None:
    torch.set_num_threads(1)
    state = {"phase": REAL, "step": 0}
    # id(memory) -> (memory, phase of each row's last write [B, N], real step of it [B, N])
    writes: dict[int, tuple] = {}
    counts: collections.Counter = collections.Counter()
    insert, plan = llr_mod.LLR.insert, planning.DynaPlanner.plan

    def counting_insert(self, x, y, mask=None, **kw):
        pos = insert(self, x, y, mask, **kw)
        if id(self) not in writes:
            shape = (self.batch_size, self.capacity)
            writes[id(self)] = (self, torch.full(shape, -1), torch.full(shape, -1))
        _, phase, when = writes[id(self)]
        ok = pos >= 0
        rows = torch.arange(self.batch_size)[ok]
        phase[rows, pos[ok]] = state["phase"]
        when[rows, pos[ok]] = state["step"]
        counts[(id(self), state["phase"], "accepted")] += int(ok.sum())
        tried = self.batch_size if mask is None else int(mask.sum())
        counts[(id(self), state["phase"], "tried")] += tried
        return pos

    def counting_plan(self, *a, **kw):
        state["phase"] = PLAN
        try:
            return plan(self, *a, **kw)
        finally:
            state["phase"] = REAL
            state["step"] += 1

    llr_mod.LLR.insert = counting_insert
    planning.DynaPlanner.plan = counting_plan
    preset = get_preset("dyna_sac").with_planning_steps(P)
    make_trainer(preset, B, list(range(B)), setting="hard", episodes=episodes).train()
    for key, (memory, phase, when) in writes.items():
        if memory.capacity != preset.learner.critic_memory:  # the actor and critic (model: 100)
            continue
        real = (phase == REAL).sum(1).double().mean().item()
        sim = (phase == PLAN).sum(1).double().mean().item()
        age = (state["step"] - when[phase >= 0]).double()
        per_step = counts[(key, PLAN, "accepted")] / max(1, state["step"]) / B
        print(
            f"P={P} mem(cap={memory.capacity}, in={memory.in_dim}) "
            f"count={int(memory.count.min())}: rows last written by real {real:.0f}, "
            f"by planning {sim:.0f}; accepted real {counts[(key, REAL, 'accepted')]}/"
            f"{counts[(key, REAL, 'tried')]}, planning {counts[(key, PLAN, 'accepted')]}/"
            f"{counts[(key, PLAN, 'tried')]} ({per_step:.1f} per real step per learner); "
            f"row age median {age.median().item():.0f} real steps, max {age.max().item():.0f}",
            flush=True,
        )


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]) if len(sys.argv) > 3 else 4)

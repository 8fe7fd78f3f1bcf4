"""Memory turnover under planning (issue 21's per-update suspect): for Dyna-SAC at P, which
of the actor's and critic's 2000 rows were last written by a real step and which by a planning
iteration, how many planning inserts are accepted per real step, and how old the rows are.

    python docs/results/ablation/turnover.py P EPISODES [LEARNERS]   (seeds 0..LEARNERS-1)

It counts by wrapping ``LLR.insert`` and ``DynaPlanner.plan`` (nothing else changes)."""
import sys, collections, torch
from dynamlac_torch import llr as llr_mod
from dynamlac_torch import planning
from dynamlac_torch.params import get_preset
from dynamlac_torch.trainers import make_trainer
torch.set_num_threads(1)
P = int(sys.argv[1]); E = int(sys.argv[2]); B = int(sys.argv[3]) if len(sys.argv) > 3 else 4
state = {"phase": "real", "step": 0}
writes = {}            # id(llr) -> tensor [B, N] of (phase code, step) of last write
counts = collections.Counter()
orig_insert = llr_mod.LLR.insert
def insert(self, x, y, mask=None, **kw):
    pos = orig_insert(self, x, y, mask, **kw)
    key = id(self)
    if key not in writes:
        writes[key] = (self, torch.full((self.batch_size, self.capacity), -1), torch.full((self.batch_size, self.capacity), -1))
    _, phase, when = writes[key]
    ok = pos >= 0
    b = torch.arange(self.batch_size)[ok]
    phase[b, pos[ok]] = 0 if state["phase"] == "real" else 1
    when[b, pos[ok]] = state["step"]
    counts[(key, state["phase"], "accepted")] += int(ok.sum())
    counts[(key, state["phase"], "tried")] += int(mask.sum()) if mask is not None else self.batch_size
    return pos
llr_mod.LLR.insert = insert
orig_plan = planning.DynaPlanner.plan
def plan(self, *a, **kw):
    state["phase"] = "plan"
    try:
        return orig_plan(self, *a, **kw)
    finally:
        state["phase"] = "real"; state["step"] += 1
planning.DynaPlanner.plan = plan
preset = get_preset("dyna_sac").with_planning_steps(P)
tr = make_trainer(preset, B, list(range(B)), setting="hard", episodes=E)
tr.train()
names = {}
for key, (obj, phase, when) in writes.items():
    if obj.capacity != preset.learner.critic_memory:  # the actor and critic (the model: 100)
        continue
    n = int(obj.count.min())
    filled = phase >= 0
    real = (phase == 0).sum(1).float().mean().item(); sim = (phase == 1).sum(1).float().mean().item()
    age = (state["step"] - when[filled]).float()
    if age.numel() == 0:
        age = torch.tensor([float("nan")])
    tried_p = counts[(key, "plan", "tried")]; acc_p = counts[(key, "plan", "accepted")]
    tried_r = counts[(key, "real", "tried")]; acc_r = counts[(key, "real", "accepted")]
    print(f"P={P} mem(cap={obj.capacity}, in={obj.in_dim}) count={n}: rows last written by real {real:.0f}, by planning {sim:.0f}; "
          f"accepted real {acc_r}/{tried_r}, planning {acc_p}/{tried_p} ({acc_p / max(1, state['step']) / B:.1f} per real step per learner); "
          f"row age median {age.median().item():.0f} real steps, max {age.max().item():.0f}", flush=True)

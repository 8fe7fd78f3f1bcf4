"""DynaPlanningHook: Dyna planning as a torchrl Trainer hook (SPEC.md §8, §9).

Registered at ``post_steps``, it runs ``updates_per_step`` planning iterations after each real
update (each collected batch is one control step of all B learners), so that the next real action
is chosen after that step's planning. Its rollout state and counters are saved with the trainer's
checkpoint; planning counts are logged at ``post_steps_log``.
"""

from __future__ import annotations

from typing import Any

from tensordict import TensorDictBase
from torchrl.trainers import Trainer, TrainerHookBase

from .._validation import check_int
from ..planning import DynaPlanner

__all__ = ["DynaPlanningHook"]


class DynaPlanningHook(TrainerHookBase):
    """Run P planning iterations per control step.

    Args:
        planner: the planner core of the trainer's learners.
        updates_per_step: P ≥ 1 (the paper's "updates per control step").
    """

    def __init__(self, planner: DynaPlanner, updates_per_step: int) -> None:
        self.planner = planner
        self.updates_per_step = check_int("updates_per_step", updates_per_step, 1)
        #: False turns the hook into a no-op (then Dyna-SAC / Dyna-MLAC are SAC / MLAC).
        self.enabled = True
        self.calls = 0

    def __call__(self) -> None:
        if not self.enabled:
            return
        self.planner.plan(self.updates_per_step)
        self.calls += 1

    def log(self, batch: TensorDictBase | None = None) -> dict[str, Any]:
        """Planning counters for the trainer's logger (means over learners)."""
        p = self.planner
        return {
            "planning_updates": float(p.updates),
            "planning_skipped": p.skipped.double().mean().item(),
            "planning_restarts": p.restarts.double().mean().item(),
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            "planner": self.planner.state_dict(),
            "calls": self.calls,
            "updates_per_step": self.updates_per_step,
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.planner.load_state_dict(state_dict["planner"])
        self.calls = int(state_dict["calls"])

    def register(self, trainer: Trainer, name: str = "dyna_planning") -> None:
        trainer.register_op("post_steps", self)
        trainer.register_op("post_steps_log", self.log)
        trainer.register_module(name, self)

"""DynaPlanningHook: Dyna planning as a torchrl Trainer hook (spec §8, §9).

It owns the planner's episode bookkeeping: a ``batch_process`` op records, from each collected
batch, which learners' transition opened an episode (an :class:`~dynamlac_torch.planning.
EpisodeTracker`) and its observation; at ``post_steps`` it runs the planner's P iterations
after the real update (each collected batch is one control step of all B learners), so that the
next real action is chosen after that step's planning. Its rollout state, bookkeeping and
counters are saved with the trainer's checkpoint; planning counts are logged at
``post_steps_log``.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.trainers import Trainer, TrainerHookBase

from .._validation import check_int
from ..planning import DynaPlanner, EpisodeTracker

__all__ = ["DynaPlanningHook"]


class DynaPlanningHook(TrainerHookBase):
    """Run P = ``planner.params.planning_steps`` planning iterations per control step.

    Args:
        planner: the planner core of the trainer's learners.
        updates_per_step: deprecated; P is ``PlannerParams.planning_steps`` (when given, it
            replaces the planner's P).
    """

    def __init__(self, planner: DynaPlanner, updates_per_step: int | None = None) -> None:
        if not isinstance(planner, DynaPlanner):
            raise TypeError(f"planner must be a DynaPlanner, got {type(planner).__name__}")
        if updates_per_step is not None:
            warnings.warn(
                "DynaPlanningHook(updates_per_step=...) is deprecated: P is "
                "PlannerParams.planning_steps",
                DeprecationWarning,
                stacklevel=2,
            )
            check_int("updates_per_step", updates_per_step, 1)
            planner.params = replace(planner.params, planning_steps=int(updates_per_step))
        self.planner = planner
        learner = planner.learner
        self.episodes = EpisodeTracker(
            learner.num_learners,
            reference_episode_end=learner.params.reference_episode_end,
            device=planner.state.device,
        )
        #: False turns the hook into a no-op (then Dyna-SAC / Dyna-MLAC are SAC / MLAC).
        self.enabled = True
        self.calls = 0
        self._pending: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None

    @property
    def updates_per_step(self) -> int:
        """P, the planner's ``params.planning_steps``."""
        return self.planner.params.planning_steps

    def observe(self, batch: TensorDictBase) -> TensorDictBase:
        """``batch_process`` op: the episode bookkeeping of the batch's transitions ([B] or
        [B, T]; with T > 1 a restart anywhere in the batch restarts, from the latest start)."""
        steps = batch.unsqueeze(1) if batch.batch_dims == 1 else batch
        restart = start = active = None
        for t in range(steps.shape[1]):
            step = steps[:, t]
            r, active = self.episodes.observe(step["next", "done"])
            obs = step["observation"]
            if restart is None:
                restart, start = r, obs
            else:
                restart, start = restart | r, torch.where(r[:, None], obs, start)
        self._pending = (restart, start, active)
        return batch

    def __call__(self) -> None:
        if self._pending is None:
            raise RuntimeError("DynaPlanningHook: no transition was observed before planning")
        restart, start, active = self._pending
        self._pending = None
        if not self.enabled:
            return
        self.planner.plan(restart=restart, start_state=start, active=active)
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
            "episodes": self.episodes.state_dict(),
            "calls": self.calls,
            "updates_per_step": self.updates_per_step,
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        saved = int(state_dict.get("updates_per_step", self.updates_per_step))
        if saved != self.updates_per_step:
            raise ValueError(
                f"checkpoint was made with planning_steps={saved}, this hook plans "
                f"{self.updates_per_step} per step"
            )
        self.planner.load_state_dict(state_dict["planner"])
        if "episodes" in state_dict:  # absent before 0.2: saved at an episode end (all start)
            self.episodes.load_state_dict(state_dict["episodes"])
        else:
            self.episodes.starting.fill_(True)
        self.calls = int(state_dict["calls"])

    def register(self, trainer: Trainer, name: str = "dyna_planning") -> None:
        trainer.register_op("batch_process", self.observe)
        trainer.register_op("post_steps", self)
        trainer.register_op("post_steps_log", self.log)
        trainer.register_module(name, self)

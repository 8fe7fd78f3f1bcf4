"""LearnedModelEnv: a TorchRL env that rolls out the learners' process models (interop, docs).

Row b of the batch steps learner b's :class:`~dynamlac_torch.approximators.ProcessModel`, so any
torchrl policy (e.g. :meth:`ActorCriticLearner.greedy_module`) can roll out the learned model
with ``env.rollout``. The Dyna planner itself does not use this env: its inner loop runs on plain
tensors (spec §9) and pays no TensorDict/EnvBase overhead per planning step.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .._validation import check_choice, check_int, check_positive, check_tensor
from ..approximators import ProcessModel

__all__ = ["LearnedModelEnv"]


class LearnedModelEnv(EnvBase):
    """Batched env whose transition is ŝ' = f̂(s, u) of B learned models.

    Keys: ``observation`` [B, n] (physical units, like the real env), ``action`` [B, 1],
    ``reward`` [B, 1], ``model_variance`` [B, n] and ``model_mean_distance`` [B, 1] (the model's
    trust diagnostics at (s, u)), ``done`` / ``terminated`` / ``truncated`` [B, 1].

    Args:
        model: the process models (batch B).
        reward_fn: r(s, u) on physical states [B, n] and actions [B, 1] → [B, 1].
        state_scale: s_n = s / state_scale (the learner's normalisation).
        u_max: action bound, V.
        start_state: physical start observation [n] (default: the pendulum's (−π, 0)).
        max_steps: truncation after this many steps.
        reward_on: ``"next"`` (like the real env: r on ŝ') or ``"current"`` (the planner's
            default: r on the state the action is taken in).
    """

    def __init__(
        self,
        model: ProcessModel,
        reward_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
        *,
        state_scale: Sequence[float],
        u_max: float,
        start_state: Sequence[float] | None = None,
        max_steps: int = 100,
        reward_on: str = "next",
    ) -> None:
        B = model.llr.batch_size
        n = model.state_dim
        dtype = model.llr.dtype
        device = model.llr.inputs.device
        super().__init__(device=device, batch_size=torch.Size([B]))
        self.model = model
        self.reward_fn = reward_fn
        self.u_max = check_positive("u_max", u_max)
        self.max_steps = check_int("max_steps", max_steps, 1)
        self.reward_on = check_choice("reward_on", reward_on, ("next", "current"))
        if len(state_scale) != n:
            raise ValueError(f"state_scale must have {n} entries, got {len(state_scale)}")
        self.dtype = dtype
        self._scale = torch.tensor(state_scale, dtype=dtype, device=device)
        if start_state is None:
            start_state = (-torch.pi, 0.0) if n == 2 else (0.0,) * n
        self._start = torch.tensor(start_state, dtype=dtype, device=device)
        bs = self.batch_size
        self.observation_spec = Composite(
            observation=Unbounded((*bs, n), dtype=dtype, device=device),
            model_variance=Unbounded((*bs, n), dtype=dtype, device=device),
            model_mean_distance=Unbounded((*bs, 1), dtype=dtype, device=device),
            shape=bs,
        )
        self.action_spec = Bounded(-self.u_max, self.u_max, (*bs, 1), dtype=dtype, device=device)
        self.reward_spec = Unbounded((*bs, 1), dtype=dtype, device=device)
        flag = Categorical(2, (*bs, 1), dtype=torch.bool, device=device)
        self.done_spec = Composite(
            done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=bs
        )
        self._state = self._start.expand(*bs, n).clone()
        self._steps = torch.zeros(bs, dtype=torch.int64, device=device)

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        bs = self.batch_size
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(bs)
        start = self._start.expand(*bs, -1)
        if mask is None:
            self._state, self._steps = start.clone(), torch.zeros_like(self._steps)
        else:
            self._state = torch.where(mask[:, None], start, self._state)
            self._steps = torch.where(mask, torch.zeros_like(self._steps), self._steps)
        n = self._state.shape[-1]
        zeros = torch.zeros((*bs, 1), dtype=torch.bool, device=self.device)
        return TensorDict(
            {
                "observation": self._state.clone(),
                "model_variance": torch.zeros(*bs, n, dtype=self.dtype, device=self.device),
                "model_mean_distance": torch.zeros(*bs, 1, dtype=self.dtype, device=self.device),
                "done": zeros,
                "terminated": zeros.clone(),
                "truncated": zeros.clone(),
            },
            batch_size=bs,
            device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action")
        check_tensor("action", action, shape=(*self.batch_size, 1), dtype=self.dtype)
        u = action.clamp(-self.u_max, self.u_max)
        pred = self.model.query(self._state / self._scale, u, diagnostics=True)
        nxt = pred.next_state * self._scale
        reward = self.reward_fn(nxt if self.reward_on == "next" else self._state, u)
        self._state = nxt.detach()
        self._steps = self._steps + 1
        truncated = (self._steps >= self.max_steps).unsqueeze(-1)
        variance = torch.nan_to_num(pred.variance, posinf=torch.finfo(self.dtype).max)
        mean_d = torch.nan_to_num(pred.mean_distance, posinf=torch.finfo(self.dtype).max)
        return TensorDict(
            {
                "observation": nxt,
                "reward": reward,
                "model_variance": variance,
                "model_mean_distance": mean_d[:, None],
                "done": truncated.clone(),
                "terminated": torch.zeros_like(truncated),
                "truncated": truncated,
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def _set_seed(self, seed: int | None) -> None:
        # The learned model is deterministic; nothing to seed.
        self._seed = seed

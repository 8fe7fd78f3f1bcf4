"""Dyna planning: persistent simulated rollouts on the learned model (spec §9).

After every real control step the planner runs P iterations for all B learners at once. Each
iteration explores from the current simulated state s̄ (ā = clamp(π(s̄) + ε̄)), asks the process
model for ŝ', and — where the model's answer is trusted — applies the learner's own rules
(simulated critic update, SAC or MLAC actor update) before moving on to s̄ ← ŝ'. The rollout
persists across control steps and restarts (s̄ ← the episode's start state, m ← 0) only at a real
episode start, on an untrusted prediction, and after ``rollout_max_steps`` simulated steps.
Which real transitions open an episode is the caller's bookkeeping (:class:`EpisodeTracker`,
owned by :class:`~dynamlac_torch.trainers.DynaPlanningHook` in a Trainer): :meth:`DynaPlanner.plan`
takes it as arguments.
Skipped (untrusted) iterations count toward P. Plain tensors only: no TensorDict per iteration.

Symbols: s̄ [B, n] simulated state (normalised), m [B] rollout step, ε̄ [B, 1] noise (V),
r̄ [B, 1] planning reward, δ̄ [B, 1] simulated TD error.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import nn

from ._validation import check_int, check_tensor
from .learner import ActorCriticLearner
from .noise import PLAN_STREAM, NoiseStream
from .params import PlannerParams
from .rules import StepSizes, mlac_gradient

__all__ = ["DynaPlanner", "EpisodeTracker", "RewardFn"]

#: r(s, u): physical state [B, n] and action [B, 1] (V) → reward [B, 1].
RewardFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


class DynaPlanner(nn.Module):
    """The Dyna planner core for B learners.

    A module whose state is buffers — ``state`` [B, n] (s̄, normalised), ``steps`` [B] (m),
    ``skipped`` [B] and ``restarts`` [B] counters, and the trust limits ``var_limit`` [n]
    (derived, not saved) — plus the update count and the ``plan`` noise stream as extra state,
    so ``state_dict``/``load_state_dict`` and ``.to(dtype/device)`` are nn.Module's own. The
    learners are referenced, not owned (they are not in this module's state_dict).

    Args:
        learner: the learners (must have a process model).
        params: planning parameters.
        reward_fn: the task's reward r(s, u) on physical states (for the pendulum
            :func:`~dynamlac_torch.envs.swingup_reward`).
        observation_low, observation_high: declared observation ranges (physical units), from
            which the trust test's variance limits are derived (spec §9.3).
    """

    def __init__(
        self,
        learner: ActorCriticLearner,
        params: PlannerParams,
        reward_fn: RewardFn,
        observation_low: Sequence[float],
        observation_high: Sequence[float],
    ) -> None:
        super().__init__()
        if learner.model is None:
            raise ValueError("Dyna planning needs a learner with a process model (use_model=True)")
        if not isinstance(params, PlannerParams):
            raise TypeError(f"params must be a PlannerParams, got {type(params).__name__}")
        n = learner.state_scale.numel()
        if len(observation_low) != n or len(observation_high) != n:
            raise ValueError(f"observation_low/high must have {n} entries each")
        self.__dict__["learner"] = learner  # referenced, not a submodule
        self.params = params
        self.reward_fn = reward_fn
        lp = learner.params
        #: the simulated update's step sizes and γ (no λ: the set update of spec §7.2)
        self.sizes = StepSizes(
            lp.actor_lr if params.sim_actor_lr is None else params.sim_actor_lr,
            lp.critic_lr if params.sim_critic_lr is None else params.sim_critic_lr,
            lp.gamma if params.sim_gamma is None else params.sim_gamma,
        )
        self.sigma = lp.sigma if params.sim_sigma is None else params.sim_sigma
        dev, dt = learner.state_scale.device, learner.dtype
        low = torch.tensor(observation_low, dtype=dt, device=dev)
        high = torch.tensor(observation_high, dtype=dt, device=dev)
        if not bool((high > low).all()):
            raise ValueError("observation_high must exceed observation_low in every dimension")
        B = learner.num_learners
        #: trust limits on the model's residual variance, normalised units [n]
        self.register_buffer(
            "var_limit",
            (high - low) / learner.state_scale * params.trust_var_fraction,
            persistent=False,
        )
        self.noise = NoiseStream(learner.seeds, PLAN_STREAM, dtype=dt, device=dev)
        n = learner.state_scale.numel()
        self.register_buffer("state", torch.zeros(B, n, dtype=dt, device=dev))
        #: s̄'s restart point: the current real episode's start state [B, n], normalised
        self.register_buffer("start_state", torch.zeros(B, n, dtype=dt, device=dev))
        self.register_buffer("steps", torch.zeros(B, dtype=torch.int64, device=dev))
        self.register_buffer("skipped", torch.zeros(B, dtype=torch.int64, device=dev))
        self.register_buffer("restarts", torch.zeros(B, dtype=torch.int64, device=dev))
        self.updates = 0

    def restart(self, mask: torch.Tensor) -> None:
        """s̄ ← the current real episode's start state, m ← 0, for learners in ``mask`` [B]."""
        self.state = torch.where(mask[:, None], self.start_state, self.state)
        self.steps = torch.where(mask, torch.zeros_like(self.steps), self.steps)

    def trusted(
        self, variance: torch.Tensor, mean_distance: torch.Tensor, k_eff: torch.Tensor
    ) -> torch.Tensor:
        """Trust test (spec §9.3): variance_d ≤ range_d ∀d, mean_distance/k_eff ≤ limit."""
        ok_var = (variance <= self.var_limit).all(dim=-1)
        per_k = mean_distance / k_eff.clamp(min=1).to(mean_distance.dtype)
        return ok_var & (per_k <= self.params.trust_mean_distance_limit) & (k_eff > 0)

    @torch.no_grad()
    def plan(
        self,
        iterations: int | None = None,
        *,
        restart: torch.Tensor | None = None,
        start_state: torch.Tensor | None = None,
        active: torch.Tensor | None = None,
    ) -> None:
        """Run the planning iterations that follow one real control step.

        Args:
            iterations: P (default ``params.planning_steps``).
            restart: [B] bool, the learners whose last real transition opened an episode: their
                rollouts restart from ``start_state`` (see :class:`EpisodeTracker`).
            start_state: [B, n] that transition's s_t in physical units (read where ``restart``).
            active: [B] bool learners that plan (default all; the reference's episode end
                turns planning off after an episode's fake last transition).
        """
        learner = self.learner
        B, n = learner.num_learners, learner.state_scale.numel()
        if restart is None or start_state is None:
            raise ValueError(
                "plan() needs restart= ([B] bool, the transition opened an episode) and "
                "start_state= ([B, n] its observation); EpisodeTracker.observe gives both"
            )
        iterations = self.params.planning_steps if iterations is None else iterations
        check_int("iterations", iterations, 0)
        check_tensor("restart", restart, shape=(B,), dtype=torch.bool)
        check_tensor("start_state", start_state, shape=(B, n), dtype=learner.dtype, finite=False)
        if active is None:
            active = torch.ones(B, dtype=torch.bool, device=self.state.device)
        check_tensor("active", active, shape=(B,), dtype=torch.bool)
        # (a) A real episode started with the last transition: rollouts restart from its start.
        self.start_state = torch.where(
            restart[:, None], learner.normalize(start_state), self.start_state
        )
        self.restart(restart)
        self.restarts += restart
        for _ in range(iterations):
            self.step(active)

    @torch.no_grad()
    def step(self, active: torch.Tensor | None = None) -> torch.Tensor:
        """One planning iteration for all learners; returns the trusted mask [B]."""
        learner, p = self.learner, self.params
        B = learner.num_learners
        if active is None:
            active = torch.ones(B, dtype=torch.bool, device=self.state.device)
        s = self.state
        eps = self.sigma * self.noise.next()[:, None]  # drawn even if the iteration is skipped
        mean, actor_q = learner.actor.query(s)
        a = (mean + eps).clamp(-learner.u_max, learner.u_max)
        grad = None
        if learner.rule == "sac":
            pred = learner.model.query(s, a, diagnostics=True)
        else:
            # One kNN call answers the critic at ŝ' (the gradient, and V' of the TD update)
            # and at s̄ (V of the TD update).
            grad = mlac_gradient(learner.model, learner.critic, s, a, td=True, diagnostics=True)
            pred = grad.prediction
        s_next = pred.next_state
        ok = self.trusted(pred.variance, pred.mean_distance, pred.k_eff) & active
        # All trusted (the usual case): no mask, so the memories' writes skip their mask ops.
        # One host read; the result is the same bit for bit.
        upd = None if bool(ok.all()) else ok
        reward_state = s_next if p.planning_reward_on_next_state else s
        r = self.reward_fn(learner.denormalize(reward_state), a)
        # The simulated update (spec §7.2): the learner's own rules, untraced TD.
        learner.apply_update(s, a, eps, r, s_next, self.sizes, actor_q, grad, mask=upd)
        # Advance trusted rollouts; restart untrusted ones and those that reached the cap.
        self.state = torch.where(ok[:, None], s_next, s)
        self.steps = torch.where(ok, self.steps + 1, self.steps)
        untrusted = active & ~ok
        capped = self.steps >= p.rollout_max_steps
        self.restart(untrusted | capped)
        self.updates += 1
        self.skipped += untrusted
        self.restarts += untrusted | capped
        return ok

    def _apply(self, fn, recurse=True):
        super()._apply(fn, recurse)
        self.noise.to(dtype=self.state.dtype, device=self.state.device)
        return self

    def get_extra_state(self) -> dict:
        return {"updates": self.updates, "noise": self.noise.state_dict()}

    def set_extra_state(self, state: dict) -> None:
        self.updates = int(state["updates"])
        self.noise.load_state_dict(state["noise"])

    def load_state_dict(self, state_dict, strict: bool = True, assign: bool = False):
        if "noise" in state_dict:  # the flat dict of versions before the planner was a module
            state_dict = {k: state_dict[k] for k in ("state", "steps", "skipped", "restarts")} | {
                "_extra_state": {"updates": state_dict["updates"], "noise": state_dict["noise"]}
            }
        if "start_state" not in state_dict:
            # Versions before 0.2 kept the start state in the learner. Their checkpoints were
            # written at episode ends, where the next transition restarts every rollout and
            # sets it, so any value stands in for it.
            state_dict = dict(state_dict) | {"start_state": torch.zeros_like(self.start_state)}
        return super().load_state_dict(state_dict, strict=strict, assign=assign)


class EpisodeTracker(nn.Module):
    """Which learners' real transition opens an episode: the planner's restart bookkeeping.

    A transition opens an episode when it is the first one seen or the previous one was done.
    State: ``starting`` [B] bool (a buffer, so checkpoints and ``.to()`` carry it).

    Args:
        num_learners: B.
        reference_episode_end: the reference's episode end (``LearnerParams``): no planning
            after an episode's last transition.
    """

    def __init__(
        self, num_learners: int, *, reference_episode_end: bool = False, device=None
    ) -> None:
        super().__init__()
        B = check_int("num_learners", num_learners, 1)
        self.reference_episode_end = bool(reference_episode_end)
        self.register_buffer("starting", torch.ones(B, dtype=torch.bool, device=device))

    def observe(self, done: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Record one real transition of every learner; returns (restart [B], active [B]).

        Args:
            done: [B] or [B, 1] bool, the transition closes its episode.
        """
        B = self.starting.numel()
        check_tensor("done", done, dtype=torch.bool)
        if done.numel() != B:
            raise ValueError(f"done must have {B} elements (one per learner), got {done.shape}")
        done = done.reshape(B)
        restart = self.starting
        self.starting = done.clone()
        active = ~(done & self.reference_episode_end)
        return restart, active

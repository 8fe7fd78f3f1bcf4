"""ActorCriticLearner: actor, critic and (optionally) process model for B learners (spec §8).

One class serves the four algorithms: ``rule`` picks the actor rule (``"sac"`` or ``"mlac"``);
``use_model`` (implied by MLAC, required by Dyna) keeps a process model that every real
transition is written to. Planning is not in here: :class:`~dynamlac_torch.planning.DynaPlanner`
drives the same rules on simulated steps.

TorchRL faces: :meth:`policy_module` — the greedy actor followed by
:class:`~dynamlac_torch.exploration.LLRGaussianExploration` (``observation`` → ``action``,
``action_mean``, ``exploration_noise``), exploring under ``ExplorationType.RANDOM`` and greedy
under ``DETERMINISTIC`` — and :meth:`greedy_module` (always noise-free π(s)).

Batch shapes: acting accepts observations ``[*batch, n]`` with B elements in ``batch``; element b
of the row-major order (``obs.reshape(B, n)[b]``) is learner b, so
``SerialEnv(2, PendulumSwingUpEnv(num_envs=2))`` (batch [2, 2]) maps [i, j] to learner 2·i + j.
The update takes the flat [B, ...] transition.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded, Composite, Unbounded

from ._validation import check_choice, check_int, check_positive, check_tensor
from .approximators import Actor, Critic, ProcessModel
from .exploration import LLRGaussianExploration
from .llr import LLRQuery
from .noise import ACT_STREAM, NoiseStream
from .params import ACTOR_RULES, LearnerParams
from .rules import (
    MLACGradient,
    MLACSettings,
    StepSizes,
    UpdateResult,
    actor_critic_update,
    mlac_gradient,
)

__all__ = ["ActorCriticLearner"]


class ActorCriticLearner(nn.Module):
    """B independent LLR actor-critic learners.

    Args:
        num_learners: B ≥ 1.
        rule: ``"sac"`` (standard actor-critic) or ``"mlac"`` (model-learning actor-critic).
        params: learner parameters (default: Table I SAC column; use a preset's ``learner``).
        seeds: B integer seeds ≥ 0, one per learner (required).
        u_max: action bound, V (take it from the env's action spec).
        use_model: keep and train a process model (default: only for MLAC; Dyna needs True).
        state_dim: observation dimension n (2 for the pendulum).
        angle_index: which state component is a periodic angle (None: none).
        dtype, device: of every memory.
    """

    def __init__(
        self,
        num_learners: int,
        rule: str = "sac",
        params: LearnerParams | None = None,
        seeds: Sequence[int] | None = None,
        *,
        u_max: float = 3.0,
        use_model: bool | None = None,
        state_dim: int = 2,
        angle_index: int | None = 0,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
    ) -> None:
        super().__init__()
        self.num_learners = check_int("num_learners", num_learners, 1)
        self.rule = check_choice("rule", rule, ACTOR_RULES)
        self.params = params if params is not None else LearnerParams()
        if not isinstance(self.params, LearnerParams):
            raise TypeError(f"params must be a LearnerParams, got {type(self.params).__name__}")
        if seeds is None:
            raise ValueError("seeds is required: one integer seed per learner")
        seeds = [int(s) for s in seeds]
        if len(seeds) != num_learners:
            raise ValueError(
                f"seeds must have num_learners={num_learners} entries, got {len(seeds)}"
            )
        self.seeds = seeds
        self.u_max = check_positive("u_max", u_max)
        if len(self.params.state_scale) != state_dim:
            raise ValueError(
                f"params.state_scale must have state_dim={state_dim} entries, "
                f"got {len(self.params.state_scale)}"
            )
        self.use_model = (rule == "mlac") if use_model is None else bool(use_model)
        if rule == "mlac" and not self.use_model:
            raise ValueError("use_model=False is not allowed with rule='mlac' (it needs a model)")
        p = self.params
        B = num_learners
        self.actor = Actor(B, u_max, p, state_dim=state_dim, dtype=dtype, device=device)
        self.critic = Critic(B, p, state_dim=state_dim, dtype=dtype, device=device)
        self.model = (
            ProcessModel(
                B, p, state_dim=state_dim, angle_index=angle_index, dtype=dtype, device=device
            )
            if self.use_model
            else None
        )
        self.register_buffer(
            "state_scale",
            torch.tensor(p.state_scale, dtype=dtype, device=device),
            persistent=False,
        )
        self.act_noise = NoiseStream(seeds, ACT_STREAM, dtype=dtype, device=device)
        #: ``action_timing="before_planning"``: the next step's (π(s'), ε, s', usable) chosen by
        #: :meth:`update`, before the planner changed the actor; None otherwise.
        self.pending_action: tuple[torch.Tensor, ...] | None = None
        # The update's constants, made once (not per step or planning iteration): the real
        # step's traced TD update, and the MLAC variant both kinds of step use.
        self.real_sizes = StepSizes(p.actor_lr, p.critic_lr, p.gamma, p.lambda_)
        self.mlac_settings = MLACSettings(p.mlac_variant, p.grondman_saturation)

    @property
    def dtype(self) -> torch.dtype:
        """The float dtype of every memory (follows ``.to(dtype)``)."""
        return self.state_scale.dtype

    def _apply(self, fn, recurse=True):
        # .to()/.double()/.cuda(): the buffers move with nn.Module; the plain-tensor state and
        # the noise streams follow them here.
        super()._apply(fn, recurse)
        dev, dt = self.state_scale.device, self.state_scale.dtype
        self.act_noise.to(dtype=dt, device=dev)
        if self.pending_action is not None:
            self.pending_action = tuple(
                t.to(dev, dt if t.is_floating_point() else None) for t in self.pending_action
            )
        return self

    # -- acting ---------------------------------------------------------------------------------
    def normalize(self, s: torch.Tensor) -> torch.Tensor:
        """s_n = s / state_scale (spec §4)."""
        return s / self.state_scale

    def denormalize(self, s_n: torch.Tensor) -> torch.Tensor:
        return s_n * self.state_scale

    def _check_obs(self, name: str, obs: torch.Tensor) -> None:
        check_tensor(
            name, obs, shape=(self.num_learners, self.state_scale.numel()), dtype=self.dtype
        )

    def _flat(
        self, name: str, x: torch.Tensor, width: int, *, finite: bool = True
    ) -> tuple[torch.Tensor, torch.Size]:
        """``x`` ``[*batch, width]`` with B elements in ``batch`` → ([B, width], ``batch``)."""
        check_tensor(name, x, dtype=self.dtype, finite=finite)
        lead = x.shape[:-1]
        if x.dim() < 2 or x.shape[-1] != width or lead.numel() != self.num_learners:
            raise ValueError(
                f"{name} must have shape [*batch, {width}] with {self.num_learners} elements in "
                f"*batch (one per learner, row-major), got {list(x.shape)}"
            )
        return x.reshape(self.num_learners, width), lead

    @torch.no_grad()
    def greedy(self, obs: torch.Tensor) -> torch.Tensor:
        """π(s) ``[*batch, 1]`` V: the clamped actor mean, no noise (evaluation).

        Args:
            obs: ``[*batch, n]`` observation in physical units, B elements in ``batch``.
        """
        flat, lead = self._flat("observation", obs, self.state_scale.numel())
        return self.actor(self.normalize(flat)).reshape(*lead, -1)

    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Exploring action for every learner (spec §6.4).

        Args:
            obs: ``[*batch, n]`` observation in physical units (B elements in ``batch``).

        Returns:
            action ``[*batch, 1]`` = clamp(π(s) + ε, ±u_max), action_mean π(s), ε unclipped.
        """
        return self.explore(obs, self.greedy(obs))

    @torch.no_grad()
    def explore(
        self, obs: torch.Tensor, mean: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Add this step's noise draw to the greedy ``mean`` = π(``obs``) ``[*batch, 1]``.

        Returns (action, action_mean, ε) like :meth:`act`; one draw per learner per call.
        """
        # The observation's values were checked where π(obs) was computed (greedy); here only
        # its shape matters (one host read fewer per control step).
        obs, lead = self._flat("observation", obs, self.state_scale.numel(), finite=False)
        mean, _ = self._flat("action", mean, 1)
        if self.pending_action is not None:
            # Chosen before planning (the reference's Dyna-MLAC): the noise was drawn then, and
            # the mean stands where this is the state it was chosen at (not after a reset).
            p_mean, eps, p_obs, usable = self.pending_action
            self.pending_action = None
            use = usable & (obs == p_obs).all(dim=-1)
            mean = torch.where(use[:, None], p_mean, mean)
        else:
            eps = self.params.sigma * self.act_noise.next()[:, None]
        action = (mean + eps).clamp(-self.u_max, self.u_max)
        return action.reshape(*lead, 1), mean.reshape(*lead, 1), eps.reshape(*lead, 1)

    def policy_module(self) -> TensorDictSequential:
        """The policy for torchrl: :meth:`greedy_module` then
        :class:`~dynamlac_torch.exploration.LLRGaussianExploration`.

        Under ``ExplorationType.RANDOM`` (the Collector's default, and outside any exploration
        context) it explores with the learners' ``act`` streams; under DETERMINISTIC, MODE or
        MEAN it is the greedy π(s) with ``exploration_noise`` 0 and draws nothing.

        It carries an output ``spec`` so that the Collector learns its keys from the spec
        instead of calling it once at construction (which would consume a noise draw).
        """
        module = TensorDictSequential(self.greedy_module(), LLRGaussianExploration(self))
        B, dev = self.num_learners, self.state_scale.device
        bounded = Bounded(-self.u_max, self.u_max, (B, 1), dtype=self.dtype, device=dev)
        module.spec = Composite(
            action=bounded,
            action_mean=bounded.clone(),
            exploration_noise=Unbounded((B, 1), dtype=self.dtype, device=dev),
            shape=(B,),
        )
        return module

    def collector(self, env, *, total_frames: int = -1, **kwargs):
        """A torchrl :class:`~torchrl.collectors.Collector` running :meth:`policy_module` on
        ``env`` (batch of B elements): each collected batch is one control step of all B learners.

        ``auto_register_policy_transforms`` defaults to False here: torchrl 0.15 warns
        (``FutureWarning``, "missing transforms required by the policy (InitTracker)") for any
        ``nn.Module`` policy on an env without an ``InitTracker``, because from 0.16 it appends
        one for recurrent policies. These learners keep no recurrent state, so no transform is
        needed and the flag only silences the warning. Other ``kwargs`` go to the Collector.
        """
        from torchrl.collectors import Collector

        kwargs.setdefault("auto_register_policy_transforms", False)
        kwargs.setdefault("frames_per_batch", env.batch_size.numel())
        return Collector(env, self.policy_module(), total_frames=total_frames, **kwargs)

    def greedy_module(self) -> TensorDictModule:
        """The greedy policy π(s) as a TensorDictModule (``observation`` → ``action``)."""
        return TensorDictModule(
            _Method(self, "greedy"), in_keys=["observation"], out_keys=["action"]
        )

    # -- learning -------------------------------------------------------------------------------
    @torch.no_grad()
    def update(
        self,
        obs: torch.Tensor,
        action: torch.Tensor,
        noise: torch.Tensor,
        reward: torch.Tensor,
        next_obs: torch.Tensor,
        done: torch.Tensor,
    ) -> dict[str, torch.Tensor]:
        """The real per-step update of spec §8 for every learner.

        Args:
            obs: [B, n] s_t, physical units.
            action: [B, 1] executed a_t, V.
            noise: [B, 1] unclipped ε_t drawn for a_t.
            reward: [B, 1] r_{t+1}.
            next_obs: [B, n] s_{t+1}.
            done: [B] or [B, 1] bool, the episode ends with this transition (truncation:
                the critic still bootstraps on V(s_{t+1})).

        Returns:
            metrics: ``td_error`` [B, 1] and ``actor_step`` [B, 1].
        """
        self._check_obs("observation", obs)
        self._check_obs("next_observation", next_obs)
        B = self.num_learners
        check_tensor("action", action, shape=(B, 1), dtype=self.dtype)
        check_tensor("exploration_noise", noise, shape=(B, 1), dtype=self.dtype)
        check_tensor("reward", reward, shape=(B, 1), dtype=self.dtype)
        done = done.reshape(B).to(torch.bool)
        p = self.params
        s, s2 = self.normalize(obs), self.normalize(next_obs)
        s2_real = s2
        ref_end = done & p.reference_episode_end
        if p.reference_episode_end:
            # Reference (spec §10): the last update used s' = s (and no planning followed:
            # the planner's caller skips it, see EpisodeTracker).
            s2 = torch.where(ref_end[:, None], s, s2)
        _, actor_q = self.actor.query(s)
        gradient = None
        if self.rule == "mlac":
            # Model queried before this transition is written, the critic at ŝ' before this
            # step's critic update; one kNN call answers the critic at ŝ', s and s'.
            gradient = mlac_gradient(self.model, self.critic, s, action, td=True, next_state=s2)
        out = self.apply_update(s, action, noise, reward, s2, self.real_sizes, actor_q, gradient)
        if self.model is not None:
            # Dyna-SAC: the reference wrote nothing for its fake last transition (for MLAC
            # the reference's model did learn s' = s there).
            self.model.write(s, action, s2, mask=~ref_end if self.rule == "sac" else None)
        # Episode end: the next transition opens a new episode with fresh traces.
        self.critic.reset_traces(done)
        if p.action_timing == "before_planning":
            # One draw per real step as always, only earlier; after an episode's last step the
            # next state is a reset one, so there only the noise is kept.
            eps = p.sigma * self.act_noise.next()[:, None]
            self.pending_action = (self.actor(s2_real), eps, next_obs.clone(), ~done)
        return {"td_error": out.td_error, "actor_step": out.actor_step}

    def apply_update(
        self,
        s_n: torch.Tensor,
        a: torch.Tensor,
        eps: torch.Tensor,
        r: torch.Tensor,
        s_next_n: torch.Tensor,
        sizes: StepSizes,
        actor_query: LLRQuery | None = None,
        gradient: MLACGradient | None = None,
        mask: torch.Tensor | None = None,
    ) -> UpdateResult:
        """:func:`~dynamlac_torch.rules.actor_critic_update` on this learner's memories with its
        rule and MLAC variant: the one update shared by the real step (:meth:`update`) and every
        planning iteration (:class:`~dynamlac_torch.planning.DynaPlanner`). Normalised states."""
        return actor_critic_update(
            self.rule,
            self.actor,
            self.critic,
            self.model,
            s_n,
            a,
            eps,
            r,
            s_next_n,
            sizes,
            mlac=self.mlac_settings,
            actor_query=actor_query,
            gradient=gradient,
            mask=mask,
        )

    # -- checkpointing of the non-tensor state ---------------------------------------------------
    def get_extra_state(self) -> dict:
        return {
            "act_noise": self.act_noise.state_dict(),
            "pending_action": None
            if self.pending_action is None
            else tuple(t.clone() for t in self.pending_action),
        }

    def set_extra_state(self, state: dict) -> None:
        # (``started_episode``/``skip_planning`` of versions before 0.2 belong to the planner's
        # caller now, see EpisodeTracker; they are ignored.)
        self.act_noise.load_state_dict(state["act_noise"])
        pending = state.get("pending_action")  # absent in checkpoints of older versions
        self.pending_action = None if pending is None else tuple(t.clone() for t in pending)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # Versions before 0.2 kept the planner's episode bookkeeping here; their checkpoints
        # (written at episode ends, where it is reset) load without it.
        for key in ("episode_step", "episode_start_state"):
            state_dict.pop(prefix + key, None)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)


class _Method(nn.Module):
    """Expose one method of the learner as ``forward`` without registering it as a submodule
    (so a TensorDictModule around it neither copies nor re-parents the memories)."""

    def __init__(self, learner: ActorCriticLearner, name: str) -> None:
        super().__init__()
        self.__dict__["_learner"] = learner
        self._name = name

    def forward(self, obs: torch.Tensor):
        return getattr(self._learner, self._name)(obs)

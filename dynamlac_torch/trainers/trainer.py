"""A torchrl ``Trainer`` that trains B LLR actor-critic learners (spec §2, §8, §13).

There is no gradient optimiser: the Trainer's optimisation step is an
:class:`~torchrl.trainers.OptimizationStepper` that calls the learner's real update on the
collected transition. The Collector runs the learner's exploring policy on
``PendulumSwingUpEnv(num_envs=B)`` with ``frames_per_batch = B`` (one transition per learner per
batch), Dyna planning runs at ``post_steps`` and the greedy evaluation at ``post_steps_log``, so
the next real action is always chosen after that step's planning.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.envs import EnvBase
from torchrl.trainers import OptimizationStepper, Trainer

from .._validation import check_choice, check_int
from ..envs import PendulumSwingUpEnv
from ..learner import ActorCriticLearner
from ..params import AlgorithmPreset, get_preset
from .evaluation import GreedyEvaluationHook

__all__ = ["LearnerStepper", "LearnerUpdate", "LLRActorCriticTrainer", "make_trainer", "SETTINGS"]

#: The paper's two settings of the plant: the action bound (V). (Their rise-time thresholds are
#: an experiment concept: :data:`dynamlac_torch.experiments.grids.THRESHOLDS`.)
SETTINGS = {
    "hard": {"u_max": 1.5},
    "normal": {"u_max": 3.0},
}


class LearnerUpdate(nn.Module):
    """The Trainer's ``loss_module``: applies the learners' real update to a collected batch.

    Input: a batch [B, T] of transitions (T = 1 with the default collector); each time step is
    applied in order. Output: a TensorDict of scalar metrics (mean abs(δ), mean abs(Δ)).
    The sub-modules are named as torchrl's conventions expect (``actor_network``,
    ``value_network``, ``model_network``) so that checkpoints and weight maps find them.
    """

    def __init__(self, learner: ActorCriticLearner) -> None:
        super().__init__()
        self.learner = learner

    @property
    def actor_network(self) -> nn.Module:
        return self.learner.actor

    @property
    def value_network(self) -> nn.Module:
        return self.learner.critic

    @property
    def model_network(self) -> nn.Module | None:
        return self.learner.model

    def forward(self, batch: TensorDictBase) -> TensorDictBase:
        if batch.batch_dims == 1:
            batch = batch.unsqueeze(1)
        td_err = act = None
        for t in range(batch.shape[1]):
            step = batch[:, t]
            out = self.learner.update(
                step["observation"],
                step["action"],
                step["exploration_noise"],
                step["next", "reward"],
                step["next", "observation"],
                step["next", "done"],
            )
            td_err, act = out["td_error"], out["actor_step"]
        return TensorDict(
            {"td_error_abs": td_err.abs().mean(), "actor_step_abs": act.abs().mean()}, []
        )


class LearnerStepper(OptimizationStepper):
    """Optimisation step without an optimiser: the learner's in-place update rule."""

    def step(self, trainer: Trainer, sub_batch: TensorDictBase) -> TensorDictBase:
        with torch.no_grad():
            return trainer.loss_module(sub_batch).detach()


class LLRActorCriticTrainer(Trainer):
    """torchrl ``Trainer`` for B learners of one algorithm (SAC, MLAC, Dyna-SAC or Dyna-MLAC).

    Args:
        learner: the B learners.
        env: the training env with batch [B] (one pendulum per learner).
        episodes: learning episodes E (each ``max_steps`` control steps).
        eval_env: a separate env for the greedy evaluation (default: a copy of ``env``'s kind).
        evaluate: ``evaluate(learner) -> [B]`` greedy returns, instead of a rollout on
            ``eval_env`` (e.g. a fixed set of start states).
        max_steps: steps per episode (default: ``env.max_steps``).
        planner_hook: a :class:`~dynamlac_torch.trainers.DynaPlanningHook` (Dyna) or None.
        stop_rule: ``rule(curves [B, E]) -> bool`` checked after every evaluation; True stops
            training early (see :func:`~dynamlac_torch.trainers.converged_rule`).
        logger: a torchrl logger (e.g. ``CSVLogger``) or None.
        progress_bar: tqdm progress over frames.
        log_interval: frames between logged values.
        **trainer_kwargs: passed on to :class:`torchrl.trainers.Trainer`, e.g. torchrl's
            checkpointing (``checkpoint=torchrl.checkpoint.Checkpoint()``,
            ``save_trainer_file``, ``save_trainer_interval`` in frames, ``checkpoint_rotation``):
            checkpoints are written at episode ends only, and ``load_from_file`` on a trainer
            built with the same configuration resumes the run bit for bit. Unless
            ``auto_log_optim_steps`` is given, torchrl's own loss logging is replaced by a
            ``post_optim_complete_log`` op that logs the same keys as Python floats.
    """

    def __init__(
        self,
        learner: ActorCriticLearner,
        env: EnvBase,
        episodes: int,
        *,
        eval_env: EnvBase | None = None,
        evaluate=None,
        max_steps: int | None = None,
        planner_hook=None,
        stop_rule=None,
        logger=None,
        progress_bar: bool = False,
        log_interval: int = 1,
        **trainer_kwargs,
    ) -> None:
        check_int("episodes", episodes, 1)
        B = learner.num_learners
        if tuple(env.batch_size) != (B,):
            raise ValueError(
                f"env batch_size must be [num_learners]=[{B}], got {list(env.batch_size)}"
            )
        max_steps = getattr(env, "max_steps", None) if max_steps is None else max_steps
        if max_steps is None:
            raise ValueError("max_steps is required for an env without a max_steps attribute")
        check_int("max_steps", max_steps, 1)
        if eval_env is None and evaluate is None:
            if not isinstance(env, PendulumSwingUpEnv):
                raise ValueError("eval_env is required for envs other than PendulumSwingUpEnv")
            eval_env = PendulumSwingUpEnv(
                B,
                env.u_max,
                dt=env.dt,
                substeps=env.substeps,
                max_steps=env.max_steps,
                reward_weights=env.reward_weights,
                dtype=env.dtype,
                device=env.device,
                **vars(env.constants),
            )
        total = B * max_steps * episodes
        # torchrl's own per-step loss logging keeps every value as a 0-dim tensor in
        # ``_log_dict`` for the whole run; those long-lived 8-byte tensors, allocated between
        # each step's large temporaries, fragment the heap (an MLAC run grew by ~120 MB per
        # 1000 steps at B = 32). The metrics are logged as Python floats instead.
        own_metrics = "auto_log_optim_steps" not in trainer_kwargs
        trainer_kwargs.setdefault("auto_log_optim_steps", False)
        collector = learner.collector(env, frames_per_batch=B, total_frames=total)
        super().__init__(
            collector=collector,
            total_frames=total,
            frame_skip=1,
            optim_steps_per_batch=1,
            loss_module=LearnerUpdate(learner),
            optimizer=None,
            optimization_stepper=LearnerStepper(),
            logger=logger,
            progress_bar=progress_bar,
            log_interval=log_interval,
            **trainer_kwargs,
        )
        if own_metrics:
            self.register_op("post_optim_complete_log", _metrics_as_floats)
        self.learner = learner
        self.episodes = episodes
        self.max_steps = max_steps
        self.planner_hook = planner_hook
        if planner_hook is not None:
            planner_hook.register(self)
        self.evaluator = GreedyEvaluationHook(learner, eval_env, max_steps, stop_rule, evaluate)
        self.evaluator.register(self)
        # After the evaluation: a stop requested during an episode takes effect at its end.
        self._pending_stop: str | None = None
        self.register_op("post_steps_log", self._stop_at_episode_end)

    # A torchrl checkpoint (``checkpoint=Checkpoint()``, ``save_trainer_file``) holds the
    # learners, the planner's state and the curves, but not an episode in flight (the plant's
    # state and the collector's carried step live in the env, which a resumed trainer rebuilds).
    # So saves and stops happen only where every learner's episode has ended: there a resumed
    # trainer continues the run bit for bit.

    @property
    def at_episode_end(self) -> bool:
        """Whether the frames collected so far close every learner's episode (the B learners
        step in lockstep, ``max_steps`` control steps an episode)."""
        return self.collected_frames % (self.learner.num_learners * self.max_steps) == 0

    def request_stop(self, reason: str | None = None) -> None:
        """Stop training at the end of the current episode (at once between episodes), then
        write the final checkpoint if one is configured. Used by stop rules, torchrl's
        ``EarlyStopping`` and :meth:`~torchrl.trainers.Trainer.stop_on_signal` (SIGINT/SIGTERM:
        the episode, at most ``max_steps`` steps, is finished first; a second signal interrupts).
        Before any frame, torchrl would still collect one step: the first episode is run."""
        self._pending_stop = reason or "stop requested"
        if self.collected_frames > 0:
            self._stop_at_episode_end()

    def _stop_at_episode_end(self, batch=None) -> None:
        if self._pending_stop is not None and self.at_episode_end:
            super().request_stop(self._pending_stop)

    def _save_due(self, force_save: bool = False) -> bool:
        # torchrl's periodic and final saves: only at an episode end (an interval that elapses
        # inside an episode is saved when it ends).
        return self.at_episode_end and super()._save_due(force_save)

    def save_trainer(self, force_save: bool = False) -> None:
        """torchrl's save (see :class:`~torchrl.trainers.Trainer`), refused inside an episode."""
        if not self.at_episode_end:
            raise RuntimeError(
                f"save_trainer: a checkpoint can be written only at an episode end "
                f"(collected_frames a multiple of num_learners × max_steps = "
                f"{self.learner.num_learners * self.max_steps}), got collected_frames="
                f"{self.collected_frames}"
            )
        super().save_trainer(force_save)

    @property
    def learning_curves(self) -> torch.Tensor:
        """Greedy return after each learning episode: [B, E]."""
        return self.evaluator.curves

    def learning_state(self) -> dict:
        """What a run resumes from at an episode boundary, from the registered parts' own
        ``state_dict``: ``learner`` (memories, traces, noise counters), ``planner`` (the
        :class:`DynaPlanningHook`'s rollouts, bookkeeping and counters, or None) and
        ``curves`` [B, E] (the evaluator's). Tensors, numbers and dicts only. A fresh Collector
        and env continue it, so the collector's state is not part of it."""
        hook = self.planner_hook
        return {
            "learner": self.learner.state_dict(),
            "planner": None if hook is None else hook.state_dict(),
            "curves": self.evaluator.state_dict()["curves"],
        }

    def load_learning_state(self, state: dict) -> None:
        """Restore :meth:`learning_state` (into a trainer built with the same configuration)."""
        self.learner.load_state_dict(state["learner"])
        if (state.get("planner") is None) != (self.planner_hook is None):
            raise ValueError("the state and this trainer disagree on Dyna planning")
        if self.planner_hook is not None:
            self.planner_hook.load_state_dict(state["planner"])
        self.evaluator.load_state_dict({"curves": state["curves"]})


def _metrics_as_floats(optim_steps: int, average_losses: TensorDictBase | None) -> dict:
    """The step's metrics (``td_error_abs``, ``actor_step_abs``) and ``optim_steps`` for the
    Trainer's log, as Python floats."""
    out = {"optim_steps": optim_steps}
    if average_losses is not None:
        out.update({key: float(value) for key, value in average_losses.items()})
    return out


def make_trainer(
    algorithm: str | AlgorithmPreset = "sac",
    num_learners: int = 1,
    seeds: Sequence[int] | None = None,
    *,
    setting: str = "hard",
    episodes: int = 100,
    planning_steps: int | None = None,
    env_kwargs: dict | None = None,
    dtype: torch.dtype = torch.float64,
    device: torch.device | str | None = None,
    **trainer_kwargs,
) -> LLRActorCriticTrainer:
    """Build the torchrl Trainer for one of the four algorithms on the pendulum swing-up.

    Args:
        algorithm: ``sac`` (= ``standard_ac``), ``mlac``, ``dyna_sac``, ``dyna_mlac``, or a preset.
        num_learners: B learners, trained as one batch.
        seeds: B seeds (default 0..B−1).
        setting: ``hard`` (±1.5 V) or ``normal`` (±3 V).
        episodes: learning episodes.
        planning_steps: P for the Dyna algorithms (default: the preset's, 64).
        env_kwargs: extra :class:`PendulumSwingUpEnv` kwargs.
        **trainer_kwargs: passed to :class:`LLRActorCriticTrainer`.
    """
    preset = get_preset(algorithm) if isinstance(algorithm, str) else algorithm
    check_choice("setting", setting, tuple(SETTINGS))
    check_int("num_learners", num_learners, 1)
    if seeds is None:
        seeds = list(range(num_learners))
    if planning_steps is not None:
        preset = preset.with_planning_steps(planning_steps)
    u_max = SETTINGS[setting]["u_max"]
    env = PendulumSwingUpEnv(num_learners, u_max, dtype=dtype, device=device, **(env_kwargs or {}))
    return trainer_for_preset(preset, env, seeds, episodes, **trainer_kwargs)


def trainer_for_preset(
    preset: AlgorithmPreset,
    env: PendulumSwingUpEnv,
    seeds: Sequence[int],
    episodes: int,
    **trainer_kwargs,
) -> LLRActorCriticTrainer:
    """B = ``env.batch_size[0]`` learners of ``preset`` on ``env``, with a Dyna planning hook
    when the preset has a planner (shared by :func:`make_trainer` and the Hydra factory)."""
    from ..planning import DynaPlanner
    from .dyna import DynaPlanningHook

    learner = ActorCriticLearner(
        env.batch_size[0],
        preset.rule,
        preset.learner,
        list(seeds),
        u_max=env.u_max,
        use_model=preset.uses_model,
        dtype=env.dtype,
        device=env.device,
    )
    hook = None
    if preset.planner is not None:
        planner = DynaPlanner(
            learner, preset.planner, env_reward_fn(env), env.observation_low, env.observation_high
        )
        hook = DynaPlanningHook(planner)
    return LLRActorCriticTrainer(learner, env, episodes, planner_hook=hook, **trainer_kwargs)


def make_env_trainer(
    algorithm: str | AlgorithmPreset,
    env_name: str,
    seeds: Sequence[int],
    episodes: int,
    *,
    dtype: torch.dtype = torch.float64,
    env_seed: int = 0,
    skip_episodes: int = 0,
    **trainer_kwargs,
) -> LLRActorCriticTrainer:
    """The trainer of one algorithm on an env preset (``dynamlac train --env NAME``).

    ``algorithm`` by name takes its Table I parameters with the env preset's changes
    (:meth:`~dynamlac_torch.envs.presets.EnvPreset.apply`); an :class:`AlgorithmPreset` is used
    as given. B = len(seeds) learners on B copies of the env seeded from ``env_seed``, with the
    env preset's greedy evaluation. ``skip_episodes`` resets the env that many times first
    (a resumed run sees the start states an uninterrupted one would).
    """
    from ..envs.presets import get_env_preset
    from ..planning import DynaPlanner
    from .dyna import DynaPlanningHook

    ep = get_env_preset(env_name)
    preset = ep.apply(get_preset(algorithm)) if isinstance(algorithm, str) else algorithm
    seeds = list(seeds)
    B = len(seeds)
    env = ep.make_env(B, env_seed, dtype)
    for _ in range(skip_episodes):
        env.reset()
    learner = ActorCriticLearner(
        B,
        preset.rule,
        preset.learner,
        seeds,
        u_max=ep.u_max,
        use_model=preset.uses_model,
        state_dim=len(ep.observation_low),
        angle_index=ep.angle_index,
        dtype=dtype,
    )
    hook = None
    if preset.planner is not None:
        planner = DynaPlanner(
            learner, preset.planner, ep.reward_fn, ep.observation_low, ep.observation_high
        )
        hook = DynaPlanningHook(planner)
    return LLRActorCriticTrainer(
        learner,
        env,
        episodes,
        evaluate=ep.make_evaluate(B),
        max_steps=ep.max_steps,
        planner_hook=hook,
        **trainer_kwargs,
    )


def env_reward_fn(env: PendulumSwingUpEnv):
    """The pendulum's reward as a function r(s, u) of a physical state [B, 2] and action [B, 1]."""
    from ..envs import swingup_reward

    weights = env.reward_weights

    def reward_fn(state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return swingup_reward(state, action, weights)

    return reward_fn

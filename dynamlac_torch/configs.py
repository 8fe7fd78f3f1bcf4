"""Hydra structured configs stored into torchrl's own config groups (needs ``hydra-core``).

Importing this module registers, next to torchrl's nodes:

=====================  =====================================  ==========================
group                  node                                   builds
=====================  =====================================  ==========================
``trainer``            ``standard_ac`` (the paper's SAC),     :class:`LLRActorCriticTrainer`
                       ``mlac``, ``dyna_standard_ac``
                       (Dyna-SAC), ``dyna_mlac``
``env``                ``pendulum_swingup`` (±3 V),           :class:`PendulumSwingUpEnv`
                       ``pendulum_swingup_hard`` (±1.5 V)
``network``            ``llr``                                an :class:`LLRSpec` (N, k)
``hook``               ``dyna_planning``                      a :class:`PlannerParams`
=====================  =====================================  ==========================

TorchRL's ``trainer: sac`` is *Soft* Actor-Critic; this package's standard actor-critic is
``standard_ac``. Each trainer node's ``_target_`` is :func:`make_llr_trainer`, a factory that
builds the learners, their policy and the collector once, so the memories are shared objects.
The env node sets the batch: ``trainer.env.num_envs`` is the number of learners B.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import torch
import torchrl.trainers.algorithms.configs  # noqa: F401  (registers torchrl's groups)
from hydra.core.config_store import ConfigStore
from omegaconf import MISSING
from torchrl.trainers.algorithms.configs.envs import EnvConfig
from torchrl.trainers.algorithms.configs.hooks import HookConfig
from torchrl.trainers.algorithms.configs.modules import NetworkConfig
from torchrl.trainers.algorithms.configs.trainers import TrainerConfig

from .envs import PendulumSwingUpEnv
from .params import AlgorithmPreset, LearnerParams, PlannerParams
from .trainers import LLRActorCriticTrainer
from .trainers.trainer import trainer_for_preset

__all__ = [
    "DynaPlanningHookConfig",
    "LLRActorCriticTrainerConfig",
    "LLRConfig",
    "LLRSpec",
    "PendulumSwingUpEnvConfig",
    "make_llr_trainer",
    "register_configs",
]


@dataclass(frozen=True)
class LLRSpec:
    """Size of one LLR memory: capacity N and neighbours k (what a ``network: llr`` node builds)."""

    capacity: int
    k: int


@dataclass
class PendulumSwingUpEnvConfig(EnvConfig):
    """:class:`PendulumSwingUpEnv`: ``num_envs`` pendulums (= learners), ``u_max`` volts."""

    num_envs: int = 1
    u_max: float = 3.0
    dt: float = 0.03
    substeps: int = 10
    max_steps: int = 100
    seed: Any = None
    dtype: str = "float64"
    _target_: str = "dynamlac_torch.envs.PendulumSwingUpEnv"

    def __post_init__(self) -> None:
        super().__post_init__()


@dataclass
class LLRConfig(NetworkConfig):
    """An LLR memory's capacity and neighbour count."""

    capacity: int = MISSING
    k: int = MISSING
    _target_: str = "dynamlac_torch.configs.LLRSpec"

    def __post_init__(self) -> None:
        super().__post_init__()


@dataclass
class DynaPlanningHookConfig(HookConfig):
    """Dyna planning: ``planning_steps`` updates per control step and the trust test."""

    planning_steps: int = 64
    rollout_max_steps: int = 100
    trust_var_fraction: float = 0.01
    trust_mean_distance_limit: float = 0.65
    planning_reward_on_next_state: bool = False
    sim_actor_lr: Any = None
    sim_critic_lr: Any = None
    _target_: str = "dynamlac_torch.params.PlannerParams"

    def __post_init__(self) -> None:
        super().__post_init__()


@dataclass
class LLRActorCriticTrainerConfig(TrainerConfig):
    """One of the paper's four algorithms as a torchrl Trainer (defaults: Table I, SAC)."""

    env: Any = MISSING
    rule: str = "sac"
    episodes: int = 100
    seed0: int = 0
    actor: Any = field(
        default_factory=lambda: {
            "_target_": "dynamlac_torch.configs.LLRSpec",
            "capacity": 2000,
            "k": 10,
        }
    )
    critic: Any = field(
        default_factory=lambda: {
            "_target_": "dynamlac_torch.configs.LLRSpec",
            "capacity": 2000,
            "k": 20,
        }
    )
    model: Any = field(
        default_factory=lambda: {
            "_target_": "dynamlac_torch.configs.LLRSpec",
            "capacity": 100,
            "k": 10,
        }
    )
    actor_lr: float = 0.03
    critic_lr: float = 0.2
    gamma: float = 0.97
    lambda_: float = 0.65
    sigma: float = 1.0
    mlac_variant: str = "costa"
    dyna: Any = None
    updates_per_step: Any = None
    dtype: Any = None
    logger: Any = None
    progress_bar: bool = False
    log_interval: int = 100
    _target_: str = "dynamlac_torch.configs.make_llr_trainer"

    def __post_init__(self) -> None:
        super().__post_init__()


def make_llr_trainer(
    env: PendulumSwingUpEnv,
    *,
    rule: str = "sac",
    episodes: int = 100,
    seed0: int = 0,
    actor: LLRSpec | None = None,
    critic: LLRSpec | None = None,
    model: LLRSpec | None = None,
    actor_lr: float = 0.03,
    critic_lr: float = 0.2,
    gamma: float = 0.97,
    lambda_: float = 0.65,
    sigma: float = 1.0,
    mlac_variant: str = "costa",
    dyna: PlannerParams | None = None,
    updates_per_step: int | None = None,
    dtype: str | None = None,
    logger=None,
    progress_bar: bool = False,
    log_interval: int = 100,
) -> LLRActorCriticTrainer:
    """Factory behind the trainer nodes: B = ``env.batch_size[0]`` learners with seeds
    ``seed0 .. seed0 + B − 1``, a planner when ``dyna`` is given (``updates_per_step``
    overrides its P). The learners' memories take the env's dtype (``env.dtype=float32``);
    ``dtype``, when given, must name the same one."""
    if not isinstance(env, PendulumSwingUpEnv):
        raise TypeError(f"env must be a PendulumSwingUpEnv, got {type(env).__name__}")
    if dtype is not None and getattr(torch, str(dtype), None) != env.dtype:
        raise ValueError(
            f"trainer.dtype={dtype!r} must equal the env's dtype ({env.dtype}); set env.dtype"
        )
    actor = actor or LLRSpec(2000, 10)
    critic = critic or LLRSpec(2000, 20)
    model = model or LLRSpec(100, 10)
    params = LearnerParams(
        actor_memory=actor.capacity,
        actor_k=actor.k,
        critic_memory=critic.capacity,
        critic_k=critic.k,
        model_memory=model.capacity,
        model_k=model.k,
        actor_lr=actor_lr,
        critic_lr=critic_lr,
        gamma=gamma,
        lambda_=lambda_,
        sigma=sigma,
        mlac_variant=mlac_variant,
    )
    if dyna is None and updates_per_step is not None:
        raise ValueError("updates_per_step applies to the Dyna trainers only")
    if dyna is not None:
        if not isinstance(dyna, PlannerParams):
            dyna = PlannerParams(**dict(dyna))
        if updates_per_step is not None:
            dyna = replace(dyna, planning_steps=int(updates_per_step))
    preset = AlgorithmPreset(("dyna_" if dyna else "") + rule, rule, params, dyna)
    B = env.batch_size[0]
    return trainer_for_preset(
        preset,
        env,
        range(seed0, seed0 + B),
        episodes,
        logger=logger,
        progress_bar=progress_bar,
        log_interval=log_interval,
    )


def register_configs(cs: ConfigStore | None = None) -> None:
    """Store this package's nodes in torchrl's groups (done once at import)."""
    cs = cs or ConfigStore.instance()
    base = LLRActorCriticTrainerConfig
    dyna = DynaPlanningHookConfig()
    cs.store(group="trainer", name="standard_ac", node=base(rule="sac", critic_lr=0.2))
    cs.store(group="trainer", name="mlac", node=base(rule="mlac", critic_lr=0.3))
    cs.store(
        group="trainer",
        name="dyna_standard_ac",
        node=base(rule="sac", critic_lr=0.2, dyna=replace(dyna)),
    )
    cs.store(
        group="trainer", name="dyna_mlac", node=base(rule="mlac", critic_lr=0.3, dyna=replace(dyna))
    )
    cs.store(group="env", name="pendulum_swingup", node=PendulumSwingUpEnvConfig())
    cs.store(group="env", name="pendulum_swingup_hard", node=PendulumSwingUpEnvConfig(u_max=1.5))
    cs.store(group="network", name="llr", node=LLRConfig)
    cs.store(group="hook", name="dyna_planning", node=DynaPlanningHookConfig)


register_configs()

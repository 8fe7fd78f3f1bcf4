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

Every parameter is reachable: ``trainer.learner`` holds all :class:`LearnerParams` fields and
``trainer.dyna`` all :class:`PlannerParams` fields, generated from the dataclasses with their
defaults (:func:`params_node`), so ``trainer.learner.critic_k=15`` or
``trainer.dyna.planning_steps=128`` (P has this one name) work from the command line.

TorchRL's ``trainer: sac`` is *Soft* Actor-Critic; this package's standard actor-critic is
``standard_ac``. Each trainer node's ``_target_`` is :func:`make_llr_trainer`, a factory that
builds the learners, their policy and the collector once, so the memories are shared objects.
The env node sets the batch: ``trainer.env.num_envs`` is the number of learners B.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, make_dataclass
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
from .params import (
    DYNA_MLAC,
    DYNA_SAC,
    MLAC,
    SAC,
    AlgorithmPreset,
    LearnerParams,
    PlannerParams,
    fig2b_files_preset,
    get_preset,
)
from .trainers import LLRActorCriticTrainer
from .trainers.trainer import trainer_for_preset

__all__ = [
    "LLRActorCriticTrainerConfig",
    "LearnerParamsConfig",
    "PlannerParamsConfig",
    "params_node",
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


_TYPES = {"int": int, "float": float, "str": str, "bool": bool}


def params_node(cls: type, name: str, base: type = object) -> type:
    """A Hydra structured-config class generated from a parameter dataclass of
    :mod:`dynamlac_torch.params`: one field per parameter with the dataclass's own default
    (the single source of truth), and ``_target_`` the dataclass, which validates every value on
    instantiation. Fields whose type OmegaConf cannot express (tuples, ``float | None``) are
    ``Any``."""
    spec = []
    for f in fields(cls):
        kind = _TYPES.get(f.type if isinstance(f.type, str) else getattr(f.type, "__name__", ""))
        default = f.default
        if isinstance(default, tuple):
            spec.append((f.name, Any, field(default_factory=lambda d=default: list(d))))
        else:
            spec.append((f.name, kind or Any, field(default=default)))
    spec.append(("_target_", str, field(default=f"{cls.__module__}.{cls.__qualname__}")))
    return make_dataclass(name, spec, bases=(base,))


#: ``trainer.learner``: every :class:`LearnerParams` field (e.g. ``trainer.learner.critic_k=15``).
LearnerParamsConfig = params_node(LearnerParams, "LearnerParamsConfig")
#: ``trainer.dyna`` and the ``hook: dyna_planning`` node: every :class:`PlannerParams` field;
#: P is ``planning_steps`` (e.g. ``trainer.dyna.planning_steps=128``).
PlannerParamsConfig = params_node(PlannerParams, "PlannerParamsConfig", HookConfig)
#: The name this node had before 0.2.
DynaPlanningHookConfig = PlannerParamsConfig


def _node(config_cls: type, params) -> Any:
    """``config_cls`` holding the values of the parameter dataclass instance ``params``."""
    values = {}
    for f in fields(params):
        v = getattr(params, f.name)
        values[f.name] = list(v) if isinstance(v, tuple) else v
    return config_cls(**values)


@dataclass
class LLRActorCriticTrainerConfig(TrainerConfig):
    """One of the paper's four algorithms as a torchrl Trainer (defaults: Table I, SAC).

    ``learner`` and ``dyna`` hold every field of :class:`LearnerParams` and
    :class:`PlannerParams` with their defaults from :mod:`dynamlac_torch.params`.
    """

    env: Any = MISSING
    rule: str = "sac"
    episodes: int = 100
    seed0: int = 0
    learner: Any = field(default_factory=lambda: _node(LearnerParamsConfig, SAC.learner))
    dyna: Any = None
    dtype: Any = None
    logger: Any = None
    progress_bar: bool = False
    log_interval: int = 100
    # torchrl's checkpointing, as in its own trainer nodes (``checkpoint@trainer.checkpoint=
    # checkpoint``; ``resume=PATH`` with torchrl's ``instantiate_trainer``).
    save_trainer_file: Any = None
    save_trainer_interval: int = 10000
    checkpoint: Any = None
    checkpoint_rotation: Any = None
    checkpoint_metadata: Any = None
    _target_: str = "dynamlac_torch.configs.make_llr_trainer"

    def __post_init__(self) -> None:
        super().__post_init__()


def _as_params(cls: type, value, name: str):
    if value is None or isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        value = {k: v for k, v in value.items() if k != "_target_"}
        for k, v in value.items():
            if isinstance(v, list):
                value[k] = tuple(v)
        return cls(**value)
    raise TypeError(f"{name} must be a {cls.__name__} or a mapping, got {type(value).__name__}")


def make_llr_trainer(
    env: PendulumSwingUpEnv,
    *,
    rule: str = "sac",
    episodes: int = 100,
    seed0: int = 0,
    learner: LearnerParams | Mapping | None = None,
    dyna: PlannerParams | Mapping | None = None,
    dtype: str | None = None,
    logger=None,
    progress_bar: bool = False,
    log_interval: int = 100,
    save_trainer_file=None,
    save_trainer_interval: int = 10000,
    checkpoint=None,
    checkpoint_rotation=None,
    checkpoint_metadata=None,
) -> LLRActorCriticTrainer:
    """Factory behind the trainer nodes: B = ``env.batch_size[0]`` learners with seeds
    ``seed0 .. seed0 + B − 1`` and ``learner`` parameters (default: Table I for ``rule``), and
    a planner when ``dyna`` is given. The learners' memories take the env's dtype
    (``env.dtype=float32``); ``dtype``, when given, must name the same one. The checkpoint
    arguments are torchrl's (:class:`~dynamlac_torch.trainers.LLRActorCriticTrainer`)."""
    if not isinstance(env, PendulumSwingUpEnv):
        raise TypeError(f"env must be a PendulumSwingUpEnv, got {type(env).__name__}")
    if dtype is not None and getattr(torch, str(dtype), None) != env.dtype:
        raise ValueError(
            f"trainer.dtype={dtype!r} must equal the env's dtype ({env.dtype}); set env.dtype"
        )
    base = get_preset(rule)
    params = _as_params(LearnerParams, learner, "learner") or base.learner
    dyna = _as_params(PlannerParams, dyna, "dyna")
    preset = AlgorithmPreset(("dyna_" if dyna else "") + base.name, base.rule, params, dyna)
    B = env.batch_size[0]
    return trainer_for_preset(
        preset,
        env,
        range(seed0, seed0 + B),
        episodes,
        logger=logger,
        progress_bar=progress_bar,
        log_interval=log_interval,
        save_trainer_file=save_trainer_file,
        save_trainer_interval=save_trainer_interval,
        checkpoint=checkpoint,
        checkpoint_rotation=checkpoint_rotation,
        checkpoint_metadata=checkpoint_metadata,
    )


def register_configs(cs: ConfigStore | None = None) -> None:
    """Store this package's nodes in torchrl's groups (done once at import)."""
    cs = cs or ConfigStore.instance()
    presets = [
        ("standard_ac", SAC),
        ("mlac", MLAC),
        ("dyna_standard_ac", DYNA_SAC),
        ("dyna_mlac", DYNA_MLAC),
    ]
    # The same four with the rates of the authors' ±3 V result files (``trainer=mlac_fig2b_files``).
    presets += [(f"{name}_fig2b_files", fig2b_files_preset(p)) for name, p in presets]
    for name, preset in presets:
        node = LLRActorCriticTrainerConfig(
            rule=preset.rule,
            learner=_node(LearnerParamsConfig, preset.learner),
            dyna=None if preset.planner is None else _node(PlannerParamsConfig, preset.planner),
        )
        cs.store(group="trainer", name=name, node=node)
    cs.store(group="env", name="pendulum_swingup", node=PendulumSwingUpEnvConfig())
    cs.store(group="env", name="pendulum_swingup_hard", node=PendulumSwingUpEnvConfig(u_max=1.5))
    cs.store(group="network", name="llr", node=LLRConfig)
    cs.store(group="hook", name="dyna_planning", node=PlannerParamsConfig)


register_configs()

"""dynamlac-torch: batched LLR actor-critic learners (SAC, MLAC, Dyna-SAC, Dyna-MLAC) for TorchRL.

Costa, Caarls, Menasché, *Dyna-MLAC: Trading Computational and Sample Complexities in
Actor-Critic Reinforcement Learning*. Many independent learners are one batch: every memory is a
``[B, N, d]`` tensor and every update acts on all B learners at once.
"""

from .approximators import Actor, Critic, ProcessModel
from .envs import LearnedModelEnv, PendulumSwingUpEnv
from .learner import ActorCriticLearner
from .llr import LLR, LLRQuery
from .params import (
    DYNA_MLAC,
    DYNA_SAC,
    MLAC,
    SAC,
    AlgorithmPreset,
    LearnerParams,
    PlannerParams,
    get_preset,
)
from .planning import DynaPlanner

__version__ = "0.1.0"

__all__ = [
    "DYNA_MLAC",
    "DYNA_SAC",
    "LLR",
    "MLAC",
    "SAC",
    "Actor",
    "ActorCriticLearner",
    "AlgorithmPreset",
    "Critic",
    "DynaPlanner",
    "LLRQuery",
    "LearnedModelEnv",
    "LearnerParams",
    "PendulumSwingUpEnv",
    "PlannerParams",
    "ProcessModel",
    "__version__",
    "get_preset",
]

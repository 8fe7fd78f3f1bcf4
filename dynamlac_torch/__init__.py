"""dynamlac-torch: batched LLR actor-critic learners (SAC, MLAC, Dyna-SAC, Dyna-MLAC) for TorchRL.

Costa, Caarls, Menasché, *Dyna-MLAC: Trading Computational and Sample Complexities in
Actor-Critic Reinforcement Learning*. Many independent learners are one batch: every memory is a
``[B, N, d]`` tensor and every update acts on all B learners at once.
"""

import os as _os

# MKL's strict conditional numerical reproducibility, so that a learner's curve does not depend
# on its batch position (see numerics.py). MKL reads this once, when it initialises (importing
# tensordict does that), so it is requested here, before anything below imports it; a value
# the user set wins.
_os.environ.setdefault("MKL_CBWR", "AUTO,STRICT")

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
from .planning import DynaPlanner, EpisodeTracker

__version__ = "0.2.0"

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
    "EpisodeTracker",
    "LLRQuery",
    "LearnedModelEnv",
    "LearnerParams",
    "PendulumSwingUpEnv",
    "PlannerParams",
    "ProcessModel",
    "__version__",
    "get_preset",
]

"""dynamlac-torch: batched LLR actor-critic learners (SAC, MLAC, Dyna-SAC, Dyna-MLAC) for TorchRL.

Costa, Caarls, Menasché, *Dyna-MLAC: Trading Computational and Sample Complexities in
Actor-Critic Reinforcement Learning*. Many independent learners are one batch: every memory is a
``[B, N, d]`` tensor and every update acts on all B learners at once.
"""

from .envs import PendulumSwingUpEnv
from .llr import LLR, LLRQuery

__version__ = "0.1.0"

__all__ = ["LLR", "LLRQuery", "PendulumSwingUpEnv", "__version__"]

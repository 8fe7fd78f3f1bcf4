"""torchrl loggers on the main path: one logger run per training run (issue 16).

``dynamlac train --logger csv`` and ``dynamlac sweep ... --logger tensorboard`` build a torchrl
logger with :func:`torchrl.record.loggers.get_logger` under ``<out>/logs/`` and log, with the
learning episode as the step axis:

* ``greedy_return/learner_{b}`` and ``greedy_return/mean`` after every episode;
* the planner's counters (``planning/updates``, ``planning/skipped``, ``planning/restarts``,
  means over learners) for the Dyna algorithms;
* when the run ends, its rise times (``rise_time/{rule}/mean``, ``converged/{rule}``);
* the run's configuration once, with ``log_hparams``.

A resumed run continues the same logger run: the logger's ``state_dict`` is part of the run's
checkpoint. ``csv`` needs nothing beyond torchrl; ``tensorboard``, ``wandb`` and ``mlflow`` are
optional extras of this package.
"""

from __future__ import annotations

import importlib.util
import os
from typing import Any

import torch

from .._validation import check_choice

__all__ = ["LOGGERS", "EpisodeLogger", "make_logger"]

LOGGERS = ("csv", "tensorboard", "wandb", "mlflow")


def make_logger(
    kind: str,
    out_dir: str,
    name: str,
    *,
    group: str | None = None,
    state: dict | None = None,
):
    """A torchrl logger ``kind`` writing under ``<out_dir>/logs/`` as experiment ``name``.

    Args:
        kind: one of :data:`LOGGERS`.
        group: the wandb group (a sweep's name); ignored by the other loggers.
        state: a logger ``state_dict`` from a checkpoint, to continue that logger run.
    """
    from torchrl.record.loggers import get_logger

    check_choice("logger", kind, LOGGERS)
    if kind != "csv" and importlib.util.find_spec(kind) is None:
        raise ImportError(
            f"--logger {kind} needs the optional extra {kind!r}: "
            f"pip install 'dynamlac-torch[{kind}]'"
        )
    kwargs: dict[str, Any] = {}
    if kind == "wandb":
        kwargs["wandb_kwargs"] = {"group": group, "mode": os.environ.get("WANDB_MODE", "online")}
    return get_logger(kind, os.path.join(out_dir, "logs"), name, state_dict=state, **kwargs)


class EpisodeLogger:
    """What one run logs after each learning episode and when it ends.

    Args:
        logger: a torchrl :class:`~torchrl.record.loggers.Logger`.
    """

    def __init__(self, logger) -> None:
        self.logger = logger

    def hparams(self, config: dict) -> None:
        flat = {
            k: (v if isinstance(v, (int, float, str, bool)) else str(v)) for k, v in config.items()
        }
        self.logger.log_hparams(flat)

    def episode(self, episode: int, returns: torch.Tensor, planner=None) -> None:
        """``returns`` [B]: the greedy returns of learning episode ``episode`` (1-based)."""
        for b, r in enumerate(returns.tolist()):
            self.logger.log_scalar(f"greedy_return/learner_{b}", r, step=episode)
        self.logger.log_scalar("greedy_return/mean", float(returns.mean()), step=episode)
        if planner is not None:
            self.logger.log_scalar("planning/updates", float(planner.updates), step=episode)
            for name in ("skipped", "restarts"):
                value = getattr(planner, name).double().mean().item()
                self.logger.log_scalar(f"planning/{name}", value, step=episode)

    def learner_episode(self, learner: int, episode: int, greedy_return: float) -> None:
        """One learner's greedy return after its learning episode ``episode`` (1-based): the
        torchrl baselines train their learners one after another."""
        self.logger.log_scalar(f"greedy_return/learner_{learner}", greedy_return, step=episode)

    def summary(self, summary: dict) -> None:
        """Rise times of a finished run, at its last episode."""
        step = int(summary["episodes_done"])
        for rule, st in summary["stats"].items():
            self.logger.log_scalar(f"converged/{rule}", float(st["n_converged"]), step=step)
            if st.get("mean") is not None:
                self.logger.log_scalar(f"rise_time/{rule}/mean", float(st["mean"]), step=step)

    def state_dict(self) -> dict:
        return self.logger.state_dict()

"""Hydra entry point: compose a trainer from presets and torchrl nodes, train, print the curves.

    python -m dynamlac_torch.train trainers=dyna_mlac envs=pendulum_hard \\
        trainer.dyna.planning_steps=64
    python -m dynamlac_torch.train trainers=standard_ac trainer.env.num_envs=8 \\
        +logger@trainer.logger=csv +trainer.logger.exp_name=sac
    python -m dynamlac_torch.train --help        # lists the config groups and our nodes

With torchrl's checkpointing (written at episode ends; SIGINT/SIGTERM finish the episode and
save), and resuming a run where it stopped::

    python -m dynamlac_torch.train trainers=dyna_mlac +checkpoint@trainer.checkpoint=base \
        trainer.save_trainer_file=ckpt trainer.save_trainer_interval=2000
    python -m dynamlac_torch.train trainers=dyna_mlac +checkpoint@trainer.checkpoint=base \
        trainer.save_trainer_file=ckpt resume=/abs/path/to/ckpt
"""

from __future__ import annotations

import json
import os

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from torchrl.trainers.algorithms.configs.entrypoint import instantiate_trainer

from . import configs  # noqa: F401  (stores our nodes in torchrl's groups before composing)
from .experiments.files import atomic_write_text
from .numerics import set_reproducible_numerics


@hydra.main(config_path="conf", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> None:
    set_reproducible_numerics()
    # torchrl's entry point: ``resume=PATH`` restores a checkpoint of the same configuration.
    trainer = instantiate_trainer(cfg)
    with trainer.stop_on_signal():
        trainer.train()
    curves = trainer.learning_curves
    result = {
        "episodes": curves.shape[1],
        "final_mean_return": curves[:, -1].mean().item(),
        "curves": curves.tolist(),
    }
    out_dir = HydraConfig.get().runtime.output_dir
    atomic_write_text(os.path.join(out_dir, "curves.json"), json.dumps(result))
    print(json.dumps({k: result[k] for k in ("episodes", "final_mean_return")}))


if __name__ == "__main__":
    main()

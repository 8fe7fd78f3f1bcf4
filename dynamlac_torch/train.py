"""Hydra entry point: compose a trainer from presets and torchrl nodes, train, print the curves.

    python -m dynamlac_torch.train trainers=dyna_mlac envs=pendulum_hard \\
        trainer.dyna.planning_steps=64
    python -m dynamlac_torch.train trainers=standard_ac trainer.env.num_envs=8 \\
        +logger@trainer.logger=csv +trainer.logger.exp_name=sac
    python -m dynamlac_torch.train --help        # lists the config groups and our nodes
"""

from __future__ import annotations

import json
import os

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from . import configs  # noqa: F401  (stores our nodes in torchrl's groups before composing)
from .numerics import set_reproducible_numerics


@hydra.main(config_path="conf", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> None:
    set_reproducible_numerics()
    trainer = hydra.utils.instantiate(cfg.trainer)
    trainer.train()
    curves = trainer.learning_curves
    result = {
        "episodes": curves.shape[1],
        "final_mean_return": curves[:, -1].mean().item(),
        "curves": curves.tolist(),
    }
    out_dir = HydraConfig.get().runtime.output_dir
    with open(os.path.join(out_dir, "curves.json"), "w") as f:
        json.dump(result, f)
    print(json.dumps({k: result[k] for k in ("episodes", "final_mean_return")}))


if __name__ == "__main__":
    main()

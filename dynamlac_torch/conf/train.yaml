# Entry point config of `python -m dynamlac_torch.train`.
#   python -m dynamlac_torch.train trainers=dyna_mlac envs=pendulum_hard trainer.dyna.planning_steps=64
defaults:
  - trainers: dyna_mlac
  - envs: pendulum_hard
  - _self_

resume: null           # a torchrl checkpoint (trainer.save_trainer_file) to continue from

trainer:
  episodes: 20
  env:
    num_envs: 4        # learners in the batch (seeds seed0 .. seed0 + num_envs - 1)

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}

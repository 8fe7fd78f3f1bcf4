# @package _global_
# Dyna-SAC: the SAC rule plus P planning updates per control step (trainer.dyna.planning_steps). Table I as SAC, model 100/10.
defaults:
  - /trainer@trainer: dyna_standard_ac
  - /env@trainer.env: pendulum_swingup

# @package _global_
# Dyna-MLAC: the MLAC rule plus P planning updates per control step (trainer.dyna.planning_steps). Table I as MLAC.
defaults:
  - /trainer@trainer: dyna_mlac
  - /env@trainer.env: pendulum_swingup

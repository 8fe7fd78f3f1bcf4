# @package _global_
# MLAC. Table I: actor 2000/10, alpha_a 0.03, critic 2000/20, alpha_c 0.3, process model 100/10.
defaults:
  - /trainer@trainer: mlac
  - /env@trainer.env: pendulum_swingup

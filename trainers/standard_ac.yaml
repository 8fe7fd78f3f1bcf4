# @package _global_
# SAC (the paper's standard actor-critic; torchrl's `sac` is Soft Actor-Critic). Table I: actor 2000/10, alpha_a 0.03, critic 2000/20, alpha_c 0.2.
defaults:
  - /trainer@trainer: standard_ac
  - /env@trainer.env: pendulum_swingup

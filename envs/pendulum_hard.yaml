# @package _global_
# The hard setting (Fig. 2a): +-1.5 V, rise-time threshold -1700.
trainer:
  env:
    u_max: 1.5

# @package _global_
# The normal setting (Fig. 2b, Fig. 3): +-3 V, rise-time threshold -1000.
trainer:
  env:
    u_max: 3.0

# "Normal" baseline: no regularization (gamma_reg = gamma), i.e. stock rsl-rl PPO.
defaults:
  - ppo_base
  - _self_
name: normal

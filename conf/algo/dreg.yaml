# The paper's Discount Regularization (Sec. II-B-2): learn with gamma_reg < gamma (algo=dreg; not the default, which
# is algo=normal: gamma_reg = gamma).
# gamma_reg is not given in the paper.  0.97 keeps an effective horizon 1/(1-gamma_reg) ~ 33 policy steps = 0.67 s at
# 50 Hz, still longer than one jump (take-off, flight, landing ~0.5 s) so the critic can credit a take-off with its
# landing, while cutting the 2 s horizon of gamma=0.99 by 3x (the variance/memorization the regularizer targets).
# 0.95 (20 steps = 0.4 s) would be shorter than a jump.  Measured from scratch (4096 robots): gamma_reg 0.97 climbed
# the terrain curriculum about half as fast as gamma_reg = gamma = 0.99 and was behind it on a fixed course (one H200,
# seed 1, docs/recipe_checks.md; one H100, seeds 1 and 2, docs/results.md Fig. 4); whether another gamma_reg < gamma
# beats 0.99 is open (algo.gamma_reg=...).
defaults:
  - ppo_base
  - _self_
name: dreg
gamma_reg: 0.97

# The paper's Discount Regularization (Sec. II-B-2): learn with gamma_reg < gamma (algo=dreg; not the default, which
# is algo=normal: gamma_reg = gamma).
# gamma_reg is not given in the paper.  0.97 keeps an effective horizon 1/(1-gamma_reg) ~ 33 policy steps = 0.67 s at
# 50 Hz, still longer than one jump (take-off, flight, landing ~0.5 s) so the critic can credit a take-off with its
# landing, while cutting the 2 s horizon of gamma=0.99 by 3x (the variance/memorization the regularizer targets).
# 0.95 (20 steps = 0.4 s) would be shorter than a jump.  Measured from scratch (4096 robots, 600 iterations,
# docs/results.md Fig. 4): the lower gamma_reg, the slower the terrain curriculum (mean gap level 2.11 at
# gamma_reg = gamma = 0.99, 1.53 at 0.98, 1.07 at 0.97, 0.70 at 0.95) and the lower the fitness over 100 random
# morphologies (long jump 11.90 for two Normal seeds, 11.11, 10.23 for two seeds, 8.71); no gamma_reg < gamma beat
# Normal. gamma only names the objective (logged); the learner uses gamma_reg alone, so D-Reg with gamma = 0.995,
# gamma_reg = 0.99 is Normal at 0.99, and its comparison is Normal at gamma = 0.995 (algo.gamma=0.995).
defaults:
  - ppo_base
  - _self_
name: dreg
gamma_reg: 0.97

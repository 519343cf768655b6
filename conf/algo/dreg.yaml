# The paper's Discount Regularization (Sec. II-B-2): learn with gamma_reg < gamma.
# gamma_reg is not given in the paper.  0.97 keeps an effective horizon 1/(1-gamma_reg) ~ 33 policy steps = 0.67 s at
# 50 Hz, still longer than one jump (take-off, flight, landing ~0.5 s) so the critic can credit a take-off with its
# landing, while cutting the 2 s horizon of gamma=0.99 by 3x (the variance/memorization the regularizer targets).
# 0.95 (20 steps = 0.4 s) would be shorter than a jump.  Ablate with algo.gamma_reg=0.95 or algo=normal.
defaults:
  - ppo_base
  - _self_
name: dreg
gamma_reg: 0.97

"""rsl-rl PPO subclasses: discount regularization (the paper's) and the A-Reg / PPG baselines."""

from parkour.algorithms.areg_ppo import ARegPPO, value_penalty
from parkour.algorithms.gamma_reg_ppo import GammaRegPPO
from parkour.algorithms.ppg import PPGActorModel, PPGPPO

__all__ = ["ARegPPO", "GammaRegPPO", "PPGActorModel", "PPGPPO", "value_penalty"]

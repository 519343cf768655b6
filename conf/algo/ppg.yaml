# "PPG" baseline (Cobbe et al. 2021): n_policy_iterations PPO iterations, then an auxiliary phase of aux_epochs over
# the stored rollouts: value network regression + distillation into an auxiliary value head of the policy under a
# KL clone term (clone_coef).  Cobbe uses N_pi=32, E_aux=6, beta_clone=1; N_pi=16 here halves the buffer
# (16 x 6144 x 24 observations) so it fits next to the simulator on one GPU.
defaults:
  - ppo_base
  - _self_
name: ppg
class_name: parkour.algorithms:PPGPPO
n_policy_iterations: 16
aux_epochs: 6
aux_num_mini_batches: null   # null = same mini-batch size as the policy phase
clone_coef: 1.0
aux_learning_rate: null      # null = algo.learning_rate
actor:
  class_name: parkour.algorithms:PPGActorModel

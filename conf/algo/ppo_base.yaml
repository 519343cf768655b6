# Shared PPO learner: Extreme Parkour's hyper-parameters (legged_robot_config.py `algorithm`, `policy`).
# Not selected directly; dreg/normal/areg/ppg include it.  Every key except name/actor/critic/description is
# passed to the rsl-rl algorithm class (`class_name`) as a constructor argument.
name: ???
class_name: parkour.algorithms:GammaRegPPO
gamma: 0.99            # nominal discount: the objective, logged
gamma_reg: ${.gamma}   # discount used for GAE, TD(lambda) targets and the time-out bootstrap
reward_scaling: false  # multiply learner rewards by gamma_reg/gamma (Appendix B's equivalence)
lam: 0.95
learning_rate: 2.0e-4
schedule: adaptive
desired_kl: 0.01
clip_param: 0.2
entropy_coef: 0.01
value_loss_coef: 1.0
use_clipped_value_loss: true
num_learning_epochs: 5
num_mini_batches: 4
max_grad_norm: 1.0
optimizer: adam
# CUDA graphs for the PPO side (docs/performance.md, "CUDA graphs"), used on CUDA only; the CPU runs rsl-rl's
# own update and act. tests/test_graphed_update.py checks them against rsl-rl: the same parameters, learning rate and
# actions.
# cuda_graph_update: the update's mini-batch step as one CUDA graph (parkour/algorithms/graphed_update.py), the same
# step as rsl-rl's without host syncs; configurations it does not cover use rsl-rl's PPO.update.
cuda_graph_update: true
# cuda_graph_act: rsl-rl's act (the rollout's policy step) replayed as a CUDA graph (parkour/algorithms/graphed_act.py).
cuda_graph_act: true
actor:
  class_name: MLPModel
  hidden_dims: [512, 256, 128]
  activation: elu
  # Running mean/std of the inputs: the privileged block (mass in kg, xi, friction) has very different scales from
  # the proprioception; the normalizer is a buffer of the model, so it is saved, fine-tuned and exported with it.
  obs_normalization: true
  distribution_cfg:
    class_name: GaussianDistribution
    # EP starts at 1.0.  With the env's only_positive reward clipping, std-1 exploration noise makes the penalties
    # (action rate, joint acceleration, angular velocity) outweigh the tracking terms on ~98% of steps (measured:
    # 2% of steps > 0 vs 70% standing still), so the reward is ~0 and the entropy bonus just grows std.  On a CPU
    # run (64 robots x 24 steps, 150 iterations) std 1.0 gave episode reward 0.0005 -> 0.0002 (std 1.00 -> 1.10),
    # std 0.5 gave 0.08 -> 0.21.  The clipping, not the sample count, is the cause, so 0.5 is the default everywhere.
    init_std: 0.5
    std_type: scalar
critic:
  class_name: MLPModel
  hidden_dims: [512, 256, 128]
  activation: elu
  obs_normalization: true

# rsl-rl OnPolicyRunner settings plus our job loop (iteration budget, export).
num_steps_per_env: 24          # EP: 24 steps/env/iteration
max_iterations: 6000           # paper: 6000 pre-training iterations (finetune.yaml sets 400)
save_interval: 50              # model_<it>.pt every N iterations (+ the final one); 0: only the final one
progress_s: 0                  # a progress line at most this often [s] (the first and last iteration always); 0: every one
git_diff: true                 # <run dir>/git/<repo>.diff: the commit and uncommitted changes of this repository
init_at_random_ep_len: true    # spread episode ends over the first rollout (fresh runs only, not resume/fine-tune)
check_for_nan: true
logger: tensorboard
torch_compile_mode: null
obs_groups:                    # asymmetric actor-critic: the env's obs groups per network
  # The paper's policy pi(a_t | s_t) reads the whole state: x_t, m_t, h_t and the privileged e'_t (base velocity)
  # and e_t (mass, CoM, ξ, friction, motor strength), as EP's first-phase policy does: a design-conditioned
  # generalist (Online-PCODP) must know its legs. [policy] alone: proprioception, scan and history (deployable).
  # A job that loads a checkpoint reads the actor's groups from it (parkour.checkpoints.adopt_checkpoint_layout).
  actor: [policy, privileged]
  critic: [critic]
export:
  jit: true                    # exported/policy.pt
  onnx: true                   # exported/policy.onnx

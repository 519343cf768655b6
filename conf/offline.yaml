# python -m codesign.offline offline.method=offline_pcodp|eat: the offline co-design baselines' policy (paper Sec. III-C).
# 1. an expert per typical morphology: the generalist fine-tuned on it with PPO (online RL; 0 iterations: the
#    generalist itself); 2. its stochastic rollouts recorded as a shard; 3. one ξ-conditioned policy learned offline
#    from all shards: TD3-BC (Offline-PCODP, Chen 2023) or a Decision Transformer (EAT, Yu 2023).
# The result, <out_dir>/model.pt, goes wherever a generalist does: codesign.run codesign.method=offline_pcodp
# checkpoint=<out_dir>/model.pt, codesign.heatmap checkpoint=..., the jump ladder. Rerun to resume.
defaults:
  - job_defaults
  - _self_
  - experiment: null          # after _self_: experiment=smoke overrides this file too
  - override /task: long_jump  # the task the experts are fine-tuned and recorded on (the heatmap's task)
  - override hydra/job_logging: stdout

job: offline
checkpoint: checkpoints/generalist/model.pt  # the pretrained generalist the experts start from
resume: true                  # an out_dir of the same method and config is continued (false: refuse it)
out_dir: null                 # default runs/offline/<task>-<method>

env:
  num_envs: 256               # robots per expert fine-tune and per recorded shard
runner:
  max_iterations: 400         # expert fine-tune iterations (offline.expert_iterations overrides; 0 = no fine-tune)

offline:
  method: offline_pcodp       # offline_pcodp (TD3-BC) | eat (Decision Transformer)
  # the heatmap's grid [lo, hi, n]: the typical morphologies are its two diagonals minus the centre
  grid: ['${morphology.xi_range[0]}', '${morphology.xi_range[1]}', 9]
  morphologies: null          # or an explicit list of ξ (overrides grid)
  expert_iterations: ${runner.max_iterations}
  collect_steps: 1000         # policy steps recorded per morphology (x env.num_envs transitions; 20 s = 1000 steps)
  stochastic: true            # behaviour actions sampled from the expert's Gaussian
  train_steps: 100000         # gradient steps of the offline learner
  save_every: 2000            # learner checkpoint (resume) and progress line interval
  target_return_quantile: 1.0 # EAT: the return the transformer is conditioned on = this quantile of the data's returns
  td3bc:                      # codesign.offline.td3bc.TD3BCConfig (Fujimoto & Gu 2021's defaults)
    hidden: [512, 256, 128]
    actor_lr: 3.0e-4
    critic_lr: 3.0e-4
    batch_size: 1024
    discount: 0.99
    tau: 0.005
    policy_noise: 0.2         # target policy smoothing, x max_action
    noise_clip: 0.5
    policy_freq: 2            # delayed actor / target updates
    alpha: 2.5                # the BC trade-off: lambda = alpha / mean|Q|
    max_action: ${env.clip_actions}   # tanh spans the range the env clips actions to
  dt:                         # codesign.offline.dt.DTConfig (Chen et al. 2021's gym setup)
    context: 20               # K steps of (return-to-go, state, action) tokens
    embed_dim: 128
    layers: 3
    heads: 1
    dropout: 0.1
    lr: 1.0e-4
    weight_decay: 1.0e-4
    warmup_steps: 1000
    batch_size: 64
    max_timestep: 1024        # >= the episode length in policy steps (20 s = 1000)
    rtg_scale: 1.0
    max_action: ${env.clip_actions}

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false

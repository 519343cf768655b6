# What every job composes (pretrain, finetune, evaluate, codesign, heatmap, offline; diagnose and play through
# evaluate): the groups of a parkour run and where it runs. A job's file lists this first, then _self_, then
# `experiment: null` (last, so that experiment=smoke overrides the job's own values too); it picks other group
# options with `override /task: long_jump`.
defaults:
  - morphology: default       # morphology.bounds: the ξ range (Spatial-DR, the co-design search space)
  - sim: default
  - env: default
  - task: parkour
  - dr: spatial               # physical DR per robot; a fixed morphology.xi overrides the ξ sampling
  - algo: dreg                # a job that loads a checkpoint must match its algorithm
  - runner: default
  - _self_

device: cpu                   # cpu | cuda:0
seed: 1
torch_threads: null           # CPU threads for torch; null = torch default (experiment=smoke: 1)
cuda_tf32: true               # TF32 tensor-core matmuls on CUDA (policy, critic, PPO update); no effect on CPU

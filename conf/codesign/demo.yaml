# make demo (codesign/demo.py): a tiny end-to-end co-design on 2 CPU cores with the real stack, a few minutes.
# Composed as codesign=demo experiment=smoke: few robots, small networks, short episodes.
defaults:
  - default
n_trials: 12                  # 4 Sobol + 8 qLogNEI trials
n_init: 4
q: 1
bo:
  num_restarts: 4
  raw_samples: 64
  mc_samples: 64
evaluate:
  env:
    num_envs: 16              # robots in each fitness evaluation
    # 8 s, not the smoke 2 s: time to reach the course's first obstacles (the first slot starts 1.5 m ahead of the
    # spawn point), so that the ranking is of robots jumping gaps, not of walks on the run-up
    episode_length_s: 8.0
demo:
  out_root: runs/demo         # each demo run gets <out_root>/<timestamp>/{pretrain,codesign}
  finetune_iterations: 10     # per candidate (paper: 400)
  num_envs: 4                 # robots per fine-tune
  # Short smoke pretrain (skipped when checkpoints/ ships a *.pt): the generalist every candidate starts from.
  pretrain_overrides: [experiment=smoke, runner.max_iterations=50]

# python -m codesign.heatmap checkpoint=PATH [heatmap.finetune=true]: the paper's Fig. 6, one policy's fitness on
# 81 morphologies, ξ = [v_F, v_F, v_H, v_H] on a 9 x 9 grid. Rerun with the same out_dir to resume.
defaults:
  - job_defaults
  - _self_
  - experiment: null          # after _self_: experiment=smoke overrides this file too
  - override /task: long_jump
  - override hydra/job_logging: stdout

job: heatmap
checkpoint: checkpoints/generalist/model.pt  # the policy to map (default: the shipped one): the generalist, or the starting point of per-cell fine-tunes
resume: true                  # an out_dir holding this heatmap's record is continued (false: refuse it)
out_dir: null                 # default runs/heatmap/<task>-<generalist|finetuned>

env:
  num_envs: 256               # robots per cell evaluation (as evaluate.yaml)
runner:
  max_iterations: 400         # per-cell fine-tune iterations when heatmap.finetune=true
  save_interval: 0            # only the final checkpoint: a resumed heatmap re-runs an unfinished cell anyway
  progress_s: 30              # a fine-tune line at most every 30 s
  git_diff: false             # it would copy the same diff into every candidate's dir

heatmap:
  # linspace(lo, hi, n) for both axes (paper: 0.6 ... 1.4, 81 cells)
  grid: ['${morphology.xi_range[0]}', '${morphology.xi_range[1]}', 9]
  limits: ${morphology.xi_range}  # the grid must lie inside the generalist's pre-training range
  finetune: false             # true: fine-tune the policy on each cell's ξ before evaluating it (Fig. 6(d))
  finetune_overrides: {}      # merged over this config for the per-cell fine-tunes only (e.g. {env: {num_envs: 4096}})
  candidate_mode: inprocess   # inprocess | subprocess (a crash then only fails that cell)
  candidate_timeout_s: null
  reuse_env: true             # inprocess only: one simulator for all cells, its build-time state restored per cell
  workers: 1                  # cells evaluated concurrently (subprocess mode)
  max_consecutive_failures: 5 # stop after this many failed cells in a row (a systematic fault); 0: never
  retry_failed: false         # a resumed heatmap first re-runs its failed cells
  title: null                 # plot title (default: task, mode, checkpoint name)

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false

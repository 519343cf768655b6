# python -m codesign.run checkpoint=PATH task=long_jump: morphology BO with a fine-tune per candidate (paper Sec. II-D).
# Composes the same groups as finetune.yaml (each candidate *is* a fine-tune job) plus the codesign group.
# Run again with the same run_dir to resume; python -m codesign.report RUN_DIR rebuilds the report.
defaults:
  - job_defaults
  - codesign: default
  - _self_
  - experiment: null          # after _self_: experiment=smoke overrides this file too
  - override /task: long_jump  # long_jump | high_jump (paper Tab. III); the report names it
  - override hydra/job_logging: stdout   # no <job>.log file: Hydra must not write into a run dir before validation

job: codesign
checkpoint: checkpoints/generalist/model.pt  # the pretrained generalist (shipped: see its MODEL_CARD.md); any model_<it>.pt
resume: true                  # a run_dir that already holds a record is continued (false: refuse it)
run_dir: runs/codesign/${task.name}-${codesign.method}

runner:                       # each candidate's fine-tune
  max_iterations: 400         # fine-tune iterations per candidate (paper: 400)
  save_interval: 0            # only the final checkpoint: a resumed co-design re-runs an unfinished candidate anyway
  progress_s: 30              # the trial lines are the co-design's progress; a fine-tune line at most every 30 s
  git_diff: false             # it would copy the same diff into every candidate's dir

hydra:
  run:
    dir: .                    # the job owns run_dir (created only once the inputs are valid)
  output_subdir: null         # the job saves config.yaml / config.resume-K.yaml itself, never replacing one
  job:
    chdir: false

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
  # normal: PPO with gamma_reg = gamma = 0.99, i.e. NO discount regularization. From scratch on one H200 it reached
  # gap / platform / hurdle / step curriculum levels 3.5 / 6.2 / 8.8 / 8.6 at iteration 950 against 1.5 / 3.9 / 7.9 /
  # 6.6 with the paper's D-Reg at gamma_reg = 0.97 (docs/recipe_checks.md). algo=dreg is the paper's D-Reg
  # (gamma_reg < gamma); algo=areg|ppg the other baselines. A job that loads a checkpoint needs its learner class
  # (normal and dreg share one: a D-Reg checkpoint fine-tunes under normal and back).
  - algo: normal
  - runner: default
  - _self_

device: cpu                   # cpu | cuda:0
seed: 1
torch_threads: null           # CPU threads for torch; null = torch default (experiment=smoke: 1)
cuda_tf32: true               # TF32 tensor-core matmuls on CUDA (policy, critic, PPO update); no effect on CPU
# What a job prints: false, its own [<job>] lines (one per iteration, trial, evaluation; runner.progress_s spaces the
# iteration lines); true, also the libraries' output: rsl-rl's per-iteration block and model printouts, Warp's
# banner and module loads, MuJoCo-Warp's in-kernel solver-limit prints (sim.solver_limit_warnings), the ONNX
# exporter's warnings. The solver limit is counted either way (progress.jsonl solver_limit_worlds, the progress line).
verbose: false
warp:
  # Warp's kernel cache, shared by every process that builds a simulator (co-design candidate jobs, tests, benches):
  # a process finds the kernels an earlier one compiled instead of compiling them again (a cold cache: ~1 min on a
  # 2-core CPU, minutes on a GPU). Relative: to the repository; put it on a filesystem every node sees for
  # codesign.dispatch=slurm (docs/scaling.md). Warp appends its version. WARP_CACHE_PATH, when set, wins.
  cache_dir: ${oc.env:WARP_CACHE_PATH,.cache/warp}
  compile_notice_s: 5.0       # print one line once a process has compiled kernels for this long (a cold cache)

# How every evaluation runs (parkour.api.evaluate: the evaluate job, each co-design candidate's fitness, the heatmap's
# cells, the experiments).
evaluate:
  course: true                # on the task's fitness course (parkour/course.py, task.course): robots over every
                              # level in a fixed order, obstacles past the training range; false: the training tiles
  out_json: null              # the evaluate job's result file; default: <run dir>/eval.json
  max_steps: null             # cap on policy steps (null: the episode length + 1)
  progress_s: 30              # print a progress line at most this often during the episode (0: never)

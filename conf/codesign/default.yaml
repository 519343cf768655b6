# Co-design loop settings (codesign/): BoTorch SingleTaskGP + qLogNoisyExpectedImprovement on the unit cube.
# How a candidate's policy is made (codesign.fitness.METHODS): ours: the generalist fine-tuned on it | online_pcodp:
# the generalist as is | scratch: standard training from scratch (costly) | offline_pcodp, eat: an offline model of
# python -m codesign.offline as is. A new method is one function (docs/extending.md).
method: ours
n_trials: 30                  # total trials, Sobol ones included (paper: 30 candidates)
n_init: 5                     # scrambled Sobol initial design (seed = top-level seed)
q: 1                          # candidates per BO round; q > 1 proposes a batch evaluated side by side
workers: 1                    # candidates of a batch run concurrently (needs candidate_mode=subprocess)
candidate_mode: inprocess     # inprocess | subprocess (a crash, OOM or hang then only fails that trial)
candidate_timeout_s: null     # subprocess only: kill a candidate after this long (failed trial)
reuse_env: true               # inprocess only: one fine-tune and one evaluation simulator for all candidates, its
                              # build-time state restored before each use (saves ~20 s of env build per candidate on CPU)
max_consecutive_failures: 5   # stop after this many failed trials in a row (a systematic fault); 0: never
retry_failed: false           # a resumed run first re-runs the record's failed trials (same ξ, a new attempt)
limits: ${morphology.xi_range}  # morphology.bounds must lie inside the generalist's pre-training range
report: true                  # write report.md + plots at the end
bo:
  noise: observed             # observed: GP noise = evaluation stderr² (FixedNoise) | inferred: learned, homoscedastic
  min_noise_rel: 1.0e-3       # floor on the observed noise std, relative to std(fitness)
  num_restarts: 10            # optimize_acqf multi-start L-BFGS-B
  raw_samples: 256            # Sobol raw samples to pick the restarts
  mc_samples: 256             # qLogNEI quasi-MC posterior samples
  sequential: true            # q > 1: greedy sequential batch (incremental qLogNEI) instead of joint
  failed_policy: skip         # failed trials: skip (left out of the GP) | worst (GP sees the worst fitness there:
                              # steers away from ξ whose fine-tune crashes) | pending (qLogNEI counts them as covered)
# Merged over the composed config for the two halves of a candidate (e.g. evaluation with more robots).
finetune: {}
evaluate:
  env:
    num_envs: 256             # N robots in the fitness (paper eq. 4), as evaluate.yaml
# Where the candidates of a batch run (codesign/dispatch.py, docs/scaling.md). local: as set by candidate_mode above.
# submitit_local | gpus | slurm: one submitit job per candidate, q of them at once (codesign.workers is raised to q).
dispatch: local               # local | submitit_local | gpus | slurm
dispatcher:
  timeout_min: 120            # per candidate job (codesign.candidate_timeout_s, if set, wins); then a failed trial
  gpus: null                  # dispatch=gpus: GPU indices of this node, one candidate each (null: all torch sees)
  gpus_per_job: 0             # dispatch=submitit_local: GPUs per job (0: a CPU job, CUDA_VISIBLE_DEVICES="")
  results_timeout_s: 15       # after a job ended, how long to wait for its result file (slow shared filesystems)
  poll_s: 1.0                 # job state polling interval
  slurm:                      # dispatch=slurm: submitit SlurmExecutor -> sbatch options (null: left out)
    partition: null
    time_min: null            # null: dispatcher.timeout_min
    gpus_per_job: 1           # --gpus-per-node of each candidate job (the job sees its GPU as cuda:0)
    cpus_per_task: 8
    mem_gb: null
    account: null
    qos: null
    constraint: null
    job_name: codesign-candidate
    setup: []                 # shell lines run before the job (module load ..., source .venv/bin/activate)
    additional_parameters: {}  # any other sbatch option, e.g. {gres: "gpu:a100:1"}

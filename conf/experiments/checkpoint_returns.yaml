# python -m codesign.experiments.checkpoint_returns: the evaluation return of a run's checkpoints (paper Fig. 5:
# fine-tuning against standard training, measured on fixed tiles instead of the lagging training curve).
job: evaluate                 # the Hydra config the evaluations are composed from (conf/evaluate.yaml)
robots: 256                   # env.num_envs of every evaluation: one deterministic episode per robot
converge_se: 2.0              # "converged at": the first checkpoint from which on every return is within this many
                              #   standard errors (of the difference) of the run's last one
overrides: []                 # Hydra overrides applied before the command line's (e.g. task=long_jump)
out_dir: runs/experiments/checkpoint_returns

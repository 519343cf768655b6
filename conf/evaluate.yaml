# python -m parkour.evaluate checkpoint=PATH morphology.xi=[a,b,c,d]: the paper's fitness f (eq. 4): N robots of
# one ξ run one full episode each with the deterministic (mean) action; mean undiscounted return and its stderr.
defaults:
  - job_defaults
  - _self_
  - experiment: null          # after _self_: experiment=smoke overrides this file too

job: evaluate
checkpoint: ???
resume: false

env:
  num_envs: 256               # N robots (EP's evaluation uses 256)

hydra:
  run:
    dir: runs/evaluate/${now:%Y-%m-%d_%H-%M-%S}

# python -m parkour.pretrain [overrides]: the generalist policy (paper Sec. II-B): Spatial-DR over ξ ~ U(bounds),
# discount-regularized PPO.  dr=none (all ξ = 1) and dr=temporal (81 ξ switched in place) are the DR baselines,
# algo=normal|areg|ppg the regularization baselines.
defaults:
  - job_defaults
  - _self_
  - experiment: null          # after _self_: experiment=smoke overrides this file too

job: pretrain
checkpoint: null              # optional warm start (actor + critic, fresh optimizer)
resume: false                 # continue the run in hydra.run.dir from its last model_<it>.pt

hydra:
  run:
    dir: runs/pretrain/${now:%Y-%m-%d_%H-%M-%S}

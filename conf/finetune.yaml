# python -m parkour.finetune checkpoint=PATH morphology.xi=[a,b,c,d]: fine-tune the generalist on one ξ
# (paper Sec. II-C-1): every robot has the same ξ, actor and critic come from the checkpoint, the optimizer is fresh.
# checkpoint=null is the paper's Standard Training baseline (from scratch on that ξ).
defaults:
  - job_defaults
  - _self_
  - experiment: null          # after _self_: experiment=smoke overrides this file too

job: finetune
checkpoint: ???               # path to a pretrained model_<it>.pt, or null for standard training
resume: false

runner:
  max_iterations: 400         # paper: 400 fine-tuning iterations per morphology

hydra:
  run:
    dir: runs/finetune/${now:%Y-%m-%d_%H-%M-%S}

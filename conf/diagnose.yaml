# python -m parkour.diagnose CHECKPOINT [key=value ...]: what a policy does, per tile type, on the CPU in about a
# minute: the curriculum its training left (the checkpoint's saved robots), then one deterministic episode per robot
# on fixed tiles, with where and how each episode ended and the reward terms per second. Overrides as for evaluate.
defaults:
  - evaluate
  - _self_

job: diagnose
checkpoint: null              # the positional CHECKPOINT
evaluate:
  course: false               # the training tiles of the task; true: its fitness course (parkour/course.py)
env:
  num_envs: 64
  curriculum:
    enabled: false            # robots stay on the tiles diagnose.tiles puts them on
morphology:
  xi: [1.0, 1.0, 1.0, 1.0]    # the nominal robot unless overridden
diagnose:
  tiles: spread               # spread: as many robots per tile type, each type's over every level and its columns
                              # training: a random sample of the tiles of the checkpoint's saved robots
                              # level: every robot on level diagnose.level (e.g. 0: the first rung of each type)
  level: 0
  types: null                 # only these tile types, e.g. [platform]; null: every type of the task
  out_json: null              # default: <run dir>/diagnose.json
hydra:
  run:
    dir: runs/diagnose/${now:%Y-%m-%d_%H-%M-%S}

# python -m codesign.experiments.jump_ladder: the widest gap (task=long_jump) and highest platform (task=high_jump)
# a policy clears in >= 80 % of its attempts, per morphology ξ (paper Tab. IV).
job: evaluate
tasks:                        # task -> the tile type whose obstacles form the ladder
  long_jump: gap
  high_jump: platform
default_xi:                   # morphologies evaluated when no --xi is given: the nominal robot and three others
  - [1.0, 1.0, 1.0, 1.0]      # nominal
  - [1.0, 1.0, 1.3, 1.3]      # long hind legs
  - [0.8, 0.8, 1.3, 1.3]      # short front, long hind (the paper's long-jump optimum shape)
  - [1.2, 1.2, 1.2, 1.2]      # long legs (the paper's high-jump optimum shape)
attempts: 256                 # robots = attempts; each robot's first episode is one attempt
threshold: 0.8                # "cleared" = success rate >= 80 %
min_attempts: 5               # a rung with fewer attempts than this is reported but never counts as cleared
timeout_is_failure: true      # an episode that timed out after clearing k obstacles: a failure at obstacle k+1
                              #   (a policy that stands in front of an obstacle fails it); false: no attempt
value_decimals: 3             # obstacle values (m) are grouped after rounding to this many decimals
# The ladder runs on the task's fitness course (evaluate.course, parkour/course.py): robots over every level in a
# fixed order, rungs to the course's top (long jump 1.4 m gaps, high jump 0.9 m platforms).
overrides:                    # before the command line's
  - env.curriculum.enabled=false   # every rung of the ladder gets attempts, also with evaluate.course=false
out_dir: runs/experiments/jump_ladder

# Mixed parkour (pretraining): EP's type mix with the seed paper's wider gap/platform ranges. Every type starts at a
# trivial size on level 0 (5 cm: a walking robot crosses it) so that each type's curriculum has a rung the policy
# can climb from; with EP's 0.1 m (0.1-0.15 m hurdles) robots on platform, hurdle and step tiles stayed on level 0.
name: parkour
v_cmd: null                     # null = env.commands.v_cmd
terrain:
  ladder: false                 # every obstacle of a tile at the tile's difficulty
  proportions: {gap: 0.25, platform: 0.25, hurdle: 0.2, step: 0.2, flat: 0.1}
  params:
    gap:
      width: [0.05, 1.2]        # m at d = 0 / d = 1 (EP 0.1 + 0.7 d; the paper reaches 1.0 m)
      depth: [0.2, 1.0]         # m, U (EP)
      landing: 0.5              # min run-up / landing before/after the gap inside its slot [m]
    platform:
      height: [0.05, 0.7]       # m at d = 0 / 1 (EP step 0.45 max; the paper 0.55)
      length: [1.0, 1.4]        # box length U [m]
      approach: 0.4             # min flat run-up before / after the box inside its slot [m]
    hurdle:
      height_lo: [0.05, 0.2]    # U(lo(d), hi(d)); EP: lo = 0.1 + 0.1 d, hi = 0.15 + 0.25 d
      height_hi: [0.08, 0.4]
      thickness: [0.1, 0.4]     # 0.1 + 0.3 d
      approach: 0.4
    step:
      height: [0.05, 0.45]      # up-then-down stair; EP 0.1 + 0.35 d
course: {}                      # the fitness course (parkour/course.py): the training ranges above

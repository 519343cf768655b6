# Long jump: gaps only, a width ladder over the difficulty rows (and across each tile).
name: long_jump
v_cmd: null
terrain:
  ladder: true                  # obstacle k of level i at d = (i + k / n_obs) / (rows - 1), capped at 1
  proportions: {gap: 1.0}
  params:
    gap:
      width: [0.1, 1.2]         # up to 1.2 m at the top level
      depth: [0.2, 1.0]
      landing: 0.5
# The fitness course (paper eq. 4; parkour/course.py): the same ladder with gaps to 1.4 m (the widest a 2.42 m
# obstacle slot of an 18 m tile holds with its 0.5 m landings), past the fine-tune's curriculum (1.2 m), so better legs
# always have rungs left to score on.
course:
  gap:
    width: [0.1, 1.4]

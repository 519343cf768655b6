# High jump: platforms (boxes to jump onto) only, a height ladder over the difficulty rows (and across each tile).
name: high_jump
v_cmd: null
terrain:
  ladder: true
  proportions: {platform: 1.0}
  params:
    platform:
      height: [0.1, 0.7]        # up to 0.7 m at the top level
      length: [1.0, 1.4]
      approach: 0.4
# The fitness course (paper eq. 4; parkour/course.py): the same ladder with platforms to 0.9 m, past the fine-tune's
# curriculum (0.7 m), so better legs always have rungs left to score on.
course:
  platform:
    height: [0.1, 0.9]

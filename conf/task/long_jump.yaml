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

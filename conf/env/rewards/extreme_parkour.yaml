# Reward recipe (env/rewards=extreme_parkour, the default): the paper's 12 terms and weights (its Appendix table,
# which are Extreme Parkour's) with the three parts of EP's code that the table leaves out. Why the default: with the
# table alone a robot that stands in front of an obstacle keeps 35 % of a moving robot's reward per step (yaw tracking
# pays while standing; measured on a generalist trained with env/rewards=paper), and such a policy learns to park
# there. EP's collision and stumble penalties zero the (clipped) step reward of a robot pressed against
# an obstacle face, and its goal normalisation makes progress worth the same at every command speed.
only_positive: true           # EP clips the summed step reward at 0
clearance_above_level: 3      # EP: the feet-edge term is active only on terrain levels > 3
stumble_ratio: 4.0            # EP feet_stumble: |F_xy| > 4 |F_z|
collision_threshold: 0.1      # N (needs body contact forces from the sim: sim.body_contact_sensor)
goal_tracking_normalized: true  # EP: min(<v, d>, v_cmd) / v_cmd; the paper's table prints it without the division
# Multipliers of raw terms on every tile but the flat ones (EP: orientation only on its flat tiles, v_z halved on
# the others): climbing pitches the trunk and a jump needs v_z.
obstacle_tile_scale: {orientation: 0.0, lin_vel_z: 0.5}
scales:                       # multiplied by dt = 0.02
  goal_tracking: 1.5
  clearance: -1.0
  yaw_tracking: 0.5
  lin_vel_z: -1.0
  ang_vel_xy: -0.05
  action_rate: -0.1
  hip_position: -0.5
  joint_acceleration: -2.5e-7
  joint_cosmetic: -0.04
  torque_change: -1.0e-7
  torque_penalty: -1.0e-5
  orientation: -1.0
  collision: -10.0            # EP: trunk, thigh and calf boxes in contact (> collision_threshold N), each
  feet_stumble: -1.0          # EP: a foot pushed sideways, |F_xy| > stumble_ratio |F_z|

# Reward recipe env/rewards=paper: the paper's Appendix table as printed, 12 terms, goal tracking without EP's
# division by v_cmd, every term on every tile.
defaults:
  - extreme_parkour
  - _self_
goal_tracking_normalized: false
obstacle_tile_scale: null     # every term on every tile
scales:
  collision: 0.0
  feet_stumble: 0.0

# Parkour environment (envs/parkour_env.py). Figures follow Extreme Parkour (EP, Cheng et al. 2023) unless noted.
defaults:
  - rewards: extreme_parkour    # env/rewards=paper: the paper's 12-term table as printed (conf/env/rewards/)
  - _self_
num_envs: 6144                  # paper Sec. III-A: N = 6144 robots (a GPU figure: CPU runs pass env.num_envs=64)
episode_length_s: 20.0          # 1000 policy steps at 50 Hz
action_scale: 0.25              # joint target = q_default + 0.25 a
clip_actions: 4.8               # EP clips a at 1.2 / action_scale
cuda_graph: true                # on CUDA, replay the env's two static-shape phases as captured torch CUDA graphs
# The resets of a step as a masked reset of every done world: no host sync in the step, and on CUDA one more
# captured graph. Logs are then emitted every step (zeros with episodes_done 0 in a step where no episode ended).
# auto = on where the env replays CUDA graphs, off on the CPU (there it would write every world's boxes each step and
# log zeros in the many steps of a small run where no episode ends). On CUDA, with the three other graph switches,
# PPO runs at 677 k samples/s against 306-386 k eagerly on an H200 (docs/performance.md).
reset_in_graph: auto            # true | false | auto
spawn:
  height_margin: 0.03           # spawn the trunk this far above its analytic standing height (per ξ)
  yaw_range: 0.0                # initial yaw ~ U(-r, r) [rad]
terrain:
  num_rows: 10                  # difficulty levels, d = i / (rows - 1)
  num_cols: 20                  # type columns (types from task.terrain.proportions)
  tile_length: 18.0             # m along +x (running direction)
  tile_width: 4.0               # m along y
  # m horizontal. 0.1, not EP's 0.05: MuJoCo-Warp keeps at most 50 contacts per box-heightfield pair, and a trunk or
  # calf box lying on a 5 cm grid exceeds that; the dropped contacts let boxes sink in and the physics diverged
  # (CPU, 128 random-acting robots x 300 steps: 131-173 diverged world-steps at 0.05 m, 11 at 0.1 m).
  resolution: 0.1
  vertical_resolution: 0.005    # m, roughness quantisation
  border: 5.0                   # flat border around the grid [m]
  start_platform: 2.5           # flat run-up at the start of every tile [m]
  end_margin: 1.0               # flat run-out at the end of every tile [m]
  spawn_x: 1.0                  # spawn this far into the tile [m]
  num_obstacles: 6              # per tile -> 8 waypoints (start, 6 obstacles, end)
  lateral_offset: 0.4           # waypoint y offset ~ U(-0.4, 0.4) [m] (EP gap offsets)
  roughness: [0.01, 0.02]       # per-tile uniform noise amplitude [m] ("light": EP uses [0.02, 0.06]); heightfield physics only
  edge_threshold: 0.1           # a height jump > 0.1 m between neighbouring vertices (noise-free) is an edge
  edge_width: 0.05              # clearance: a foot within 5 cm (along x / y) of an edge's ramp midpoint is on it
  seed: 0
  # What the physics collides with. heightfield: the whole map as one shared MuJoCo heightfield, roughness included.
  # boxes: every robot its own tile as boxes, one per flat segment of the tile's noise-free profile (gaps, platforms,
  # hurdles and steps span the tile's width), the roughness left out (envs/terrain.py, docs/performance.md).
  physics: boxes
  box_apron: [10.0, 3.0]        # boxes: the tile's first / last segment [m along x] and its sides [m along y] reach this far out
  # boxes: obstacles exactly as drawn (a 0.83 m gap is 0.83 m wide); false: snapped to the heightfield's cells
  box_exact: true
  # boxes: the ground between obstacles as pieces of random height (the heightfield's `roughness` has no boxes);
  # about twice the boxes per robot. EP's noise is there for foot clearance: a policy trained on flat ground lifts its
  # swing feet 2.5 cm, half its first 5 cm obstacles. The recipe of the shipped generalist (docs/recipe_checks.md).
  # Newton colours the contact graph on the CPU for it: a GPU machine needs Warp's CPU compiler (warp-clang).
  box_roughness:
    enabled: true
    amplitude: [0.01, 0.03]     # per tile a ~ U(amplitude); each piece at U(-a, a) [m]
    piece: [0.4, 0.8]           # piece length U [m]
  # boxes + CUDA graphs: after resets, one graphed write of every world's boxes instead of an eager write per reset.
  # Used only where the env replays CUDA graphs (the CPU keeps the eager write).
  boxes_in_graph: true
scan:                           # EP measured points, relative to the base, yaw-rotated
  x: [-0.45, 1.2, 12]
  y: [-0.75, 0.75, 11]
  offset: 0.3                   # value = clip(z_base - offset - h, -clip, clip)
  clip: 1.0
goals:
  reach_threshold: 0.2          # waypoint reached within 0.2 m (base xy)
commands:
  v_cmd: [0.3, 0.8]             # m/s, one per episode (task may override)
curriculum:
  enabled: true
  max_init_level: 2             # initial level ~ U{0..2} (EP 5: its level 0 is harder than ours)
  promote: 0.8                  # up if distance > 0.8 v_cmd T (or every goal reached)
  demote: 0.4                   # down if distance < 0.4 v_cmd T
  top: saturate                 # beyond the top level: saturate | random (EP)
  change_column: 0.0            # at each episode end, the chance of a new random type column (level kept); EP: 0
parked:                         # diagnostics: a robot is parked when its farthest x has not grown by min_progress
  seconds: 3.0                  # for this long while waypoints remain (logged as parked, parked/<type>)
  min_progress: 0.2             # m
termination:
  max_roll: 1.5
  max_pitch: 1.5
  min_base_z: -0.25             # world z (terrain floor is 0): fell into a pit (EP)
  min_height_above_terrain: 0.0 # base below the terrain surface under it
  max_base_speed: 50.0          # m/s; faster (or non-finite) = the physics diverged: the world ends as a fall and resets
observations:
  history_len: 10
  zero_yaw_in_history: true     # EP masks the yaw entries of the proprio history
  contact_threshold: 1.0        # N, foot contact if |F| > threshold
  scales:
    ang_vel: 0.25
    dof_vel: 0.05
    lin_vel: 2.0
    added_mass: 1.0
    com: 1.0
    xi: 1.0                     # privileged ξ enters as (ξ - 1) * scale
    friction: 1.0
    motor_strength: 1.0         # as (m - 1) * scale

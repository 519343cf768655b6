morphology:
  xi_range:
  - 0.6
  - 1.4
  bounds: ${.xi_range}
  xi: null
  template: urdf_templates/quadruped.urdf
  eta:
    a: 0.0
    b: 0.3787
    c: 0.6213
    d: 0.0
sim:
  dt: 0.005
  substeps: 4
  kp: 40.0
  kd: 1.0
  armature: 0.01
  friction: 1.0
  terrain_friction: 0.01
  contact_ke: 2500.0
  contact_kd: 100.0
  rigid_gap: 0.01
  hfield_block: null
  safety_plane_depth: 1.0
  spawn_clearance: 0.02
  solver: newton
  integrator: implicitfast
  cone: pyramidal
  iterations: 10
  ls_iterations: 10
  tolerance: 1.0e-08
  native_ccd: false
  ccd_iterations: 35
  solver_limit_warnings: ${oc.select:verbose,false}
  nconmax: 48
  njmax: 208
  graph: true
  body_contact_sensor: true
env:
  rewards:
    only_positive: true
    clearance_above_level: 3
    stumble_ratio: 4.0
    collision_threshold: 0.1
    goal_tracking_normalized: true
    obstacle_tile_scale:
      orientation: 0.0
      lin_vel_z: 0.5
    scales:
      goal_tracking: 1.5
      clearance: -1.0
      yaw_tracking: 0.5
      lin_vel_z: -1.0
      ang_vel_xy: -0.05
      action_rate: -0.1
      hip_position: -0.5
      joint_acceleration: -2.5e-07
      joint_cosmetic: -0.04
      torque_change: -1.0e-07
      torque_penalty: -1.0e-05
      orientation: -1.0
      collision: -10.0
      feet_stumble: -1.0
  num_envs: 6144
  episode_length_s: 20.0
  action_scale: 0.25
  clip_actions: 4.8
  cuda_graph: true
  reset_in_graph: auto
  spawn:
    height_margin: 0.03
    yaw_range: 0.0
  terrain:
    num_rows: 10
    num_cols: 20
    tile_length: 18.0
    tile_width: 4.0
    resolution: 0.1
    vertical_resolution: 0.005
    border: 5.0
    start_platform: 2.5
    end_margin: 1.0
    spawn_x: 1.0
    num_obstacles: 6
    lateral_offset: 0.4
    roughness:
    - 0.01
    - 0.02
    edge_threshold: 0.1
    edge_width: 0.05
    seed: 0
    physics: boxes
    box_apron:
    - 10.0
    - 3.0
    box_exact: true
    box_roughness:
      enabled: true
      amplitude:
      - 0.01
      - 0.03
      piece:
      - 0.4
      - 0.8
    boxes_in_graph: true
  scan:
    x:
    - -0.45
    - 1.2
    - 12
    'y':
    - -0.75
    - 0.75
    - 11
    offset: 0.3
    clip: 1.0
  goals:
    reach_threshold: 0.2
  commands:
    v_cmd:
    - 0.3
    - 0.8
  curriculum:
    enabled: true
    max_init_level: 9
    promote: 0.8
    demote: 0.4
    top: saturate
    change_column: 0.0
  parked:
    seconds: 3.0
    min_progress: 0.2
  termination:
    max_roll: 1.5
    max_pitch: 1.5
    min_base_z: -0.25
    min_height_above_terrain: 0.0
    max_base_speed: 50.0
  observations:
    history_len: 10
    zero_yaw_in_history: true
    contact_threshold: 1.0
    scales:
      ang_vel: 0.25
      dof_vel: 0.05
      lin_vel: 2.0
      added_mass: 1.0
      com: 1.0
      xi: 1.0
      friction: 1.0
      motor_strength: 1.0
task:
  name: high_jump
  v_cmd: null
  terrain:
    ladder: true
    proportions:
      platform: 1.0
    params:
      platform:
        height:
        - 0.1
        - 0.7
        length:
        - 1.0
        - 1.4
        approach: 0.4
  course:
    platform:
      height:
      - 0.1
      - 0.9
dr:
  mode: spatial
  physical:
    friction:
    - 0.6
    - 2.0
    added_mass:
    - 0.0
    - 3.0
    com_offset:
    - -0.2
    - 0.2
    motor_strength:
    - 0.8
    - 1.2
    resample_on_reset: false
  push:
    enabled: true
    interval_s: 8.0
    max_vel: 0.5
algo:
  name: normal
  class_name: parkour.algorithms:GammaRegPPO
  gamma: 0.99
  gamma_reg: ${.gamma}
  reward_scaling: false
  lam: 0.95
  learning_rate: 0.0002
  schedule: adaptive
  desired_kl: 0.01
  clip_param: 0.2
  entropy_coef: 0.01
  value_loss_coef: 1.0
  use_clipped_value_loss: true
  num_learning_epochs: 5
  num_mini_batches: 4
  max_grad_norm: 1.0
  optimizer: adam
  cuda_graph_update: true
  cuda_graph_act: true
  actor:
    class_name: MLPModel
    hidden_dims:
    - 512
    - 256
    - 128
    activation: elu
    obs_normalization: true
    distribution_cfg:
      class_name: GaussianDistribution
      init_std: 0.5
      std_type: scalar
  critic:
    class_name: MLPModel
    hidden_dims:
    - 512
    - 256
    - 128
    activation: elu
    obs_normalization: true
runner:
  num_steps_per_env: 24
  max_iterations: 200
  save_interval: 0
  progress_s: 30
  git_diff: false
  init_at_random_ep_len: true
  check_for_nan: true
  logger: tensorboard
  torch_compile_mode: null
  obs_groups:
    actor:
    - policy
    - privileged
    critic:
    - critic
  export:
    jit: true
    onnx: true
device: cuda:0
seed: 1
torch_threads: 4
cuda_tf32: true
verbose: false
warp:
  cache_dir: ${oc.env:WARP_CACHE_PATH,.cache/warp}
  compile_notice_s: 5.0
evaluate:
  course: true
  out_json: null
  max_steps: null
  progress_s: 30
codesign:
  method: ours
  n_trials: 30
  n_init: 5
  q: 1
  workers: 1
  candidate_mode: inprocess
  candidate_timeout_s: null
  reuse_env: true
  max_consecutive_failures: 5
  retry_failed: false
  limits: ${morphology.xi_range}
  report: true
  bo:
    noise: observed
    min_noise_rel: 0.001
    num_restarts: 10
    raw_samples: 256
    mc_samples: 256
    sequential: true
    failed_policy: skip
  finetune: {}
  evaluate:
    env:
      num_envs: 256
  dispatch: local
  dispatcher:
    timeout_min: 120
    gpus: null
    gpus_per_job: 0
    results_timeout_s: 15
    poll_s: 1.0
    slurm:
      partition: null
      time_min: null
      gpus_per_job: 1
      cpus_per_task: 8
      mem_gb: null
      account: null
      qos: null
      constraint: null
      job_name: codesign-candidate
      setup: []
      additional_parameters: {}
job: codesign
checkpoint: checkpoints/generalist/model.pt
resume: true
run_dir: /tmp/runs/high_jump-ours200all

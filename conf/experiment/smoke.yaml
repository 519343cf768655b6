# @package _global_
# Shrinks every job so it runs in well under 2 minutes on CPU (tests, CI): few robots, 2 iterations, a small
# terrain grid, short episodes, small networks.
env:
  num_envs: 4
  episode_length_s: 2.0        # 100 policy steps
  terrain:
    num_rows: 2
    num_cols: 2
    tile_length: 8.5          # 2.5 m obstacle slots: room for the long-jump course's 1.4 m gaps
    tile_width: 2.0
    border: 1.0
    num_obstacles: 2
runner:
  max_iterations: 2
  num_steps_per_env: 8
algo:
  num_mini_batches: 2
  actor:
    hidden_dims: [32, 32]
  critic:
    hidden_dims: [32, 32]
torch_threads: 1               # a shared 2-core CPU: OpenMP spin-waiting makes 2 threads ~10x slower than 1

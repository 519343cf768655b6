# python -m codesign.experiments.curves: reward curves of training runs (paper Fig. 4 regularization, Fig. 5
# fine-tuning vs standard training).
metric: mean_reward           # progress.jsonl key
tensorboard_tag: Training/mean_reward   # fallback when a run dir has no progress.jsonl
last_k: 100                   # paper Fig. 5: "the mean of the last 100 reward values"
smooth: 1                     # moving-average window for the plot only (1 = raw)
converge_frac: 0.95           # convergence iteration: first iteration whose smoothed reward reaches this fraction
converge_window: 10           #   of the final (last-k mean) reward, smoothed over this many iterations

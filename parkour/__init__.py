"""rsl-rl training for parkour co-design: gamma_reg PPO (+ A-Reg, PPG baselines), pretrain/finetune/evaluate jobs."""

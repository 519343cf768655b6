# python -m codesign.experiments.dr_comparison: the paper's Table II (Spatial-DR vs Temporal-DR vs No-DR).
# Every policy is evaluated (parkour.api.evaluate, the fitness of eq. 4) on the same random morphologies
# ξ ~ U(morphology.bounds)^4; the first policy is t-tested against each other one.
job: evaluate                 # the Hydra config the evaluations are composed from (conf/evaluate.yaml)
num_morphologies: 100         # paper: "we randomly sampled one hundred morphologies"
xi_seed: 0                    # seed of the morphology sample (same ξ for every policy)
robots_per_xi: null           # null: one evaluation of env.num_envs robots per ξ, one ξ after the other;
                              # K: every ξ of a policy in one simulation, K robots each (parkour.api.evaluate_many;
                              # K = the terrain's 10 rows puts each ξ once on every level of a one-type task)
overrides: []                 # Hydra overrides applied before the command line's (e.g. task=parkour)
out_dir: runs/experiments/dr_comparison
title: Comparison of domain randomization methods (paper Table II)   # table.md's heading
alpha: 0.05                   # significance threshold quoted in the table (paper: 0.05)

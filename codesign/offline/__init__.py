"""Offline-RL learners for the co-design baselines, trained on recorded rollouts of ξ-conditioned robots.

dataset.py   OfflineDataset over recorded shards (state = cat(obs, ξ)); save_shard / load_shard
common.py    the learners' strict config constructor and state normalizer
td3bc.py     TD3-BC (Fujimoto & Gu 2021), the learner of the Offline-PCODP baseline
dt.py        a Decision Transformer (Chen et al. 2021) over design-conditioned states, the EAT baseline

Submodules are imported explicitly (``from codesign.offline.td3bc import TD3BC``) so that importing the package
stays cheap.
"""

# Temporal-DR baseline (paper III-B): 81 morphologies, switched every 1/81 of the run; all worlds share the current one.
# The grid is 9 x 9 over (thigh scale, shank scale), front = hind: ξ = [t, s, t, s]. The training callback
# (parkour.temporal_dr) schedules the switch to temporal_xi(cfg.dr)[k] (env.schedule_morphology); the env starts at
# k = 0. Physical DR and pushes as in spatial.yaml.
defaults:
  - spatial
  - _self_
mode: temporal
grid:
  thigh: ['${morphology.xi_range[0]}', '${morphology.xi_range[1]}', 9]   # linspace(lo, hi, n)
  shank: ['${morphology.xi_range[0]}', '${morphology.xi_range[1]}', 9]

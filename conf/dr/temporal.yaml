# Temporal-DR baseline (paper III-B): 81 morphologies, switched every 1/81 of the run; all worlds share the current one.
# The grid is 9 x 9 over (thigh scale, shank scale), front = hind: ξ = [t, s, t, s]. The training callback calls
# env.set_morphology(temporal_xi(cfg.dr)[k]); the env starts at k = 0.
mode: temporal
grid:
  thigh: [0.6, 1.4, 9]            # linspace(lo, hi, n)
  shank: [0.6, 1.4, 9]
physical:
  friction: [0.6, 2.0]
  added_mass: [0.0, 3.0]
  com_offset: [-0.2, 0.2]
  motor_strength: [0.8, 1.2]
  resample_on_reset: false
push:
  enabled: true
  interval_s: 8.0
  max_vel: 0.5

# No-DR: every world the nominal ξ = [1, 1, 1, 1] (physical DR stays on, as in the paper's No-DR baseline).
mode: none
physical:               # EP's dynamics randomisation, drawn once per world at build
  friction: [0.6, 2.0]
  added_mass: [0.0, 3.0]          # kg on the trunk
  com_offset: [-0.2, 0.2]         # m, each trunk CoM axis ~ U (EP)
  motor_strength: [0.8, 1.2]      # per joint
  resample_on_reset: false        # EP draws these at creation only
push:
  enabled: true
  interval_s: 8.0                 # every 8 s all robots get a push
  max_vel: 0.5                    # delta v_xy ~ U(-0.5, 0.5) m/s

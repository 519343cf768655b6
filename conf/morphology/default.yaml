# Leg morphology ξ = (front thigh, front shank, hind thigh, hind shank); left and right legs identical.
# The paper's ξ range (Sec. II-B: ξ_i ~ U(0.6, 1.4)), the one the generalist is pre-trained on: bounds, the co-design
# and heatmap limits, the heatmap's, offline baselines' and Temporal-DR's grids are interpolated from it.
xi_range: [0.6, 1.4]
bounds: ${.xi_range}        # Spatial-DR range ξ_i ~ U(bounds) and the BO search space
xi: null                    # a fixed ξ [a, b, c, d] (fine-tuning, evaluation); null = per the dr group
template: urdf_templates/quadruped.urdf
# PD correction of paper eq. (1), η(s) = a s³ + b s² + c s + d, on Kp and Kd of the thigh (HipY) and knee joints.
# Criterion: equal static joint sag under the robot's weight. At the knee the gravity torque in the default stance is
# (M(ξ) g / 4) · l_shank ξ · |sin(q_thigh + q_calf)|, so equal sag Δq = τ / Kp needs Kp ∝ ξ · M(ξ)/M(1), with
# M(ξ) = M_fixed + m_legs ξ (trunk, hips and feet are not scaled). From the template: M_fixed = 7.737 kg,
# m_legs = 4.716 kg, M(1) = 12.453 kg → η(ξ) = 0.3787 ξ² + 0.6213 ξ, and η(1) = 1. tests/test_morphology.py checks it.
eta: {a: 0.0, b: 0.3787, c: 0.6213, d: 0.0}

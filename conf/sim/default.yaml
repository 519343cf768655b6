# Newton 1.8 / SolverMuJoCo (MuJoCo-Warp) simulation of the quadrupeds (envs/sim.py). SI units.
dt: 0.005              # physics substep [s]: 200 Hz PD
substeps: 4            # physics substeps per policy step -> policy period 0.02 s (50 Hz)
kp: 40.0               # PD stiffness [Nm/rad] (Extreme Parkour's A1 value), times eta(xi) and motor strength
kd: 1.0                # PD damping [Nm s/rad]
# Rotor inertia added to every actuated joint [kg m^2]. The PD torque is explicit (applied through joint_f), so
# Kd = 1 at dt = 5 ms is stable only while dt*Kd/I < 2; a 0.6x shank (+foot) has I ~ 1.3e-3 kg m^2 about the knee
# (ratio 3.8: unstable; measured with 0: joints chatter at ~120 rad/s while holding the pose). 0.01 is of the order
# of an A1/Go1 actuator's reflected rotor inertia (MuJoCo Menagerie).
armature: 0.01
friction: 1.0          # robot shapes' friction coefficient until set_dynamics randomises it per world
# MuJoCo uses the larger of the two geoms' friction coefficients, so the robot's (per-world) value governs;
# 0 would warn (below MJ_MINMU).
terrain_friction: 0.01
contact_ke: 2500.0     # contact stiffness [N/m] -> MuJoCo solref time constant 2/kd = 0.02 s
contact_kd: 100.0      # contact damping [N s/m] -> damping ratio kd/2*sqrt(1/ke) = 1
rigid_gap: 0.01        # contact detection gap [m]; Newton's 0.1 m default overflows the contact buffer
# Split the terrain heightfield into block heightfields of [bx, by] metres (same prisms). null: one field. A
# diagnostic of the contact cost: on the CPU, 18 x 4 m blocks made the physics 43 % slower (docs/performance.md).
hfield_block: null
safety_plane_depth: 1.0  # ground plane this far below the heightfield's lowest point catches robots leaving it [m]
spawn_clearance: 0.02  # initial base height above the nominal standing height when spawn_pos is not given [m]
solver: newton         # MuJoCo constraint solver
integrator: implicitfast
cone: pyramidal
iterations: 10         # MuJoCo solver iterations
ls_iterations: 10      # line-search iterations
# Early exit of the solver iterations: a world stops when its cost improves by less than this (relative). On the GPU
# the captured loop runs while any world is still improving, so with thousands of worlds it mostly runs `iterations`.
tolerance: 1.0e-8      # MuJoCo's default
# Box-box contacts (box terrain: trunk, thigh and calf boxes on the terrain boxes) by MuJoCo's closed-form box-box
# collider (false) instead of GJK/EPA (true, MuJoCo's default). H200, 6144 robots: physics 1.19 M -> 1.51 M env-steps/s.
native_ccd: false
ccd_iterations: 35     # GJK/EPA iterations of the convex (box/sphere vs heightfield prism) collision; MuJoCo's default
# MuJoCo-Warp prints "iterations limit reached" from its kernels whenever a world uses the whole budget; with a
# small budget (e.g. iterations=1 ls_iterations=5) the prints, not the solver, dominate the GPU step. Off unless
# verbose; the worlds that hit the limit are counted either way (QuadrupedSim.take_solver_limit_worlds).
solver_limit_warnings: ${oc.select:verbose,false}
nconmax: 48            # contacts per world (MuJoCo-Warp raises 32 to 40; feet, knees, trunk on rough terrain)
njmax: 208             # constraint rows per world (pyramidal cone: 4 rows per contact + 12 joint limits + margin)
graph: true            # capture the policy step in a Warp graph (CUDA graph on GPU, Warp's CPU graph on CPU)
body_contact_sensor: true  # contact forces on trunk/thigh/calf boxes (body_contact_force) for EP's collision penalty

"""Building the Newton model of N quadruped worlds and writing per-world morphology into it.

The model is built ONCE from the nominal template (ξ = 1) with ``ModelBuilder.replicate`` -- one robot per world, all
worlds with the same topology, as SolverMuJoCo's separate-worlds mode requires -- and each world's legs are then
written into the finalized arrays (body mass/CoM/inertia, knee joint origin, box sizes, foot sphere position).
The same writer changes the legs of existing worlds later (``QuadrupedSim.set_morphology``).

Why the fixed foot joints are collapsed: SolverMuJoCo maps joint_X_p to MuJoCo's per-world ``body_pos`` only for
bodies that own a MuJoCo joint (``update_joint_transforms_kernel`` iterates MuJoCo joints), so a foot body hanging on a
fixed joint keeps world 0's position in every world (measured: world 1 kept -0.2 m after writing -0.3 m). With the
foot merged into the calf, the foot is a sphere shape on the calf whose per-world position is ``shape_transform``,
which SolverMuJoCo does write per world (``geom_pos``). Newton 1.8's own merge (``ModelBuilder.collapse_fixed_joints``)
adds the child's inertia shifted by the fixed joint's offset from the parent's frame origin, not about the merged
centre of mass, so the merged calf+foot inertials are computed here, in every world.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

import newton
import torch

from envs import morphology as morph


@dataclass
class Layout:
    """Per-world local indices (identical in every world: replicated topology)."""

    bodies_per_world: int
    joints_per_world: int
    coords_per_world: int  # joint_q entries per world (7 free-base coordinates + 12)
    dofs_per_world: int  # joint_qd entries per world (6 + 12)
    shapes_per_world: int
    shape_start: int  # global index of world 0's first shape
    trunk: int
    thigh: np.ndarray  # (4,) body index per leg
    calf: np.ndarray  # (4,) body index per leg (calf + foot merged)
    knee_joint: np.ndarray  # (4,) calf joint index per leg
    q_index: np.ndarray  # (12,) joint_q index of the actuated joints, LEGS x (hip, thigh, calf)
    qd_index: np.ndarray  # (12,) joint_qd index of the same joints
    thigh_boxes: list  # per leg: shape indices (collision + visual) of the thigh box
    calf_boxes: list
    foot_spheres: list  # per leg: sphere shape indices on the calf (collision + visual)
    foot_collider: np.ndarray  # (4,) the colliding foot sphere per leg (contact sensor)
    body_colliders: np.ndarray  # (9,) colliding boxes: trunk, then per leg thigh, calf (collision-penalty sensor)
    robot_shapes: np.ndarray  # all shapes of the robot (friction randomisation)
    terrain_boxes: np.ndarray  # (S,) the world's own static terrain boxes (box terrain; empty otherwise)


def quadruped_builder(cfg) -> newton.ModelBuilder:
    """The nominal robot as a Newton sub-builder; joints driven by explicit torques only (no MuJoCo actuators)."""
    b = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(b)
    b.rigid_gap = float(cfg.rigid_gap)  # Newton's 0.1 m default makes ~50 speculative contacts per robot
    b.default_shape_cfg.mu = float(cfg.friction)
    b.default_shape_cfg.ke = float(cfg.contact_ke)
    b.default_shape_cfg.kd = float(cfg.contact_kd)
    b.add_urdf(
        str(morph.TEMPLATE_PATH),
        floating=True,
        enable_self_collisions=False,
        collapse_fixed_joints=True,
        hide_visuals=True,
    )
    tpl = morph.template()
    joint = {lbl.split("/")[-1]: j for j, lbl in enumerate(b.joint_label)}
    for k, name in enumerate(morph.joint_names()):
        j = joint[name]
        dof = b.joint_qd_start[j]
        b.joint_target_mode[dof] = int(newton.JointTargetMode.EFFORT)  # torque via control.joint_f, no actuator
        b.joint_target_ke[dof] = 0.0
        b.joint_target_kd[dof] = 0.0
        b.joint_armature[dof] = float(cfg.armature)
        b.joint_q[b.joint_q_start[j]] = float(tpl.default_joint_pos[k])
    return b


def layout_of(model: newton.Model) -> Layout:
    nw = model.world_count
    bpw, jpw = model.body_count // nw, model.joint_count // nw
    body = {lbl.split("/")[-1]: i for i, lbl in enumerate(model.body_label[:bpw])}
    joint = {lbl.split("/")[-1]: i for i, lbl in enumerate(model.joint_label[:jpw])}
    q_start, qd_start = model.joint_q_start.numpy(), model.joint_qd_start.numpy()
    sw, sb, st = model.shape_world.numpy(), model.shape_body.numpy(), model.shape_type.numpy()
    flags = model.shape_flags.numpy()
    w0 = np.flatnonzero(sw == 0)
    s0 = int(w0[0])
    assert np.all(np.diff(model.shape_world_start.numpy()[:nw + 1]) == len(w0)), "worlds must have equal shape counts"

    def shapes(b, gtype):
        return [int(s) for s in w0 if sb[s] == b and st[s] == gtype]

    thigh = np.array([body[f"{leg}_thigh"] for leg in morph.LEGS])
    calf = np.array([body[f"{leg}_calf"] for leg in morph.LEGS])
    collide = int(newton.ShapeFlags.COLLIDE_SHAPES)
    actuated = [joint[n] for n in morph.joint_names()]

    def collider(b, gtype):
        return next(s for s in shapes(b, gtype) if flags[s] & collide)

    boxes = [collider(body["trunk"], newton.GeoType.BOX)]
    for t, c in zip(thigh, calf):
        boxes += [collider(t, newton.GeoType.BOX), collider(c, newton.GeoType.BOX)]
    return Layout(
        bodies_per_world=bpw,
        joints_per_world=jpw,
        coords_per_world=model.joint_coord_count // nw,
        dofs_per_world=model.joint_dof_count // nw,
        shapes_per_world=len(w0),
        shape_start=s0,
        trunk=body["trunk"],
        thigh=thigh,
        calf=calf,
        knee_joint=np.array([joint[f"{leg}_calf_joint"] for leg in morph.LEGS]),
        q_index=np.array([q_start[j] for j in actuated]),
        qd_index=np.array([qd_start[j] for j in actuated]),
        thigh_boxes=[shapes(t, newton.GeoType.BOX) for t in thigh],
        calf_boxes=[shapes(c, newton.GeoType.BOX) for c in calf],
        foot_spheres=[shapes(c, newton.GeoType.SPHERE) for c in calf],
        foot_collider=np.array([collider(c, newton.GeoType.SPHERE) for c in calf]),
        body_colliders=np.array(boxes),
        robot_shapes=np.array([int(s) for s in w0 if sb[s] >= 0]),
        terrain_boxes=np.array([int(s) for s in w0 if sb[s] < 0], dtype=np.int64),
    )


def per_world_shapes(lay: Layout, num_worlds: int, local_shapes) -> list:
    """Global shape indices [world][k] of world 0's shapes ``local_shapes`` (world-major order)."""
    return (lay.shape_start + np.arange(num_worlds)[:, None] * lay.shapes_per_world
            + (np.asarray(local_shapes) - lay.shape_start)[None, :]).reshape(-1).tolist()


def block_bounds(n: int, block: int) -> list[tuple[int, int]]:
    """Vertex ranges [a, b] (inclusive) that split n vertices into blocks of ``block`` cells; neighbours share their
    boundary vertex, so the blocks' prisms tile the field's cells exactly once."""
    block = max(1, int(block))
    starts = list(range(0, max(n - 1, 1), block))
    return [(a, min(a + block, n - 1)) for a in starts]


def terrain_shape_cfg(cfg) -> newton.ModelBuilder.ShapeConfig:
    return newton.ModelBuilder.ShapeConfig(mu=float(cfg.terrain_friction), ke=float(cfg.contact_ke),
                                           kd=float(cfg.contact_kd), gap=float(cfg.rigid_gap))


def add_box_slots(builder: newton.ModelBuilder, cfg, count: int) -> None:
    """``count`` static boxes of the world being built (box terrain): QuadrupedSim.set_terrain_boxes places them.
    They start as small cubes far below everything."""
    for _ in range(int(count)):
        builder.add_shape_box(body=-1, xform=wp.transform(wp.vec3(0.0, 0.0, -100.0), wp.quat_identity()),
                              hx=0.05, hy=0.05, hz=0.05, cfg=terrain_shape_cfg(cfg))


def add_terrain(builder: newton.ModelBuilder, cfg, heights, resolution: float, origin_xy,
                plane_height: float = 0.0) -> None:
    """Shared static terrain (world -1): a ground plane (at ``plane_height``), or the heightfield (as blocks) + a
    safety plane below it.

    ``cfg.hfield_block`` = [bx, by] metres splits the field into block heightfields of that size. The geometry is the
    same (each block keeps its boundary vertices, and its prisms reach down to the whole field's floor as the single
    field's do), but MuJoCo-Warp culls a (geom, heightfield) pair by the heightfield's own box before its GJK loop
    over prisms: against one field spanning the map every geom below the highest platform anywhere runs that loop;
    against blocks, a trunk or a swing foot above the local block is dropped in the broadphase or the pair filter.
    Measured, the N x N broadphase over the blocks costs more than that saves (CPU: 43 % slower physics at 18 x 4 m
    blocks, docs/performance.md); hence off by default.
    """
    terrain = terrain_shape_cfg(cfg)
    if heights is None:  # flat ground, or the plane under each world's own terrain boxes
        builder.add_ground_plane(height=float(plane_height), cfg=terrain)
        return
    h = np.asarray(heights, dtype=np.float32)
    ny, nx = h.shape
    floor = float(h.min())
    block = cfg.hfield_block
    bx, by = (nx - 1, ny - 1) if block is None else (int(round(float(block[0]) / resolution)),
                                                     int(round(float(block[1]) / resolution)))
    for r0, r1 in block_bounds(ny, by):
        for c0, c1 in block_bounds(nx, bx):
            _add_hfield(builder, h[r0:r1 + 1, c0:c1 + 1], floor, resolution,
                        (float(origin_xy[0]) + c0 * resolution, float(origin_xy[1]) + r0 * resolution), terrain)
    builder.add_ground_plane(height=floor - float(cfg.safety_plane_depth), cfg=terrain)  # robots leaving the field


def _add_hfield(builder, h, floor: float, resolution: float, corner_xy, terrain) -> None:
    """One heightfield shape whose vertex [0, 0] is at world xy ``corner_xy`` and whose prisms go down to ``floor``."""
    ny, nx = h.shape
    lo, hi = float(h.min()), float(h.max())
    if hi - lo < 1e-6:  # a constant field normalises to zeros: give it an explicit range so it sits at its value
        hi = lo + 1.0
    # MuJoCo hfield vertices span [-hx, hx] x [-hy, hy] with ncol x nrow samples: sample spacing = 2 hx / (ncol - 1).
    hx, hy = (nx - 1) * resolution / 2.0, (ny - 1) * resolution / 2.0
    hf = newton.Heightfield(data=h, nrow=ny, ncol=nx, hx=hx, hy=hy, min_z=lo, max_z=hi)
    centre = wp.vec3(corner_xy[0] + hx, corner_xy[1] + hy, 0.0)
    # MuJoCo's prisms reach size_base below the block's lowest point; Newton's default is 0.1 mm, which a foot pushed
    # into a block whose lowest point is its top would go through. 1e-4 below the field's floor, as one field has.
    base = (lo - floor) + 1e-4
    builder.add_shape_heightfield(heightfield=hf, xform=wp.transform(centre, wp.quat_identity()), cfg=terrain,
                                  custom_attributes={"mujoco:hfield_base": base})


def build_model(cfg, num_worlds: int, device, heights=None, resolution: float | None = None, origin_xy=(0.0, 0.0),
                terrain_boxes: int = 0, plane_height: float = 0.0):
    """One robot per world (+ ``terrain_boxes`` static boxes of its own), then the shared terrain: the heightfield
    ``heights`` (vertex spacing ``resolution`` [m], vertex [0, 0] at ``origin_xy``), or a plane."""
    robot = quadruped_builder(cfg)
    add_box_slots(robot, cfg, terrain_boxes)
    scene = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(scene)
    scene.rigid_gap = float(cfg.rigid_gap)
    scene.replicate(robot, num_worlds)
    add_terrain(scene, cfg, heights, resolution, origin_xy, plane_height)
    model = scene.finalize(device=device)
    return model, layout_of(model)


# ----------------------------------------------------------------------------------------------------------------
# Morphology values (numpy, per world) and their scatter into the model
# ----------------------------------------------------------------------------------------------------------------
def _foot_inertia() -> float:
    inertia = morph.load_template().link_map[f"{morph.LEGS[0]}_foot"].inertial.inertia
    return float(inertia[0, 0])


def leg_inertials(xi: np.ndarray) -> dict:
    """Per world and leg (k, 4): thigh and merged calf+foot mass, CoM z, diagonal inertia about the CoM;
    knee origin z, foot origin z, box (length) of thigh and calf."""
    tpl = morph.template()
    ts, cs = morph.leg_scales(xi)
    th = morph.scaled_link(tpl.thigh_length, tpl.thigh_mass, tpl.thigh_width, ts)
    ca = morph.scaled_link(tpl.calf_length, tpl.calf_mass, tpl.calf_width, cs)
    foot_z = morph.foot_origin_z(xi, tpl)
    mf, i_f = tpl.foot_mass, _foot_inertia()
    m = ca["mass"] + mf
    com = (ca["mass"] * ca["com_z"] + mf * foot_z) / m  # merged CoM on the calf axis
    ixx = ca["inertia"][0] + ca["mass"] * (ca["com_z"] - com) ** 2 + i_f + mf * (foot_z - com) ** 2
    izz = ca["inertia"][2] + i_f
    return {
        "thigh_mass": th["mass"], "thigh_com_z": th["com_z"], "thigh_inertia": np.stack(th["inertia"], -1),
        "calf_mass": m, "calf_com_z": com, "calf_inertia": np.stack([ixx, ixx, izz], -1),
        "knee_z": morph.knee_origin_z(xi, tpl), "foot_z": foot_z,
        "thigh_len": th["length"], "calf_len": ca["length"], "thigh_w": tpl.thigh_width, "calf_w": tpl.calf_width,
    }


MORPH_FLAGS = (newton.ModelFlags.JOINT_PROPERTIES | newton.ModelFlags.BODY_INERTIAL_PROPERTIES
               | newton.ModelFlags.SHAPE_PROPERTIES)


def write_morphology(model: newton.Model, lay: Layout, xi: np.ndarray, worlds: np.ndarray) -> None:
    """Write the legs of ``xi`` (k, 4) into worlds ``worlds`` (k,) of the finalized model (device scatter).
    The caller notifies the solver (MORPH_FLAGS)."""
    v = leg_inertials(xi)
    worlds = np.asarray(worlds, dtype=np.int64)
    dev = wp.device_to_torch(model.device)

    def put(arr, idx, val):
        t = wp.to_torch(arr)
        t[torch.as_tensor(idx.ravel(), device=dev)] = torch.as_tensor(
            np.asarray(val, np.float32).reshape(idx.size, *t.shape[1:]), device=dev)

    bw = worlds[:, None] * lay.bodies_per_world
    for part, bodies in (("thigh", lay.thigh), ("calf", lay.calf)):
        idx = bw + bodies[None, :]  # (k, 4)
        mass = v[f"{part}_mass"]
        com = np.zeros(idx.shape + (3,))
        com[..., 2] = v[f"{part}_com_z"]
        inertia = np.zeros(idx.shape + (3, 3))
        for a in range(3):
            inertia[..., a, a] = v[f"{part}_inertia"][..., a]
        put(model.body_mass, idx, mass)
        put(model.body_inv_mass, idx, 1.0 / mass)
        put(model.body_com, idx, com)
        put(model.body_inertia, idx, inertia)
        put(model.body_inv_inertia, idx, np.linalg.inv(inertia))
    # knee joint origin in the thigh frame (identity rotation in the template)
    jidx = worlds[:, None] * lay.joints_per_world + lay.knee_joint[None, :]
    xp = np.zeros(jidx.shape + (7,))
    xp[..., 2], xp[..., 6] = v["knee_z"], 1.0
    put(model.joint_X_p, jidx, xp)
    # shapes: boxes centred at -l/2 with half extents (w/2, w/2, l/2); foot spheres at the calf tip
    sw = lay.shape_start + worlds[:, None] * lay.shapes_per_world
    for boxes, length, width in ((lay.thigh_boxes, v["thigh_len"], v["thigh_w"]),
                                 (lay.calf_boxes, v["calf_len"], v["calf_w"])):
        for leg, ids in enumerate(boxes):
            for s in ids:
                idx = sw[:, 0] + (s - lay.shape_start)
                tf = np.zeros((len(worlds), 7))
                tf[:, 2], tf[:, 6] = -length[:, leg] / 2.0, 1.0
                half = np.stack([np.full(len(worlds), width / 2.0)] * 2 + [length[:, leg] / 2.0], -1)
                write_box_shapes(model, idx, tf, half)
    for leg, ids in enumerate(lay.foot_spheres):
        for s in ids:
            idx = sw[:, 0] + (s - lay.shape_start)
            tf = np.zeros((len(worlds), 7))
            tf[:, 2], tf[:, 6] = v["foot_z"][:, leg], 1.0
            put(model.shape_transform, idx, tf)


def write_box_shapes(model: newton.Model, shapes, xform, half) -> None:
    """Pose (k, 7: position, quaternion xyzw) and half extents (k, 3) of the box shapes ``shapes`` (k,) of the
    finalized model, with the collision bounds that follow from them (device scatter; numpy or torch in).
    The caller notifies the solver (SHAPE_PROPERTIES)."""
    dev = wp.device_to_torch(model.device)
    idx = torch.as_tensor(shapes, device=dev).reshape(-1)
    xform = torch.as_tensor(xform, dtype=torch.float32, device=dev).reshape(-1, 7)
    half = torch.as_tensor(half, dtype=torch.float32, device=dev).reshape(-1, 3)
    wp.to_torch(model.shape_transform)[idx] = xform
    wp.to_torch(model.shape_scale)[idx] = half
    wp.to_torch(model.shape_collision_aabb_lower)[idx] = -half
    wp.to_torch(model.shape_collision_aabb_upper)[idx] = half
    wp.to_torch(model.shape_collision_radius)[idx] = half.norm(dim=-1)


def mujoco_per_world(solver, lay: Layout, n: int) -> dict:
    """Per-world MuJoCo-Warp model arrays re-indexed [world, Newton world-local body or shape] (NaN where unmapped)."""
    m = solver.mjw_model
    b2n = solver.mjc_body_to_newton.numpy()  # [world, mj body] -> Newton body
    g2n = solver.mjc_geom_to_newton_shape.numpy()  # [world, mj geom] -> Newton shape
    out = {}
    for key in ("body_mass", "body_ipos", "body_inertia", "body_pos", "body_subtreemass"):
        a = getattr(m, key).numpy()
        dst = np.full((n, lay.bodies_per_world) + a.shape[2:], np.nan)
        w, j = np.nonzero(b2n >= 0)
        dst[w, b2n[w, j] - w * lay.bodies_per_world] = a[w % a.shape[0], j]
        out[key] = dst
    for key in ("geom_size", "geom_pos", "geom_friction"):
        a = getattr(m, key).numpy()
        dst = np.full((n, lay.shapes_per_world) + a.shape[2:], np.nan)
        w, j = np.nonzero(g2n >= 0)
        local = g2n[w, j] - lay.shape_start - w * lay.shapes_per_world
        ok = (local >= 0) & (local < lay.shapes_per_world)  # the terrain (world -1) is no robot shape
        dst[w[ok], local[ok]] = a[w[ok] % a.shape[0], j[ok]]
        out[key] = dst
    return out


def base_quat_xyzw(yaw, pitch):
    """Quaternion (x, y, z, w) of R_z(yaw) R_y(pitch): the trunk yawed, then pitched about its own lateral axis
    (numpy or torch)."""
    lib = np if isinstance(yaw, np.ndarray | float) else __import__("torch")
    sz, cz, sy, cy = lib.sin(yaw * 0.5), lib.cos(yaw * 0.5), lib.sin(pitch * 0.5), lib.cos(pitch * 0.5)
    return lib.stack([-sz * sy, cz * sy, sz * cy, cz * cy], -1)


__all__ = ["Layout", "MORPH_FLAGS", "build_model", "leg_inertials", "mujoco_per_world", "write_box_shapes",
           "write_morphology", "base_quat_xyzw"]

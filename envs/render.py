"""Offscreen pictures of a QuadrupedSim as it is simulated: every world's own robot (its legs, from the Newton model's
per-world shape sizes and the bodies' poses) and its own terrain boxes, drawn by MuJoCo's renderer through EGL (or
OSMesa: MUJOCO_GL=osmesa) without a display. Several worlds are drawn side by side, world k shifted by k * spacing
along y: the box terrain's height depends on x only, so the shifted tiles join into one wide tile.

The renderer needs MUJOCO_GL set before MuJoCo is first imported, so import this module before building a sim.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen; read once, when mujoco is first imported

from dataclasses import dataclass  # noqa: E402

import numpy as np  # noqa: E402

from envs.errors import UserError  # noqa: E402

BOX, SPHERE, CAPSULE = 7, 3, 4          # newton.GeoType values of the shapes the robot and the terrain use
PALETTE = np.array([[0.85, 0.33, 0.10], [0.00, 0.45, 0.74], [0.47, 0.67, 0.19], [0.49, 0.18, 0.56],
                    [0.93, 0.69, 0.13], [0.30, 0.75, 0.93]])


def robot_rgb(k: int, trunk: bool) -> np.ndarray:
    """(3,) colour of drawn world k's robot: PALETTE[k], its trunk darker."""
    return PALETTE[k % len(PALETTE)] * (0.6 if trunk else 1.0)


def terrain_rgb(top: float) -> np.ndarray:
    """(3,) colour of a terrain box whose top is at height ``top`` [m]: higher tops lighter."""
    shade = 0.62 + 0.25 * np.clip(top, -1, 1)
    return np.array([shade, shade * 0.97, shade * 0.92])


@dataclass
class Frame:
    """What one picture needs: the bodies' poses (B, 7) and the shapes' local transforms and sizes (S, 7), (S, 3)
    of the whole model (the terrain boxes move when a world changes tiles), and the time [s]."""

    body_q: np.ndarray
    shape_transform: np.ndarray
    shape_scale: np.ndarray
    t: float


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(..., 4) xyzw -> (..., 3, 3)."""
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1).reshape(q.shape[:-1] + (3, 3))


def _xml(floor: float) -> str:
    return f"""<mujoco>
  <visual><headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <quality shadowsize="2048"/><global offwidth="1920" offheight="1080"/></visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.95 0.97 1" width="64" height="64"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.36" rgb2="0.28 0.30 0.32" width="64"
             height="64"/>
    <material name="grid" texture="grid" texrepeat="40 40"/>
  </asset>
  <worldbody>
    <light directional="true" pos="0 0 10" dir="-0.3 0.4 -1" castshadow="true"/>
    <geom type="plane" size="200 200 0.1" pos="0 0 {floor}" material="grid"/>
  </worldbody>
</mujoco>"""


def _no_renderer(e: Exception) -> UserError:
    return UserError(f"no offscreen renderer (MUJOCO_GL={os.environ.get('MUJOCO_GL')}; EGL needs libEGL, OSMesa "
                     f"libOSMesa): {type(e).__name__}: {e}")


def check_available() -> None:
    """Raise UserError unless an offscreen picture can be made here."""
    try:
        import mujoco  # here: its import reads MUJOCO_GL and loads that GL backend, which can fail

        m = mujoco.MjModel.from_xml_string("<mujoco/>")
        r = mujoco.Renderer(m, 8, 8)
        r.close()
    except Exception as e:
        raise _no_renderer(e) from None


class SimRenderer:
    """Pictures of worlds ``worlds`` of ``sim`` (a QuadrupedSim), ``width`` x ``height`` pixels, from a chase
    camera at ``distance`` [m], ``azimuth`` and ``elevation`` [deg] that the caller points (``look``)."""

    def __init__(self, sim, worlds, width: int, height: int, spacing: float, floor: float, distance: float,
                 azimuth: float, elevation: float, colour_offset: int = 0):
        try:
            import mujoco  # here, as in check_available: a GL backend that fails is a UserError

            self._mj = mujoco
            self.model = mujoco.MjModel.from_xml_string(_xml(floor))
            self.data = mujoco.MjData(self.model)
            mujoco.mj_forward(self.model, self.data)
            self.renderer = mujoco.Renderer(self.model, height, width, max_geom=20000)
        except Exception as e:  # no EGL / OSMesa library, no context, bad MUJOCO_GL
            raise _no_renderer(e) from None
        m = sim.model
        self.worlds = [int(w) for w in worlds]
        self.spacing = float(spacing)
        kind, body, world = m.shape_type.numpy(), m.shape_body.numpy(), m.shape_world.numpy()
        self._shapes = []  # per drawn world: (robot shape ids, terrain shape ids)
        for w in self.worlds:
            mine = (world == w) & np.isin(kind, (BOX, SPHERE, CAPSULE))
            self._shapes.append((np.flatnonzero(mine & (body >= 0)), np.flatnonzero(mine & (body < 0))))
        self._body, self._kinds = body, kind
        self._trunk = [sim.layout.trunk + w * sim.layout.bodies_per_world for w in self.worlds]
        self._trunk_set = set(self._trunk)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance, self.camera.azimuth, self.camera.elevation = distance, azimuth, elevation
        self._look = None
        self.colour_offset = int(colour_offset)  # drawn world k gets PALETTE[k + offset]: recordings side by side differ

    @staticmethod
    def frame(sim, t: float) -> Frame:
        """The current state of ``sim`` (copied: the sim's buffers change in place)."""
        m = sim.model
        return Frame(sim.state_0.body_q.numpy().copy(), m.shape_transform.numpy().copy(),
                     m.shape_scale.numpy().copy(), float(t))

    def trunk_positions(self, fr: Frame) -> np.ndarray:
        """(k, 3) the drawn worlds' trunk positions as drawn (world k shifted by k * spacing along y)."""
        p = fr.body_q[self._trunk, :3].copy()
        p[:, 1] += np.arange(len(self.worlds)) * self.spacing
        return p

    def look(self, target, smooth: float = 0.0) -> None:
        """Point the camera at ``target`` (3,); smooth in [0, 1): the share of the last point kept (a steady
        chase camera)."""
        target = np.asarray(target, dtype=np.float64)
        self._look = target if self._look is None else smooth * self._look + (1 - smooth) * target
        self.camera.lookat[:] = self._look

    def _add(self, scene, kind, size, pos, mat, rgba) -> None:
        mj = self._mj
        if scene.ngeom >= scene.maxgeom:
            return
        mjtype = {BOX: mj.mjtGeom.mjGEOM_BOX, SPHERE: mj.mjtGeom.mjGEOM_SPHERE,
                  CAPSULE: mj.mjtGeom.mjGEOM_CAPSULE}[int(kind)]
        mj.mjv_initGeom(scene.geoms[scene.ngeom], mjtype, np.asarray(size, np.float64), np.asarray(pos, np.float64),
                        np.asarray(mat, np.float64).reshape(-1), np.asarray(rgba, np.float32))
        scene.ngeom += 1

    def render(self, fr: Frame, robots: bool = True) -> np.ndarray:
        """(H, W, 3) uint8 picture of ``fr``; robots=False draws the terrain only."""
        self.renderer.update_scene(self.data, camera=self.camera)
        scene = self.renderer.scene
        n = len(self._shapes)
        for k, (robot, terrain) in enumerate(self._shapes):
            dy = np.array([0.0, k * self.spacing, 0.0])
            for s in terrain:
                tf, half = fr.shape_transform[s], fr.shape_scale[s].astype(np.float64)
                if tf[2] < -50:  # an unused box slot, parked far below
                    continue
                # each world's boxes only in its own lane, so that neighbouring copies do not overlap and flicker
                lo, hi = tf[1] - half[1] + dy[1], tf[1] + half[1] + dy[1]
                if k > 0:
                    lo = max(lo, tf[1] + dy[1] - self.spacing / 2)
                if k < n - 1:
                    hi = min(hi, tf[1] + dy[1] + self.spacing / 2)
                pos = np.array([tf[0], (lo + hi) / 2, tf[2]])
                size = np.array([half[0], (hi - lo) / 2, half[2]])
                self._add(scene, BOX, size, pos, quat_to_mat(tf[3:]), np.r_[terrain_rgb(tf[2] + half[2]), 1.0])
            if not robots:
                continue
            for s in robot:
                b = fr.body_q[self._body[s]]
                rb = quat_to_mat(b[3:])
                tf = fr.shape_transform[s]
                pos = b[:3] + rb @ tf[:3] + dy
                mat = rb @ quat_to_mat(tf[3:])
                kind, sc = self._kinds[s], fr.shape_scale[s]
                size = sc if kind == BOX else (sc[0], sc[1], 0) if kind == CAPSULE else (sc[0], 0, 0)
                rgba = np.r_[robot_rgb(k + self.colour_offset, self._body[s] in self._trunk_set), 1.0]
                self._add(scene, kind, size, pos, mat, rgba)
        return self.renderer.render().copy()

    def project(self, point) -> tuple[float, float]:
        """Pixel (column, row) of world point ``point`` (as drawn) in the current camera."""
        self.renderer.update_scene(self.data, camera=self.camera)
        cam = self.renderer.scene.camera[0]
        fwd, up = np.asarray(cam.forward, np.float64), np.asarray(cam.up, np.float64)
        d = np.asarray(point, np.float64) - np.asarray(cam.pos, np.float64)
        x, y, z = d @ np.cross(fwd, up), d @ up, d @ fwd
        h, w = self.renderer.height, self.renderer.width
        f = (h / 2) * cam.frustum_near / cam.frustum_top      # the frustum is symmetric: bottom = -top
        return w / 2 + f * x / z, h / 2 - f * y / z

    def close(self) -> None:
        self.renderer.close()

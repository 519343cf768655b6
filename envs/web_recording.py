"""A 3D web recording of a QuadrupedSim as it is simulated, to scrub and orbit in a browser.

Newton's viser viewer (newton.viewer.ViewerViser) logs the poses of every world's own shapes once per frame: the
robot's colliders (trunk, thighs, calves and feet, sized by that world's ξ as the solver simulates them; their
visual copies carry no VISIBLE flag) and the world's own terrain boxes over the ground plane. The viewer records
what it sends into a ``.viser`` file that viser's static client (one index.html, copied from the installed viser
package) plays back with a timeline to scrub and a camera to orbit and zoom. Browsers do not fetch files over
file://, so the directory is served over HTTP (``open_server``) and opened at ``url``.

World k is drawn shifted along y as in envs/render.py's pictures, in the same colours. Every world stands on the
same tile, whose boxes are wider than the spacing, so neighbouring worlds' boxes overlap; they get one colour per
height and read as one wide tile. The bodies' poses are kept per frame during the run and logged into the viewer
at its end, once the camera can be pointed at the whole path; the shapes' sizes and the terrain boxes' poses are
read then, as the run left them (a play keeps every world's ξ and tile).
"""

from __future__ import annotations

import contextlib
import copy
import functools
import http.server
import io
import shutil
from pathlib import Path

import numpy as np
import warp as wp
from newton.viewer import ViewerViser

from envs import render
from envs.errors import UserError

CLIENT = "index.html"  # viser's client build: one self-contained page


def check_available() -> None:
    """Raise UserError unless viser can be imported."""
    try:
        import viser  # noqa: F401  (the probe: whether it imports is the check)
    except ImportError as e:
        raise UserError(f"the web recording needs viser (make install; play.web=false skips it): {e}") from None


def shape_colours(sim) -> np.ndarray:
    """(S, 3) display colour of every shape of ``sim.model``, those of envs/render.py's pictures."""
    m, lay = sim.model, sim.layout
    body, world = m.shape_body.numpy(), m.shape_world.numpy()
    top = m.shape_transform.numpy()[:, 2] + m.shape_scale.numpy()[:, 2]
    trunks = set(lay.trunk + np.arange(m.world_count) * lay.bodies_per_world)
    return np.array([render.robot_rgb(world[s], body[s] in trunks) if body[s] >= 0 else render.terrain_rgb(top[s])
                     for s in range(m.shape_count)], dtype=np.float32)


class WebRecorder:
    """Records every world of ``sim`` into ``directory`` (the client and the recording ``name``), world k shifted
    by k * ``spacing`` [m] along y (the row centred on y = 0). The page opens looking at the middle of the robots'
    path from ``azimuth`` and ``elevation`` [deg] (as MuJoCo's free camera; elevation < 0 looks down), ``distance``
    [m] away or farther, as far as the whole path needs."""

    def __init__(self, sim, directory: Path, name: str, spacing: float, distance: float, azimuth: float,
                 elevation: float):
        self.sim, self.directory, self.name, self.spacing = sim, Path(directory), name, float(spacing)
        self.camera = float(distance), float(azimuth), float(elevation)
        self.frames = []  # (time [s], the bodies' poses (B, 7)), logged into the viewer once the path is known

    def log(self, t: float) -> None:
        """One frame: the sim's current state at time ``t`` [s]."""
        self.frames.append((t, self.sim.state_0.body_q.numpy().copy()))

    def close(self) -> dict:
        """Write the client and the recording; returns their paths."""
        m, lay = self.sim.model, self.sim.layout
        shown = copy.copy(m)  # the simulated model's arrays, with display colours of its own
        shown.shape_color = wp.array(shape_colours(self.sim), dtype=wp.vec3, device=m.device)
        # The viewer's live server is not used (nothing connects): any free port of the loopback interface.
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints its address on start
            viewer = ViewerViser(host="127.0.0.1", port=0, verbose=False,
                                 record_to_viser=str(self.directory / self.name))
        viewer.show_collision = True
        viewer.set_model(shown)
        viewer.set_world_offsets((0.0, self.spacing, 0.0))
        trunks = lay.trunk + np.arange(m.world_count) * lay.bodies_per_world
        path = np.stack([q[trunks, :3] for _, q in self.frames]) + viewer.world_offsets.numpy()  # as drawn
        self._aim(viewer, path.reshape(-1, 3), viewer.server.initial_camera.fov)
        state = m.state()
        for t, q in self.frames:
            state.body_q.assign(q)
            viewer.begin_frame(t)
            viewer.log_state(state)
            viewer.end_frame()
        self.directory.mkdir(parents=True, exist_ok=True)
        client = shutil.copy(viewer.get_viser_client_dir() / CLIENT, self.directory / CLIENT)
        viewer.save_recording()
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints that it stopped
            viewer.close()
        return {"web": str(client), "web_recording": str(self.directory / self.name)}

    def _aim(self, viewer, path: np.ndarray, fov: float) -> None:
        """The camera the page opens with (and returns to on Reset View), at the middle of ``path`` (P, 3); ``fov``
        [rad] the viewer's vertical field of view."""
        distance, azimuth, elevation = self.camera
        lo, hi = path.min(0), path.max(0)
        distance = max(distance, float((hi - lo)[:2].max()) / 2 / np.tan(fov / 2))
        a, e = np.deg2rad(azimuth), np.deg2rad(elevation)
        forward = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        viewer.server.initial_camera.look_at = (lo + hi) / 2
        viewer.server.initial_camera.position = (lo + hi) / 2 - distance * forward


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # no line per request
        pass


def open_server(directory: Path, host: str, port: int) -> http.server.ThreadingHTTPServer:
    """An HTTP server of the files in ``directory`` (which may not exist yet), bound to ``host``:``port`` now (0:
    any free port); ``serve_forever`` serves."""
    handler = functools.partial(_QuietHandler, directory=str(directory))
    try:
        return http.server.ThreadingHTTPServer((host, port), handler)
    except OSError as e:
        raise UserError(f"cannot serve on {host}:{port}: {e.strerror or e}") from None


def url(server: http.server.HTTPServer, name: str) -> str:
    """Address of the page that plays recording ``name`` of the directory ``server`` serves."""
    host, port = server.server_address[:2]
    return f"http://{host}:{port}/{CLIENT}?playbackPath={name}"

"""``python -m parkour.play checkpoint=PATH [key=value ...]``: watch a policy (conf/play.yaml).

One robot per ξ of ``play.xi`` (or ``morphology.xi``, or the nominal robot) runs the checkpoint's deterministic
policy on the same tile (``play.tile_type`` at ``play.level``), each in its own world of one simulation, drawn side
by side by envs.render from a chase camera. Written to the run dir: play.mp4, play.gif (small, for docs), strip.png
(a picture every ``play.snapshot_every_s``, paper Fig. 7) and frames.json (time, trunk positions, episode ends).

With ``play.web=true`` (the default) also ``play.web_dir`` (web/): a 3D recording of the same run by Newton's viser
viewer (envs/web_recording.py: every robot's own simulated legs, its terrain boxes) and viser's static client, to
scrub and orbit in a browser. Browsers do not fetch it over file://: ``play.serve=true`` serves the directory over
HTTP on ``play.serve_host``:``play.serve_port`` once the run is written and prints the page's address, e.g.
http://127.0.0.1:8000/index.html?playbackPath=recording.viser, until Ctrl-C; a run dir's web/ written before is
served the same way by ``python -m http.server -b 127.0.0.1 -d RUN_DIR/web 8000``.

Bad input (a port already in use included), a machine without an offscreen renderer, and play.web without viser
are one line and exit 2.
"""

from __future__ import annotations

import envs.render as render  # noqa: I001  (first: it selects MuJoCo's offscreen backend before MuJoCo is imported)
import envs.web_recording as web

import json
import sys
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import torch
from omegaconf import OmegaConf
from PIL import Image, ImageDraw

from envs import terrain as T
from envs.config import compose
from envs.errors import UserError, one_line
from envs.morphology import validate_xi_batch
from parkour import jobs
from parkour.checkpoints import precheck_algo, read_checkpoint
from parkour.interrupts import sigterm_as_interrupt
from parkour.job_config import configure_torch, seed_everything, validate_job_config, with_xi
from parkour.runner import inference_policy

USAGE = """usage: python -m parkour.play checkpoint=PATH [key=value ...]   (overrides of conf/play.yaml)
  e.g. checkpoint=checkpoints/generalist/model.pt task=long_jump play.level=6
       "play.xi=[[1,1,1,1],[0.8,0.8,1.3,1.3]]" play.seconds=6
       play.serve=true   (then serve the run dir's 3D web recording: open the address it prints)"""


def robots(cfg) -> np.ndarray:
    """(k, 4) the ξ of the robots to play, checked against the morphology bounds."""
    xi = cfg.play.xi if cfg.play.xi is not None else cfg.morphology.xi
    if xi is None:
        xi = [1.0, 1.0, 1.0, 1.0]
    xi = np.asarray(OmegaConf.to_container(xi) if OmegaConf.is_config(xi) else xi, dtype=np.float64)
    return validate_xi_batch(np.atleast_2d(xi), tuple(cfg.morphology.bounds))


def tile(cfg, kind: str | None, level: int) -> tuple[int, int, str]:
    """(level, column, tile type) of the tile to play on, from the config (checked before the env is built);
    ``kind`` None: the task's first column."""
    R = int(cfg.env.terrain.num_rows)
    if not 0 <= level < R:
        raise UserError(f"play.level={level}: the terrain has levels 0..{R - 1}")
    types = T.column_types(cfg.task.terrain, int(cfg.env.terrain.num_cols))
    if kind is None:
        return level, 0, types[0]
    if kind not in types:
        raise UserError(f"play.tile_type={kind!r}: this task's terrain has {sorted(set(types))}")
    return level, types.index(kind), kind


def caption(img: np.ndarray, text) -> np.ndarray:
    """img with ``text`` (play.label) written at its bottom left; img itself where there is none."""
    if not text:
        return img

    im = Image.fromarray(img)
    ImageDraw.Draw(im).text((8, im.height - 18), str(text), fill=(0, 0, 0))
    return np.asarray(im)


def write_video(frames: list[np.ndarray], fps: int, path: Path) -> None:
    h, w = frames[0].shape[:2]
    out = imageio_ffmpeg.write_frames(str(path), (w, h), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
                                      macro_block_size=2, ffmpeg_log_level="error")
    out.send(None)
    for f in frames:
        out.send(np.ascontiguousarray(f))
    out.close()


def write_gif(frames: list[np.ndarray], fps: int, width: int, path: Path) -> None:
    h, w = frames[0].shape[:2]
    size = (width, max(1, round(h * width / w)))
    imgs = [Image.fromarray(f).resize(size, Image.LANCZOS) for f in frames[::2]]
    imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(2000 / fps), loop=0, optimize=True)


def write_strip(frames: list[np.ndarray], times: list[float], columns: int, path: Path) -> None:
    h, w = frames[0].shape[:2]
    rows = -(-len(frames) // columns)
    sheet = Image.new("RGB", (w * min(columns, len(frames)), h * rows), "white")
    for i, (f, t) in enumerate(zip(frames, times)):
        im = Image.fromarray(f)
        ImageDraw.Draw(im).text((8, 6), f"t = {t:.1f} s", fill=(0, 0, 0))
        sheet.paste(im, ((i % columns) * w, (i // columns) * h))
    sheet.save(path)


def record(cfg, web_dir: Path | None = None) -> dict:
    """Run the robots of ``cfg`` (conf/play.yaml composed) and render them: dict(frames, snapshots, snapshot_t,
    rows (per frame: time, trunk positions, their pixels, episode ends), meta, web (the paths of the web recording
    written to ``web_dir``, if one is given; else empty))."""
    pc = cfg.play
    xis = robots(cfg)
    if OmegaConf.is_missing(cfg, "checkpoint") or not cfg.checkpoint:
        raise UserError("play needs checkpoint=PATH")
    ckpt = read_checkpoint(cfg.checkpoint)
    precheck_algo(ckpt, cfg.checkpoint, cfg)
    if float(pc.seconds) <= 0 or int(pc.fps) <= 0 or int(pc.web_fps) <= 0:
        raise UserError(f"play.seconds, play.fps and play.web_fps must be > 0 (got {pc.seconds}, {pc.fps}, "
                        f"{pc.web_fps})")
    if int(pc.width) % 2 or int(pc.height) % 2 or min(int(pc.width), int(pc.height)) < 16:
        raise UserError(f"play.width and play.height must be even and >= 16 (H.264), got {pc.width} x {pc.height}")
    lv, col, kind = tile(cfg, pc.tile_type, int(pc.level))
    if web_dir is not None:  # both before the (slow) env build; viser first: its check imports nothing of MuJoCo's
        web.check_available()
    render.check_available()
    cfg = with_xi(cfg, None)
    cfg.env.num_envs = len(xis)
    configure_torch(cfg)
    seed_everything(int(cfg.seed))
    env = jobs.build_evaluation_env(cfg)
    env.set_morphology(xis)
    n = len(xis)
    obs = env.load_curriculum_state({"terrain_levels": torch.full((n,), lv), "terrain_cols": torch.full((n,), col)})
    policy = inference_policy(env, cfg, ckpt, cfg.checkpoint)
    cam = pc.camera
    rnd = render.SimRenderer(env.sim, range(n), int(pc.width), int(pc.height), float(pc.spacing),
                             floor=float(env._box_floor), distance=float(cam.distance), azimuth=float(cam.azimuth),
                             elevation=float(cam.elevation), colour_offset=int(pc.colour_offset))
    recorder = web.WebRecorder(env.sim, web_dir, str(pc.web_recording), float(pc.spacing), float(cam.distance),
                               float(cam.azimuth), float(cam.elevation)) if web_dir is not None else None
    every = max(1, round(1.0 / (float(pc.fps) * env.dt)))
    web_every = max(1, round(1.0 / (float(pc.web_fps) * env.dt)))
    snap_every = max(1, round(float(pc.snapshot_every_s) / env.dt))
    steps = int(round(float(pc.seconds) / env.dt))
    frames, snaps, snap_t, rows = [], [], [], []
    with torch.inference_mode():
        for k in range(steps + 1):
            if k % every == 0 or k % snap_every == 0:
                fr = render.SimRenderer.frame(env.sim, k * env.dt)
                trunks = rnd.trunk_positions(fr)
                rnd.look(trunks.mean(0), smooth=float(cam.smooth) if frames else 0.0)
                img = caption(rnd.render(fr), pc.label)
                if k % every == 0:
                    frames.append(img)
                    rows.append({"t": fr.t, "trunk": trunks.round(4).tolist(),
                                 "pixel": [list(map(float, rnd.project(p))) for p in trunks]})
                if k % snap_every == 0:
                    snaps.append(img)
                    snap_t.append(fr.t)
            if recorder is not None and k % web_every == 0:
                recorder.log(k * env.dt)
            if k == steps:
                break
            obs, _, dones, _ = env.step(policy(obs))
            if bool(dones.any()) and rows:
                rows[-1].setdefault("episode_ends", []).extend(torch.nonzero(dones).flatten().tolist())
    rnd.close()
    web_paths = recorder.close() if recorder is not None else {}
    meta = {"checkpoint": str(cfg.checkpoint), "task": str(cfg.task.name), "xi": xis.tolist(), "level": lv,
            "tile_type": kind, "fps": int(pc.fps), "width": int(pc.width), "height": int(pc.height)}
    return {"frames": frames, "snapshots": snaps, "snapshot_t": snap_t, "rows": rows, "meta": meta, "web": web_paths}


def side_by_side(recordings: list[dict]) -> dict:
    """One recording whose pictures are those of ``recordings`` (same fps and length) next to each other."""
    join = lambda key: [np.hstack(fs) for fs in zip(*(r[key] for r in recordings))]  # noqa: E731
    return {"frames": join("frames"), "snapshots": join("snapshots"), "snapshot_t": recordings[0]["snapshot_t"],
            "rows": [], "meta": {"side_by_side": [r["meta"] for r in recordings]}}


def write(rec: dict, pc, run_dir: Path, stem: str = "play") -> dict:
    """<stem>.mp4, <stem>.gif, <stem>_strip.png (strip.png for play) and frames.json (play only) in run_dir."""
    run_dir.mkdir(parents=True, exist_ok=True)
    out = {"video": run_dir / f"{stem}.mp4", "gif": run_dir / f"{stem}.gif",
           "strip": run_dir / ("strip.png" if stem == "play" else f"{stem}_strip.png")}
    write_video(rec["frames"], int(pc.fps), out["video"])
    write_gif(rec["frames"], int(pc.fps), int(pc.gif_width), out["gif"])
    write_strip(rec["snapshots"], rec["snapshot_t"], int(pc.snapshot_columns), out["strip"])
    if rec["rows"]:
        out["frames"] = run_dir / "frames.json"
        out["frames"].write_text(json.dumps({**rec["meta"], "frames": rec["rows"]}))
    return {k: str(v) for k, v in out.items()}


def play(cfg, run_dir: Path, log=print) -> dict:
    """Run, record and write (module docstring); returns the paths written."""
    rec = record(cfg, run_dir / str(cfg.play.web_dir) if cfg.play.web else None)
    out = {**write(rec, cfg.play, run_dir), **rec["web"]}
    m = rec["meta"]
    log(f"[play] {len(rec['frames'])} frames of {len(m['xi'])} robot(s) on a {m['tile_type']} tile of level "
        f"{m['level']}: " + ", ".join(f"{k} {v}" for k, v in out.items()))
    return out


def open_server(cfg, run_dir: Path):
    """The HTTP server of the run's web recording (``play.serve``), bound now."""
    pc = cfg.play
    if not pc.web:
        raise UserError("play.serve=true serves the web recording: it needs play.web=true")
    port = pc.serve_port
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise UserError(f"play.serve_port must be an integer in [0, 65535], got {port!r}")
    return web.open_server(run_dir / str(pc.web_dir), str(pc.serve_host), port)


def serve(server, recording: str) -> None:
    """Serve until Ctrl-C (or SIGTERM)."""
    print(f"[play] serving the web recording at {web.url(server, recording)} (Ctrl-C stops)", flush=True)
    try:
        with sigterm_as_interrupt():
            server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if any(a in ("-h", "--help") for a in args):
        print(USAGE)
        return 0

    server = None
    try:
        cfg, run_dir = compose("play", args, run_dir=True)
        validate_job_config(cfg)
        if cfg.play.serve:  # bound before the run: a port in use is an error now, not minutes later
            server = open_server(cfg, run_dir)
        jobs.claim_run_dir(run_dir, resume=False)
        play(cfg, run_dir)
    except UserError as e:
        print(f"play: error: {one_line(e)}", file=sys.stderr)
        if server is not None:
            server.server_close()
        return 2
    if server is not None:
        serve(server, str(cfg.play.web_recording))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""parkour.play's 3D web recording (envs/web_recording.py): a real two-robot play of the shipped generalist on the
CPU, served by the job itself (play.serve=true on a free port); its recording decoded, and its page drawn by
headless Chromium with software WebGL (SwiftShader).

Chromium: `make test` installs Debian's chromium where it is missing and it runs as root with apt-get. The
screenshot test skips only where that cannot happen (not root, or no apt-get) and no chromium is on PATH; on a root
machine with apt-get a missing chromium fails the test (make's test-deps step did not run).
"""

from __future__ import annotations

import base64
import contextlib
import io
import itertools
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import msgspec
import numpy as np
import pytest
import viser
import zstandard
from newton.viewer import ViewerViser
from PIL import Image
from websockets.sync.client import connect

from envs.morphology import template
from tests.test_play import GENERALIST, ROOT

XI = [[1, 1, 1, 1], [0.8, 0.8, 1.3, 1.3]]
SECONDS = 2.0
# Software WebGL (SwiftShader through ANGLE); --no-sandbox: as root Chromium runs only without its sandbox. Chromium
# is driven over the DevTools protocol and waits in real time: its own --screenshot after a --virtual-time-budget
# hung now and then on a 2-core CPU machine (no screenshot within 30 s in about one run of six, more often with a
# separate GPU process than with --in-process-gpu).
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-dev-shm-usage", "--in-process-gpu", "--use-gl=angle",
                  "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--remote-debugging-port=0"]
WIDTH, HEIGHT = 640, 360
TIMELINE_PX = 48            # viser's playback bar along the bottom of the page


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """(run dir, page address) of a play job serving its web recording; stopped (SIGTERM, as Ctrl-C) at the end."""
    tmp = tmp_path_factory.mktemp("web")
    run, out = tmp / "run", tmp / "stdout.txt"
    with open(out, "w") as stdout, open(tmp / "stderr.txt", "w") as stderr:
        job = subprocess.Popen(
            [sys.executable, "-m", "parkour.play", f"checkpoint={GENERALIST}", "play.tile_type=gap", "play.level=2",
             f"play.seconds={SECONDS}", "play.fps=10", "play.width=192", "play.height=112", "play.snapshot_every_s=1.0",
             f"play.xi={XI}", "torch_threads=1", "play.serve=true", "play.serve_port=0", f"hydra.run.dir={run}"],
            stdout=stdout, stderr=stderr, cwd=ROOT)
    deadline = time.monotonic() + 300
    while (found := re.search(r"serving the web recording at (\S+)", out.read_text())) is None:
        if job.poll() is not None or time.monotonic() > deadline:
            job.kill()
            pytest.fail(f"no server (exit {job.poll()}): {(tmp / 'stderr.txt').read_text()[-3000:]}")
        time.sleep(0.2)
    yield run, found.group(1)
    job.send_signal(signal.SIGTERM)
    assert job.wait(timeout=120) == 0, (tmp / "stderr.txt").read_text()[-3000:]   # stops as on Ctrl-C


def read_recording(path: Path) -> dict:
    """A .viser file (viser's StateSerializer.serialize): zstd around [msgpack length][msgpack][8-byte aligned
    binary buffers]; numpy arrays in the messages are placeholders {__binary_index, dtype}, resolved here."""
    data = path.read_bytes()
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=int.from_bytes(data[:8], "little"))
    n = int.from_bytes(inner[:8], "little")
    rec = msgspec.msgpack.decode(inner[8:8 + n])
    buffers, offset = [], 8 + n
    for size in rec["binaryBufferLengths"]:
        offset += -offset % 8
        buffers.append(inner[offset:offset + size])
        offset += size

    def resolve(v):
        if isinstance(v, dict) and "__binary_index" in v:
            return np.frombuffer(buffers[v["__binary_index"]], dtype=v["dtype"])
        if isinstance(v, dict):
            return {k: resolve(x) for k, x in v.items()}
        return [resolve(x) for x in v] if isinstance(v, list) else v

    rec["messages"] = [(t, resolve(m)) for t, m in rec["messages"]]
    return rec


def test_the_recording_holds_every_robots_own_legs_and_terrain_boxes(served):
    run, _ = served
    path = run / "web" / "recording.viser"
    assert path.stat().st_size > 10_000
    rec = read_recording(path)
    assert rec["durationSeconds"] == pytest.approx(SECONDS)
    meshes = {m["name"]: m["props"] for _, m in rec["messages"] if m["type"] == "BatchedMeshesMessage"}
    extent = {name: np.ptp(p["vertices"].reshape(-1, 3), 0) for name, p in meshes.items()}
    count = {name: len(p["batched_positions"]) // 3 for name, p in meshes.items()}
    # Legs: thigh and calf boxes (long and thin), as long as each robot's ξ makes them; the nominal template would
    # give 16 legs of one length.
    tpl = template()
    want = Counter()
    for front_thigh, front_calf, hind_thigh, hind_calf in XI:
        for length in (tpl.thigh_length * front_thigh, tpl.calf_length * front_calf, tpl.thigh_length * hind_thigh,
                       tpl.calf_length * hind_calf):
            want[round(length, 3)] += 2                                 # left and right
    legs = Counter()
    for name, e in extent.items():
        if e[2] > 3 * max(e[0], e[1]) and e[2] < 1:
            legs[round(float(e[2]), 3)] += count[name]
    assert legs == want
    # Terrain: each world's own boxes of the tile (10 m wide), one per world in every batch.
    terrain = [name for name, e in extent.items() if e[1] > 5]
    assert len(terrain) >= 5 and all(count[name] == len(XI) for name in terrain)
    # Animated: the robots' poses once per recorded frame, and they walk.
    robot = {name for name, e in extent.items() if e.max() < 1}
    track = {name: [meshes[name]["batched_positions"]] for name in robot}
    times = set()
    for t, m in rec["messages"]:
        if m["type"] == "SceneNodeUpdateMessage" and m["name"] in robot and "batched_positions" in m["updates"]:
            track[m["name"]].append(m["updates"]["batched_positions"])
            times.add(t)
    assert len(times) >= 25 * SECONDS - 2                               # conf/play.yaml: web_fps 25
    assert max(np.abs(ps[-1] - ps[0]).max() for ps in track.values()) > 0.1


def test_the_job_serves_the_client_and_the_recording(served):
    run, url = served
    base = url.split("?")[0].rsplit("/", 1)[0]
    page = urllib.request.urlopen(url, timeout=30).read()
    assert page == (run / "web" / "index.html").read_bytes()
    assert page == (Path(viser.__file__).parent / "client" / "build" / "index.html").read_bytes()
    assert urllib.request.urlopen(f"{base}/recording.viser", timeout=30).read() == (run / "web" / "recording.viser"
                                                                                   ).read_bytes()


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.geteuid() != 0 or shutil.which("apt-get") is None:
            pytest.skip("no chromium on PATH, and not root with apt-get to install it (make test does that)")
        pytest.fail("no chromium on PATH: `make test` installs Debian's chromium (root, apt-get)")
    return exe


def _empty_recording(path: Path, seconds: float) -> None:
    """A recording of Newton's viser viewer without a model, as long as the play's: the same page and timeline,
    nothing in the scene."""
    with contextlib.redirect_stdout(io.StringIO()):
        viewer = ViewerViser(host="127.0.0.1", port=0, verbose=False, record_to_viser=str(path))
        for t in (0.0, seconds):
            viewer.begin_frame(t)
            viewer.end_frame()
        viewer.save_recording()
        viewer.close()


def screenshot(exe: str, url: str, profile: Path, at: float, timeout: float = 120) -> np.ndarray:
    """(HEIGHT, WIDTH, 3) picture of viser's playback page ``url`` in headless Chromium, driven over the DevTools
    protocol: the page loaded, its playback run to ``at`` [s] and paused (space), then captured."""
    browser = subprocess.Popen([exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "about:blank"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + timeout

    def wait_until(what: str, done) -> None:
        while not done():
            if time.monotonic() > deadline or browser.poll() is not None:
                pytest.fail(f"chromium (exit {browser.poll()}): {what} not within {timeout} s")
            time.sleep(0.1)

    try:
        ports = profile / "DevToolsActivePort"       # written by Chromium: its DevTools port, then a path
        wait_until("DevTools port", lambda: ports.is_file() and len(ports.read_text().split()) == 2)
        port = ports.read_text().split()[0]
        targets = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=30).read())
        page = next(t["webSocketDebuggerUrl"] for t in targets if t["type"] == "page")
        ids = itertools.count()
        with connect(page, max_size=None) as ws:
            def call(method, **params):
                i = next(ids)
                ws.send(json.dumps({"id": i, "method": method, "params": params}))
                while (reply := json.loads(ws.recv(timeout=timeout))).get("id") != i:
                    pass                             # events, not the reply
                return reply["result"]

            def playback_time():                     # the timeline's time field, the page's first input
                js = "Number(document.querySelector('input')?.value)"
                return call("Runtime.evaluate", expression=js, returnByValue=True)["result"].get("value")

            def stands_still() -> bool:
                before = playback_time()
                time.sleep(0.5)
                return playback_time() == before

            call("Emulation.setDeviceMetricsOverride", width=WIDTH, height=HEIGHT, deviceScaleFactor=1, mobile=False)
            call("Page.navigate", url=url)
            wait_until(f"playback at {at} s", lambda: (playback_time() or 0) >= at)
            call("Input.dispatchKeyEvent", type="keyDown", code="Space", key=" ")   # pause
            wait_until("pause", stands_still)
            png = base64.b64decode(call("Page.captureScreenshot", format="png")["data"])
    finally:
        browser.kill()
        browser.wait()
    (profile / "screenshot.png").write_bytes(png)
    return np.asarray(Image.open(profile / "screenshot.png").convert("RGB")).astype(int)


def test_headless_chromium_draws_both_robots(served, tmp_path):
    exe = _chromium()
    run, url = served
    with ThreadPoolExecutor(2) as browsers:                             # one Chromium each, at the same time
        scene = browsers.submit(screenshot, exe, url, tmp_path / "scene", at=1.0)
        _empty_recording(run / "web" / "empty.viser", SECONDS)
        empty = browsers.submit(screenshot, exe, url.replace("recording.viser", "empty.viser"), tmp_path / "empty",
                                at=1.0)
        scene, empty = scene.result(), empty.result()
    # The empty page is the same page (viser's note on software WebGL, the timeline) with nothing drawn: where the
    # scene's picture differs from it (above the timeline), the 3D scene is drawn, both robots' colours
    # (envs/render.PALETTE) in it.
    scene, empty = scene[:-TIMELINE_PX], empty[:-TIMELINE_PX]
    drawn = np.abs(scene - empty).max(-1) > 40
    r, g, b = np.moveaxis(scene, -1, 0)
    orange = drawn & (r - b > 80) & (r > g)                             # robot 0
    blue = drawn & (b - r > 60)                                         # robot 1
    assert drawn.mean() > 0.2, drawn.mean()                             # terrain, ground, robots
    assert orange.sum() > 300 and blue.sum() > 300, (orange.sum(), blue.sum())


@pytest.mark.parametrize("override, message", [
    ("play.serve_port={taken}", "cannot serve on 127.0.0.1:{taken}"),      # a port in use
    ("play.serve_port=70000", "play.serve_port must be an integer in [0, 65535]"),
    ("play.web=false", "it needs play.web=true"),
])
def test_bad_serve_input_is_one_line_and_exit_2(tmp_path, capsys, override, message):
    from parkour.play import main  # here, not at the top: importing it sets MUJOCO_GL=egl for the whole test process

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        rc = main([f"checkpoint={GENERALIST}", "play.serve=true", override.format(taken=port),
                   f"hydra.run.dir={tmp_path / 'run'}"])
    err = capsys.readouterr().err
    assert rc == 2 and err.strip().count("\n") == 0 and message.format(taken=port) in err, err
    assert not (tmp_path / "run").exists()


def test_without_viser_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    from parkour.play import main  # here, not at the top: importing it sets MUJOCO_GL=egl for the whole test process

    monkeypatch.setitem(sys.modules, "viser", None)                     # `import viser` raises ImportError
    rc = main([f"checkpoint={GENERALIST}", f"hydra.run.dir={tmp_path / 'run'}"])
    err = capsys.readouterr().err
    assert rc == 2 and err.strip().count("\n") == 0 and "needs viser" in err, err
    assert not (tmp_path / "run").exists()

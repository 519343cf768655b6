"""Warp's kernel cache from conf/ and the compile accounting (envs.warp_runtime): a second process with the same cache
loads what the first compiled, a cold compile says so in one line, and quiet mode keeps Warp's module-load lines
out of the output. Each case is a separate process (Warp picks its cache once per process) with a one-kernel
module of its own, so no simulator is compiled here."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from envs import warp_runtime

REPO = Path(__file__).resolve().parents[1]

SCRIPT = '''
import json, sys
import warp as wp
from envs import warp_runtime

warp_runtime.configure(sys.argv[1], verbose=sys.argv[2] == "true", compile_notice_s=0.0)

@wp.kernel
def twice(a: wp.array[float]):
    i = wp.tid()
    a[i] = 2.0 * a[i] + float(SALT)

a = wp.ones(4, dtype=float, device="cpu")
wp.launch(twice, dim=4, inputs=[a], device="cpu")
s = warp_runtime.compile_stats()
print("RESULT " + json.dumps({"compiled": s.compiled, "cached": s.cached, "compile_s": s.compile_s,
                              "cache": wp.config.kernel_cache_dir, "a": a.numpy().tolist()}))
'''


def _run(tmp_path: Path, cache, verbose: bool) -> tuple[dict, str]:
    script = tmp_path / "one_kernel.py"
    # a module of its own per test run: the kernel's source (hence Warp's module hash) differs from any other cache
    script.write_text(SCRIPT.replace("SALT", str(abs(hash(str(tmp_path))) % 1000)))
    env = {**os.environ, "PYTHONPATH": str(REPO)}  # this checkout's packages (the script's own dir comes first)
    env.pop("WARP_CACHE_PATH", None)
    out = subprocess.run([sys.executable, str(script), str(cache), str(verbose).lower()], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
    return json.loads(line[-1][7:]), out.stdout


def test_a_second_process_loads_what_the_first_compiled_into_the_configured_cache(tmp_path):
    cache = tmp_path / "warp-cache"
    first, out1 = _run(tmp_path, cache, verbose=False)
    assert first["cache"].startswith(str(cache))                     # conf's directory, Warp's version appended
    assert first["compiled"] >= 1 and first["compile_s"] > 0
    assert len(set(first["a"])) == 1 and first["a"][0] >= 2.0         # the kernel ran: 2 * 1 + salt
    assert out1.count("[warp] compiling") == 1                        # one line for the cold compile ...
    assert "load on device" not in out1 and "Warp 1." not in out1    # ... and none of Warp's own lines
    second, out2 = _run(tmp_path, cache, verbose=False)
    assert second["compiled"] == 0 and second["cached"] >= 1          # the same module, loaded from the cache
    assert "[warp] compiling" not in out2


def test_verbose_passes_warps_module_loads_through(tmp_path):
    result, out = _run(tmp_path, tmp_path / "cache", verbose=True)
    assert result["compiled"] >= 1
    assert "load on device 'cpu'" in out and "(compiled)" in out


def test_a_relative_cache_dir_is_relative_to_the_repository():
    assert warp_runtime.resolve_cache_dir(".cache/warp") == warp_runtime.REPO / ".cache" / "warp"
    assert warp_runtime.resolve_cache_dir("/shared/warp") == Path("/shared/warp")
    assert warp_runtime.resolve_cache_dir(None) is None


LOCKER = '''
import sys, time
from envs import warp_runtime

warp_runtime.configure(sys.argv[1], verbose=False, compile_notice_s=None)
t0 = time.monotonic()
with warp_runtime.first_build_lock():
    print(f"HELD after {time.monotonic() - t0:.2f}", flush=True)
    time.sleep(float(sys.argv[2]))
with warp_runtime.first_build_lock():  # a later build of the same process does not wait
    print("AGAIN", flush=True)
'''


def test_the_first_builds_of_processes_sharing_a_cache_take_turns(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    env.pop("WARP_CACHE_PATH", None)
    cmd = [sys.executable, "-c", LOCKER, str(tmp_path / "cache")]
    first = subprocess.Popen([*cmd, "4"], cwd=REPO, env=env, stdout=subprocess.PIPE, text=True)
    assert first.stdout.readline().startswith("HELD")         # the first process builds (compiles) ...
    second = subprocess.run([*cmd, "0"], cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    first.communicate(timeout=60)
    assert second.returncode == 0, second.stderr[-2000:]
    lines = second.stdout.splitlines()
    assert "waiting for it" in lines[0]                         # ... the second says it waits,
    assert float(lines[1].split()[-1]) > 1.0 and lines[2] == "AGAIN"  # builds after it, and only once waits

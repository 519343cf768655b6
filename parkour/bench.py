"""Full PPO throughput: envs.bench's table plus PPO iterations (rollout + update), split by phase.

    python -m parkour.bench --device cuda:0 --num-envs 6144 [--homogeneous-too] [--iterations 3] [--profile]
                            [overrides...]

Phases: physics (QuadrupedSim.step), obs/rewards/resets (rest of the env step), policy inference, rollout storage,
PPO update (returns + epochs). Each phase is bracketed by a device synchronisation, which stalls the host's
launching behind the device; so "ppo_steps_per_s" and "s_per_iter" time the same iterations again without those
syncs, as training runs them, and "s_per_iter_phased" is the wall time of the split iterations. --profile then runs one more
iteration under torch.profiler and prints the GPU kernels that took the most GPU time (Warp's, launched from
its CUDA graphs, included). Not a test.
"""

from __future__ import annotations

import argparse
import re
import time
from collections import defaultdict
from contextlib import nullcontext

import torch
from torch.profiler import ProfilerActivity, profile

from envs.bench import PhaseTimer, _sync, add_common_args, run, timed_physics
from parkour.job_config import configure_torch
from parkour.runner import build_runner


def ppo_iteration(alg, env, obs, steps: int, timer=None):
    """One rsl-rl iteration as OnPolicyRunner.learn runs it: a rollout of ``steps``, returns, update. -> last obs."""
    phase = timer if timer is not None else (lambda name: nullcontext())
    with torch.inference_mode():
        for _ in range(steps):
            with phase("policy"):
                actions = alg.act(obs)
            with phase("env"):
                obs, rew, dones, extras = env.step(actions)
            with phase("storage"):
                alg.process_env_step(obs, rew, dones, extras)
        with phase("update"):
            alg.compute_returns(obs)
    with phase("update"):
        alg.update()
    return obs


def bench_ppo(env, cfg, iterations: int, profile_top: int = 0) -> dict:
    """Full PPO iterations (rollout of num_steps_per_env + update), split: physics, rest of env, policy, update."""
    configure_torch(cfg)  # cuda_tf32, as the training jobs run
    runner = build_runner(env, cfg, None)
    alg, dev, steps = runner.alg, env.device, int(cfg.runner.num_steps_per_env)
    timer = PhaseTimer(dev)
    obs = env.get_observations().to(runner.device)
    alg.train_mode()
    with timed_physics(env, timer):
        # Two warm-up iterations: allocations, cuDNN autotune and the env's graph captures; the graphed PPO update
        # (cuda_graph_update) runs its first update eagerly and captures its step in the second.
        for it in range(iterations + 2):
            if it == 2:
                timer.total.clear()
                t0 = time.perf_counter()
            obs = ppo_iteration(alg, env, obs, steps, timer)
        phased = time.perf_counter() - t0
    # The same number of iterations again without the phase syncs, as OnPolicyRunner.learn runs them: the host
    # queues the next phase while the device still runs the last. This is the end-to-end throughput.
    _sync(dev)
    t0 = time.perf_counter()
    for _ in range(iterations):
        obs = ppo_iteration(alg, env, obs, steps)
    _sync(dev)
    wall = time.perf_counter() - t0
    if profile_top:
        try:  # the profiler is a diagnostic: a CUPTI failure must not cost the timing row measured above
            print(profile_kernels(lambda: ppo_iteration(alg, env, obs, steps), dev, profile_top), flush=True)
        except Exception as e:  # noqa: BLE001
            print(f"(--profile failed: {type(e).__name__}: {e})", flush=True)
    tot = timer.total
    samples = env.num_envs * steps * iterations
    return {
        "ppo_steps_per_s": samples / wall,
        "s_per_iter": wall / iterations,
        "s_per_iter_phased": phased / iterations,
        "s_collect": (tot["policy"] + tot["env"] + tot["storage"]) / iterations,
        "s_physics": tot.get("physics", 0.0) / iterations,
        "s_obs_rew": (tot["env"] - tot.get("physics", 0.0)) / iterations,
        "s_policy": tot["policy"] / iterations,
        "s_update": tot["update"] / iterations,
    }


# Warp names a kernel <function>_<8-hex module hash>_cuda_kernel_forward; the hash changes with the code.
_WARP_KERNEL = re.compile(r"_[0-9a-f]{8}_cuda_kernel_forward$")


def profile_kernels(fn, device: torch.device, top: int) -> str:
    """Run fn() once under torch.profiler; the ``top`` device kernels by total time, as a markdown table. CUPTI
    records every kernel on the device, so Warp's (also inside its CUDA graphs) are listed next to torch's."""
    if device.type != "cuda":
        return "(--profile lists GPU kernels: it needs a CUDA device)"
    torch.cuda.synchronize(device)
    t = time.perf_counter()
    with profile(activities=[ProfilerActivity.CPU, ProfilerActivity.CUDA]) as prof:
        fn()
        torch.cuda.synchronize(device)
    wall_ms = 1e3 * (time.perf_counter() - t)
    us, calls = defaultdict(float), defaultdict(int)
    for e in prof.events():
        if e.device_type == torch.autograd.DeviceType.CUDA:
            name = _WARP_KERNEL.sub(" [warp]", e.name)
            us[name] += e.time_range.elapsed_us()
            calls[name] += 1
    busy = sum(us.values())
    lines = [f"GPU kernels of one profiled PPO iteration: {busy / 1e3:.1f} ms of kernel time in {wall_ms:.0f} ms "
             f"wall (profiler overhead included), {sum(calls.values())} launches", "",
             "kernel | launches | ms | % of kernel time", "--- | --- | --- | ---"]
    for name in sorted(us, key=us.get, reverse=True)[:top]:
        short = name if len(name) <= 90 else name[:87] + "..."
        lines.append(f"{short} | {calls[name]} | {us[name] / 1e3:.2f} | {100 * us[name] / max(busy, 1e-9):.1f}")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m parkour.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_args(ap)
    ap.add_argument("--iterations", type=int, default=3, help="timed PPO iterations (after one warm-up)")
    ap.add_argument("--profile", action="store_true",
                    help="after the timed iterations, profile one more and list the GPU kernels taking most time")
    ap.add_argument("--profile-top", type=int, default=30, help="kernels listed by --profile")
    args = ap.parse_args(argv)
    top = args.profile_top if args.profile else 0
    run(args, extra_columns=lambda env, cfg: bench_ppo(env, cfg, args.iterations, top))


if __name__ == "__main__":
    main()

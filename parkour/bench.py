"""Full PPO throughput: envs.bench's table plus PPO iterations (rollout + update), split by phase.

    python -m parkour.bench --device cuda:0 --num-envs 6144 [--homogeneous-too] [--iterations 3] [overrides...]

Phases: physics (QuadrupedSim.step), obs/rewards/resets (rest of the env step), policy inference, rollout storage,
PPO update (returns + epochs). Each phase is bracketed by a device synchronisation. Not a test.
"""

from __future__ import annotations

import argparse
import time

import torch

from envs.bench import PhaseTimer, add_common_args, run, timed_physics
from parkour import jobs


def bench_ppo(env, cfg, iterations: int) -> dict:
    """Full PPO iterations (rollout of num_steps_per_env + update), split: physics, rest of env, policy, update."""
    runner = jobs.build_runner(env, cfg, None)
    alg, dev, steps = runner.alg, env.device, int(cfg.runner.num_steps_per_env)
    timer = PhaseTimer(dev)
    obs = env.get_observations().to(runner.device)
    alg.train_mode()
    with timed_physics(env, timer):
        for it in range(iterations + 1):  # iteration 0 warms up (allocations, graph capture, cuDNN autotune)
            if it == 1:
                timer.total.clear()
                t0 = time.perf_counter()
            with torch.inference_mode():
                for _ in range(steps):
                    with timer("policy"):
                        actions = alg.act(obs)
                    with timer("env"):
                        obs, rew, dones, extras = env.step(actions)
                    with timer("storage"):
                        alg.process_env_step(obs, rew, dones, extras)
                with timer("update"):
                    alg.compute_returns(obs)
            with timer("update"):
                alg.update()
        wall = time.perf_counter() - t0
    tot = timer.total
    samples = env.num_envs * steps * iterations
    return {
        "ppo_steps_per_s": samples / wall,
        "s_per_iter": wall / iterations,
        "s_collect": (tot["policy"] + tot["env"] + tot["storage"]) / iterations,
        "s_physics": tot.get("physics", 0.0) / iterations,
        "s_obs_rew": (tot["env"] - tot.get("physics", 0.0)) / iterations,
        "s_policy": tot["policy"] / iterations,
        "s_update": tot["update"] / iterations,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m parkour.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_args(ap)
    ap.add_argument("--iterations", type=int, default=3, help="timed PPO iterations (after one warm-up)")
    args = ap.parse_args(argv)
    run(args, extra_columns=lambda env, cfg: bench_ppo(env, cfg, args.iterations))


if __name__ == "__main__":
    main()

"""Environment throughput: physics alone and the full env step (physics + observations + rewards + resets).

    python -m envs.bench --device cuda:0 --num-envs 1024 4096 8192 [--homogeneous | --homogeneous-too]

Random actions. Phases are timed with a device synchronisation around the physics call, so the split adds a little
overhead; "env_steps_per_s" times the same loop without those syncs. `python -m parkour.bench` adds full PPO
iterations. "build_s" is the env build without Warp's kernel compilation, "compile_s" that compilation (build and
warm-up): with a cold kernel cache (conf/job_defaults.yaml warp.cache_dir) the first row compiles, the next ones
load. A benchmark, not a test: it asserts nothing (docs/performance.md records the numbers).
"""

from __future__ import annotations

import argparse
import contextlib
import time
from contextlib import contextmanager

import torch

from envs import sim as sim_module, warp_runtime
from envs.config import compose
from envs.parkour_env import ParkourEnv
from envs.sim_build import per_world_shapes
import newton



def load_config(device: str, n: int, homogeneous: bool, extra=()):
    """The pretraining config (env, task, sim, morphology, dr groups) with bench overrides."""
    overrides = [f"device={device}", f"env.num_envs={n}", *extra]
    if homogeneous:
        overrides.append("morphology.xi=[1.0,1.0,1.0,1.0]")
    return compose("pretrain", overrides)


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


class PhaseTimer:
    def __init__(self, device: torch.device):
        self.device, self.total = device, {}

    @contextmanager
    def __call__(self, name: str):
        _sync(self.device)
        t = time.perf_counter()
        yield
        _sync(self.device)
        self.total[name] = self.total.get(name, 0.0) + time.perf_counter() - t


@contextmanager
def timed_physics(env, timer: PhaseTimer):
    """Within the block, every QuadrupedSim.step of ``env`` is timed as the phase "physics" (its step_hook)."""
    env.sim.step_hook = lambda: timer("physics")
    try:
        yield
    finally:
        env.sim.step_hook = contextlib.nullcontext


PARTS = ("trunk", "thigh", "calf", "foot")


def _colliders(lay, part: str) -> list:
    """World 0's colliding shapes of one part (Layout: trunk, then per leg thigh and calf boxes; the foot spheres)."""
    return {"trunk": list(lay.body_colliders[:1]), "thigh": list(lay.body_colliders[1::2]),
            "calf": list(lay.body_colliders[2::2]), "foot": list(lay.foot_collider)}[part]


@contextmanager
def contacts_off(parts):
    """Diagnostic, not a physics mode: models built inside the block have the collision shapes of ``parts`` (of
    PARTS) colliding with nothing, so a bench row attributes the contact cost to the parts (the robots' dynamics
    change, and the collision-penalty sensor reads zero for those parts)."""
    bad = sorted(set(parts) - set(PARTS))
    if bad:
        raise SystemExit(f"--contacts-off: unknown part(s) {bad}; known: {list(PARTS)}")
    build = sim_module.build_model

    def build_without(cfg, num_worlds, *args, **kwargs):
        model, lay = build(cfg, num_worlds, *args, **kwargs)
        off = per_world_shapes(lay, num_worlds, [s for p in parts for s in _colliders(lay, p)])
        flags = model.shape_flags.numpy()
        flags[off] &= ~int(newton.ShapeFlags.COLLIDE_SHAPES)
        model.shape_flags.assign(flags)
        return model, lay

    sim_module.build_model = build_without
    try:
        yield
    finally:
        sim_module.build_model = build


def bench_env(env, steps: int, warmup: int) -> dict:
    """env-steps/s of physics alone (QuadrupedSim.step) and of the whole env step with random actions."""
    dev, n = env.device, env.num_envs
    targets = env.sim.default_joint_pos.expand(n, -1).contiguous()
    actions = torch.zeros(n, env.num_actions, device=dev)
    for _ in range(warmup):
        env.step(actions.uniform_(-1, 1))
    _sync(dev)
    t = time.perf_counter()
    for _ in range(steps):
        env.sim.step(targets)
    _sync(dev)
    physics_alone = time.perf_counter() - t

    t = time.perf_counter()
    for _ in range(steps):
        env.step(actions.uniform_(-1, 1))
    _sync(dev)
    free = time.perf_counter() - t

    timer = PhaseTimer(dev)
    with timed_physics(env, timer):
        t = time.perf_counter()
        for _ in range(steps):
            env.step(actions.uniform_(-1, 1))
        _sync(dev)
        split_total = time.perf_counter() - t
    physics = timer.total["physics"]
    return {
        "sim_steps_per_s": n * steps / physics_alone,
        "env_steps_per_s": n * steps / free,
        "ms_physics": 1e3 * physics / steps,
        "ms_obs_rew_reset": 1e3 * (split_total - physics) / steps,
    }


def _format(rows: list[dict], header: bool) -> str:
    keys = list(rows[0])
    lines = [" | ".join(keys), " | ".join("---" for _ in keys)] if header else []
    for r in rows:
        lines.append(" | ".join(f"{r[k]:,.0f}" if isinstance(r[k], float) and r[k] >= 100 else
                                f"{r[k]:.3g}" if isinstance(r[k], float) else str(r[k]) for k in keys))
    return "\n".join(lines)


def add_common_args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--device", default="cuda:0" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--num-envs", type=int, nargs="+", default=[4096])
    ap.add_argument("--steps", type=int, default=None, help="timed env steps (default 200 GPU, 20 CPU)")
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--homogeneous", action="store_true", help="only identical nominal robots")
    ap.add_argument("--homogeneous-too", action="store_true", help="heterogeneous and homogeneous rows")
    ap.add_argument("--contacts-off", nargs="+", default=[], metavar="PART",
                    help=f"diagnostic: these parts collide with nothing ({', '.join(PARTS)}), to attribute the "
                         "contact cost")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. task=long_jump")


def run(args, extra_columns=None) -> list[dict]:
    """One row per (N, morphology mode); extra_columns(env, cfg) -> dict adds columns (PPO timings)."""
    steps = args.steps or (200 if args.device.startswith("cuda") else 20)
    modes = [True] if args.homogeneous else ([False, True] if args.homogeneous_too else [False])
    rows = []
    for n in args.num_envs:
        for homogeneous in modes:
            cfg = load_config(args.device, n, homogeneous, args.overrides)
            warp_runtime.configure_from(cfg)
            before = warp_runtime.compile_stats()
            t = time.perf_counter()
            with contacts_off(args.contacts_off):
                env = ParkourEnv(cfg, cfg.device)
            build_s = time.perf_counter() - t
            # Warp's kernel compilation (a cold kernel cache: the first row pays it, whatever its robots) apart from
            # the build itself; compile_s also counts what the warm-up steps compiled
            build_s -= warp_runtime.compile_stats().since(before).compile_s
            row = {"N": n, "xi": "homogeneous" if homogeneous else "heterogeneous", "build_s": build_s,
                   **bench_env(env, steps, args.warmup)}
            if extra_columns is not None:
                row.update(extra_columns(env, cfg))
            row["compile_s"] = warp_runtime.compile_stats().since(before).compile_s
            rows.append(row)
            print(_format([row], header=len(rows) == 1), flush=True)
            del env
    name = torch.cuda.get_device_name(0) if args.device.startswith("cuda") else "cpu"
    print(f"\ndevice {args.device} ({name}), {steps} timed env steps per row; build_s excludes compile_s, Warp's "
          f"kernel compilation (kernel cache {warp_runtime.cache_dir()})", flush=True)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m envs.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_args(ap)
    run(ap.parse_args(argv))


if __name__ == "__main__":
    main()

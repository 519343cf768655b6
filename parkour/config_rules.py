"""The type and range of every numeric config key (and of every key whose default is null), checked by
:func:`check_config` right after a config is composed, before anything is built or written.

``RULES`` maps dotted keys to a rule; ``*`` matches one key level (``env.rewards.scales.*``). The first matching
entry wins. A key whose value may be anything says why (:class:`Free`): tests/test_config_rules.py walks every
composed config and fails on a numeric or null default that no entry covers, and on an entry that matches nothing.
The values are the ranges in which the code works at all, not recommendations: those live in conf/.

Cross-key checks (``CROSS``) compare two keys of one config (more initial Sobol points than trials, ...).
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Mapping, Sequence

from envs.errors import UserError


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _span(lo, hi, lo_open=False, hi_open=False) -> str:
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {hi:g}"
    return "finite"


class Rule:
    what = "a value"

    def check(self, key: str, v) -> None:  # raises UserError
        raise NotImplementedError


class Free(Rule):
    """Any value: ``reason`` says why (a path, a name, a block checked elsewhere)."""

    def __init__(self, reason: str):
        self.reason = reason

    def check(self, key, v):
        return None


class Num(Rule):
    """A real number (an integer passes) within [lo, hi]; ``lo_open``/``hi_open`` exclude the end."""

    def __init__(self, lo=None, hi=None, lo_open=False, hi_open=False, integer=False):
        self.lo, self.hi, self.lo_open, self.hi_open, self.integer = lo, hi, lo_open, hi_open, integer
        self.bound = _span(lo, hi, lo_open, hi_open)
        self.plural = f"{'integers' if integer else 'numbers'} {self.bound}"
        self.what = f"{'an integer' if integer else 'a number'} {self.bound}"

    def ok(self, v) -> bool:
        if not (_is_int(v) if self.integer else _is_number(v)):
            return False
        if self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo):
            return False
        if self.hi is not None and (v >= self.hi if self.hi_open else v > self.hi):
            return False
        return True

    def check(self, key, v):
        if not self.ok(v):
            raise UserError(f"{key} must be {self.what}, got {v!r}")


def Int(lo=None, hi=None) -> Num:
    return Num(lo, hi, integer=True)


def Pos() -> Num:
    """A number > 0."""
    return Num(0, lo_open=True)


class Opt(Rule):
    """null, or a value of ``rule``."""

    def __init__(self, rule: Rule, null: str):
        self.rule, self.null = rule, null
        self.what = f"null ({null}) or {rule.what}"

    def check(self, key, v):
        if v is not None:
            try:
                self.rule.check(key, v)
            except UserError:
                raise UserError(f"{key} must be {self.what}, got {v!r}") from None


class Seq(Rule):
    """A list of ``n`` values (any length >= ``min_len`` when n is None), each of ``item``; ``ordered``: none
    greater than the next."""

    def __init__(self, item: Num, n: int | None = 2, ordered: bool = False, min_len: int = 1, what: str = ""):
        self.item, self.n, self.ordered, self.min_len = item, n, ordered, min_len
        count = f"{n}" if n is not None else f"{min_len} or more"
        self.what = what or f"a list of {count} {item.plural}" + (" in increasing order" if ordered else "")

    def check(self, key, v):
        if isinstance(v, (str, bytes)) or not isinstance(v, Sequence):
            raise UserError(f"{key} must be {self.what}, got {v!r}")
        v = list(v)
        bad = (len(v) != self.n) if self.n is not None else len(v) < self.min_len
        if bad or not all(self.item.ok(x) for x in v) or (self.ordered and any(a > b for a, b in zip(v, v[1:]))):
            raise UserError(f"{key} must be {self.what}, got {v!r}")


def Range(lo=None, lo_open=False) -> Seq:
    """[low, high] with low <= high, both of Num(lo)."""
    item = Num(lo, lo_open=lo_open)
    return Seq(item, 2, ordered=True, what=f"[low, high] with low <= high, two {item.plural}")


def Ends(lo=None) -> Seq:
    """[value at difficulty 0, value at difficulty 1] (or the two ends of a uniform draw), any order."""
    item = Num(lo)
    return Seq(item, 2, what=f"[a, b], two {item.plural}")


class Linspace(Rule):
    """[lo, hi, n]: numpy.linspace(lo, hi, n), two numbers and an integer n >= ``min_n`` (whether lo < hi matters
    is for the code that reads it: an inverted co-design grid has a message of its own)."""

    def __init__(self, min_n: int = 1):
        self.min_n = min_n
        self.what = f"[low, high, n]: two numbers and an integer n >= {min_n}"

    def check(self, key, v):
        ok = (not isinstance(v, (str, bytes)) and isinstance(v, Sequence) and len(v) == 3
              and _is_number(v[0]) and _is_number(v[1]) and _is_int(v[2]) and v[2] >= self.min_n)
        if not ok:
            raise UserError(f"{key} must be {self.what}, got {v!r}")


class Either(Rule):
    """A value of any of ``rules``."""

    def __init__(self, *rules: Rule):
        self.rules = rules
        self.what = " or ".join(r.what for r in rules)

    def check(self, key, v):
        for r in self.rules:
            try:
                r.check(key, v)
                return
            except UserError:
                pass
        raise UserError(f"{key} must be {self.what}, got {v!r}")


PATH = Free("a path (or null for the job's default)")
NAME = Free("a name, not a number")
OVERRIDES = Free("an override block: its keys are checked once merged into the config they override")
XI = Free("ξ values: envs.morphology.validate_xi checks them (against morphology.bounds)")
UNIT = Num(0, 1)
SEED = Int(0, 2**32 - 1)  # numpy's seed range
TIMEOUT = Opt(Pos(), "no limit")

RULES: dict[str, Rule] = {
    # ---- every job (conf/job_defaults.yaml)
    "seed": SEED,
    "torch_threads": Opt(Int(1), "torch's default"),
    "warp.compile_notice_s": Num(0),
    "checkpoint": PATH,
    "run_dir": PATH,
    "out_dir": PATH,
    # ---- morphology
    "morphology.xi_range": Range(0, lo_open=True),
    "morphology.bounds": Free("envs.morphology.validate_bounds checks it (inside the template's physical limits)"),
    "morphology.xi": XI,
    "morphology.eta.*": Num(),  # polynomial coefficients of η(ξ), any sign
    # ---- sim
    "sim.dt": Pos(),
    "sim.substeps": Int(1),
    "sim.kp": Num(0),
    "sim.kd": Num(0),
    "sim.armature": Num(0),
    "sim.friction": Pos(),
    "sim.terrain_friction": Pos(),
    "sim.contact_ke": Pos(),
    "sim.contact_kd": Pos(),
    "sim.rigid_gap": Num(0),
    "sim.hfield_block": Opt(Seq(Pos(), 2), "one heightfield"),
    "sim.safety_plane_depth": Pos(),
    "sim.spawn_clearance": Num(0),
    "sim.iterations": Int(1),
    "sim.ls_iterations": Int(1),
    "sim.tolerance": Num(0),
    "sim.ccd_iterations": Int(1),
    "sim.nconmax": Int(1),
    "sim.njmax": Int(1),
    # ---- env
    "env.num_envs": Int(1),
    "env.episode_length_s": Pos(),
    "env.action_scale": Pos(),
    "env.clip_actions": Pos(),
    "env.spawn.height_margin": Num(0),
    "env.spawn.yaw_range": Num(0),
    "env.terrain.num_rows": Int(1),
    "env.terrain.num_cols": Int(1),
    "env.terrain.tile_length": Pos(),
    "env.terrain.tile_width": Pos(),
    "env.terrain.resolution": Pos(),
    "env.terrain.vertical_resolution": Pos(),
    "env.terrain.border": Num(0),
    "env.terrain.start_platform": Num(0),
    "env.terrain.end_margin": Num(0),
    "env.terrain.spawn_x": Num(0),
    "env.terrain.num_obstacles": Int(1),
    "env.terrain.lateral_offset": Num(0),
    "env.terrain.roughness": Range(0),
    "env.terrain.edge_threshold": Pos(),
    "env.terrain.edge_width": Num(0),
    "env.terrain.seed": SEED,
    "env.terrain.box_apron": Seq(Num(0), 2),
    "env.terrain.box_roughness.amplitude": Range(0),
    "env.terrain.box_roughness.piece": Range(0, lo_open=True),
    "env.scan.x": Linspace(),
    "env.scan.y": Linspace(),
    "env.scan.offset": Num(),
    "env.scan.clip": Pos(),
    "env.goals.reach_threshold": Pos(),
    "env.commands.v_cmd": Range(0),
    "env.curriculum.max_init_level": Int(0),
    "env.curriculum.promote": Num(0),
    "env.curriculum.demote": Num(0),
    "env.curriculum.change_column": UNIT,
    "env.parked.seconds": Pos(),
    "env.parked.min_progress": Num(0),
    "env.termination.max_roll": Pos(),
    "env.termination.max_pitch": Pos(),
    "env.termination.min_base_z": Num(),
    "env.termination.min_height_above_terrain": Num(),
    "env.termination.max_base_speed": Pos(),
    "env.observations.history_len": Int(1),
    "env.observations.contact_threshold": Num(0),
    "env.observations.scales.*": Num(),
    "env.rewards.clearance_above_level": Int(0),
    "env.rewards.stumble_ratio": Num(0),
    "env.rewards.collision_threshold": Num(0),
    "env.rewards.obstacle_tile_scale": Free("null (every term on every tile) or a block of per-term multipliers"),
    "env.rewards.obstacle_tile_scale.*": Num(),
    "env.rewards.scales.*": Num(),  # reward weights: the sign is the recipe's
    # ---- task
    "task.v_cmd": Opt(Range(0), "env.commands.v_cmd"),
    "task.terrain.proportions.*": Num(0),
    "task.terrain.params.*.*": Either(Num(0), Ends(0)),
    "task.course.*.*": Either(Num(0), Ends(0)),   # merged over task.terrain.params for evaluations
    # ---- dr
    "dr.physical.friction": Range(0),
    "dr.physical.added_mass": Range(),
    "dr.physical.com_offset": Range(),
    "dr.physical.motor_strength": Range(0),
    "dr.push.interval_s": Pos(),
    "dr.push.max_vel": Num(0),
    "dr.grid.*": Linspace(),
    # ---- algo
    "algo.gamma": Num(0, 1, lo_open=True),
    "algo.gamma_reg": Num(0, 1, lo_open=True),
    "algo.lam": UNIT,
    "algo.learning_rate": Pos(),
    "algo.desired_kl": Pos(),
    "algo.clip_param": Pos(),
    "algo.entropy_coef": Num(0),
    "algo.value_loss_coef": Num(0),
    "algo.num_learning_epochs": Int(1),
    "algo.num_mini_batches": Int(1),
    "algo.max_grad_norm": Pos(),
    "algo.value_reg_coef": Num(0),
    "algo.n_policy_iterations": Int(1),
    "algo.aux_epochs": Int(1),
    "algo.aux_num_mini_batches": Opt(Int(1), "the policy phase's mini-batch size"),
    "algo.clone_coef": Num(0),
    "algo.aux_learning_rate": Opt(Pos(), "algo.learning_rate"),
    "algo.actor.hidden_dims": Seq(Int(1), None),
    "algo.critic.hidden_dims": Seq(Int(1), None),
    "algo.actor.distribution_cfg.init_std": Pos(),
    # ---- runner
    "runner.num_steps_per_env": Int(1),
    "runner.max_iterations": Int(0),  # a training job needs >= 1 (validate_job_config)
    "runner.save_interval": Int(0),
    "runner.progress_s": Num(0),
    "runner.torch_compile_mode": Free("null or a torch.compile mode name"),
    # ---- evaluate, diagnose, play
    "evaluate.max_steps": Opt(Int(1), "the episode length + 1"),
    "evaluate.progress_s": Num(0),
    "evaluate.out_json": PATH,
    "diagnose.level": Int(0),
    "diagnose.types": Free("null or a list of tile type names"),
    "diagnose.out_json": PATH,
    "play.xi": XI,
    "play.tile_type": NAME,
    "play.level": Int(0),
    "play.seconds": Pos(),
    "play.fps": Int(1),
    "play.width": Int(16),
    "play.height": Int(16),
    "play.spacing": Num(0),
    "play.camera.distance": Pos(),
    "play.camera.azimuth": Num(),
    "play.camera.elevation": Num(),
    "play.camera.smooth": Num(0, 1, hi_open=True),
    "play.snapshot_every_s": Pos(),
    "play.snapshot_columns": Int(1),
    "play.gif_width": Int(16),
    "play.colour_offset": Int(0),
    "play.label": Free("text written on the pictures"),
    "play.web_fps": Int(1),
    "play.serve_port": Int(0, 65535),
    # ---- codesign
    "codesign.n_trials": Int(1),
    "codesign.n_init": Int(1),
    "codesign.q": Int(1),
    "codesign.workers": Int(1),
    "codesign.candidate_timeout_s": TIMEOUT,
    "codesign.max_consecutive_failures": Int(0),
    "codesign.limits": Range(0, lo_open=True),
    "codesign.bo.min_noise_rel": Num(0),
    "codesign.bo.num_restarts": Int(1),
    "codesign.bo.raw_samples": Int(1),
    "codesign.bo.mc_samples": Int(1),
    "codesign.finetune": OVERRIDES,
    "codesign.evaluate": OVERRIDES,
    "codesign.dispatcher.timeout_min": Pos(),
    "codesign.dispatcher.gpus": Opt(Seq(Int(0), None), "every GPU torch sees"),
    "codesign.dispatcher.gpus_per_job": Int(0),
    "codesign.dispatcher.results_timeout_s": Num(0),
    "codesign.dispatcher.poll_s": Pos(),
    "codesign.dispatcher.slurm.time_min": Opt(Pos(), "dispatcher.timeout_min"),
    "codesign.dispatcher.slurm.gpus_per_job": Int(0),
    "codesign.dispatcher.slurm.cpus_per_task": Int(1),
    "codesign.dispatcher.slurm.mem_gb": Opt(Pos(), "the cluster's default"),
    "codesign.dispatcher.slurm.*": Free("an sbatch option: a name, or null to leave it out"),
    "codesign.demo.finetune_iterations": Int(1),
    "codesign.demo.num_envs": Int(1),
    # ---- heatmap
    "heatmap.grid": Linspace(),
    "heatmap.limits": Range(0, lo_open=True),
    "heatmap.candidate_timeout_s": TIMEOUT,
    "heatmap.workers": Int(1),
    "heatmap.max_consecutive_failures": Int(0),
    "heatmap.title": Free("null or the plot's title"),
    "heatmap.finetune_overrides": OVERRIDES,
    # ---- offline
    "offline.grid": Linspace(),
    "offline.morphologies": XI,
    "offline.expert_iterations": Int(0),
    "offline.collect_steps": Int(1),
    "offline.train_steps": Int(1),
    "offline.save_every": Int(1),
    "offline.target_return_quantile": UNIT,
    "offline.td3bc.hidden": Seq(Int(1), None),
    "offline.td3bc.actor_lr": Pos(),
    "offline.td3bc.critic_lr": Pos(),
    "offline.td3bc.batch_size": Int(1),
    "offline.td3bc.discount": UNIT,
    "offline.td3bc.tau": UNIT,
    "offline.td3bc.policy_noise": Num(0),
    "offline.td3bc.noise_clip": Num(0),
    "offline.td3bc.policy_freq": Int(1),
    "offline.td3bc.alpha": Num(0),
    "offline.td3bc.max_action": Pos(),
    "offline.dt.context": Int(1),
    "offline.dt.embed_dim": Int(1),
    "offline.dt.layers": Int(1),
    "offline.dt.heads": Int(1),
    "offline.dt.dropout": Num(0, 1, hi_open=True),
    "offline.dt.lr": Pos(),
    "offline.dt.weight_decay": Num(0),
    "offline.dt.warmup_steps": Int(0),
    "offline.dt.batch_size": Int(1),
    "offline.dt.max_timestep": Int(1),
    "offline.dt.rtg_scale": Pos(),
    "offline.dt.max_action": Pos(),
    # ---- experiments (conf/experiments/<name>.yaml, each composed as its own node)
    "experiments.ablate.parked_weight": Num(0),
    "experiments.ablate.window": Int(1),
    "experiments.ablate.select_after_s": Num(0),
    "experiments.ablate.poll_s": Pos(),
    "experiments.curves.last_k": Int(1),
    "experiments.curves.smooth": Int(1),
    "experiments.curves.converge_frac": Num(0, 1, lo_open=True),
    "experiments.curves.converge_window": Int(1),
    "experiments.checkpoint_returns.robots": Int(1),
    "experiments.checkpoint_returns.converge_se": Num(0, None, lo_open=True),
    "experiments.dr_comparison.num_morphologies": Int(1),
    "experiments.dr_comparison.xi_seed": SEED,
    "experiments.dr_comparison.robots_per_xi": Opt(Int(2), "one evaluation per ξ"),
    "experiments.dr_comparison.alpha": Num(0, 1, lo_open=True, hi_open=True),
    "experiments.jump_ladder.default_xi": XI,
    "experiments.jump_ladder.attempts": Int(1),
    "experiments.jump_ladder.threshold": UNIT,
    "experiments.jump_ladder.min_attempts": Int(1),
    "experiments.jump_ladder.value_decimals": Int(0, 12),
    "experiments.tab3.xi_decimals": Int(0, 12),
    "experiments.levels.window": Int(1),
    "experiments.levels.at": Seq(Int(1), None),
}

# (key a, key b, the check on their values, what it requires): both keys present and valid, else skipped
CROSS = [
    ("codesign.n_init", "codesign.n_trials", lambda a, b: a <= b,
     "codesign.n_init ({a}) must not exceed codesign.n_trials ({b}): the Sobol points are part of the trials"),
    ("env.curriculum.demote", "env.curriculum.promote", lambda a, b: a <= b,
     "env.curriculum.demote ({a}) must not exceed env.curriculum.promote ({b})"),
    ("experiments.jump_ladder.min_attempts", "experiments.jump_ladder.attempts", lambda a, b: a <= b,
     "experiments.jump_ladder.min_attempts ({a}) must not exceed experiments.jump_ladder.attempts ({b})"),
]


def rule_for(key: str) -> Rule | None:
    """The first RULES entry whose pattern matches ``key`` (``*``: one key level), or None."""
    if key in RULES:
        return RULES[key]
    parts = key.split(".")
    for pattern, rule in RULES.items():
        pp = pattern.split(".")
        if len(pp) == len(parts) and all(fnmatch.fnmatchcase(k, p) for k, p in zip(parts, pp)):
            return rule
    return None


def leaves(node, prefix: str = ""):
    """(dotted key, value) of every leaf of a plain container; a list is a leaf, an empty mapping too."""
    if isinstance(node, Mapping) and node:
        for k, v in node.items():
            yield from leaves(v, f"{prefix}.{k}" if prefix else str(k))
    else:
        yield prefix, node


def covered(key: str) -> Rule | None:
    """The rule of ``key``: its own, or a Free one of a block it sits in (an override block's keys)."""
    rule = rule_for(key)
    head = key
    while rule is None and "." in head:
        head = head.rsplit(".", 1)[0]
        parent = rule_for(head)
        rule = parent if isinstance(parent, Free) else None
    return rule


def check_config(plain: Mapping, prefix: str = "") -> None:
    """Check every leaf of ``plain`` (a resolved config as plain containers; ``prefix``: where it sits, e.g.
    "experiments.ablate") that a rule covers, then the cross-key checks. Raises UserError naming the key."""
    values = {}
    for key, v in leaves(plain, prefix):
        rule = covered(key)
        if rule is not None:
            rule.check(key, v)
            values[key] = v
    for a, b, ok, msg in CROSS:
        if a in values and b in values and _is_number(values[a]) and _is_number(values[b]):
            if not ok(values[a], values[b]):
                raise UserError(msg.format(a=values[a], b=values[b]))

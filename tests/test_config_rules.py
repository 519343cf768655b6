"""Every numeric config key has a rule (parkour.config_rules), or a stated reason to be free: this walks every
composed config (each job, each option of each group, the experiments' settings) and fails on a numeric or null
key that no rule covers, on a rule that matches no key, and on a default that breaks its own rule. Then every
covered number is replaced by a word and must be refused with its key named. Pure config work: seconds on CPU."""

from __future__ import annotations

import copy
import fnmatch
import re

import pytest
from omegaconf import OmegaConf

from envs.config import CONF_DIR, compose
from envs.errors import UserError
from parkour.config_rules import RULES, Free, check_config, covered, leaves, rule_for

JOBS = ["pretrain", "finetune", "evaluate", "diagnose", "play", "codesign", "heatmap", "offline"]


def _group_options() -> list[str]:
    """group=option for every option file of every group of conf/ (experiment=smoke among them)."""
    out = []
    for d in sorted(p for p in CONF_DIR.iterdir() if p.is_dir() and p.name != "experiments"):
        for f in sorted(d.rglob("*.yaml")):
            option = f.relative_to(d).with_suffix("").as_posix()
            if d.name == "algo" and option == "ppo_base":
                continue  # included by the algo options, not selectable (its name is ???)
            group = d.name if "/" not in option else f"{d.name}/{option.rsplit('/', 1)[0]}"
            out.append(f"{group}={option.rsplit('/', 1)[-1]}")
    return out


def _composed() -> list[tuple[str, dict]]:
    configs = []
    for job in JOBS:
        for extra in ([], ["experiment=smoke"]):
            configs.append((f"{job} {extra}", compose(job, extra)))
    for option in _group_options():
        job = "codesign" if option.startswith("codesign=") else "pretrain"
        configs.append((f"{job} {option}", compose(job, [option])))
    plain = [(name, OmegaConf.to_container(cfg, resolve=True)) for name, cfg in configs]
    for f in sorted((CONF_DIR / "experiments").glob("*.yaml")):
        node = OmegaConf.to_container(compose(f"experiments/{f.stem}"), resolve=True)
        plain.append((f"experiments/{f.stem}", {"experiments": {f.stem: node}}))
    return plain


@pytest.fixture(scope="module")
def configs():
    return _composed()


def _is_numeric(v) -> bool:
    number = lambda x: isinstance(x, (int, float)) and not isinstance(x, bool)  # noqa: E731
    if isinstance(v, list):
        return any(number(x) or (isinstance(x, list) and any(number(y) for y in x)) for x in v)
    return v is None or number(v)


def test_the_walk_covers_every_group_option(configs):
    names = " ".join(n for n, _ in configs)
    for option in ("algo=ppg", "dr=temporal", "env/rewards=paper", "task=high_jump", "codesign=demo",
                   "experiment=smoke", "experiments/jump_ladder"):
        assert option in names, option


def test_every_numeric_or_null_key_has_a_rule_or_a_reason_to_be_free(configs):
    missing = sorted({key for _, plain in configs for key, v in leaves(plain) if _is_numeric(v) and covered(key) is None})
    assert not missing, f"numeric config keys without a rule in parkour.config_rules.RULES: {missing}"


def test_every_rule_matches_a_key_and_every_free_one_says_why(configs):
    keys = {key for _, plain in configs for key, _ in leaves(plain)}
    inner = {k.rsplit(".", i)[0] for k in keys for i in range(1, k.count(".") + 1)}
    stale = [p for p in RULES if not any(_matches(p, k) for k in keys | inner)]
    assert not stale, f"rules that match no key of any composed config: {stale}"
    assert all(len(r.reason) > 10 for r in RULES.values() if isinstance(r, Free))


def _matches(pattern: str, key: str) -> bool:
    pp, kk = pattern.split("."), key.split(".")
    return len(pp) == len(kk) and all(fnmatch.fnmatchcase(k, p) for k, p in zip(kk, pp))


def test_every_default_obeys_its_rule(configs):
    for name, plain in configs:
        check_config(plain)  # raises UserError naming the key


def test_a_word_for_any_covered_number_is_refused_with_the_key_named(configs):
    refused = set()
    for _, plain in configs:
        for key, v in list(leaves(plain)):
            rule = covered(key)
            if key in refused or rule is None or isinstance(rule, Free) or v is None or not _is_numeric(v):
                continue
            bad = copy.deepcopy(plain)
            *path, last = key.split(".")
            node = bad
            for k in path:
                node = node[k]
            node[last] = "five"
            with pytest.raises(UserError, match=re.escape(key) + " must be"):
                check_config(bad)
            refused.add(key)
    assert len(refused) > 200  # every numeric key, once


@pytest.mark.parametrize("key,value,ok", [
    ("env.commands.v_cmd", [0.8, 0.3], False),          # a range's low end above its high end
    ("env.commands.v_cmd", [0.3, 0.8], True),
    ("env.scan.x", [-0.45, 1.2, 0], False),             # linspace with no point
    ("env.scan.x", [-0.45, 1.2, 12.5], False),
    ("task.terrain.params.gap.width", [1.2, 0.05], True),  # values at difficulty 0 and 1: any order
    ("algo.gamma_reg", 0.0, False),
    ("algo.gamma_reg", 1.0, True),
    ("algo.actor.hidden_dims", [512, 0], False),
    ("torch_threads", None, True),
    ("torch_threads", 0, False),
    ("env.num_envs", True, False),                      # a bool is no count
    ("env.episode_length_s", float("nan"), False),
])
def test_rules_accept_and_refuse(key, value, ok):
    rule = rule_for(key)
    if ok:
        rule.check(key, value)
    else:
        with pytest.raises(UserError, match=key):
            rule.check(key, value)


def test_cross_key_rules():
    check_config({"codesign": {"n_init": 5, "n_trials": 5}})
    with pytest.raises(UserError, match="codesign.n_init .* codesign.n_trials"):
        check_config({"codesign": {"n_init": 6, "n_trials": 5}})


@pytest.mark.parametrize("override,hint", [
    ("env.num_env=4", "Did you mean env.num_envs?"),
    ("env.terain.num_rows=2", "Did you mean env.terrain.num_rows?"),
    ("seeed=2", "Did you mean seed?"),
    ("algo=nromal", "Did you mean algo=normal?"),
])
def test_a_misspelt_key_or_option_gets_the_closest_one(override, hint):
    with pytest.raises(UserError) as e:
        compose("pretrain", [override])
    assert hint in str(e.value) and len(str(e.value).splitlines()) == 1


def test_no_hint_when_nothing_is_close():
    with pytest.raises(UserError) as e:
        compose("pretrain", ["qqq_zzz=1"])
    assert "Did you mean" not in str(e.value) and "qqq_zzz" in str(e.value)

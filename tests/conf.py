"""Config files for tests, composed as the jobs compose them (envs.config.compose: a file's own defaults list
applied)."""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from envs.config import compose


def group(path: str, overrides=()) -> DictConfig:
    """conf/<path>.yaml (e.g. "env/default") with its defaults list, as the node a job sees (cfg.env); overrides
    relative to its group ("rewards=paper"). Unlocked: tests merge new keys into it."""
    prefix = "/".join(path.split("/")[:-1])
    cfg = compose(path, [f"{prefix}/{o}" if prefix else o for o in overrides])
    OmegaConf.set_struct(cfg, False)
    return cfg


def fast_bo(num_restarts: int, raw_samples: int, mc_samples: int) -> dict:
    """conf/codesign/default.yaml's GP settings with fewer restarts and samples (fast BO tests)."""
    return {**OmegaConf.to_container(group("codesign/default").bo), "num_restarts": num_restarts,
            "raw_samples": raw_samples, "mc_samples": mc_samples}


def loop_settings(**kw):
    """The co-design loop's settings for a loop test: one candidate at a time, never stopped by a failure streak,
    no retries, unless the test says otherwise (n_trials, n_init and seed it always says)."""
    from codesign.loop import LoopSettings  # BoTorch (~3 s): only the loop tests import it

    return LoopSettings(**{"q": 1, "workers": 1, "max_consecutive_failures": 0, "retry_failed": False, **kw})

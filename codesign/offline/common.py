"""Pieces both offline learners (td3bc.py, dt.py) build on."""

from __future__ import annotations

from dataclasses import fields

import torch
from torch import nn


class StrictConfig:
    """Mixin for a learner's config dataclass: ``from_dict`` builds it from a (Hydra) mapping, refusing unknown keys
    (a typo would otherwise be silently ignored) and turning a list into a tuple of the default's element type where
    the field's default is a tuple (``hidden: [512, 256]`` from YAML)."""

    @classmethod
    def from_dict(cls, d):
        names = {f.name: f for f in fields(cls)}
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise ValueError(f"unknown {cls.__name__} keys {unknown}; valid keys are {sorted(names)}")
        d = dict(d)
        for k, v in d.items():
            default = names[k].default
            if isinstance(default, tuple) and default:
                d[k] = tuple(type(default[0])(x) for x in v)
        return cls(**d)


class StateNormalizer(nn.Module):
    """(s - mean) / std with the statistics as buffers, so a saved policy module needs nothing else."""

    def __init__(self, mean: torch.Tensor, std: torch.Tensor):
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32).clone())
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32).clone())

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        return (s - self.mean) / self.std

"""The heatmap's grid of morphologies (paper Fig. 6): axis values from heatmap.grid = [lo, hi, n], ξ of a cell."""

from __future__ import annotations

import numpy as np

from codesign.space import SearchSpace
from envs.errors import UserError


def grid_values(spec, limits) -> np.ndarray:
    try:
        lo, hi, n = float(spec[0]), float(spec[1]), int(spec[2])
    except (TypeError, ValueError, IndexError):
        raise UserError(f"heatmap.grid must be [low, high, n], got {spec!r}") from None
    if n < 2:
        raise UserError(f"heatmap.grid needs n >= 2 cells per axis, got {n}")
    SearchSpace.from_bounds([lo, hi], limits)  # same bound checks as the co-design
    return np.linspace(lo, hi, n)


def cell_xi(front: float, hind: float) -> list[float]:
    return [float(front), float(front), float(hind), float(hind)]

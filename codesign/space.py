"""The co-design search space: ξ ∈ [lo, hi]⁴, and its map to the unit cube the GP works in.

The GP's kernel lengthscale priors assume inputs in [0, 1]^d, so every ξ is normalized before it reaches BoTorch
and mapped back before it reaches the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.errors import UserError
from envs.morphology import XI_NAMES, validate_bounds, validate_xi


@dataclass(frozen=True)
class SearchSpace:
    lo: float
    hi: float
    names: tuple = XI_NAMES

    @classmethod
    def from_bounds(cls, bounds, limits) -> "SearchSpace":
        """Bounds must be valid for the template *and* inside the range the generalist was pre-trained on
        (``limits``: codesign.limits, morphology.xi_range by default): outside it the ξ-conditioned policy would be
        extrapolating."""
        lo, hi = validate_bounds(bounds)
        llo, lhi = (float(v) for v in limits)
        if lo < llo - 1e-9 or hi > lhi + 1e-9:
            raise UserError(
                f"co-design bounds [{lo:g}, {hi:g}] lie outside the template limits [{llo:g}, {lhi:g}] "
                "the generalist is pre-trained on"
            )
        return cls(lo, hi)

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def bounds(self) -> list[float]:
        return [self.lo, self.hi]

    def to_unit(self, xi) -> np.ndarray:
        return (np.asarray(xi, dtype=np.float64) - self.lo) / (self.hi - self.lo)

    def from_unit(self, u) -> np.ndarray:
        """Unit-cube point(s) to ξ, clipped so float round-off never leaves the bounds."""
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        return self.lo + u * (self.hi - self.lo)

    def validate(self, xi) -> np.ndarray:
        return validate_xi(xi, self.bounds)

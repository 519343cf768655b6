"""BoTorch pieces of the morphology search (paper Sec. II-D): Sobol initial design, GP fit, qLogNEI proposal.

Everything lives in the unit cube [0, 1]^d (see codesign.space). Only BoTorch's own model and acquisition function
are used: SingleTaskGP with a Standardize outcome transform, fitted by fit_gpytorch_mll, and
qLogNoisyExpectedImprovement optimized by optimize_acqf.
"""

from __future__ import annotations

import warnings

import numpy as np
import torch
from botorch.acquisition.logei import qLogNoisyExpectedImprovement
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.models.transforms.outcome import Standardize
from botorch.optim import optimize_acqf
from botorch.sampling import SobolQMCNormalSampler
from gpytorch.mlls import ExactMarginalLogLikelihood
from torch.quasirandom import SobolEngine

DTYPE = torch.float64  # BoTorch's recommendation: GP linear algebra in float32 is fragile


def sobol_points(n: int, dim: int, seed: int) -> np.ndarray:
    """First n points of a scrambled Sobol sequence; deterministic in seed, so a resumed run draws the same design."""
    eng = SobolEngine(dimension=dim, scramble=True, seed=int(seed))
    return eng.draw(n, dtype=DTYPE).numpy()


def observation_noise(y: np.ndarray, stderr: np.ndarray | None, cfg) -> np.ndarray | None:
    """Per-trial noise variance for the GP, or None to let the GP infer one homoscedastic noise.

    The fitness is a Monte-Carlo mean over episodes, so its squared standard error is the natural observation noise.
    If any trial lacks one (e.g. a user-injected fitness), the model falls back to inferring the noise. A floor
    relative to the spread of y keeps the fixed-noise GP from being asked to interpolate exactly (ill-conditioned
    when two trials are close).
    """
    if str(cfg["noise"]) != "observed" or stderr is None:
        return None
    stderr = np.asarray(stderr, dtype=np.float64)
    if stderr.shape != y.shape or not np.all(np.isfinite(stderr)):
        return None
    spread = float(np.std(y)) if len(y) > 1 else 1.0
    floor = (float(cfg["min_noise_rel"]) * max(spread, 1e-9)) ** 2
    return np.maximum(stderr**2, floor)


def fit_model(x: np.ndarray, y: np.ndarray, yvar: np.ndarray | None) -> SingleTaskGP:
    X = torch.as_tensor(x, dtype=DTYPE)
    Y = torch.as_tensor(y, dtype=DTYPE).reshape(-1, 1)
    Yvar = None if yvar is None else torch.as_tensor(yvar, dtype=DTYPE).reshape(-1, 1)
    model = SingleTaskGP(X, Y, train_Yvar=Yvar, outcome_transform=Standardize(m=1))
    mll = ExactMarginalLogLikelihood(model.likelihood, model)
    with warnings.catch_warnings():
        # Few, noisy points make the optimizer warn about convergence routinely; the fit is still usable.
        warnings.simplefilter("ignore")
        fit_gpytorch_mll(mll)
    return model


def propose(x: np.ndarray, y: np.ndarray, stderr: np.ndarray | None, q: int, cfg, seed: int,
            pending: np.ndarray | None = None) -> np.ndarray:
    """q new unit-cube candidates maximizing qLogNEI given the finished trials (x, y[, stderr]).

    ``pending`` are points already chosen but not yet evaluated; qLogNEI treats them as part of the batch so the new
    candidates do not duplicate them.
    """
    torch.manual_seed(int(seed))  # optimize_acqf's raw samples / restarts: same record -> same proposal
    model = fit_model(x, y, observation_noise(y, stderr, cfg))
    X = torch.as_tensor(x, dtype=DTYPE)
    sampler = SobolQMCNormalSampler(sample_shape=torch.Size([int(cfg["mc_samples"])]), seed=int(seed))
    X_pending = None if pending is None or len(pending) == 0 else torch.as_tensor(pending, dtype=DTYPE)
    acq = qLogNoisyExpectedImprovement(model=model, X_baseline=X, sampler=sampler, X_pending=X_pending,
                                       prune_baseline=True)
    d = x.shape[1]
    bounds = torch.stack([torch.zeros(d, dtype=DTYPE), torch.ones(d, dtype=DTYPE)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cand, _ = optimize_acqf(acq, bounds=bounds, q=int(q), num_restarts=int(cfg["num_restarts"]),
                                raw_samples=int(cfg["raw_samples"]),
                                sequential=bool(cfg["sequential"]))
    return cand.detach().cpu().numpy().reshape(int(q), d)


def posterior_mean(x_train, y_train, stderr, x_query, cfg) -> tuple[np.ndarray, np.ndarray]:
    """GP posterior mean and std at x_query (unit cube), in the units of y; used by the report."""
    model = fit_model(x_train, y_train, observation_noise(y_train, stderr, cfg))
    with torch.no_grad():
        post = model.posterior(torch.as_tensor(x_query, dtype=DTYPE))
    return post.mean.squeeze(-1).numpy(), post.variance.clamp_min(0).sqrt().squeeze(-1).numpy()

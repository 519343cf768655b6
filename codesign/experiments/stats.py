"""Pure statistics of the Section III experiments (numpy / scipy only, no simulator): tested on synthetic inputs."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats as sps

from parkour.runlog import moving_average


def _finite(x) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).ravel()
    return a[np.isfinite(a)]


def mean_stderr(x) -> tuple[float, float]:
    """Mean and standard error of the mean (sample std, ddof=1) of the finite values; SE is 0 for one value."""
    a = _finite(x)
    if a.size == 0:
        return math.nan, math.nan
    se = float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else 0.0
    return float(a.mean()), se


def welch_t(a, b) -> tuple[float, float]:
    """Welch's two-sample t-test (unequal variances): (t statistic, two-sided p-value); nan when undefined."""
    a, b = _finite(a), _finite(b)
    if a.size < 2 or b.size < 2:
        return math.nan, math.nan
    r = sps.ttest_ind(a, b, equal_var=False)
    return float(r.statistic), float(r.pvalue)


def paired_t(a, b) -> tuple[float, float]:
    """Paired t-test over the same morphologies (a[i], b[i] evaluated on the same ξ_i): rows where either is
    non-finite are dropped. nan when undefined (fewer than 2 pairs, or identical samples)."""
    a, b = np.asarray(a, dtype=np.float64).ravel(), np.asarray(b, dtype=np.float64).ravel()
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 2 or np.all(a[ok] == b[ok]):
        return math.nan, math.nan
    r = sps.ttest_rel(a[ok], b[ok])
    return float(r.statistic), float(r.pvalue)


# ---------------------------------------------------------------------------------------------------------- curves
def last_k_mean(values, k: int) -> float:
    """Mean of the last k finite values (all of them if fewer)."""
    a = _finite(values)
    if a.size == 0:
        return math.nan
    return float(a[-int(k):].mean())


def pct_gap(a: float, ref: float) -> float:
    """Signed relative difference of a to the reference, in % of |ref| (paper Fig. 5: fine-tune vs standard)."""
    if not np.isfinite(a) or not np.isfinite(ref) or ref == 0:
        return math.nan
    return float(100.0 * (a - ref) / abs(ref))


def convergence_iteration(its, values, final: float, frac: float, window: int):
    """First iteration at which the trailing moving average reaches frac of the way from the curve's first
    (smoothed) value to ``final``: the "starts converging at iteration N" of Fig. 5. None if never."""
    its = np.asarray(its)
    v = moving_average(values, window)
    if v.size == 0 or not np.isfinite(final):
        return None
    start = v[0]
    target = start + frac * (final - start)
    hit = v >= target if final >= start else v <= target
    i = int(np.argmax(hit)) if hit.any() else None
    return None if i is None else int(its[i])


# ----------------------------------------------------------------------------------------------------- jump ladder
def ladder_rates(values: np.ndarray, cleared: np.ndarray, fell: np.ndarray, timeout_is_failure: bool = False,
                 decimals: int = 3, parked: np.ndarray | None = None) -> list[dict]:
    """Success rate per obstacle value of a ladder of obstacles: every obstacle an episode meets is one attempt.

    values (E, K): the obstacle values (gap width / platform height) of each episode's tile, in the order the robot
    meets them (increasing x); 0 or non-finite = no obstacle of the kind evaluated.  cleared (E,): how many of them
    the episode got past (the env's obstacles_cleared: obstacles are passed in order, so these are the first
    ``cleared``).  fell (E,): the episode ended in a fall (else a time-out or all goals reached).

    Each obstacle is an attempt of its own, also when its value repeats in the tile (terrain widths are whole grid
    cells, so a ladder holds each width more than once).  For each distinct value v (rounded to ``decimals``):
      tiles     episodes whose tile holds v
      reached   obstacles of value v really attempted: the episode got past everything before it and then either
                cleared it, or fell (or, with timeout_is_failure, timed out) before clearing it
      cleared   obstacles of value v got past
      rate      cleared / reached       (success per attempt at v)
      rate_tile episodes past every copy of v / tiles  (success from the start of the tile: includes the easier
                obstacles before)
      fell, parked, timed_out  the failed attempts at v by how the episode ended: a fall, a time-out standing in
                front of it (``parked`` (E,), the env's parked flag; None: counted as timed_out), another time-out
                (the last two count in ``reached`` only with timeout_is_failure)
    Returns one dict per value, increasing.
    """
    vals = np.round(np.asarray(values, dtype=np.float64), decimals)
    cl = np.asarray(cleared).astype(np.int64).ravel()
    fl = np.asarray(fell).astype(bool).ravel()
    E, K = vals.shape
    pk = np.zeros(E, bool) if parked is None else np.asarray(parked).astype(bool).ravel()
    if cl.shape != (E,) or fl.shape != (E,) or pk.shape != (E,):
        raise ValueError(f"cleared, fell and parked must have shape ({E},), got {cl.shape}, {fl.shape}, {pk.shape}")
    rows = {}
    for e in range(E):
        last = {}                                          # value -> index of its last copy in this tile
        for k in range(K):
            v = vals[e, k]
            if not np.isfinite(v) or v <= 0:
                continue
            last[float(v)] = k
            r = rows.setdefault(float(v), {"value": float(v), "tiles": 0, "reached": 0, "cleared": 0,
                                           "tiles_cleared": 0, "fell": 0, "parked": 0, "timed_out": 0})
            if cl[e] >= k + 1:                             # got past this obstacle
                r["cleared"] += 1
                r["reached"] += 1
            elif cl[e] == k:                               # stopped at it
                r["fell" if fl[e] else "parked" if pk[e] else "timed_out"] += 1
                r["reached"] += int(fl[e] or timeout_is_failure)
        for v, k in last.items():
            rows[v]["tiles"] += 1
            rows[v]["tiles_cleared"] += int(cl[e] >= k + 1)
    out = []
    for v in sorted(rows):
        r = rows[v]
        r["rate"] = r["cleared"] / r["reached"] if r["reached"] else math.nan
        r["rate_tile"] = r.pop("tiles_cleared") / r["tiles"] if r["tiles"] else math.nan
        out.append(r)
    return out


def best_cleared(rows: list[dict], threshold: float, min_attempts: int, key: str = "rate") -> float:
    """The largest value whose success rate (``key``) is >= threshold with >= min_attempts attempts; 0 if none."""
    n_key = "reached" if key == "rate" else "tiles"
    ok = [r["value"] for r in rows if r[n_key] >= min_attempts and np.isfinite(r[key]) and r[key] >= threshold]
    return float(max(ok)) if ok else 0.0

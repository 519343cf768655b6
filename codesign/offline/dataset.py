"""Recorded rollouts as an offline-RL dataset: uniform transitions (TD3-BC) and episode segments (Decision Transformer).

A shard is what one rollout of N robots for T policy steps leaves behind (see ``SHARD_SPEC``). The learner's state is
``cat(obs, ξ)`` so that the policy is conditioned on the design. Shards stay as recorded (obs in float16, no
flattening; ``merge_shards`` puts shards of one length side by side once): every sample is gathered by index,
because datasets may be several GB on the GPU.
"""

from __future__ import annotations

import torch

from parkour.fileio import atomic_torch_save

XI_DIM = 4
# key -> (dtype, ndim); all [T, N, ...] except xi [N, XI_DIM].
SHARD_SPEC = {
    "obs": (torch.float16, 3), "actions": (torch.float32, 3), "rewards": (torch.float32, 2),
    "dones": (torch.bool, 2), "timeouts": (torch.bool, 2), "ep_step": (torch.int32, 2), "xi": (torch.float32, 2),
}


def validate_shard(shard, where: str = "shard") -> None:
    """Raise ValueError unless ``shard`` has exactly the keys, dtypes and mutually consistent shapes of SHARD_SPEC."""
    if not isinstance(shard, dict):
        raise ValueError(f"{where}: expected a dict of tensors, got {type(shard).__name__}")
    missing, extra = set(SHARD_SPEC) - set(shard), set(shard) - set(SHARD_SPEC)
    if missing or extra:
        raise ValueError(f"{where}: missing keys {sorted(missing)}, unexpected keys {sorted(extra)}")
    for k, (dtype, ndim) in SHARD_SPEC.items():
        v = shard[k]
        if not isinstance(v, torch.Tensor) or v.dtype != dtype or v.dim() != ndim:
            got = f"{v.dtype} with {v.dim()} dims" if isinstance(v, torch.Tensor) else type(v).__name__
            raise ValueError(f"{where}: '{k}' must be a {dtype} tensor with {ndim} dims, got {got}")
    T, N = shard["obs"].shape[:2]
    if T < 1 or N < 1:
        raise ValueError(f"{where}: empty recording (T={T}, N={N})")
    for k in ("actions", "rewards", "dones", "timeouts", "ep_step"):
        if tuple(shard[k].shape[:2]) != (T, N):
            raise ValueError(f"{where}: '{k}' has shape {tuple(shard[k].shape)}, expected [T={T}, N={N}, ...]")
    if tuple(shard["xi"].shape) != (N, XI_DIM):
        raise ValueError(f"{where}: 'xi' has shape {tuple(shard['xi'].shape)}, expected [N={N}, {XI_DIM}]")
    for k in ("obs", "actions", "rewards", "xi"):  # float16 obs overflow to inf is a real failure mode
        if not torch.isfinite(shard[k]).all():
            raise ValueError(f"{where}: '{k}' contains inf or nan")
    if (shard["timeouts"] & ~shard["dones"]).any():
        raise ValueError(f"{where}: a time-out that is not a done")
    ep, d = shard["ep_step"], shard["dones"]
    if (ep < 0).any() or (ep[1:] != torch.where(d[:-1], 0, ep[:-1] + 1)).any():
        raise ValueError(f"{where}: 'ep_step' must count up by one and restart at 0 after each done")


def save_shard(shard: dict, path) -> None:
    """Atomic (a temporary file, then a rename): a run killed mid-write leaves no half shard that resume would skip."""
    validate_shard(shard, str(path))
    atomic_torch_save({k: v.detach().cpu() for k, v in shard.items()}, path)


def merge_shards(shards: list[dict]) -> list[dict]:
    """Shards of equal length T side by side as one (robot columns concatenated): sampling then gathers from one
    tensor per key instead of one per morphology (a host sync each on the GPU). Shards of other lengths stay apart."""
    if len(shards) < 2 or len({sh["obs"].shape[0] for sh in shards}) != 1:
        return list(shards)
    return [{k: torch.cat([sh[k] for sh in shards], dim=0 if k == "xi" else 1) for k in SHARD_SPEC}]


def load_shard(path) -> dict:
    shard = torch.load(path, map_location="cpu", weights_only=True)
    validate_shard(shard, str(path))
    return shard


def returns_to_go(rewards: torch.Tensor, dones: torch.Tensor) -> torch.Tensor:
    """Undiscounted reward sum from t to the end of t's episode (or of the recording); a loop over T, vectorized in N."""
    rtg = torch.empty_like(rewards)
    acc = torch.zeros_like(rewards[0])
    for t in range(rewards.shape[0] - 1, -1, -1):
        acc = rewards[t] + acc.masked_fill(dones[t], 0.0)
        rtg[t] = acc
    return rtg


class OfflineDataset:
    """Shards on ``device`` plus per-shard return-to-go and the flat indices of usable TD transitions."""

    def __init__(self, shards, device="cpu"):
        if not shards:
            raise ValueError("OfflineDataset needs at least one shard")
        self.device = torch.device(device)
        self.shards = []
        for i, sh in enumerate(shards):
            validate_shard(sh, f"shard {i}")
            d = {k: v.to(self.device) for k, v in sh.items()}
            if (d["obs"].shape[2], d["actions"].shape[2]) != (shards[0]["obs"].shape[2], shards[0]["actions"].shape[2]):
                raise ValueError(f"shard {i}: obs/action dims differ from shard 0")
            d["rtg"] = returns_to_go(d["rewards"], d["dones"])
            # A time-out's obs[t+1] is the next episode's first obs and t = T-1 has no successor: both are unusable.
            usable = ~d["timeouts"]
            usable[-1] = False
            d["valid"] = usable.flatten().nonzero().squeeze(1).to(torch.int32)
            self.shards.append(d)
        self.state_dim = self.shards[0]["obs"].shape[2] + XI_DIM
        self.action_dim = self.shards[0]["actions"].shape[2]
        self.num_transitions = sum(len(d["valid"]) for d in self.shards)  # usable TD transitions
        self.num_steps = sum(d["rewards"].numel() for d in self.shards)  # every recorded step (DT segment ends)
        if self.num_transitions == 0:
            raise ValueError("no usable transitions (every step is a time-out or the last one)")

    def _state(self, sh, t, n):
        return torch.cat([sh["obs"][t, n].float(), sh["xi"][n]], dim=-1)

    def _draw(self, counts, batch_size, generator):
        """Uniform indices over the union of per-shard index ranges of sizes ``counts``: (shard, batch rows, local)."""
        offsets = torch.tensor([0, *counts], device=self.device).cumsum(0)
        gen_dev = generator.device if generator is not None else self.device
        idx = torch.randint(int(offsets[-1]), (batch_size,), generator=generator, device=gen_dev).to(self.device)
        which = torch.searchsorted(offsets[1:], idx, right=True)
        for k, sh in enumerate(self.shards):
            rows = (which == k).nonzero().squeeze(1)
            if rows.numel():
                yield sh, rows, idx[rows] - offsets[k]

    def transitions(self, batch_size: int, generator=None) -> dict:
        """s, a [B, ·]; r, not_done [B, 1]; s2 is meaningless where not_done = 0 (a terminal state)."""
        B, S, A = batch_size, self.state_dim, self.action_dim
        out = {k: torch.empty(B, w, device=self.device) for k, w in (("s", S), ("a", A), ("r", 1), ("s2", S), ("not_done", 1))}
        for sh, rows, local in self._draw([len(d["valid"]) for d in self.shards], B, generator):
            flat = sh["valid"][local].long()
            N = sh["rewards"].shape[1]
            t, n = flat // N, flat % N
            out["s"][rows] = self._state(sh, t, n)
            out["s2"][rows] = self._state(sh, t + 1, n)
            out["a"][rows] = sh["actions"][t, n]
            out["r"][rows] = sh["rewards"][t, n, None]
            out["not_done"][rows] = (~sh["dones"][t, n, None]).float()
        return out

    def segments(self, batch_size: int, K: int, generator=None) -> dict:
        """Windows of up to K steps of one episode ending at a uniformly drawn step, left-padded with zeros."""
        B, S, A = batch_size, self.state_dim, self.action_dim
        dev = self.device
        out = {"s": torch.zeros(B, K, S, device=dev), "a": torch.zeros(B, K, A, device=dev),
               "rtg": torch.zeros(B, K, 1, device=dev), "t": torch.zeros(B, K, dtype=torch.long, device=dev),
               "mask": torch.zeros(B, K, dtype=torch.bool, device=dev)}
        offs = torch.arange(K, device=dev) - (K - 1)
        for sh, rows, local in self._draw([d["rewards"].numel() for d in self.shards], B, generator):
            N = sh["rewards"].shape[1]
            t_end, n = local // N, local % N
            tw = t_end[:, None] + offs
            inside = tw >= 0
            tw = tw.clamp(min=0)
            nw = n[:, None].expand_as(tw)
            # Position j is in the end step's episode iff no done occurs at positions j..K-2.
            d = sh["dones"][tw, nw] & inside
            d[:, -1] = False
            m = inside & (d.flip(1).cumsum(1).flip(1) == 0)
            out["mask"][rows] = m
            out["s"][rows] = self._state(sh, tw, nw) * m[..., None]
            out["a"][rows] = sh["actions"][tw, nw] * m[..., None]
            out["rtg"][rows] = (sh["rtg"][tw, nw] * m)[..., None]
            out["t"][rows] = sh["ep_step"][tw, nw].long() * m
        return out

    def state_stats(self, chunk_elems: int = 1 << 24):
        """Mean and std (>= 1e-3) of cat(obs, ξ) over every recorded step, accumulated in float64 chunk by chunk."""
        s1 = torch.zeros(self.state_dim, dtype=torch.float64, device=self.device)
        s2 = torch.zeros_like(s1)
        so = self.state_dim - XI_DIM
        for sh in self.shards:
            obs, xi = sh["obs"], sh["xi"].double()
            T, N = obs.shape[:2]
            step = max(1, chunk_elems // max(1, N * so))
            for i in range(0, T, step):
                o = obs[i:i + step].double()
                s1[:so] += o.sum((0, 1))
                s2[:so] += (o * o).sum((0, 1))
            s1[so:] += T * xi.sum(0)
            s2[so:] += T * (xi * xi).sum(0)
        mean = s1 / self.num_steps
        std = (s2 / self.num_steps - mean * mean).clamp(min=0).sqrt().clamp(min=1e-3)
        return mean.float(), std.float()

    def episode_returns(self) -> torch.Tensor:
        """Returns of episodes whose start and end both lie in the recording (time-outs count as ends)."""
        out = []
        for sh in self.shards:
            dones = sh["dones"]
            start = torch.zeros_like(dones)
            start[0] = sh["ep_step"][0] == 0
            start[1:] = dones[:-1]
            ends_later = dones.flip(0).int().cummax(0).values.flip(0).bool()
            out.append(sh["rtg"][start & ends_later])
        return torch.cat(out)

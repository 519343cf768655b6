"""A Decision Transformer (Chen et al. 2021) over design-conditioned states cat(obs, ξ): the EAT baseline's learner.

Tokens are interleaved (R̂_1, s_1, a_1, ..., R̂_K, s_K, a_K), each plus an embedding of its episode timestep (the only
position signal, as in the paper), and a causal transformer predicts a_k from the s_k token. Short histories are
left-padded; padded tokens are hidden from every real token (and attend only to themselves, so that no attention
row is fully masked and the encoder never produces NaN).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from torch import nn

from codesign.offline.common import StateNormalizer, StrictConfig


@dataclass
class DTConfig(StrictConfig):
    context: int = 20
    embed_dim: int = 128
    layers: int = 3
    heads: int = 1
    dropout: float = 0.1
    lr: float = 1e-4
    weight_decay: float = 1e-4
    warmup_steps: int = 1000
    batch_size: int = 64
    max_timestep: int = 1024
    rtg_scale: float = 1.0
    max_action: float = 1.0


class DecisionTransformer(nn.Module):
    def __init__(self, state_dim: int, action_dim: int, cfg: DTConfig | None = None, state_mean=None, state_std=None):
        super().__init__()
        self.cfg = cfg = cfg or DTConfig()
        self.state_dim, self.action_dim = state_dim, action_dim
        D = cfg.embed_dim
        self.norm = StateNormalizer(torch.zeros(state_dim) if state_mean is None else state_mean,
                                    torch.ones(state_dim) if state_std is None else state_std)
        self.embed_time = nn.Embedding(cfg.max_timestep, D)
        self.embed_rtg = nn.Linear(1, D)
        self.embed_state = nn.Linear(state_dim, D)
        self.embed_action = nn.Linear(action_dim, D)
        self.embed_ln = nn.LayerNorm(D)
        layer = nn.TransformerEncoderLayer(D, cfg.heads, 4 * D, cfg.dropout, activation="gelu",
                                           batch_first=True, norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, cfg.layers, norm=nn.LayerNorm(D), enable_nested_tensor=False)
        self.head = nn.Linear(D, action_dim)

    def _attention_mask(self, mask: torch.Tensor) -> torch.Tensor:
        """[B·heads, 3K, 3K] bool, True = blocked: causal, padded keys hidden, every token sees itself."""
        L = 3 * mask.shape[1]
        eye = torch.eye(L, dtype=torch.bool, device=mask.device)
        causal = torch.ones(L, L, dtype=torch.bool, device=mask.device).triu(1)
        blocked = (causal | ~mask.repeat_interleave(3, dim=1)[:, None, :]) & ~eye
        return blocked.repeat_interleave(self.cfg.heads, dim=0)

    def forward(self, states, actions, rtg, timesteps, mask) -> torch.Tensor:
        """states [B,K,S], actions [B,K,A], rtg [B,K,1], timesteps [B,K] long, mask [B,K] bool -> actions [B,K,A]."""
        B, K, _ = states.shape
        time = self.embed_time(timesteps.long().clamp(0, self.cfg.max_timestep - 1))
        tokens = torch.stack([self.embed_rtg(rtg / self.cfg.rtg_scale) + time,
                              self.embed_state(self.norm(states)) + time,
                              self.embed_action(actions) + time], dim=2).reshape(B, 3 * K, -1)
        h = self.encoder(self.embed_ln(tokens), mask=self._attention_mask(mask.bool()))
        return torch.tanh(self.head(h.reshape(B, K, 3, -1)[:, :, 1])) * self.cfg.max_action


class DTTrainer:
    """AdamW with a linear learning-rate warm-up and grad-norm clipping at 0.25, as in the DT paper's gym setup."""

    def __init__(self, model: DecisionTransformer, cfg: DTConfig | None = None, device="cpu"):
        self.cfg = cfg = cfg or model.cfg
        self.device = torch.device(device)
        self.model = model.to(self.device)
        self.opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        warmup = max(1, cfg.warmup_steps)
        self.sched = torch.optim.lr_scheduler.LambdaLR(self.opt, lambda step: min(1.0, (step + 1) / warmup))
        self.step = 0

    def loss(self, batch: dict) -> torch.Tensor:
        """Action MSE averaged over unmasked positions and action dims."""
        b = {k: v.to(self.device) for k, v in batch.items()}
        pred = self.model(b["s"], b["a"], b["rtg"], b["t"], b["mask"])
        m = b["mask"][..., None].float()
        return ((pred - b["a"]) ** 2 * m).sum() / (m.sum() * pred.shape[-1]).clamp(min=1.0)

    def update(self, batch: dict) -> dict:
        """One step; the loss is a detached 0-dim tensor (float() it when logging)."""
        self.model.train()
        loss = self.loss(batch)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.model.parameters(), 0.25)
        self.opt.step()
        self.sched.step()
        self.step += 1
        return {"loss": loss.detach()}

    def state_dict(self) -> dict:
        return {"model": self.model.state_dict(), "opt": self.opt.state_dict(), "sched": self.sched.state_dict(),
                "step": self.step}

    def load_state_dict(self, sd: dict) -> None:
        self.model.load_state_dict(sd["model"])
        self.opt.load_state_dict(copy.deepcopy(sd["opt"]))  # torch keeps optimizer state tensors by reference
        self.sched.load_state_dict(sd["sched"])
        self.step = int(sd["step"])


class DTPolicy:
    """Batched, stateful DT inference for N parallel robots: per-env rolling windows of the last K steps.

    Call ``act(state)`` then ``observe(rewards, dones)`` once per policy step. Each env's return-to-go starts at
    ``target_return`` (a float or one per env) and is decremented by the rewards it receives.

    Each step re-encodes the whole window (3K tokens) rather than caching keys and values: once the window is full,
    the oldest step drops out and every remaining token's hidden state changes (each attended to it), so a KV cache
    would not give the model the inputs it was trained on.
    """

    def __init__(self, model: DecisionTransformer, num_envs: int, target_return, device="cpu"):
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        N, K = num_envs, model.cfg.context
        f32 = dict(dtype=torch.float32, device=self.device)
        self.target = torch.as_tensor(target_return, **f32).expand(N).clone()
        self.states = torch.zeros(N, K, model.state_dim, **f32)
        self.actions = torch.zeros(N, K, model.action_dim, **f32)
        self.rtg = torch.zeros(N, K, 1, **f32)
        self.timesteps = torch.zeros(N, K, dtype=torch.long, device=self.device)
        self.mask = torch.zeros(N, K, dtype=torch.bool, device=self.device)
        self.cur_rtg = self.target.clone()
        self.cur_t = torch.zeros(N, dtype=torch.long, device=self.device)

    def _buffers(self):
        return self.states, self.actions, self.rtg, self.timesteps, self.mask

    @torch.no_grad()
    def act(self, state: torch.Tensor) -> torch.Tensor:
        """state [N, S] (raw cat(obs, ξ)) -> action [N, A]."""
        for buf in self._buffers():
            buf.copy_(buf.roll(-1, dims=1))
        self.states[:, -1] = state.to(self.device, torch.float32)
        self.actions[:, -1] = 0.0  # not yet known; the causal mask keeps it from the prediction anyway
        self.rtg[:, -1, 0] = self.cur_rtg
        self.timesteps[:, -1] = self.cur_t
        self.mask[:, -1] = True
        action = self.model(self.states, self.actions, self.rtg, self.timesteps, self.mask)[:, -1]
        self.actions[:, -1] = action
        return action

    @torch.no_grad()
    def observe(self, rewards: torch.Tensor, dones: torch.Tensor) -> None:
        """Consume the step's rewards; envs that are done start a new episode with empty windows."""
        d = dones.to(self.device).bool()
        self.cur_rtg = torch.where(d, self.target, self.cur_rtg - rewards.to(self.device, torch.float32))
        self.cur_t = torch.where(d, 0, self.cur_t + 1)
        for buf in self._buffers():
            buf.masked_fill_(d.view(-1, *[1] * (buf.dim() - 1)), 0)

    def reset(self) -> None:
        self.observe(torch.zeros_like(self.cur_rtg), torch.ones_like(self.mask[:, 0]))

"""rsl-rl PPO's mini-batch update without host syncs, replayed as one CUDA graph per mini-batch.

Why: at 6144 robots x 24 steps, ``PPO.update`` (5 epochs x 4 mini-batches of 36 864 samples) is launch-bound. Each
mini-batch is a few hundred small kernels, and it waits on the host four times: the adaptive-KL branch and three
``.item()`` of the losses. That made 0.187 s of a 0.455 s iteration on an H100 (docs/performance.md).

What: the same mini-batch step as rsl-rl 6.1's ``PPO.update``, with the same losses and the same permutation (one
``randperm`` reused by every epoch). The adaptive learning-rate rule and the gradient clipping are also the same, and
the actor and critic are rsl-rl's own modules: their forward, log-prob, entropy and KL. Two things differ:
  - the learning rate is a device tensor that fused Adam reads, so the adaptive rule runs on the device;
  - the losses are summed on the device and read once at the end.
With no host sync left, the step is captured once as a CUDA graph. Each mini-batch then costs one index copy and one
graph replay.

Used by ``CudaGraphs`` (parkour.algorithms.cuda_graphs) when ``cuda_graph_update`` is on and the device is CUDA. The
configurations it does not cover fall back to ``PPO.update``: recurrent models, RND, symmetry, multi-GPU, mixed
precision, subclasses with their own update hooks, and uneven mini-batches. tests/test_graphed_update.py runs the
step eagerly on the CPU and checks it against ``PPO.update``, parameter for parameter, and also checks that its
checkpoints load into stock rsl-rl.
"""

from __future__ import annotations

import warnings
from contextlib import contextmanager, nullcontext

import torch
from torch import nn
from torch.distributions import Normal

from envs.cuda_graphs import capture, side_stream


@contextmanager
def graph_safe_sampling(model):
    """Within the body, ``model``'s Gaussian samples as ``Normal.rsample`` does, ``loc + scale * eps`` with eps from
    ``normal_()``, instead of ``torch.normal(loc, scale)``, whose check that every std is >= 0 syncs with the host
    (``.item()``) and so cannot be captured in a CUDA graph (torch 2.11). The same kernel draws eps from the same
    generator, so the samples are the same, bit for bit on the CPU (tests/test_graphed_update.py). Other
    distributions sample as rsl-rl does."""
    dist = getattr(model, "distribution", None)
    if dist is None:
        yield
        return
    stock = dist.sample

    def sample():
        d = dist._distribution
        if not isinstance(d, Normal):
            return stock()
        with torch.no_grad():
            return d.rsample()

    dist.sample = sample
    try:
        yield
    finally:
        del dist.sample  # the instance attribute: back to the class's method


def unsupported_reason(alg) -> str | None:
    """Why ``alg`` must use rsl-rl's own update, or None when the graphed step covers its configuration."""
    st = alg.storage
    batch = st.num_envs * st.num_transitions_per_env
    checks = (
        (alg.actor.is_recurrent or alg.critic.is_recurrent, "recurrent models"),
        (alg.rnd is not None, "RND"),
        (alg.symmetry is not None, "symmetry augmentation"),
        (alg.is_multi_gpu, "multi-GPU gradient reduction"),
        (alg.use_mixed_precision, "mixed precision"),
        (not getattr(alg, "graphable_update", False), f"{type(alg).__name__} hooks into the update"),
        (batch % alg.num_mini_batches != 0, f"{batch} samples do not split into {alg.num_mini_batches} mini-batches"),
    )
    return next((why for bad, why in checks if bad), None)


class GraphedUpdate:
    """Owns ``alg.optimizer``: fused Adam over the same parameters, whose learning rate is the device tensor ``lr``.

    ``capture=False`` runs the step eagerly (the CPU, and the tests). With ``capture=True`` the first update runs
    eagerly on a side stream, which warms up the kernels and creates the optimizer state; the next one captures the
    step and replays it. Loading a checkpoint or reallocating the rollout storage drops the graph, which is then
    captured again.
    """

    def __init__(self, alg, capture: bool) -> None:
        self.alg = alg
        self.capture = bool(capture)
        self.device = torch.device(alg.device)
        params = [p for group in alg.optimizer.param_groups for p in group["params"]]
        self.lr = torch.tensor(float(alg.learning_rate), dtype=torch.float32, device=self.device)
        alg.optimizer = torch.optim.Adam(params, lr=self.lr, fused=True, capturable=self.device.type == "cuda")
        self._actor_params = list(alg.actor.parameters())
        self._critic_params = list(alg.critic.parameters())
        self._graph: torch.cuda.CUDAGraph | None = None
        self._warm = False
        self._signature = None
        self._sums = torch.zeros(3, device=self.device)  # value, surrogate, entropy losses
        self._adv = self._idx = None

    # ---------------------------------------------------------------------------------------------------------------
    def update(self) -> tuple[dict[str, float], dict[str, float]]:
        """One PPO update, the same as ``PPO.update``: losses and stats in its format, and the storage cleared."""
        alg, st = self.alg, self.alg.storage
        batch = st.num_envs * st.num_transitions_per_env
        mb = batch // alg.num_mini_batches
        self._bind(st, mb)
        self._adv.copy_(st.advantages.flatten(0, 1))  # compute_returns allocates the advantages anew
        self._sums.zero_()
        self.lr.fill_(float(alg.learning_rate))
        perm = torch.randperm(batch, requires_grad=False, device=self.device)  # rsl-rl: one permutation, all epochs
        warm_up = self.capture and not self._warm
        with side_stream(self.device) if warm_up else nullcontext():
            for _ in range(alg.num_learning_epochs):
                for i in range(alg.num_mini_batches):
                    self._idx.copy_(perm[i * mb:(i + 1) * mb])
                    self._run_step()
        self._warm = self._warm or warm_up
        # rsl-rl's closing part of the update: normalizers, mean losses, stats, storage.clear()
        obs = st.observations.flatten(0, 1)
        alg.actor.update_normalization(obs)
        alg.critic.update_normalization(obs)
        value, surrogate, entropy = (self._sums / (alg.num_learning_epochs * alg.num_mini_batches)).tolist()
        alg.learning_rate = float(self.lr.item())
        stats = {"Optimizer/learning_rate": alg.learning_rate,
                 "Model/mean_policy_std": alg.actor.output_std.mean().item()}
        st.clear()
        return {"value": value, "surrogate": surrogate, "entropy": entropy}, stats

    def invalidate(self) -> None:
        """Drop the captured graph (after a load replaced the optimizer state); the next update captures anew."""
        self._graph = None
        self._warm = False

    # ---------------------------------------------------------------------------------------------------------------
    def _bind(self, st, mb: int) -> None:
        """Flat views of the rollout storage that the step reads, and the static index and advantage buffers. A
        different storage (other tensors) drops the graph."""
        src = {"obs": st.observations.flatten(0, 1), "actions": st.actions.flatten(0, 1),
               "values": st.values.flatten(0, 1), "returns": st.returns.flatten(0, 1),
               "old_logp": st.actions_log_prob.flatten(0, 1),
               "old_params": tuple(p.flatten(0, 1) for p in st.distribution_params)}
        leaves = [*src["obs"].values(), src["actions"], src["values"], src["returns"], src["old_logp"],
                  *src["old_params"]]
        signature = tuple((t.data_ptr(), tuple(t.shape)) for t in leaves) + (mb,)
        if signature != self._signature:
            self._signature, self._src = signature, src
            self._adv = torch.zeros_like(src["values"])
            self._idx = torch.zeros(mb, dtype=torch.long, device=self.device)
            self.invalidate()

    def _run_step(self) -> None:
        if not self.capture or not self._warm:
            self.alg.optimizer.zero_grad(set_to_none=True)
            self._step()
            return
        if self._graph is None:
            self._capture_step()
            if self._graph is None:  # capture failed: this mini-batch, and the rest, eagerly
                self.alg.optimizer.zero_grad(set_to_none=True)
                self._step()
                return
        self._graph.replay()

    def _capture_step(self) -> None:
        # Capture records without running; the gradients it allocates stay the graph's, written by every replay.
        self.alg.optimizer.zero_grad(set_to_none=True)
        graph = torch.cuda.CUDAGraph()
        with graph_safe_sampling(self.alg.actor):
            err = capture(graph, self._step, self.device)
        if err is not None:  # keep training, eagerly, but say so
            warnings.warn(f"CUDA graph capture of the PPO update failed ({err}); running the same step eagerly")
            self.capture = False
            return
        self._graph = graph

    def _step(self) -> None:
        """One mini-batch of rsl-rl's PPO.update (feedforward, no RND / symmetry / AMP), without host syncs."""
        alg, src, idx = self.alg, self._src, self._idx
        obs = src["obs"][idx]
        actions, old_values, returns = src["actions"][idx], src["values"][idx], src["returns"][idx]
        old_logp, advantages = src["old_logp"][idx], self._adv[idx]
        old_params = tuple(p[idx] for p in src["old_params"])
        if alg.normalize_advantage_per_mini_batch:
            with torch.no_grad():
                advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

        alg.actor(obs, stochastic_output=True)
        log_prob = alg.actor.get_output_log_prob(actions)
        values = alg.critic(obs)
        params = alg.actor.output_distribution_params
        entropy = alg.actor.output_entropy

        if alg.desired_kl is not None and alg.schedule == "adaptive":
            with torch.no_grad():
                kl = torch.mean(alg.actor.get_kl_divergence(old_params, params))
                lr, d = self.lr, alg.desired_kl
                down = (lr / 1.5).clamp(min=1e-5)
                up = (lr * 1.5).clamp(max=1e-2)
                lr.copy_(torch.where(kl > d * 2.0, down, torch.where((kl < d / 2.0) & (kl > 0.0), up, lr)))

        ratio = torch.exp(log_prob - old_logp.squeeze(-1))
        surrogate = -advantages.squeeze(-1) * ratio
        surrogate_clipped = -advantages.squeeze(-1) * torch.clamp(ratio, 1.0 - alg.clip_param, 1.0 + alg.clip_param)
        surrogate_loss = torch.max(surrogate, surrogate_clipped).mean()
        if alg.use_clipped_value_loss:
            value_clipped = old_values + (values - old_values).clamp(-alg.clip_param, alg.clip_param)
            value_loss = torch.max((values - returns).pow(2), (value_clipped - returns).pow(2)).mean()
        else:
            value_loss = (returns - values).pow(2).mean()
        entropy_loss = -entropy.mean()
        loss = surrogate_loss + alg.value_loss_coef * value_loss + alg.entropy_coef * entropy_loss

        loss.backward()
        nn.utils.clip_grad_norm_(self._actor_params, alg.max_grad_norm)
        nn.utils.clip_grad_norm_(self._critic_params, alg.max_grad_norm)
        alg.optimizer.step()
        self._sums.add_(torch.stack([value_loss, surrogate_loss, entropy_loss]).detach())

    # ---------------------------------------------------------------------------------------------------------------
    def portable_state(self, state: dict) -> dict:
        """The optimizer state dict as rsl-rl's stock Adam would save it: a float learning rate, no fused/capturable
        flags. Without this a checkpoint would carry a device tensor as lr and capturable=True, which breaks
        stock rsl-rl, and the CPU, on load."""
        groups = [{**g, "lr": float(g["lr"]), "fused": None, "capturable": False} for g in state["param_groups"]]
        return {**state, "param_groups": groups}

    def after_load(self) -> None:
        """Re-install the tensor learning rate and device-side step counters after ``optimizer.load_state_dict``
        (which takes the checkpoint's flags), and drop the graph: the optimizer state tensors are new."""
        opt = self.alg.optimizer
        self.lr.fill_(float(opt.param_groups[0]["lr"]))
        for g in opt.param_groups:
            g.update(lr=self.lr, fused=True, capturable=self.device.type == "cuda", foreach=None)
        for state in opt.state.values():
            if "step" in state:
                state["step"] = state["step"].to(device=self.device, dtype=torch.float32)
        self.alg.learning_rate = float(self.lr.item())
        self.invalidate()


"""CUDA graphs for rsl-rl PPO algorithms, applied by composition rather than built into them.

``with_cuda_graphs(Algorithm)`` is ``Algorithm`` with :class:`CudaGraphs` placed between it and rsl-rl's ``PPO`` in
the method resolution order: the algorithm's own ``act`` / ``update`` / ``save`` / ``load`` (e.g. GammaRegPPO's, the
paper's algorithm) run first and their ``super()`` calls reach CudaGraphs, which replays rsl-rl's policy step
(parkour.algorithms.graphed_act) and mini-batch update (parkour.algorithms.graphed_update) as CUDA graphs on a CUDA
device, and falls back to rsl-rl's own elsewhere. parkour.train_cfg picks the composed class when
``algo.cuda_graph_update`` or ``algo.cuda_graph_act`` is on; the twins of this project's algorithms are importable
here under their own names (``parkour.algorithms.cuda_graphs:GammaRegPPO``).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from rsl_rl.algorithms import PPO
from rsl_rl.utils import resolve_callable

import parkour.algorithms as algorithms
from parkour.algorithms.graphed_act import GraphedAct
from parkour.algorithms.graphed_update import GraphedUpdate, unsupported_reason

FLAGS = ("cuda_graph_update", "cuda_graph_act")  # the config switches CudaGraphs takes


class CudaGraphs(PPO):
    """``cuda_graph_update=True`` runs the update as graphed_update's CUDA graph on a CUDA device (the same step as
    rsl-rl's, without host syncs); elsewhere, or for a configuration it does not cover, rsl-rl's.
    ``cuda_graph_act=True`` replays rsl-rl's ``act`` as a CUDA graph in the rollout (graphed_act)."""

    # Algorithms that hook into rsl-rl's update (forward hooks, extra phases) set this False: the graphed step does
    # not run their hooks.
    graphable_update = True

    def __init__(self, *args, cuda_graph_update: bool = False, cuda_graph_act: bool = False, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._graphed: GraphedUpdate | None = None
        on_cuda = torch.device(self.device).type == "cuda"
        feedforward = not (self.actor.is_recurrent or self.critic.is_recurrent)
        self._graphed_act = GraphedAct(self) if cuda_graph_act and on_cuda and feedforward else None
        if cuda_graph_update and on_cuda:
            why = unsupported_reason(self)
            if why is None:
                self._graphed = GraphedUpdate(self, capture=True)
            else:
                print(f"[{type(self).__name__}] cuda_graph_update: using rsl-rl's update ({why})", flush=True)

    def act(self, obs: TensorDict) -> torch.Tensor:
        if self._graphed_act is not None:
            return self._graphed_act.act(obs)
        return super().act(obs)

    def update(self) -> tuple[dict[str, float], dict[str, float]]:
        return self._graphed.update() if self._graphed is not None else super().update()

    def save(self) -> dict:
        saved = super().save()
        if self._graphed is not None:  # checkpoints stay loadable by stock rsl-rl and on the CPU
            saved["optimizer_state_dict"] = self._graphed.portable_state(saved["optimizer_state_dict"])
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        resumed = super().load(loaded_dict, load_cfg, strict)
        if self._graphed is not None:
            self._graphed.after_load()
        return resumed


def with_cuda_graphs(cls: type) -> type:
    """``cls`` (a subclass of rsl-rl's PPO) composed with CudaGraphs, registered in this module so that rsl-rl
    resolves it by the name class_name_with_cuda_graphs returns. The same class for the same ``cls``."""
    if issubclass(cls, CudaGraphs):
        return cls
    own = cls.__module__.startswith("parkour.algorithms")
    name = cls.__name__ if own else f"{cls.__module__.replace('.', '_')}__{cls.__name__}"
    twin = globals().get(name)
    if not (isinstance(twin, type) and issubclass(twin, cls) and issubclass(twin, CudaGraphs)):
        twin = type(name, (cls, CudaGraphs), {"__module__": __name__, "__qualname__": name,
                                             "__doc__": f"{cls.__name__} with CUDA graphs (CudaGraphs)."})
        globals()[name] = twin
    return twin


def class_name_with_cuda_graphs(class_name: str) -> str:
    """"module:Class" of an rsl-rl algorithm -> the "module:Class" of its composition with CudaGraphs."""
    return f"{__name__}:{with_cuda_graphs(resolve_callable(class_name)).__name__}"


# The twins of this project's algorithms, importable by name (class_name_with_cuda_graphs gives these).
GammaRegPPO = with_cuda_graphs(algorithms.GammaRegPPO)
ARegPPO = with_cuda_graphs(algorithms.ARegPPO)
PPGPPO = with_cuda_graphs(algorithms.PPGPPO)

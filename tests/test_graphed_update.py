"""The graphed PPO update (parkour/algorithms/graphed_update.py) is rsl-rl's PPO.update: the same parameters, losses
and adaptive learning rate after training; checkpoints that stock rsl-rl loads; a resume that continues alike.

On the CPU the step runs eagerly (capture=False), the same code the CUDA graph records. ``compare(device, capture)``
is also what the GPU check runs with capture=True.
"""

from __future__ import annotations

import pytest
import torch

from envs.cuda_graphs import capture
from parkour.algorithms import GammaRegPPO
from parkour.algorithms.cuda_graphs import CudaGraphs
from parkour.algorithms.graphed_update import GraphedUpdate, graph_safe_sampling, unsupported_reason
from parkour.train_cfg import build_train_cfg
from tests.algo_helpers import algo_cfg, make_runner, params


def _runner(device="cpu", graphed=False, capture=False, seed=5, **algo_overrides):
    # desired_kl this small makes the adaptive rule lower the learning rate within the first update
    cfg = algo_cfg("dreg", **{"gamma_reg": 0.95, "desired_kl": 1e-4, "cuda_graph_update": False, "cuda_graph_act": False,
                                 **algo_overrides})
    if graphed:  # composed with CudaGraphs, its graphed step installed by hand (on the CPU too: eagerly)
        cfg["algo"]["class_name"] = "parkour.algorithms.cuda_graphs:GammaRegPPO"
    runner = make_runner(**cfg, seed=seed, num_envs=16, device=device)
    if graphed:
        assert isinstance(runner.alg, CudaGraphs) and isinstance(runner.alg, GammaRegPPO)
        runner.alg._graphed = GraphedUpdate(runner.alg, capture=capture)
    return runner


def _learn(runner, iters, seed=11):
    torch.manual_seed(seed)
    runner.learn(iters)
    return params(runner.alg.actor), params(runner.alg.critic)


def _close(a, b, tol):
    for k in a:
        assert torch.allclose(a[k], b[k], rtol=tol, atol=tol), (k, (a[k] - b[k]).abs().max().item())


def compare(device="cpu", capture=False, iters=3, tol=2e-5):
    """Train a stock and a graphed runner from the same seed; assert the same parameters and learning rate."""
    stock, graphed = _runner(device), _runner(device, graphed=True, capture=capture)
    lr0 = stock.alg.learning_rate
    s, g = _learn(stock, iters), _learn(graphed, iters)
    assert stock.alg.learning_rate != lr0  # the adaptive rule acted, so the comparison covers it
    assert abs(graphed.alg.learning_rate - stock.alg.learning_rate) <= 1e-6 * stock.alg.learning_rate
    for x, y in zip(s, g):
        _close(x, y, tol)
    return stock, graphed


def test_graphed_step_trains_as_rsl_rl_update():
    init = params(_runner().alg.actor)
    stock, _ = compare()
    # the comparison is not trivially met: training moved the parameters by far more than its tolerance
    moved = max((params(stock.alg.actor)[k] - init[k]).abs().max().item() for k in init)
    assert moved > 1e-3


def test_losses_match_rsl_rl():
    stock, graphed = _runner(), _runner(graphed=True)
    for r in (stock, graphed):
        torch.manual_seed(3)
        r.alg.train_mode()
        obs = r.env.get_observations()
        with torch.inference_mode():
            for _ in range(r.cfg["num_steps_per_env"]):
                obs, rew, dones, extras = r.env.step(r.alg.act(obs))
                r.alg.process_env_step(obs, rew, dones, extras)
            r.alg.compute_returns(obs)
    torch.manual_seed(4)
    ls, ss = stock.alg.update()
    torch.manual_seed(4)
    lg, sg = graphed.alg.update()
    for k in ("value", "surrogate", "entropy"):
        assert abs(ls[k] - lg[k]) <= 1e-5 * max(1.0, abs(ls[k])), k
    assert abs(ss["Model/mean_policy_std"] - sg["Model/mean_policy_std"]) < 1e-6


def test_checkpoint_loads_into_stock_rsl_rl_and_resumes_alike(tmp_path):
    graphed = _runner(graphed=True)
    _learn(graphed, 2)
    path = tmp_path / "model_2.pt"
    graphed.save(str(path))
    saved = torch.load(path, weights_only=False)["optimizer_state_dict"]["param_groups"][0]
    assert isinstance(saved["lr"], float) and not saved["capturable"] and not saved["fused"]
    stock, again = _runner(seed=9), _runner(graphed=True, seed=9)
    stock.load(str(path))
    again.load(str(path))
    assert torch.is_tensor(again.alg.optimizer.param_groups[0]["lr"])
    assert again.alg.learning_rate == stock.alg.learning_rate
    s, g = _learn(stock, 2, seed=21), _learn(again, 2, seed=21)
    for x, y in zip(s, g):
        _close(x, y, 2e-5)


def test_unsupported_configurations_fall_back():
    assert unsupported_reason(_runner(graphed=True).alg) is None
    assert "mini-batches" in unsupported_reason(_runner(graphed=True, num_mini_batches=7).alg)
    areg = make_runner(**algo_cfg("areg"), num_envs=16)
    assert "ARegPPO" in unsupported_reason(areg.alg)
    # cuda_graph_update on the CPU leaves rsl-rl's update in place
    assert _runner(cuda_graph_update=True).alg._graphed is None


def test_cuda_graphs_are_composed_with_the_algorithm_only_when_switched_on():
    plain = _runner().alg
    assert type(plain) is GammaRegPPO and not isinstance(plain, CudaGraphs)  # the paper's algorithm alone
    composed = _runner(cuda_graph_update=True, cuda_graph_act=True).alg
    assert isinstance(composed, CudaGraphs) and isinstance(composed, GammaRegPPO)
    mro = type(composed).__mro__
    assert mro.index(GammaRegPPO) < mro.index(CudaGraphs)  # GammaRegPPO's update wraps the (graphed) PPO update
    areg = algo_cfg("areg", cuda_graph_update=True)
    name = build_train_cfg(areg["algo"], areg["runner"])["algorithm"]["class_name"]
    assert name == "parkour.algorithms.cuda_graphs:ARegPPO"
    assert "ARegPPO" in unsupported_reason(make_runner(**areg, num_envs=16).alg)  # its hook keeps rsl-rl's update


cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA graph capture needs a GPU")


def test_graph_safe_sampling_draws_rsl_rls_samples():
    """graph_safe_sampling (no host sync, so a CUDA graph can record the sampling) draws, from the same generator
    state, the very samples of rsl-rl's torch.normal, and is undone on exit."""
    runner = _runner()
    actor, obs = runner.alg.actor, runner.env.get_observations()
    torch.manual_seed(4)
    stock = actor(obs, stochastic_output=True)
    with graph_safe_sampling(actor):
        assert "sample" in vars(actor.distribution)
        torch.manual_seed(4)
        safe = actor(obs, stochastic_output=True)
    assert "sample" not in vars(actor.distribution)
    assert torch.equal(stock, safe)
    torch.manual_seed(5)
    assert not torch.equal(actor(obs, stochastic_output=True), stock)  # the equality is not that of a constant


@cuda
def test_failed_capture_leaves_stream_and_generator_usable_on_cuda():
    """A capture broken by a host sync (torch.normal's std check) returns the error, naming that op, with the
    current stream and the default generator restored: eager random ops afterwards work, on the same stream."""
    stream = torch.cuda.current_stream()
    mean, std = torch.zeros(8, device="cuda"), torch.ones(8, device="cuda")
    torch.normal(mean, std)                              # eager: fine
    err = capture(torch.cuda.CUDAGraph(), lambda: torch.normal(mean, std), torch.device("cuda"))
    assert err is not None and "first:" in str(err)
    assert torch.cuda.current_stream() == stream
    torch.normal(mean, std)
    torch.randn(8, device="cuda")
    g = torch.cuda.CUDAGraph()                           # and a capturable body still captures afterwards
    assert capture(g, lambda: torch.randn(8, device="cuda"), torch.device("cuda")) is None


@cuda
def test_captured_update_matches_rsl_rl_on_cuda(tmp_path):
    """The captured graph, replayed: the same training as rsl-rl's update, and a resume that continues alike."""
    stock, graphed = compare("cuda", capture=True, iters=4, tol=1e-4)
    assert graphed.alg._graphed._graph is not None
    graphed.save(str(tmp_path / "model_4.pt"))
    again, stock2 = _runner("cuda", graphed=True, capture=True, seed=9), _runner("cuda", seed=9)
    again.load(str(tmp_path / "model_4.pt"))
    stock2.load(str(tmp_path / "model_4.pt"))
    for x, y in zip(_learn(stock2, 3, seed=21), _learn(again, 3, seed=21)):
        _close(x, y, 1e-4)


@cuda
def test_captured_act_matches_rsl_rl_on_cuda():
    """The replayed policy step gives rsl-rl's values and action distribution on new observations."""
    stock, graphed = _runner("cuda", seed=2), _runner("cuda", seed=2, cuda_graph_act=True)
    assert graphed.alg._graphed_act is not None
    obs = stock.env.get_observations()
    with torch.inference_mode():
        for i in range(4):                                   # eager warm-up, capture, then replays
            o = obs.clone()
            for v in o.values():
                v.add_(0.1 * i)
            stock.alg.act(o)
            graphed.alg.act(o)
            ts, tg = stock.alg.transition, graphed.alg.transition
            assert torch.allclose(ts.values, tg.values, atol=1e-5)
            for p, q in zip(ts.distribution_params, tg.distribution_params):
                assert torch.allclose(p, q, atol=1e-5)
            ts.clear()
            tg.clear()
    assert graphed.alg._graphed_act._graph is not None

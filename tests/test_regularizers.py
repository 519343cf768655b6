"""A-Reg adds exactly coef * mean V(s)^2 to the critic loss; PPG's auxiliary phase runs and moves the value head."""

from __future__ import annotations

import copy

import torch

from parkour.algorithms import PPGPPO, value_penalty
from tests.algo_helpers import algo_cfg, make_runner, params


def _collect(runner):
    """One rollout into runner.alg.storage (what OnPolicyRunner.learn does before update())."""
    obs = runner.env.get_observations()
    with torch.inference_mode():
        for _ in range(runner.cfg["num_steps_per_env"]):
            actions = runner.alg.act(obs)
            obs, r, d, e = runner.env.step(actions)
            runner.alg.process_env_step(obs, r, d, e)
        runner.alg.compute_returns(obs)


def test_areg_adds_exactly_its_penalty():
    coef, lr = 0.5, 0.1
    # One SGD step on one mini-batch with a fixed learning rate and no effective grad clipping, so the parameter
    # change is -lr * gradient and the two algorithms differ by exactly -lr * grad(coef * mean V^2).
    common = dict(optimizer="sgd", schedule="fixed", learning_rate=lr, num_learning_epochs=1, num_mini_batches=1,
                  max_grad_norm=1e9)
    plain = make_runner(**algo_cfg("normal", **common), seed=1)
    areg = make_runner(**algo_cfg("areg", value_reg_coef=coef, **common), seed=1)
    areg.alg.actor.load_state_dict(plain.alg.actor.state_dict())
    areg.alg.critic.load_state_dict(plain.alg.critic.state_dict())
    _collect(plain)
    areg.alg.storage = copy.deepcopy(plain.alg.storage)

    # The penalty's gradient at the initial parameters, computed independently on the whole batch.
    critic0 = copy.deepcopy(plain.alg.critic)
    obs = plain.alg.storage.observations.flatten(0, 1)
    critic0.zero_grad()
    value_penalty(critic0(obs), coef).backward()
    pen_grad = {k: p.grad.clone() for k, p in critic0.named_parameters()}
    critic_init = params(plain.alg.critic)

    torch.manual_seed(5)
    plain.alg.update()
    torch.manual_seed(5)
    loss_dict, _ = areg.alg.update()

    p_plain, p_areg = dict(plain.alg.critic.named_parameters()), dict(areg.alg.critic.named_parameters())
    for k, g in pen_grad.items():
        torch.testing.assert_close(p_areg[k].detach() - p_plain[k].detach(), -lr * g, rtol=1e-4, atol=1e-6)
    assert any(g.abs().max() > 1e-4 for g in pen_grad.values())  # the check is not vacuous
    assert any(not torch.equal(critic_init[k], p_areg[k].detach()) for k in pen_grad)
    # the actor is untouched by the penalty
    for k, v in plain.alg.actor.state_dict().items():
        torch.testing.assert_close(areg.alg.actor.state_dict()[k], v)
    # logged penalty = coef * mean V^2 at the initial parameters
    with torch.no_grad():
        expected = value_penalty(critic0(obs), coef).item()
    assert abs(loss_dict["value_reg"] - expected) < 1e-5 * max(1.0, expected)


def test_ppg_aux_phase_runs_and_changes_value_head():
    runner = make_runner(**algo_cfg("ppg", n_policy_iterations=2, aux_epochs=2), seed=2)
    alg = runner.alg
    assert isinstance(alg, PPGPPO)
    head0 = params(alg.actor.aux_value_head)

    losses = []
    runner.iteration_callbacks.append(lambda r, it, loss, stats: losses.append((dict(loss), params(r.alg.actor.aux_value_head), params(r.alg.critic))))
    runner.learn(2)
    (loss1, head1, critic1), (loss2, head2, critic2) = losses
    # policy phase only in iteration 0: the auxiliary head gets no gradient from PPO
    assert "aux_value" not in loss1
    for k in head0:
        assert torch.equal(head0[k], head1[k])
    # auxiliary phase after n_policy_iterations = 2
    assert {"aux_value", "aux_clone_kl", "aux_critic"} <= set(loss2)
    assert all(torch.isfinite(torch.tensor(loss2[k])) for k in ("aux_value", "aux_clone_kl", "aux_critic"))
    assert any(not torch.equal(head1[k], head2[k]) for k in head1)
    assert not alg._buffer  # buffer emptied for the next policy phase


def test_ppg_aux_value_head_learns_the_targets():
    """Distillation is real: repeated aux phases on one fixed buffer reduce the aux value loss."""
    runner = make_runner(**algo_cfg("ppg", n_policy_iterations=1, aux_epochs=1, aux_learning_rate=3e-3), seed=3)
    alg = runner.alg
    _collect(runner)
    obs = alg.storage.observations.flatten(0, 1).select(*alg._aux_groups).clone()
    buf = [(obs, alg.storage.returns.flatten(0, 1).clone())]
    first = None
    for _ in range(30):
        alg._buffer = list(buf)
        out = alg.auxiliary_phase()
        first = out["aux_value"] if first is None else first
    assert out["aux_value"] < 0.7 * first
    assert out["aux_clone_kl"] < 0.05  # the clone term keeps the policy in place


def test_ppg_export_ignores_aux_head(tmp_path):
    runner = make_runner(**algo_cfg("ppg"), seed=4)
    runner.export_policy_to_jit(str(tmp_path))
    jit = torch.jit.load(str(tmp_path / "policy.pt"))
    x = runner.env.get_observations()["policy"]
    with torch.no_grad():
        torch.testing.assert_close(jit(x), runner.alg.actor(runner.env.get_observations()))

"""GammaRegPPO: the paper's eqs. (2)-(3) on a hand-built rollout, stock-PPO equivalence, reward scaling."""

from __future__ import annotations

import pytest
import torch

from tests.algo_helpers import algo_cfg, make_runner, params


def paper_gae(rewards, values, dones, last_value, gamma_reg, lam):
    """Eqs. (2)-(3), written as the explicit sum A_t = sum_l (gamma_reg*lam)^l delta_{t+l}, truncated at episode ends.

    Plain Python floats, one env at a time: no shared code with rsl-rl's backward recursion.
    """
    T = len(rewards)
    v_next = [values[t + 1] if t + 1 < T else last_value for t in range(T)]
    delta = [rewards[t] + gamma_reg * v_next[t] * (1.0 - dones[t]) - values[t] for t in range(T)]
    adv = []
    for t in range(T):
        a, w = 0.0, 1.0
        for k in range(t, T):
            a += w * delta[k]
            if dones[k]:
                break
            w *= gamma_reg * lam
        adv.append(a)
    return adv, [a + v for a, v in zip(adv, values)]


def hand_built_rollout(alg, T, N, seed=3):
    """Fill alg.storage with a known rollout: rewards, values, dones (episode ends mid-rollout)."""
    g = torch.Generator().manual_seed(seed)
    st = alg.storage
    st.rewards[:] = torch.randn(T, N, 1, generator=g)
    st.values[:] = torch.randn(T, N, 1, generator=g)
    dones = torch.zeros(T, N, 1, dtype=torch.uint8)
    dones[2, 0] = 1
    dones[T - 1, 1] = 1
    dones[0, 2] = 1
    dones[3, 2] = 1
    st.dones[:] = dones
    st.step = T
    return st


@pytest.mark.parametrize("gamma_reg", [0.9, 0.97])
def test_advantages_and_returns_match_paper_equations(gamma_reg):
    cfg = algo_cfg("dreg", gamma=0.99, gamma_reg=gamma_reg, lam=0.95)
    runner = make_runner(**cfg)
    alg = runner.alg
    T, N = alg.storage.num_transitions_per_env, runner.env.num_envs
    st = hand_built_rollout(alg, T, N)
    last_obs = runner.env.get_observations()
    with torch.no_grad():
        last_values = alg.critic(last_obs).squeeze(-1)
    alg.compute_returns(last_obs)

    adv_all, ret_all = [], []
    for n in range(N):
        adv, ret = paper_gae(
            st.rewards[:, n, 0].tolist(), st.values[:, n, 0].tolist(), st.dones[:, n, 0].float().tolist(),
            float(last_values[n]), gamma_reg, 0.95,
        )
        adv_all.append(adv)
        ret_all.append(ret)
    ret_ref = torch.tensor(ret_all, dtype=torch.float32).T
    adv_ref = torch.tensor(adv_all, dtype=torch.float32).T
    adv_ref = (adv_ref - adv_ref.mean()) / (adv_ref.std() + 1e-8)  # rsl-rl normalizes the batch advantages
    torch.testing.assert_close(st.returns[..., 0], ret_ref, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(st.advantages[..., 0], adv_ref, rtol=1e-4, atol=1e-4)
    # and it is *not* the nominal-gamma estimate
    _, ret_nominal = paper_gae(
        st.rewards[:, 0, 0].tolist(), st.values[:, 0, 0].tolist(), st.dones[:, 0, 0].float().tolist(),
        float(last_values[0]), 0.99, 0.95,
    )
    assert not torch.allclose(st.returns[:, 0, 0], torch.tensor(ret_nominal), atol=1e-3)


@pytest.mark.parametrize("scaling", [False, True])
def test_time_out_bootstrap_uses_gamma_reg(scaling):
    cfg = algo_cfg("dreg", gamma=0.99, gamma_reg=0.9, reward_scaling=scaling)
    runner = make_runner(**cfg)
    alg, env = runner.alg, runner.env
    obs = env.get_observations()
    with torch.inference_mode():
        alg.act(obs)
        values = alg.transition.values.squeeze(-1).clone()
        rewards = torch.linspace(-1, 1, env.num_envs)
        time_outs = torch.zeros(env.num_envs, dtype=torch.bool)
        time_outs[::2] = True
        alg.process_env_step(obs, rewards, time_outs.long(), {"time_outs": time_outs})
    scale = 0.9 / 0.99 if scaling else 1.0
    expected = rewards * scale + 0.9 * values * time_outs.float()
    torch.testing.assert_close(alg.storage.rewards[0, :, 0], expected)


def _train(algo_name, iters=3, env_reward_scale=None, **algo_kw):
    cfg = algo_cfg(algo_name, **algo_kw)
    return _learn(make_runner(**cfg, seed=7), iters, env_reward_scale)


def _train_stock(gamma, iters=3, env_reward_scale=None):
    cfg = algo_cfg("normal")
    ours = ("gamma_reg", "reward_scaling", "cuda_graph_update", "cuda_graph_act")  # GammaRegPPO's, not PPO's
    algo = {k: v for k, v in cfg["algo"].items() if k not in ours}
    algo.update(class_name="rsl_rl.algorithms:PPO", gamma=gamma)
    return _learn(make_runner(algo, cfg["runner"], seed=7), iters, env_reward_scale)


def _learn(runner, iters, env_reward_scale):
    """Train `iters` iterations, the env's rewards optionally scaled; the final actor and critic parameters."""
    if env_reward_scale is not None:
        step = runner.env.step

        def scaled_step(a):
            obs, r, d, e = step(a)
            return obs, r * env_reward_scale, d, e

        runner.env.step = scaled_step
    runner.learn(iters)
    return params(runner.alg.actor), params(runner.alg.critic)


def _assert_bitwise(a, b):
    for (ka, va), (kb, vb) in zip(sorted(a.items()), sorted(b.items())):
        assert ka == kb and torch.equal(va, vb), ka


def _differs(a, b):
    return any(not torch.equal(a[k], b[k]) for k in a)


def test_gamma_reg_equal_gamma_is_stock_ppo_bit_for_bit():
    stock = _train_stock(0.99)
    ours = _train("normal", gamma=0.99)  # gamma_reg = gamma
    for x, y in zip(stock, ours):
        _assert_bitwise(x, y)
    # the check can fail: dreg learns something else
    dreg = _train("dreg", gamma=0.99, gamma_reg=0.9)
    assert _differs(stock[1], dreg[1])


def test_gamma_reg_is_stock_ppo_with_that_discount():
    stock = _train_stock(0.9)
    ours = _train("dreg", gamma=0.99, gamma_reg=0.9)
    for x, y in zip(stock, ours):
        _assert_bitwise(x, y)


def test_reward_scaling_equals_scaled_rewards_in_stock_ppo():
    s = 0.9 / 0.99
    ours = _train("dreg", gamma=0.99, gamma_reg=0.9, reward_scaling=True)
    stock_scaled = _train_stock(0.9, env_reward_scale=s)
    for x, y in zip(stock_scaled, ours):
        _assert_bitwise(x, y)
    unscaled = _train("dreg", gamma=0.99, gamma_reg=0.9, reward_scaling=False)
    assert _differs(unscaled[1], ours[1])


def test_logs_both_discounts_and_mean_value():
    cfg = algo_cfg("dreg", gamma=0.99, gamma_reg=0.95)
    runner = make_runner(**cfg)
    seen = {}
    runner.iteration_callbacks.append(lambda r, it, loss, stats: seen.update(stats))
    runner.learn(1)
    assert seen["Algo/gamma"] == 0.99 and seen["Algo/gamma_reg"] == 0.95
    assert "Value/mean_value" in seen and torch.isfinite(torch.tensor(seen["Value/mean_value"]))

"""Offline learners of the co-design baselines: dataset indexing, TD3-BC (Offline-PCODP) and the Decision Transformer (EAT)."""

from __future__ import annotations

import pytest
import torch

from codesign.offline.dataset import OfflineDataset, load_shard, merge_shards, save_shard, validate_shard
from codesign.offline.dt import DecisionTransformer, DTConfig, DTPolicy, DTTrainer
from codesign.offline.td3bc import TD3BC, TD3BCConfig


def make_shard(T, N, A=2, tag=0.0, p_done=0.15, seed=0, obs=None, actions=None, rewards=None, dones=None):
    """A random shard whose obs encode (t, n, tag) in the first three dims, so a sample can be traced back."""
    g = torch.Generator().manual_seed(seed)
    if dones is None:
        dones = torch.rand(T, N, generator=g) < p_done
    timeouts = dones & (torch.rand(T, N, generator=g) < 0.4)
    ep = torch.zeros(T, N, dtype=torch.int32)
    ep[0] = torch.randint(0, 3, (N,), generator=g, dtype=torch.int32)  # some columns start mid-episode
    for t in range(1, T):
        ep[t] = torch.where(dones[t - 1], 0, ep[t - 1] + 1)
    if obs is None:
        tt, nn_ = torch.meshgrid(torch.arange(T), torch.arange(N), indexing="ij")
        obs = torch.stack([tt.float(), nn_.float(), torch.full((T, N), tag)], -1)
    return {"obs": obs.half(), "actions": torch.rand(T, N, A, generator=g) * 2 - 1 if actions is None else actions,
            "rewards": torch.randn(T, N, generator=g) if rewards is None else rewards, "dones": dones,
            "timeouts": timeouts, "ep_step": ep, "xi": torch.rand(N, 4, generator=g) + 0.6}


def brute_rtg(rewards, dones):
    T, N = rewards.shape
    out = torch.zeros(T, N)
    for n in range(N):
        for t in range(T):
            u, acc = t, 0.0
            while True:
                acc += float(rewards[u, n])
                if dones[u, n] or u == T - 1:
                    break
                u += 1
            out[t, n] = acc
    return out


def test_rtg_returns_and_stats_match_brute_force():
    shards = [make_shard(30, 4, seed=1), make_shard(17, 3, seed=2, tag=1.0)]
    ds = OfflineDataset(shards)
    for raw, sh in zip(shards, ds.shards):
        torch.testing.assert_close(sh["rtg"], brute_rtg(raw["rewards"], raw["dones"]), rtol=1e-5, atol=1e-5)
    expected = []
    for raw in shards:
        T, N = raw["rewards"].shape
        for n in range(N):
            start = 0 if raw["ep_step"][0, n] == 0 else None
            for t in range(T):
                if raw["dones"][t, n]:
                    if start is not None:
                        expected.append(float(raw["rewards"][start:t + 1, n].sum()))
                    start = t + 1
    assert sorted(ds.episode_returns().tolist()) == pytest.approx(sorted(expected), abs=1e-4)
    states = torch.cat([torch.cat([r["obs"].float(), r["xi"].expand(r["obs"].shape[0], -1, -1)], -1).reshape(-1, 7)
                        for r in shards])
    mean, std = ds.state_stats(chunk_elems=10)  # tiny chunks: exercise the chunked accumulation
    torch.testing.assert_close(mean, states.mean(0), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(std, states.std(0, unbiased=False).clamp(min=1e-3), rtol=1e-4, atol=1e-4)


def test_transitions_skip_timeouts_and_last_step_and_mark_terminals():
    shards = [make_shard(25, 5, seed=3), make_shard(12, 2, seed=4, tag=1.0)]
    ds = OfflineDataset(shards)
    assert ds.state_dim == 7 and ds.action_dim == 2
    assert ds.num_transitions == sum(int((~s["timeouts"][:-1]).sum()) for s in shards)
    b = ds.transitions(4000, torch.Generator().manual_seed(0))
    t, n, k = b["s"][:, 0].long(), b["s"][:, 1].long(), b["s"][:, 2].long()
    assert set(k.tolist()) == {0, 1}
    for i in range(len(t)):
        sh = shards[k[i]]
        ti, ni = t[i], n[i]
        assert ti < sh["rewards"].shape[0] - 1 and not sh["timeouts"][ti, ni]
        assert b["not_done"][i, 0] == float(not sh["dones"][ti, ni])
        assert b["r"][i, 0] == sh["rewards"][ti, ni]
        torch.testing.assert_close(b["a"][i], sh["actions"][ti, ni])
        torch.testing.assert_close(b["s"][i, 3:], sh["xi"][ni])
        assert b["s2"][i, 0] == ti + 1 and b["s2"][i, 1] == ni
    assert (b["not_done"] == 0).any() and (b["not_done"] == 1).any()


def test_segments_stay_inside_one_episode_and_pad_left():
    shards = [make_shard(40, 6, seed=5, p_done=0.2), make_shard(9, 3, seed=6, tag=1.0)]
    ds = OfflineDataset(shards)
    K = 6
    seg = ds.segments(3000, K, torch.Generator().manual_seed(1))
    rtgs = [brute_rtg(sh["rewards"], sh["dones"]) for sh in shards]
    m = seg["mask"]
    assert m[:, -1].all() and (m[:, 1:].int() >= m[:, :-1].int()).all()  # padding only on the left
    assert (~m).any() and m.all(1).any()
    assert (seg["s"][~m] == 0).all() and (seg["a"][~m] == 0).all() and (seg["t"][~m] == 0).all()
    for i in range(len(m)):
        idx = m[i].nonzero().squeeze(1)
        s = seg["s"][i, idx]
        sh, rtg = shards[int(s[0, 2])], rtgs[int(s[0, 2])]
        tr, n = s[:, 0].long(), s[:, 1].long()
        assert (n == n[0]).all() and (torch.diff(tr) == 1).all()
        assert (torch.diff(seg["t"][i, idx]) == 1).all()  # ep_step consecutive: no episode boundary inside
        assert (seg["t"][i, idx] == sh["ep_step"][tr, n]).all()
        assert not sh["dones"][tr[:-1], n[:-1]].any()
        if len(idx) < K:  # shorter than K only at the start of an episode or of the recording
            assert tr[0] == 0 or sh["dones"][tr[0] - 1, n[0]]
        torch.testing.assert_close(seg["rtg"][i, idx, 0], rtg[tr, n], atol=1e-4, rtol=1e-4)


def test_bad_shards_raise_and_save_load_round_trips(tmp_path):
    good = make_shard(8, 3)
    save_shard(good, tmp_path / "s.pt")
    back = load_shard(tmp_path / "s.pt")
    assert all(torch.equal(back[k], good[k]) for k in good)
    bad_cases = {
        "xi": dict(good, xi=torch.zeros(4, 4)),
        "missing": {k: v for k, v in good.items() if k != "rewards"},
        "float16": dict(good, obs=good["obs"].float()),
        "timeouts": dict(good, timeouts=~good["dones"]),
        "ep_step": dict(good, ep_step=torch.zeros_like(good["ep_step"])),
        "inf": dict(good, obs=torch.full_like(good["obs"], float("inf"))),
        "shape": dict(good, rewards=good["rewards"][:-1]),
    }
    for name, shard in bad_cases.items():
        with pytest.raises(ValueError):
            validate_shard(shard)
    torch.save(bad_cases["xi"], tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="xi"):
        load_shard(tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="xi"):
        OfflineDataset([good, bad_cases["xi"]])


def bandit_dataset(N=256, T=17, noise=0.3, seed=0):
    """One-step episodes with reward -|a - a*(s)|²; behaviour = a*(s) + noise."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(T, N, 2, generator=g).half()
    shard = make_shard(T, N, obs=obs, dones=torch.ones(T, N, dtype=torch.bool), seed=seed)
    shard["timeouts"][:] = False
    W = torch.randn(6, 2, generator=g)
    state = torch.cat([obs.float(), shard["xi"].expand(T, -1, -1)], -1)
    a_star = 0.6 * torch.tanh(state @ W * 0.3)
    a = (a_star + noise * torch.randn(T, N, 2, generator=g)).clamp(-1, 1)
    shard.update(actions=a, rewards=-((a - a_star) ** 2).sum(-1))
    return OfflineDataset([shard]), lambda s: 0.6 * torch.tanh(s @ W * 0.3)


def test_td3bc_beats_behaviour_noise_and_resumes_exactly():
    torch.manual_seed(0)
    ds, a_star = bandit_dataset()
    mean, std = ds.state_stats()
    cfg = TD3BCConfig.from_dict({"hidden": [64, 64], "batch_size": 256, "actor_lr": 1e-3, "critic_lr": 1e-3})
    agent = TD3BC(ds.state_dim, ds.action_dim, cfg, mean, std)
    g = torch.Generator().manual_seed(0)
    held = ds.transitions(1024, g)
    test = held["s"]
    behaviour_err = float(((held["a"] - a_star(test)) ** 2).mean())  # ~ noise² = 0.09 (less the clipping)
    assert behaviour_err > 0.07
    for _ in range(500):
        out = agent.update(ds.transitions(cfg.batch_size, g))
    err = float(((agent.act(test) - a_star(test)) ** 2).mean())
    assert err < 0.2 * behaviour_err, (err, behaviour_err)
    assert out["actor_loss"] is not None and torch.isfinite(out["critic_loss"])

    clone = TD3BC(ds.state_dim, ds.action_dim, cfg)  # default stats: the loaded buffers must replace them
    clone.load_state_dict(agent.state_dict())
    assert clone.total_it == agent.total_it == 500
    assert torch.equal(clone.act(test), agent.act(test))
    assert torch.equal(clone.policy_module()(test), agent.act(test))
    batch = ds.transitions(cfg.batch_size, g)
    outs = []
    for a in (agent, clone):
        torch.manual_seed(7)
        outs.append((a.update(batch), a.update(batch)))
    (x1, x2), (y1, y2) = outs
    assert x1["actor_loss"] is None and torch.equal(x1["critic_loss"], y1["critic_loss"])
    assert torch.equal(x2["actor_loss"], y2["actor_loss"])
    assert torch.equal(clone.act(test), agent.act(test))
    with pytest.raises(ValueError, match="actor_lrr"):
        TD3BCConfig.from_dict({"actor_lrr": 1.0})


def test_td3bc_losses_follow_the_paper():
    """Clipped double-Q target, λ = α / mean|Q| and the BC term, recomputed by hand (critic frozen by lr = 0)."""
    torch.manual_seed(3)
    cfg = TD3BCConfig(hidden=(16,), critic_lr=0.0, policy_noise=0.0, policy_freq=1, discount=0.9, alpha=2.0)
    agent = TD3BC(6, 2, cfg, torch.randn(6), torch.rand(6) + 0.5)
    for net in (agent.actor_target, agent.critic_target):  # make targets differ from the online nets
        for p in net.parameters():
            p.data += 0.1 * torch.randn_like(p)
    b = {"s": torch.randn(64, 6), "a": torch.rand(64, 2) * 2 - 1, "r": torch.randn(64, 1), "s2": torch.randn(64, 6),
         "not_done": (torch.rand(64, 1) < 0.5).float()}
    with torch.no_grad():
        target = b["r"] + 0.9 * b["not_done"] * torch.min(*agent.critic_target(b["s2"], agent.actor_target(b["s2"])))
        q1, q2 = agent.critic(b["s"], b["a"])
        critic_loss = ((q1 - target) ** 2).mean() + ((q2 - target) ** 2).mean()
        pi = agent.actor(b["s"])
        q = agent.critic.first(b["s"], pi)
        actor_loss = -2.0 / q.abs().mean() * q.mean() + ((pi - b["a"]) ** 2).mean()
        old_target = [p.clone() for p in agent.actor_target.parameters()]
    out = agent.update(b)
    torch.testing.assert_close(out["critic_loss"], critic_loss)
    torch.testing.assert_close(out["actor_loss"], actor_loss)
    for p, tp, old in zip(agent.actor.parameters(), agent.actor_target.parameters(), old_target):
        torch.testing.assert_close(tp, (1 - cfg.tau) * old + cfg.tau * p)


def policy_dataset(seed=0):
    g = torch.Generator().manual_seed(seed)
    T, N = 60, 16
    obs = torch.randn(T, N, 3, generator=g)
    shard = make_shard(T, N, obs=obs, p_done=0.05, seed=seed)
    M = torch.randn(7, 2, generator=g)
    state = torch.cat([shard["obs"].float(), shard["xi"].expand(T, -1, -1)], -1)
    shard["actions"] = torch.tanh(state @ M)
    return OfflineDataset([shard])


def test_dt_learns_a_state_to_action_map():
    torch.manual_seed(0)
    ds = policy_dataset()
    cfg = DTConfig.from_dict(dict(context=8, embed_dim=32, layers=1, heads=2, dropout=0.0, lr=1e-3,
                                  warmup_steps=10, batch_size=32, max_timestep=64))
    model = DecisionTransformer(ds.state_dim, ds.action_dim, cfg, *ds.state_stats())
    trainer = DTTrainer(model, cfg)
    g = torch.Generator().manual_seed(0)
    held = ds.segments(256, cfg.context, g)
    model.eval()
    with torch.no_grad():
        before = float(trainer.loss(held))
    for _ in range(300):
        trainer.update(ds.segments(cfg.batch_size, cfg.context, g))
    model.eval()
    with torch.no_grad():
        after = float(trainer.loss(held))
    assert after < 0.1 * before, (before, after)

    clone = DTTrainer(DecisionTransformer(ds.state_dim, ds.action_dim, cfg), cfg)
    clone.load_state_dict(trainer.state_dict())
    assert clone.step == 300 and clone.sched.get_last_lr() == trainer.sched.get_last_lr()
    clone.model.eval()
    with torch.no_grad():
        assert float(clone.loss(held)) == after
    with pytest.raises(ValueError, match="contxt"):
        DTConfig.from_dict({"contxt": 3})


def test_dt_left_padding_is_invisible():
    """A prediction from a left-padded window equals the one from the shorter window alone, whatever the padding
    holds, and gradients stay finite (no attention row is fully masked)."""
    torch.manual_seed(1)
    cfg = DTConfig(context=6, embed_dim=16, layers=2, heads=2, dropout=0.0, max_timestep=32)
    model = DecisionTransformer(5, 2, cfg).eval()
    s, a, r = torch.randn(3, 6, 5), torch.rand(3, 6, 2), torch.randn(3, 6, 1)
    t = torch.arange(6).repeat(3, 1) + 3
    pads = [2, 0, 4]
    mask = torch.arange(6)[None] >= torch.tensor(pads)[:, None]
    junk = [x.clone() for x in (s, a, r)]
    for x in junk:
        x[~mask] = 100.0
    padded = model(*junk, t, mask)
    for i, p in enumerate(pads):
        short = model(s[i:i + 1, p:], a[i:i + 1, p:], r[i:i + 1, p:], t[i:i + 1, p:], mask[i:i + 1, p:])
        torch.testing.assert_close(padded[i:i + 1, p:], short, atol=1e-5, rtol=1e-5)
    model.train()
    model(*junk, t, mask)[mask].pow(2).sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)


def test_dt_policy_resets_only_done_envs():
    torch.manual_seed(2)
    cfg = DTConfig(context=4, embed_dim=16, layers=1, heads=1, dropout=0.0, max_action=0.5)
    model = DecisionTransformer(5, 3, cfg)
    pol = DTPolicy(model, num_envs=4, target_return=10.0)
    for step in range(6):
        a = pol.act(torch.randn(4, 5))
        assert a.shape == (4, 3) and (a.abs() <= 0.5).all()
        pol.observe(torch.ones(4), torch.tensor([False, step == 4, False, False]))
    assert pol.cur_t.tolist() == [6, 1, 6, 6]
    assert pol.cur_rtg.tolist() == [4.0, 9.0, 4.0, 4.0]
    assert pol.mask.sum(1).tolist() == [4, 1, 4, 4]  # env 1 holds only the step after its reset
    assert pol.rtg[1, -1, 0] == 10.0 and pol.timesteps[1, -1] == 0 and pol.timesteps[0].tolist() == [2, 3, 4, 5]
    # The policy's action is the model's prediction on exactly its stored window.
    state = torch.randn(4, 5)
    a = pol.act(state)
    with torch.no_grad():
        ref = model.eval()(pol.states, pol.actions, pol.rtg, pol.timesteps, pol.mask)[:, -1]
    torch.testing.assert_close(a, ref)
    assert torch.equal(pol.states[:, -1], state) and pol.timesteps[1].tolist() == [0, 0, 0, 1]
    pol.reset()
    assert not pol.mask.any() and (pol.cur_rtg == 10.0).all() and (pol.cur_t == 0).all()


def test_merged_shards_sample_the_same_transitions_as_the_shards_apart():
    shards = [make_shard(T=12, N=3, seed=s) for s in (0, 1)]
    merged = merge_shards(shards)
    assert len(merged) == 1 and merged[0]["obs"].shape[1] == 6
    a, b = OfflineDataset(shards), OfflineDataset(merged)
    assert a.num_transitions == b.num_transitions
    assert torch.allclose(a.episode_returns().sort().values, b.episode_returns().sort().values)
    assert torch.allclose(a.state_stats()[0], b.state_stats()[0], atol=1e-5)
    assert len(merge_shards([make_shard(T=12, N=3, seed=0), make_shard(T=9, N=3, seed=1)])) == 2  # other lengths stay apart

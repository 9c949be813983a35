"""Rollout storage: GAE worked by hand, two-phase writes, extras and minibatches."""

import pytest
import torch

from slr_warp.algorithms.storage import RolloutStorage


def add(storage, obs, history, actions, log_prob, values, action_mean, action_std, rewards, dones, time_outs,
        next_history=None, extras=None):
    """One rollout step, written in the runner's two phases (policy, then env)."""
    storage.add_policy_step(obs, history, actions, log_prob, values, action_mean, action_std)
    storage.add_env_step(rewards, dones, time_outs, next_history, extras)


def _storage_with(rewards, values, dones, time_outs, **kwargs) -> RolloutStorage:
    """Storage of T=len(rewards) steps whose reward/value/done columns are given as (T, N)."""
    rewards, values = torch.tensor(rewards), torch.tensor(values)
    dones, time_outs = torch.tensor(dones), torch.tensor(time_outs)
    steps, envs = rewards.shape
    storage = RolloutStorage(steps, envs, obs_dim=3, history_shape=(2, 3), action_dim=2, **kwargs)
    for t in range(steps):
        add(
            storage,
            obs=torch.zeros(envs, 3),
            history=torch.zeros(envs, 2, 3),
            actions=torch.zeros(envs, 2),
            log_prob=torch.zeros(envs),
            values=values[t],
            action_mean=torch.zeros(envs, 2),
            action_std=torch.ones(2),
            rewards=rewards[t],
            dones=dones[t],
            time_outs=time_outs[t],
            next_history=torch.zeros(envs, 2, 3),
        )
    return storage


def test_gae_by_hand_with_time_out_and_termination():
    # gamma = lam = 0.5 keep every number a short binary fraction, so equality is exact.
    # env 0: time-out at t=1 (bootstrapped); env 1: termination at t=0 (not bootstrapped).
    storage = _storage_with(
        rewards=[[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]],
        values=[[1.0, 2.0], [1.0, 0.0], [2.0, 1.0]],
        dones=[[False, True], [True, False], [False, False]],
        time_outs=[[0, 0], [1, 0], [0, 0]],
    )
    storage.compute_returns(torch.tensor([4.0, 2.0]), gamma=0.5, lam=0.5)
    # env 0, backwards (gamma * lam = 0.25):
    #   t=2: delta = 3 + 0.5*4 - 2 = 3                      A = 3
    #   t=1: time-out: r' = 2 + 0.5*V(s_1) = 2 + 0.5*1 = 2.5; done cuts the recursion
    #        delta = 2.5 + 0 - 1 = 1.5                       A = 1.5
    #   t=0: delta = 1 + 0.5*V(s_1) - 1 = 1 + 0.5 - 1 = 0.5  A = 0.5 + 0.25*1.5 = 0.875
    # env 1:
    #   t=2: delta = 1 + 0.5*2 - 1 = 1                      A = 1
    #   t=1: delta = 1 + 0.5*1 - 0 = 1.5                     A = 1.5 + 0.25*1 = 1.75
    #   t=0: terminated: delta = 1 + 0 - 2 = -1              A = -1
    expected_advantages = torch.tensor([[0.875, -1.0], [1.5, 1.75], [3.0, 1.0]])
    expected_returns = expected_advantages + torch.tensor([[1.0, 2.0], [1.0, 0.0], [2.0, 1.0]])
    assert torch.equal(storage.advantages, expected_advantages)
    assert torch.equal(storage.returns, expected_returns)  # [[1.875, 1], [2.5, 1.75], [5, 2]]
    # the stored rewards stay as the env gave them
    assert torch.equal(storage.rewards[1], torch.tensor([2.0, 1.0]))


def test_gae_single_env_paper_discount():
    # one env, no done: A_2 = r_2 + g V_T - V_2; A_1 = delta_1 + g lam A_2; ...
    g, lam = 0.99, 0.95
    storage = _storage_with(
        rewards=[[1.0], [0.0], [2.0]],
        values=[[0.5], [1.0], [0.0]],
        dones=[[0], [0], [0]],
        time_outs=[[0], [0], [0]],
    )
    storage.compute_returns(torch.tensor([1.0]), gamma=g, lam=lam)
    a2 = 2.0 + g * 1.0 - 0.0  # 2.99
    a1 = (0.0 + g * 0.0 - 1.0) + g * lam * a2  # -1 + 0.9405 * 2.99
    a0 = (1.0 + g * 1.0 - 0.5) + g * lam * a1
    expected = torch.tensor([[a0], [a1], [a2]])
    assert torch.allclose(storage.advantages, expected, atol=1e-6)


def test_compute_returns_requires_full_rollout():
    storage = RolloutStorage(2, 1, 3, None, 2)
    with pytest.raises(RuntimeError):
        storage.compute_returns(torch.zeros(1), 0.99, 0.95)


def test_two_phase_add_copies_before_in_place_update():
    storage = RolloutStorage(1, 2, 3, (2, 3), 2, extra_fields={"privileged": (4,)})
    env_history = torch.ones(2, 2, 3)
    storage.add_policy_step(
        torch.ones(2, 3),
        env_history,
        torch.zeros(2, 2),
        torch.zeros(2),
        torch.zeros(2),
        torch.zeros(2, 2),
        torch.ones(2, 2),
        extras={"privileged": torch.full((2, 4), 7.0)},
    )
    env_history.fill_(5.0)  # the env overwrites its history in place during step
    storage.add_env_step(
        torch.ones(2),
        torch.tensor([True, False]),
        torch.tensor([0, 0], dtype=torch.uint8),
        next_history=env_history,
    )
    assert torch.all(storage.history[0] == 1.0)
    assert torch.all(storage.next_history[0] == 5.0)
    assert torch.equal(storage.dones[0], torch.tensor([1.0, 0.0]))
    assert torch.all(storage.extras["privileged"][0] == 7.0)
    with pytest.raises(RuntimeError):  # full
        storage.add_policy_step(
            torch.ones(2, 3),
            env_history,
            torch.zeros(2, 2),
            torch.zeros(2),
            torch.zeros(2),
            torch.zeros(2, 2),
            torch.ones(2, 2),
        )
    storage.clear()
    with pytest.raises(KeyError):
        storage.add_policy_step(
            torch.ones(2, 3),
            env_history,
            torch.zeros(2, 2),
            torch.zeros(2),
            torch.zeros(2),
            torch.zeros(2, 2),
            torch.ones(2, 2),
            extras={"unknown": torch.zeros(2)},
        )


def test_minibatches_cover_each_epoch_and_keep_fields_aligned():
    steps, envs = 3, 4
    storage = RolloutStorage(steps, envs, 1, (2, 1), 1, extra_fields={"tag": (1,)})
    for t in range(steps):
        ids = torch.arange(envs, dtype=torch.float32) + 10 * t  # unique id per sample
        add(
            storage,
            obs=ids[:, None],
            history=ids[:, None, None].expand(envs, 2, 1),
            actions=ids[:, None],
            log_prob=ids,
            values=ids,
            action_mean=ids[:, None],
            action_std=ids[:, None],
            rewards=ids,
            dones=torch.zeros(envs),
            time_outs=torch.zeros(envs),
            next_history=ids[:, None, None].expand(envs, 2, 1) + 1,
            extras={"tag": ids[:, None]},
        )
    storage.compute_returns(torch.zeros(envs), 0.99, 0.95)
    indices = storage.minibatch_indices(num_mini_batches=3, num_epochs=2, generator=torch.Generator().manual_seed(0))
    batches = [storage.gather(index) for index in indices]
    assert len(batches) == 6
    for epoch in range(2):
        ids = torch.cat([b.obs[:, 0] for b in batches[3 * epoch : 3 * epoch + 3]])
        assert sorted(ids.tolist()) == sorted(
            (torch.arange(4.0) + 10 * torch.arange(3.0)[:, None]).flatten().tolist()
        )
    for b in batches:
        assert (
            b.obs.shape == (4, 1) and b.history.shape == (4, 2, 1) and b.old_log_prob.shape == (4,)
        )
        assert torch.equal(b.old_values, b.obs[:, 0])
        assert torch.equal(b.extras["tag"][:, 0], b.obs[:, 0])
        assert torch.equal(b.next_history[:, -1, 0], b.obs[:, 0] + 1)


def test_the_memory_estimate_counts_the_history_of_both_steps_and_stays_below_the_storage():
    from slr_warp.algorithms.factory import build_storage
    from slr_warp.runners.config import env_shapes, train_config
    from slr_warp.runners.memory import memory_estimate

    cfg = train_config("slr", num_envs=3)
    cfg.algorithm.ppo.num_steps_per_env = 5
    storage = build_storage(cfg.algorithm, 3, env_shapes(cfg.env))
    total = sum(t.numel() * t.element_size() for t in vars(storage).values() if isinstance(t, torch.Tensor))
    observations = sum(t.numel() * t.element_size() for t in (storage.obs, storage.history, storage.next_history))
    minibatch = 4 * (15 // cfg.algorithm.ppo.num_mini_batches) * storage.history[0, 0].numel() * 2  # its o^H, o^H'
    rollout_part = memory_estimate(cfg)["rollout storage"] - minibatch
    assert observations <= rollout_part <= 1.01 * total  # within one float a sample of the storage

"""IQ-Learn offline (methods/iq_learn.py): the loss against a hand-computed answer with each term made to matter, and
the method on tiny MDPs whose expert is known."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from methods.iq_learn import (
    IQLearnConfig,
    RecoveredReward,
    SoftQ,
    SoftQPolicy,
    TanhGaussianActor,
    iq_loss,
    soft_value,
    train_iq,
)


def test_iq_loss_is_the_hand_computed_value_and_each_term_matters():
    """Two expert transitions, the second terminal. By hand (γ 0.9, α 0.5): the first has x = Q − γV(s′) = 1 − 0.18 =
    0.82, φ(x) = 0.82 − 0.82²/2 = 0.4838, V(s) − γV(s′) = 0.32; the second x = 1 (V(s′) masked), φ = 0.5, V(s) − 0 = 0.5.
    −J = −(0.4838 + 0.5)/2 + (0.32 + 0.5)/2 = −0.0819. Without the χ² term (α → ∞) it is −0.5, without the
    termination mask −0.1638; without the V(s) term it would be −0.4919."""
    q = torch.tensor([1.0, 1.0])
    v_s = torch.tensor([0.5, 0.5])
    v_next = torch.tensor([0.2, 0.2])
    done = torch.tensor([0.0, 1.0])
    assert iq_loss(q, v_s, v_next, done, 0.9, 0.5).item() == pytest.approx(-0.0819)
    assert iq_loss(q, v_s, v_next, torch.zeros(2), 0.9, 0.5).item() == pytest.approx(-0.1638)
    assert iq_loss(q, v_s, v_next, done, 0.9, 1e12).item() == pytest.approx(-(0.82 + 1.0) / 2 + 0.41)


def test_the_soft_value_is_the_temperature_scaled_log_sum_exp():
    q = torch.tensor([[0.0, float(np.log(3.0))]])
    assert soft_value(q, 1.0).item() == pytest.approx(np.log(4.0))
    assert soft_value(q * 0.01, 0.01).item() == pytest.approx(0.01 * np.log(4.0))
    assert soft_value(torch.tensor([[1.0, 2.0]]), 1e-3).item() == pytest.approx(2.0, abs=1e-3)  # → max as T → 0


def test_the_actors_log_probability_is_the_squashed_gaussians_change_of_variables():
    """log π(a|s) of a tanh-squashed Gaussian moved into an asymmetric box ([−1, 1] × [0, 4]) equals torch's own
    transformed distribution's (Normal → tanh → affine), and the action is centre + half-range · tanh(μ + σz).
    Fails if the Gaussian's normaliser, the tanh Jacobian or the box's scale is dropped from log π."""
    from torch.distributions import AffineTransform, Normal, TanhTransform, TransformedDistribution

    torch.manual_seed(0)
    low, high = np.array([-1.0, 0.0], dtype=np.float32), np.array([1.0, 4.0], dtype=np.float32)
    actor = TanhGaussianActor(3, 2, 16, low, high)
    obs, noise = torch.randn(5, 3), torch.tensor([0.3, -0.7])
    action, log_pi = actor.sample(obs, noise=noise)
    mean, log_std = actor._dist(obs)
    squash = TransformedDistribution(Normal(mean, log_std.exp()), [TanhTransform(), AffineTransform(
        torch.tensor([0.0, 2.0]), torch.tensor([1.0, 2.0]))])
    assert torch.allclose(action, torch.tensor([0.0, 2.0]) + torch.tensor([1.0, 2.0]) * torch.tanh(
        mean + log_std.exp() * noise))
    assert torch.allclose(log_pi, squash.log_prob(action).sum(-1), atol=1e-3)


def test_the_recovered_reward_is_q_minus_the_discounted_soft_value_of_the_next_state():
    """A hand-set discrete Q (a linear layer on one-hot states: Q(s, ·) = rows of W), actions numbered from 1 as in a
    `Discrete(2, start=1)` space: r(s, a, s′) = Q(s, a − 1) − γ T log Σ exp(Q(s′, ·)/T), computed by hand."""
    w = torch.tensor([[1.0, 3.0, 0.0], [2.0, -1.0, 0.5]])  # Q(s, a) = w[a, s]
    q = torch.nn.Linear(3, 2, bias=False)
    with torch.no_grad():
        q.weight.copy_(w)
    reward = RecoveredReward(SoftQ(q, None, 0.5), 0.9, 1, 1, torch.device("cpu"))
    eye = np.eye(3, dtype=np.float32)
    got = reward.reward(eye[[0, 1]], np.array([2, 1]), eye[[1, 2]])
    soft = [0.5 * np.log(np.exp(3.0 / 0.5) + np.exp(-1.0 / 0.5)), 0.5 * np.log(np.exp(0.0) + np.exp(0.5 / 0.5))]
    np.testing.assert_allclose(got, [2.0 - 0.9 * soft[0], 3.0 - 0.9 * soft[1]], rtol=1e-6)
    # as a VecEnv hands them: float64 observations, one action per row in a column
    as_env = reward.reward(eye[[0, 1]].astype(np.float64), np.array([[2], [1]]), eye[[1, 2]].astype(np.float64))
    np.testing.assert_allclose(as_env, got, rtol=1e-6)


def test_the_continuous_soft_value_averages_q_minus_t_log_pi_over_its_draws():
    """V^π(s) for continuous actions: the mean over the given draws of Q(s, a) − T log π(a|s), each draw the same for
    every state. Fails if a draw is counted twice, the entropy term's sign flips or the sum is not divided."""
    torch.manual_seed(1)
    actor = TanhGaussianActor(2, 1, 8, np.array([-1.0], dtype=np.float32), np.array([1.0], dtype=np.float32))
    model = SoftQ(torch.nn.Linear(3, 1), actor, 0.2)
    obs, noise = torch.randn(4, 2), torch.tensor([[0.5], [-1.0], [2.0]])
    by_hand = torch.zeros(4)
    for z in noise:
        a, log_pi = actor.sample(obs, noise=z)
        by_hand += (model.q_of(obs, a) - 0.2 * log_pi) / 3
    assert torch.allclose(model.value(obs, 3, noise=noise), by_hand, atol=1e-6)


def _chain(n: int = 6):
    """A chain of n one-hot states; action 1 moves right, 0 left (bounded at 0); reaching the last state ends the
    episode. The expert always moves right; its demonstrations start from every state but the last."""
    eye = np.eye(n, dtype=np.float32)
    obs, acts, nxt, done = [], [], [], []
    for start in range(n - 1):
        for s in range(start, n - 1):
            obs.append(eye[s]), acts.append(1), nxt.append(eye[s + 1]), done.append(s + 1 == n - 1)
    return eye, np.array(obs), np.array(acts), np.array(nxt), np.array(done, dtype=float)


SMALL = IQLearnConfig(hidden=32, steps=1500, batch_size=32, q_lr=1e-3, actor_lr=1e-3, temperature=0.1,
                      log_every=100)


def test_on_a_chain_the_soft_q_policy_is_the_expert_and_the_reward_ranks_its_actions_first():
    """Offline, from the expert's transitions alone: the greedy soft-Q action is the expert's in every state it saw,
    the loss falls, and the recovered reward pays the expert's move more than the other one from the same state."""
    from methods.base import RunLog

    eye, obs, acts, nxt, done = _chain()
    log = RunLog()
    model = train_iq(obs, acts, nxt, done, gym.spaces.Discrete(2), SMALL, 0, torch.device("cpu"), log)
    policy = SoftQPolicy(model, gym.spaces.Discrete(2), torch.device("cpu"))
    assert list(policy.act(eye[:-1])) == [1] * 5
    losses = [v for _, v in log.curves["loss"]]
    assert losses[-1] < losses[0]
    reward = RecoveredReward(model, SMALL.gamma, 1, 0, torch.device("cpu"))
    states = eye[:-1]
    right = reward.reward(states, np.ones(5, dtype=int), eye[1:])
    left = reward.reward(states, np.zeros(5, dtype=int), eye[np.maximum(np.arange(5) - 1, 0)])
    assert np.all(right > left)


def test_a_broken_loss_does_not_rank_the_expert_first(monkeypatch):
    """The same chain with the telescoped initial-state term losing its γV(s′) (−J = −E[φ(·)] + E[V(s)]): the
    recovered reward no longer pays the expert's move more than the other one in every state. (Dropping the χ² term,
    the termination mask or the V(s) term leaves this chain's ranking as it is; the known-answer test above catches
    those.)"""
    import methods.iq_learn as iq

    def without_next_value(q_sa, v_s, v_next, terminated, gamma, alpha):
        return -iq.chi2_phi(q_sa - gamma * (1.0 - terminated) * v_next, alpha).mean() + v_s.mean()

    eye, obs, acts, nxt, done = _chain()
    monkeypatch.setattr(iq, "iq_loss", without_next_value)
    model = iq.train_iq(obs, acts, nxt, done, gym.spaces.Discrete(2), SMALL, 0, torch.device("cpu"))
    reward = RecoveredReward(model, SMALL.gamma, 1, 0, torch.device("cpu"))
    right = reward.reward(eye[:-1], np.ones(5, dtype=int), eye[1:])
    left = reward.reward(eye[:-1], np.zeros(5, dtype=int), eye[np.maximum(np.arange(5) - 1, 0)])
    assert not np.all(right > left)


def test_continuous_actions_the_actor_follows_the_expert():
    """A 1-D point: the expert moves halfway back to 0, a = −x/2 (actions in [−1, 1]). The actor's mean action tracks
    the expert's on the states it saw, far closer than the action range."""
    rng = np.random.default_rng(0)
    x = rng.uniform(-1.5, 1.5, size=(512, 1)).astype(np.float32)
    a = (-x / 2).astype(np.float32)
    nxt = x + a
    space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
    cfg = IQLearnConfig(hidden=64, steps=1500, batch_size=64, q_lr=1e-3, actor_lr=1e-3, temperature=0.01)
    model = train_iq(x, a, nxt, np.zeros(len(x)), space, cfg, 0, torch.device("cpu"))
    policy = SoftQPolicy(model, space, torch.device("cpu"))
    err = np.abs(policy.act(x) - a).mean()
    assert err < 0.15, err
    reward = RecoveredReward(model, cfg.gamma, 4, None, torch.device("cpu"))
    r1, r2 = reward.reward(x[:8], a[:8], nxt[:8]), reward.reward(x[:8], a[:8], nxt[:8])
    np.testing.assert_array_equal(r1, r2)  # a function of the transition: the same draws every call,
    alone = np.concatenate([reward.reward(x[i:i + 1], a[i:i + 1], nxt[i:i + 1]) for i in range(8)])
    np.testing.assert_allclose(alone, r1, atol=1e-5)  # whatever batch it is in (to float rounding)
    as_env = reward.reward(*(v[:8].astype(np.float64) for v in (x, a, nxt)))  # MuJoCo's observations are float64
    np.testing.assert_allclose(as_env, r1, rtol=1e-6)

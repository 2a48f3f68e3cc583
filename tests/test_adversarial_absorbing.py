"""GAIL's and AIRL's generator with DAC's absorbing state (`generator_absorbing = "bootstrapped"`): the generator's
discounted return and the discriminator's data must be those of the absorbing fixed-horizon env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from imitation.data import rollout
from imitation.data.types import TrajectoryWithRew
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv
from test_absorbing import GAMMA, HORIZON, policy

from bench.core.envs import AbsorbAfterDone
from methods.adversarial import DiscriminatorRewardVecEnv, pad_to_horizon


def shaped(s, a, s2, done):
    """AIRL's form g(s, a) + γ(1 − done)h(s′) − h(s), with h ≠ 0 on the fallen state: a `done` at the fall
    would drop γh(s_T), which the absorbing env pays."""
    h = lambda x: 0.5 + 0.2 * x[:, 0] + 0.1 * x[:, 1]  # noqa: E731
    s, s2, a = np.atleast_2d(s), np.atleast_2d(s2), np.asarray(a).reshape(-1)
    return 0.3 * s[:, 1] - 0.4 * a + 0.05 * s[:, 0] + GAMMA * (1 - np.asarray(done, dtype=float)) * h(s2) - h(s)


def absorbing_env_objective(fall_at: int) -> float:
    """Σ_t γ^t r_t in the absorbing env, as if the episode went on past the time limit (SB3 bootstraps a
    truncation): the steps to the horizon with no `done` before it, then the absorbing tail in closed form."""
    env = AbsorbAfterDone().make(f"Fall{fall_at}-v0")
    obs, _ = env.reset(seed=0)
    total = 0.0
    for t in range(HORIZON):
        a = policy(obs)
        nxt, _, _, _, _ = env.step(int(a[0]))
        total += GAMMA**t * float(shaped(obs, a, nxt, [False])[0])
        obs = nxt
    return total + GAMMA**HORIZON * float(shaped(obs, policy(obs), obs, [False])[0]) / (1 - GAMMA)


def bootstrapped_objective(fall_at: int, wrapper=DiscriminatorRewardVecEnv) -> float:
    venv = wrapper(DummyVecEnv([lambda: Monitor(gym.make(f"Fall{fall_at}-v0"))]), shaped, GAMMA, policy)
    obs = venv.reset()
    rewards = []
    for _ in range(HORIZON):
        venv.step_async(policy(obs))
        obs, r, done, info = venv.step_wait()
        rewards.append(float(r[0]))
        if done[0]:
            break
    assert len(rewards) == 5, "the generator's episode ends at the fall: no sample spent absorbing"
    return sum(GAMMA**t * r for t, r in enumerate(rewards))


def test_the_generator_is_paid_the_absorbing_envs_discounted_return_shaping_included():
    assert bootstrapped_objective(5) == pytest.approx(absorbing_env_objective(5), rel=1e-5)


def test_imitations_own_reward_wrapper_with_or_without_a_bootstrap_is_not_it():
    """imitation's `RewardVecEnvWrapper` passes the env's `done`, so AIRL's γh(s_T) is dropped at the fall; a
    bootstrap added on top of it still misses that term, and none at all misses the tail."""
    from imitation.rewards.reward_wrapper import RewardVecEnvWrapper

    def objective(bootstrap: bool) -> float:
        venv = RewardVecEnvWrapper(DummyVecEnv([lambda: Monitor(gym.make("Fall5-v0"))]), reward_fn=shaped)
        obs, total = venv.reset(), 0.0
        for t in range(HORIZON):
            venv.step_async(policy(obs))
            obs, r, done, info = venv.step_wait()
            total += GAMMA**t * float(r[0])
            if done[0]:
                final = info[0]["terminal_observation"][None]
                tail = GAMMA * float(shaped(final, policy(final), final, [False])[0]) / (1 - GAMMA)
                return total + GAMMA**t * tail * bootstrap
        raise AssertionError("the toy env falls at step 5")

    want = absorbing_env_objective(5)
    assert objective(bootstrap=True) != pytest.approx(want, rel=1e-5)
    assert objective(bootstrap=False) != pytest.approx(want, rel=1e-5)


def _traj(n: int, start: float = 0.0, terminal: bool = True) -> TrajectoryWithRew:
    obs = np.arange(n + 1, dtype=np.float32)[:, None] + start
    return TrajectoryWithRew(obs=obs, acts=np.arange(n, dtype=np.float32)[:, None], infos=None, terminal=terminal,
                             rews=np.ones(n))


def test_a_fallen_episode_is_padded_to_the_horizon_as_the_absorbing_env_continues_it():
    """A fall after 3 steps, an episode that ran to the horizon (its fragment of 2 after an earlier pop) and a
    fragment a round's end cut: only the fall is padded, with the frozen observation and the policy's actions."""
    fell, full, cut = _traj(3), _traj(2, start=8.0), _traj(4, terminal=False)
    padded, lengths = pad_to_horizon([fell, full, cut], [3, 10], 10, lambda obs: -obs[:, :1])
    assert lengths == [10, 10]
    assert len(padded[0].acts) == 10 and np.all(padded[0].obs[3:] == 3.0)
    assert np.all(padded[0].acts[3:] == -3.0) and np.all(padded[0].acts[:3] == fell.acts)
    assert padded[1] is full and padded[2] is cut
    flat = rollout.flatten_trajectories_with_rew(padded[:1])
    assert flat.dones.tolist() == [False] * 9 + [True]  # the fall's step is no longer an episode's end
    assert np.array_equal(flat.obs[3:], flat.next_obs[3:])  # absorbing transitions: s′ = s


@pytest.mark.parametrize("name", ["gail", "airl"])
def test_gail_and_airl_train_with_the_fall_ending_the_generators_episode_and_padded_for_the_discriminator(
        tmp_path, name):
    """On the toy env that falls at step 5 of 12: the generator's episodes (Monitor's, below every wrapper) last 5
    steps, the discriminator's buffer holds the padded episodes (absorbing transitions s′ = s among them) and
    imitation's fixed-horizon check, left on, passes; the same run stepped in the absorbing env sees 12-step ones."""
    import torch
    from test_absorbing import _spec

    from bench.core import demos
    from methods.adversarial import AdversarialConfig, train_adversarial
    from methods.base import RunLog, Task

    spec = _spec(5)
    demos_ = demos.collect_baseline(spec, 2, seed=0)  # full-horizon episodes of the absorbing env
    assert set(demos_.episode_lengths.tolist()) == {HORIZON}
    lengths = {}
    for treatment in ("stepped", "bootstrapped"):
        cfg = AdversarialConfig(n_envs=2, n_steps=48, batch_size=48, total_timesteps=192, demo_batch_size=24,
                                gen_replay_buffer_capacity=96, generator_absorbing=treatment)
        trainer = train_adversarial(name, Task(spec, demos_, None, torch.device("cpu"), tmp_path / treatment), cfg,
                                    0, RunLog())
        lengths[treatment] = {int(ep["l"]) for ep in trainer.gen_algo.ep_info_buffer}
        sample = trainer._gen_replay_buffer.sample(96)
        assert np.any(np.all(np.asarray(sample.obs) == np.asarray(sample.next_obs), axis=1))  # absorbing samples
    assert lengths == {"stepped": {HORIZON}, "bootstrapped": {5}}


def test_a_rounds_padded_transitions_reach_the_buffer_as_a_uniform_draw_of_a_rounds_worth():
    """Padding makes a round of n live steps hold far more than n transitions; imitation's buffer keeps the last
    ones it is given (the round's last few episodes). The draw keeps n, from every part of the round."""
    from methods.adversarial import round_sample

    flat = rollout.flatten_trajectories_with_rew([_traj(11, start=100.0 * i) for i in range(10)])  # 110, 10 episodes
    np.random.seed(0)
    kept = round_sample(flat, 30)
    assert len(kept) == 30 and np.all(np.diff(kept.obs[:, 0]) > 0)  # in order, no repeats
    episodes = set((kept.obs[:, 0] // 100).astype(int).tolist())
    assert len(episodes) >= 8 and 0 in episodes  # the last 30 would come from the last 3 episodes alone
    assert round_sample(flat, 200) is flat

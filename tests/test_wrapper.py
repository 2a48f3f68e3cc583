"""The learned-reward VecEnv wrapper over several episodes that end by termination and by truncation: at every
step RL's reward is model(s_t, a_t, s_{t+1}) with s_t what the agent saw (after an auto-reset, the reset
observation, never the last episode's terminal one) and s_{t+1} the true next observation (at an episode's end,
the terminal observation, not the next episode's first)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from bench.stages.reward_env import LearnedRewardVecEnv


class Counter(gym.Env):
    """obs = (episode number, step in episode, env id); terminates at step `end` of even episodes, runs into the
    time limit on odd ones; true reward 1 a step."""

    observation_space = gym.spaces.Box(-1e6, 1e6, (3,), np.float64)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, env_id: int, end: int) -> None:
        self.env_id, self.end, self.episode, self.t = env_id, end, -1, 0

    def _obs(self) -> np.ndarray:
        return np.array([self.episode, self.t, self.env_id], dtype=np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode, self.t = self.episode + 1, 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        return self._obs(), 1.0, self.episode % 2 == 0 and self.t == self.end, False, {}


class Encode:
    """A reward that says exactly which (s_t, a_t, s_{t+1}) it was given."""

    def reward(self, obs, acts, next_obs):
        return 1e4 * obs[:, 0] + 1e3 * obs[:, 1] + 100 * next_obs[:, 0] + 10 * next_obs[:, 1] + acts


def _decode(r: float) -> tuple[int, int, int, int, int]:
    r = int(round(r))
    return r // 10_000, r // 1000 % 10, r // 100 % 10, r // 10 % 10, r % 10


def test_wrapper_sees_s_t_and_s_t1_across_terminations_truncations_and_resets():
    horizon = 5
    venv = DummyVecEnv([lambda i=i: Monitor(TimeLimit(Counter(i, end=3 + i), horizon)) for i in range(2)])
    wrapped = LearnedRewardVecEnv(venv, Encode())
    obs = wrapped.reset()
    # What each env's agent should see: (episode, step) of s_t and of s_{t+1}.
    seen = {i: (0, 0) for i in range(2)}
    ends = {i: [] for i in range(2)}
    true_return = {i: 0.0 for i in range(2)}
    for step in range(24):
        actions = np.array([step % 2, 1 - step % 2])
        obs, rewards, dones, infos = wrapped.step(actions)
        for i in range(2):
            ep, t = seen[i]
            final = (ep, t + 1)
            assert _decode(rewards[i]) == (ep, t, *final, actions[i]), (step, i)
            assert rewards.dtype == np.float32  # what SB3's buffers store
            assert infos[i]["true_reward"] == 1.0
            true_return[i] += infos[i]["true_reward"]
            if dones[i]:
                truncated = infos[i].get("TimeLimit.truncated", False)
                ends[i].append(("truncated" if truncated else "terminated", t + 1))
                assert infos[i]["episode"]["r"] == true_return[i] == t + 1  # Monitor: the true return
                true_return[i] = 0.0
                np.testing.assert_array_equal(infos[i]["terminal_observation"][:2], final)
                assert tuple(obs[i][:2]) == (ep + 1, 0)  # the reset observation is next step's s_t
                seen[i] = (ep + 1, 0)
            else:
                assert tuple(obs[i][:2]) == final
                seen[i] = final
    # Both kinds of ending happened, several times, on both envs.
    assert ends[0][:4] == [("terminated", 3), ("truncated", 5), ("terminated", 3), ("truncated", 5)]
    assert ends[1][:3] == [("terminated", 4), ("truncated", 5), ("terminated", 4)]


class Spy:
    """A reward model whose every output says which of (s_t, a_t, s_{t+1}) reached which of its methods."""

    gamma = 0.5

    def reward(self, obs, acts, next_obs):
        return 1.0 * obs[:, 0] + 10.0 * acts[:, 0] + 100.0 * next_obs[:, 0]

    def shaped(self, obs, acts, next_obs):
        return 1000.0 * obs[:, 0] + 1e4 * acts[:, 0] + 1e5 * next_obs[:, 0]

    def state_score(self, obs):
        return 1e6 * obs[:, 0]


def test_each_reward_source_passes_s_t_a_t_and_s_t1_where_they_belong():
    from bench.stages.reward_env import AsTrained, learned_reward

    s, a, s1 = np.array([[1.0]]), np.array([[2.0]]), np.array([[3.0]])
    assert learned_reward(Spy(), "r", s, a, s1).tolist() == [321.0]  # model.reward(s_t, a_t, s_{t+1})
    assert learned_reward(Spy(), "shaped", s, a, s1).tolist() == [321_000.0]
    assert learned_reward(Spy(), "logit", s, a, s1).tolist() == [1_321_000.0]  # shaped + f(s_t)
    assert AsTrained(Spy(), "shaped").reward(s, a, s1).tolist() == [321_000.0]
    assert AsTrained(Spy()).reward(s, a, s1).tolist() == [321.0]  # "r" unless told
    assert AsTrained(Spy(), "logit").gamma == 0.5  # the model's own attributes show through
    with pytest.raises(ValueError):
        learned_reward(Spy(), "env", s, a, s1)  # the env's reward never comes from a model


def test_the_step_tally_counts_absorbing_steps_and_the_reward_rl_was_paid_on_each_kind():
    """Counter under the `fixed` protocol's absorbing wrapper: env i's even episodes end at step 3 + i and absorb to
    the horizon (5), its odd ones run live to it. RL is paid s_t's step index; the tally must see that reward, not
    the env's, and judge an episode's last step by its true final state (an absorbing one), not the reset state."""
    from seals.util import AbsorbAfterDoneWrapper

    from bench.stages.reward_env import StepTally, TallyingVecEnv

    class StepIndex:
        def reward(self, obs, acts, next_obs):
            return obs[:, 1]

    horizon, n_steps = 5, 20  # 4 whole episodes per env: even, odd, even, odd

    def venv():
        return DummyVecEnv([lambda i=i: Monitor(TimeLimit(AbsorbAfterDoneWrapper(Counter(i, end=3 + i)), horizon))
                            for i in range(2)])

    plain, tally = LearnedRewardVecEnv(venv(), StepIndex()), StepTally()
    counted = TallyingVecEnv(LearnedRewardVecEnv(venv(), StepIndex()), tally)
    np.testing.assert_array_equal(plain.reset(), counted.reset())
    for step in range(n_steps):
        actions = np.array([step % 2, 1 - step % 2])
        for a, b in zip(plain.step(actions), counted.step(actions), strict=True):
            if isinstance(a, np.ndarray):
                np.testing.assert_array_equal(a, b)  # passed through unchanged
    absorbing = {i: 2 * (horizon - (3 + i)) for i in range(2)}  # per env: two even episodes, H − end steps each
    assert tally.steps == 2 * n_steps
    assert tally.absorbing_steps == absorbing[0] + absorbing[1] == 6
    # Absorbing steps are paid s_t's frozen step index (end); live ones 0 + 1 + … up to end − 1, or to H − 1.
    assert tally.reward_sum_absorbing == sum(absorbing[i] * (3 + i) for i in range(2)) == 20
    live = sum(2 * sum(range(3 + i)) + 2 * sum(range(horizon)) for i in range(2))
    assert tally.reward_sum_live == live == 58

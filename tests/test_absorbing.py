"""The `fixed` protocol on envs whose termination is a fall (Hopper, Walker2d): RL trains with termination on and
the absorbing state's value bootstrapped at each termination. For a fixed policy, the discounted return RL is
given must equal the one it would be given in the absorbing fixed-horizon env, whatever the learned reward."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from bench.core.envs import AbsorbingBootstrapped, get_spec
from bench.run.record import RLSteps
from bench.stages.reward_env import ABSORBING_VALUE, LearnedRewardVecEnv, StepTally, TallyingVecEnv

GAMMA, HORIZON = 0.9, 12


class Fall(gym.Env):
    """obs = (t, a running sum of actions); terminates ("falls") at step `fall_at` if any, else runs to the time
    limit. True reward: 1 + action a step, and nothing on the fall's step."""

    observation_space = gym.spaces.Box(-1e3, 1e3, (2,), np.float64)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, fall_at: int | None = 5) -> None:
        self.fall_at, self.t, self.total = fall_at, 0, 0.0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.total = 0, 0.0
        return self._obs(), {}

    def _obs(self) -> np.ndarray:
        return np.array([self.t, self.total], dtype=np.float64)

    def step(self, action):
        self.t += 1
        self.total += float(action)
        fell = self.t == self.fall_at
        return self._obs(), 0.0 if fell else 1.0 + float(action), fell, False, {}


for _fall in (5, None):
    gym.register(f"Fall{_fall}-v0", entry_point=Fall, max_episode_steps=HORIZON, kwargs={"fall_at": _fall})


def _spec(fall_at: int | None):
    """A `fixed` spec over the toy env, with the absorbing state bootstrapped in RL (as Hopper's and Walker2d's)."""
    return dataclasses.replace(get_spec("Pendulum-v1"), env_id=f"Fall{fall_at}-v0",
                               fixed_horizon=AbsorbingBootstrapped()).under("fixed")


def policy(obs: np.ndarray) -> np.ndarray:
    """A fixed policy that depends on the state: 1 on odd steps and wherever the step count is above 4."""
    obs = np.atleast_2d(obs)
    return ((obs[:, 0] % 2 == 1) | (obs[:, 0] > 4)).astype(np.int64)


class Reward:
    def __init__(self, fn) -> None:
        self.fn = fn

    def reward(self, obs, acts, next_obs):
        return np.asarray(self.fn(np.atleast_2d(obs), np.asarray(acts).reshape(-1), np.atleast_2d(next_obs)),
                          dtype=np.float64)


REWARDS = {
    "constant +1": Reward(lambda s, a, s2: np.ones(len(s))),
    "constant -1": Reward(lambda s, a, s2: -np.ones(len(s))),
    # pays the terminal (fallen) state far more than any live one: a fall is then worth seeking
    "terminal pays": Reward(lambda s, a, s2: np.where(s[:, 0] == 5, 10.0, 0.1 * s[:, 0])),
    # a state-action reward: the absorbing state's action is the policy's own at s_T
    "state-action": Reward(lambda s, a, s2: 0.3 * s[:, 1] - 0.5 * a + 0.01 * s2[:, 0]),
}


def _discounted(rewards: list[float]) -> float:
    return float(sum(GAMMA**t * r for t, r in enumerate(rewards)))


def _run(venv, steps: int) -> tuple[list[float], list[bool], list[dict]]:
    obs = venv.reset()
    rewards, dones, infos = [], [], []
    for _ in range(steps):
        venv.step_async(policy(obs))
        obs, r, done, info = venv.step_wait()
        rewards.append(float(r[0]))
        dones.append(bool(done[0]))
        infos.append(info[0])
        if done[0]:
            break
    return rewards, dones, infos


def absorbing_objective(spec, reward: Reward) -> float:
    """Σ_{t<H} γ^t r_t in the absorbing env (no bootstrap), plus the tail SB3 bootstraps at its time limit, exact
    for an absorbing state: γ^H r(s_H, π(s_H), s_H)/(1 − γ). (Never absorbed: the time-limit tails are the same in
    both envs and are left out of both.)"""
    venv = DummyVecEnv([lambda: Monitor(spec.make())])
    rewards, dones, infos = _run(LearnedRewardVecEnv(venv, reward), HORIZON + 1)
    assert len(rewards) == HORIZON and dones[-1]  # the full horizon, whatever happened
    final = infos[-1]["terminal_observation"][None]
    lived = final[0, 0] == HORIZON  # the toy's t stops counting in the absorbing state
    tail = 0.0 if lived else GAMMA**HORIZON * reward.reward(final, policy(final), final)[0] / (1 - GAMMA)
    return _discounted(rewards) + tail


def bootstrapped_objective(spec, reward: Reward, wrapper=LearnedRewardVecEnv) -> tuple[float, list[dict]]:
    venv = DummyVecEnv([lambda: Monitor(spec.make_for_rl())])
    env = wrapper(venv, reward, bootstrap_gamma=GAMMA)
    env.absorbing_action = policy
    rewards, dones, infos = _run(env, HORIZON + 1)
    assert dones[-1]
    return _discounted(rewards), infos


@pytest.mark.parametrize("fall_at", [5, None])
@pytest.mark.parametrize("name", list(REWARDS))
def test_terminate_and_bootstrap_gives_rl_the_absorbing_envs_discounted_return(name, fall_at):
    spec = _spec(fall_at)
    assert spec.bootstraps_absorbing
    got, infos = bootstrapped_objective(spec, REWARDS[name])
    assert got == pytest.approx(absorbing_objective(spec, REWARDS[name]), rel=1e-6, abs=1e-6)
    # the episode RL sees ends at the fall (no sample spent absorbing), or at the time limit
    assert len(infos) == (5 if fall_at else HORIZON)
    assert (ABSORBING_VALUE in infos[-1]) == (fall_at is not None)


def test_a_constant_reward_makes_rl_indifferent_to_falling():
    """The survival control: +1 a step makes a fall at any step worth exactly 1/(1 − γ) from the start."""
    fell, _ = bootstrapped_objective(_spec(5), REWARDS["constant +1"])
    assert fell == pytest.approx(1 / (1 - GAMMA))


def test_true_reward_under_fixed_equals_paper_step_for_step():
    """The fixed env an episode is scored in: the paper env's rewards up to the fall, then 0 in the frozen terminal
    observation until the horizon."""
    spec = _spec(5)
    paper = gym.make("Fall5-v0")
    fixed = spec.make()
    obs_p, _ = paper.reset(seed=0)
    obs_f, _ = fixed.reset(seed=0)
    for t in range(HORIZON):
        a = int(policy(obs_f)[0])
        obs_f, r_f, term_f, trunc_f, _ = fixed.step(a)
        assert not term_f
        if t < 5:
            obs_p, r_p, term_p, _, _ = paper.step(a)
            assert r_f == r_p and np.array_equal(obs_f, obs_p)
        else:
            assert r_f == 0.0 and np.array_equal(obs_f, obs_p)
    assert trunc_f


def test_the_tally_counts_terminations_and_the_absorbing_value_paid():
    spec = _spec(5)
    venv = LearnedRewardVecEnv(DummyVecEnv([lambda: Monitor(spec.make_for_rl())]), REWARDS["constant +1"],
                               bootstrap_gamma=GAMMA)
    tally = StepTally()
    env = TallyingVecEnv(venv, tally)
    rewards = [r for _ in range(2) for r in _run(env, HORIZON)[0]]  # two episodes: the tally sums over both
    assert tally.steps == 10 and tally.absorbing_steps == 0 and tally.terminations == 2
    assert tally.absorbing_value_sum == pytest.approx(2 * GAMMA / (1 - GAMMA))
    assert tally.reward_sum_live == pytest.approx(sum(rewards))
    # What the report reads per live step is the reward itself, +1, the bootstrapped value left out.
    assert RLSteps(**tally.to_dict()).reward_mean_live == pytest.approx(1.0)


@pytest.mark.parametrize("env_id", ["Hopper-v5", "Walker2d-v5"])
def test_mujoco_envs_bootstrap_under_fixed_only(env_id):
    assert get_spec(env_id).under("fixed").bootstraps_absorbing
    assert not get_spec(env_id).bootstraps_absorbing
    assert not get_spec("BipedalWalker-v3").under("fixed").bootstraps_absorbing
    # RL's env terminates at a fall; the env a policy is scored in never does
    rl_env = get_spec(env_id).under("fixed").make_for_rl()
    rl_env.reset(seed=0)
    rl_env.action_space.seed(0)
    assert any(rl_env.step(rl_env.action_space.sample())[2] for _ in range(200))


def test_a_budget_chooses_how_rl_meets_the_absorbing_state_and_the_scored_env_stays_the_same():
    """`absorbing_in_rl`: BipedalWalker (absorbing in the env under `fixed`) can bootstrap instead, and Hopper
    (bootstrapping) can step through the tail; the env a policy is scored in is the absorbing env either way, and
    an env whose `fixed` env never ends (CartPole's seals env) has no such choice."""
    from bench.core.errors import BenchError

    bipedal = get_spec("BipedalWalker-v3").under("fixed").with_absorbing_in_rl("bootstrapped")
    assert bipedal.bootstraps_absorbing and bipedal.rl_absorbing_override == "bootstrapped"
    hopper = get_spec("Hopper-v5").under("fixed").with_absorbing_in_rl("stepped")
    assert not hopper.bootstraps_absorbing and hopper.absorbing_in_rl == "stepped"
    assert get_spec("Hopper-v5").under("fixed").with_absorbing_in_rl("bootstrapped").rl_absorbing_override is None
    assert not get_spec("BipedalWalker-v3").with_absorbing_in_rl("bootstrapped").bootstraps_absorbing  # `paper`
    for spec, terminates in ((hopper, False), (get_spec("Hopper-v5").under("fixed"), True)):
        rl_env = spec.make_for_rl()
        rl_env.reset(seed=0)
        rl_env.action_space.seed(0)
        assert any(rl_env.step(rl_env.action_space.sample())[2] for _ in range(200)) == terminates
        scored = spec.make()
        scored.reset(seed=0)
        assert not any(scored.step(scored.action_space.sample())[2] for _ in range(200))
    with pytest.raises(BenchError, match="never ends an episode"):
        get_spec("CartPole-v1").under("fixed").with_absorbing_in_rl("bootstrapped")


@pytest.mark.parametrize("policy_acts_at_the_fall", [True, False])
def test_the_absorbing_states_action_is_the_policys_own_or_else_the_terminating_steps(policy_acts_at_the_fall):
    """A state-action reward's absorbing value: the policy's action at s_T where the RL stage gave one, else the
    action of the step that fell. The toy's fall (t = 5) comes after an action of 0 and the policy takes 1 there, so
    the two give different values."""
    reward = REWARDS["state-action"]
    env = LearnedRewardVecEnv(DummyVecEnv([lambda: Monitor(_spec(5).make_for_rl())]), reward, bootstrap_gamma=GAMMA)
    if policy_acts_at_the_fall:
        env.absorbing_action = policy
    _, dones, infos = _run(env, HORIZON)
    final = infos[-1]["terminal_observation"][None]
    action = policy(final) if policy_acts_at_the_fall else np.array([0])
    assert dones[-1] and policy(final)[0] == 1
    assert infos[-1][ABSORBING_VALUE] == pytest.approx(GAMMA * reward.reward(final, action, final)[0] / (1 - GAMMA))

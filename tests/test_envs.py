import numpy as np
import pytest

from bench.core.envs import BENCHMARK_ENVS, LabelNoise, NormalNoise, get_spec, resolve_envs
from bench.core.errors import BenchError


@pytest.mark.parametrize("env_id", BENCHMARK_ENVS)
def test_benchmark_specs_build_and_match_spaces(env_id):
    spec = get_spec(env_id)
    assert spec.discrete == (env_id == "CartPole-v1")
    assert spec.rl.algo == ("PPO" if spec.discrete else "TD3")
    spec.noise.check(spec.obs_dim, env_id)
    assert spec.paper_scores["Expert"] > spec.paper_scores["Random"]


def test_paper_noise_is_a_variance():
    cart = get_spec("CartPole-v1").noise.for_dim(0)
    assert isinstance(cart, NormalNoise) and cart.var == 1e-3
    assert cart.std == pytest.approx(0.0316, abs=1e-4)


def test_bipedal_noise_follows_table5():
    noise = get_spec("BipedalWalker-v3").noise
    assert len(noise.dims) == 24
    labels = [i + 1 for i, d in enumerate(noise.dims) if isinstance(d, LabelNoise)]
    assert labels == [9, 14]  # 1-based, as in the paper
    small = [i + 1 for i, d in enumerate(noise.dims) if isinstance(d, NormalNoise) and d.var == 1e-4]
    assert small == [5, 6, 10, 11]
    assert noise.for_dim(8).probs == (0.1, 0.8, 0.1)


def test_other_gymnasium_ids_get_defaults():
    assert get_spec("Acrobot-v1").rl.algo == "PPO"
    assert get_spec("Pendulum-v1").rl.algo == "TD3"


def test_unknown_env_is_a_bench_error():
    with pytest.raises(BenchError, match="unknown env 'NoSuchEnv-v0'"):
        get_spec("NoSuchEnv-v0")
    with pytest.raises(BenchError):
        resolve_envs("CartPole-v1,NoSuchEnv-v0")
    assert resolve_envs("all") == list(BENCHMARK_ENVS)


@pytest.mark.parametrize("env_id", ["Hopper-v5", "Walker2d-v5"])
def test_healthy_reward_is_what_the_env_pays_for_every_step_but_the_last(env_id):
    """The report subtracts healthy_reward × (length − terminated) from a score; the env must pay exactly that."""
    spec = get_spec(env_id)
    env = spec.make()
    env.reset(seed=0)
    env.action_space.seed(0)
    survive, steps, terminated = 0.0, 0, False
    while not terminated and steps < 200:
        *_, terminated, _, info = env.step(env.action_space.sample())
        survive += info["reward_survive"]
        steps += 1
    assert terminated  # random actions fall well within 200 steps
    assert survive == pytest.approx(spec.healthy_reward * (steps - 1))


# --- the fixed-horizon protocol: every scored episode lasts the horizon, no termination reaches the agent ------
# (on Hopper and Walker2d RL trains with termination on and bootstraps the absorbing state: tests/test_absorbing.py)

HORIZON = {"CartPole-v1": 500, "BipedalWalker-v3": 1600, "Hopper-v5": 1000, "Walker2d-v5": 1000}


def _random_episode(spec, seed: int = 0, steps: int | None = None):
    """Random actions until the env says the episode is over; (rewards, terminated flags, infos, obs, truncated)."""
    env = spec.make()
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    rewards, terms, infos, observations = [], [], [], [obs]
    truncated = False
    while not truncated and (steps is None or len(rewards) < steps):
        obs, r, terminated, truncated, info = env.step(env.action_space.sample())
        rewards.append(float(r))
        terms.append(bool(terminated))
        infos.append(info)
        observations.append(obs)
        if terminated:
            break
    env.close()
    return rewards, terms, infos, observations, truncated


@pytest.mark.parametrize("env_id", BENCHMARK_ENVS)
def test_fixed_protocol_lasts_the_full_horizon_without_termination(env_id):
    spec = get_spec(env_id).under("fixed")
    rewards, terms, _, _, truncated = _random_episode(spec)
    assert len(rewards) == HORIZON[env_id]
    assert truncated and not any(terms)
    assert not spec.ends_early
    paper = get_spec(env_id)
    assert paper.ends_early
    assert len(_random_episode(paper)[0]) < HORIZON[env_id]  # a random policy fails early under `paper`


def test_fixed_cartpole_pays_one_only_within_bounds():
    spec = get_spec("CartPole-v1").under("fixed")
    rewards, _, _, obs, _ = _random_episode(spec)
    x = np.array([o[0] for o in obs[1:]])
    theta = np.array([o[2] for o in obs[1:]])
    in_bounds = (np.abs(x) < 2.4) & (np.abs(theta) < 12 * 2 * np.pi / 360)
    assert np.array_equal(np.array(rewards), in_bounds.astype(float))
    assert 0 < sum(rewards) < 100  # the random pole falls, and stays fallen: it earns nothing after


@pytest.mark.parametrize("env_id", ["BipedalWalker-v3", "Hopper-v5", "Walker2d-v5"])
def test_fixed_env_absorbs_after_a_fall_with_the_paper_return(env_id):
    """The env every `fixed` episode is scored and demonstrated in: the `paper` env's rewards, step for step, up
    to the fall; then the terminal observation repeated with reward 0 (no healthy bonus), to the horizon."""
    spec = get_spec(env_id).under("fixed")
    paper_rewards, paper_terms, paper_infos, paper_obs, _ = _random_episode(get_spec(env_id))
    assert paper_terms[-1]  # the random policy falls
    fall = len(paper_rewards)
    rewards, _, infos, obs, _ = _random_episode(spec)
    # Same seed, same actions: identical up to the fall, then the terminal observation repeated with reward 0.
    np.testing.assert_array_equal(rewards[:fall], paper_rewards)
    np.testing.assert_array_equal(obs[fall], paper_obs[-1])
    assert all(r == 0.0 for r in rewards[fall:])
    assert all("reward_survive" not in info for info in infos[fall:])
    for o in obs[fall + 1:]:
        np.testing.assert_array_equal(o, obs[fall])


def test_fixed_protocol_spaces_and_unknown_protocol():
    cart = get_spec("CartPole-v1")
    assert cart.spaces[0].high[2] == pytest.approx(0.4189, abs=1e-3)
    assert cart.under("fixed").spaces[0].high[2] == pytest.approx(np.pi)  # seals: a fallen pole is observable
    assert get_spec("Pendulum-v1").under("fixed").make() is not None  # any id with a time limit works
    with pytest.raises(BenchError, match="unknown protocol 'nope'"):
        cart.under("nope")

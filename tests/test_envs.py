import pytest

from bench.envs import BENCHMARK_ENVS, LabelNoise, NormalNoise, get_spec, resolve_envs
from bench.errors import BenchError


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

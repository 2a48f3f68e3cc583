import numpy as np

from bench.core.envs import get_spec
from bench.core.policies import RandomPolicy
from bench.core.seeding import DEMO_SEED_BASE, EVAL_SEED_BASE, episode_seeds
from bench.stages.evaluate import evaluate

CART = get_spec("CartPole-v1")


def test_expert_scores_500(cartpole_pd):
    result = evaluate(cartpole_pd, CART, 6, seed=0)
    assert result.mean == 500 and len(result.returns) == 6


def test_random_policy_scores_like_the_paper():
    result = evaluate(RandomPolicy(CART.spaces[1], 0), CART, 100, seed=0)
    assert 15 < result.mean < 30  # paper Table 1: 22.50


def test_same_seed_same_numbers_other_seed_other_numbers():
    a = evaluate(RandomPolicy(CART.spaces[1], 0), CART, 20, seed=0)
    b = evaluate(RandomPolicy(CART.spaces[1], 0), CART, 20, seed=0)
    c = evaluate(RandomPolicy(CART.spaces[1], 1), CART, 20, seed=1)
    np.testing.assert_array_equal(a.returns, b.returns)
    assert not np.array_equal(a.returns, c.returns)


def test_eval_and_demo_seeds_never_overlap():
    for seed in range(3):
        assert not set(episode_seeds(EVAL_SEED_BASE, seed, 1000)) & set(episode_seeds(DEMO_SEED_BASE, seed, 1000))


class _OnePerStep:
    """The learned reward of a survival task: +1 on every transition."""

    def reward(self, obs, acts, next_obs):
        return np.ones(len(obs))


def test_learned_return_scores_the_same_episodes_with_the_learned_reward(cartpole_pd):
    plain = evaluate(RandomPolicy(CART.spaces[1], 0), CART, 20, seed=0)
    scored = evaluate(RandomPolicy(CART.spaces[1], 0), CART, 20, seed=0, reward=_OnePerStep(), gamma=0.9)
    np.testing.assert_array_equal(scored.returns, plain.returns)  # recording the states changes nothing
    np.testing.assert_allclose(scored.learned_returns, (1 - 0.9**plain.lengths) / (1 - 0.9))
    assert plain.learned_returns is None and plain.terminated.all()  # a random policy drops the pole
    expert = evaluate(cartpole_pd, CART, 3, seed=0)
    assert not expert.terminated.any() and "terminated" in expert.to_dict()  # 500 steps: truncated
